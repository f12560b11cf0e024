//! `iie`: the facade. Re-exports the framework, the models and the adapters; holds the training
//! runner (recipes, metrics, checkpoints, progress) behind the `iie` binary.

pub mod bench_train;
pub mod checkpoint;
pub mod cli;
pub mod commands;
pub mod error;
pub mod iie_init_stats;
pub mod iie_train;
pub mod manifest;
pub mod metrics;
pub mod plot;
pub mod progress;
pub mod recipe;
pub mod registry;
pub mod report;
pub mod run_dir;
pub mod signals;
pub mod sweep;
pub mod tfevents;
pub mod train;

pub use iie_combat as combat;
pub use iie_framework as framework;
pub use iie_framework::prelude;
pub use iie_models as models;
pub use iie_mujoco as mujoco;
pub use iie_particles as particles;
pub use iie_pettingzoo as pettingzoo;

pub use error::{IieError, Result};

/// Keeps every adapter crate's code in the final binary: typetag registers env kinds from the
/// adapters' object files, which the linker drops when nothing in them is referenced.
pub fn link_adapters() -> usize {
    let configs: [&dyn iie_framework::config::EnvConfig; 3] = [
        &iie_framework::reference::PredatorPreyConfig::default(),
        &iie_combat::CombatConfig::default(),
        &iie_particles::ParticlesConfig::default(),
    ];
    // The other adapters' configs have required fields; a reference to each crate's code is
    // enough to keep its object files (and their registrations).
    let benches = [
        iie_pettingzoo::bench_rows as *const () as usize,
        iie_mujoco::bench::bench_rows as *const () as usize,
    ];
    std::hint::black_box(configs).len() + std::hint::black_box(benches).len()
}
