//! The adapter's one error type: every way the worker can fail, typed.

use thiserror::Error;

/// What can go wrong between the Rust side and the Python worker.
#[derive(Debug, Error)]
pub enum PettingZooError {
    #[error("invalid [env] `{field}`: {reason}")]
    Config { field: &'static str, reason: String },
    #[error("could not start the worker `{python} {worker}`: {source}")]
    Spawn {
        python: String,
        worker: String,
        #[source]
        source: std::io::Error,
    },
    #[error("the worker exited during {op} ({status}); its stderr ends with:\n{stderr}")]
    Exited {
        op: &'static str,
        status: String,
        stderr: String,
    },
    #[error("the worker did not answer {op} within {seconds} s and was killed; its stderr ends with:\n{stderr}")]
    Timeout {
        op: &'static str,
        seconds: f64,
        stderr: String,
    },
    #[error("the worker sent a malformed reply to {op}: {reason}; it was killed")]
    Protocol { op: &'static str, reason: String },
    #[error("{op}: the Python env raised {kind}: {message}\nPython traceback:\n{traceback}")]
    Python {
        op: &'static str,
        kind: String,
        message: String,
        traceback: String,
    },
    #[error("the worker was stopped by an earlier fault ({cause}); build a new env")]
    Stopped { cause: String },
    #[error("writing {op} to the worker failed: {source}")]
    Io {
        op: &'static str,
        #[source]
        source: std::io::Error,
    },
}

impl PettingZooError {
    /// Whether the worker process is gone after this error (everything but a Python exception
    /// and a bad config).
    pub fn is_fatal(&self) -> bool {
        !matches!(self, Self::Python { .. } | Self::Config { .. })
    }
}

impl From<PettingZooError> for iie_framework::Error {
    fn from(e: PettingZooError) -> Self {
        match e {
            PettingZooError::Config { field, reason } => iie_framework::Error::Config {
                field: field.into(),
                reason,
            },
            other => iie_framework::Error::adapter("pettingzoo", other),
        }
    }
}
