//! The runtime env: canonical world state, rapier physics, views refreshed after every change.

use iie_framework::encoder::{ResetTarget, StateResetEncoder};
use iie_framework::env::{Capabilities, Metrics, ResettableMultiAgentEnv, StepResult};
use iie_framework::env_core::EnvCore;
use iie_framework::reset_support::{Fidelity, ResetSupport};
use iie_framework::spec::EnvSpec;
use iie_framework::Result;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::config::{ParticlesConfig, Scenario};
use crate::encoder::ParticlesEncoder;
use crate::error::ParticlesError;
use crate::observe::write_obs;
use crate::physics::{Physics, PhysicsMode, PhysicsStats};
use crate::prey::flee;
use crate::reward::{return_bounds, score};
use crate::roster::Roster;
use crate::state::{layout, pack, unpack, WorldState};

/// Obstacles spawn in [-OBSTACLE_SPAWN, OBSTACLE_SPAWN] (MPE's simple_tag), everything else
/// in [-1, 1].
const OBSTACLE_SPAWN: f32 = 0.9;

/// An MPE-style particle world.
#[derive(Debug)]
pub struct Particles {
    config: ParticlesConfig,
    roster: Roster,
    core: EnvCore,
    encoder: ParticlesEncoder,
    physics: Physics,
    world: WorldState,
    accel: Vec<[f32; 2]>,
    per_agent: Vec<f32>,
}

impl Particles {
    pub fn new(config: ParticlesConfig) -> Result<Self, ParticlesError> {
        config.validate()?;
        let roster = Roster::new(&config);
        let layout = layout(&roster, config.arena);
        let spec = EnvSpec {
            name: match config.scenario {
                Scenario::Spread => format!("particles/spread_n{}", roster.n_agents),
                Scenario::PredatorPrey => format!(
                    "particles/predator_prey_{}v{}",
                    roster.n_agents,
                    roster.prey_discs.len()
                ),
                s => format!("particles/{}", s.name()),
            },
            n_agents: roster.n_agents,
            obs_dim: roster.obs_dim,
            state_dim: layout.len(),
            n_actions: roster.n_actions,
            episode_limit: config.episode_limit,
            noop_action: None,
            return_bounds: return_bounds(
                &roster,
                config.arena,
                config.local_ratio,
                config.team_reward,
                config.episode_limit,
            ),
            state_layout: layout.clone(),
        };
        spec.validate().map_err(|reason| ParticlesError::Config {
            field: "scenario",
            reason: format!("builds an invalid spec: {reason}"),
        })?;
        let mut core = EnvCore::new(spec);
        for a in 0..roster.n_agents {
            for m in 0..roster.n_actions {
                core.avail[a * roster.n_actions + m] = roster.available(a, m);
            }
        }
        let physics = Physics::new(
            roster.discs.clone(),
            if roster.obstacles {
                vec![roster.landmark_radius; roster.n_landmarks]
            } else {
                Vec::new()
            },
            config.arena,
            config.integrator,
            config.physics,
        );
        Ok(Self {
            encoder: ParticlesEncoder::new(layout, roster.clone()),
            accel: vec![[0.0; 2]; roster.n_discs()],
            per_agent: vec![0.0; roster.n_agents],
            world: WorldState::default(),
            physics,
            core,
            roster,
            config,
        })
    }

    pub fn config(&self) -> &ParticlesConfig {
        &self.config
    }

    /// The canonical world state (positions, velocities, landmarks, goals, symbols).
    pub fn world(&self) -> &WorldState {
        &self.world
    }

    /// How many steps rapier solved and how many were contact-free.
    pub fn physics_stats(&self) -> PhysicsStats {
        self.physics.stats()
    }

    fn load_physics(&mut self) {
        let obstacles: &[[f32; 2]] = if self.roster.obstacles {
            &self.world.landmarks
        } else {
            &[]
        };
        self.physics
            .load(&self.world.pos, &self.world.vel, obstacles);
    }

    fn refresh_views(&mut self) {
        pack(&self.roster, &self.world, &mut self.core.state);
        write_obs(&self.roster, &self.world, &mut self.core.obs);
    }

    fn clamp_to_arena(&mut self) {
        let a = self.config.arena;
        for p in &mut self.world.pos {
            p[0] = p[0].clamp(-a, a);
            p[1] = p[1].clamp(-a, a);
        }
    }
}

impl ResettableMultiAgentEnv for Particles {
    fn core(&self) -> &EnvCore {
        &self.core
    }

    fn reset(&mut self, seed: u64) -> Result<()> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut uniform = |r: f32| [rng.random_range(-r..=r), rng.random_range(-r..=r)];
        let n = self.roster.n_discs();
        let spawn = if self.roster.obstacles {
            OBSTACLE_SPAWN
        } else {
            1.0
        };
        self.world.pos = (0..n).map(|_| uniform(1.0)).collect();
        self.world.vel = vec![[0.0; 2]; n];
        self.world.landmarks = (0..self.roster.n_landmarks)
            .map(|_| uniform(spawn))
            .collect();
        self.world.goals = (0..self.roster.n_goals)
            .map(|_| rng.random_range(0..self.roster.goal_size))
            .collect();
        self.world.comm = vec![None; self.roster.speakers.len()];
        self.core.start(0, false);
        self.load_physics();
        self.refresh_views();
        Ok(())
    }

    fn step(&mut self, actions: &[usize]) -> Result<StepResult> {
        self.core.begin_step(actions)?;
        self.accel.fill([0.0; 2]);
        for (agent, &action) in actions.iter().enumerate() {
            let (movement, symbol) = self.roster.split_action(agent, action);
            if let Some(d) = self.roster.agent_disc[agent] {
                let u = Roster::move_direction(movement);
                let s = self.roster.accel[d];
                self.accel[d] = [u[0] * s, u[1] * s];
            }
            if let Some(symbol) = symbol {
                if let Some(slot) = self.roster.speakers.iter().position(|&s| s == agent) {
                    self.world.comm[slot] = Some(symbol);
                }
            }
        }
        for &p in &self.roster.prey_discs {
            let u = Roster::move_direction(flee(&self.roster, &self.world, p, self.config.arena));
            let s = self.roster.accel[p];
            self.accel[p] = [u[0] * s, u[1] * s];
        }
        let obstacles: &[[f32; 2]] = if self.roster.obstacles {
            &self.world.landmarks
        } else {
            &[]
        };
        self.physics.step(
            &mut self.world.pos,
            &mut self.world.vel,
            &self.accel,
            obstacles,
        );
        self.clamp_to_arena();
        let outcome = score(
            &self.roster,
            &self.world,
            self.config.local_ratio,
            self.config.team_reward,
            &mut self.per_agent,
        );
        // No task here ends early: every episode runs to the limit.
        let mut result = self.core.end_step(false);
        self.refresh_views();
        result.reward = outcome.reward;
        result.won = result.truncated && outcome.success;
        result.metrics = outcome.metrics;
        Ok(result)
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities {
            deterministic_transitions: self.config.physics == PhysicsMode::Rebuild,
            render: true,
        }
    }

    fn reset_support(&mut self) -> Option<&mut dyn ResetSupport> {
        Some(self)
    }

    fn metric_names(&self) -> &[&'static str] {
        crate::reward::metric_names(self.config.scenario)
    }

    /// Per scenario: `landmark_distance` and `occupied_landmarks` (spread), `goal_distance`
    /// (reference, speaker-listener), `prey_distance` (predator-prey); see [`crate::summary`].
    fn state_summary_names(&self) -> &[&'static str] {
        crate::summary::names(self.config.scenario)
    }

    fn state_summary(&self, state: &[f32]) -> Metrics {
        crate::summary::state_summary(&self.roster, self.config.arena, state)
    }

    fn render_svg(&self) -> Option<String> {
        Some(crate::render::svg(
            &self.roster,
            &self.world,
            self.config.arena,
        ))
    }
}

impl ResetSupport for Particles {
    fn fidelity(&self) -> Fidelity {
        match self.config.physics {
            PhysicsMode::Rebuild => Fidelity::Exact { tolerance: 0.0 },
            // One rapier world per episode keeps contact caches the state does not hold.
            PhysicsMode::Persistent => Fidelity::Approximate { tolerance: 0.0 },
        }
    }

    fn encoder(&self) -> &dyn StateResetEncoder {
        &self.encoder
    }

    fn reset_to(&mut self, target: &ResetTarget) -> Result<()> {
        self.core.check_target(target)?;
        // Re-decoding guards against hand-made targets that skipped the encoder.
        let checked = self.encoder.decode(&target.values)?;
        self.world = unpack(&self.roster, &checked.target.values);
        self.core.start(target.timestep, false);
        self.load_physics();
        self.refresh_views();
        Ok(())
    }
}
