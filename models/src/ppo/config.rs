//! `[algorithm.ppo]`: MAPPO / IPPO's keys, with the MAPPO paper's SMAC values (Yu et al. 2022,
//! table of common hyperparameters; `onpolicy/config.py` of marlbenchmark/on-policy), and the
//! rule for the value-based `[algorithm]` keys that mean nothing to PPO.

use serde::{Deserialize, Serialize};

use crate::config::{AlgorithmConfig, EpsilonSchedule, OptimizerKind, TargetKind};
use crate::error::Result;
use crate::validate::{invalid, Validate};

/// How the critic's error is scored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ValueLoss {
    /// Huber with `huber_delta` (the reference's `use_huber_loss`, delta 10).
    Huber,
    /// Half the squared error (the reference's `mse_loss`).
    Mse,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoSettings {
    /// The surrogate's ratio clip, and the clipped value loss's range.
    pub clip: f64,
    /// Passes over each rollout.
    pub epochs: u32,
    /// Minibatches per epoch, split by episode (1: the whole rollout, the reference's SMAC
    /// `num_mini_batch`).
    pub mini_batches: u32,
    /// GAE's lambda (gamma is `algorithm.gamma`).
    pub gae_lambda: f64,
    pub entropy_coef: f64,
    pub value_loss: ValueLoss,
    pub huber_delta: f64,
    /// The reference's clipped value loss (`use_clipped_value_loss`): the max of the losses of
    /// the new value and of the old value moved by at most `clip`.
    pub value_clip: bool,
    pub value_loss_coef: f64,
    /// Normalise value targets by running statistics (the reference's `ValueNorm`).
    pub value_norm: bool,
    /// Normalise advantages over the rollout to zero mean and unit deviation.
    pub advantage_norm: bool,
    /// Adam's epsilon (PPO always uses Adam with `algorithm.lr`).
    pub adam_eps: f64,
}

impl Default for PpoSettings {
    fn default() -> Self {
        Self {
            clip: 0.2,
            epochs: 5,
            mini_batches: 1,
            gae_lambda: 0.95,
            entropy_coef: 0.01,
            value_loss: ValueLoss::Huber,
            huber_delta: 10.0,
            value_clip: true,
            value_loss_coef: 1.0,
            value_norm: true,
            advantage_norm: true,
            adam_eps: 1e-5,
        }
    }
}

impl Validate for PpoSettings {
    fn validate(&self) -> Result<()> {
        let bad = |field: &str, reason: &str| invalid(&format!("algorithm.ppo.{field}"), reason);
        // Each check is "not in the range", so NaN fails it.
        if !(self.clip > 0.0 && self.clip < 1.0) {
            return bad("clip", "must be in (0, 1) (MAPPO: 0.2)");
        }
        if !(1..=1000).contains(&self.epochs) {
            return bad("epochs", "must be in 1..=1000 (MAPPO: 5)");
        }
        if !(1..=1024).contains(&self.mini_batches) {
            return bad(
                "mini_batches",
                "must be in 1..=1024 and at most run.parallel_envs (MAPPO: 1)",
            );
        }
        if !(0.0..=1.0).contains(&self.gae_lambda) {
            return bad("gae_lambda", "must be in [0, 1] (MAPPO: 0.95)");
        }
        if !(self.entropy_coef.is_finite() && self.entropy_coef >= 0.0) {
            return bad("entropy_coef", "must be a finite number >= 0 (MAPPO: 0.01)");
        }
        if !(self.huber_delta.is_finite() && self.huber_delta > 0.0) {
            return bad("huber_delta", "must be a finite number > 0 (MAPPO: 10)");
        }
        if !(self.value_loss_coef.is_finite() && self.value_loss_coef > 0.0) {
            return bad("value_loss_coef", "must be a finite number > 0 (MAPPO: 1)");
        }
        if !(self.adam_eps.is_finite() && self.adam_eps > 0.0) {
            return bad("adam_eps", "must be a finite number > 0 (MAPPO: 1e-5)");
        }
        Ok(())
    }
}

/// The rule for `[algorithm]` under PPO: the value-based keys (replay, targets, exploration)
/// must keep their defaults, i.e. be left out, since PPO has no use for them; a changed one is
/// refused by name rather than silently ignored. `[algorithm.ppo]` is refused for the
/// value-based kinds.
pub fn check_algorithm(c: &AlgorithmConfig) -> Result<()> {
    if !c.kind.is_on_policy() {
        if c.ppo.is_some() {
            return invalid(
                "algorithm.ppo",
                "is only for kind = \"mappo\" or \"ippo\"; remove it",
            );
        }
        return Ok(());
    }
    let d = AlgorithmConfig::new(c.kind);
    let unused = [
        ("optimizer", c.optimizer != OptimizerKind::Rmsprop),
        ("rms_alpha", c.rms_alpha != d.rms_alpha),
        ("rms_eps", c.rms_eps != d.rms_eps),
        (
            "target_update_episodes",
            c.target_update_episodes != d.target_update_episodes,
        ),
        ("targets", c.targets != TargetKind::OneStep),
        ("td_lambda", c.td_lambda != d.td_lambda),
        ("double_q", c.double_q != d.double_q),
        ("truncation", c.truncation != d.truncation),
        ("epsilon", c.epsilon != EpsilonSchedule::default()),
        ("wqmix_alpha", c.wqmix_alpha != d.wqmix_alpha),
    ];
    if let Some((key, _)) = unused.iter().find(|(_, changed)| *changed) {
        return invalid(
            &format!("algorithm.{key}"),
            "is a value-based (QMIX) setting that mappo and ippo do not use; remove it (PPO \
             samples from its policy instead of epsilon-greedy, always uses Adam with \
             algorithm.ppo.adam_eps, and has no target networks; its keys are gamma, lr, \
             grad_clip and the [algorithm.ppo] table)",
        );
    }
    match &c.ppo {
        Some(p) => p.validate(),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{AlgorithmKind, Truncation};
    use crate::error::ModelError;

    fn ppo(c: &mut AlgorithmConfig) -> &mut PpoSettings {
        c.ppo.as_mut().expect("ppo")
    }

    fn field_of(c: &AlgorithmConfig) -> String {
        match c.validate() {
            Err(ModelError::Config { field, .. }) => field,
            other => panic!("expected a config error, got {other:?}"),
        }
    }

    #[test]
    fn defaults_are_the_mappo_paper_table() {
        let c = AlgorithmConfig::new(AlgorithmKind::Mappo);
        let p = c.ppo.clone().expect("mappo has ppo settings");
        assert_eq!((p.clip, p.epochs, p.gae_lambda), (0.2, 5, 0.95));
        assert_eq!(
            (p.entropy_coef, p.huber_delta, p.adam_eps),
            (0.01, 10.0, 1e-5)
        );
        assert_eq!((c.lr, c.gamma, c.grad_clip), (5e-4, 0.99, 10.0));
        assert!(c.validate().is_ok());
        assert!(AlgorithmConfig::new(AlgorithmKind::Qmix).ppo.is_none());
    }

    #[test]
    fn bad_ppo_numbers_and_value_based_keys_are_refused_by_field() {
        type Edit = fn(&mut AlgorithmConfig);
        let cases: [(&str, Edit); 13] = [
            ("algorithm.ppo.clip", |c| ppo(c).clip = f64::NAN),
            ("algorithm.ppo.clip", |c| ppo(c).clip = 1.5),
            ("algorithm.ppo.epochs", |c| ppo(c).epochs = 0),
            ("algorithm.ppo.mini_batches", |c| ppo(c).mini_batches = 0),
            ("algorithm.ppo.gae_lambda", |c| ppo(c).gae_lambda = -0.1),
            ("algorithm.ppo.entropy_coef", |c| {
                ppo(c).entropy_coef = f64::INFINITY
            }),
            ("algorithm.ppo.adam_eps", |c| ppo(c).adam_eps = 0.0),
            ("algorithm.ppo.huber_delta", |c| ppo(c).huber_delta = -1.0),
            ("algorithm.optimizer", |c| c.optimizer = OptimizerKind::Adam),
            ("algorithm.epsilon", |c| c.epsilon.anneal_steps = 10),
            ("algorithm.targets", |c| c.targets = TargetKind::TdLambda),
            ("algorithm.truncation", |c| {
                c.truncation = Truncation::Terminal
            }),
            ("algorithm.target_update_episodes", |c| {
                c.target_update_episodes = 5
            }),
        ];
        for (field, edit) in cases {
            for kind in [AlgorithmKind::Mappo, AlgorithmKind::Ippo] {
                let mut c = AlgorithmConfig::new(kind);
                edit(&mut c);
                assert_eq!(field_of(&c), field, "{kind:?}");
            }
        }
        let mut q = AlgorithmConfig::new(AlgorithmKind::Qmix);
        q.ppo = Some(PpoSettings::default());
        assert_eq!(field_of(&q), "algorithm.ppo");
    }
}
