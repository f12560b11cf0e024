//! Both shipped scenes against the framework's adapter conformance suite.

use iie_framework::prelude::*;
use iie_mujoco::MujocoConfig;

fn make(scene: &str, episode_limit: usize) -> Result<Box<dyn ResettableMultiAgentEnv>> {
    let config = MujocoConfig {
        episode_limit: Some(episode_limit),
        ..MujocoConfig::new(scene)
    };
    Ok(Box::new(config.make()?))
}

iie_framework::conformance_tests!(box_push, || -> Result<Box<dyn ResettableMultiAgentEnv>> {
    make("box_push", 40)
});

iie_framework::conformance_tests!(
    halfcheetah_2x3,
    || -> Result<Box<dyn ResettableMultiAgentEnv>> { make("halfcheetah_2x3", 40) }
);

iie_framework::conformance_tests!(
    box_push_as_shipped,
    || -> Result<Box<dyn ResettableMultiAgentEnv>> {
        Ok(Box::new(MujocoConfig::new("box_push").make()?))
    }
);
