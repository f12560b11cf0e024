//! The crate's one error type.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum ModelError {
    #[error("torch: {0}")]
    Torch(#[from] tch::TchError),
    #[error("device `cuda` was requested but libtorch sees no CUDA device")]
    CudaUnavailable,
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {reason}")]
    Checkpoint { path: String, reason: String },
    #[error("invalid algorithm setting `{field}`: {reason}")]
    Config { field: String, reason: String },
    #[error("batch does not match the learner: {0}")]
    Shape(String),
}

pub type Result<T, E = ModelError> = std::result::Result<T, E>;
