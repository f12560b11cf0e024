//! N envs played in lockstep (pymarl2's `batch_size_run`): each step, one batched action
//! selection for every env still playing, then one step of each. Episodes come back in env
//! order once all have ended, so the same seeds give the same episodes and the same policy
//! rng draws, whatever the envs' lengths.

use crate::env::ResettableMultiAgentEnv;
use crate::episode::Episode;
use crate::error::{Error, Result};
use crate::runner::EpisodeRecorder;

/// A policy that acts for several envs at once. Env `e`'s rows are
/// `e * n_agents .. (e + 1) * n_agents` of the observation, mask and action arrays.
pub trait BatchPolicy {
    /// Called before the first step of a batch of episodes (clears recurrent state).
    fn begin_episodes(&mut self, n_envs: usize, n_agents: usize);

    /// Writes one available action per agent of every env with `active[e]` into `actions`
    /// (`[n_envs * n_agents]`); rows of inactive envs are left as they are. Random draws are
    /// made env by env, in order, so one env gives what [`crate::runner::Policy::act`] would.
    fn act_batch(
        &mut self,
        obs: &[f32],
        avail: &[bool],
        active: &[bool],
        explore: bool,
        actions: &mut [usize],
    );
}

/// Resets env `e` with `seeds[e]` and plays every env to the end of its episode.
pub fn rollout_lockstep(
    envs: &mut [Box<dyn ResettableMultiAgentEnv>],
    policy: &mut dyn BatchPolicy,
    seeds: &[u64],
    explore: bool,
) -> Result<Vec<Episode>> {
    let Some(first) = envs.first() else {
        return Ok(Vec::new());
    };
    if seeds.len() != envs.len() {
        return Err(Error::Config {
            field: "seeds".into(),
            reason: format!("{} seeds for {} envs", seeds.len(), envs.len()),
        });
    }
    let spec = first.spec().clone();
    if let Some(other) = envs.iter().find(|e| e.spec() != &spec) {
        return Err(Error::Config {
            field: "envs".into(),
            reason: format!(
                "env {} has another spec than env {}; lockstep envs must be alike",
                other.spec().name,
                spec.name
            ),
        });
    }
    let (n, na) = (spec.n_agents, spec.n_actions);
    let mut recorders = Vec::with_capacity(envs.len());
    for (env, &seed) in envs.iter_mut().zip(seeds) {
        env.reset(seed)?;
        recorders.push(EpisodeRecorder::start(env.as_ref())?);
    }
    policy.begin_episodes(envs.len(), n);
    let mut active = vec![true; envs.len()];
    let mut obs = vec![0.0f32; envs.len() * n * spec.obs_dim];
    let mut avail = vec![false; envs.len() * n * na];
    let mut actions = vec![0usize; envs.len() * n];
    while active.iter().any(|&a| a) {
        for (e, env) in envs.iter().enumerate().filter(|(e, _)| active[*e]) {
            obs[e * n * spec.obs_dim..(e + 1) * n * spec.obs_dim].copy_from_slice(env.obs());
            avail[e * n * na..(e + 1) * n * na].copy_from_slice(env.avail_actions());
        }
        policy.act_batch(&obs, &avail, &active, explore, &mut actions);
        for (e, env) in envs.iter_mut().enumerate() {
            if active[e] && recorders[e].step(env.as_mut(), &actions[e * n..(e + 1) * n])? {
                active[e] = false;
            }
        }
    }
    Ok(recorders.into_iter().map(EpisodeRecorder::finish).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::EnvConfig;
    use crate::runner::{rollout, sample_available, Policy};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// Uniform random, one rng: as a `Policy` and as a `BatchPolicy`.
    struct Random(ChaCha8Rng, usize);

    impl Policy for Random {
        fn begin_episode(&mut self, _n_agents: usize) {}
        fn act(&mut self, _obs: &[f32], avail: &[bool], _explore: bool, actions: &mut [usize]) {
            for (a, slot) in actions.iter_mut().enumerate() {
                *slot = sample_available(&avail[a * self.1..(a + 1) * self.1], &mut self.0);
            }
        }
    }

    impl BatchPolicy for Random {
        fn begin_episodes(&mut self, _n_envs: usize, _n_agents: usize) {}
        fn act_batch(
            &mut self,
            obs: &[f32],
            avail: &[bool],
            active: &[bool],
            explore: bool,
            actions: &mut [usize],
        ) {
            let per_env = actions.len() / active.len();
            let (o, a) = (obs.len() / active.len(), avail.len() / active.len());
            for e in (0..active.len()).filter(|&e| active[e]) {
                Policy::act(
                    self,
                    &obs[e * o..(e + 1) * o],
                    &avail[e * a..(e + 1) * a],
                    explore,
                    &mut actions[e * per_env..(e + 1) * per_env],
                );
            }
        }
    }

    fn envs(n: usize) -> Vec<Box<dyn ResettableMultiAgentEnv>> {
        (0..n)
            .map(|i| {
                crate::reference::PredatorPreyConfig::default()
                    .build(i as u64)
                    .expect("env")
            })
            .collect()
    }

    #[test]
    fn one_env_in_lockstep_is_the_plain_rollout() {
        let mut env = envs(1);
        let na = env[0].spec().n_actions;
        let mut p = Random(ChaCha8Rng::seed_from_u64(7), na);
        let plain = rollout(env[0].as_mut(), &mut p, 11, true).expect("rollout");
        let mut p = Random(ChaCha8Rng::seed_from_u64(7), na);
        let lock = rollout_lockstep(&mut env, &mut p, &[11], true).expect("lockstep");
        assert_eq!(lock.len(), 1);
        assert_eq!(lock[0].actions, plain.actions);
        assert_eq!(lock[0].rewards, plain.rewards);
        assert_eq!(lock[0].state, plain.state);
    }

    #[test]
    fn every_env_plays_its_own_whole_episode_and_seeds_repeat() {
        let mut e = envs(3);
        let na = e[0].spec().n_actions;
        let seeds = [1, 2, 3];
        let mut p = Random(ChaCha8Rng::seed_from_u64(0), na);
        let a = rollout_lockstep(&mut e, &mut p, &seeds, true).expect("lockstep");
        assert_eq!(a.len(), 3);
        for (episode, env) in a.iter().zip(&e) {
            assert!(!episode.is_empty());
            assert_eq!(
                episode.state_at(episode.len()),
                env.state(),
                "ended where the env is"
            );
        }
        assert!(
            a[0].actions != a[1].actions || a[1].actions != a[2].actions,
            "the envs played different episodes"
        );
        let mut p = Random(ChaCha8Rng::seed_from_u64(0), na);
        let b = rollout_lockstep(&mut e, &mut p, &seeds, true).expect("again");
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.actions, y.actions, "same seeds, same episodes");
        }
        let mut p = Random(ChaCha8Rng::seed_from_u64(0), na);
        let err = rollout_lockstep(&mut e, &mut p, &[1, 2], true).unwrap_err();
        assert!(err.to_string().contains("2 seeds for 3 envs"), "{err}");
    }
}
