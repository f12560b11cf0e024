//! `[env] kind = "particles"`: which scenario, how many agents, and the physics knobs.

use iie_framework::Result;
use serde::{Deserialize, Serialize};

use crate::error::ParticlesError;
use crate::physics::{Integrator, PhysicsMode};

/// The MPE scenarios this crate implements.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scenario {
    /// `simple_spread`: N agents cover N landmarks without colliding.
    #[default]
    Spread,
    /// `simple_reference`: two agents, each told the other's goal landmark, must talk.
    Reference,
    /// `simple_speaker_listener`: an immobile speaker guides a mute listener.
    SpeakerListener,
    /// `simple_tag` from the predators' side: the prey are scripted to flee.
    PredatorPrey,
}

impl Scenario {
    pub fn name(self) -> &'static str {
        match self {
            Self::Spread => "spread",
            Self::Reference => "reference",
            Self::SpeakerListener => "speaker_listener",
            Self::PredatorPrey => "predator_prey",
        }
    }
}

/// How per-agent MPE rewards become the one team reward.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TeamReward {
    /// Sum over agents (EPyMARL's `reward_scalarisation = "sum"`).
    #[default]
    Sum,
    /// Mean over agents (one agent's reward when rewards are fully shared).
    Mean,
}

/// `[env] kind = "particles"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ParticlesConfig {
    pub scenario: Scenario,
    /// Spread: agents (= landmarks). Predator-prey: predators. Reference and speaker-listener
    /// have exactly 2.
    pub n_agents: usize,
    /// Predator-prey only: scripted prey.
    pub n_prey: usize,
    /// Predator-prey only: fixed obstacles.
    pub n_obstacles: usize,
    pub episode_limit: usize,
    /// Spread and reference: weight of each agent's own reward against the global one.
    pub local_ratio: f32,
    /// Half-width of the square arena; walls stand at +/- arena. Spawns are in [-1, 1].
    pub arena: f32,
    pub integrator: Integrator,
    pub physics: PhysicsMode,
    pub team_reward: TeamReward,
}

impl Default for ParticlesConfig {
    fn default() -> Self {
        Self {
            scenario: Scenario::Spread,
            n_agents: 3,
            n_prey: 1,
            n_obstacles: 2,
            episode_limit: 25,
            local_ratio: 0.5,
            arena: 1.5,
            integrator: Integrator::Mpe,
            physics: PhysicsMode::Rebuild,
            team_reward: TeamReward::Sum,
        }
    }
}

impl ParticlesConfig {
    /// The default config of a scenario (reference and speaker-listener get their 2 agents).
    pub fn scenario(scenario: Scenario) -> Self {
        Self {
            scenario,
            n_agents: match scenario {
                Scenario::Reference | Scenario::SpeakerListener => 2,
                Scenario::Spread | Scenario::PredatorPrey => 3,
            },
            ..Self::default()
        }
    }

    pub fn validate(&self) -> Result<(), ParticlesError> {
        let bad =
            |field: &'static str, reason: String| Err(ParticlesError::Config { field, reason });
        match self.scenario {
            Scenario::Spread | Scenario::PredatorPrey if !(1..=64).contains(&self.n_agents) => {
                return bad(
                    "n_agents",
                    format!("is {}; allowed: 1 to 64", self.n_agents),
                );
            }
            Scenario::Reference | Scenario::SpeakerListener if self.n_agents != 2 => {
                return bad(
                    "n_agents",
                    format!(
                        "is {}; the {} scenario has exactly 2 agents",
                        self.n_agents,
                        self.scenario.name()
                    ),
                );
            }
            _ => {}
        }
        if self.scenario == Scenario::PredatorPrey {
            if !(1..=16).contains(&self.n_prey) {
                return bad("n_prey", format!("is {}; allowed: 1 to 16", self.n_prey));
            }
            if self.n_obstacles > 16 {
                return bad(
                    "n_obstacles",
                    format!("is {}; allowed: 0 to 16", self.n_obstacles),
                );
            }
        }
        if self.episode_limit == 0 || self.episode_limit > 100_000 {
            return bad(
                "episode_limit",
                format!("is {}; allowed: 1 to 100000", self.episode_limit),
            );
        }
        if !(0.0..=1.0).contains(&self.local_ratio) {
            return bad(
                "local_ratio",
                format!("is {}; allowed: 0 to 1", self.local_ratio),
            );
        }
        if !(1.0..=100.0).contains(&self.arena) {
            return bad(
                "arena",
                format!(
                    "is {}; allowed: 1 to 100 (spawns are in [-1, 1])",
                    self.arena
                ),
            );
        }
        Ok(())
    }
}
