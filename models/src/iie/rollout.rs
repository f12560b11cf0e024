//! Autoregressive imagination: from s0, a prompt and an optional prepended demonstration,
//! generate actions (agent by agent), the reward, the next state and, through the observation
//! model, the next observations and masks, until the timestep-to-go reaches 0.
//!
//! The loop is written once over `StepModel`; two engines run it. `Host` (the default) does
//! the per-token maths in plain Rust on host copies of the weights (`iie::host_rollout`):
//! one token at a time through a 64-dim GPT, libtorch's per-op overhead was most of a rollout.
//! `Libtorch` is the original tch path, kept as the reference the tests compare against.

use iie_framework::episode::Episode;
use iie_framework::iie::{sample_categorical, Prompt, PromptCursor, Segment};
use rand::RngCore;
use tch::Tensor;

use crate::iie::config::ActionChoice;
use crate::iie::gpt::KvCache;
use crate::iie::host_rollout::HostSteps;
use crate::iie::imagination::ImaginationModel;
use crate::tensors::to_vec;

/// An imagined prefix and the prompt features the model saw at each step.
#[derive(Debug, Clone, PartialEq)]
pub struct ImaginedRollout {
    /// Starts at (obs0, s0, avail0); every transition is marked imagined.
    pub episode: Episode,
    /// `[T_t / E_max, R_t / 20, I / 10]` per imagined step.
    pub prompts: Vec<[f32; 3]>,
}

/// Which implementation runs a rollout's per-token forwards (same maths, see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RolloutEngine {
    /// Plain Rust on host copies of the weights; falls back to `Libtorch` if they cannot be
    /// read.
    Host,
    /// tch ops with a [`KvCache`].
    Libtorch,
}

/// Where a rollout starts and what constrains it (see [`ImaginationModel::imagine_within`]).
#[derive(Debug, Clone, Copy)]
pub struct RolloutStart<'a> {
    pub s0: &'a [f32],
    pub obs0: &'a [f32],
    pub avail0: &'a [bool],
    pub prompt: &'a Prompt,
    pub demo: Option<&'a Segment>,
    /// Env units; predicted rewards are clamped into it.
    pub reward_range: Option<(f32, f32)>,
}

/// One imagined step's model calls, in the order the rollout makes them. Each `feed_*`
/// appends tokens to the context; the readers look at the output of the latest token.
pub(crate) trait StepModel {
    /// s_t, o_t^1..o_t^n, P_t.
    fn feed_head(&mut self, state: &[f32], obs: &[f32], prompt: &[f32; 3], t: i64);
    fn action_logits(&mut self) -> Vec<f32>;
    fn feed_action(&mut self, action: usize, agent: usize, t: i64);
    /// Level units.
    fn reward(&mut self) -> f32;
    fn feed_reward(&mut self, reward_units: f32, t: i64);
    fn next_state(&mut self) -> Vec<f32>;
    /// q(o, avail | s): (observations `[N * O]`, availability logits `[N * A]`).
    fn observe(&mut self, state: &[f32]) -> (Vec<f32>, Vec<f32>);
}

/// The libtorch engine: the model's own modules, a [`KvCache`] per rollout.
struct TchSteps<'a> {
    model: &'a ImaginationModel,
    cache: KvCache,
    /// Output of the latest token, `[1, D]`.
    h: Tensor,
}

impl TchSteps<'_> {
    fn feed(&mut self, x: &Tensor) {
        self.h = self
            .model
            .gpt()
            .forward_cached(x, &mut self.cache)
            .select(1, -1);
    }

    fn tensor(&self, v: &[f32]) -> Tensor {
        Tensor::from_slice(v).to_device(self.model.device())
    }
}

impl StepModel for TchSteps<'_> {
    fn feed_head(&mut self, state: &[f32], obs: &[f32], prompt: &[f32; 3], t: i64) {
        let (s, o, p) = (self.tensor(state), self.tensor(obs), self.tensor(prompt));
        let x = self.model.head_tokens(&s, &o, &p, t);
        self.feed(&x);
    }

    fn action_logits(&mut self) -> Vec<f32> {
        to_vec(&self.model.action_logits(&self.h))
    }

    fn feed_action(&mut self, action: usize, agent: usize, t: i64) {
        let x = self.model.single_action_token(action, agent, t);
        self.feed(&x);
    }

    fn reward(&mut self) -> f32 {
        to_vec(&self.model.reward_of(&self.h))[0]
    }

    fn feed_reward(&mut self, reward_units: f32, t: i64) {
        let x = self.model.single_reward_token(reward_units, t);
        self.feed(&x);
    }

    fn next_state(&mut self) -> Vec<f32> {
        to_vec(&self.model.next_state_of(&self.h))
    }

    fn observe(&mut self, state: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let (obs, avail_logits) = self.model.observe(&self.tensor(state).reshape([1, -1]));
        (to_vec(&obs), to_vec(&avail_logits))
    }
}

impl ImaginationModel {
    /// Imagines `prompt.timestep_to_go` steps (at most `max_len - 2`, so `reset_to` can
    /// continue below the episode limit). `demo` is ignored when the ablation disables it.
    pub fn imagine(
        &self,
        s0: &[f32],
        obs0: &[f32],
        avail0: &[bool],
        prompt: &Prompt,
        demo: Option<&Segment>,
        rng: &mut dyn RngCore,
    ) -> ImaginedRollout {
        self.imagine_within(s0, obs0, avail0, prompt, demo, None, rng)
    }

    /// [`imagine`](Self::imagine) with every predicted reward clamped to `reward_range`
    /// (env units) before it is tokenised, subtracted from R and stored: the reward head's
    /// regression noise would otherwise put rewards the env never gives into replay.
    #[allow(clippy::too_many_arguments)]
    pub fn imagine_within(
        &self,
        s0: &[f32],
        obs0: &[f32],
        avail0: &[bool],
        prompt: &Prompt,
        demo: Option<&Segment>,
        reward_range: Option<(f32, f32)>,
        rng: &mut dyn RngCore,
    ) -> ImaginedRollout {
        let start = RolloutStart {
            s0,
            obs0,
            avail0,
            prompt,
            demo,
            reward_range,
        };
        self.imagine_using(RolloutEngine::Host, start, rng)
    }

    /// [`imagine_within`](Self::imagine_within) on a chosen engine (benchmarks and tests).
    pub fn imagine_using(
        &self,
        engine: RolloutEngine,
        start: RolloutStart<'_>,
        rng: &mut dyn RngCore,
    ) -> ImaginedRollout {
        tch::no_grad(|| {
            let context = start
                .demo
                .filter(|_| self.ablation.demonstration)
                .and_then(|d| self.segment_tokens(d));
            let mut cache = KvCache::default();
            if let Some(x) = &context {
                let _ = self.gpt().forward_cached(x, &mut cache);
            }
            if engine == RolloutEngine::Host {
                if let Some(mut steps) = HostSteps::new(self, &cache) {
                    return self.run_rollout(&mut steps, &start, rng);
                }
            }
            let mut steps = TchSteps {
                model: self,
                cache,
                h: Tensor::new(),
            };
            self.run_rollout(&mut steps, &start, rng)
        })
    }

    fn run_rollout(
        &self,
        model: &mut dyn StepModel,
        start: &RolloutStart<'_>,
        rng: &mut dyn RngCore,
    ) -> ImaginedRollout {
        let reward_units_range = start.reward_range.map(|(lo, hi)| {
            let (lo, hi) = (self.space.to_level_units(lo), self.space.to_level_units(hi));
            (lo.min(hi), lo.max(hi))
        });
        let shape = self.shape;
        let (n, na) = (shape.n_agents, shape.n_actions);
        let mut limited = *start.prompt;
        limited.timestep_to_go = limited
            .timestep_to_go
            .min(self.space.max_timestep)
            .min(shape.max_len.saturating_sub(2));
        let mut cursor = PromptCursor::new(&limited);
        let mut episode = Episode::new(shape, start.obs0, start.s0, start.avail0);
        let mut prompts = Vec::with_capacity(limited.timestep_to_go);
        let mut state = start.s0.to_vec();
        let mut obs = start.obs0.to_vec();
        let mut avail = start.avail0.to_vec();
        let mut actions = vec![0usize; n];
        while !cursor.finished() {
            let t = cursor.steps.min(self.space.max_timestep) as i64;
            let feats = cursor.features(&self.space, &self.ablation);
            prompts.push(feats);
            model.feed_head(&state, &obs, &feats, t);
            for (agent, slot) in actions.iter_mut().enumerate() {
                let logits = model.action_logits();
                let mask = &avail[agent * na..(agent + 1) * na];
                *slot = self.choose(&logits, mask, rng);
                model.feed_action(*slot, agent, t);
            }
            let mut reward_units = model.reward();
            if let Some((lo, hi)) = reward_units_range {
                reward_units = reward_units.clamp(lo, hi);
            }
            model.feed_reward(reward_units, t);
            state = model.next_state();
            let (next_obs, logits) = model.observe(&state);
            obs = next_obs;
            for agent in 0..n {
                let row = &logits[agent * na..(agent + 1) * na];
                let mask = &mut avail[agent * na..(agent + 1) * na];
                for (m, &l) in mask.iter_mut().zip(row) {
                    *m = l > 0.0;
                }
                if !mask.iter().any(|&m| m) {
                    let best = row
                        .iter()
                        .enumerate()
                        .fold(
                            (0, f32::NEG_INFINITY),
                            |b, (i, &l)| if l > b.1 { (i, l) } else { b },
                        )
                        .0;
                    mask[best] = true;
                }
            }
            episode.push(
                &actions,
                self.space.from_level_units(reward_units),
                false,
                true,
                &obs,
                &state,
                &avail,
            );
            cursor.advance(reward_units);
        }
        ImaginedRollout { episode, prompts }
    }

    /// An action among `mask`'s; any action if the mask allows none.
    fn choose(&self, logits: &[f32], mask: &[bool], rng: &mut dyn RngCore) -> usize {
        let any = mask.iter().any(|&m| m);
        let masked: Vec<f32> = logits
            .iter()
            .zip(mask)
            .map(|(&l, &m)| if m || !any { l } else { f32::NEG_INFINITY })
            .collect();
        match self.config.action_choice {
            ActionChoice::Sample => sample_categorical(&masked, rng),
            ActionChoice::Greedy => {
                masked
                    .iter()
                    .enumerate()
                    .fold(
                        (0, f32::NEG_INFINITY),
                        |b, (i, &l)| if l > b.1 { (i, l) } else { b },
                    )
                    .0
            }
        }
    }
}
