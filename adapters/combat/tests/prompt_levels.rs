//! The env's return bounds make IIE's return-to-go levels tell outcomes apart (issue 14):
//! levels are 20 steps between 0 and the spec's upper bound, so the bound must be the best
//! return the reward can give, not the dense scale's 20.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use iie_combat::prelude::*;
use iie_combat::reward::{KILL_REWARD, WIN_REWARD};
use iie_framework::iie::PromptSpace;
use iie_framework::prelude::*;

fn spec(map: &str, reward: RewardMode) -> EnvSpec {
    let mut c = CombatConfig::new(map);
    c.reward = reward;
    c.build_env().unwrap().spec().clone()
}

#[test]
fn one_two_and_three_kills_on_sparse_3m_get_different_return_levels() {
    let s = spec("3m", RewardMode::Sparse);
    let hi = s.return_bounds.1;
    // 3 marines of 45 hp: the sparse terms are (3 kills + win) of (3 kills + win + 135 hp)
    let terms = 3.0 * KILL_REWARD + WIN_REWARD;
    assert!((hi - 20.0 * terms / (terms + 135.0)).abs() < 1e-4, "{hi}");
    let scale = hi / terms;
    let ret = |kills: usize| {
        scale * (KILL_REWARD * kills as f32 + if kills == 3 { WIN_REWARD } else { 0.0 })
    };
    let space = PromptSpace::of(&s);
    let levels: Vec<usize> = (1..=3).map(|k| space.return_level(ret(k))).collect();
    assert_eq!(
        levels,
        vec![1, 2, 20],
        "returns {:?}",
        (1..=3).map(ret).collect::<Vec<_>>()
    );
    // with the dense bound, one and two kills shared a level
    let old = PromptSpace {
        return_high: 20.0,
        ..space
    };
    assert_eq!(old.return_level(ret(1)), old.return_level(ret(2)));
}

#[test]
fn dense_and_procedural_maps_keep_the_full_scale() {
    assert_eq!(spec("3m", RewardMode::Dense).return_bounds, (0.0, 20.0));
    assert_eq!(
        spec("protoss_5v5", RewardMode::Sparse).return_bounds,
        (0.0, 20.0)
    );
    let mmm2 = spec("MMM2", RewardMode::Sparse).return_bounds.1;
    assert!(mmm2 > 0.0 && mmm2 < 20.0, "{mmm2}");
}
