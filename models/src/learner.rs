//! The QMIX / VDN learner: online and target networks, double-Q TD targets, masked TD loss.

use std::path::Path;

use serde::{Deserialize, Serialize};
use tch::{nn, Device, Kind, Tensor};

use iie_framework::episode::{EpisodeBatch, EpisodeShape};

use crate::agent::RnnAgent;
use crate::config::{LearnerConfig, OptimizerKind, TargetKind};
use crate::error::{ModelError, Result};
use crate::mixer::Mixer;
use crate::optim::{Optimizer, Params, Rule};
use crate::policy::QPolicy;
use crate::targets;
use crate::tensors::to_vec;
use crate::validate::Validate;

/// What one update measured.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainStats {
    pub loss: f64,
    pub grad_norm: f64,
    pub td_error_abs: f64,
    pub q_taken_mean: f64,
    pub target_mean: f64,
}

/// Counters that a checkpoint must restore.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct LearnerCounters {
    pub updates: u64,
    /// Episode count at the last target copy.
    pub last_target_update_episode: u64,
}

#[derive(Debug)]
pub struct Learner {
    pub config: LearnerConfig,
    pub shape: EpisodeShape,
    /// Online networks under `agent/` and `mixer/`.
    pub vs: nn::VarStore,
    target_vs: nn::VarStore,
    /// Acting policy; owns the online agent network.
    pub policy: QPolicy,
    pub mixer: Mixer,
    target_agent: RnnAgent,
    target_mixer: Mixer,
    optim: Optimizer,
    pub counters: LearnerCounters,
    /// Leave imagined transitions out of the TD loss (IIE's `imagined_in_loss = false`): the
    /// GRU still runs over them, so the real part starts from the warmed hidden state, and
    /// the last imagined step's successor is only bootstrapped from.
    pub mask_imagined: bool,
}

impl Learner {
    /// Builds fresh networks; `seed` fixes their initial weights and the exploration rng.
    pub fn new(
        config: LearnerConfig,
        shape: EpisodeShape,
        device: Device,
        seed: u64,
    ) -> Result<Self> {
        config.validate()?;
        check_fits(&config, &shape)?;
        let (vs, target_vs, agent, mixer, target_agent, target_mixer) =
            crate::seeding::with_torch_seed(seed as i64, || -> Result<_> {
                let vs = nn::VarStore::new(device);
                let mut target_vs = nn::VarStore::new(device);
                let build = |vs: &nn::VarStore| {
                    let agent = RnnAgent::new(vs.root() / "agent", shape, config.model.rnn_hidden);
                    let mixer = Mixer::new(
                        config.algorithm.kind,
                        vs.root() / "mixer",
                        shape.n_agents as i64,
                        shape.state_dim as i64,
                        config.model.mixing_embed,
                        config.model.hypernet_embed,
                    );
                    (agent, mixer)
                };
                let (agent, mixer) = build(&vs);
                let (target_agent, target_mixer) = build(&target_vs);
                target_vs.copy(&vs)?;
                Ok((vs, target_vs, agent, mixer, target_agent, target_mixer))
            })?;
        let rule = match config.algorithm.optimizer {
            OptimizerKind::Rmsprop => Rule::Rmsprop {
                alpha: config.algorithm.rms_alpha,
                eps: config.algorithm.rms_eps,
            },
            OptimizerKind::Adam => Rule::ADAM,
        };
        let optim = Optimizer::new(&vs, Params::ByName, rule, config.algorithm.lr);
        let policy = QPolicy::new(
            agent,
            config.algorithm.epsilon,
            seed ^ 0x9E37_79B9_7F4A_7C15,
        );
        Ok(Self {
            config,
            shape,
            vs,
            target_vs,
            policy,
            mixer,
            target_agent,
            target_mixer,
            optim,
            counters: LearnerCounters::default(),
            mask_imagined: false,
        })
    }

    pub fn device(&self) -> Device {
        self.vs.device()
    }

    fn tensor(&self, data: &[f32], shape: &[i64]) -> Tensor {
        Tensor::from_slice(data)
            .view(shape)
            .to_device(self.device())
    }

    /// Online per-agent Qs for all actions at every slot: `[B, T, N, A]` (with grad).
    pub fn agent_qs(&self, batch: &EpisodeBatch) -> Tensor {
        let inputs = self.policy.agent.batch_inputs(batch);
        self.policy
            .agent
            .forward_seq(&inputs, self.config.model.fused_gru)
    }

    /// Target-network per-agent Qs `[B, T, N, A]` (no grad).
    pub fn target_agent_qs(&self, batch: &EpisodeBatch) -> Tensor {
        self.target_agent_qs_from(&self.target_agent.batch_inputs(batch))
    }

    /// As [`target_agent_qs`](Self::target_agent_qs) from inputs built by `batch_inputs` (the
    /// online and target agents take the same inputs).
    fn target_agent_qs_from(&self, inputs: &Tensor) -> Tensor {
        tch::no_grad(|| {
            self.target_agent
                .forward_seq(inputs, self.config.model.fused_gru)
        })
    }

    /// Online mixer on arbitrary chosen-action Qs `[B, T, N]` and states `[B, T, S]` -> `[B, T]`.
    /// For influence measures: replace one agent's column and call again.
    pub fn mix(&self, qs: &Tensor, states: &Tensor) -> Tensor {
        self.mixer.forward(qs, states)
    }

    /// Target mixer, as [`mix`](Self::mix).
    pub fn target_mix(&self, qs: &Tensor, states: &Tensor) -> Tensor {
        tch::no_grad(|| self.target_mixer.forward(qs, states))
    }

    /// States of a batch as `[B, T, S]` on the learner's device.
    pub fn batch_states(&self, batch: &EpisodeBatch) -> Tensor {
        self.tensor(
            &batch.state,
            &[
                batch.batch_size as i64,
                batch.max_t as i64,
                self.shape.state_dim as i64,
            ],
        )
    }

    /// Copies online weights into the targets if `target_update_episodes` have passed.
    pub fn maybe_update_targets(&mut self, episode: u64) -> Result<bool> {
        if episode - self.counters.last_target_update_episode
            >= self.config.algorithm.target_update_episodes
        {
            self.target_vs.copy(&self.vs)?;
            self.counters.last_target_update_episode = episode;
            return Ok(true);
        }
        Ok(false)
    }

    /// TD targets `[B, T-1]` (no grad) and the loss mask `[B, T-1]`.
    /// `inputs` are the batch's agent inputs (`RnnAgent::batch_inputs`).
    fn targets(
        &self,
        batch: &EpisodeBatch,
        inputs: &Tensor,
        states: &Tensor,
        online_qs: &Tensor,
    ) -> (Tensor, Tensor) {
        let (b, t) = (batch.batch_size, batch.max_t);
        let na = self.shape.n_actions as i64;
        let target_tot = tch::no_grad(|| {
            let target_qs = self.target_agent_qs_from(inputs);
            let avail = self.tensor(
                &batch.avail,
                &[b as i64, t as i64, self.shape.n_agents as i64, na],
            );
            let unavailable = avail.eq(0.0);
            let best = if self.config.algorithm.double_q {
                let masked = online_qs.detach().masked_fill(&unavailable, -1e9);
                let argmax = masked.argmax(3, true);
                target_qs.gather(3, &argmax, false).squeeze_dim(3)
            } else {
                target_qs.masked_fill(&unavailable, -1e9).amax(3, false)
            };
            self.target_mixer.forward(&best, states)
        });
        let q: Vec<f32> = to_vec(&target_tot);
        let gamma = self.config.algorithm.gamma as f32;
        let y = match self.config.algorithm.targets {
            TargetKind::OneStep => {
                targets::one_step(&batch.rewards, &batch.terminated, &q, b, t, gamma)
            }
            TargetKind::TdLambda => targets::td_lambda(
                &batch.rewards,
                &batch.terminated,
                &batch.filled,
                &q,
                b,
                t,
                gamma,
                self.config.algorithm.td_lambda as f32,
            ),
        };
        let mask: Vec<f32> = (0..b)
            .flat_map(|i| {
                let row = i * t..i * t + t - 1;
                batch.filled[row.clone()]
                    .iter()
                    .zip(&batch.imagined[row])
                    .map(|(&f, &im)| {
                        if self.mask_imagined {
                            f * (1.0 - im)
                        } else {
                            f
                        }
                    })
            })
            .collect();
        let shape = [b as i64, t as i64 - 1];
        (self.tensor(&y, &shape), self.tensor(&mask, &shape))
    }

    /// One gradient step on `batch`.
    pub fn train(&mut self, batch: &EpisodeBatch) -> Result<TrainStats> {
        if batch.shape != self.shape {
            return Err(ModelError::Shape(format!(
                "batch shape {:?} != learner shape {:?}",
                batch.shape, self.shape
            )));
        }
        if batch.max_t < 2 {
            return Err(ModelError::Shape("batch has no transitions".into()));
        }
        let (b, t, n) = (
            batch.batch_size as i64,
            batch.max_t as i64,
            self.shape.n_agents as i64,
        );
        let states = self.batch_states(batch);
        let agent = &self.policy.agent;
        let inputs = agent.batch_inputs(batch);
        let (qs, tape) = if self.config.model.fused_gru {
            let (qs, tape) = agent.forward_train(&inputs);
            (qs, Some(tape))
        } else {
            (agent.forward_seq(&inputs, false), None)
        };
        let actions = Tensor::from_slice(&batch.actions)
            .view([b, t, n, 1])
            .to_device(self.device());
        let chosen = qs
            .narrow(1, 0, t - 1)
            .gather(3, &actions.narrow(1, 0, t - 1), false)
            .squeeze_dim(3);
        let chosen_tot = self.mixer.forward(&chosen, &states.narrow(1, 0, t - 1));
        let (y, mask) = self.targets(batch, &inputs, &states, &qs);
        let td = (&chosen_tot - &y) * &mask;
        let count = mask.sum(Kind::Float).clamp_min(1.0);
        let loss = td.square().sum(Kind::Float) / &count;
        let loss_value = loss.double_value(&[]);
        let update = self.counters.updates + 1;
        let non_finite = |what: &str| ModelError::NonFinite {
            update,
            what: what.into(),
        };
        if !loss_value.is_finite() {
            return Err(non_finite(&format!("the TD loss ({loss_value})")));
        }
        self.optim.zero_grad();
        loss.backward();
        if let Some(tape) = tape {
            tape.backward();
        }
        let grad_norm = self.optim.clip_grad_norm(self.config.algorithm.grad_clip);
        if !grad_norm.is_finite() {
            return Err(non_finite(&format!("the gradient norm ({grad_norm})")));
        }
        self.optim.step();
        self.policy.invalidate_weights();
        if let Some(name) = self.first_non_finite_parameter() {
            return Err(non_finite(&format!("parameter `{name}` after the step")));
        }
        self.counters.updates += 1;
        let count = count.double_value(&[]);
        Ok(TrainStats {
            loss: loss_value,
            grad_norm,
            td_error_abs: td.abs().sum(Kind::Float).double_value(&[]) / count,
            q_taken_mean: (chosen_tot.detach() * &mask)
                .sum(Kind::Float)
                .double_value(&[])
                / count,
            target_mean: (y * &mask).sum(Kind::Float).double_value(&[]) / count,
        })
    }

    /// The name of the first online or target parameter holding a NaN or infinity, if any.
    pub fn first_non_finite_parameter(&self) -> Option<String> {
        let mut named: Vec<(String, Tensor)> = self
            .vs
            .variables()
            .into_iter()
            .chain(
                self.target_vs
                    .variables()
                    .into_iter()
                    .map(|(k, v)| (format!("target.{k}"), v)),
            )
            .collect();
        named.sort_by(|a, b| a.0.cmp(&b.0));
        named
            .into_iter()
            .find(|(_, t)| t.isfinite().all().int64_value(&[]) == 0)
            .map(|(k, _)| k)
    }

    /// Writes networks, targets and optimizer state into `dir` (which must exist).
    pub fn save(&self, dir: &Path) -> Result<()> {
        self.vs.save(dir.join("online.ot"))?;
        self.target_vs.save(dir.join("target.ot"))?;
        self.optim.save(&dir.join("optimizer.ot"))
    }

    /// Restores what [`save`](Self::save) wrote; counters and rng are restored by the caller.
    pub fn load(&mut self, dir: &Path) -> Result<()> {
        for (name, vs) in [
            ("online.ot", &mut self.vs),
            ("target.ot", &mut self.target_vs),
        ] {
            crate::tensors::load_var_store(vs, &dir.join(name))?;
        }
        self.policy.invalidate_weights();
        self.optim.load(&dir.join("optimizer.ot"))
    }
}

/// Refuses sizes whose networks and batches would not fit in this machine's memory, before
/// libtorch tries (and aborts on) the allocation.
pub fn check_fits(config: &LearnerConfig, shape: &EpisodeShape) -> Result<()> {
    let need = config.memory_estimate(shape);
    let have = machine_memory().unwrap_or(u64::MAX);
    if need > have {
        return Err(ModelError::Config {
            field: "model.rnn_hidden".into(),
            reason: format!(
                "model.rnn_hidden {}, model.mixing_embed {}, model.hypernet_embed {} and \
                 replay.batch_size {} need about {:.1} GiB for this env, more than this \
                 machine's {:.1} GiB",
                config.model.rnn_hidden,
                config.model.mixing_embed,
                config.model.hypernet_embed,
                config.batch_size,
                need as f64 / GIB,
                have as f64 / GIB
            ),
        });
    }
    Ok(())
}

const GIB: f64 = (1u64 << 30) as f64;

/// Physical memory in bytes (Linux `/proc/meminfo`); `None` where unknown.
fn machine_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::tests::{episode, shape};
    use crate::config::AlgorithmKind;

    fn learner(kind: AlgorithmKind) -> Learner {
        let mut c = LearnerConfig::new(kind);
        c.model.rnn_hidden = 8;
        c.model.mixing_embed = 4;
        c.model.hypernet_embed = 8;
        Learner::new(c, shape(), Device::Cpu, 7).unwrap()
    }

    #[test]
    fn padding_does_not_change_the_loss() {
        // The same episode alone, and padded next to a longer one: the padded slots of the
        // short episode must not contribute, so its per-step loss terms are unchanged.
        let l = learner(AlgorithmKind::Qmix);
        let short = episode(2, 0.0);
        let long = episode(5, 1.0);
        let alone = EpisodeBatch::from_episodes(&[&short]);
        let padded = EpisodeBatch::from_episodes(&[&short, &long]);
        let terms = |batch: &EpisodeBatch| {
            let states = l.batch_states(batch);
            let inputs = l.policy.agent.batch_inputs(batch);
            let qs = l.agent_qs(batch);
            let (y, mask) = l.targets(batch, &inputs, &states, &qs);
            to_vec(&(y * mask).get(0))
        };
        let a = terms(&alone);
        let p = terms(&padded);
        assert_eq!(a.len(), 2);
        assert!(p[2..].iter().all(|&v| v == 0.0), "padding leaked: {p:?}");
        for (x, y) in a.iter().zip(&p) {
            assert!((x - y).abs() < 1e-5, "{a:?} vs {p:?}");
        }
    }

    #[test]
    fn masking_imagined_steps_drops_exactly_them_from_the_loss() {
        let mut l = learner(AlgorithmKind::Qmix);
        let mut e = episode(5, 1.0);
        e.imagined[..2].iter_mut().for_each(|i| *i = true);
        let batch = EpisodeBatch::from_episodes(&[&e]);
        let mask_of = |l: &Learner| {
            let states = l.batch_states(&batch);
            let inputs = l.policy.agent.batch_inputs(&batch);
            let qs = l.agent_qs(&batch);
            to_vec(&l.targets(&batch, &inputs, &states, &qs).1)
        };
        assert_eq!(mask_of(&l), vec![1.0; 5], "imagined steps train by default");
        l.mask_imagined = true;
        assert_eq!(mask_of(&l), vec![0.0, 0.0, 1.0, 1.0, 1.0]);
    }

    #[test]
    fn training_reduces_loss_on_a_fixed_batch_and_targets_update_on_schedule() {
        for kind in [AlgorithmKind::Qmix, AlgorithmKind::Vdn] {
            let mut l = learner(kind);
            let eps: Vec<_> = (0..4).map(|i| episode(3 + i, i as f32)).collect();
            let refs: Vec<_> = eps.iter().collect();
            let batch = EpisodeBatch::from_episodes(&refs);
            let first = l.train(&batch).unwrap();
            let mut last = first;
            for _ in 0..60 {
                last = l.train(&batch).unwrap();
            }
            assert!(last.loss < first.loss, "{kind:?}: {first:?} -> {last:?}");
            assert!(first.grad_norm > 0.0);
            assert!(!l.maybe_update_targets(199).unwrap());
            assert!(l.maybe_update_targets(200).unwrap());
            assert!(!l.maybe_update_targets(300).unwrap());
        }
    }

    #[test]
    fn a_non_finite_parameter_stops_training_and_is_named() {
        let mut l = learner(AlgorithmKind::Qmix);
        assert_eq!(l.first_non_finite_parameter(), None);
        let batch = EpisodeBatch::from_episodes(&[&episode(4, 1.0)]);
        l.train(&batch).unwrap();
        let (name, t) =
            l.vs.variables()
                .into_iter()
                .find(|(k, _)| k.contains("mixer"))
                .unwrap();
        tch::no_grad(|| {
            let _ = t.get(0).fill_(f64::NAN);
        });
        let err = l.train(&batch).unwrap_err().to_string();
        assert!(err.contains("update 2"), "{err}");
        assert!(err.contains("not finite"), "{err}");
        // A NaN weight poisons the loss first, before any step is taken.
        assert!(err.contains("TD loss") || err.contains(&name), "{err}");
        assert_eq!(l.counters.updates, 1, "the failed update is not counted");
    }

    #[test]
    fn a_huge_learning_rate_is_caught_at_the_first_non_finite_value() {
        let mut c = LearnerConfig::new(AlgorithmKind::Qmix);
        c.model.rnn_hidden = 8;
        c.model.mixing_embed = 4;
        c.model.hypernet_embed = 8;
        c.algorithm.lr = 1e30;
        let mut l = Learner::new(c, shape(), Device::Cpu, 7).unwrap();
        let batch = EpisodeBatch::from_episodes(&[&episode(4, 1.0), &episode(3, 2.0)]);
        let failed = (0..50).map(|_| l.train(&batch)).find_map(|r| r.err());
        let err = failed
            .expect("lr = 1e30 must blow up within 50 updates")
            .to_string();
        assert!(err.contains("not finite"), "{err}");
    }

    #[test]
    fn sizes_that_cannot_fit_in_memory_are_refused_before_allocating() {
        let mut c = LearnerConfig::new(AlgorithmKind::Qmix);
        c.model.rnn_hidden = crate::config::MAX_WIDTH;
        c.model.hypernet_embed = crate::config::MAX_WIDTH;
        c.model.mixing_embed = crate::config::MAX_WIDTH;
        let err = Learner::new(c, shape(), Device::Cpu, 7)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("model.rnn_hidden") && err.contains("GiB"),
            "{err}"
        );
    }

    #[test]
    fn checkpoint_round_trip_restores_identical_updates() {
        let dir = std::env::temp_dir().join(format!("iie-models-ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let eps: Vec<_> = (0..3).map(|i| episode(4, i as f32)).collect();
        let refs: Vec<_> = eps.iter().collect();
        let batch = EpisodeBatch::from_episodes(&refs);
        let mut a = learner(AlgorithmKind::Qmix);
        a.train(&batch).unwrap();
        a.save(&dir).unwrap();
        let mut b = learner(AlgorithmKind::Qmix);
        // Move b away from a first so the load must do the work.
        b.train(&EpisodeBatch::from_episodes(&[&eps[0]])).unwrap();
        b.load(&dir).unwrap();
        let (sa, sb) = (a.train(&batch).unwrap(), b.train(&batch).unwrap());
        assert_eq!(sa, sb);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn q_tot_converges_to_the_discounted_return_on_a_fixed_task() {
        // Every episode: 5 steps, reward 1 each, terminated at the end, one available action.
        // The only consistent Q_tot at slot t is sum_{k<5-t} gamma^k; an overestimating learner
        // (wrong bootstrap, masking, or optimizer) drifts above it.
        let mut c = LearnerConfig::new(AlgorithmKind::Qmix);
        c.model.rnn_hidden = 16;
        c.model.mixing_embed = 8;
        c.model.hypernet_embed = 16;
        let mut l = Learner::new(c, shape(), Device::Cpu, 3).unwrap();
        let eps: Vec<_> = (0..8)
            .map(|i| {
                let mut e = episode(5, i as f32);
                e.rewards.iter_mut().for_each(|r| *r = 1.0);
                e.actions.iter_mut().for_each(|a| *a = 0);
                // Only action 0 exists, so no untried action can be bootstrapped from.
                e.avail
                    .iter_mut()
                    .enumerate()
                    .for_each(|(k, a)| *a = f32::from(k % 3 == 0));
                e
            })
            .collect();
        let refs: Vec<_> = eps.iter().collect();
        let batch = EpisodeBatch::from_episodes(&refs);
        for update in 0..1500u64 {
            l.train(&batch).unwrap();
            l.maybe_update_targets(update).unwrap();
        }
        let states = l.batch_states(&batch);
        let qs = l.agent_qs(&batch);
        let actions = Tensor::from_slice(&batch.actions).view([8, 6, 2, 1]);
        let chosen = qs.gather(3, &actions, false).squeeze_dim(3);
        let q_tot = to_vec(&l.mix(&chosen, &states));
        let gamma: f32 = 0.99;
        for slot in 0..5 {
            let want: f32 = (0..5 - slot).map(|k| gamma.powi(k as i32)).sum();
            let got: Vec<f32> = (0..8).map(|e| q_tot[e * 6 + slot]).collect();
            let mean = got.iter().sum::<f32>() / 8.0;
            let worst = got.iter().map(|q| (q - want).abs()).fold(0.0, f32::max);
            assert!(
                (mean - want).abs() < 0.25 && worst < 0.5,
                "slot {slot}: Q_tot {got:?} vs return {want}"
            );
        }
    }
}
