//! mamic-util: the plain utilities every other mamic crate may use.
//!
//! - [`rng`]: a small, fully specified seeded random number generator (and seed
//!   derivation), so that a seed means the same run on any machine;
//! - [`spin_pool`]: a pool of persistent threads for short, frequent bursts of work;
//! - [`atomic`]: file writes that leave either the old file or the complete new one;
//! - [`machine`]: the cores and the free memory a run may use.
//!
//! It depends on the standard library alone: no physics, no libtorch, no file format.
pub mod atomic;
pub mod machine;
pub mod rng;
pub mod spin_pool;

pub use atomic::{directory_of, write_atomically, write_bytes_atomically};
pub use machine::{available_cores, available_memory_bytes};
pub use rng::{derive_seed, Rng};
pub use spin_pool::SpinPool;
