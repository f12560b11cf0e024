//! `iie-combat`: a SMAC-like unit micromanagement simulator with exact reset-to-state.
//!
//! Units with SC2 statistics fight on maps read from TOML files (the SMAC registry and
//! SMACv2-style procedural scenarios are built in). Observations, state, actions and rewards
//! follow SMAC's layout and sizes; `reset_to` restores any (projected) state vector.

pub mod ai;
pub mod audit;
#[cfg(feature = "bench")]
pub mod bench;
pub mod config;
mod damage;
pub mod encoder;
pub mod env;
pub mod error;
mod kind;
pub mod map;
mod movement;
pub mod nav;
pub mod obs;
pub mod policies;
pub mod render;
pub mod reward;
pub mod sim;
pub mod spawn;
pub mod summary;
pub mod terrain;
pub mod units;

pub use config::CombatConfig;
pub use env::CombatEnv;
pub use error::CombatError;
pub use map::map_names;
pub use render::replay_html;

/// The names most users need.
pub mod prelude {
    #[cfg(feature = "bench")]
    pub use crate::bench::bench_rows;
    pub use crate::config::CombatConfig;
    pub use crate::env::CombatEnv;
    pub use crate::error::CombatError;
    pub use crate::map::{map_names, MapSpec};
    pub use crate::obs::TimestepFeatures;
    pub use crate::policies::{ScriptedPolicy, Tactic};
    pub use crate::render::replay_html;
    pub use crate::reward::RewardMode;
    pub use crate::units::UnitKind;
}
