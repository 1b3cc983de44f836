//! mamic-sim: the world mamic learns in.
pub mod arm_model;
pub mod env;
pub mod error;
pub mod expert;
pub mod kinematics;
pub mod scene;
pub mod snapshot;
pub mod trajectory;
pub mod vec_env;
pub mod world;

pub use env::{FetchEnv, GoalEnv, GoalObs, GoalSpace, RewardInfo, Step, StepInfo};
pub use error::{Result, SimError};
pub use scene::{AirGoals, SceneConfig, SceneKind};
