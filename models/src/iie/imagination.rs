//! The imagination model: embeddings of every modality (Linear + LayerNorm, plus a learned
//! timestep embedding), the GPT trunk, heads for actions, rewards and next states, and an
//! observation/availability model q(o^a, avail^a | s_t, a) that sees only s_t.
//!
//! Next-token reading of the step `[s_t, o_t^1..o_t^n, P_t, u_t^1..u_t^n, r_t]`: the output at
//! P_t predicts u_t^1, at u_t^a predicts u_t^{a+1}, at u_t^n predicts r_t, and at r_t predicts
//! s_{t+1}. Observations are not predicted by the GPT: the paper's q(o^a_t | s_t) filters out
//! history. A learned agent embedding is added to observation and action tokens so the
//! position-free (timestep-only) encoding can tell agents apart.
//!
//! Availability: the model has no env masks at imagination time, so the observation model also
//! predicts each agent's available-action mask from s_t (trained with BCE on the recorded
//! masks). Imagined actions are drawn only among actions it predicts available (at t = 0 the
//! env's real mask is used); the prefix records these masks, which always include the action
//! taken.

use iie_framework::episode::EpisodeShape;
use iie_framework::iie::{PromptAblation, PromptSpace, Segment};
use std::path::Path;

use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

use crate::iie::config::ImaginationConfig;
use crate::iie::gpt::Gpt;
use crate::iie::layers::{Embed, Linear, NO_DECAY};
use crate::iie::tokens::SegmentBatch;
use crate::optim::{load_network, save_network, Optimizer, Params, Rule};
use crate::validate::Validate;

/// The loss terms of one batch (means over real steps).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ImaginationLosses {
    pub total: f64,
    pub state: f64,
    pub reward: f64,
    pub action: f64,
    pub obs: f64,
    pub avail: f64,
}

pub struct ImaginationModel {
    pub config: ImaginationConfig,
    pub shape: EpisodeShape,
    pub space: PromptSpace,
    pub ablation: PromptAblation,
    vs: nn::VarStore,
    opt: Optimizer,
    state_embed: Embed,
    obs_embed: Embed,
    prompt_embed: Embed,
    action_embed: Embed,
    reward_embed: Embed,
    timestep_embed: nn::Embedding,
    agent_embed: nn::Embedding,
    gpt: Gpt,
    action_head: Linear,
    reward_head: Linear,
    state_head: Linear,
    obs_model: nn::Sequential,
}

impl std::fmt::Debug for ImaginationModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ImaginationModel")
            .field("config", &self.config)
            .field("shape", &self.shape)
            .field("space", &self.space)
            .finish_non_exhaustive()
    }
}

impl ImaginationModel {
    /// Tokens per step: `2 n + 3`.
    pub fn tokens_per_step(&self) -> i64 {
        2 * self.shape.n_agents as i64 + 3
    }

    pub fn new(
        shape: EpisodeShape,
        space: PromptSpace,
        ablation: PromptAblation,
        config: ImaginationConfig,
        device: Device,
    ) -> Result<Self, String> {
        config.validate().map_err(|e| e.to_string())?;
        let vs = nn::VarStore::new(device);
        let root = vs.root();
        let d = config.embed;
        let (n, o, s, a) = (
            shape.n_agents,
            shape.obs_dim,
            shape.state_dim,
            shape.n_actions,
        );
        let no_decay = root.set_group(NO_DECAY);
        let emb_cfg = nn::EmbeddingConfig::default();
        let h = config.obs_hidden as i64;
        let obs_model = nn::seq()
            .add(crate::init::linear(&root / "obs1", (s + n) as i64, h))
            .add_fn(|x| x.relu())
            .add(crate::init::linear(&root / "obs2", h, h))
            .add_fn(|x| x.relu())
            .add(crate::init::linear(&root / "obs3", h, (o + a) as i64));
        let model_parts = (
            Embed::new(&(&root / "state"), s, d),
            Embed::new(&(&root / "obs"), o, d),
            Embed::new(&(&root / "prompt"), 3, d),
            Embed::new(&(&root / "action"), a, d),
            Embed::new(&(&root / "reward"), 1, d),
            nn::embedding(
                &no_decay / "timestep",
                space.max_timestep as i64 + 1,
                d as i64,
                emb_cfg,
            ),
            nn::embedding(&no_decay / "agent", n as i64, d as i64, emb_cfg),
            Gpt::new(
                &(&root / "gpt"),
                config.layers,
                d,
                config.heads,
                (config.dropout, config.attention_dropout),
            ),
            Linear::new(&(&root / "action_head"), d, a),
            Linear::new(&(&root / "reward_head"), d, 1),
            Linear::new(&(&root / "state_head"), d, s),
        );
        let rule = Rule::Adam {
            beta1: config.beta1,
            beta2: config.beta2,
            eps: 1e-8,
            weight_decay: config.weight_decay,
        };
        let opt = Optimizer::new(&vs, Params::InCreationOrder, rule, config.lr);
        Ok(Self {
            config,
            shape,
            space,
            ablation,
            opt,
            state_embed: model_parts.0,
            obs_embed: model_parts.1,
            prompt_embed: model_parts.2,
            action_embed: model_parts.3,
            reward_embed: model_parts.4,
            timestep_embed: model_parts.5,
            agent_embed: model_parts.6,
            gpt: model_parts.7,
            action_head: model_parts.8,
            reward_head: model_parts.9,
            state_head: model_parts.10,
            obs_model,
            vs,
        })
    }

    pub fn device(&self) -> Device {
        self.vs.device()
    }

    /// A second model with the same configuration and weights (fresh optimizer state): the
    /// training copy of [`GptTrainer`](crate::iie::trainer::GptTrainer).
    pub fn twin(&self) -> crate::error::Result<Self> {
        let mut twin = crate::seeding::with_torch_seed(0, || {
            Self::new(
                self.shape,
                self.space,
                self.ablation,
                self.config,
                self.device(),
            )
        })
        .map_err(|reason| crate::error::ModelError::Config {
            field: "iie.imagination".into(),
            reason,
        })?;
        twin.vs.copy(&self.vs)?;
        Ok(twin)
    }

    pub fn var_store(&self) -> &nn::VarStore {
        &self.vs
    }

    pub fn var_store_mut(&mut self) -> &mut nn::VarStore {
        &mut self.vs
    }

    fn agents(&self) -> Tensor {
        self.agent_embed.forward(&Tensor::arange(
            self.shape.n_agents as i64,
            (Kind::Int64, self.device()),
        ))
    }

    fn time(&self, timesteps: &Tensor) -> Tensor {
        self.timestep_embed.forward(timesteps).unsqueeze(-2)
    }

    /// `[B, L, S]` -> `[B, L, 1, D]` (no timestep yet).
    pub(crate) fn state_tokens(&self, states: &Tensor) -> Tensor {
        self.state_embed.forward(states).unsqueeze(-2)
    }

    /// `[B, L, N, O]` -> `[B, L, N, D]`.
    pub(crate) fn obs_tokens(&self, obs: &Tensor) -> Tensor {
        self.obs_embed.forward(obs) + self.agents()
    }

    pub(crate) fn prompt_tokens(&self, prompts: &Tensor) -> Tensor {
        self.prompt_embed.forward(prompts).unsqueeze(-2)
    }

    /// Actions `[B, L, N]` int64 -> `[B, L, N, D]`.
    pub(crate) fn action_tokens(&self, actions: &Tensor) -> Tensor {
        let onehot = actions
            .one_hot(self.shape.n_actions as i64)
            .to_kind(Kind::Float);
        self.action_embed.forward(&onehot) + self.agents()
    }

    /// One agent's action token `[1, 1, D]`.
    pub(crate) fn single_action_token(&self, action: usize, agent: usize, timestep: i64) -> Tensor {
        let dev = self.device();
        let onehot = Tensor::zeros([1, 1, self.shape.n_actions as i64], (Kind::Float, dev));
        let _ = onehot.narrow(2, action as i64, 1).fill_(1.0);
        let agent = self
            .agent_embed
            .forward(&Tensor::from_slice(&[agent as i64]).to_device(dev));
        let t = self
            .timestep_embed
            .forward(&Tensor::from_slice(&[timestep]).to_device(dev));
        (self.action_embed.forward(&onehot) + agent + t).view([1, 1, -1])
    }

    pub(crate) fn reward_tokens(&self, rewards: &Tensor) -> Tensor {
        self.reward_embed.forward(rewards).unsqueeze(-2)
    }

    /// `[B, L, 2N+3, D]` for whole steps.
    fn step_tokens(
        &self,
        states: &Tensor,
        obs: &Tensor,
        prompts: &Tensor,
        actions: &Tensor,
        rewards: &Tensor,
        timesteps: &Tensor,
    ) -> Tensor {
        Tensor::cat(
            &[
                self.state_tokens(states),
                self.obs_tokens(obs),
                self.prompt_tokens(prompts),
                self.action_tokens(actions),
                self.reward_tokens(rewards),
            ],
            2,
        ) + self.time(timesteps)
    }

    /// The first `n + 2` tokens of a step, `[1, N+2, D]`: s_t, o_t^{1..n}, P_t.
    pub(crate) fn head_tokens(
        &self,
        state: &Tensor,
        obs: &Tensor,
        prompt: &Tensor,
        t: i64,
    ) -> Tensor {
        let ts = Tensor::from_slice(&[t])
            .to_device(self.device())
            .reshape([1, 1]);
        let x = Tensor::cat(
            &[
                self.state_tokens(&state.reshape([1, 1, -1])),
                self.obs_tokens(&obs.reshape([1, 1, self.shape.n_agents as i64, -1])),
                self.prompt_tokens(&prompt.reshape([1, 1, 3])),
            ],
            2,
        ) + self.time(&ts);
        x.reshape([1, -1, self.config.embed as i64])
    }

    /// A reward token `[1, 1, D]` (level units).
    pub(crate) fn single_reward_token(&self, reward_units: f32, t: i64) -> Tensor {
        let dev = self.device();
        let ts = Tensor::from_slice(&[t]).to_device(dev).reshape([1, 1]);
        let r = Tensor::from_slice(&[reward_units])
            .to_device(dev)
            .reshape([1, 1, 1]);
        (self.reward_tokens(&r) + self.time(&ts)).reshape([1, 1, -1])
    }

    /// Tokens of whole recorded steps of a segment, `[1, L * (2N+3), D]` (the demonstration).
    pub(crate) fn segment_tokens(&self, segment: &Segment) -> Option<Tensor> {
        if segment.episode.is_empty() {
            return None;
        }
        let b = SegmentBatch::new(&[segment], &self.space, &self.ablation, self.device());
        let x = self.step_tokens(
            &b.states,
            &b.obs,
            &b.prompts,
            &b.actions,
            &b.rewards,
            &b.timesteps,
        );
        Some(x.view([1, -1, self.config.embed as i64]))
    }

    pub(crate) fn gpt(&self) -> &Gpt {
        &self.gpt
    }

    pub(crate) fn action_logits(&self, h: &Tensor) -> Tensor {
        self.action_head.forward(h)
    }

    pub(crate) fn reward_of(&self, h: &Tensor) -> Tensor {
        self.reward_head.forward(h)
    }

    pub(crate) fn next_state_of(&self, h: &Tensor) -> Tensor {
        self.state_head.forward(h)
    }

    /// The observation/availability model: states `[X, S]` -> (obs `[X, N, O]`, avail logits
    /// `[X, N, A]`).
    pub fn observe(&self, states: &Tensor) -> (Tensor, Tensor) {
        let n = self.shape.n_agents as i64;
        let lead = states.size()[..states.dim() - 1].to_vec();
        let s = states.unsqueeze(-2).expand(
            [lead.clone(), vec![n, self.shape.state_dim as i64]].concat(),
            false,
        );
        let eye = Tensor::eye(n, (Kind::Float, self.device()));
        let eye = eye.expand([lead, vec![n, n]].concat(), false);
        let out = self.obs_model.forward(&Tensor::cat(&[s, eye], -1));
        let o = self.shape.obs_dim as i64;
        (
            out.narrow(-1, 0, o),
            out.narrow(-1, o, self.shape.n_actions as i64),
        )
    }

    /// All loss terms on a batch of segments (one whole-sequence causal pass).
    pub fn loss(&self, batch: &SegmentBatch, train: bool) -> (Tensor, ImaginationLosses) {
        let n = self.shape.n_agents as i64;
        let x = self.step_tokens(
            &batch.states,
            &batch.obs,
            &batch.prompts,
            &batch.actions,
            &batch.rewards,
            &batch.timesteps,
        );
        let (b, l, k, d) = (
            batch.batch,
            batch.steps,
            self.tokens_per_step(),
            self.config.embed as i64,
        );
        let h = self
            .gpt
            .forward(&x.view([b, l * k, d]), train)
            .view([b, l, k, d]);
        let mask = &batch.mask;
        let count = mask.sum(Kind::Float).clamp_min(1.0);
        let masked_mean = |per_step: Tensor| (per_step * mask).sum(Kind::Float) / &count;

        let logits = self.action_head.forward(&h.narrow(2, n + 1, n)); // [B, L, N, A]
        let nll = -logits
            .log_softmax(-1, Kind::Float)
            .gather(-1, &batch.actions.unsqueeze(-1), false)
            .squeeze_dim(-1)
            .mean_dim(-1, false, Kind::Float);
        let action = masked_mean(nll);
        let reward_pred = self.reward_head.forward(&h.select(2, 2 * n + 1)); // [B, L, 1]
        let reward = masked_mean((reward_pred - &batch.rewards).square().squeeze_dim(-1));
        let state_pred = self.state_head.forward(&h.select(2, 2 * n + 2)); // [B, L, S]
        let state = masked_mean((state_pred - &batch.next_states).square().mean_dim(
            -1,
            false,
            Kind::Float,
        ));
        let (obs_pred, avail_logits) = self.observe(&batch.states);
        let obs = masked_mean((obs_pred - &batch.obs).square().mean_dim(
            [-1, -2].as_slice(),
            false,
            Kind::Float,
        ));
        let avail = masked_mean(
            avail_logits
                .binary_cross_entropy_with_logits::<Tensor>(
                    &batch.avail,
                    None,
                    None,
                    tch::Reduction::None,
                )
                .mean_dim([-1, -2].as_slice(), false, Kind::Float),
        );
        let total = &state + &reward + &action + &obs + &avail;
        let v = |t: &Tensor| f64::try_from(t).unwrap_or(f64::NAN);
        let losses = ImaginationLosses {
            total: v(&total),
            state: v(&state),
            reward: v(&reward),
            action: v(&action),
            obs: v(&obs),
            avail: v(&avail),
        };
        (total, losses)
    }

    /// One AdamW step on a batch of segments, gradient norm clipped.
    pub fn train_step(&mut self, segments: &[&Segment]) -> ImaginationLosses {
        let batch = SegmentBatch::new(segments, &self.space, &self.ablation, self.device());
        let (total, losses) = self.loss(&batch, true);
        self.opt.backward_step(&total, Some(self.config.grad_clip));
        losses
    }

    /// Writes weights (`<name>.ot`) and AdamW state (`<name>_opt.ot`) into `dir`.
    pub fn save(&self, dir: &Path, name: &str) -> crate::error::Result<()> {
        save_network(&self.vs, &self.opt, dir, name)
    }

    /// Restores what [`save`](Self::save) wrote.
    pub fn load(&mut self, dir: &Path, name: &str) -> crate::error::Result<()> {
        load_network(&mut self.vs, &mut self.opt, dir, name)
    }

    /// The losses without training (dropout off, no gradients).
    pub fn evaluate(&self, segments: &[&Segment]) -> ImaginationLosses {
        let batch = SegmentBatch::new(segments, &self.space, &self.ablation, self.device());
        tch::no_grad(|| self.loss(&batch, false).1)
    }
}

#[cfg(test)]
#[path = "imagination_tests.rs"]
pub(crate) mod tests;
