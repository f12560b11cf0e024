//! The learner's recipe tables, `[algorithm]`, `[model]` and `[replay]`, with pymarl's QMIX
//! defaults (the WQMIX reference's for the weighted variants' central networks, pymarl2's
//! `qplex.yaml` for QPLEX's mixer).

use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};
use crate::validate::{invalid, Validate};

/// `kind = "qmix" | "vdn" | "cw_qmix" | "ow_qmix" | "qplex" | "mappo" | "ippo"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AlgorithmKind {
    Qmix,
    Vdn,
    /// Centrally-weighted QMIX (Rashid et al. 2020).
    CwQmix,
    /// Optimistically-weighted QMIX (Rashid et al. 2020).
    OwQmix,
    /// QPLEX's duplex dueling mixer (Wang et al. 2021), as pymarl2's `dmaq_qatten`.
    Qplex,
    /// PPO with a centralised critic on the global state (Yu et al. 2022), see [`crate::ppo`].
    Mappo,
    /// PPO with each agent's critic on its own observation, see [`crate::ppo`].
    Ippo,
}

impl AlgorithmKind {
    pub const ALL: [&'static str; 7] = [
        "qmix", "vdn", "cw_qmix", "ow_qmix", "qplex", "mappo", "ippo",
    ];

    /// The recipe's name for it (`[algorithm] kind`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Qmix => "qmix",
            Self::Vdn => "vdn",
            Self::CwQmix => "cw_qmix",
            Self::OwQmix => "ow_qmix",
            Self::Qplex => "qplex",
            Self::Mappo => "mappo",
            Self::Ippo => "ippo",
        }
    }

    /// The kind a recipe names, if any.
    pub fn from_name(name: &str) -> Option<Self> {
        [
            Self::Qmix,
            Self::Vdn,
            Self::CwQmix,
            Self::OwQmix,
            Self::Qplex,
            Self::Mappo,
            Self::Ippo,
        ]
        .into_iter()
        .find(|k| k.name() == name)
    }

    /// On-policy actor-critic (MAPPO / IPPO): trains on each round's fresh episodes, no replay.
    pub fn is_on_policy(self) -> bool {
        matches!(self, Self::Mappo | Self::Ippo)
    }

    /// Weighted QMIX: a QMIX learner plus an unrestricted central Q-hat* that builds its targets.
    pub fn is_weighted(self) -> bool {
        matches!(self, Self::CwQmix | Self::OwQmix)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OptimizerKind {
    Rmsprop,
    Adam,
}

/// How TD targets are built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetKind {
    OneStep,
    TdLambda,
}

/// What a transition that ends an episode at its step limit (truncated, not terminated)
/// bootstraps from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Truncation {
    /// From the target Q of the state the limit cut at, as pymarl does (`terminated` is false
    /// at the episode limit): right when the value can tell how much time is left.
    #[default]
    Bootstrap,
    /// From 0, as if the episode had terminated. Why offer it: the agents' and mixer's inputs
    /// carry no timestep, so a position where nothing happens until the limit is valued at a
    /// bootstrapped Q that decays only slowly; a run that learns to stall out of reach of the
    /// built-in AI is never told that stalling is worth 0 (`results/stall_probe/`).
    Terminal,
}

/// Where the networks live.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DeviceSetting {
    #[default]
    Cpu,
    Cuda,
}

impl DeviceSetting {
    pub fn to_tch(self) -> Result<tch::Device> {
        match self {
            Self::Cpu => Ok(tch::Device::Cpu),
            Self::Cuda if tch::Cuda::is_available() => Ok(tch::Device::Cuda(0)),
            Self::Cuda => Err(ModelError::CudaUnavailable),
        }
    }
}

/// Linear epsilon decay from `start` to `finish` over `anneal_steps` env steps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EpsilonSchedule {
    pub start: f64,
    pub finish: f64,
    pub anneal_steps: u64,
}

impl Default for EpsilonSchedule {
    fn default() -> Self {
        Self {
            start: 1.0,
            finish: 0.05,
            anneal_steps: 50_000,
        }
    }
}

impl EpsilonSchedule {
    pub fn at(&self, t_env: u64) -> f64 {
        if self.anneal_steps == 0 {
            return self.finish;
        }
        let frac = (t_env as f64 / self.anneal_steps as f64).min(1.0);
        self.start + (self.finish - self.start) * frac
    }
}

/// `[algorithm]`: which learner and how it learns (BenchMARL's algorithm config). Network
/// sizes are in [`ModelConfig`] (`[model]`), replay in [`ReplaySettings`] (`[replay]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlgorithmConfig {
    pub kind: AlgorithmKind,
    #[serde(default = "d::gamma")]
    pub gamma: f64,
    #[serde(default = "d::lr")]
    pub lr: f64,
    #[serde(default = "d::optimizer")]
    pub optimizer: OptimizerKind,
    #[serde(default = "d::rms_alpha")]
    pub rms_alpha: f64,
    #[serde(default = "d::rms_eps")]
    pub rms_eps: f64,
    #[serde(default = "d::grad_clip")]
    pub grad_clip: f64,
    /// Episodes between hard copies of the online networks into the targets.
    #[serde(default = "d::target_update")]
    pub target_update_episodes: u64,
    #[serde(default = "d::targets")]
    pub targets: TargetKind,
    /// Used when `targets = "td_lambda"`.
    #[serde(default = "d::lambda")]
    pub td_lambda: f64,
    #[serde(default = "d::yes")]
    pub double_q: bool,
    /// What the last transition of an episode cut at its step limit bootstraps from.
    #[serde(default)]
    pub truncation: Truncation,
    #[serde(default)]
    pub epsilon: EpsilonSchedule,
    /// Weighted QMIX's alpha (the reference's `w`): the weight of the TD errors its weighting
    /// discounts. 0.5 is the IIE paper's value; the WQMIX code's yaml ships 0.1.
    #[serde(default = "d::wqmix_alpha")]
    pub wqmix_alpha: f64,
    /// `[algorithm.ppo]`: MAPPO / IPPO's settings; only for those kinds (filled with the
    /// defaults by [`AlgorithmConfig::resolve`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ppo: Option<crate::ppo::PpoSettings>,
}

/// `[model]`: the networks' sizes and how the GRU runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelConfig {
    pub rnn_hidden: i64,
    pub mixing_embed: i64,
    pub hypernet_embed: i64,
    /// Run the GRU over whole sequences in one op (false: pymarl's per-step loop, for benches).
    pub fused_gru: bool,
    /// GRU width of weighted QMIX's central agent network (the reference's
    /// `central_rnn_hidden_dim`).
    pub central_rnn_hidden: i64,
    /// Width of weighted QMIX's feed-forward central mixer (`central_mixing_embed_dim`).
    pub central_mixing_embed: i64,
    /// Layers (1, 2 or 3) of each of QPLEX's attention extractors (`adv_hypernet_layers`).
    pub qplex_adv_hypernet_layers: i64,
    /// Hidden width of those extractors (`adv_hypernet_embed`).
    pub qplex_adv_hypernet_embed: i64,
    /// Attention heads of QPLEX's advantage weights lambda (`num_kernel`).
    pub qplex_num_kernel: i64,
    /// Transform each Q_i and V_i by w_i(s) * x + b_i(s) before mixing (`weighted_head`).
    pub qplex_weighted_head: bool,
    /// Q_tot = sum Q_i + sum (lambda_i - 1) A_i (true) or sum Q_i + sum lambda_i A_i
    /// (`is_minus_one`).
    pub qplex_is_minus_one: bool,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self {
            rnn_hidden: 64,
            mixing_embed: 32,
            hypernet_embed: 64,
            fused_gru: true,
            central_rnn_hidden: 64,
            central_mixing_embed: 256,
            // pymarl2's qplex.yaml; the QPLEX authors' qplex_sc2.yaml has 1 layer, also 4 heads.
            qplex_adv_hypernet_layers: 2,
            qplex_adv_hypernet_embed: 64,
            qplex_num_kernel: 4,
            qplex_weighted_head: true,
            qplex_is_minus_one: true,
        }
    }
}

/// `[replay]`: the episode buffer the learner samples from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReplaySettings {
    /// Episodes kept in replay.
    pub buffer_size: usize,
    /// Episodes per update.
    pub batch_size: usize,
    /// Include the replay buffer in checkpoints, so a resumed run is the same run.
    pub save_replay: bool,
}

impl Default for ReplaySettings {
    fn default() -> Self {
        Self {
            buffer_size: 5000,
            batch_size: 32,
            save_replay: true,
        }
    }
}

impl ReplaySettings {
    /// The framework buffer's sizes.
    pub fn buffer(&self) -> iie_framework::replay::ReplayConfig {
        iie_framework::replay::ReplayConfig {
            capacity: self.buffer_size,
            batch_size: self.batch_size,
        }
    }
}

/// What a [`Learner`](crate::learner::Learner) is built from: `[algorithm]`, `[model]` and the
/// batch size from `[replay]` (it sizes the memory check).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearnerConfig {
    pub algorithm: AlgorithmConfig,
    pub model: ModelConfig,
    pub batch_size: usize,
}

mod d {
    use super::*;
    pub fn gamma() -> f64 {
        0.99
    }
    pub fn lr() -> f64 {
        5e-4
    }
    pub fn optimizer() -> OptimizerKind {
        OptimizerKind::Rmsprop
    }
    pub fn rms_alpha() -> f64 {
        0.99
    }
    pub fn rms_eps() -> f64 {
        1e-5
    }
    pub fn grad_clip() -> f64 {
        10.0
    }
    pub fn target_update() -> u64 {
        200
    }
    pub fn targets() -> TargetKind {
        TargetKind::OneStep
    }
    pub fn lambda() -> f64 {
        0.6
    }
    pub fn yes() -> bool {
        true
    }
    pub fn wqmix_alpha() -> f64 {
        0.5
    }
}

impl AlgorithmConfig {
    /// The defaults for `kind`.
    pub fn new(kind: AlgorithmKind) -> Self {
        Self {
            kind,
            gamma: d::gamma(),
            lr: d::lr(),
            optimizer: d::optimizer(),
            rms_alpha: d::rms_alpha(),
            rms_eps: d::rms_eps(),
            grad_clip: d::grad_clip(),
            target_update_episodes: d::target_update(),
            targets: d::targets(),
            td_lambda: d::lambda(),
            double_q: true,
            truncation: Truncation::default(),
            epsilon: EpsilonSchedule::default(),
            wqmix_alpha: d::wqmix_alpha(),
            ppo: kind.is_on_policy().then(crate::ppo::PpoSettings::default),
        }
    }

    /// Fills what the kind implies but a recipe may leave out (PPO's defaults), so the
    /// resolved recipe names every setting the run used.
    pub fn resolve(&mut self) {
        if self.kind.is_on_policy() && self.ppo.is_none() {
            self.ppo = Some(crate::ppo::PpoSettings::default());
        }
    }
}

impl LearnerConfig {
    /// The defaults for `kind`.
    pub fn new(kind: AlgorithmKind) -> Self {
        Self {
            algorithm: AlgorithmConfig::new(kind),
            model: ModelConfig::default(),
            batch_size: ReplaySettings::default().batch_size,
        }
    }
}

impl Validate for AlgorithmConfig {
    fn validate(&self) -> Result<()> {
        let bad = |field: &str, reason: &str| invalid(&format!("algorithm.{field}"), reason);
        // NaN fails every range test below, so each check is written as "not in the range".
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad("gamma", "must be in [0, 1]");
        }
        if !(0.0..=1.0).contains(&self.td_lambda) {
            return bad("td_lambda", "must be in [0, 1]");
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return bad("lr", "must be a finite number > 0 (pymarl: 0.0005)");
        }
        if !(self.grad_clip.is_finite() && self.grad_clip > 0.0) {
            return bad("grad_clip", "must be a finite number > 0 (pymarl: 10)");
        }
        if !(self.rms_eps.is_finite() && self.rms_eps > 0.0) {
            return bad("rms_eps", "must be a finite number > 0 (pymarl: 1e-5)");
        }
        if !(0.0..1.0).contains(&self.rms_alpha) {
            return bad("rms_alpha", "must be in [0, 1) (pymarl: 0.99)");
        }
        if self.target_update_episodes == 0 {
            return bad("target_update_episodes", "must be positive");
        }
        if !(0.0..=1.0).contains(&self.epsilon.start) || !(0.0..=1.0).contains(&self.epsilon.finish)
        {
            return bad("epsilon", "start and finish must be in [0, 1]");
        }
        if !(self.wqmix_alpha > 0.0 && self.wqmix_alpha <= 1.0) {
            return bad("wqmix_alpha", "must be in (0, 1] (the IIE paper: 0.5)");
        }
        // The reference's weighted learner has no other mode: its targets and CW's weights
        // are built at the online agents' greedy joint action.
        if self.kind.is_weighted() && !self.double_q {
            return bad("double_q", "must be true for cw_qmix and ow_qmix");
        }
        // pymarl2's QPLEX learner refuses to run without it ("Use Double Q").
        if self.kind == AlgorithmKind::Qplex && !self.double_q {
            return bad("double_q", "must be true for qplex");
        }
        crate::ppo::config::check_algorithm(self)
    }
}

impl Validate for ModelConfig {
    fn validate(&self) -> Result<()> {
        for (field, v) in [
            ("rnn_hidden", self.rnn_hidden),
            ("mixing_embed", self.mixing_embed),
            ("hypernet_embed", self.hypernet_embed),
            ("central_rnn_hidden", self.central_rnn_hidden),
            ("central_mixing_embed", self.central_mixing_embed),
            ("qplex_adv_hypernet_embed", self.qplex_adv_hypernet_embed),
        ] {
            if !(1..=MAX_WIDTH).contains(&v) {
                return invalid(
                    &format!("model.{field}"),
                    &format!("must be in 1..={MAX_WIDTH}"),
                );
            }
        }
        if !(1..=3).contains(&self.qplex_adv_hypernet_layers) {
            return invalid(
                "model.qplex_adv_hypernet_layers",
                "must be 1, 2 or 3 (pymarl2: 2)",
            );
        }
        if !(1..=MAX_HEADS).contains(&self.qplex_num_kernel) {
            return invalid(
                "model.qplex_num_kernel",
                &format!("must be in 1..={MAX_HEADS} (pymarl2: 4)"),
            );
        }
        Ok(())
    }
}

impl Validate for ReplaySettings {
    fn validate(&self) -> Result<()> {
        if self.batch_size == 0 || self.buffer_size < self.batch_size {
            return invalid(
                "replay.batch_size",
                "must be positive and at most replay.buffer_size",
            );
        }
        Ok(())
    }
}

impl Validate for LearnerConfig {
    fn validate(&self) -> Result<()> {
        self.algorithm.validate()?;
        self.model.validate()?;
        if self.batch_size == 0 {
            return invalid("replay.batch_size", "must be positive");
        }
        Ok(())
    }
}

/// Widest layer a recipe may ask for; wider ones cannot be trained on any one machine.
pub const MAX_WIDTH: i64 = 1 << 16;

/// Most attention heads QPLEX may ask for (both references use 4).
pub const MAX_HEADS: i64 = 1024;

impl LearnerConfig {
    /// Parameters of one copy of the agent and mixer networks for `shape` (weighted QMIX: and
    /// its central agent and mixer).
    pub fn parameter_count(&self, shape: &iie_framework::episode::EpisodeShape) -> u64 {
        let u = |v: usize| v as u64;
        let (a, n) = (u(shape.n_actions), u(shape.n_agents));
        let input = u(shape.obs_dim) + a + n;
        // fc1, the GRU's two weight matrices and biases, fc2.
        let rnn = |h: u64| input * h + h + 6 * h * h + 6 * h + h * a + a;
        let agent = rnn(self.model.rnn_hidden as u64);
        let (s, e, k) = (
            u(shape.state_dim),
            self.model.mixing_embed as u64,
            self.model.hypernet_embed as u64,
        );
        // hyper_w1 (2 layers), hyper_b1, hyper_w_final (2 layers), V (2 layers).
        let qmix =
            s * k + k + k * n * e + n * e + s * e + e + s * k + k + k * e + e + s * e + e + e + 1;
        let central = || {
            let c = self.model.central_mixing_embed as u64;
            // Four-layer net on [state, utilities], plus V (2 layers).
            let mixer = (s + n) * c + c + 2 * (c * c + c) + c + 1 + s * c + c + c + 1;
            rnn(self.model.central_rnn_hidden as u64) + mixer
        };
        match self.algorithm.kind {
            AlgorithmKind::Vdn => agent,
            AlgorithmKind::Qmix => agent + qmix,
            AlgorithmKind::CwQmix | AlgorithmKind::OwQmix => agent + qmix + central(),
            AlgorithmKind::Qplex => agent + self.qplex_parameters(s, n, a),
            AlgorithmKind::Mappo | AlgorithmKind::Ippo => {
                agent + crate::ppo::critic::parameter_count(self, shape)
            }
        }
    }

    /// QPLEX's mixer for `s` state features, `n` agents and `a` actions: w_i(s) and b_i(s)
    /// (two layers each), then per head the key, agent and action extractors.
    fn qplex_parameters(&self, s: u64, n: u64, a: u64) -> u64 {
        let m = &self.model;
        let k = m.hypernet_embed as u64;
        let head = 2 * (s * k + k + k * n + n);
        let e = m.qplex_adv_hypernet_embed as u64;
        let hidden = m.qplex_adv_hypernet_layers.saturating_sub(1) as u64;
        // An MLP from `i` to `o`: `hidden` layers of width e (the first from i, the others e x e).
        let mlp = |i: u64, o: u64| match hidden {
            0 => i * o + o,
            _ => i * e + e + (hidden - 1) * (e * e + e) + e * o + o,
        };
        let per_head = mlp(s, 1) + mlp(s, n) + mlp(s + n * a, n);
        head + m.qplex_num_kernel as u64 * per_head
    }

    /// Rough bytes a learner needs: online, target, gradient and two optimizer copies of the
    /// parameters, plus the GRU activations of one batch for the online and target passes.
    pub fn memory_estimate(&self, shape: &iie_framework::episode::EpisodeShape) -> u64 {
        let params = self.parameter_count(shape).saturating_mul(5 * 4);
        let mut hidden = self.model.rnn_hidden as u64;
        if self.algorithm.kind.is_weighted() {
            hidden = hidden.saturating_add(self.model.central_rnn_hidden as u64);
        }
        let activations = (self.batch_size as u64)
            .saturating_mul(shape.max_len as u64)
            .saturating_mul(shape.n_agents as u64)
            .saturating_mul(hidden)
            .saturating_mul(2 * 12 * 4);
        params.saturating_add(activations)
    }
}

#[cfg(test)]
#[path = "config_tests.rs"]
mod tests;
