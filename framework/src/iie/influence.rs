//! Influence levels: raw influence values (computed through the mixer in `iie_models`) mapped
//! onto 11 levels 0..=10 for prompts.

use serde::{Deserialize, Serialize};

/// Influence levels 0..=10.
pub const INFLUENCE_LEVELS: usize = 11;

/// How raw influence values are normalised before rounding to a level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InfluenceNorm {
    /// `level = round(10 * clamp(v / M, 0, 1))` with M the largest value observed so far. Levels
    /// stay comparable across batches (a level-10 prompt means "as influential as anything
    /// seen"), which is what the prompt generator's targets need. Negative values are level 0.
    RunningMax,
    /// `level = round(10 * (v - min) / (max - min))` over the last observed batch.
    BatchRange,
    /// The value's mid-rank among the end influences in the demonstration store now
    /// (`DemoStore::influence_level`): levels are recomputed whenever a segment is used, so
    /// they follow the current distribution. Where no store is at hand, levels fall back to
    /// `RunningMax`.
    StoreQuantile,
}

/// Running normalisation state; call [`observe`](Self::observe) on each batch of raw values
/// before asking for levels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InfluenceScale {
    pub norm: InfluenceNorm,
    running_max: f32,
    batch_min: f32,
    batch_max: f32,
}

impl InfluenceScale {
    pub fn new(norm: InfluenceNorm) -> Self {
        Self {
            norm,
            running_max: 0.0,
            batch_min: 0.0,
            batch_max: 0.0,
        }
    }

    /// Updates the running maximum and the batch range; NaN values are ignored.
    pub fn observe(&mut self, values: &[f32]) {
        let finite = values.iter().copied().filter(|v| v.is_finite());
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for v in finite {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if lo <= hi {
            self.batch_min = lo;
            self.batch_max = hi;
            self.running_max = self.running_max.max(hi);
        }
    }

    pub fn running_max(&self) -> f32 {
        self.running_max
    }

    /// The level 0..=10 of a raw influence value.
    pub fn level(&self, value: f32) -> usize {
        if !value.is_finite() {
            return 0;
        }
        let fraction = match self.norm {
            InfluenceNorm::RunningMax | InfluenceNorm::StoreQuantile => {
                if self.running_max <= 0.0 {
                    0.0
                } else {
                    value / self.running_max
                }
            }
            InfluenceNorm::BatchRange => {
                let span = self.batch_max - self.batch_min;
                if span <= 0.0 {
                    0.0
                } else {
                    (value - self.batch_min) / span
                }
            }
        };
        let top = (INFLUENCE_LEVELS - 1) as f32;
        (fraction.clamp(0.0, 1.0) * top).round() as usize
    }
}

impl Default for InfluenceScale {
    fn default() -> Self {
        Self::new(InfluenceNorm::RunningMax)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn running_max_levels_keep_earlier_scale() {
        let mut s = InfluenceScale::new(InfluenceNorm::RunningMax);
        assert_eq!(s.level(3.0), 0, "nothing observed yet");
        s.observe(&[0.0, 1.0, 2.0]);
        assert_eq!(s.level(2.0), 10);
        assert_eq!(s.level(1.0), 5);
        assert_eq!(s.level(0.14), 1);
        assert_eq!(s.level(-1.0), 0);
        assert_eq!(s.level(f32::NAN), 0);
        s.observe(&[0.5, f32::NAN]);
        assert_eq!(
            s.running_max(),
            2.0,
            "a smaller batch does not shrink the scale"
        );
        s.observe(&[4.0]);
        assert_eq!(s.level(2.0), 5);
        assert_eq!(s.level(9.0), 10);
    }

    #[test]
    fn batch_range_uses_the_last_batch() {
        let mut s = InfluenceScale::new(InfluenceNorm::BatchRange);
        s.observe(&[-1.0, 1.0]);
        assert_eq!(s.level(-1.0), 0);
        assert_eq!(s.level(0.0), 5);
        assert_eq!(s.level(1.0), 10);
        s.observe(&[1.0, 1.0]);
        assert_eq!(s.level(1.0), 0, "an empty range maps everything to 0");
    }
}
