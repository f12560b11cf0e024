//! Imagined-rollout bookkeeping: the prompt moves along the imagined trajectory.
//! T drops by 1 per step, R by the predicted reward (in level units), I stays; the rollout
//! stops when T reaches 0.

use crate::iie::prompt::{Prompt, PromptAblation, PromptSpace};

/// The prompt of the step about to be imagined.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PromptCursor {
    pub timestep_to_go: usize,
    /// In level units; may go below 0 when predicted rewards overshoot (the model sees it).
    pub return_to_go: f32,
    pub influence: usize,
    /// Steps imagined so far.
    pub steps: usize,
}

impl PromptCursor {
    pub fn new(prompt: &Prompt) -> Self {
        Self {
            timestep_to_go: prompt.timestep_to_go,
            return_to_go: prompt.return_to_go as f32,
            influence: prompt.influence,
            steps: 0,
        }
    }

    /// The rollout is over: the target state has been reached.
    pub fn finished(&self) -> bool {
        self.timestep_to_go == 0
    }

    /// Records one imagined step whose predicted reward was `reward_units` (level units).
    pub fn advance(&mut self, reward_units: f32) {
        self.timestep_to_go = self.timestep_to_go.saturating_sub(1);
        self.return_to_go -= reward_units;
        self.steps += 1;
    }

    /// The prompt token's features for this step.
    pub fn features(&self, space: &PromptSpace, ablation: &PromptAblation) -> [f32; 3] {
        space.features(
            self.timestep_to_go,
            self.return_to_go,
            self.influence,
            ablation,
        )
    }
}

/// The per-step prompt features of a recorded segment: at step t, T = T_0 - t and
/// R = R_0 - (rewards so far), exactly what [`PromptCursor`] produces while imagining, so
/// training and inference see the same token sequence.
pub fn segment_prompt_features(
    prompt: &Prompt,
    rewards: &[f32],
    space: &PromptSpace,
    ablation: &PromptAblation,
) -> Vec<[f32; 3]> {
    let mut cursor = PromptCursor::new(prompt);
    let mut out = Vec::with_capacity(rewards.len());
    for &r in rewards {
        out.push(cursor.features(space, ablation));
        cursor.advance(space.to_level_units(r));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cursor_decrements_t_by_one_and_r_by_predicted_reward() {
        let p = Prompt {
            timestep_to_go: 3,
            return_to_go: 10,
            influence: 7,
        };
        let mut c = PromptCursor::new(&p);
        let mut rewards = vec![1.5, 0.0, 4.0, 99.0].into_iter();
        let mut seen = Vec::new();
        while !c.finished() {
            seen.push((c.timestep_to_go, c.return_to_go, c.influence));
            c.advance(rewards.next().unwrap());
        }
        assert_eq!(seen, vec![(3, 10.0, 7), (2, 8.5, 7), (1, 8.5, 7)]);
        assert_eq!(c.steps, 3);
        assert_eq!(c.return_to_go, 4.5);
        assert!(PromptCursor::new(&Prompt {
            timestep_to_go: 0,
            ..p
        })
        .finished());
    }

    #[test]
    fn segment_features_match_the_cursor() {
        let space = PromptSpace {
            max_timestep: 4,
            return_low: 0.0,
            return_high: 40.0,
        };
        let p = Prompt {
            timestep_to_go: 2,
            return_to_go: 10,
            influence: 5,
        };
        // a reward of 20 is 10 level units on a 0..40 return range
        let f = segment_prompt_features(&p, &[20.0, 0.0], &space, &PromptAblation::default());
        assert_eq!(f, vec![[0.5, 0.5, 0.5], [0.25, 0.0, 0.5]]);
    }
}
