//! Episode data shared by the learners: one episode as collected, and a batch of episodes
//! padded to a common length with masks.
//!
//! Layout follows pymarl: `T = episode_limit + 1` slots; slot `t` holds obs/state/avail at `t`
//! and the action, reward and flags of the transition leaving `t`. The last filled slot holds
//! only the final obs/state/avail.

use serde::{Deserialize, Serialize};

use crate::spec::EnvSpec;

/// Sizes an episode needs; copied from the spec so episodes stand alone.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct EpisodeShape {
    pub n_agents: usize,
    pub obs_dim: usize,
    pub state_dim: usize,
    pub n_actions: usize,
    /// `episode_limit + 1`.
    pub max_len: usize,
}

impl EpisodeShape {
    pub fn of(spec: &EnvSpec) -> Self {
        Self {
            n_agents: spec.n_agents,
            obs_dim: spec.obs_dim,
            state_dim: spec.state_dim,
            n_actions: spec.n_actions,
            max_len: spec.episode_limit + 1,
        }
    }
}

/// One episode, grown step by step. `imagined` marks the prefix IIE stitched in front of the
/// explored part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    pub shape: EpisodeShape,
    /// `[len + 1, n_agents, obs_dim]`
    pub obs: Vec<f32>,
    /// `[len + 1, state_dim]`
    pub state: Vec<f32>,
    /// `[len + 1, n_agents, n_actions]`, 1.0 where available
    pub avail: Vec<f32>,
    /// `[len, n_agents]`
    pub actions: Vec<u32>,
    /// `[len]`
    pub rewards: Vec<f32>,
    /// `[len]`, true only on the transition that terminated (not truncated) the episode
    pub terminated: Vec<bool>,
    /// `[len]`, true for transitions imagined rather than played
    pub imagined: Vec<bool>,
    pub won: bool,
    /// Mean over the played steps of each of the env's declared metrics, in
    /// `metric_names()` order (NaN for one never reported). Filled by the runner; replay and
    /// checkpoints do not keep it.
    #[serde(skip)]
    pub env_metrics: Vec<f64>,
}

impl Episode {
    /// Starts an episode at its first observation.
    pub fn new(shape: EpisodeShape, obs: &[f32], state: &[f32], avail: &[bool]) -> Self {
        let mut e = Self {
            shape,
            obs: Vec::with_capacity(shape.max_len * shape.n_agents * shape.obs_dim),
            state: Vec::with_capacity(shape.max_len * shape.state_dim),
            avail: Vec::with_capacity(shape.max_len * shape.n_agents * shape.n_actions),
            actions: Vec::new(),
            rewards: Vec::new(),
            terminated: Vec::new(),
            imagined: Vec::new(),
            won: false,
            env_metrics: Vec::new(),
        };
        e.push_observation(obs, state, avail);
        e
    }

    fn push_observation(&mut self, obs: &[f32], state: &[f32], avail: &[bool]) {
        debug_assert_eq!(obs.len(), self.shape.n_agents * self.shape.obs_dim);
        debug_assert_eq!(state.len(), self.shape.state_dim);
        self.obs.extend_from_slice(obs);
        self.state.extend_from_slice(state);
        self.avail
            .extend(avail.iter().map(|&a| f32::from(u8::from(a))));
    }

    /// Appends a transition and the observation it led to.
    #[allow(clippy::too_many_arguments)]
    pub fn push(
        &mut self,
        actions: &[usize],
        reward: f32,
        terminated: bool,
        imagined: bool,
        next_obs: &[f32],
        next_state: &[f32],
        next_avail: &[bool],
    ) {
        self.actions.extend(actions.iter().map(|&a| a as u32));
        self.rewards.push(reward);
        self.terminated.push(terminated);
        self.imagined.push(imagined);
        self.push_observation(next_obs, next_state, next_avail);
    }

    /// Whether the episode is one of `shape`'s, with every array of its length and every
    /// action index in range: what a decoded checkpoint must be before anything indexes it.
    pub fn check(&self, shape: &EpisodeShape) -> Result<(), String> {
        if self.shape != *shape {
            return Err(format!(
                "episode shape {:?} != the env's {shape:?}",
                self.shape
            ));
        }
        let len = self.rewards.len();
        let s = shape;
        let sizes = [
            ("obs", self.obs.len(), (len + 1) * s.n_agents * s.obs_dim),
            ("state", self.state.len(), (len + 1) * s.state_dim),
            (
                "avail",
                self.avail.len(),
                (len + 1) * s.n_agents * s.n_actions,
            ),
            ("actions", self.actions.len(), len * s.n_agents),
            ("terminated", self.terminated.len(), len),
            ("imagined", self.imagined.len(), len),
        ];
        if let Some((name, got, want)) = sizes.into_iter().find(|(_, got, want)| got != want) {
            return Err(format!(
                "{name} holds {got} values, {want} expected for {len} steps"
            ));
        }
        if let Some(a) = self.actions.iter().find(|&&a| a as usize >= s.n_actions) {
            return Err(format!(
                "action {a} is out of range (n_actions {})",
                s.n_actions
            ));
        }
        if let Some(what) = self.first_non_finite() {
            return Err(what);
        }
        Ok(())
    }

    /// The first non-finite value of the episode's obs, state, avail or rewards, named (e.g.
    /// `"rewards[3] is NaN"`); `None` where all are finite.
    pub fn first_non_finite(&self) -> Option<String> {
        let fields: [(&str, &[f32]); 4] = [
            ("obs", &self.obs),
            ("state", &self.state),
            ("avail", &self.avail),
            ("rewards", &self.rewards),
        ];
        fields.into_iter().find_map(|(name, values)| {
            let i = values.iter().position(|v| !v.is_finite())?;
            Some(format!("{name}[{i}] is {}", values[i]))
        })
    }

    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    pub fn episode_return(&self) -> f32 {
        self.rewards.iter().sum()
    }

    /// Transitions that were played rather than imagined.
    pub fn real_steps(&self) -> usize {
        self.imagined.iter().filter(|&&i| !i).count()
    }

    pub fn state_at(&self, t: usize) -> &[f32] {
        &self.state[t * self.shape.state_dim..(t + 1) * self.shape.state_dim]
    }

    pub fn obs_at(&self, t: usize) -> &[f32] {
        let w = self.shape.n_agents * self.shape.obs_dim;
        &self.obs[t * w..(t + 1) * w]
    }

    pub fn actions_at(&self, t: usize) -> &[u32] {
        &self.actions[t * self.shape.n_agents..(t + 1) * self.shape.n_agents]
    }

    /// Stitches an imagined prefix (its transitions marked imagined) before the explored
    /// continuation `rest`, whose first observation replaces the prefix's last one.
    pub fn stitch(mut prefix: Episode, rest: &Episode) -> Episode {
        let s = prefix.shape;
        prefix.imagined.iter_mut().for_each(|i| *i = true);
        // Drop the prefix's final observation: the env's post-reset one is authoritative.
        let keep = prefix.len();
        prefix.obs.truncate(keep * s.n_agents * s.obs_dim);
        prefix.state.truncate(keep * s.state_dim);
        prefix.avail.truncate(keep * s.n_agents * s.n_actions);
        prefix.obs.extend_from_slice(&rest.obs);
        prefix.state.extend_from_slice(&rest.state);
        prefix.avail.extend_from_slice(&rest.avail);
        prefix.actions.extend_from_slice(&rest.actions);
        prefix.rewards.extend_from_slice(&rest.rewards);
        prefix.terminated.extend_from_slice(&rest.terminated);
        prefix.imagined.extend_from_slice(&rest.imagined);
        prefix.won = rest.won;
        // Only played steps report env metrics.
        prefix.env_metrics.clone_from(&rest.env_metrics);
        prefix
    }
}

/// Episodes padded to `max_t` slots, all arrays flat and row-major with batch first.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeBatch {
    pub shape: EpisodeShape,
    pub batch_size: usize,
    /// Slots per episode: the longest sampled episode's transitions + 1 (at most `max_len`).
    pub max_t: usize,
    /// `[B, max_t, n_agents, obs_dim]`
    pub obs: Vec<f32>,
    /// `[B, max_t, state_dim]`
    pub state: Vec<f32>,
    /// `[B, max_t, n_agents, n_actions]`; padded slots have only action 0 available so that
    /// max-over-actions stays finite.
    pub avail: Vec<f32>,
    /// `[B, max_t, n_agents]`; padding is 0.
    pub actions: Vec<i64>,
    /// `[B, max_t]`
    pub rewards: Vec<f32>,
    /// `[B, max_t]`, 1.0 on the terminating transition
    pub terminated: Vec<f32>,
    /// `[B, max_t]`, 1.0 where a transition exists (the loss mask before terminal masking)
    pub filled: Vec<f32>,
    /// `[B, max_t]`, 1.0 where the transition was imagined
    pub imagined: Vec<f32>,
}

impl EpisodeBatch {
    /// Pads `episodes` into one batch; `max_t` is the longest episode's length + 1.
    pub fn from_episodes(episodes: &[&Episode]) -> Self {
        assert!(
            !episodes.is_empty(),
            "an episode batch needs at least one episode"
        );
        let shape = episodes[0].shape;
        let max_t = episodes.iter().map(|e| e.len() + 1).max().unwrap_or(1);
        let b = episodes.len();
        let (n, od, sd, na) = (
            shape.n_agents,
            shape.obs_dim,
            shape.state_dim,
            shape.n_actions,
        );
        let mut batch = Self {
            shape,
            batch_size: b,
            max_t,
            obs: vec![0.0; b * max_t * n * od],
            state: vec![0.0; b * max_t * sd],
            avail: vec![0.0; b * max_t * n * na],
            actions: vec![0; b * max_t * n],
            rewards: vec![0.0; b * max_t],
            terminated: vec![0.0; b * max_t],
            filled: vec![0.0; b * max_t],
            imagined: vec![0.0; b * max_t],
        };
        for (i, e) in episodes.iter().enumerate() {
            assert_eq!(e.shape, shape, "episodes in one batch must share a shape");
            let slots = e.len() + 1;
            let o = i * max_t * n * od;
            batch.obs[o..o + slots * n * od].copy_from_slice(&e.obs);
            let o = i * max_t * sd;
            batch.state[o..o + slots * sd].copy_from_slice(&e.state);
            let o = i * max_t * n * na;
            batch.avail[o..o + slots * n * na].copy_from_slice(&e.avail);
            for t in slots..max_t {
                for a in 0..n {
                    batch.avail[o + (t * n + a) * na] = 1.0;
                }
            }
            let o = i * max_t * n;
            for (dst, &src) in batch.actions[o..o + e.actions.len()]
                .iter_mut()
                .zip(&e.actions)
            {
                *dst = i64::from(src);
            }
            let o = i * max_t;
            for t in 0..e.len() {
                batch.rewards[o + t] = e.rewards[t];
                batch.terminated[o + t] = f32::from(u8::from(e.terminated[t]));
                batch.filled[o + t] = 1.0;
                batch.imagined[o + t] = f32::from(u8::from(e.imagined[t]));
            }
        }
        batch
    }

    /// Transitions of each episode (its `filled` slots).
    pub fn lengths(&self) -> Vec<usize> {
        self.filled
            .chunks(self.max_t.max(1))
            .map(|row| row.iter().filter(|&&f| f > 0.0).count())
            .collect()
    }

    /// The same batch with its episodes longest first (ties keep their order), or `None` when
    /// they already are. Why: a learner that stops computing an episode's rows after its last
    /// slot needs the live rows of each step to be a prefix (`iie_models::live_rows`).
    pub fn longest_first(&self) -> Option<EpisodeBatch> {
        let lengths = self.lengths();
        if lengths.windows(2).all(|w| w[0] >= w[1]) {
            return None;
        }
        let mut order: Vec<usize> = (0..self.batch_size).collect();
        order.sort_by_key(|&i| std::cmp::Reverse(lengths[i]));
        fn rows<T: Copy>(v: &[T], order: &[usize]) -> Vec<T> {
            let per_row = v.len() / order.len().max(1);
            order
                .iter()
                .flat_map(|&i| v[i * per_row..(i + 1) * per_row].iter().copied())
                .collect()
        }
        Some(Self {
            shape: self.shape,
            batch_size: self.batch_size,
            max_t: self.max_t,
            obs: rows(&self.obs, &order),
            state: rows(&self.state, &order),
            avail: rows(&self.avail, &order),
            actions: rows(&self.actions, &order),
            rewards: rows(&self.rewards, &order),
            terminated: rows(&self.terminated, &order),
            filled: rows(&self.filled, &order),
            imagined: rows(&self.imagined, &order),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shape() -> EpisodeShape {
        EpisodeShape {
            n_agents: 2,
            obs_dim: 1,
            state_dim: 1,
            n_actions: 2,
            max_len: 5,
        }
    }

    fn episode(steps: usize, first: f32) -> Episode {
        let mut e = Episode::new(
            shape(),
            &[first, first],
            &[first],
            &[true, true, true, false],
        );
        for t in 1..=steps {
            let v = first + t as f32;
            e.push(
                &[1, 0],
                v,
                t == steps,
                false,
                &[v, v],
                &[v],
                &[true, true, true, true],
            );
        }
        e
    }

    #[test]
    fn batch_pads_to_longest_with_masks() {
        let (a, b) = (episode(3, 0.0), episode(1, 10.0));
        let batch = EpisodeBatch::from_episodes(&[&a, &b]);
        assert_eq!(batch.max_t, 4);
        assert_eq!(batch.filled, vec![1.0, 1.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
        assert_eq!(
            batch.terminated,
            vec![0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0]
        );
        assert_eq!(&batch.state[4..8], &[10.0, 11.0, 0.0, 0.0]);
        // padded slots keep exactly action 0 available for every agent
        assert_eq!(
            &batch.avail[(4 + 2) * 4..(4 + 3) * 4],
            &[1.0, 0.0, 1.0, 0.0]
        );
        assert_eq!(&batch.actions[0..2], &[1, 0]);
    }

    #[test]
    fn longest_first_reorders_whole_episodes_stably() {
        let (a, b, c) = (episode(1, 0.0), episode(3, 10.0), episode(1, 20.0));
        let batch = EpisodeBatch::from_episodes(&[&a, &b, &c]);
        assert_eq!(batch.lengths(), vec![1, 3, 1]);
        let sorted = batch.longest_first().expect("not sorted yet");
        assert_eq!(sorted, EpisodeBatch::from_episodes(&[&b, &a, &c]));
        assert_eq!(sorted.longest_first(), None, "already longest first");
    }

    #[test]
    fn stitch_marks_prefix_and_keeps_continuation_observations() {
        let prefix = episode(2, 0.0);
        let rest = episode(2, 100.0);
        let s = Episode::stitch(prefix, &rest);
        assert_eq!(s.len(), 4);
        assert_eq!(s.imagined, vec![true, true, false, false]);
        assert_eq!(s.state, vec![0.0, 1.0, 100.0, 101.0, 102.0]);
        assert_eq!(s.real_steps(), 2);
        assert_eq!(s.obs.len(), 5 * 2);
    }
}
