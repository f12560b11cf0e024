//! Greedy test episodes and the metrics row written after them.

use std::time::Instant;

use iie_framework::runner::rollout;

use super::{mix_seed, MetricSums, Trainer, TEST_STREAM};
use crate::error::{IieError, Result};
use crate::metrics::{column, Row, COLUMNS};

impl Trainer {
    /// Plays `n` greedy episodes on the test env; (mean return, win rate, mean length) and the
    /// env metrics' means.
    pub fn test(&mut self, n: usize) -> Result<((f64, f64, f64), Vec<f64>)> {
        let (mut ret, mut wins, mut len) = (0.0, 0.0, 0.0);
        let mut env_metrics = MetricSums::default();
        for i in 0..n {
            let seed = mix_seed(
                self.recipe.run.seed ^ TEST_STREAM,
                self.state.test_rounds * 100_000 + i as u64,
            );
            let e = rollout(
                self.test_env.as_mut(),
                &mut self.learner.policy,
                seed,
                false,
            )
            .map_err(|e| IieError::Run(format!("test env, at t_env {}: {e}", self.state.t_env)))?;
            ret += e.rewards.iter().map(|&r| f64::from(r)).sum::<f64>();
            wins += f64::from(u8::from(e.won));
            len += e.len() as f64;
            env_metrics.add(&e.env_metrics);
        }
        let env_means = env_metrics.means(self.test_env.metric_names().len());
        if n == 0 {
            // No test episodes: nothing measured, so nothing is logged (not a 0% win rate).
            return Ok(((f64::NAN, f64::NAN, f64::NAN), env_means));
        }
        let n = n as f64;
        Ok(((ret / n, wins / n, len / n), env_means))
    }

    pub(super) fn test_and_log(&mut self) -> Result<()> {
        let ((test_ret, test_win, test_len), test_env) =
            self.test(self.recipe.run.test_episodes)?;
        self.state.test_rounds += 1;
        self.state.last_test_t = Some(self.state.t_env);
        let w = std::mem::take(&mut self.state.window);
        let per = |v: f64, n: u64| if n == 0 { f64::NAN } else { v / n as f64 };
        let secs = (w.elapsed_s + self.window_start.elapsed().as_secs_f64()).max(1e-9);
        self.window_start = Instant::now();
        let mut row: Row = [f64::NAN; COLUMNS.len()];
        let mut set = |name: &str, v: f64| {
            if let Some(i) = column(name) {
                row[i] = v;
            }
        };
        set("t_env", self.state.t_env as f64);
        set("episode", self.state.episodes as f64);
        set("return_mean", per(w.returns, w.episodes));
        set("win_rate", per(w.wins, w.episodes));
        set("ep_length_mean", per(w.lengths, w.episodes));
        set("epsilon", self.learner.policy.epsilon_at(self.state.t_env));
        for (name, v) in [
            "loss",
            "grad_norm",
            "td_error_abs",
            "q_taken_mean",
            "target_mean",
        ]
        .iter()
        .zip(w.stats)
        {
            set(name, per(v, w.updates));
        }
        set("test_return_mean", test_ret);
        set("test_win_rate", test_win);
        set("test_ep_length_mean", test_len);
        set("updates", self.learner.counters.updates as f64);
        set("env_steps_per_s", w.lengths / secs);
        set("updates_per_s", w.updates as f64 / secs);
        let mut extra = self.source.take_row(self.state.t_env);
        let learner_columns = self.learner.extra_columns().len();
        extra.extend((0..learner_columns).map(|i| match w.learner.get(i) {
            Some(&v) => per(v, w.learner_updates),
            None => f64::NAN,
        }));
        extra.extend(w.env.means(self.envs[0].metric_names().len()));
        extra.extend(test_env);
        self.log.write(&row, &extra)?;
        self.state.metric_rows = self.log.rows;
        self.state.last_test_win_rate = test_win;
        self.state.last_return = test_ret;
        Ok(())
    }
}
