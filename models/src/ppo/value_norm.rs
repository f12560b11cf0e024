//! Running normalisation of value targets, as the MAPPO reference's `ValueNorm`
//! (`onpolicy/utils/valuenorm.py`): exponentially weighted mean and mean square with weight
//! `beta` per update and a debiasing term (so the first updates are not pulled towards 0), a
//! variance floor of 1e-2. The critic learns normalised returns; GAE denormalises its values.
//! Kept in f64 on the host and checkpointed (bincode, bit-exact), so a resumed run normalises identically.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ValueNorm {
    pub beta: f64,
    pub running_mean: f64,
    pub running_mean_sq: f64,
    pub debiasing_term: f64,
}

/// The reference's constants.
const BETA: f64 = 0.99999;
const EPSILON: f64 = 1e-5;
const VAR_FLOOR: f64 = 1e-2;

impl Default for ValueNorm {
    fn default() -> Self {
        Self {
            beta: BETA,
            running_mean: 0.0,
            running_mean_sq: 0.0,
            debiasing_term: 0.0,
        }
    }
}

impl ValueNorm {
    /// One update with a batch's values (one weight per call, not per element, as the
    /// reference's default `per_element_update = False`). An empty batch changes nothing.
    pub fn update(&mut self, values: &[f32]) {
        if values.is_empty() {
            return;
        }
        let n = values.len() as f64;
        let mean = values.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
        let sq = values.iter().map(|&v| f64::from(v).powi(2)).sum::<f64>() / n;
        let w = self.beta;
        self.running_mean = self.running_mean * w + mean * (1.0 - w);
        self.running_mean_sq = self.running_mean_sq * w + sq * (1.0 - w);
        self.debiasing_term = self.debiasing_term * w + (1.0 - w);
    }

    /// The debiased (mean, variance).
    pub fn mean_var(&self) -> (f64, f64) {
        let d = self.debiasing_term.max(EPSILON);
        let mean = self.running_mean / d;
        let var = (self.running_mean_sq / d - mean * mean).max(VAR_FLOOR);
        (mean, var)
    }

    pub fn normalize(&self, x: f64) -> f64 {
        let (m, v) = self.mean_var();
        (x - m) / v.sqrt()
    }

    pub fn denormalize(&self, x: f64) -> f64 {
        let (m, v) = self.mean_var();
        x * v.sqrt() + m
    }

    /// All four numbers are finite (a NaN reward would poison every later target).
    pub fn is_finite(&self) -> bool {
        [
            self.beta,
            self.running_mean,
            self.running_mean_sq,
            self.debiasing_term,
        ]
        .iter()
        .all(|v| v.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_update_debiases_to_the_batch_and_round_trips() {
        let mut n = ValueNorm::default();
        // Before any update: mean 0, variance at the floor (0.01), so x / 0.1.
        assert!((n.normalize(1.0) - 10.0).abs() < 1e-9);
        n.update(&[1.0, 3.0]);
        // One update: debiased mean 2, mean square 5, variance 5 - 4 = 1.
        let (m, v) = n.mean_var();
        assert!((m - 2.0).abs() < 1e-9 && (v - 1.0).abs() < 1e-6, "{m} {v}");
        assert!((n.normalize(4.0) - 2.0).abs() < 1e-6);
        assert!((n.denormalize(n.normalize(7.5)) - 7.5).abs() < 1e-9);
        n.update(&[]);
        assert_eq!(n.mean_var().0, m, "an empty batch changes nothing");
    }

    #[test]
    fn two_updates_weight_by_beta_and_the_variance_is_floored() {
        let mut n = ValueNorm {
            beta: 0.5,
            ..Default::default()
        };
        n.update(&[2.0, 2.0]); // mean 2, sq 4
        n.update(&[4.0]); // mean 4, sq 16
                          // running: mean 0.5*1 + 0.5*4 = 2.5, sq 0.5*2 + 0.5*16 = 9, debias 0.75
                          // -> mean 10/3, mean sq 12, var 12 - 100/9 = 8/9
        let (m, v) = n.mean_var();
        assert!((m - 10.0 / 3.0).abs() < 1e-12, "{m}");
        assert!((v - 8.0 / 9.0).abs() < 1e-12, "{v}");
        let mut c = ValueNorm::default();
        c.update(&[5.0, 5.0, 5.0]);
        assert_eq!(
            c.mean_var().1,
            1e-2,
            "a constant batch has the floor variance"
        );
        c.update(&[f32::NAN]);
        assert!(!c.is_finite());
    }
}
