//! Serializable env configs: the `[env]` table of a recipe. Each adapter registers its own
//! `kind` with `#[typetag::serde(name = "...")]`; `build(seed)` makes the runtime env.

use std::fmt::Debug;

use crate::env::ResettableMultiAgentEnv;
use crate::error::Result;

/// An environment's configuration, tagged by `kind` in TOML (`[env] kind = "combat"`).
///
/// Implementors use `#[serde(deny_unknown_fields)]` so a misspelt key is an error, and
/// `#[typetag::serde(name = "<kind>")]` so recipes can name them. The final binary must reference
/// every adapter crate, or the linker drops its registration.
#[typetag::serde(tag = "kind")]
pub trait EnvConfig: Debug + Send + Sync {
    /// Builds the runtime env; `seed` seeds anything random about the env itself.
    fn build(&self, seed: u64) -> Result<Box<dyn ResettableMultiAgentEnv>>;
}
