//! Rendezvous: agents on a line must all stand on the same cell. The env the book's tutorial
//! builds from an empty crate.

pub mod cells;

// ANCHOR: imports
use iie_framework::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
// ANCHOR_END: imports

// ANCHOR: config
/// `[env] kind = "rendezvous"` in a recipe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RendezvousConfig {
    pub agents: usize,
    pub cells: usize,
    pub episode_limit: usize,
}

impl Default for RendezvousConfig {
    fn default() -> Self {
        Self {
            agents: 3,
            cells: 8,
            episode_limit: 20,
        }
    }
}

#[typetag::serde(name = "rendezvous")]
impl EnvConfig for RendezvousConfig {
    fn build(&self, _seed: u64) -> Result<Box<dyn ResettableMultiAgentEnv>> {
        Ok(Box::new(Rendezvous::new(self.clone())?))
    }
}
// ANCHOR_END: config

// ANCHOR: struct
/// Actions: 0 stay, 1 left, 2 right.
pub struct Rendezvous {
    config: RendezvousConfig,
    spec: EnvSpec,
    encoder: LayoutEncoder,
    positions: Vec<usize>,
    t: usize,
    done: bool,
    obs: Vec<f32>,
    state: Vec<f32>,
    avail: Vec<bool>,
}
// ANCHOR_END: struct

impl std::fmt::Debug for Rendezvous {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Rendezvous")
            .field("positions", &self.positions)
            .field("t", &self.t)
            .finish()
    }
}

// ANCHOR: new
impl Rendezvous {
    pub fn new(config: RendezvousConfig) -> Result<Self> {
        if config.agents < 2 || config.cells < 2 || config.episode_limit == 0 {
            return Err(Error::Config {
                field: "agents/cells/episode_limit".into(),
                reason: "need at least 2 agents, 2 cells and a positive episode_limit".into(),
            });
        }
        // One feature per agent: its cell, normalised to [0, 1] on a grid of `cells` levels.
        let mut layout = StateLayout::new();
        let cell = FeatureKind::Discrete {
            low: 0.0,
            high: 1.0,
            levels: config.cells as u32,
        };
        for i in 0..config.agents {
            layout.push(format!("agent[{i}].cell"), 1, cell);
        }
        let n = config.agents;
        let spec = EnvSpec {
            name: format!("rendezvous/{n}x{}", config.cells),
            n_agents: n,
            obs_dim: n, // own cell, then the signed offset to every other agent
            state_dim: n,
            n_actions: 3,
            episode_limit: config.episode_limit,
            noop_action: None, // nobody leaves early
            return_bounds: (0.0, 20.0),
            state_layout: layout.clone(),
        };
        Ok(Self {
            encoder: LayoutEncoder::new(layout),
            positions: vec![0; n],
            t: 0,
            done: true,
            obs: vec![0.0; n * n],
            state: vec![0.0; n],
            avail: vec![false; n * 3],
            config,
            spec,
        })
    }
    // ANCHOR_END: new

    // ANCHOR: views
    /// Recomputes obs, state and masks from the positions: called after every change.
    fn refresh(&mut self) {
        let last = (self.config.cells - 1) as f32;
        let n = self.config.agents;
        for (i, &p) in self.positions.iter().enumerate() {
            self.state[i] = p as f32 / last;
            let o = &mut self.obs[i * n..(i + 1) * n];
            o[0] = p as f32 / last;
            let mut k = 1;
            for (j, &q) in self.positions.iter().enumerate() {
                if j != i {
                    o[k] = (q as f32 - p as f32) / last;
                    k += 1;
                }
            }
            let mask = &mut self.avail[i * 3..(i + 1) * 3];
            mask[0] = true;
            mask[1] = p > 0;
            mask[2] = p + 1 < self.config.cells;
        }
    }
    // ANCHOR_END: views
}

// ANCHOR: trait
impl ResettableMultiAgentEnv for Rendezvous {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> Result<()> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for p in &mut self.positions {
            *p = rng.random_range(0..self.config.cells);
        }
        self.t = 0;
        self.done = false;
        self.refresh();
        Ok(())
    }

    fn step(&mut self, actions: &[usize]) -> Result<StepResult> {
        if self.done {
            return Err(Error::EpisodeFinished);
        }
        // Validate everything before changing anything.
        check_actions(&self.spec, &self.avail, actions)?;
        for (p, &a) in self.positions.iter_mut().zip(actions) {
            match a {
                1 => *p -= 1,
                2 => *p += 1,
                _ => {}
            }
        }
        self.t += 1;
        let won = self.positions.iter().all(|&p| p == self.positions[0]);
        let truncated = !won && self.t >= self.config.episode_limit;
        self.done = won || truncated;
        self.refresh();
        Ok(StepResult {
            reward: if won { 20.0 } else { 0.0 },
            terminated: won,
            truncated,
            won,
            ..StepResult::default()
        })
    }

    fn obs(&self) -> &[f32] {
        &self.obs
    }

    fn state(&self) -> &[f32] {
        &self.state
    }

    fn avail_actions(&self) -> &[bool] {
        &self.avail
    }

    fn timestep(&self) -> usize {
        self.t
    }
    // ANCHOR_END: trait

    // ANCHOR: reset_to
    fn capabilities(&self) -> Capabilities {
        Capabilities {
            reset_to: ResetToSupport::Exact { tolerance: 0.0 },
            deterministic_transitions: true,
            render: false,
        }
    }

    fn encoder(&self) -> Option<&dyn StateResetEncoder> {
        Some(&self.encoder)
    }

    fn reset_to(&mut self, target: &ResetTarget) -> Result<()> {
        // Project again: a hand-made target may not have come from decode.
        let checked = self.encoder.decode(&target.values)?.target;
        if target.timestep >= self.config.episode_limit {
            return Err(Error::InvalidTarget {
                reason: "timestep must be below episode_limit".into(),
            });
        }
        let last = (self.config.cells - 1) as f32;
        for (p, v) in self.positions.iter_mut().zip(&checked.values) {
            *p = (v * last).round() as usize;
        }
        self.t = target.timestep;
        // Like reset: meeting is judged after a step, so the episode is live.
        self.done = false;
        self.refresh();
        Ok(())
    }
    // ANCHOR_END: reset_to
}
