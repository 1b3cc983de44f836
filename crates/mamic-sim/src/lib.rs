//! mamic-sim: the world mamic learns in.
pub mod demo_io;
pub mod record;
pub mod snapshot;
pub mod trajectory;
