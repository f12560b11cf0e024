//! Per-interval IIE diagnostics: how often episodes start from imagination, how far decoding
//! had to move imagined states, how well imagined states and observations match the real ones
//! after `reset_to`, and why initialisations fell back to s0.

use serde::{Deserialize, Serialize};

/// Counters and sums over one logging interval; [`take`](Self::take) reads and clears them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct IieDiagnostics {
    /// Episodes played through [`IieExplorer`](crate::iie::IieExplorer).
    pub episodes: u64,
    /// Episodes the schedule asked to start from imagination.
    pub imagination_requested: u64,
    /// Episodes that really started at an imagined state.
    pub started_from_imagination: u64,
    /// Fallbacks to s0, by reason.
    pub fallback_empty: u64,
    pub fallback_decode_failed: u64,
    pub fallback_too_far: u64,
    pub fallback_reset_failed: u64,
    pub fallback_terminal: u64,
    pub fallback_imagine_failed: u64,
    /// Sum of `ProjectionReport::distance` over successful decodes.
    pub projection_distance_sum: f64,
    pub projection_count: u64,
    /// Sums of RMS(imagined last state - env state after `reset_to`) and RMS(imagined last
    /// observations - env observations after `reset_to`): the imagination model's and the
    /// observation model's disagreement with the simulator at the initialised state.
    pub state_error_sum: f64,
    pub obs_error_sum: f64,
    pub error_count: u64,
    /// Sum of imagined prefix lengths over started-from-imagination episodes.
    pub imagined_steps_sum: u64,
}

impl IieDiagnostics {
    pub fn fallbacks(&self) -> u64 {
        self.fallback_empty
            + self.fallback_decode_failed
            + self.fallback_too_far
            + self.fallback_reset_failed
            + self.fallback_terminal
            + self.fallback_imagine_failed
    }

    fn ratio(num: f64, den: u64) -> f64 {
        if den == 0 {
            0.0
        } else {
            num / den as f64
        }
    }

    /// Share of episodes that started from an imagined state.
    pub fn imagined_share(&self) -> f64 {
        Self::ratio(self.started_from_imagination as f64, self.episodes)
    }

    pub fn mean_projection_distance(&self) -> f64 {
        Self::ratio(self.projection_distance_sum, self.projection_count)
    }

    pub fn mean_state_error(&self) -> f64 {
        Self::ratio(self.state_error_sum, self.error_count)
    }

    pub fn mean_obs_error(&self) -> f64 {
        Self::ratio(self.obs_error_sum, self.error_count)
    }

    pub fn mean_imagined_len(&self) -> f64 {
        Self::ratio(
            self.imagined_steps_sum as f64,
            self.started_from_imagination,
        )
    }

    /// Named values for a log row (all finite).
    pub fn row(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("iie_episodes", self.episodes as f64),
            ("iie_imagined_share", self.imagined_share()),
            ("iie_imagined_len", self.mean_imagined_len()),
            ("iie_projection_distance", self.mean_projection_distance()),
            ("iie_state_error", self.mean_state_error()),
            ("iie_obs_error", self.mean_obs_error()),
            ("iie_fallbacks", self.fallbacks() as f64),
            (
                "iie_fallback_decode_failed",
                self.fallback_decode_failed as f64,
            ),
            ("iie_fallback_too_far", self.fallback_too_far as f64),
            ("iie_fallback_terminal", self.fallback_terminal as f64),
        ]
    }

    /// Returns the interval's values and starts a new interval.
    pub fn take(&mut self) -> Self {
        std::mem::take(self)
    }
}

/// Root mean square difference of two equally long slices (0 for empty ones).
pub fn rms_diff(a: &[f32], b: &[f32]) -> f64 {
    let n = a.len().min(b.len());
    if n == 0 {
        return 0.0;
    }
    let sq: f64 = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| f64::from(x - y) * f64::from(x - y))
        .sum();
    (sq / n as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn means_and_shares_divide_by_the_right_counts() {
        let mut d = IieDiagnostics {
            episodes: 4,
            started_from_imagination: 1,
            fallback_too_far: 2,
            fallback_terminal: 1,
            projection_distance_sum: 3.0,
            projection_count: 3,
            imagined_steps_sum: 7,
            ..Default::default()
        };
        assert_eq!(d.imagined_share(), 0.25);
        assert_eq!(d.fallbacks(), 3);
        assert_eq!(d.mean_projection_distance(), 1.0);
        assert_eq!(d.mean_imagined_len(), 7.0);
        assert_eq!(d.mean_state_error(), 0.0, "no samples is 0, not NaN");
        let taken = d.take();
        assert_eq!(taken.episodes, 4);
        assert_eq!(d, IieDiagnostics::default());
        assert!((rms_diff(&[0.0, 0.0], &[3.0, 4.0]) - 12.5f64.sqrt()).abs() < 1e-12);
    }
}
