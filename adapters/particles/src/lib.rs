//! `iie-particles`: an MPE-style particle world on rapier2d, resettable to any state.
//!
//! Scenarios follow PettingZoo's MPE2: `spread` (N agents cover N landmarks, collisions
//! penalised), `reference` and `speaker_listener` (communication actions), and `predator_prey`
//! (MPE's `simple_tag` with scripted, fleeing prey). Discrete actions (no-op, -x, +x, -y, +y)
//! accelerate discs; rapier2d damps them like MPE (v x 0.75 per 0.1 s step) and resolves their
//! contacts; a bounded arena keeps everything in reach of the state layout. See `PARITY.md` for
//! how the dynamics compare with MPE2.

#[cfg(feature = "bench")]
pub mod bench;
pub mod config;
pub mod encoder;
pub mod env;
pub mod error;
mod kind;
pub mod observe;
pub mod physics;
pub mod prey;
pub mod render;
pub mod reward;
pub mod roster;
pub mod state;
pub mod summary;

pub use config::{ParticlesConfig, Scenario, TeamReward};
pub use encoder::ParticlesEncoder;
pub use env::Particles;
pub use error::ParticlesError;
pub use physics::{Integrator, PhysicsMode, PhysicsStats};

/// The names most users need.
pub mod prelude {
    #[cfg(feature = "bench")]
    pub use crate::bench::bench_rows;
    pub use crate::config::{ParticlesConfig, Scenario, TeamReward};
    pub use crate::env::Particles;
    pub use crate::error::ParticlesError;
    pub use crate::physics::{Integrator, PhysicsMode};
}
