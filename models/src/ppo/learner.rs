//! One PPO update over a rollout: old log-probabilities and values under the pre-update
//! networks, GAE on denormalised values, then `epochs` x `mini_batches` steps of the actor
//! (clipped surrogate minus the entropy bonus) and of the critic (value loss), each with its
//! own gradient-norm clip and Adam, as the reference's `ppo_update`.

use std::path::Path;

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::{nn, Device, Kind, Tensor};

use iie_framework::episode::{EpisodeBatch, EpisodeShape};

use super::config::PpoSettings;
use super::critic::RnnCritic;
use super::gae::gae;
use super::loss::{clipped_surrogate, log_prob_entropy, masked_mean, value_loss};
use super::value_norm::ValueNorm;
use crate::agent::RnnAgent;
use crate::config::LearnerConfig;
use crate::error::{ModelError, Result};
use crate::learner::TrainStats;
use crate::optim::{Optimizer, Params, Rule};
use crate::seeding::{mix_seed, with_torch_seed};
use crate::tensors::to_vec;

/// Seed streams of the critic's initial weights and of the minibatch shuffles.
const CRITIC_STREAM: u64 = 0xC817_1C00;
const SHUFFLE_STREAM: u64 = 0x5_4FF1E;

/// What the last PPO update measured, averaged over its gradient steps.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PpoStats {
    pub policy_loss: f64,
    pub value_loss: f64,
    pub entropy: f64,
    pub actor_grad_norm: f64,
    pub critic_grad_norm: f64,
    /// Mean of `old_logp - logp` (an estimate of KL(old || new)).
    pub approx_kl: f64,
    /// Share of entries whose ratio left `[1 - clip, 1 + clip]`.
    pub clip_fraction: f64,
}

/// The critic, its optimiser and the value normaliser. The actor and its optimiser are the
/// learner's (`agent/` in its VarStore).
#[derive(Debug)]
pub struct Ppo {
    pub settings: PpoSettings,
    gamma: f64,
    grad_clip: f64,
    seed: u64,
    pub critic_vs: nn::VarStore,
    pub critic: RnnCritic,
    critic_optim: Optimizer,
    pub norm: ValueNorm,
    pub last: Option<PpoStats>,
}

/// The Adam rule PPO uses for both networks.
pub fn adam(settings: &PpoSettings) -> Rule {
    Rule::Adam {
        beta1: 0.9,
        beta2: 0.999,
        eps: settings.adam_eps,
        weight_decay: 0.0,
    }
}

/// Everything the update needs from the rollout, `[B, T-1, N]` unless said.
struct Rollout {
    actor_inputs: Tensor,
    critic_inputs: Tensor,
    /// `[B, T-1, N, 1]`
    actions: Tensor,
    /// `[B, T-1, N, A]`, bool
    unavailable: Tensor,
    mask: Tensor,
    old_logp: Tensor,
    /// Normalised space when value norm is on.
    old_values: Tensor,
    advantages: Tensor,
    returns: Tensor,
}

impl Ppo {
    pub fn new(config: &LearnerConfig, shape: EpisodeShape, device: Device, seed: u64) -> Self {
        let settings = config.algorithm.ppo.clone().unwrap_or_default();
        let (critic_vs, critic) = with_torch_seed(mix_seed(seed, CRITIC_STREAM) as i64, || {
            let vs = nn::VarStore::new(device);
            let critic = RnnCritic::new(
                vs.root() / "critic",
                config.algorithm.kind,
                shape,
                config.model.rnn_hidden,
            );
            (vs, critic)
        });
        let critic_optim = Optimizer::new(
            &critic_vs,
            Params::ByName,
            adam(&settings),
            config.algorithm.lr,
        );
        Self {
            settings,
            gamma: config.algorithm.gamma,
            grad_clip: config.algorithm.grad_clip,
            seed,
            critic_vs,
            critic,
            critic_optim,
            norm: ValueNorm::default(),
            last: None,
        }
    }

    fn denormalize(&self, v: &Tensor) -> Tensor {
        if !self.settings.value_norm {
            return v.shallow_clone();
        }
        let (m, var) = self.norm.mean_var();
        v * var.sqrt() + m
    }

    fn normalize(&self, v: &Tensor) -> Tensor {
        if !self.settings.value_norm {
            return v.shallow_clone();
        }
        let (m, var) = self.norm.mean_var();
        (v - m) / var.sqrt()
    }

    /// Old log-probabilities and values, then GAE; all without gradients.
    fn rollout(&self, actor: &RnnAgent, batch: &EpisodeBatch) -> Rollout {
        let s = actor.shape;
        let (b, t, n, a) = (
            batch.batch_size as i64,
            batch.max_t as i64,
            s.n_agents as i64,
            s.n_actions as i64,
        );
        let device = actor.device();
        let on = |x: Tensor| x.to_device(device);
        let actor_inputs = actor.batch_inputs(batch).narrow(1, 0, t - 1);
        let critic_all = self.critic.inputs(batch);
        let actions = on(Tensor::from_slice(&batch.actions))
            .view([b, t, n, 1])
            .narrow(1, 0, t - 1);
        let unavailable = on(Tensor::from_slice(&batch.avail))
            .view([b, t, n, a])
            .narrow(1, 0, t - 1)
            .eq(0.0);
        let mask = on(Tensor::from_slice(&batch.filled))
            .view([b, t, 1])
            .narrow(1, 0, t - 1)
            .expand([b, t - 1, n], false)
            .contiguous();
        tch::no_grad(|| {
            let logits = actor.forward_seq(&actor_inputs, true);
            let (old_logp, _) = log_prob_entropy(&logits, &unavailable, &actions);
            let values_all = self.critic.forward(&critic_all);
            let raw = to_vec(&self.denormalize(&values_all));
            let (adv, ret) = gae(
                &batch.rewards,
                &batch.terminated,
                &batch.filled,
                &raw,
                (batch.batch_size, batch.max_t, s.n_agents),
                self.gamma,
                self.settings.gae_lambda,
            );
            let shape = [b, t - 1, n];
            let mut advantages = on(Tensor::from_slice(&adv).view(shape));
            if self.settings.advantage_norm {
                // Population mean and deviation over the filled entries (the reference's
                // nanmean / nanstd over active ones).
                let mean = masked_mean(&advantages, &mask);
                let var = masked_mean(&(&advantages - &mean).square(), &mask);
                advantages = (advantages - mean) / (var.sqrt() + 1e-5);
            }
            Rollout {
                actor_inputs: actor_inputs.shallow_clone(),
                critic_inputs: critic_all.narrow(1, 0, t - 1),
                actions: actions.shallow_clone(),
                unavailable: unavailable.shallow_clone(),
                mask: mask.shallow_clone(),
                old_logp,
                old_values: values_all.narrow(1, 0, t - 1),
                advantages,
                returns: on(Tensor::from_slice(&ret).view(shape)),
            }
        })
    }

    /// One PPO update on a rollout of whole episodes; `update` numbers it (for errors and the
    /// minibatch shuffle, which is thus the same in a resumed run without any saved rng).
    pub fn train(
        &mut self,
        actor: &RnnAgent,
        actor_optim: &mut Optimizer,
        batch: &EpisodeBatch,
        update: u64,
    ) -> Result<TrainStats> {
        let non_finite = |what: String| ModelError::NonFinite { update, what };
        let r = self.rollout(actor, batch);
        let start = TrainStats {
            loss: 0.0,
            grad_norm: 0.0,
            // The critic's error and level at the update's start, in return units.
            td_error_abs: masked_mean(
                &(&r.returns - self.denormalize(&r.old_values)).abs(),
                &r.mask,
            )
            .double_value(&[]),
            q_taken_mean: masked_mean(&self.denormalize(&r.old_values), &r.mask).double_value(&[]),
            target_mean: masked_mean(&r.returns, &r.mask).double_value(&[]),
        };
        if !(start.td_error_abs.is_finite() && start.target_mean.is_finite()) {
            return Err(non_finite(format!(
                "the value targets (mean return {}, mean |return - value| {})",
                start.target_mean, start.td_error_abs
            )));
        }
        let b = batch.batch_size;
        let groups = (self.settings.mini_batches as usize).clamp(1, b);
        let mut order: Vec<i64> = (0..b as i64).collect();
        let mut sums = PpoStats::default();
        let (mut loss_sum, mut norm_sum, mut steps) = (0.0, 0.0, 0u32);
        for epoch in 0..self.settings.epochs {
            if groups > 1 {
                let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(
                    self.seed ^ SHUFFLE_STREAM,
                    update * 1024 + u64::from(epoch),
                ));
                order.shuffle(&mut rng);
            }
            for g in 0..groups {
                let idx: Vec<i64> = order.iter().skip(g).step_by(groups).copied().collect();
                let idx = Tensor::from_slice(&idx).to_device(actor.device());
                let pick = |x: &Tensor| x.index_select(0, &idx);
                let st = self.step(actor, actor_optim, &r, &pick, update)?;
                loss_sum += st.0;
                norm_sum += (st.1.actor_grad_norm.powi(2) + st.1.critic_grad_norm.powi(2)).sqrt();
                add(&mut sums, &st.1);
                steps += 1;
            }
        }
        let k = f64::from(steps.max(1));
        scale(&mut sums, 1.0 / k);
        self.last = Some(sums);
        if !self.norm.is_finite() {
            return Err(non_finite("the value normaliser's statistics".into()));
        }
        Ok(TrainStats {
            loss: loss_sum / k,
            grad_norm: norm_sum / k,
            ..start
        })
    }

    /// One actor step and one critic step on the minibatch `pick` selects; (total loss, stats).
    fn step(
        &mut self,
        actor: &RnnAgent,
        actor_optim: &mut Optimizer,
        r: &Rollout,
        pick: &dyn Fn(&Tensor) -> Tensor,
        update: u64,
    ) -> Result<(f64, PpoStats)> {
        let non_finite = |what: String| ModelError::NonFinite { update, what };
        let s = self.settings.clone();
        let mask = pick(&r.mask);
        let (logits, tape) = actor.forward_train(&pick(&r.actor_inputs));
        let (logp, entropy) = log_prob_entropy(&logits, &pick(&r.unavailable), &pick(&r.actions));
        let old_logp = pick(&r.old_logp);
        let policy = clipped_surrogate(&logp, &old_logp, &pick(&r.advantages), &mask, s.clip);
        let entropy = masked_mean(&entropy, &mask);
        let actor_loss = &policy - &entropy * s.entropy_coef;
        let (pl, ent) = (policy.double_value(&[]), entropy.double_value(&[]));
        if !(pl.is_finite() && ent.is_finite()) {
            return Err(non_finite(format!(
                "the policy loss ({pl}) or entropy ({ent})"
            )));
        }
        actor_optim.zero_grad();
        actor_loss.backward();
        tape.backward();
        let actor_norm = actor_optim.clip_grad_norm(self.grad_clip);
        if !actor_norm.is_finite() {
            return Err(non_finite(format!(
                "the actor's gradient norm ({actor_norm})"
            )));
        }
        actor_optim.step();
        let (kl, clipped) = tch::no_grad(|| {
            let d = &old_logp - logp.detach();
            let ratio = (-&d).exp();
            let out = (&ratio - 1.0).abs().gt(s.clip).to_kind(Kind::Float);
            (
                masked_mean(&d, &mask).double_value(&[]),
                masked_mean(&out, &mask).double_value(&[]),
            )
        });

        let returns = pick(&r.returns);
        if s.value_norm {
            // The reference updates the statistics with each minibatch's returns, then
            // normalises the targets with them.
            let valid: Vec<f32> = to_vec(&returns)
                .into_iter()
                .zip(to_vec(&mask))
                .filter(|(_, m)| *m > 0.0)
                .map(|(v, _)| v)
                .collect();
            self.norm.update(&valid);
        }
        let targets = self.normalize(&returns);
        let values = self.critic.forward(&pick(&r.critic_inputs));
        let vl = value_loss(&values, &pick(&r.old_values), &targets, &mask, &s);
        let value = vl.double_value(&[]);
        if !value.is_finite() {
            return Err(non_finite(format!("the value loss ({value})")));
        }
        self.critic_optim.zero_grad();
        (vl * s.value_loss_coef).backward();
        let critic_norm = self.critic_optim.clip_grad_norm(self.grad_clip);
        if !critic_norm.is_finite() {
            return Err(non_finite(format!(
                "the critic's gradient norm ({critic_norm})"
            )));
        }
        self.critic_optim.step();
        let total = pl - s.entropy_coef * ent + s.value_loss_coef * value;
        Ok((
            total,
            PpoStats {
                policy_loss: pl,
                value_loss: value,
                entropy: ent,
                actor_grad_norm: actor_norm,
                critic_grad_norm: critic_norm,
                approx_kl: kl,
                clip_fraction: clipped,
            },
        ))
    }

    /// The first critic parameter holding a NaN or infinity, if any.
    pub fn first_non_finite_parameter(&self) -> Option<String> {
        crate::tensors::first_non_finite(self.critic_vs.variables())
    }

    /// Critic, its optimiser and the value normaliser into `dir`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        self.critic_vs.save(dir.join("critic.ot"))?;
        self.critic_optim.save(&dir.join("critic_optimizer.ot"))?;
        let path = dir.join("value_norm.bin");
        let json = bincode::serialize(&self.norm).map_err(|e| ModelError::Checkpoint {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        std::fs::write(&path, json).map_err(|source| ModelError::Io {
            path: path.display().to_string(),
            source,
        })
    }

    pub fn load(&mut self, dir: &Path) -> Result<()> {
        crate::tensors::load_var_store(&mut self.critic_vs, &dir.join("critic.ot"))?;
        self.critic_optim.load(&dir.join("critic_optimizer.ot"))?;
        let path = dir.join("value_norm.bin");
        let text = std::fs::read(&path).map_err(|source| ModelError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let norm: ValueNorm = bincode::deserialize(&text).map_err(|e| ModelError::Checkpoint {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        if !norm.is_finite() {
            return Err(ModelError::Checkpoint {
                path: path.display().to_string(),
                reason: "holds a non-finite number".into(),
            });
        }
        self.norm = norm;
        Ok(())
    }
}

fn add(acc: &mut PpoStats, s: &PpoStats) {
    acc.policy_loss += s.policy_loss;
    acc.value_loss += s.value_loss;
    acc.entropy += s.entropy;
    acc.actor_grad_norm += s.actor_grad_norm;
    acc.critic_grad_norm += s.critic_grad_norm;
    acc.approx_kl += s.approx_kl;
    acc.clip_fraction += s.clip_fraction;
}

fn scale(acc: &mut PpoStats, k: f64) {
    acc.policy_loss *= k;
    acc.value_loss *= k;
    acc.entropy *= k;
    acc.actor_grad_norm *= k;
    acc.critic_grad_norm *= k;
    acc.approx_kl *= k;
    acc.clip_fraction *= k;
}
