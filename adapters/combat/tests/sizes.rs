//! Observation, state and action sizes match SMAC (and SMACv2 for the procedural maps).

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use iie_combat::prelude::*;
use iie_framework::prelude::*;

/// (map, obs_dim, state_dim, n_actions, n_agents, episode_limit)
const SIZES: &[(&str, usize, usize, usize, usize, usize)] = &[
    ("3m", 30, 48, 9, 3, 60),
    ("8m", 80, 168, 14, 8, 120),
    ("25m", 250, 950, 31, 25, 150),
    ("5m_vs_6m", 55, 98, 12, 5, 70),
    ("8m_vs_9m", 85, 179, 15, 8, 120),
    ("10m_vs_11m", 105, 243, 17, 10, 150),
    ("27m_vs_30m", 285, 1170, 36, 27, 180),
    ("MMM", 160, 290, 16, 10, 150),
    ("MMM2", 176, 322, 18, 10, 180),
    ("2s3z", 80, 120, 11, 5, 120),
    ("3s5z", 128, 216, 14, 8, 150),
    ("3s5z_vs_3s6z", 136, 230, 15, 8, 170),
    ("3s_vs_3z", 36, 54, 9, 3, 150),
    ("3s_vs_4z", 42, 61, 10, 3, 200),
    ("3s_vs_5z", 48, 68, 11, 3, 250),
    ("2m_vs_1z", 16, 26, 7, 2, 150),
    ("6h_vs_8z", 78, 140, 14, 6, 150),
    ("corridor", 156, 282, 30, 6, 400),
    ("2c_vs_64zg", 332, 342, 70, 2, 400),
    ("2s_vs_1sc", 17, 27, 7, 2, 300),
    ("bane_vs_bane", 336, 984, 30, 24, 200),
    ("so_many_baneling", 202, 397, 38, 7, 100),
    ("protoss_5v5", 92, 130, 11, 5, 200),
    ("terran_5v5", 82, 120, 11, 5, 200),
    ("zerg_5v5", 82, 120, 11, 5, 200),
    ("protoss_10v11", 191, 327, 17, 10, 200),
    ("terran_10v11", 170, 306, 17, 10, 200),
    ("zerg_10v11", 170, 306, 17, 10, 200),
];

#[test]
fn every_map_has_smac_sizes() {
    assert_eq!(
        SIZES.len(),
        map_names().len(),
        "every built-in map is listed here"
    );
    for &(map, obs, state, actions, agents, limit) in SIZES {
        let env = CombatConfig::new(map).build_env().unwrap();
        let spec = env.spec();
        assert_eq!(
            (
                spec.obs_dim,
                spec.state_dim,
                spec.n_actions,
                spec.n_agents,
                spec.episode_limit
            ),
            (obs, state, actions, agents, limit),
            "{map}"
        );
    }
}

#[test]
fn every_map_plays_to_the_end_with_random_actions() {
    for map in map_names() {
        let mut env = CombatConfig::new(&map).build_env().unwrap();
        let mut policy = RandomPolicy::new(env.spec().n_actions, 1);
        let episode = rollout(&mut env, &mut policy, 3, true).unwrap();
        let steps = episode.len();
        assert!(
            steps >= 1 && steps <= env.spec().episode_limit,
            "{map}: {steps} steps"
        );
        let ret = episode.episode_return();
        assert!((0.0..=20.0 + 1e-3).contains(&ret), "{map}: return {ret}");
    }
}

#[test]
fn episode_limit_override_and_sparse_reward() {
    let mut cfg = CombatConfig::new("3m").sparse();
    cfg.episode_limit = Some(5);
    let mut env = cfg.build_env().unwrap();
    assert_eq!(env.spec().episode_limit, 5);
    env.reset(0).unwrap();
    let mut total = 0.0;
    for _ in 0..5 {
        let r = env.step(&[1, 1, 1]).unwrap();
        total += r.reward;
        if r.done() {
            assert!(r.truncated && !r.won);
            assert_eq!(r.metrics.get("dead_allies"), Some(0.0));
        }
    }
    assert_eq!(total, 0.0, "sparse reward pays nothing without kills");
}
