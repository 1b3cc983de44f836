//! mamic-sim: the world mamic learns in.
pub mod arm_model;
pub mod atomic;
pub mod demo_io;
pub mod env;
pub mod expert;
pub mod error;
pub mod kinematics;
pub mod rng;
pub mod record;
pub mod render;
pub mod scene;
pub mod snapshot;
pub mod world;
pub mod trajectory;
pub mod vec_env;

pub use env::{FetchEnv, GoalEnv, GoalObs, GoalSpace, RewardInfo, Step, StepInfo};
pub use error::{Result, SimError};
pub use scene::{AirGoals, SceneConfig, SceneKind};
