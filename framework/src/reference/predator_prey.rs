//! Cooperative predator-prey on a grid: the framework's reference environment.
//!
//! Predators (the agents) hunt prey that flee deterministically. A prey is caught when at least
//! two active predators next to it (Manhattan distance 1) choose `catch` in the same step; those
//! predators then retire (they are "dead" in the trait's sense: only the no-op is available).
//! The team wins when every prey is caught; it loses when too few active predators remain.
//!
//! Everything the dynamics need is in the global state and the timestep, so `reset_to` is
//! exact and transitions are deterministic. The book's "implement the trait" tutorial walks
//! through this file.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::config::EnvConfig;
use crate::encoder::{project_to_layout, Decoded, ResetTarget, StateResetEncoder};
use crate::env::{Capabilities, Metrics, ResettableMultiAgentEnv, StepResult};
use crate::env_core::EnvCore;
use crate::error::{DecodeError, Error, Result};
use crate::reset_support::{Fidelity, ResetSupport};
use crate::spec::{EnvSpec, FeatureKind, StateLayout};

/// Actions: 0 stay (the no-op), 1 up, 2 down, 3 left, 4 right, 5 catch.
pub const N_ACTIONS: usize = 6;
/// The largest grid side (cells are indexed as `i32`; far beyond any useful toy task).
const MAX_GRID: usize = 256;
/// The most predators, and the most prey (observations grow with their number).
const MAX_PIECES: usize = 64;
const MOVES: [(i32, i32); 5] = [(0, 0), (0, 1), (0, -1), (-1, 0), (1, 0)];
const CATCH: usize = 5;
/// Catchers needed per prey.
const CATCHERS: usize = 2;

/// `[env] kind = "predator_prey"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PredatorPreyConfig {
    pub grid: usize,
    pub predators: usize,
    pub prey: usize,
    /// Chebyshev distance within which others are visible.
    pub sight: usize,
    pub episode_limit: usize,
}

impl Default for PredatorPreyConfig {
    fn default() -> Self {
        Self {
            grid: 7,
            predators: 4,
            prey: 2,
            sight: 3,
            episode_limit: 40,
        }
    }
}

impl PredatorPreyConfig {
    fn validate(&self) -> Result<()> {
        let bad = |field: &str, reason: &str| {
            Err(Error::Config {
                field: field.into(),
                reason: reason.into(),
            })
        };
        if !(3..=MAX_GRID).contains(&self.grid) {
            return bad("grid", "must be in 3..=256");
        }
        if self.predators > MAX_PIECES || self.prey > MAX_PIECES {
            return bad("predators", "predators and prey may be at most 64 each");
        }
        if self.predators < CATCHERS {
            return bad(
                "predators",
                "must be at least 2 (a catch needs two predators)",
            );
        }
        if self.prey == 0 {
            return bad("prey", "must be at least 1");
        }
        if self.predators + self.prey > self.grid * self.grid {
            return bad(
                "grid",
                "too small to place every predator and prey on its own cell",
            );
        }
        if self.sight == 0 || self.episode_limit == 0 {
            return bad("sight", "sight and episode_limit must be positive");
        }
        Ok(())
    }
}

#[typetag::serde(name = "predator_prey")]
impl EnvConfig for PredatorPreyConfig {
    fn build(&self, _seed: u64) -> Result<Box<dyn ResettableMultiAgentEnv>> {
        Ok(Box::new(PredatorPrey::new(self.clone())?))
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Piece {
    x: i32,
    y: i32,
    active: bool,
}

/// The runtime environment.
#[derive(Debug, Clone)]
pub struct PredatorPrey {
    config: PredatorPreyConfig,
    core: EnvCore,
    encoder: PredatorPreyEncoder,
    predators: Vec<Piece>,
    prey: Vec<Piece>,
    catchers: Vec<usize>,
}

/// Decodes state vectors: snaps coordinates to the grid, flags to 0/1, and rejects states where
/// a live prey shares a cell (the dynamics never produce one).
#[derive(Debug, Clone)]
pub struct PredatorPreyEncoder {
    layout: StateLayout,
    predators: usize,
    prey: usize,
    grid: usize,
}

impl StateResetEncoder for PredatorPreyEncoder {
    fn decode(&self, state: &[f32]) -> Result<Decoded, DecodeError> {
        let (values, report) = project_to_layout(&self.layout, state)?;
        let (preds, prey) = split_pieces(&values, self.predators, self.prey, self.grid);
        for (i, p) in prey.iter().enumerate().filter(|(_, p)| p.active) {
            let clash = preds.iter().any(|q| (q.x, q.y) == (p.x, p.y))
                || prey
                    .iter()
                    .enumerate()
                    .any(|(j, q)| j != i && q.active && (q.x, q.y) == (p.x, p.y));
            if clash {
                return Err(DecodeError::Inconsistent {
                    reason: format!(
                        "live prey {i} shares cell ({}, {}) with another piece",
                        p.x, p.y
                    ),
                });
            }
        }
        Ok(Decoded {
            target: ResetTarget {
                timestep: 0,
                values,
            },
            report,
        })
    }

    fn encode(&self, target: &ResetTarget) -> Vec<f32> {
        target.values.clone()
    }
}

fn split_pieces(
    values: &[f32],
    predators: usize,
    prey: usize,
    grid: usize,
) -> (Vec<Piece>, Vec<Piece>) {
    let scale = (grid - 1) as f32;
    let piece = |i: usize| Piece {
        x: (values[3 * i] * scale).round() as i32,
        y: (values[3 * i + 1] * scale).round() as i32,
        active: values[3 * i + 2] >= 0.5,
    };
    (
        (0..predators).map(piece).collect(),
        (predators..predators + prey).map(piece).collect(),
    )
}

impl PredatorPrey {
    pub fn new(config: PredatorPreyConfig) -> Result<Self> {
        config.validate()?;
        let levels = config.grid as u32;
        let mut layout = StateLayout::new();
        let coord = FeatureKind::Discrete {
            low: 0.0,
            high: 1.0,
            levels,
        };
        for (who, n) in [("predator", config.predators), ("prey", config.prey)] {
            for i in 0..n {
                layout.push(format!("{who}[{i}].x"), 1, coord);
                layout.push(format!("{who}[{i}].y"), 1, coord);
                layout.push(format!("{who}[{i}].active"), 1, FeatureKind::Binary);
            }
        }
        let n = config.predators;
        let obs_dim = 3 + 4 * config.prey + 3 * (n - 1);
        let spec = EnvSpec {
            name: format!(
                "predator_prey/{}x{}_{}v{}",
                config.grid, config.grid, n, config.prey
            ),
            n_agents: n,
            obs_dim,
            state_dim: layout.len(),
            n_actions: N_ACTIONS,
            episode_limit: config.episode_limit,
            noop_action: Some(0),
            return_bounds: (0.0, 20.0),
            state_layout: layout.clone(),
        };
        spec.validate().map_err(|reason| Error::Config {
            field: "spec".into(),
            reason,
        })?;
        let encoder = PredatorPreyEncoder {
            layout,
            predators: n,
            prey: config.prey,
            grid: config.grid,
        };
        Ok(Self {
            predators: Vec::new(),
            prey: Vec::new(),
            catchers: Vec::with_capacity(n),
            config,
            core: EnvCore::new(spec),
            encoder,
        })
    }

    fn in_grid(&self, x: i32, y: i32) -> bool {
        let g = self.config.grid as i32;
        (0..g).contains(&x) && (0..g).contains(&y)
    }

    fn live_prey_at(&self, x: i32, y: i32) -> bool {
        self.prey.iter().any(|p| p.active && p.x == x && p.y == y)
    }

    fn refresh_views(&mut self) {
        let scale = (self.config.grid - 1) as f32;
        let core = &mut self.core;
        for (i, p) in self.predators.iter().chain(&self.prey).enumerate() {
            core.state[3 * i] = p.x as f32 / scale;
            core.state[3 * i + 1] = p.y as f32 / scale;
            core.state[3 * i + 2] = f32::from(u8::from(p.active));
        }
        let sight = self.config.sight as i32;
        let d = core.spec().obs_dim;
        core.obs.fill(0.0);
        for (a, me) in self.predators.iter().enumerate() {
            let mask = &mut core.avail[a * N_ACTIONS..(a + 1) * N_ACTIONS];
            mask.fill(false);
            mask[0] = true;
            if !me.active {
                continue;
            }
            let o = &mut core.obs[a * d..(a + 1) * d];
            o[0] = me.x as f32 / scale;
            o[1] = me.y as f32 / scale;
            o[2] = 1.0;
            let mut k = 3;
            let visible = |p: &Piece| (p.x - me.x).abs().max((p.y - me.y).abs()) <= sight;
            for p in &self.prey {
                if p.active && visible(p) {
                    o[k] = 1.0;
                    o[k + 1] = (p.x - me.x) as f32 / sight as f32;
                    o[k + 2] = (p.y - me.y) as f32 / sight as f32;
                    o[k + 3] = 1.0;
                }
                k += 4;
            }
            for (b, q) in self.predators.iter().enumerate().filter(|(b, _)| *b != a) {
                let _ = b;
                if q.active && visible(q) {
                    o[k] = 1.0;
                    o[k + 1] = (q.x - me.x) as f32 / sight as f32;
                    o[k + 2] = (q.y - me.y) as f32 / sight as f32;
                }
                k += 3;
            }
        }
        for a in 0..self.predators.len() {
            let me = self.predators[a];
            if !me.active {
                continue;
            }
            for (m, &(dx, dy)) in MOVES.iter().enumerate().skip(1) {
                let (x, y) = (me.x + dx, me.y + dy);
                self.core.avail[a * N_ACTIONS + m] = self.in_grid(x, y) && !self.live_prey_at(x, y);
            }
            self.core.avail[a * N_ACTIONS + CATCH] = self
                .prey
                .iter()
                .any(|p| p.active && (p.x - me.x).abs() + (p.y - me.y).abs() == 1);
        }
    }

    /// Each live prey steps to the neighbouring free cell farthest from the active predators
    /// (ties: stay, up, down, left, right), on odd timesteps only, so it can be cornered.
    fn move_prey(&mut self) {
        if self.core.timestep().is_multiple_of(2) {
            return;
        }
        for i in 0..self.prey.len() {
            let p = self.prey[i];
            if !p.active {
                continue;
            }
            let nearest = |x: i32, y: i32| {
                self.predators
                    .iter()
                    .filter(|q| q.active)
                    .map(|q| (q.x - x).abs() + (q.y - y).abs())
                    .min()
                    .unwrap_or(i32::MAX)
            };
            let mut best = (nearest(p.x, p.y), p.x, p.y);
            for &(dx, dy) in &MOVES[1..] {
                let (x, y) = (p.x + dx, p.y + dy);
                let free = self.in_grid(x, y)
                    && !self.live_prey_at(x, y)
                    && !self.predators.iter().any(|q| q.x == x && q.y == y);
                if free && nearest(x, y) > best.0 {
                    best = (nearest(x, y), x, y);
                }
            }
            self.prey[i].x = best.1;
            self.prey[i].y = best.2;
        }
    }
}

impl ResettableMultiAgentEnv for PredatorPrey {
    fn core(&self) -> &EnvCore {
        &self.core
    }

    fn reset(&mut self, seed: u64) -> Result<()> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let g = self.config.grid as i32;
        let mut cells: Vec<(i32, i32)> =
            Vec::with_capacity(self.config.predators + self.config.prey);
        while cells.len() < self.config.predators + self.config.prey {
            let c = (rng.random_range(0..g), rng.random_range(0..g));
            if !cells.contains(&c) {
                cells.push(c);
            }
        }
        let piece = |&(x, y): &(i32, i32)| Piece { x, y, active: true };
        self.predators = cells[..self.config.predators].iter().map(piece).collect();
        self.prey = cells[self.config.predators..].iter().map(piece).collect();
        self.core.start(0, false);
        self.refresh_views();
        Ok(())
    }

    fn step(&mut self, actions: &[usize]) -> Result<StepResult> {
        self.core.begin_step(actions)?;
        let mut caught = 0;
        for i in 0..self.prey.len() {
            let p = self.prey[i];
            if !p.active {
                continue;
            }
            self.catchers.clear();
            for (a, q) in self.predators.iter().enumerate() {
                if q.active && actions[a] == CATCH && (q.x - p.x).abs() + (q.y - p.y).abs() == 1 {
                    self.catchers.push(a);
                }
            }
            if self.catchers.len() >= CATCHERS {
                self.prey[i].active = false;
                caught += 1;
                for &a in &self.catchers {
                    self.predators[a].active = false;
                }
            }
        }
        for (a, &action) in actions.iter().enumerate() {
            if self.predators[a].active && (1..CATCH).contains(&action) {
                let (dx, dy) = MOVES[action];
                self.predators[a].x += dx;
                self.predators[a].y += dy;
            }
        }
        // Fleeing changes no flags, so the outcome is known before the prey move.
        let prey_left = self.prey.iter().filter(|p| p.active).count();
        let hunters = self.predators.iter().filter(|p| p.active).count();
        let won = prey_left == 0;
        let mut result = self.core.end_step(won || hunters < CATCHERS);
        self.move_prey();
        self.refresh_views();
        result.reward = caught as f32 * 20.0 / self.config.prey as f32;
        result.won = won;
        result.metrics.set("prey_left", prey_left as f64);
        Ok(result)
    }

    fn agent_alive(&self, agent: usize) -> bool {
        self.predators.get(agent).is_some_and(|p| p.active)
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities {
            deterministic_transitions: true,
            render: true,
        }
    }

    fn reset_support(&mut self) -> Option<&mut dyn ResetSupport> {
        Some(self)
    }

    fn metric_names(&self) -> &[&'static str] {
        &["prey_left"]
    }

    /// `prey_left`: live prey. `prey_distance`: the mean, over active predators, of the
    /// Euclidean distance to the nearest live prey, in the state's normalised units (the grid
    /// spans [0, 1]); unset when no predator is active or no prey is left.
    fn state_summary_names(&self) -> &[&'static str] {
        &["prey_left", "prey_distance"]
    }

    fn state_summary(&self, state: &[f32]) -> Metrics {
        summarise(state, self.config.predators, self.config.prey)
    }

    fn render_svg(&self) -> Option<String> {
        let cell = 40;
        let g = self.config.grid;
        let mut svg = format!(
            "<svg xmlns='http://www.w3.org/2000/svg' width='{w}' height='{w}'><rect width='{w}' height='{w}' fill='#f4f1ea'/>",
            w = cell * g
        );
        let mut disc = |p: &Piece, colour: &str| {
            let opacity = if p.active { 1.0 } else { 0.25 };
            let cx = p.x as usize * cell + cell / 2;
            let cy = (g - 1 - p.y as usize) * cell + cell / 2;
            svg.push_str(&format!(
                "<circle cx='{cx}' cy='{cy}' r='{}' fill='{colour}' fill-opacity='{opacity}'/>",
                cell / 3
            ));
        };
        self.predators.iter().for_each(|p| disc(p, "#c0392b"));
        self.prey.iter().for_each(|p| disc(p, "#27ae60"));
        svg.push_str("</svg>");
        Some(svg)
    }
}

/// [`PredatorPrey::state_summary`] of a state laid out for `predators` and `prey` (an empty
/// summary for any other length). Imagined values are read as the encoder would project them:
/// coordinates clamped to [0, 1] (unsnapped), `active` from 0.5; a piece with a non-finite
/// coordinate is left out of the distance.
fn summarise(state: &[f32], predators: usize, prey: usize) -> Metrics {
    let mut summary = Metrics::default();
    if state.len() != 3 * (predators + prey) {
        return summary;
    }
    // (x, y) of piece `i` if it is active and placed.
    let piece = |i: usize| {
        let (x, y, active) = (state[3 * i], state[3 * i + 1], state[3 * i + 2]);
        (active >= 0.5).then_some((x, y))
    };
    let placed = |&(x, y): &(f32, f32)| x.is_finite() && y.is_finite();
    let clamp = |(x, y): (f32, f32)| (x.clamp(0.0, 1.0), y.clamp(0.0, 1.0));
    let live_prey: Vec<Option<(f32, f32)>> = (predators..predators + prey).map(piece).collect();
    let left = live_prey.iter().flatten().count();
    summary.set("prey_left", left as f64);
    let targets: Vec<(f32, f32)> = live_prey
        .into_iter()
        .flatten()
        .filter(placed)
        .map(clamp)
        .collect();
    let (mut sum, mut n) = (0.0f64, 0u32);
    for (px, py) in (0..predators).filter_map(piece).filter(placed).map(clamp) {
        let nearest = targets
            .iter()
            .map(|&(x, y)| f64::from(((x - px).powi(2) + (y - py).powi(2)).sqrt()))
            .fold(f64::INFINITY, f64::min);
        if nearest.is_finite() {
            sum += nearest;
            n += 1;
        }
    }
    if n > 0 {
        summary.set("prey_distance", sum / f64::from(n));
    }
    summary
}

impl ResetSupport for PredatorPrey {
    fn fidelity(&self) -> Fidelity {
        Fidelity::Exact { tolerance: 0.0 }
    }

    fn encoder(&self) -> &dyn StateResetEncoder {
        &self.encoder
    }

    fn reset_to(&mut self, target: &ResetTarget) -> Result<()> {
        self.core.check_target(target)?;
        // Re-decoding guards against hand-made targets that skipped the encoder.
        let checked = self.encoder.decode(&target.values)?;
        let (preds, prey) = split_pieces(
            &checked.target.values,
            self.config.predators,
            self.config.prey,
            self.config.grid,
        );
        self.predators = preds;
        self.prey = prey;
        let hunters = self.predators.iter().filter(|p| p.active).count();
        let over = self.prey.iter().all(|p| !p.active) || hunters < CATCHERS;
        self.core.start(target.timestep, over);
        self.refresh_views();
        Ok(())
    }
}

#[cfg(test)]
mod tests;
