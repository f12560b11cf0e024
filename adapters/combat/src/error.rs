//! The crate's one error type.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum CombatError {
    #[error("unknown map `{name}`; available maps: {}", available.join(", "))]
    UnknownMap {
        name: String,
        available: Vec<String>,
    },
    #[error("map file {path}: {reason}")]
    MapFile { path: String, reason: String },
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("invalid combat config `{field}`: {reason}")]
    Config { field: String, reason: String },
    #[error(transparent)]
    Framework(#[from] iie_framework::Error),
}

impl CombatError {
    pub(crate) fn map_file(path: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::MapFile {
            path: path.into(),
            reason: reason.into(),
        }
    }
}

impl From<CombatError> for iie_framework::Error {
    fn from(e: CombatError) -> Self {
        match e {
            CombatError::Framework(inner) => inner,
            CombatError::Config { field, reason } => iie_framework::Error::Config { field, reason },
            other => iie_framework::Error::adapter("combat", other),
        }
    }
}
