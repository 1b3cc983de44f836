//! mamic-core: the learner. DDPG + Hindsight Experience Replay on tch (libtorch), with
//! the two plug-in points the curricula use: `goals::BehaviourGoals` (who picks each
//! episode's goal) and `relabel::GoalRelabeler` (how a batch's goals are relabelled).
pub mod batch;
pub mod bench;
pub mod config;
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
pub mod trainer;

pub use config::{Algo, TrainConfig};
pub use error::{CoreError, Result};
pub use trainer::Trainer;
