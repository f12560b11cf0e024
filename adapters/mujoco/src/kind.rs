//! `[env] kind = "mujoco"`: building the env from its config. Kept apart from `config` so the
//! config is plain data that every module may use without depending on the env.

use iie_framework::config::EnvConfig;
use iie_framework::env::ResettableMultiAgentEnv;
use iie_framework::Result;

use crate::config::MujocoConfig;
use crate::env::MujocoEnv;
use crate::error::MujocoError;
use crate::scene::{Scene, SceneSource};

impl MujocoConfig {
    /// The concrete env (for code that needs more than the trait).
    pub fn make(&self) -> std::result::Result<MujocoEnv, MujocoError> {
        let source = SceneSource::resolve(&self.scene, self.scenes_dir.as_deref())?;
        let scene = Scene::load_with(&source, |d| {
            if let Some(v) = self.episode_limit {
                d.episode_limit = v;
            }
            if let Some(v) = self.frame_skip {
                d.frame_skip = v;
            }
            if let Some(v) = self.bins {
                d.bins = v;
                d.agents.iter_mut().for_each(|a| a.bins = None);
            }
        })?;
        MujocoEnv::new(scene)
    }
}

#[typetag::serde(name = "mujoco")]
impl EnvConfig for MujocoConfig {
    fn build(&self, _seed: u64) -> Result<Box<dyn ResettableMultiAgentEnv>> {
        Ok(Box::new(self.make()?))
    }
}
