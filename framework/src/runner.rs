//! Playing episodes: the policy interface learners implement, a random policy, and the loop
//! that turns env steps into an [`Episode`].

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::env::{ResettableMultiAgentEnv, StepResult};
use crate::episode::{Episode, EpisodeShape};
use crate::error::{Error, Result};

/// Chooses one action per agent from observations and masks.
pub trait Policy {
    /// Called before the first `act` of an episode (clears recurrent state).
    fn begin_episode(&mut self, n_agents: usize);
    /// Writes one available action per agent into `actions`.
    fn act(&mut self, obs: &[f32], avail: &[bool], explore: bool, actions: &mut [usize]);
}

/// Uniform over each agent's available actions.
#[derive(Debug, Clone)]
pub struct RandomPolicy {
    rng: ChaCha8Rng,
    n_actions: usize,
}

impl RandomPolicy {
    pub fn new(n_actions: usize, seed: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            n_actions,
        }
    }
}

/// Picks uniformly among the `true` entries of `mask`; 0 if none (the env will reject it).
pub fn sample_available<R: Rng + ?Sized>(mask: &[bool], rng: &mut R) -> usize {
    let count = mask.iter().filter(|&&m| m).count();
    if count == 0 {
        return 0;
    }
    let k = rng.random_range(0..count);
    mask.iter()
        .enumerate()
        .filter(|(_, &m)| m)
        .nth(k)
        .map_or(0, |(i, _)| i)
}

impl Policy for RandomPolicy {
    fn begin_episode(&mut self, _n_agents: usize) {}

    fn act(&mut self, _obs: &[f32], avail: &[bool], _explore: bool, actions: &mut [usize]) {
        for (agent, a) in actions.iter_mut().enumerate() {
            *a = sample_available(
                &avail[agent * self.n_actions..(agent + 1) * self.n_actions],
                &mut self.rng,
            );
        }
    }
}

/// Catches a broken env where it happens: views of the wrong length (which would panic deep
/// in the episode buffer) and NaN or infinite rewards, observations or states (which would
/// silently poison training).
pub fn check_views(
    env: &dyn ResettableMultiAgentEnv,
    shape: &EpisodeShape,
    step: usize,
    reward: f32,
) -> Result<()> {
    let bad = |what: String| Error::BadStep {
        env: env.spec().name.clone(),
        step,
        what,
    };
    let (obs, state, avail) = (env.obs(), env.state(), env.avail_actions());
    for (name, got, want) in [
        ("obs()", obs.len(), shape.n_agents * shape.obs_dim),
        ("state()", state.len(), shape.state_dim),
        (
            "avail_actions()",
            avail.len(),
            shape.n_agents * shape.n_actions,
        ),
    ] {
        if got != want {
            return Err(bad(format!(
                "{name} has {got} values, the spec says {want}; fix the env's spec or view"
            )));
        }
    }
    if !reward.is_finite() {
        return Err(bad(format!("the reward is {reward}")));
    }
    if let Some(i) = obs.iter().position(|v| !v.is_finite()) {
        let (agent, feature) = (i / shape.obs_dim.max(1), i % shape.obs_dim.max(1));
        return Err(bad(format!(
            "obs of agent {agent}, feature {feature} is {}",
            obs[i]
        )));
    }
    if let Some(i) = state.iter().position(|v| !v.is_finite()) {
        return Err(bad(format!("state feature {i} is {}", state[i])));
    }
    Ok(())
}

/// Sums of the env's declared per-step metrics over one episode.
#[derive(Debug)]
struct MetricMeans {
    names: Vec<&'static str>,
    sums: Vec<f64>,
    counts: Vec<u32>,
}

impl MetricMeans {
    fn new(names: &[&'static str]) -> Self {
        Self {
            names: names.to_vec(),
            sums: vec![0.0; names.len()],
            counts: vec![0; names.len()],
        }
    }

    /// Adds one step's values; a non-finite one is an error naming it (it would poison the
    /// logged means silently).
    fn add(&mut self, step: &crate::env::Metrics) -> std::result::Result<(), String> {
        for (i, name) in self.names.iter().enumerate() {
            if let Some(v) = step.get(name) {
                if !v.is_finite() {
                    return Err(format!("metric `{name}` is {v}"));
                }
                self.sums[i] += v;
                self.counts[i] += 1;
            }
        }
        Ok(())
    }

    fn means(&self) -> Vec<f64> {
        self.sums
            .iter()
            .zip(&self.counts)
            .map(|(&s, &n)| if n == 0 { f64::NAN } else { s / f64::from(n) })
            .collect()
    }
}

/// Records one episode as it is played: the checks every step needs ([`check_views`], the
/// declared metrics) and the transitions, written once for [`play`] and the lockstep runner.
#[derive(Debug)]
pub struct EpisodeRecorder {
    shape: EpisodeShape,
    episode: Episode,
    metrics: MetricMeans,
}

impl EpisodeRecorder {
    /// Starts at the env's current state.
    pub fn start(env: &dyn ResettableMultiAgentEnv) -> Result<Self> {
        let shape = EpisodeShape::of(env.spec());
        check_views(env, &shape, 0, 0.0)?;
        Ok(Self {
            shape,
            episode: Episode::new(shape, env.obs(), env.state(), env.avail_actions()),
            metrics: MetricMeans::new(env.metric_names()),
        })
    }

    /// Steps the env with `actions` and records the transition; true when the episode ended.
    pub fn step(
        &mut self,
        env: &mut dyn ResettableMultiAgentEnv,
        actions: &[usize],
    ) -> Result<bool> {
        let StepResult {
            reward,
            terminated,
            truncated,
            won,
            metrics: step_metrics,
        } = env.step(actions)?;
        let step = self.episode.len() + 1;
        check_views(env, &self.shape, step, reward)?;
        self.metrics
            .add(&step_metrics)
            .map_err(|what| Error::BadStep {
                env: env.spec().name.clone(),
                step,
                what,
            })?;
        self.episode.push(
            actions,
            reward,
            terminated,
            false,
            env.obs(),
            env.state(),
            env.avail_actions(),
        );
        if terminated || truncated {
            self.episode.won = won;
            self.episode.env_metrics = self.metrics.means();
            return Ok(true);
        }
        Ok(false)
    }

    /// The transitions recorded so far.
    pub fn episode(&self) -> &Episode {
        &self.episode
    }

    pub fn finish(self) -> Episode {
        self.episode
    }
}

/// Plays from the env's current state to the end of the episode. The policy's
/// `begin_episode` is not called, so a warmed recurrent state carries over.
pub fn play(
    env: &mut dyn ResettableMultiAgentEnv,
    policy: &mut dyn Policy,
    explore: bool,
) -> Result<Episode> {
    let recorder = EpisodeRecorder::start(env)?;
    play_on(recorder, env, policy, explore)
}

/// [`play`] continuing an episode `recorder` has begun (a walk's steps already in it).
pub fn play_on(
    mut recorder: EpisodeRecorder,
    env: &mut dyn ResettableMultiAgentEnv,
    policy: &mut dyn Policy,
    explore: bool,
) -> Result<Episode> {
    let mut actions = vec![0usize; env.spec().n_agents];
    loop {
        policy.act(env.obs(), env.avail_actions(), explore, &mut actions);
        if recorder.step(env, &actions)? {
            return Ok(recorder.finish());
        }
    }
}

/// Resets with `seed` and plays one whole episode.
pub fn rollout(
    env: &mut dyn ResettableMultiAgentEnv,
    policy: &mut dyn Policy,
    seed: u64,
    explore: bool,
) -> Result<Episode> {
    env.reset(seed)?;
    policy.begin_episode(env.spec().n_agents);
    play(env, policy, explore)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conformance::fixtures::{BrokenEnv, Defect};

    fn play_broken(defect: Defect) -> String {
        let mut env = BrokenEnv::new(defect);
        let mut policy = RandomPolicy::new(env.spec().n_actions, 3);
        rollout(&mut env, &mut policy, 1, true)
            .expect_err("a broken env must not yield an episode")
            .to_string()
    }

    #[test]
    fn a_view_of_the_wrong_length_is_an_error_naming_it_not_a_panic() {
        let err = play_broken(Defect::SpecObsDimWrong);
        assert!(err.contains("obs()") && err.contains("step 0"), "{err}");
    }

    #[test]
    fn an_infinite_observation_is_caught_where_it_appears() {
        let err = play_broken(Defect::ObsInfinite);
        assert!(err.contains("obs of agent 0, feature 0 is inf"), "{err}");
    }
}
