//! One way to check a recipe table before anything is built from it.

use crate::error::{ModelError, Result};

/// A config value that can refuse itself. The error is [`ModelError::Config`] whose `field` is
/// the dotted path of the bad key in a recipe (`algorithm.lr`, `iie.imagination.layers`), so a
/// user can find it, and whose `reason` says what is allowed.
pub trait Validate {
    fn validate(&self) -> Result<()>;
}

/// The error for `field` (a full dotted recipe path).
pub fn invalid(field: &str, reason: &str) -> Result<()> {
    Err(ModelError::Config {
        field: field.into(),
        reason: reason.into(),
    })
}
