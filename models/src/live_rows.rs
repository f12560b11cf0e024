//! Which agent rows of a padded batch are still live at each step, so that the recurrent
//! agent's training forward and BPTT compute only those.
//!
//! Why: a batch is padded to its longest episode, and on dense 3m the episodes of a replay
//! sample average ~17 transitions against a longest of ~40-60, so most of the GRU's work was
//! on padding whose outputs the loss masks away. With the episodes longest first
//! ([`EpisodeBatch::longest_first`]), the rows live at slot `t` (the episodes with more than
//! `t` slots) are a prefix of that step's rows, and the per-step work shrinks with them. The
//! maths on live slots is unchanged; the Qs of padded slots come out as 0 instead of what the
//! GRU made of zero inputs, and the loss masks both.

use iie_framework::episode::EpisodeBatch;
use tch::{Device, Kind, Tensor};

/// Live rows per step of a time-major `[T, rows]` layout, and how to pack and unpack it.
#[derive(Debug)]
pub struct LiveRows {
    /// Rows live at each step: non-increasing, each at most `rows`.
    per_step: Vec<i64>,
    rows: i64,
    /// Slots of each episode (`L + 1`), batch order; empty for [`all`](Self::all).
    slots: Vec<i64>,
    /// Positions of the live rows in the flat `[T * rows]` layout, in packed order (step by
    /// step); `None` when every row is live at every step.
    index: Option<Tensor>,
}

impl LiveRows {
    /// Every row live at every step: the layout is used as it is.
    pub fn all(steps: i64, rows: i64) -> Self {
        Self {
            per_step: vec![rows; steps.max(0) as usize],
            rows,
            slots: Vec::new(),
            index: None,
        }
    }

    /// The live agent rows of `batch` (rows `episode * n_agents + agent`): an episode of `L`
    /// transitions is live at its `L + 1` slots (the last one bootstraps the target). Falls
    /// back to [`all`](Self::all) unless the episodes are longest first.
    pub fn of_batch(batch: &EpisodeBatch, device: Device) -> Self {
        let (t, n) = (batch.max_t as i64, batch.shape.n_agents as i64);
        let rows = batch.batch_size as i64 * n;
        let slots: Vec<i64> = batch.lengths().iter().map(|&l| l as i64 + 1).collect();
        if !slots.windows(2).all(|w| w[0] >= w[1]) || slots.iter().all(|&s| s >= t) {
            return Self::all(t, rows);
        }
        let per_step: Vec<i64> = (0..t)
            .map(|step| slots.iter().filter(|&&s| s > step).count() as i64 * n)
            .collect();
        let index: Vec<i64> = per_step
            .iter()
            .enumerate()
            .flat_map(|(step, &live)| (0..live).map(move |r| step as i64 * rows + r))
            .collect();
        Self {
            per_step,
            rows,
            slots,
            index: Some(Tensor::from_slice(&index).to_device(device)),
        }
    }

    /// Positions of the live slots in a flat batch-major `[B * steps]` layout (slot `t` of
    /// episode `b` at `b * steps + t`), for the mixers; `None` when every slot is live.
    pub fn slot_index(&self, steps: i64, device: Device) -> Option<Tensor> {
        if self.index.is_none() || self.slots.iter().all(|&s| s >= steps) {
            return None;
        }
        let index: Vec<i64> = self
            .slots
            .iter()
            .enumerate()
            .flat_map(|(b, &s)| (0..s.min(steps)).map(move |t| b as i64 * steps + t))
            .collect();
        Some(Tensor::from_slice(&index).to_device(device))
    }

    /// The same live rows (the index tensor shared, not copied).
    pub fn shallow_clone(&self) -> Self {
        Self {
            per_step: self.per_step.clone(),
            rows: self.rows,
            slots: self.slots.clone(),
            index: self.index.as_ref().map(Tensor::shallow_clone),
        }
    }

    /// Steps of the layout.
    pub fn steps(&self) -> usize {
        self.per_step.len()
    }

    /// Rows live at each step.
    pub fn per_step(&self) -> &[i64] {
        &self.per_step
    }

    /// `(offset in the packed rows, live rows)` of each step.
    pub fn segments(&self) -> impl Iterator<Item = (i64, i64)> + '_ {
        self.per_step.iter().scan(0, |offset, &live| {
            let segment = (*offset, live);
            *offset += live;
            Some(segment)
        })
    }

    /// Live rows in all, the packed length.
    pub fn total(&self) -> i64 {
        self.per_step.iter().sum()
    }

    /// The live rows of a flat time-major `[T * rows, ...]` tensor, step by step.
    pub fn pack(&self, flat: &Tensor) -> Tensor {
        match &self.index {
            Some(index) => flat.index_select(0, index),
            None => flat.shallow_clone(),
        }
    }

    /// A packed `[total, D]` tensor back in the flat `[T * rows, D]` layout, 0 where a row is
    /// not live (differentiable in `packed`).
    pub fn unpack(&self, packed: &Tensor) -> Tensor {
        let Some(index) = &self.index else {
            return packed.shallow_clone();
        };
        let d = packed.size()[1];
        let full = self.per_step.len() as i64 * self.rows;
        Tensor::zeros([full, d], (Kind::Float, packed.device())).index_copy(0, index, packed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::tests::{episode, shape};

    #[test]
    fn live_rows_follow_the_longest_first_lengths() {
        // Lengths 4, 2, 1 transitions: 5, 3 and 2 slots; 2 agents per episode.
        let (a, b, c) = (episode(4, 0.0), episode(2, 1.0), episode(1, 2.0));
        let batch = EpisodeBatch::from_episodes(&[&a, &b, &c]);
        assert_eq!(batch.shape.n_agents, shape().n_agents);
        let live = LiveRows::of_batch(&batch, Device::Cpu);
        let n = shape().n_agents as i64;
        assert_eq!(live.per_step(), &[3 * n, 3 * n, 2 * n, n, n]);
        assert_eq!(live.total(), 10 * n);
        let segments: Vec<(i64, i64)> = live.segments().collect();
        assert_eq!(segments[2], (6 * n, 2 * n));
        // Slots 5, 3, 2 in a [3, 4] batch-major layout: 4 + 3 + 2 live.
        let slots: Vec<i64> = live
            .slot_index(4, Device::Cpu)
            .map(|i| Vec::try_from(i).expect("ints"))
            .expect("some slots are padding");
        assert_eq!(slots, vec![0, 1, 2, 3, 4, 5, 6, 8, 9]);
        // Packing then unpacking keeps the live rows and zeroes the rest.
        let rows = 3 * n;
        let flat = Tensor::arange(5 * rows, (Kind::Float, Device::Cpu)).view([5 * rows, 1]) + 1.0;
        let round = live.unpack(&live.pack(&flat));
        let kept: Vec<f32> = Vec::try_from(round.view([-1])).expect("floats");
        for (i, v) in kept.iter().enumerate() {
            let (step, row) = (i as i64 / rows, i as i64 % rows);
            let expect = if row < live.per_step()[step as usize] {
                i as f32 + 1.0
            } else {
                0.0
            };
            assert_eq!(*v, expect, "slot {step}, row {row}");
        }
    }

    #[test]
    fn unsorted_or_full_batches_use_every_row() {
        let (a, b) = (episode(1, 0.0), episode(3, 1.0));
        let unsorted = EpisodeBatch::from_episodes(&[&a, &b]);
        let live = LiveRows::of_batch(&unsorted, Device::Cpu);
        assert!(live.index.is_none());
        assert_eq!(live.per_step(), &[4, 4, 4, 4]);
        let full = EpisodeBatch::from_episodes(&[&b, &b]);
        assert!(LiveRows::of_batch(&full, Device::Cpu).index.is_none());
    }
}
