//! `[env] kind = "combat"`: which map, which reward, where extra maps live.

use std::path::PathBuf;

use iie_framework::error::Result;
use serde::{Deserialize, Serialize};

use crate::error::CombatError;
use crate::map::MapSpec;
use crate::reward::RewardMode;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CombatConfig {
    /// A built-in map (`iie list` shows them) or a `<maps_dir>/<map>.toml`.
    pub map: String,
    /// `dense` (SMAC) or `sparse` (kills and win only).
    pub reward: RewardMode,
    /// Directory of extra map files; its maps override built-ins of the same name.
    pub maps_dir: Option<PathBuf>,
    /// Overrides the map's step limit.
    pub episode_limit: Option<usize>,
    /// Append the timestep, as a fraction of the step limit, to the global state (SMAC's
    /// `state_timestep_number`): the mixer can then tell how much time is left, which a
    /// value bootstrapped at the limit otherwise cannot.
    pub state_timestep: bool,
    /// Append the same timestep feature to every agent's observation (SMAC's
    /// `obs_timestep_number`): the agents' own Q-values can then tell how much time is left.
    pub obs_timestep: bool,
}

impl Default for CombatConfig {
    fn default() -> Self {
        Self {
            map: "3m".into(),
            reward: RewardMode::Dense,
            maps_dir: None,
            episode_limit: None,
            state_timestep: false,
            obs_timestep: false,
        }
    }
}

impl CombatConfig {
    pub fn new(map: &str) -> Self {
        Self {
            map: map.into(),
            ..Self::default()
        }
    }

    pub fn sparse(mut self) -> Self {
        self.reward = RewardMode::Sparse;
        self
    }

    pub fn load_map(&self) -> Result<MapSpec, CombatError> {
        MapSpec::load(&self.map, self.maps_dir.as_deref())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use iie_framework::config::EnvConfig;

    #[test]
    fn recipes_parse_and_typos_are_errors() {
        let cfg: Box<dyn EnvConfig> =
            toml::from_str("kind = \"combat\"\nmap = \"8m\"\nreward = \"sparse\"").unwrap();
        let env = cfg.build(0).unwrap();
        assert_eq!(env.spec().name, "combat/8m");
        let err = toml::from_str::<Box<dyn EnvConfig>>("kind = \"combat\"\nmapp = \"8m\"")
            .unwrap_err()
            .to_string();
        assert!(err.contains("mapp"), "{err}");
        let err = toml::from_str::<Box<dyn EnvConfig>>("kind = \"combat\"\nreward = \"dens\"")
            .unwrap_err()
            .to_string();
        assert!(err.contains("sparse"), "{err}");
        let err = CombatConfig::new("nope")
            .build(0)
            .err()
            .unwrap()
            .to_string();
        assert!(
            err.contains("unknown map `nope`") && err.contains("2c_vs_64zg"),
            "{err}"
        );
    }
}
