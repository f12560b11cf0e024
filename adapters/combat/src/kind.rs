//! `[env] kind = "combat"`: building the env from its config. Kept apart from `config` so the
//! config is plain data that every module may use without depending on the env.

use iie_framework::config::EnvConfig;
use iie_framework::env::ResettableMultiAgentEnv;
use iie_framework::error::Result;

use crate::config::CombatConfig;
use crate::env::CombatEnv;
use crate::error::CombatError;
use crate::obs::TimestepFeatures;

impl CombatConfig {
    /// The concrete env (for code that needs more than the trait: snapshots, layouts).
    pub fn build_env(&self) -> Result<CombatEnv, CombatError> {
        if self.episode_limit == Some(0) {
            return Err(CombatError::Config {
                field: "episode_limit".into(),
                reason: "must be positive".into(),
            });
        }
        Ok(CombatEnv::with_options(
            self.load_map()?,
            self.reward,
            self.episode_limit,
            TimestepFeatures {
                state: self.state_timestep,
                obs: self.obs_timestep,
            },
        )?)
    }
}

#[typetag::serde(name = "combat")]
impl EnvConfig for CombatConfig {
    fn build(&self, _seed: u64) -> Result<Box<dyn ResettableMultiAgentEnv>> {
        Ok(Box::new(self.build_env()?))
    }
}
