//! Errors of the world, each naming what was wrong and where.
use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("{path}: cannot read the robot description: {reason}")]
    UrdfRead { path: PathBuf, reason: String },
    #[error("{path}: element {element}: {reason}")]
    UrdfInvalid {
        path: PathBuf,
        element: String,
        reason: String,
    },
    #[error("unknown scene '{name}'; valid scenes: {valid}")]
    UnknownScene { name: String, valid: String },
    #[error("action has {got} components; expected {expected} (dx, dy, dz, gripper)")]
    ActionLength { got: usize, expected: usize },
    #[error("action component {index} is {value}; every component must be a finite number")]
    ActionNotFinite { index: usize, value: f64 },
    #[error("step called before reset")]
    NotReset,
    #[error("{what}: expected {expected} rows of 3, got {got} values")]
    GoalShape {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("{0}")]
    Invalid(String),
}

pub type Result<T> = std::result::Result<T, SimError>;
