//! The crate's one error type. Every message names the file (or scene) and the field at fault.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum MujocoError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: invalid scene description: {message}")]
    Toml { file: String, message: String },
    #[error("{file}: `{field}`: {reason}")]
    Scene {
        file: String,
        field: String,
        reason: String,
    },
    #[error("{file}: MuJoCo could not load the model: {reason}")]
    Model { file: String, reason: String },
    #[error("unknown scene `{name}`: {reason}")]
    UnknownScene { name: String, reason: String },
    #[error("MuJoCo: {0}")]
    Sim(String),
    #[error(transparent)]
    Framework(#[from] iie_framework::Error),
}

impl MujocoError {
    pub(crate) fn scene(file: &str, field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Scene {
            file: file.to_string(),
            field: field.into(),
            reason: reason.into(),
        }
    }
}

impl From<MujocoError> for iie_framework::Error {
    fn from(e: MujocoError) -> Self {
        match e {
            MujocoError::Framework(inner) => inner,
            other => iie_framework::Error::adapter("mujoco", other),
        }
    }
}
