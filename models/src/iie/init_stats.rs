//! What the states a returning method initializes episodes at look like (the paper's Fig.
//! 4e-g), through the env's own [`state_summary`] (combat: mean ally / enemy health and the
//! ally-enemy distance): the mean of each scalar at the initialized states, and the same
//! scalar in real s0 episodes at the same timesteps (weighted like the initialized states),
//! which is the reference a curriculum should beat. Envs without a summary give no columns.
//!
//! [`state_summary`]: iie_framework::env::ResettableMultiAgentEnv::state_summary

use iie_framework::env::ResettableMultiAgentEnv;
use iie_framework::episode::Episode;
use serde::{Deserialize, Serialize};

/// (sum, count) of one scalar.
type Sum = (f64, u64);

/// Sums over one logging interval.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct InitStats {
    /// The env's summary names, fixed for the run.
    names: Vec<String>,
    /// Per name, over the initialized states.
    at_init: Vec<Sum>,
    /// Per timestep t of the interval's s0 episodes, per name.
    real_by_t: Vec<Vec<Sum>>,
    /// How many initialized states came after an imagined prefix of length t.
    started_at_t: Vec<u64>,
}

fn add(sums: &mut [Sum], names: &[String], env: &dyn ResettableMultiAgentEnv, state: &[f32]) {
    let summary = env.state_summary(state);
    for (sum, name) in sums.iter_mut().zip(names) {
        if let Some(v) = summary.get(name).filter(|v| v.is_finite()) {
            sum.0 += v;
            sum.1 += 1;
        }
    }
}

impl InitStats {
    pub fn for_env(env: &dyn ResettableMultiAgentEnv) -> Self {
        let names: Vec<String> = env
            .state_summary_names()
            .iter()
            .map(|n| n.to_string())
            .collect();
        Self {
            at_init: vec![(0.0, 0); names.len()],
            names,
            ..Self::default()
        }
    }

    /// The columns of [`take_row`](Self::take_row): `iie_init_<name>` for each summary name,
    /// then `iie_real_<name>_same_t` for each.
    pub fn columns(&self) -> Vec<String> {
        let init = self.names.iter().map(|n| format!("iie_init_{n}"));
        let real = self.names.iter().map(|n| format!("iie_real_{n}_same_t"));
        init.chain(real).collect()
    }

    /// Records every state of an episode played from s0.
    pub fn observe_real(&mut self, env: &dyn ResettableMultiAgentEnv, episode: &Episode) {
        if self.names.is_empty() {
            return;
        }
        for t in 0..=episode.len() {
            if self.real_by_t.len() <= t {
                self.real_by_t
                    .resize(t + 1, vec![(0.0, 0); self.names.len()]);
            }
            add(
                &mut self.real_by_t[t],
                &self.names,
                env,
                episode.state_at(t),
            );
        }
    }

    /// Records the real state a stitched episode continued from (after its prefix).
    pub fn observe(&mut self, env: &dyn ResettableMultiAgentEnv, episode: &Episode) {
        let t = episode.imagined.iter().take_while(|&&i| i).count();
        self.observe_at(env, episode, t);
    }

    /// Records the state at step `t` as the started state (a GC-policy walk's end).
    pub fn observe_at(&mut self, env: &dyn ResettableMultiAgentEnv, episode: &Episode, t: usize) {
        if self.names.is_empty() {
            return;
        }
        let t = t.min(episode.len());
        if self.started_at_t.len() <= t {
            self.started_at_t.resize(t + 1, 0);
        }
        self.started_at_t[t] += 1;
        add(&mut self.at_init, &self.names, env, episode.state_at(t));
    }

    /// Mean of scalar `k` over the interval's s0 episodes at the timesteps where initialized
    /// states were, weighted like them (timesteps no s0 episode reached are skipped).
    fn real_at_same_timesteps(&self, k: usize) -> f64 {
        let (mut sum, mut weight) = (0.0, 0.0);
        for (t, &n) in self.started_at_t.iter().enumerate() {
            if let Some(&(s, c)) = self.real_by_t.get(t).map(|r| &r[k]).filter(|r| r.1 > 0) {
                sum += n as f64 * s / c as f64;
                weight += n as f64;
            }
        }
        if weight == 0.0 {
            f64::NAN
        } else {
            sum / weight
        }
    }

    /// Values in [`columns`](Self::columns) order (NaN: nothing observed); a new interval
    /// starts.
    pub fn take_row(&mut self) -> Vec<f64> {
        let init = self
            .at_init
            .iter()
            .map(|&(s, n)| if n == 0 { f64::NAN } else { s / n as f64 });
        let real = (0..self.names.len()).map(|k| self.real_at_same_timesteps(k));
        let row = init.chain(real).collect();
        *self = Self {
            at_init: vec![(0.0, 0); self.names.len()],
            names: std::mem::take(&mut self.names),
            ..Self::default()
        };
        row
    }

    /// Whether a checkpoint's stats belong to an env with these summary names (and every row
    /// holds one value per name, as reading them assumes).
    pub fn same_names(&self, other: &Self) -> bool {
        let k = other.names.len();
        self.names == other.names
            && other.at_init.len() == k
            && other.real_by_t.iter().all(|r| r.len() == k)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use iie_framework::env::{Metrics, StepResult};
    use iie_framework::env_core::EnvCore;
    use iie_framework::episode::EpisodeShape;

    /// Predator-prey with a summary of its own, or (`summarize = false`) none at all: "first"
    /// = state[0] and, when state[1] >= 0, "second" = it.
    struct Summarized(Box<dyn ResettableMultiAgentEnv>, bool);

    impl ResettableMultiAgentEnv for Summarized {
        fn core(&self) -> &EnvCore {
            self.0.core()
        }
        fn reset(&mut self, seed: u64) -> iie_framework::Result<()> {
            self.0.reset(seed)
        }
        fn step(&mut self, actions: &[usize]) -> iie_framework::Result<StepResult> {
            self.0.step(actions)
        }
        fn state_summary_names(&self) -> &[&'static str] {
            if self.1 {
                &["first", "second"]
            } else {
                &[]
            }
        }
        fn state_summary(&self, state: &[f32]) -> Metrics {
            let mut m = Metrics::default();
            if self.1 {
                m.set("first", f64::from(state[0]));
                if state[1] >= 0.0 {
                    m.set("second", f64::from(state[1]));
                }
            }
            m
        }
    }

    fn env(summarize: bool) -> Summarized {
        use iie_framework::config::EnvConfig;
        let pp = iie_framework::reference::PredatorPreyConfig::default()
            .build(0)
            .unwrap();
        Summarized(pp, summarize)
    }

    fn episode(states: &[[f32; 2]], imagined: usize) -> Episode {
        let shape = EpisodeShape {
            n_agents: 1,
            obs_dim: 1,
            state_dim: 2,
            n_actions: 1,
            max_len: 8,
        };
        let mut e = Episode::new(shape, &[0.0], &states[0], &[true]);
        for s in &states[1..] {
            e.push(&[0], 0.0, false, false, &[0.0], s, &[true]);
        }
        for i in 0..imagined {
            e.imagined[i] = true;
        }
        e
    }

    #[test]
    fn means_at_initialized_states_and_in_real_episodes_at_the_same_timestep() {
        let env = env(true);
        let mut s = InitStats::for_env(&env);
        assert_eq!(
            s.columns(),
            [
                "iie_init_first",
                "iie_init_second",
                "iie_real_first_same_t",
                "iie_real_second_same_t"
            ]
        );
        // two stitched episodes continuing from t = 1: states (0.5, 0.2) and (0.1, -1)
        s.observe(&env, &episode(&[[9.0, 9.0], [0.5, 0.2], [0.0, 0.0]], 1));
        s.observe(&env, &episode(&[[9.0, 9.0], [0.1, -1.0]], 1));
        // real s0 episodes: at t = 1 the first scalar is 0.3 and 0.7
        s.observe_real(&env, &episode(&[[0.0, 0.0], [0.3, 0.4], [2.0, 2.0]], 0));
        s.observe_real(&env, &episode(&[[0.0, 0.0], [0.7, 0.8]], 0));
        let row = s.take_row();
        assert!((row[0] - 0.3).abs() < 1e-6, "mean of 0.5 and 0.1: {row:?}");
        assert!((row[1] - 0.2).abs() < 1e-6, "undefined values are skipped");
        assert!((row[2] - 0.5).abs() < 1e-6, "real at t = 1: {row:?}");
        assert!((row[3] - 0.6).abs() < 1e-6, "{row:?}");
        assert!(s.take_row().iter().all(|v| v.is_nan()), "a new interval");
        assert_eq!(s.columns().len(), 4, "names survive the interval");
    }

    #[test]
    fn saved_stats_with_a_ragged_row_do_not_match() {
        let env = env(true);
        let mut s = InitStats::for_env(&env);
        s.observe_real(&env, &episode(&[[0.0, 0.0], [0.3, 0.4]], 0));
        let saved = s.clone();
        assert!(s.same_names(&saved));
        let mut ragged = saved;
        ragged.real_by_t[1].pop();
        assert!(
            !s.same_names(&ragged),
            "reading it would index past the row"
        );
    }

    #[test]
    fn envs_without_a_summary_add_no_columns() {
        let env = env(false);
        let mut s = InitStats::for_env(&env);
        s.observe(&env, &episode(&[[1.0, 1.0], [1.0, 1.0]], 1));
        assert!(s.columns().is_empty());
        assert!(s.take_row().is_empty());
    }
}
