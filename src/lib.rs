//! `iie`: the facade. Re-exports the framework and adapters; the `iie` binary is the CLI.

pub use iie_framework as framework;
pub use iie_framework::prelude;
