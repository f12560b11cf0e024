//! The framework's conformance suite against every scenario (and the non-default physics).

use iie_framework::prelude::*;
use iie_particles::prelude::*;

fn build(config: ParticlesConfig) -> Result<Box<dyn ResettableMultiAgentEnv>> {
    Ok(Box::new(Particles::new(config)?))
}

iie_framework::conformance_tests!(spread_n3, || -> Result<Box<dyn ResettableMultiAgentEnv>> {
    build(ParticlesConfig::scenario(Scenario::Spread))
});

iie_framework::conformance_tests!(spread_n8, || -> Result<Box<dyn ResettableMultiAgentEnv>> {
    build(ParticlesConfig {
        n_agents: 8,
        ..ParticlesConfig::scenario(Scenario::Spread)
    })
});

iie_framework::conformance_tests!(
    spread_rapier_integrator,
    || -> Result<Box<dyn ResettableMultiAgentEnv>> {
        build(ParticlesConfig {
            integrator: Integrator::Rapier,
            team_reward: TeamReward::Mean,
            ..ParticlesConfig::scenario(Scenario::Spread)
        })
    }
);

iie_framework::conformance_tests!(
    spread_persistent,
    || -> Result<Box<dyn ResettableMultiAgentEnv>> {
        build(ParticlesConfig {
            physics: PhysicsMode::Persistent,
            ..ParticlesConfig::scenario(Scenario::Spread)
        })
    }
);

iie_framework::conformance_tests!(reference, || -> Result<Box<dyn ResettableMultiAgentEnv>> {
    build(ParticlesConfig::scenario(Scenario::Reference))
});

iie_framework::conformance_tests!(
    speaker_listener,
    || -> Result<Box<dyn ResettableMultiAgentEnv>> {
        build(ParticlesConfig::scenario(Scenario::SpeakerListener))
    }
);

iie_framework::conformance_tests!(
    predator_prey,
    || -> Result<Box<dyn ResettableMultiAgentEnv>> {
        build(ParticlesConfig::scenario(Scenario::PredatorPrey))
    }
);

iie_framework::conformance_tests!(
    predator_prey_crowded,
    || -> Result<Box<dyn ResettableMultiAgentEnv>> {
        build(ParticlesConfig {
            n_agents: 6,
            n_prey: 2,
            n_obstacles: 4,
            arena: 1.0,
            episode_limit: 40,
            ..ParticlesConfig::scenario(Scenario::PredatorPrey)
        })
    }
);
