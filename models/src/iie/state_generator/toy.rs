//! The toy task both generators' tests learn: one s0, and end states set by the return level
//! alone (R = 0 ends at (0.1, -1.5), R = 5 at (0.9, 1.5)), so a generator that follows the
//! prompt must split its proposals by R.

use iie_framework::episode::{Episode, EpisodeShape};
use iie_framework::iie::{Prompt, PromptSpace, Segment};

pub const SPACE: PromptSpace = PromptSpace {
    max_timestep: 10,
    return_low: 0.0,
    return_high: 20.0,
};

pub const S0: [f32; 2] = [0.5, 0.0];

/// Feature 0 in [0, 1], feature 1 in [-2, 2].
pub fn bounds() -> (Vec<f32>, Vec<f32>) {
    (vec![0.0, -2.0], vec![1.0, 2.0])
}

pub fn prompt(return_level: usize) -> Prompt {
    Prompt {
        timestep_to_go: 1,
        return_to_go: return_level,
        influence: 5,
    }
}

/// 32 one-step segments from [`S0`], alternating R = 0 and R = 5.
pub fn segments() -> Vec<Segment> {
    let shape = EpisodeShape {
        n_agents: 1,
        obs_dim: 1,
        state_dim: 2,
        n_actions: 2,
        max_len: 10,
    };
    (0..32)
        .map(|i| {
            let high = i % 2 == 1;
            let mut e = Episode::new(shape, &[0.0], &S0, &[true, true]);
            let end = if high { [0.9, 1.5] } else { [0.1, -1.5] };
            e.push(&[0], 0.0, false, false, &[0.0], &end, &[true, true]);
            Segment {
                episode: e,
                prompt: prompt(if high { 5 } else { 0 }),
                end_influence: 1.0,
            }
        })
        .collect()
}

/// Asserts a proposal has the toy state's two features, each within [`bounds`].
pub fn assert_in_bounds(s: &[f32]) {
    let (low, high) = bounds();
    assert_eq!(s.len(), 2);
    for i in 0..2 {
        assert!(
            s[i] >= low[i] && s[i] <= high[i],
            "{s:?} outside the bounds"
        );
    }
}
