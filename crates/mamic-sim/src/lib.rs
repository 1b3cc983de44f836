//! mamic-sim: the world mamic learns in.
pub mod arm_model;
pub mod atomic;
pub mod demo_io;
pub mod env;
pub mod error;
pub mod expert;
pub mod kinematics;
pub mod record;
pub mod render;
pub mod rng;
pub mod scene;
pub mod snapshot;
pub mod spin_pool;
pub mod trajectory;
pub mod vec_env;
pub mod world;

pub use env::{FetchEnv, GoalEnv, GoalObs, GoalSpace, RewardInfo, Step, StepInfo};
pub use error::{Result, SimError};
pub use scene::{AirGoals, SceneConfig, SceneKind};
