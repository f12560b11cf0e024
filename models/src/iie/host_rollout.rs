//! The rollout's [`StepModel`] on the host: the imagination model's embeddings, heads and
//! observation model, and [`HostGpt`], in plain Rust on copies of the weights taken once per
//! rollout (about 1.5 MB at the paper's sizes). Same maths as the tch modules in
//! `imagination.rs`, token by token, in the same order of additions ((embedding + agent) +
//! timestep), so the two engines agree up to float rounding.

use std::collections::HashMap;

use tch::Tensor;

use crate::iie::gpt::KvCache;
use crate::iie::host::{HostCache, HostGpt, HostLinear, HostNorm};
use crate::iie::imagination::ImaginationModel;
use crate::iie::rollout::StepModel;
use crate::tensors::host_values;

/// Linear + LayerNorm (`layers::Embed`).
#[derive(Debug)]
struct HostEmbed {
    linear: HostLinear,
    norm: HostNorm,
}

impl HostEmbed {
    fn apply(&self, x: &[f32], pre: &mut Vec<f32>, y: &mut [f32]) {
        pre.resize(self.linear.output(), 0.0);
        self.linear.apply(x, pre);
        self.norm.apply(pre, y);
    }
}

/// Host copies of every module a rollout uses, read from the var store by name (the names
/// `ImaginationModel::new` gives them; the GPT trunk comes from `Gpt::to_host`).
#[derive(Debug)]
struct HostImagination {
    state: HostEmbed,
    obs: HostEmbed,
    prompt: HostEmbed,
    action: HostEmbed,
    reward: HostEmbed,
    /// `[E_max + 1, D]`
    timestep: Vec<f32>,
    /// `[N, D]`
    agent: Vec<f32>,
    action_head: HostLinear,
    reward_head: HostLinear,
    state_head: HostLinear,
    obs_model: [HostLinear; 3],
}

impl HostImagination {
    fn new(vars: &HashMap<String, Tensor>) -> Option<Self> {
        let linear = |name: &str| {
            HostLinear::new(
                vars.get(&format!("{name}.weight"))?,
                Some(vars.get(&format!("{name}.bias"))?),
            )
        };
        let embed = |name: &str| {
            Some(HostEmbed {
                linear: linear(&format!("{name}.linear"))?,
                norm: HostNorm::from_tensors(
                    vars.get(&format!("{name}.norm.weight"))?,
                    vars.get(&format!("{name}.norm.bias"))?,
                )?,
            })
        };
        Some(Self {
            state: embed("state")?,
            obs: embed("obs")?,
            prompt: embed("prompt")?,
            action: embed("action")?,
            reward: embed("reward")?,
            timestep: host_values(vars.get("timestep.weight")?)?,
            agent: host_values(vars.get("agent.weight")?)?,
            action_head: linear("action_head")?,
            reward_head: linear("reward_head")?,
            state_head: linear("state_head")?,
            obs_model: [linear("obs1")?, linear("obs2")?, linear("obs3")?],
        })
    }
}

/// The host engine of a rollout.
pub(crate) struct HostSteps {
    net: HostImagination,
    gpt: HostGpt,
    cache: HostCache,
    n_agents: usize,
    state_dim: usize,
    obs_dim: usize,
    embed: usize,
    /// Output of the latest token, `[D]`.
    h: Vec<f32>,
    token: Vec<f32>,
    pre: Vec<f32>,
    hidden: [Vec<f32>; 2],
}

impl HostSteps {
    /// Host copies of `model` continuing from `context` (the prefilled demonstration); `None`
    /// if some weight cannot be read or the shapes disagree.
    pub(crate) fn new(model: &ImaginationModel, context: &KvCache) -> Option<Self> {
        let net = HostImagination::new(&model.var_store().variables())?;
        let gpt = model.gpt().to_host()?;
        let embed = gpt.embed;
        let shape = model.shape;
        let fits = net.timestep.len() == (model.space.max_timestep + 1) * embed
            && net.agent.len() == shape.n_agents * embed
            && net.state_head.output() == shape.state_dim
            && net.obs_model[2].output() == shape.obs_dim + shape.n_actions;
        fits.then(|| {
            Some(Self {
                cache: context.to_host()?,
                net,
                gpt,
                n_agents: shape.n_agents,
                state_dim: shape.state_dim,
                obs_dim: shape.obs_dim,
                embed,
                h: vec![0.0; embed],
                token: vec![0.0; embed],
                pre: Vec::new(),
                hidden: [Vec::new(), Vec::new()],
            })
        })?
    }

    fn time(&self, t: i64) -> &[f32] {
        let d = self.embed;
        &self.net.timestep[t as usize * d..(t as usize + 1) * d]
    }

    fn agent(&self, a: usize) -> &[f32] {
        &self.net.agent[a * self.embed..(a + 1) * self.embed]
    }

    /// `token += agent embedding (if any)`, then `+= timestep embedding`, then one GPT step.
    fn feed_token(&mut self, agent: Option<usize>, t: i64) {
        let mut token = std::mem::take(&mut self.token);
        if let Some(a) = agent {
            for (x, e) in token.iter_mut().zip(self.agent(a)) {
                *x += e;
            }
        }
        for (x, e) in token.iter_mut().zip(self.time(t)) {
            *x += e;
        }
        self.gpt.step(&token, &mut self.cache, &mut self.h);
        self.token = token;
    }
}

impl StepModel for HostSteps {
    fn feed_head(&mut self, state: &[f32], obs: &[f32], prompt: &[f32; 3], t: i64) {
        self.net.state.apply(state, &mut self.pre, &mut self.token);
        self.feed_token(None, t);
        for (a, o) in obs.chunks_exact(self.obs_dim).enumerate() {
            self.net.obs.apply(o, &mut self.pre, &mut self.token);
            self.feed_token(Some(a), t);
        }
        self.net
            .prompt
            .apply(prompt, &mut self.pre, &mut self.token);
        self.feed_token(None, t);
    }

    fn action_logits(&mut self) -> Vec<f32> {
        let mut out = vec![0.0; self.net.action_head.output()];
        self.net.action_head.apply(&self.h, &mut out);
        out
    }

    fn feed_action(&mut self, action: usize, agent: usize, t: i64) {
        let e = &self.net.action;
        self.pre.resize(e.linear.output(), 0.0);
        e.linear.one_hot(action, &mut self.pre);
        e.norm.apply(&self.pre, &mut self.token);
        self.feed_token(Some(agent), t);
    }

    fn reward(&mut self) -> f32 {
        let mut out = [0.0];
        self.net.reward_head.apply(&self.h, &mut out);
        out[0]
    }

    fn feed_reward(&mut self, reward_units: f32, t: i64) {
        let e = &self.net.reward;
        self.pre.resize(e.linear.output(), 0.0);
        e.linear.scalar(reward_units, &mut self.pre);
        e.norm.apply(&self.pre, &mut self.token);
        self.feed_token(None, t);
    }

    fn next_state(&mut self) -> Vec<f32> {
        let mut out = vec![0.0; self.state_dim];
        self.net.state_head.apply(&self.h, &mut out);
        out
    }

    /// Per agent a: `[s, onehot(a)]` -> Linear, ReLU, Linear, ReLU, Linear.
    fn observe(&mut self, state: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let n = self.n_agents;
        let [l1, l2, l3] = &self.net.obs_model;
        let out_dim = l3.output();
        let mut obs = Vec::with_capacity(n * self.obs_dim);
        let mut avail = Vec::with_capacity(n * (out_dim - self.obs_dim));
        let mut input = Vec::with_capacity(state.len() + n);
        let mut out = vec![0.0; out_dim];
        let [h1, h2] = &mut self.hidden;
        h1.resize(l1.output(), 0.0);
        h2.resize(l2.output(), 0.0);
        for a in 0..n {
            input.clear();
            input.extend_from_slice(state);
            input.extend((0..n).map(|i| if i == a { 1.0 } else { 0.0 }));
            l1.apply(&input, h1);
            h1.iter_mut().for_each(|v| *v = v.max(0.0));
            l2.apply(h1, h2);
            h2.iter_mut().for_each(|v| *v = v.max(0.0));
            l3.apply(h2, &mut out);
            obs.extend_from_slice(&out[..self.obs_dim]);
            avail.extend_from_slice(&out[self.obs_dim..]);
        }
        (obs, avail)
    }
}
