//! mamic-sim: the world mamic learns in.
//!
//! A Fetch-like 7-DoF arm (read from a URDF) simulated with Rapier, every scene of the
//! MaMiC paper behind gymnasium's goal-env API ([`GoalEnv`], [`FetchEnv`]), scripted
//! experts ([`expert`]), and [`VecEnv`], N environments stepped on a thread pool. It
//! emits plain data for others to draw and write: [`SceneSnapshot`] (what is where) and
//! [`Trajectory`] (an episode's observations, goals, actions and rewards).
//!
//! It must not depend on libtorch, on a renderer or on a file format (mamic-io draws and
//! writes its data; mamic-core learns in it); it uses mamic-util for random numbers and
//! threads. The physics world and the arm's kinematics are internal.
pub mod arm_model;
pub mod env;
pub mod error;
pub mod expert;
mod kinematics;
mod reach;
pub mod scene;
pub mod snapshot;
pub mod soak;
pub mod trajectory;
pub mod vec_env;
mod world;

pub use env::{
    FetchEnv, GoalEnv, GoalObs, GoalSpace, RewardInfo, Step, StepInfo, ACTION_SIZE,
    MAX_EPISODE_STEPS,
};
pub use error::{Result, SimError};
pub use expert::{expert_for, run_episode};
pub use scene::{AirGoals, SceneConfig, SceneKind};
pub use snapshot::{SceneSnapshot, ShapeInstance, ShapeKind};
pub use trajectory::Trajectory;
pub use vec_env::VecEnv;
