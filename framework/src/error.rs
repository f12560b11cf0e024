//! The framework's one error type. Adapters keep their own enums and convert into
//! [`Error::Adapter`] at the trait boundary.

use thiserror::Error;

/// Everything the framework and the environment trait can report.
#[derive(Debug, Error)]
pub enum Error {
    #[error("expected {expected} actions (one per agent), got {got}")]
    WrongActionCount { expected: usize, got: usize },
    #[error("agent {agent}: action {action} is not available (available: {available:?})")]
    IllegalAction {
        agent: usize,
        action: usize,
        available: Vec<usize>,
    },
    #[error("the episode has ended; call reset(seed) or reset_to(target) before step")]
    EpisodeFinished,
    #[error("the environment has not been reset; call reset(seed) first")]
    NotReset,
    #[error("{env}: reset_to is not supported by this environment")]
    ResetToUnsupported { env: String },
    #[error("invalid reset target: {reason}")]
    InvalidTarget { reason: String },
    /// An env returned a NaN or infinity, or a view of the wrong length, during play.
    #[error("{env}: step {step}: {what}")]
    BadStep {
        env: String,
        step: usize,
        what: String,
    },
    #[error(transparent)]
    Decode(#[from] DecodeError),
    #[error("invalid config `{field}`: {reason}")]
    Config { field: String, reason: String },
    #[error("{adapter}: {source}")]
    Adapter {
        adapter: &'static str,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("starting {helpers} lane helper threads: {source}")]
    Threads {
        helpers: usize,
        #[source]
        source: rayon::ThreadPoolBuildError,
    },
}

impl Error {
    /// Wraps an adapter's own error type.
    pub fn adapter(
        adapter: &'static str,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        Self::Adapter {
            adapter,
            source: Box::new(source),
        }
    }
}

/// Why a state vector could not be turned into a reset target.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DecodeError {
    #[error("state vector has length {got}, the layout needs {expected}")]
    WrongLength { expected: usize, got: usize },
    #[error("state feature {index} (`{group}`) is NaN; NaN cannot be projected to a valid value")]
    NotANumber { index: usize, group: String },
    #[error("state is inconsistent: {reason}")]
    Inconsistent { reason: String },
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
