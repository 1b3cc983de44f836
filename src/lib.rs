//! mamic: goal-conditioned robot learning with curricula.
//!
//! This facade re-exports the workspace crates so that a user can depend on one crate.
pub use mamic_core as core;
pub use mamic_sim as sim;
