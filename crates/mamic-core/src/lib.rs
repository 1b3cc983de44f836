//! mamic-core: the learner. DDPG + Hindsight Experience Replay on tch (libtorch): the
//! config tree and the per-scene presets, replay, relabelling and batches, the agent,
//! rollouts, evaluation, the trainer, checkpoints, metrics and run directories, and the
//! run's curriculum (`curriculum::Curriculum`: HER, the micro curriculum with its goal
//! GAN, alpha-mix), made of `goals::BehaviourGoals` (who picks each episode's goal) and
//! `relabel::GoalRelabeler` (how a batch's goals are relabelled).
//!
//! It builds on mamic-sim (the world), mamic-nn (networks, optimiser, checkpoint files),
//! mamic-goalgan (the goal GAN) and mamic-util. It must not depend on the front ends
//! (CLI, Python) or on mamic-io; the curriculum crates must not depend on it.
pub mod batch;
pub mod bench;
pub mod config;
pub mod curriculum;
pub mod ddpg;
pub mod error;
pub mod evaluate;
pub mod goals;
pub mod metrics;
pub mod normalizer;
pub mod presets;
pub mod relabel;
pub mod replay;
pub mod rollout;
pub mod run;
pub mod stages;
pub mod trainer;

pub use config::{Algo, TrainConfig};
pub use error::{CoreError, Result};
pub use evaluate::{evaluate, Evaluation};
pub use presets::preset;
pub use run::RunDir;
pub use trainer::{CheckpointKind, Trainer};
