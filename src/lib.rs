//! mamic: goal-conditioned robot learning with curricula.
//!
//! This facade re-exports the workspace crates so that a user can depend on one crate
//! (docs/ARCHITECTURE.md has the map).
pub use mamic_core as core;
pub use mamic_io as io;
pub use mamic_nn as nn;
pub use mamic_sim as sim;
pub use mamic_util as util;
