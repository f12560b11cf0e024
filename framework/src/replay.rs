//! A FIFO replay buffer of whole episodes with uniform sampling.

use rand::seq::index::sample;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::episode::{Episode, EpisodeBatch, EpisodeShape};

/// Capacity and batch size; pymarl's defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReplayConfig {
    /// Episodes kept; the oldest is dropped first.
    pub capacity: usize,
    /// Episodes per sampled batch.
    pub batch_size: usize,
}

impl Default for ReplayConfig {
    fn default() -> Self {
        Self {
            capacity: 5000,
            batch_size: 32,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ReplayBuffer {
    config: ReplayConfig,
    episodes: Vec<Episode>,
    /// Where the next insert goes once full (ring order).
    next: usize,
    inserted: u64,
}

impl ReplayBuffer {
    pub fn new(config: ReplayConfig) -> Self {
        assert!(config.capacity > 0, "replay capacity must be positive");
        Self {
            config,
            episodes: Vec::new(),
            next: 0,
            inserted: 0,
        }
    }

    /// Whether a decoded buffer keeps its invariants and holds `shape`'s episodes (a zeroed
    /// or truncated file decodes to something that does not).
    pub fn check(&self, shape: &EpisodeShape) -> Result<(), String> {
        let c = self.config;
        if c.capacity == 0 || c.batch_size == 0 {
            return Err(format!(
                "capacity {} and batch size {} must be positive",
                c.capacity, c.batch_size
            ));
        }
        if self.episodes.len() > c.capacity || self.next >= c.capacity {
            return Err(format!(
                "{} episodes, next slot {}, for capacity {}",
                self.episodes.len(),
                self.next,
                c.capacity
            ));
        }
        if (self.inserted as u128) < self.episodes.len() as u128 {
            return Err(format!(
                "{} episodes stored but {} ever inserted",
                self.episodes.len(),
                self.inserted
            ));
        }
        for (i, e) in self.episodes.iter().enumerate() {
            e.check(shape).map_err(|m| format!("episode {i}: {m}"))?;
        }
        Ok(())
    }

    pub fn config(&self) -> ReplayConfig {
        self.config
    }

    pub fn insert(&mut self, episode: Episode) {
        if self.episodes.len() < self.config.capacity {
            self.episodes.push(episode);
        } else {
            self.episodes[self.next] = episode;
        }
        self.next = (self.next + 1) % self.config.capacity;
        self.inserted += 1;
    }

    pub fn len(&self) -> usize {
        self.episodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.episodes.is_empty()
    }

    /// Episodes ever inserted, including those since dropped.
    pub fn inserted(&self) -> u64 {
        self.inserted
    }

    pub fn can_sample(&self) -> bool {
        self.episodes.len() >= self.config.batch_size
    }

    /// `batch_size` distinct episodes chosen uniformly, or `None` if too few are stored.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Option<EpisodeBatch> {
        self.sample_n(self.config.batch_size, rng)
    }

    pub fn sample_n<R: Rng + ?Sized>(&self, n: usize, rng: &mut R) -> Option<EpisodeBatch> {
        if n == 0 || self.episodes.len() < n {
            return None;
        }
        let picked: Vec<&Episode> = sample(rng, self.episodes.len(), n)
            .into_iter()
            .map(|i| &self.episodes[i])
            .collect();
        Some(EpisodeBatch::from_episodes(&picked))
    }

    pub fn episodes(&self) -> impl Iterator<Item = &Episode> {
        self.episodes.iter()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::EpisodeShape;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn ep(tag: f32) -> Episode {
        let shape = EpisodeShape {
            n_agents: 1,
            obs_dim: 1,
            state_dim: 1,
            n_actions: 1,
            max_len: 3,
        };
        let mut e = Episode::new(shape, &[tag], &[tag], &[true]);
        e.push(&[0], tag, true, false, &[tag], &[tag], &[true]);
        e
    }

    #[test]
    fn fifo_drops_oldest_and_samples_distinct_uniformly() {
        let mut buf = ReplayBuffer::new(ReplayConfig {
            capacity: 4,
            batch_size: 2,
        });
        for i in 0..6 {
            buf.insert(ep(i as f32));
        }
        assert_eq!(buf.len(), 4);
        assert_eq!(buf.inserted(), 6);
        let kept: Vec<f32> = buf.episodes().map(|e| e.rewards[0]).collect();
        assert_eq!(kept, vec![4.0, 5.0, 2.0, 3.0]);

        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut counts = [0usize; 6];
        for _ in 0..4000 {
            let b = buf.sample(&mut rng).unwrap();
            assert_ne!(
                b.rewards[0], b.rewards[b.max_t],
                "sampled the same episode twice"
            );
            for k in 0..2 {
                counts[b.rewards[k * b.max_t] as usize] += 1;
            }
        }
        assert_eq!(counts[0] + counts[1], 0);
        for c in &counts[2..] {
            assert!((1800..2200).contains(c), "not uniform: {counts:?}");
        }
        assert!(buf.sample_n(5, &mut rng).is_none());
    }
}
