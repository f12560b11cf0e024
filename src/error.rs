//! The facade's error type.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum IieError {
    #[error(transparent)]
    Recipe(#[from] crate::recipe::RecipeError),
    #[error(transparent)]
    Env(#[from] iie_framework::Error),
    #[error(transparent)]
    Model(#[from] iie_models::ModelError),
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// SIGTERM or SIGINT arrived; a checkpoint at `t_env` was written first.
    #[error("stopped by a signal at t_env {t_env}, after writing a checkpoint; continue with `iie resume {}`", dir.display())]
    Interrupted { dir: std::path::PathBuf, t_env: u64 },
    #[error("{0}")]
    Run(String),
}

pub type Result<T, E = IieError> = std::result::Result<T, E>;
