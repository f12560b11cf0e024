//! The `[algorithm]` table of a recipe: which learner, and its knobs. pymarl's QMIX defaults.

use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};

/// `kind = "qmix" | "vdn"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AlgorithmKind {
    Qmix,
    Vdn,
}

impl AlgorithmKind {
    pub const ALL: [&'static str; 2] = ["qmix", "vdn"];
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

/// Every learner knob; `[algorithm]` in a recipe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearnerConfig {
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
    #[serde(default)]
    pub epsilon: EpsilonSchedule,
    #[serde(default = "d::batch")]
    pub batch_size: usize,
    /// Episodes kept in replay.
    #[serde(default = "d::buffer")]
    pub buffer_size: usize,
    #[serde(default = "d::hidden")]
    pub rnn_hidden: i64,
    #[serde(default = "d::embed")]
    pub mixing_embed: i64,
    #[serde(default = "d::hyper")]
    pub hypernet_embed: i64,
    /// Run the GRU over whole sequences in one op (false: pymarl's per-step loop, for benches).
    #[serde(default = "d::yes")]
    pub fused_gru: bool,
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
    pub fn batch() -> usize {
        32
    }
    pub fn buffer() -> usize {
        5000
    }
    pub fn hidden() -> i64 {
        64
    }
    pub fn embed() -> i64 {
        32
    }
    pub fn hyper() -> i64 {
        64
    }
}

impl LearnerConfig {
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
            epsilon: EpsilonSchedule::default(),
            batch_size: d::batch(),
            buffer_size: d::buffer(),
            rnn_hidden: d::hidden(),
            mixing_embed: d::embed(),
            hypernet_embed: d::hyper(),
            fused_gru: true,
        }
    }

    pub fn validate(&self) -> Result<()> {
        let bad = |field: &str, reason: &str| {
            Err(ModelError::Config {
                field: field.into(),
                reason: reason.into(),
            })
        };
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad("gamma", "must be in [0, 1]");
        }
        if !(0.0..=1.0).contains(&self.td_lambda) {
            return bad("td_lambda", "must be in [0, 1]");
        }
        if self.lr <= 0.0 {
            return bad("lr", "must be positive");
        }
        if self.batch_size == 0 || self.buffer_size < self.batch_size {
            return bad("batch_size", "must be positive and at most buffer_size");
        }
        if self.rnn_hidden <= 0 || self.mixing_embed <= 0 || self.hypernet_embed <= 0 {
            return bad("rnn_hidden", "network sizes must be positive");
        }
        if self.target_update_episodes == 0 {
            return bad("target_update_episodes", "must be positive");
        }
        if !(0.0..=1.0).contains(&self.epsilon.start) || !(0.0..=1.0).contains(&self.epsilon.finish)
        {
            return bad("epsilon", "start and finish must be in [0, 1]");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn epsilon_decays_linearly_then_holds() {
        let s = EpsilonSchedule::default();
        assert_eq!(s.at(0), 1.0);
        assert!((s.at(25_000) - 0.525).abs() < 1e-12);
        assert!((s.at(50_000) - 0.05).abs() < 1e-12);
        assert!((s.at(1_000_000) - 0.05).abs() < 1e-12);
        let flat = EpsilonSchedule {
            anneal_steps: 0,
            ..s
        };
        assert_eq!(flat.at(0), 0.05);
    }

    #[test]
    fn defaults_are_pymarl_qmix() {
        let c = LearnerConfig::new(AlgorithmKind::Qmix);
        assert_eq!((c.lr, c.rms_alpha, c.rms_eps), (5e-4, 0.99, 1e-5));
        assert_eq!((c.gamma, c.grad_clip), (0.99, 10.0));
        assert_eq!(c.target_update_episodes, 200);
        assert!(c.validate().is_ok());
        let bad = LearnerConfig { gamma: 1.5, ..c };
        assert!(bad.validate().unwrap_err().to_string().contains("gamma"));
    }
}
