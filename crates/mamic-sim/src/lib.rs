//! mamic-sim: the world mamic learns in.
pub mod snapshot;
pub mod trajectory;
