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
    #[error("{0}")]
    Run(String),
}

pub type Result<T, E = IieError> = std::result::Result<T, E>;
