//! `iie`: the facade. Re-exports the framework, the models and the adapters; holds the training
//! runner (recipes, metrics, checkpoints, progress) behind the `iie` binary.

#[cfg(all(feature = "bench", feature = "combat"))]
pub mod bench_train;
pub mod checkpoint;
pub mod cli;
pub mod commands;
pub mod error;
pub mod manifest;
pub mod metrics;
pub mod plot;
pub mod progress;
pub mod recipe;
pub mod registry;
pub mod report;
pub mod returned;
pub mod run_dir;
pub mod signals;
pub mod stats;
pub mod sweep;
pub mod tfevents;
pub mod train;
pub mod tsne;

#[cfg(feature = "combat")]
pub use iie_combat as combat;
pub use iie_framework as framework;
pub use iie_framework::prelude;
pub use iie_models as models;
#[cfg(feature = "mujoco")]
pub use iie_mujoco as mujoco;
#[cfg(feature = "particles")]
pub use iie_particles as particles;
#[cfg(feature = "pettingzoo")]
pub use iie_pettingzoo as pettingzoo;

pub use error::{IieError, Result};

/// Keeps every linked adapter crate's code in the final binary: typetag registers env kinds from
/// the adapters' object files, which the linker drops when nothing in them is referenced.
#[allow(clippy::vec_init_then_push)] // the pushes are cfg'd per feature
pub fn link_adapters() -> usize {
    use iie_framework::config::EnvConfig;
    // A reference to each config's `build` (in the same module as its typetag registration) keeps
    // those object files; the configs of mujoco and pettingzoo have required fields, so no value.
    type Build<C> = fn(
        &C,
        u64,
    ) -> iie_framework::error::Result<
        Box<dyn iie_framework::env::ResettableMultiAgentEnv>,
    >;
    let mut kept: Vec<usize> = Vec::with_capacity(5);
    kept.push(
        <iie_framework::reference::PredatorPreyConfig as EnvConfig>::build as Build<_> as usize,
    );
    #[cfg(feature = "combat")]
    kept.push(<iie_combat::CombatConfig as EnvConfig>::build as Build<_> as usize);
    #[cfg(feature = "particles")]
    kept.push(<iie_particles::ParticlesConfig as EnvConfig>::build as Build<_> as usize);
    #[cfg(feature = "mujoco")]
    kept.push(<iie_mujoco::MujocoConfig as EnvConfig>::build as Build<_> as usize);
    #[cfg(feature = "pettingzoo")]
    kept.push(<iie_pettingzoo::PettingZooConfig as EnvConfig>::build as Build<_> as usize);
    std::hint::black_box(kept).len()
}
