//! `[env] kind = "mujoco"`: which scene, and overrides of its description.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// ```toml
/// [env]
/// kind = "mujoco"
/// scene = "box_push"        # built in: box_push, halfcheetah_2x3; or a path to a .toml
/// # scenes_dir = "my_scenes" # then scene = "<name>" means my_scenes/<name>.toml
/// episode_limit = 100       # overrides the description's
/// frame_skip = 5
/// bins = 3                  # bins per actuator, for every agent
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MujocoConfig {
    pub scene: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scenes_dir: Option<PathBuf>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub episode_limit: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame_skip: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bins: Option<usize>,
}

impl MujocoConfig {
    pub fn new(scene: impl Into<String>) -> Self {
        Self {
            scene: scene.into(),
            scenes_dir: None,
            episode_limit: None,
            frame_skip: None,
            bins: None,
        }
    }
}
