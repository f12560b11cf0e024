//! An episode does not depend on what the env played before: a fresh env and one that has
//! played other episodes (other unit types, on procedural maps) play the same seed the same way.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use iie_combat::CombatConfig;
use iie_framework::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The states of one episode of `seed` under random actions drawn from `action_seed`.
fn episode(env: &mut dyn ResettableMultiAgentEnv, seed: u64, action_seed: u64) -> Vec<Vec<f32>> {
    let mut rng = ChaCha8Rng::seed_from_u64(action_seed);
    let mut actions = vec![0; env.spec().n_agents];
    env.reset(seed).unwrap();
    let mut states = vec![env.state().to_vec()];
    loop {
        for (a, slot) in actions.iter_mut().enumerate() {
            *slot = sample_available(env.agent_avail(a), &mut rng);
        }
        let done = env.step(&actions).unwrap().done();
        states.push(env.state().to_vec());
        if done {
            return states;
        }
    }
}

#[test]
fn episodes_do_not_depend_on_earlier_episodes() {
    for map in [
        "protoss_5v5",
        "terran_5v5",
        "zerg_5v5",
        "protoss_10v11",
        "MMM2",
    ] {
        let mut used = CombatConfig::new(map).build_env().unwrap();
        for seed in 0..30 {
            let mut new_env = CombatConfig::new(map).build_env().unwrap();
            let fresh = episode(&mut new_env, seed, seed);
            let after_others = episode(&mut used, seed, seed);
            let first_difference = fresh.iter().zip(&after_others).position(|(a, b)| a != b);
            assert_eq!(
                first_difference, None,
                "{map} seed {seed}: states differ at this step"
            );
            assert_eq!(
                fresh.len(),
                after_others.len(),
                "{map} seed {seed}: episode lengths"
            );
        }
    }
}
