//! `[env] kind = "pettingzoo"`: building the env from its config. Kept apart from `config` so
//! the config is plain data that every module may use without depending on the env.

use iie_framework::config::EnvConfig;
use iie_framework::env::ResettableMultiAgentEnv;

use crate::config::PettingZooConfig;
use crate::env::PettingZooEnv;

#[typetag::serde(name = "pettingzoo")]
impl EnvConfig for PettingZooConfig {
    fn build(&self, _seed: u64) -> iie_framework::Result<Box<dyn ResettableMultiAgentEnv>> {
        Ok(Box::new(PettingZooEnv::new(self)?))
    }
}
