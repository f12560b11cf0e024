//! `[env] kind = "particles"`: building the env from its config. Kept apart from `config` so
//! the config is plain data that every module may use without depending on the env.

use iie_framework::config::EnvConfig;
use iie_framework::env::ResettableMultiAgentEnv;
use iie_framework::Result;

use crate::config::ParticlesConfig;
use crate::env::Particles;

#[typetag::serde(name = "particles")]
impl EnvConfig for ParticlesConfig {
    fn build(&self, _seed: u64) -> Result<Box<dyn ResettableMultiAgentEnv>> {
        Ok(Box::new(Particles::new(self.clone())?))
    }
}
