//! The bounded one-shot demonstration store: segments described by their prompts, retrieved
//! by nearest prompt before imagining, and drawn (recency-weighted) to train the networks.
//!
//! Why these rules (issue 14): prompts are discrete, so many stored segments tie for the
//! nearest; ties went to the oldest slot, i.e. the near-random play of the first episodes.
//! Ties now go to the newest segment. Influence levels are not frozen at insertion: each
//! segment keeps its raw end influence and its level is computed when it is used, against the
//! store as it is then (see [`InfluenceScale`]), so early segments cannot keep the top levels
//! that the kappa tilt then points at.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::iie::influence::{InfluenceNorm, InfluenceScale, INFLUENCE_LEVELS};
use crate::iie::prompt::{Prompt, PromptAblation, PromptSpace};
use crate::iie::segments::Segment;

/// A FIFO of at most `capacity` segments, each stamped with its insertion number.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DemoStore {
    capacity: usize,
    segments: Vec<Segment>,
    /// Insertion number of each slot's segment (0 for the first segment ever stored).
    born: Vec<u64>,
    /// Where the next insert goes once full.
    next: usize,
    /// Segments inserted so far (the next insertion number).
    inserted: u64,
    /// The stored segments' raw end influences, ascending (NaN dropped), for quantile levels.
    sorted_influence: Vec<f32>,
}

/// A retrieved demonstration and how old it is.
#[derive(Debug, Clone, Copy)]
pub struct Retrieved<'a> {
    pub segment: &'a Segment,
    /// Insertions since it was stored (0: the newest).
    pub age: u64,
}

impl DemoStore {
    /// A store holding at most `capacity` segments (at least 1).
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity: capacity.max(1),
            segments: Vec::new(),
            born: Vec::new(),
            next: 0,
            inserted: 0,
            sorted_influence: Vec::new(),
        }
    }

    /// Whether a decoded store keeps its invariants and holds `shape`'s episodes.
    pub fn check(&self, shape: &crate::episode::EpisodeShape) -> Result<(), String> {
        let n = self.segments.len();
        if self.capacity == 0 || n > self.capacity || self.born.len() != n {
            return Err(format!(
                "{n} segments, {} stamps, capacity {}",
                self.born.len(),
                self.capacity
            ));
        }
        // Until full the next slot is the end; once full it cycles below the capacity.
        if (n < self.capacity && self.next != n) || self.next >= self.capacity {
            return Err(format!(
                "next slot {} with {n} segments for capacity {}",
                self.next, self.capacity
            ));
        }
        if let Some(b) = self.born.iter().find(|&&b| b >= self.inserted) {
            return Err(format!(
                "a segment stamped {b} of {} inserted",
                self.inserted
            ));
        }
        if self.sorted_influence.len() > n {
            return Err(format!(
                "{} influence values for {n} segments",
                self.sorted_influence.len()
            ));
        }
        for (i, s) in self.segments.iter().enumerate() {
            s.episode
                .check(shape)
                .map_err(|m| format!("segment {i}: {m}"))?;
        }
        Ok(())
    }

    pub fn len(&self) -> usize {
        self.segments.len()
    }

    pub fn is_empty(&self) -> bool {
        self.segments.is_empty()
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Segments inserted over the store's life (evicted ones included).
    pub fn inserted(&self) -> u64 {
        self.inserted
    }

    /// The stored segments, in slot order.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// Insertions since slot `i`'s segment was stored.
    pub fn age(&self, i: usize) -> u64 {
        self.inserted - 1 - self.born[i]
    }

    /// Adds a segment; once full, replaces the oldest. Empty segments carry no demonstration
    /// and are skipped.
    pub fn insert(&mut self, segment: Segment) {
        if segment.episode.is_empty() {
            return;
        }
        let raw = segment.end_influence;
        if self.segments.len() < self.capacity {
            self.segments.push(segment);
            self.born.push(self.inserted);
        } else {
            let old = std::mem::replace(&mut self.segments[self.next], segment);
            self.born[self.next] = self.inserted;
            self.remove_sorted(old.end_influence);
        }
        self.insert_sorted(raw);
        self.next = (self.next + 1) % self.capacity;
        self.inserted += 1;
    }

    fn insert_sorted(&mut self, v: f32) {
        if v.is_finite() {
            let at = self.sorted_influence.partition_point(|&x| x < v);
            self.sorted_influence.insert(at, v);
        }
    }

    fn remove_sorted(&mut self, v: f32) {
        if v.is_finite() {
            let at = self.sorted_influence.partition_point(|&x| x < v);
            if self.sorted_influence.get(at) == Some(&v) {
                self.sorted_influence.remove(at);
            }
        }
    }

    /// The influence level 0..=10 of a raw value, now. With [`InfluenceNorm::StoreQuantile`]
    /// it is the value's mid-rank among the stored end influences (the lowest stored value is
    /// level 0, the highest level 10); other norms use `scale` as it is now.
    pub fn influence_level(&self, raw: f32, scale: &InfluenceScale) -> usize {
        if scale.norm != InfluenceNorm::StoreQuantile {
            return scale.level(raw);
        }
        let v = &self.sorted_influence;
        if !raw.is_finite() || v.is_empty() {
            return 0;
        }
        let below = v.partition_point(|&x| x < raw);
        let at_or_below = v.partition_point(|&x| x <= raw);
        let top = (INFLUENCE_LEVELS - 1) as f64;
        if v.len() == 1 {
            return if at_or_below > 0 {
                INFLUENCE_LEVELS - 1
            } else {
                0
            };
        }
        // mid-rank of the tied run, in [0, n - 1] for stored values
        let rank = if at_or_below > below {
            (below + at_or_below - 1) as f64 / 2.0
        } else {
            below as f64 - 0.5
        };
        let fraction = (rank / (v.len() - 1) as f64).clamp(0.0, 1.0);
        (fraction * top).round() as usize
    }

    /// Slot `i`'s segment with its influence level recomputed now (see
    /// [`influence_level`](Self::influence_level)).
    pub fn levelled(&self, i: usize, scale: &InfluenceScale) -> Segment {
        let mut s = self.segments[i].clone();
        s.prompt.influence = self.influence_level(s.end_influence, scale);
        s
    }

    /// Slot `i`'s prompt with its influence level recomputed now.
    fn prompt_now(&self, i: usize, scale: &InfluenceScale) -> Prompt {
        let s = &self.segments[i];
        Prompt {
            influence: self.influence_level(s.end_influence, scale),
            ..s.prompt
        }
    }

    /// The stored segment whose prompt (influence levelled now) is nearest to `prompt`
    /// (normalised distance over the components the ablation keeps); among equally near
    /// ones, the newest.
    pub fn nearest(
        &self,
        prompt: &Prompt,
        space: &PromptSpace,
        ablation: &PromptAblation,
        scale: &InfluenceScale,
    ) -> Option<Retrieved<'_>> {
        let mut best: Option<(f32, u64, usize)> = None;
        for i in 0..self.segments.len() {
            let d = space.distance(&self.prompt_now(i, scale), prompt, ablation);
            let born = self.born[i];
            let better = match best {
                None => true,
                Some((bd, bb, _)) => d < bd || (d == bd && born > bb),
            };
            if better {
                best = Some((d, born, i));
            }
        }
        best.map(|(_, _, i)| Retrieved {
            segment: &self.segments[i],
            age: self.age(i),
        })
    }

    /// A slot drawn with weight `2^(-age / half_life)` (`half_life` in insertions; 0 or
    /// infinite: uniform), so training sees recent play more often than the stale start of
    /// the run while old segments keep a share. `None` when empty.
    pub fn draw_slot<R: Rng + ?Sized>(&self, half_life: f64, rng: &mut R) -> Option<usize> {
        let n = self.segments.len();
        if n == 0 {
            return None;
        }
        if !(half_life.is_finite() && half_life > 0.0) {
            return Some(rng.random_range(0..n));
        }
        // Ages of the stored segments are exactly 0..n (FIFO), so draw an age from the
        // geometric law truncated to [0, n) by inverting its CDF.
        let q = 0.5f64.powf(1.0 / half_life);
        let tail = q.powi(n as i32);
        let u: f64 = rng.random();
        let age = ((1.0 - u * (1.0 - tail)).ln() / q.ln()).floor() as usize;
        let age = age.min(n - 1);
        // the newest segment sits just before `next` (FIFO ring)
        Some((self.next + self.capacity - 1 - age) % self.capacity)
    }

    /// The longest stored segment's timestep-to-go (`None` when empty).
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
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn segment(t: usize, r: usize, i: usize) -> Segment {
        segment_with(t, r, i, 0.0, 0.0)
    }

    fn segment_with(t: usize, r: usize, i: usize, reward: f32, raw: f32) -> Segment {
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
            end_influence: raw,
        }
    }

    fn space() -> PromptSpace {
        PromptSpace {
            max_timestep: 40,
            return_low: 0.0,
            return_high: 20.0,
        }
    }

    /// The stored levels as they were cut (running max never observed: `level` is 0 for
    /// raw 0, so tests that care about I set levels through raw values and a scale).
    fn frozen() -> InfluenceScale {
        InfluenceScale::new(InfluenceNorm::RunningMax)
    }

    #[test]
    fn retrieval_picks_the_nearest_and_respects_ablation() {
        let mut scale = frozen();
        scale.observe(&[10.0]);
        let mut store = DemoStore::new(10);
        store.insert(segment_with(10, 20, 0, 0.0, 0.0));
        store.insert(segment_with(30, 0, 10, 0.0, 10.0));
        store.insert(segment_with(20, 10, 5, 0.0, 5.0));
        let q = Prompt {
            timestep_to_go: 28,
            return_to_go: 2,
            influence: 9,
        };
        let full = PromptAblation::default();
        let t_of = |q: &Prompt, a: &PromptAblation| {
            store
                .nearest(q, &space(), a, &scale)
                .unwrap()
                .segment
                .prompt
                .timestep_to_go
        };
        assert_eq!(t_of(&q, &full), 30);
        let q2 = Prompt {
            timestep_to_go: 12,
            return_to_go: 0,
            influence: 10,
        };
        assert_eq!(t_of(&q2, &full), 30);
        let t_only = PromptAblation {
            return_to_go: false,
            influence: false,
            ..PromptAblation::default()
        };
        assert_eq!(t_of(&q2, &t_only), 10);
    }

    #[test]
    fn ties_go_to_the_newest_segment_and_ages_count_insertions() {
        let mut store = DemoStore::new(10);
        for r in [1.0, 2.0, 3.0] {
            // same prompt, told apart by their reward
            store.insert(segment_with(5, 0, 0, r, 0.0));
        }
        let q = segment(5, 0, 0).prompt;
        let got = store
            .nearest(&q, &space(), &PromptAblation::default(), &frozen())
            .unwrap();
        assert_eq!(got.segment.episode.rewards, vec![3.0]);
        assert_eq!(got.age, 0);
        store.insert(segment_with(9, 0, 0, 4.0, 0.0));
        let got = store
            .nearest(&q, &space(), &PromptAblation::default(), &frozen())
            .unwrap();
        assert_eq!(got.segment.episode.rewards, vec![3.0]);
        assert_eq!(got.age, 1, "one segment was stored after it");
    }

    #[test]
    fn a_decoded_store_with_an_impossible_next_slot_fails_its_check() {
        let mut store = DemoStore::new(4);
        store.insert(segment(5, 0, 0));
        store.insert(segment(6, 0, 0));
        let shape = store.segments()[0].episode.shape;
        assert_eq!(store.check(&shape), Ok(()));
        // Not full, so the next draw slot must be the end: slot 3 would index past it.
        store.next = 3;
        let err = store.check(&shape).unwrap_err();
        assert!(err.contains("next slot 3 with 2 segments"), "{err}");
        store.next = 2;
        for t in 7..9 {
            store.insert(segment(t, 0, 0));
        }
        assert_eq!((store.len(), store.next), (4, 0));
        assert_eq!(store.check(&shape), Ok(()));
    }

    #[test]
    fn store_is_bounded_fifo() {
        let mut store = DemoStore::new(2);
        assert!(store
            .nearest(
                &segment(1, 0, 0).prompt,
                &space(),
                &PromptAblation::default(),
                &frozen()
            )
            .is_none());
        for t in [5, 6, 7] {
            store.insert(segment(t, 0, 0));
        }
        assert_eq!(store.len(), 2);
        assert_eq!(store.inserted(), 3);
        let q = segment(5, 0, 0).prompt;
        // 5 was evicted; 6 is now nearest
        let got = store
            .nearest(&q, &space(), &PromptAblation::default(), &frozen())
            .unwrap();
        assert_eq!(got.segment.prompt.timestep_to_go, 6);
        assert_eq!(got.age, 1);
    }

    #[test]
    fn quantile_levels_follow_the_store_not_the_insertion_time() {
        let q = InfluenceScale::new(InfluenceNorm::StoreQuantile);
        let mut store = DemoStore::new(3);
        assert_eq!(store.influence_level(1.0, &q), 0, "empty store");
        store.insert(segment_with(1, 0, 10, 0.0, 1.0));
        assert_eq!(store.influence_level(1.0, &q), 10, "alone, it is the top");
        store.insert(segment_with(2, 0, 10, 0.0, 5.0));
        store.insert(segment_with(3, 0, 10, 0.0, 9.0));
        // the first segment, level 10 when cut, is now the least influential
        assert_eq!(store.levelled(0, &q).prompt.influence, 0);
        assert_eq!(store.levelled(1, &q).prompt.influence, 5);
        assert_eq!(store.levelled(2, &q).prompt.influence, 10);
        // a value between stored ones sits between their levels; ties share the mid-rank
        assert_eq!(store.influence_level(3.0, &q), 3);
        store.insert(segment_with(4, 0, 0, 0.0, 9.0)); // evicts raw 1.0
        assert_eq!(store.influence_level(5.0, &q), 0);
        assert_eq!(
            store.influence_level(9.0, &q),
            8,
            "mid-rank of two tied tops is 1.5 of 2"
        );
        assert_eq!(store.influence_level(f32::NAN, &q), 0);
        // retrieval sees the levels of now: asking for I = 0 finds the raw-5 segment
        let want = Prompt {
            timestep_to_go: 2,
            return_to_go: 0,
            influence: 0,
        };
        let got = store
            .nearest(&want, &space(), &PromptAblation::default(), &q)
            .unwrap();
        assert_eq!(got.segment.end_influence, 5.0);
    }

    #[test]
    fn draws_favour_recent_segments_by_half_life() {
        let mut store = DemoStore::new(100);
        for t in 0..150 {
            store.insert(segment(t, 0, 0));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut ages = vec![0usize; 100];
        for _ in 0..20_000 {
            let slot = store.draw_slot(10.0, &mut rng).unwrap();
            ages[store.age(slot) as usize] += 1;
        }
        let share = |lo: usize, hi: usize| ages[lo..hi].iter().sum::<usize>() as f64 / 20_000.0;
        // P(age < 10) = (1 - 2^-1) / (1 - 2^-10) ~ 0.5
        assert!((share(0, 10) - 0.5).abs() < 0.03, "{}", share(0, 10));
        assert!((share(10, 20) - 0.25).abs() < 0.03, "{}", share(10, 20));
        assert!(ages[99] < 20, "the oldest is rare");
        // uniform without a half-life
        let mut uniform = vec![0usize; 100];
        for _ in 0..20_000 {
            uniform[store.age(store.draw_slot(0.0, &mut rng).unwrap()) as usize] += 1;
        }
        let old = uniform[50..].iter().sum::<usize>() as f64 / 20_000.0;
        assert!((old - 0.5).abs() < 0.03, "{old}");
        assert!(DemoStore::new(3).draw_slot(10.0, &mut rng).is_none());
    }

    #[test]
    fn longest_timestep_and_reward_range_follow_the_stored_segments() {
        let mut store = DemoStore::new(2);
        assert_eq!(store.longest_timestep(), None);
        assert_eq!(store.reward_range(), None);
        store.insert(segment_with(30, 0, 0, -1.5, 0.0));
        store.insert(segment_with(12, 0, 0, 4.0, 0.0));
        assert_eq!(store.longest_timestep(), Some(30));
        assert_eq!(store.reward_range(), Some((-1.5, 4.0)));
        // the 30-step segment (and its -1.5) is evicted: the bounds are of memory, not history
        store.insert(segment_with(7, 0, 0, 0.5, 0.0));
        assert_eq!(store.longest_timestep(), Some(12));
        assert_eq!(store.reward_range(), Some((0.5, 4.0)));
    }
}
