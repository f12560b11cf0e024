//! GC-policy, the paper's goal-conditioned returning baseline (`[iie] returning = "gc_policy"`,
//! appendix "For GC-policy"): instead of `reset_to`, a goal-conditioned policy walks the agents
//! from s0 to a goal drawn from an archive of the top-influence states
//! ([`iie_framework::iie::GoalArchive`]), in the real env; the exploring policy then takes over
//! ([`iie_framework::iie::Start::Walk`]).
//!
//! The policy is behaviour cloning with hindsight goals: every stored segment (a real
//! trajectory from s0 to a selected end state) is a successful trail to its end state, so each
//! of its steps is labelled with the prompt of that end state, and the policy maximises
//! `log pi(a_i | s, P, i)`. The prompt at step t is the segment's prompt moved along the real
//! rewards (T - t, R - return so far, I), computed by the framework's
//! [`segment_prompt_features`](iie_framework::iie::segment_prompt_features) (see
//! [`crate::iie::hindsight`]), which is also what the walk's [`PromptCursor`] produces, so
//! training and walking see the same goal features. One network is shared by the agents: its
//! input is the global state, the three prompt features and the agent's one-hot id; hidden
//! layers {256, 128} with ReLU; one logit per env action, masked by the available actions
//! (in the loss too, so it is the likelihood of the policy that acts). Adam, lr 5e-4, one step
//! of 256 transitions (each gives one row per agent) per env step.

use std::path::Path;

use rand::{Rng, RngCore};
use serde::{Deserialize, Serialize};
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

use iie_framework::episode::EpisodeShape;
use iie_framework::iie::diagnostics::rms_diff;
use iie_framework::iie::{
    DemoStore, GoalArchive, InfluenceScale, Prompt, PromptAblation, PromptCursor, PromptSpace,
    Segment,
};

use crate::error::{ModelError, Result};
use crate::iie::config::ActionChoice;
pub use crate::iie::hindsight::{sample_transitions, Transitions};
use crate::iie::state_generator::{load_json, save_json};
use crate::optim::{load_network, save_network, Optimizer, Params, Rule};
use crate::validate::{invalid, Validate};

/// `[iie.gc_policy]`: the appendix's sizes; the walk cap and action choice are ours.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GcPolicyConfig {
    pub hidden: Vec<usize>,
    pub lr: f64,
    /// Transitions per gradient step (one step per env step).
    pub batch_size: usize,
    /// Goals the archive keeps (the top-influence segment end states).
    pub archive: usize,
    /// The walk takes at most `floor(f * E_max)` steps (and at most `E_max - 1`); only goals
    /// with a timestep-to-go within it are drawn.
    pub max_walk_fraction: f64,
    /// `sample` (default: the cloned behaviour was stochastic, and independent per-agent
    /// argmaxes can lock the team into a loop) or `greedy`.
    pub action_choice: ActionChoice,
}

impl Default for GcPolicyConfig {
    fn default() -> Self {
        Self {
            hidden: vec![256, 128],
            lr: 5e-4,
            batch_size: 256,
            archive: 128,
            max_walk_fraction: 1.0,
            action_choice: ActionChoice::Sample,
        }
    }
}

impl Validate for GcPolicyConfig {
    fn validate(&self) -> Result<()> {
        let bad = |field: &str, reason: String| invalid(&format!("iie.gc_policy.{field}"), &reason);
        if self.hidden.is_empty() {
            return bad("hidden", "must list at least one hidden size".into());
        }
        if let Some(h) = self.hidden.iter().find(|&&h| !(1..=65_536).contains(&h)) {
            return bad("hidden", format!("hidden size {h} must be in 1..=65536"));
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return bad("lr", format!("{} must be a finite number > 0", self.lr));
        }
        for (name, v, max) in [
            ("batch_size", self.batch_size, 1 << 20),
            ("archive", self.archive, 1 << 20),
        ] {
            if !(1..=max).contains(&v) {
                return bad(name, format!("{v} must be in 1..={max}"));
            }
        }
        let f = self.max_walk_fraction;
        if !(f > 0.0 && f <= 1.0) {
            return bad(
                "max_walk_fraction",
                format!("{f} must be in (0, 1]: the share of the episode limit a walk may take"),
            );
        }
        Ok(())
    }
}

/// The metric columns a `gc_policy` run adds: the interval's mean cross-entropy, the run's
/// gradient steps and the env steps that came before any stored transition (together: every
/// training env step), the archive's size, and the interval's mean walk length and RMS
/// distance from the reached state to the archived goal state.
pub const GC_POLICY_COLUMNS: [&str; 6] = [
    "iie_gc_loss",
    "iie_gc_grad_steps",
    "iie_gc_skipped_steps",
    "iie_gc_archive_size",
    "iie_gc_walk_len",
    "iie_gc_goal_error",
];

/// Sums since the last logged row, and the walk diagnostics (checkpointed).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
struct GcWindow {
    steps: u64,
    loss: f64,
    walks: u64,
    walk_steps: u64,
    goal_error: f64,
}

/// What a checkpoint holds besides the network.
#[derive(Debug, Serialize, Deserialize)]
struct GcSaved {
    window: GcWindow,
    archive: GoalArchive,
    grad_steps: u64,
    skipped_steps: u64,
}

pub struct GcPolicy {
    pub config: GcPolicyConfig,
    shape: EpisodeShape,
    space: PromptSpace,
    ablation: PromptAblation,
    vs: nn::VarStore,
    opt: Optimizer,
    hidden: Vec<nn::Linear>,
    output: nn::Linear,
    pub archive: GoalArchive,
    /// Gradient steps taken, and env steps that came before the store had any transition.
    pub grad_steps: u64,
    pub skipped_steps: u64,
    window: GcWindow,
    /// The state of the goal being walked to (for the goal error).
    walking: Option<Vec<f32>>,
}

impl std::fmt::Debug for GcPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GcPolicy")
            .field("config", &self.config)
            .field("archive", &self.archive.len())
            .field("grad_steps", &self.grad_steps)
            .finish_non_exhaustive()
    }
}

impl GcPolicy {
    pub fn new(
        shape: EpisodeShape,
        space: PromptSpace,
        ablation: PromptAblation,
        config: GcPolicyConfig,
        device: Device,
    ) -> std::result::Result<Self, String> {
        config.validate().map_err(|e| e.to_string())?;
        if shape.n_agents == 0 || shape.n_actions == 0 {
            return Err("GC-policy needs at least one agent and one action".into());
        }
        let vs = nn::VarStore::new(device);
        let mut width = (shape.state_dim + 3 + shape.n_agents) as i64;
        let mut hidden = Vec::new();
        for (i, &h) in config.hidden.iter().enumerate() {
            hidden.push(crate::init::linear(
                vs.root() / format!("hidden{i}"),
                width,
                h as i64,
            ));
            width = h as i64;
        }
        let output = crate::init::linear(vs.root() / "output", width, shape.n_actions as i64);
        let opt = Optimizer::new(&vs, Params::InCreationOrder, Rule::ADAM, config.lr);
        Ok(Self {
            archive: GoalArchive::new(config.archive),
            config,
            shape,
            space,
            ablation,
            vs,
            opt,
            hidden,
            output,
            grad_steps: 0,
            skipped_steps: 0,
            window: GcWindow::default(),
            walking: None,
        })
    }

    /// The longest walk: `floor(f * E_max)`, at most `E_max - 1` (one step is left to explore).
    pub fn walk_cap(&self) -> usize {
        let e = self.space.max_timestep;
        ((self.config.max_walk_fraction * e as f64).floor() as usize).min(e.saturating_sub(1))
    }

    /// One row per (transition, agent): state ++ goal features ++ agent one-hot, `[B * N, in]`.
    pub fn inputs(&self, states: &[f32], goals: &[[f32; 3]]) -> Tensor {
        let (n, s) = (self.shape.n_agents, self.shape.state_dim);
        let width = s + 3 + n;
        let mut x = Vec::with_capacity(goals.len() * n * width);
        for (b, goal) in goals.iter().enumerate() {
            for i in 0..n {
                x.extend_from_slice(&states[b * s..(b + 1) * s]);
                x.extend_from_slice(goal);
                x.extend((0..n).map(|j| if i == j { 1.0 } else { 0.0 }));
            }
        }
        Tensor::from_slice(&x)
            .to_device(self.vs.device())
            .view([(goals.len() * n) as i64, width as i64])
    }

    /// Raw logits, `[rows, n_actions]`.
    pub fn logits(&self, x: &Tensor) -> Tensor {
        let h = self
            .hidden
            .iter()
            .fold(x.shallow_clone(), |h, l| l.forward(&h).relu());
        self.output.forward(&h)
    }

    /// Mean cross-entropy of the taken actions under the availability-masked softmax.
    pub fn loss(&self, t: &Transitions) -> Tensor {
        let dev = self.vs.device();
        let a = self.shape.n_actions as i64;
        let logits = self.logits(&self.inputs(&t.states, &t.goals));
        let unavailable = Tensor::from_slice(&t.avail)
            .to_device(dev)
            .view([-1, a])
            .le(0.5);
        // A large finite fill, not -inf: a row with nothing available stays finite.
        let log_p = logits
            .masked_fill(&unavailable, -1e9)
            .log_softmax(-1, Kind::Float);
        let actions = Tensor::from_slice(&t.actions).to_device(dev).view([-1, 1]);
        -log_p.gather(1, &actions, false).mean(Kind::Float)
    }

    /// One Adam step on `t`; the loss before it.
    pub fn step(&mut self, t: &Transitions) -> f64 {
        let loss = self.loss(t);
        self.opt.backward_step(&loss, None);
        let value = f64::try_from(&loss).unwrap_or(f64::NAN);
        self.grad_steps += 1;
        self.window.steps += 1;
        self.window.loss += value;
        value
    }

    /// One gradient step per env step in `env_steps` (the paper's schedule), each on a fresh
    /// batch from `store`; steps before the store has a transition are counted and skipped.
    pub fn train_env_steps(
        &mut self,
        env_steps: usize,
        store: &DemoStore,
        scale: &InfluenceScale,
        rng: &mut dyn RngCore,
    ) -> Result<()> {
        if store.segments().iter().all(|s| s.episode.is_empty()) {
            self.skipped_steps += env_steps as u64;
            return Ok(());
        }
        let (space, ablation, batch) = (self.space, self.ablation, self.config.batch_size);
        for _ in 0..env_steps {
            let Some(t) = sample_transitions(store, scale, &space, &ablation, batch, rng) else {
                break;
            };
            let loss = self.step(&t);
            if !loss.is_finite() {
                return Err(ModelError::NonFiniteIie(format!(
                    "the GC-policy's cross-entropy ({loss}; lower [iie.gc_policy] lr)"
                )));
            }
        }
        Ok(())
    }

    /// Offers the segments' end states to the archive, ranked by their raw end influence.
    pub fn offer(&mut self, segments: &[Segment]) {
        for s in segments.iter().filter(|s| !s.episode.is_empty()) {
            let end = s.episode.state_at(s.episode.len());
            self.archive.offer(end, s.prompt, s.end_influence);
        }
    }

    /// A goal drawn uniformly among the archived ones a walk can reach, its influence level
    /// recomputed against `store`; `None` when there is none.
    pub fn choose_goal(
        &mut self,
        store: &DemoStore,
        scale: &InfluenceScale,
        rng: &mut dyn RngCore,
    ) -> Option<Prompt> {
        let reachable = self.archive.reachable(self.walk_cap());
        if reachable.is_empty() {
            return None;
        }
        let g = &self.archive.goals()[reachable[rng.random_range(0..reachable.len())]];
        self.walking = Some(g.state.clone());
        Some(Prompt {
            influence: store.influence_level(g.influence, scale),
            ..g.prompt
        })
    }

    /// Each agent's action at `state` towards the goal `cursor` tracks, among those `avail`
    /// allows; an agent with none available, or non-finite logits, is an error.
    pub fn act(
        &self,
        cursor: &PromptCursor,
        state: &[f32],
        avail: &[bool],
        rng: &mut dyn RngCore,
        actions: &mut [usize],
    ) -> std::result::Result<(), String> {
        let (n, a) = (self.shape.n_agents, self.shape.n_actions);
        if state.len() != self.shape.state_dim || avail.len() != n * a || actions.len() != n {
            return Err(format!(
                "GC-policy got a state of {} features, {} availability flags and {} actions \
                 for {n} agents of {a} actions and a {}-feature state",
                state.len(),
                avail.len(),
                actions.len(),
                self.shape.state_dim
            ));
        }
        let goal = cursor.features(&self.space, &self.ablation);
        let logits =
            tch::no_grad(|| crate::tensors::to_vec(&self.logits(&self.inputs(state, &[goal]))));
        for (i, u) in actions.iter_mut().enumerate() {
            let row = &logits[i * a..(i + 1) * a];
            let mask = &avail[i * a..(i + 1) * a];
            if let Some(v) = row.iter().find(|v| !v.is_finite()) {
                return Err(format!("GC-policy logit {v} for agent {i}"));
            }
            let allowed: Vec<usize> = (0..a).filter(|&k| mask[k]).collect();
            let best = allowed
                .iter()
                .copied()
                .max_by(|&x, &y| row[x].total_cmp(&row[y]).then(y.cmp(&x)))
                .ok_or_else(|| format!("agent {i} has no available action"))?;
            *u = match self.config.action_choice {
                ActionChoice::Greedy => best,
                ActionChoice::Sample => {
                    let top = row[best];
                    let w: Vec<f64> = allowed
                        .iter()
                        .map(|&k| f64::from(row[k] - top).exp())
                        .collect();
                    let mut x = rng.random::<f64>() * w.iter().sum::<f64>();
                    let mut pick = *allowed.last().unwrap_or(&best);
                    for (&k, &wk) in allowed.iter().zip(&w) {
                        if x < wk {
                            pick = k;
                            break;
                        }
                        x -= wk;
                    }
                    pick
                }
            };
        }
        Ok(())
    }

    /// Records a finished walk: its length and how far (RMS per feature) it ended from the
    /// archived goal state.
    pub fn walk_ended(&mut self, state: &[f32], steps: usize) {
        let w = &mut self.window;
        w.walks += 1;
        w.walk_steps += steps as u64;
        if let Some(goal) = self.walking.take() {
            w.goal_error += rms_diff(state, &goal);
        }
    }

    /// [`GC_POLICY_COLUMNS`]' values over the interval (a new one starts).
    pub fn take_row(&mut self) -> Vec<f64> {
        let w = std::mem::take(&mut self.window);
        let per = |v: f64, n: u64| if n == 0 { f64::NAN } else { v / n as f64 };
        vec![
            per(w.loss, w.steps),
            self.grad_steps as f64,
            self.skipped_steps as f64,
            self.archive.len() as f64,
            per(w.walk_steps as f64, w.walks),
            per(w.goal_error, w.walks),
        ]
    }

    /// Writes the network and Adam state (`<name>.ot`, `<name>_opt.ot`) and the archive,
    /// counters and logging window (`<name>_window.json`).
    pub fn save(&self, dir: &Path, name: &str) -> Result<()> {
        save_network(&self.vs, &self.opt, dir, name)?;
        let saved = GcSaved {
            window: self.window,
            archive: self.archive.clone(),
            grad_steps: self.grad_steps,
            skipped_steps: self.skipped_steps,
        };
        save_json(&saved, dir, name)
    }

    /// Restores what [`save`](Self::save) wrote; the archive is checked against the env.
    pub fn load(&mut self, dir: &Path, name: &str) -> Result<()> {
        load_network(&mut self.vs, &mut self.opt, dir, name)?;
        let saved: GcSaved = load_json(dir, name)?;
        saved
            .archive
            .check(self.shape.state_dim)
            .map_err(|m| ModelError::Checkpoint {
                path: dir
                    .join(format!("{name}_window.json"))
                    .display()
                    .to_string(),
                reason: format!("GC-policy archive: {m}; resume from an earlier checkpoint"),
            })?;
        self.window = saved.window;
        self.archive = saved.archive;
        self.grad_steps = saved.grad_steps;
        self.skipped_steps = saved.skipped_steps;
        self.walking = None;
        Ok(())
    }
}

#[cfg(test)]
#[path = "gc_policy_tests.rs"]
mod tests;
