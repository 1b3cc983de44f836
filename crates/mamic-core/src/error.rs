//! The learner's errors: each names what was wrong and where.
use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum CoreError {
    #[error("config {origin}: {message}")]
    Config { origin: String, message: String },
    /// The run would not fit on this machine (memory); says what it would need.
    #[error("too large for this machine: {0}")]
    TooLarge(String),
    #[error("checkpoint {path}: {message}")]
    Checkpoint { path: PathBuf, message: String },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("training stopped at epoch {epoch}, update {update}: the {what} is not finite ({value}); the last good checkpoint is kept")]
    NonFinite {
        epoch: usize,
        update: usize,
        what: &'static str,
        value: f64,
    },
    #[error("environment: {0}")]
    Sim(#[from] mamic_sim::SimError),
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    #[error("{0}")]
    Invalid(String),
}

impl From<mamic_nn::CheckpointError> for CoreError {
    fn from(e: mamic_nn::CheckpointError) -> Self {
        CoreError::Checkpoint {
            path: e.path,
            message: e.message,
        }
    }
}

pub type Result<T> = std::result::Result<T, CoreError>;

/// Attaches a path to an io error.
pub fn io_at(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> CoreError {
    let path = path.into();
    move |source| CoreError::Io { path, source }
}
