//! The bounded one-shot demonstration store: segments described by their prompts, retrieved
//! by nearest prompt before imagining.

use serde::{Deserialize, Serialize};

use crate::iie::prompt::{Prompt, PromptAblation, PromptSpace};
use crate::iie::segments::Segment;

/// A FIFO of at most `capacity` segments.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DemoStore {
    capacity: usize,
    segments: Vec<Segment>,
    /// Where the next insert goes once full.
    next: usize,
}

impl DemoStore {
    /// A store holding at most `capacity` segments (at least 1).
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity: capacity.max(1),
            segments: Vec::new(),
            next: 0,
        }
    }

    pub fn len(&self) -> usize {
        self.segments.len()
    }

    pub fn is_empty(&self) -> bool {
        self.segments.is_empty()
    }

    /// The stored segments, in slot order.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// Adds a segment; once full, replaces the oldest. Empty segments carry no demonstration
    /// and are skipped.
    pub fn insert(&mut self, segment: Segment) {
        if segment.episode.is_empty() {
            return;
        }
        if self.segments.len() < self.capacity {
            self.segments.push(segment);
        } else {
            self.segments[self.next] = segment;
        }
        self.next = (self.next + 1) % self.capacity;
    }

    /// The stored segment whose prompt is nearest to `prompt` (normalised distance over the
    /// components the ablation keeps; ties go to the earliest slot).
    pub fn nearest(
        &self,
        prompt: &Prompt,
        space: &PromptSpace,
        ablation: &PromptAblation,
    ) -> Option<&Segment> {
        self.segments
            .iter()
            .map(|s| (space.distance(&s.prompt, prompt, ablation), s))
            .fold(None, |best: Option<(f32, &Segment)>, (d, s)| match best {
                Some((bd, _)) if bd <= d => best,
                _ => Some((d, s)),
            })
            .map(|(_, s)| s)
    }

    /// The longest stored segment's timestep-to-go: Algorithm 1's `T_max = E_t^M` (`None`
    /// when empty).
    pub fn longest_timestep(&self) -> Option<usize> {
        self.segments.iter().map(|s| s.prompt.timestep_to_go).max()
    }

    /// `(lowest, highest)` per-step reward in the stored segments (`None` when empty): the
    /// range imagined rewards are held to, since the reward head's regression noise would
    /// otherwise put rewards into replay that the env never gives (negative ones on a sparse
    /// map).
    pub fn reward_range(&self) -> Option<(f32, f32)> {
        self.segments
            .iter()
            .flat_map(|s| s.episode.rewards.iter().copied())
            .filter(|r| r.is_finite())
            .fold(None, |acc, r| match acc {
                None => Some((r, r)),
                Some((lo, hi)) => Some((lo.min(r), hi.max(r))),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::{Episode, EpisodeShape};

    fn segment(t: usize, r: usize, i: usize) -> Segment {
        segment_with_reward(t, r, i, 0.0)
    }

    fn segment_with_reward(t: usize, r: usize, i: usize, reward: f32) -> Segment {
        let shape = EpisodeShape {
            n_agents: 1,
            obs_dim: 1,
            state_dim: 1,
            n_actions: 1,
            max_len: 50,
        };
        let mut e = Episode::new(shape, &[0.0], &[0.0], &[true]);
        e.push(&[0], reward, false, false, &[1.0], &[t as f32], &[true]);
        Segment {
            episode: e,
            prompt: Prompt {
                timestep_to_go: t,
                return_to_go: r,
                influence: i,
            },
            end_influence: 0.0,
        }
    }

    #[test]
    fn retrieval_picks_the_nearest_and_respects_ablation() {
        let space = PromptSpace {
            max_timestep: 40,
            return_low: 0.0,
            return_high: 20.0,
        };
        let mut store = DemoStore::new(10);
        store.insert(segment(10, 20, 0));
        store.insert(segment(30, 0, 10));
        store.insert(segment(20, 10, 5));
        let q = Prompt {
            timestep_to_go: 28,
            return_to_go: 2,
            influence: 9,
        };
        let full = PromptAblation::default();
        assert_eq!(
            store
                .nearest(&q, &space, &full)
                .unwrap()
                .prompt
                .timestep_to_go,
            30
        );
        let q2 = Prompt {
            timestep_to_go: 12,
            return_to_go: 0,
            influence: 10,
        };
        assert_eq!(
            store
                .nearest(&q2, &space, &full)
                .unwrap()
                .prompt
                .timestep_to_go,
            30
        );
        let t_only = PromptAblation {
            return_to_go: false,
            influence: false,
            demonstration: true,
        };
        assert_eq!(
            store
                .nearest(&q2, &space, &t_only)
                .unwrap()
                .prompt
                .timestep_to_go,
            10
        );
    }

    #[test]
    fn store_is_bounded_fifo() {
        let mut store = DemoStore::new(2);
        let space = PromptSpace {
            max_timestep: 40,
            return_low: 0.0,
            return_high: 20.0,
        };
        assert!(store
            .nearest(&segment(1, 0, 0).prompt, &space, &PromptAblation::default())
            .is_none());
        for t in [5, 6, 7] {
            store.insert(segment(t, 0, 0));
        }
        assert_eq!(store.len(), 2);
        let q = segment(5, 0, 0).prompt;
        // 5 was evicted; 6 is now nearest
        assert_eq!(
            store
                .nearest(&q, &space, &PromptAblation::default())
                .unwrap()
                .prompt
                .timestep_to_go,
            6
        );
    }

    #[test]
    fn longest_timestep_and_reward_range_follow_the_stored_segments() {
        let mut store = DemoStore::new(2);
        assert_eq!(store.longest_timestep(), None);
        assert_eq!(store.reward_range(), None);
        store.insert(segment_with_reward(30, 0, 0, -1.5));
        store.insert(segment_with_reward(12, 0, 0, 4.0));
        assert_eq!(store.longest_timestep(), Some(30));
        assert_eq!(store.reward_range(), Some((-1.5, 4.0)));
        // the 30-step segment (and its -1.5) is evicted: the bounds are of memory, not history
        store.insert(segment_with_reward(7, 0, 0, 0.5));
        assert_eq!(store.longest_timestep(), Some(12));
        assert_eq!(store.reward_range(), Some((0.5, 4.0)));
    }
}
