//! What a metrics row averages: the sums since the last row, kept in the checkpoint so a resumed
//! run's first row covers the same episodes as an uninterrupted one's.

use serde::{Deserialize, Serialize};

use iie_framework::episode::Episode;
use iie_models::learner::TrainStats;

/// Sums since the last metrics row.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Window {
    pub(super) episodes: u64,
    pub(super) returns: f64,
    pub(super) wins: f64,
    pub(super) lengths: f64,
    pub(super) updates: u64,
    pub(super) stats: [f64; 5],
    /// Wall seconds of this window spent before the last checkpoint (so the first row after
    /// a resume divides the restored sums by the time they took, not by the time since).
    #[serde(default)]
    pub(super) elapsed_s: f64,
    /// Per declared env metric: sum of episode means, and episodes that reported it.
    #[serde(default)]
    pub(super) env: MetricSums,
    /// Sums of the learner's extra columns (`Learner::extra_columns`) over the window's
    /// updates that reported them, and how many did.
    #[serde(default)]
    pub(super) learner: Vec<f64>,
    #[serde(default)]
    pub(super) learner_updates: u64,
}

/// Episode means of the env's metrics, summed (see `ResettableMultiAgentEnv::metric_names`).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct MetricSums {
    sums: Vec<f64>,
    episodes: Vec<u64>,
}

impl MetricSums {
    pub(super) fn add(&mut self, means: &[f64]) {
        if self.sums.len() < means.len() {
            self.sums.resize(means.len(), 0.0);
            self.episodes.resize(means.len(), 0);
        }
        for (i, &v) in means.iter().enumerate() {
            if v.is_finite() {
                self.sums[i] += v;
                self.episodes[i] += 1;
            }
        }
    }

    /// The mean over episodes of each metric, `n` of them (NaN where none reported it).
    pub(super) fn means(&self, n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| match (self.sums.get(i), self.episodes.get(i)) {
                (Some(&s), Some(&k)) if k > 0 => s / k as f64,
                _ => f64::NAN,
            })
            .collect()
    }
}

impl Window {
    pub(super) fn add_episode(&mut self, e: &Episode) {
        self.episodes += 1;
        self.returns += e.rewards.iter().map(|&r| f64::from(r)).sum::<f64>();
        self.wins += f64::from(u8::from(e.won));
        self.lengths += e.len() as f64;
        self.env.add(&e.env_metrics);
    }

    pub(super) fn add_stats(&mut self, s: &TrainStats) {
        self.updates += 1;
        for (acc, v) in self.stats.iter_mut().zip([
            s.loss,
            s.grad_norm,
            s.td_error_abs,
            s.q_taken_mean,
            s.target_mean,
        ]) {
            *acc += v;
        }
    }
}
