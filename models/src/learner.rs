//! The QMIX / VDN / QPLEX learner: online and target networks, double-Q TD targets, masked TD
//! loss. Weighted QMIX (CW / OW) adds its central networks and weighted loss from `weighted`;
//! QPLEX's mixer also takes the agents' values and the joint action (`joint`).

use std::path::Path;

use serde::{Deserialize, Serialize};
use tch::{nn, Device, Kind, Tensor};

use iie_framework::episode::{EpisodeBatch, EpisodeShape};

use crate::agent::RnnAgent;
use crate::config::{LearnerConfig, OptimizerKind};
use crate::error::{ModelError, Result};
use crate::live_rows::LiveRows;
use crate::mixer::Mixer;
use crate::optim::{Optimizer, Params, Rule};
use crate::policy::{Exploration, QPolicy};
use crate::ppo::Ppo;
use crate::validate::Validate;

mod fits;
mod joint;
mod td;
mod weighted;

pub use fits::check_fits;

use weighted::Central;
pub use weighted::WeightedStats;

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
    /// Online networks under `agent/` and `mixer/` (weighted QMIX: and `central_agent/`,
    /// `central_mixer/`, so saves, loads, target copies and the optimizer cover them too).
    pub vs: nn::VarStore,
    target_vs: nn::VarStore,
    /// Acting policy; owns the online agent network (weighted QMIX acts with its QMIX agents).
    pub policy: QPolicy,
    /// The QMIX / VDN mixer. For weighted QMIX this is its monotonic QMIX mixer, never the
    /// central one: IIE's influence (`iie::influence`) goes through `mixer`, so it is measured on
    /// the Q_tot whose greedy actions the agents take.
    pub mixer: Mixer,
    target_agent: RnnAgent,
    target_mixer: Mixer,
    /// Weighted QMIX's central Q-hat* networks; `None` for QMIX and VDN.
    central: Option<Central>,
    /// What the last weighted update measured beyond [`TrainStats`].
    last_weighted: Option<WeightedStats>,
    /// MAPPO / IPPO's critic, its optimiser and value normaliser; `None` for the value-based
    /// kinds. With it, `policy.agent` is the actor and `optim` steps it (Adam).
    pub ppo: Option<Ppo>,
    optim: Optimizer,
    pub counters: LearnerCounters,
    /// Leave imagined transitions out of the TD loss (IIE's `imagined_in_loss = false`): the
    /// GRU still runs over them, so the real part starts from the warmed hidden state, and
    /// the last imagined step's successor is only bootstrapped from.
    pub mask_imagined: bool,
    /// Run the target networks' forward on a second thread during each update (the run's
    /// `learner_threads = 2`). Same result either way; see `train` for when it pays.
    pub concurrent_target: bool,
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
        let (vs, target_vs, agent, mixer, target_agent, target_mixer, central) =
            crate::seeding::with_torch_seed(seed as i64, || -> Result<_> {
                let vs = nn::VarStore::new(device);
                let mut target_vs = nn::VarStore::new(device);
                let build = |vs: &nn::VarStore| {
                    let agent = RnnAgent::new(vs.root() / "agent", shape, config.model.rnn_hidden);
                    let mixer = Mixer::new(
                        config.algorithm.kind,
                        vs.root() / "mixer",
                        &shape,
                        &config.model,
                    );
                    (agent, mixer)
                };
                let (agent, mixer) = build(&vs);
                let (target_agent, target_mixer) = build(&target_vs);
                // Built after the QMIX networks, which thus start as a QMIX run's of this seed.
                let central = Central::new(&vs, &target_vs, &config, shape);
                target_vs.copy(&vs)?;
                Ok((
                    vs,
                    target_vs,
                    agent,
                    mixer,
                    target_agent,
                    target_mixer,
                    central,
                ))
            })?;
        let rule = match (&config.algorithm.ppo, config.algorithm.optimizer) {
            (Some(p), _) if config.algorithm.kind.is_on_policy() => crate::ppo::learner::adam(p),
            (_, OptimizerKind::Rmsprop) => Rule::Rmsprop {
                alpha: config.algorithm.rms_alpha,
                eps: config.algorithm.rms_eps,
            },
            (_, OptimizerKind::Adam) => Rule::ADAM,
        };
        let optim = Optimizer::new(&vs, Params::ByName, rule, config.algorithm.lr);
        let mut policy = QPolicy::new(
            agent,
            config.algorithm.epsilon,
            seed ^ 0x9E37_79B9_7F4A_7C15,
        );
        // Built after the actor, which thus starts as a QMIX agent of this seed would.
        let ppo = config
            .algorithm
            .kind
            .is_on_policy()
            .then(|| Ppo::new(&config, shape, device, seed));
        if ppo.is_some() {
            policy.exploration = Exploration::Softmax;
        }
        Ok(Self {
            config,
            shape,
            vs,
            target_vs,
            policy,
            mixer,
            target_agent,
            target_mixer,
            central,
            last_weighted: None,
            ppo,
            optim,
            counters: LearnerCounters::default(),
            mask_imagined: false,
            concurrent_target: false,
        })
    }

    pub fn device(&self) -> Device {
        self.vs.device()
    }

    /// The columns this learner adds to every metrics row after the trainer's fixed ones:
    /// PPO's diagnostics for `mappo` / `ippo`, the loss parts and mean weight for `cw_qmix` /
    /// `ow_qmix`, none for the others.
    pub fn extra_columns(&self) -> &'static [&'static str] {
        if self.ppo.is_some() {
            &crate::ppo::PPO_COLUMNS
        } else if self.config.algorithm.kind.is_weighted() {
            &weighted::WEIGHTED_COLUMNS
        } else {
            &[]
        }
    }

    /// The values of [`extra_columns`](Self::extra_columns) at the last update (`None`
    /// before one).
    pub fn extra_stats(&self) -> Option<Vec<f64>> {
        if let Some(ppo) = &self.ppo {
            let p = ppo.last?;
            return Some(vec![
                p.policy_loss,
                p.value_loss,
                p.entropy,
                p.approx_kl,
                p.clip_fraction,
            ]);
        }
        let w = self.last_weighted?;
        Some(vec![w.qmix_loss, w.central_loss, w.weight_mean])
    }

    /// MAPPO / IPPO: trains on each round's fresh episodes ([`train`](Self::train) takes the
    /// rollout) instead of replay samples.
    pub fn is_on_policy(&self) -> bool {
        self.ppo.is_some()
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
        let inputs = self.target_agent.batch_inputs(batch);
        let (b, t, n, _) = inputs.size4().expect("agent inputs are [B, T, N, in]");
        self.target_agent_qs_from(&inputs, &LiveRows::all(t, b * n))
    }

    /// As [`target_agent_qs`](Self::target_agent_qs) from inputs built by `batch_inputs` (the
    /// online and target agents take the same inputs).
    fn target_agent_qs_from(&self, inputs: &Tensor, live: &LiveRows) -> Tensor {
        tch::no_grad(|| {
            if self.config.model.fused_gru {
                self.target_agent.forward_live(inputs, live)
            } else {
                self.target_agent.forward_seq(inputs, false)
            }
        })
    }

    /// Online mixer on arbitrary chosen-action Qs `[B, T, N]` and states `[B, T, S]` -> `[B, T]`
    /// (QPLEX: with the Qs as the agents' values too, see [`Mixer::forward`]).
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
        if self.ppo.is_some() {
            return Ok(false); // PPO has no target networks
        }
        if episode - self.counters.last_target_update_episode
            >= self.config.algorithm.target_update_episodes
        {
            self.target_vs.copy(&self.vs)?;
            self.counters.last_target_update_episode = episode;
            return Ok(true);
        }
        Ok(false)
    }

    /// One gradient step on `batch` (MAPPO / IPPO: one PPO update, `epochs` x `mini_batches`
    /// steps, on the rollout `batch`).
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
        if let Some(ppo) = self.ppo.as_mut() {
            let update = self.counters.updates + 1;
            let stats = ppo.train(&self.policy.agent, &mut self.optim, batch, update)?;
            self.policy.invalidate_weights();
            if let Some(name) = self.first_non_finite_parameter() {
                return Err(ModelError::NonFinite {
                    update,
                    what: format!("parameter `{name}` after the step"),
                });
            }
            self.counters.updates = update;
            return Ok(stats);
        }
        let (b, t, n) = (
            batch.batch_size as i64,
            batch.max_t as i64,
            self.shape.n_agents as i64,
        );
        // Longest first, so that the agent networks compute only the slots episodes have
        // (`LiveRows`); the loss is a masked mean, which the order does not change.
        let sorted = batch.longest_first();
        let batch = sorted.as_ref().unwrap_or(batch);
        // The per-step path stays pymarl's reference: every padded slot computed.
        let live = if self.config.model.fused_gru {
            LiveRows::of_batch(batch, self.device())
        } else {
            LiveRows::all(
                batch.max_t as i64,
                (batch.batch_size * self.shape.n_agents) as i64,
            )
        };
        let states = self.batch_states(batch);
        let agent = &self.policy.agent;
        let inputs = agent.batch_inputs(batch);
        let fused = self.config.model.fused_gru;
        // The target agents' forward needs only the inputs, so with `concurrent_target` it
        // runs on a second thread while this one runs the online forward; the result is the
        // same on either thread. Dense 3m alone on the 2-core build machine: whole trainings
        // 1.2x faster; two trainings side by side, 8-14% slower in all; with 2 libtorch
        // threads as well, slower (`results/qmix_bench.md`). So it is opt-in.
        let concurrent = fused && self.central.is_none() && self.concurrent_target;
        let target_job = concurrent.then(|| {
            let (net, inputs, live) = (
                self.target_agent.fused(),
                inputs.shallow_clone(),
                live.shallow_clone(),
            );
            move || {
                // OpenMP keeps the thread count per thread: without this a new thread runs
                // every op on the default (all cores), spinning against the online forward.
                crate::apply_torch_threads();
                tch::no_grad(|| net.forward_live(&inputs, &live))
            }
        });
        let ((qs, tape), target_qs) = std::thread::scope(|scope| {
            let target = target_job.map(|job| scope.spawn(job));
            let online = if fused {
                let (qs, tape) = agent.forward_train_live(&inputs, &live);
                (qs, Some(tape))
            } else {
                (agent.forward_seq(&inputs, false), None)
            };
            let target_qs = target.map(|handle| {
                handle
                    .join()
                    .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
            });
            (online, target_qs)
        });
        let actions = Tensor::from_slice(&batch.actions)
            .view([b, t, n, 1])
            .to_device(self.device());
        let chosen_tot = Self::mixed(
            &self.mixer,
            &qs.narrow(1, 0, t - 1),
            &actions.narrow(1, 0, t - 1),
            &self.unavailable(batch).narrow(1, 0, t - 1),
            &states.narrow(1, 0, t - 1),
            live.slot_index(t - 1, self.device()).as_ref(),
        );
        let (y, mask, central) = match &self.central {
            None => {
                let target_qs =
                    target_qs.unwrap_or_else(|| self.target_agent_qs_from(&inputs, &live));
                let (y, mask) = self.targets(batch, &target_qs, &states, &qs, &live);
                (y, mask, None)
            }
            Some(c) => {
                let (terms, tape) = c.terms(self, batch, &inputs, &states, &qs, &actions, &live);
                (
                    terms.y.shallow_clone(),
                    self.loss_mask(batch),
                    Some((c, terms, tape)),
                )
            }
        };
        let td = (&chosen_tot - &y) * &mask;
        let count = mask.sum(Kind::Float).clamp_min(1.0);
        let (loss, weighted, central_tape) = match central {
            None => (
                td.square().sum(Kind::Float) / &count * self.loss_scale(),
                None,
                None,
            ),
            Some((c, terms, tape)) => {
                let (loss, stats) = c.loss(&chosen_tot, &terms, &mask, &count);
                (loss, Some(stats), tape)
            }
        };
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
        if let Some(tape) = central_tape {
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
        self.last_weighted = weighted;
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

    /// CW / OW-QMIX's loss parts and mean weight at the last update; `None` for QMIX and VDN
    /// (and before the first update).
    pub fn weighted_stats(&self) -> Option<WeightedStats> {
        self.last_weighted
    }

    /// The name of the first online or target parameter holding a NaN or infinity, if any.
    pub fn first_non_finite_parameter(&self) -> Option<String> {
        let target = self.target_vs.variables().into_iter();
        crate::tensors::first_non_finite(
            self.vs
                .variables()
                .into_iter()
                .chain(target.map(|(k, v)| (format!("target.{k}"), v))),
        )
        .or_else(|| self.ppo.as_ref()?.first_non_finite_parameter())
    }

    /// Writes networks, targets and optimizer state into `dir` (which must exist).
    pub fn save(&self, dir: &Path) -> Result<()> {
        self.vs.save(dir.join("online.ot"))?;
        self.target_vs.save(dir.join("target.ot"))?;
        if let Some(ppo) = &self.ppo {
            ppo.save(dir)?;
        }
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
        if let Some(ppo) = self.ppo.as_mut() {
            ppo.load(dir)?;
        }
        self.optim.load(&dir.join("optimizer.ot"))
    }
}

#[cfg(test)]
mod tests;
