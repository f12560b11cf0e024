//! The probability alpha of starting an episode from the real initial state s0.

use serde::{Deserialize, Serialize};

/// alpha = `start` for the first `pretrain_steps` env steps (the imagination model's
/// pretraining), then linear from `start` to `end` over `anneal_steps`, then `end`.
/// Paper: 50k / 50k for 2M-step maps, 100k / 100k for 5M-step maps, 1.0 -> 0.5.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AlphaSchedule {
    pub pretrain_steps: u64,
    pub anneal_steps: u64,
    pub start: f64,
    pub end: f64,
}

impl Default for AlphaSchedule {
    fn default() -> Self {
        Self {
            pretrain_steps: 50_000,
            anneal_steps: 50_000,
            start: 1.0,
            end: 0.5,
        }
    }
}

impl AlphaSchedule {
    pub fn alpha(&self, t_env: u64) -> f64 {
        if t_env < self.pretrain_steps {
            return self.start;
        }
        let into = (t_env - self.pretrain_steps) as f64;
        let frac = if self.anneal_steps == 0 {
            1.0
        } else {
            (into / self.anneal_steps as f64).min(1.0)
        };
        self.start + (self.end - self.start) * frac
    }

    /// Algorithm 2, line 4: imagine when `z > alpha` for `z ~ U(0, 1)`.
    pub fn imagine(&self, t_env: u64, z: f64) -> bool {
        z > self.alpha(t_env)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alpha_is_one_while_pretraining_then_anneals_to_half() {
        let s = AlphaSchedule::default();
        assert_eq!(s.alpha(0), 1.0);
        assert_eq!(s.alpha(49_999), 1.0);
        assert_eq!(s.alpha(50_000), 1.0);
        assert!((s.alpha(75_000) - 0.75).abs() < 1e-12);
        assert_eq!(s.alpha(100_000), 0.5);
        assert_eq!(s.alpha(10_000_000), 0.5);
        assert!(!s.imagine(10, 0.999_999), "never imagine while pretraining");
        assert!(s.imagine(100_000, 0.6) && !s.imagine(100_000, 0.4));
    }
}
