//! The framework's adapter conformance suite on maps covering every mechanic: plain marines,
//! a medivac (MMM), protoss shields (2s3z), banelings, terrain (corridor, cliffs) and a
//! procedural scenario.

use iie_combat::CombatConfig;
use iie_framework::prelude::*;

fn factory(map: &'static str) -> impl Fn() -> Result<Box<dyn ResettableMultiAgentEnv>> {
    move || -> Result<Box<dyn ResettableMultiAgentEnv>> { CombatConfig::new(map).build(0) }
}

iie_framework::conformance_tests!(combat_3m, super::factory("3m"));
iie_framework::conformance_tests!(combat_mmm, super::factory("MMM"));
iie_framework::conformance_tests!(combat_2s3z, super::factory("2s3z"));
iie_framework::conformance_tests!(combat_bane_vs_bane, super::factory("bane_vs_bane"));
iie_framework::conformance_tests!(combat_corridor, super::factory("corridor"));
iie_framework::conformance_tests!(combat_2c_vs_64zg, super::factory("2c_vs_64zg"));
iie_framework::conformance_tests!(combat_protoss_5v5, super::factory("protoss_5v5"));
iie_framework::conformance_tests!(combat_terran_10v11, super::factory("terran_10v11"));

// The state and the observations with SMAC's timestep feature appended (`state_timestep`,
// `obs_timestep`).
fn with_timestep() -> Result<Box<dyn ResettableMultiAgentEnv>> {
    CombatConfig {
        state_timestep: true,
        obs_timestep: true,
        ..CombatConfig::new("3m")
    }
    .build(0)
}
iie_framework::conformance_tests!(combat_3m_state_timestep, super::with_timestep);
