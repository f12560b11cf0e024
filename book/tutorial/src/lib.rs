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
    /// Spec, obs/state/mask buffers, timestep and episode phase.
    core: EnvCore,
    encoder: LayoutEncoder,
    positions: Vec<usize>,
}
// ANCHOR_END: struct

impl std::fmt::Debug for Rendezvous {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Rendezvous")
            .field("positions", &self.positions)
            .field("t", &self.core.timestep())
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
            config,
            core: EnvCore::new(spec), // buffers sized by the spec; not reset yet
        })
    }
    // ANCHOR_END: new

    /// How far apart the outermost agents stand, in cells.
    fn spread(&self) -> usize {
        let max = self.positions.iter().max().copied().unwrap_or(0);
        let min = self.positions.iter().min().copied().unwrap_or(0);
        max - min
    }

    // ANCHOR: views
    /// Recomputes obs, state and masks from the positions: called after every change.
    fn refresh(&mut self) {
        let last = (self.config.cells - 1) as f32;
        let n = self.config.agents;
        let core = &mut self.core;
        for (i, &p) in self.positions.iter().enumerate() {
            core.state[i] = p as f32 / last;
            let o = &mut core.obs[i * n..(i + 1) * n];
            o[0] = p as f32 / last;
            let mut k = 1;
            for (j, &q) in self.positions.iter().enumerate() {
                if j != i {
                    o[k] = (q as f32 - p as f32) / last;
                    k += 1;
                }
            }
            let mask = &mut core.avail[i * 3..(i + 1) * 3];
            mask[0] = true;
            mask[1] = p > 0;
            mask[2] = p + 1 < self.config.cells;
        }
    }
    // ANCHOR_END: views
}

// ANCHOR: trait
impl ResettableMultiAgentEnv for Rendezvous {
    fn core(&self) -> &EnvCore {
        &self.core
    }

    fn reset(&mut self, seed: u64) -> Result<()> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for p in &mut self.positions {
            *p = rng.random_range(0..self.config.cells);
        }
        self.core.start(0, false);
        self.refresh();
        Ok(())
    }

    fn step(&mut self, actions: &[usize]) -> Result<StepResult> {
        // Validate everything before changing anything: an episode is running, one available
        // action per agent.
        self.core.begin_step(actions)?;
        for (p, &a) in self.positions.iter_mut().zip(actions) {
            match a {
                1 => *p -= 1,
                2 => *p += 1,
                _ => {}
            }
        }
        let won = self.positions.iter().all(|&p| p == self.positions[0]);
        // Counts the step; truncates at episode_limit unless the step was terminal.
        let mut result = self.core.end_step(won);
        self.refresh();
        result.reward = if won { 20.0 } else { 0.0 };
        result.won = won;
        result.metrics.set("spread", self.spread() as f64);
        Ok(result)
    }

    // ANCHOR_END: trait
    // ANCHOR: optional
    /// Logged by training as `env_spread` / `test_env_spread` (episode means).
    fn metric_names(&self) -> &[&'static str] {
        &["spread"]
    }

    /// One frame for `iie eval --replay`: the line of cells, an agent as a numbered disc.
    fn render_svg(&self) -> Option<String> {
        let (cell, n) = (40, self.config.cells);
        let mut svg = format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"{}\">",
            cell * n,
            cell * self.config.agents
        );
        for (i, &p) in self.positions.iter().enumerate() {
            let (x, y) = (p * cell + cell / 2, i * cell + cell / 2);
            svg.push_str(&format!(
                "<circle cx=\"{x}\" cy=\"{y}\" r=\"15\" fill=\"steelblue\"/>\
                 <text x=\"{x}\" y=\"{}\" text-anchor=\"middle\" fill=\"white\">{i}</text>",
                y + 5
            ));
        }
        svg.push_str("</svg>");
        Some(svg)
    }
    // ANCHOR_END: optional

    // ANCHOR: reset_support
    fn capabilities(&self) -> Capabilities {
        Capabilities {
            deterministic_transitions: true,
            render: true,
        }
    }

    fn reset_support(&mut self) -> Option<&mut dyn ResetSupport> {
        Some(self)
    }
}
// ANCHOR_END: reset_support

// ANCHOR: reset_to
impl ResetSupport for Rendezvous {
    fn fidelity(&self) -> Fidelity {
        Fidelity::Exact { tolerance: 0.0 }
    }

    fn encoder(&self) -> &dyn StateResetEncoder {
        &self.encoder
    }

    fn reset_to(&mut self, target: &ResetTarget) -> Result<()> {
        // Project again: a hand-made target may not have come from decode.
        let checked = self.encoder.decode(&target.values)?.target;
        self.core.check_target_timestep(target)?;
        let last = (self.config.cells - 1) as f32;
        for (p, v) in self.positions.iter_mut().zip(&checked.values) {
            *p = (v * last).round() as usize;
        }
        // Like reset: meeting is judged after a step, so the episode is live.
        self.core.start(target.timestep, false);
        self.refresh();
        Ok(())
    }
}
// ANCHOR_END: reset_to
