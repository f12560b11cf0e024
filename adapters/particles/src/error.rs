//! The crate's one error type.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum ParticlesError {
    #[error("particles config: `{field}` {reason}")]
    Config { field: &'static str, reason: String },
    #[error("particles: {0}")]
    Env(#[from] iie_framework::Error),
}

impl From<ParticlesError> for iie_framework::Error {
    fn from(e: ParticlesError) -> Self {
        match e {
            ParticlesError::Config { field, reason } => iie_framework::Error::Config {
                field: field.to_string(),
                reason,
            },
            ParticlesError::Env(inner) => inner,
        }
    }
}
