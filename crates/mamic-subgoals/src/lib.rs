//! mamic-subgoals: the macro curriculum's sub-goals from demonstrations (MaMiC, section
//! "Macro curriculum" of `shared/reference/MAMIC_SPEC.md`; the paper's Method 1).
//!
//! - [`extract()`]: per demonstration, the dense signal r(t) = ||achieved(t) -
//!   desired||^2, its step difference, the ratio of consecutive differences (guarded
//!   near zero by an eps and a noise floor), normalised to p(t) in [0, 1]; the K highest
//!   peaks with non-maximum suppression; each peak's sub-goal in the goal space whose
//!   value changes character there ([`SpaceRule`]: by default the second space's value,
//!   e.g. the gripper's, before the achieved goal moves, the achieved goal's after). The
//!   result ([`Extraction`]) holds every signal and the peaks, enough for the paper's
//!   Fig. 4. Plain Rust, no tensors;
//! - [`SubgoalRegressor`]: F, start state -> K sub-goals, an MLP ([`mamic_nn::Mlp`], two
//!   hidden layers of 16, ReLU) trained by [`mamic_nn::Adam`] (learning rate 0.001,
//!   batch 64, 1000 iterations) on standardised inputs and outputs, with its own seeded
//!   [`mamic_util::Rng`]; its held-out error; its whole state (network, optimiser,
//!   standardisation, random state, config) in a [`mamic_nn::Checkpoint`];
//! - [`Demonstration`], [`start_state`]: a demonstration's rows as the extraction reads
//!   them and F's input (first observation, then desired goal), from plain vectors;
//! - [`SubgoalModel`]: F in a file with what its outputs mean ([`ModelInfo`]: each
//!   sub-goal's goal space, the extraction settings, the held-out error), as `mamic
//!   extract` writes it and the learner reads it;
//! - [`ExtractionConfig`], [`RegressorConfig`]: serde settings, defaults = the paper's
//!   where it gives them, each with `validate()` naming the field out of range.
//!
//! Same seed, same inputs, same device: bit-identical training and predictions (CPU).
//!
//! It knows nothing of robots, environments, scenes, demonstration files or training
//! runs: a demonstration is a trajectory of goal-space vectors ([`GoalTrajectory`]), a
//! start state a plain vector, a scene and a goal space names the caller gives (F's own
//! file is a mamic-nn checkpoint). Reading demonstrations and running the stages is the caller's
//! (mamic-core's, mamic-cli's) business. Of mamic's crates it depends on mamic-nn and
//! mamic-util only (besides tch, serde and thiserror); its tests roll out mamic-sim's
//! scripted experts (a dev-dependency).
// `is_multiple_of` needs Rust 1.87; the workspace's rust-version is 1.86.
#![allow(clippy::manual_is_multiple_of)]

pub mod config;
pub mod demo;
pub mod extract;
pub mod model;
pub mod regressor;

pub use config::{ExtractionConfig, ReadAt, RegressorConfig, SpaceRule, SubgoalError};
pub use demo::{start_state, Demonstration};
pub use extract::{choose_peaks, extract, signals, Extraction, GoalTrajectory, Peak, SubgoalSpace};
pub use model::{ModelInfo, SubgoalModel, MODEL_FORMAT};
pub use regressor::{Standardisation, SubgoalRegressor, TrainReport};
