//! `iie`: the facade. Re-exports the framework, the models and the adapters; holds the training
//! runner (recipes, metrics, checkpoints, progress) behind the `iie` binary.

pub mod checkpoint;
pub mod commands;
pub mod error;
pub mod metrics;
pub mod plot;
pub mod progress;
pub mod recipe;
pub mod tfevents;
pub mod train;

pub use iie_combat as combat;
pub use iie_framework as framework;
pub use iie_framework::prelude;
pub use iie_models as models;

pub use error::{IieError, Result};

/// Keeps every adapter crate's code in the final binary: typetag registers env kinds from the
/// adapters' object files, which the linker drops when nothing in them is referenced.
pub fn link_adapters() -> usize {
    let configs: [&dyn iie_framework::config::EnvConfig; 2] = [
        &iie_framework::reference::PredatorPreyConfig::default(),
        &iie_combat::CombatConfig::default(),
    ];
    std::hint::black_box(configs).len()
}
