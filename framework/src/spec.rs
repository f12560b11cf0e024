//! What an environment looks like from the outside: sizes, limits and the meaning of each
//! global-state feature. Encoders, the imagination model and diagnostics read the layout.

use std::ops::Range;

use serde::{Deserialize, Serialize};

/// How the values of one feature group are constrained.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum FeatureKind {
    /// Any value in `[low, high]`.
    Continuous { low: f32, high: f32 },
    /// `levels` evenly spaced values from `low` to `high` inclusive (grid coordinates, counters).
    Discrete { low: f32, high: f32, levels: u32 },
    /// 0 or 1 per feature.
    Binary,
    /// Exactly one feature of the group is 1 (unit types, last actions). `allow_none` also permits
    /// all zeros (for example a dead unit's type slot).
    OneHot { allow_none: bool },
}

impl FeatureKind {
    /// Bounds a decoder can project onto: finite, `low <= high`, and a discrete range of at
    /// least two levels over `low < high` (snapping divides by `high - low`).
    pub fn check(&self) -> Result<(), String> {
        match *self {
            Self::Continuous { low, high }
                if !(low.is_finite() && high.is_finite() && low <= high) =>
            {
                Err(format!(
                    "continuous bounds [{low}, {high}] must be finite with low <= high"
                ))
            }
            Self::Discrete { low, high, levels }
                if !(low.is_finite() && high.is_finite() && low < high && levels >= 2) =>
            {
                Err(format!(
                    "discrete bounds [{low}, {high}] with {levels} levels: need finite \
                     low < high and at least 2 levels"
                ))
            }
            _ => Ok(()),
        }
    }

    /// Bounds every value of the group lies in.
    pub fn bounds(&self) -> (f32, f32) {
        match *self {
            Self::Continuous { low, high } | Self::Discrete { low, high, .. } => (low, high),
            Self::Binary | Self::OneHot { .. } => (0.0, 1.0),
        }
    }
}

/// A named, contiguous run of state features, e.g. `ally[0].health`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureGroup {
    pub name: String,
    pub start: usize,
    pub len: usize,
    pub kind: FeatureKind,
}

impl FeatureGroup {
    pub fn range(&self) -> Range<usize> {
        self.start..self.start + self.len
    }
}

/// The global state's layout: groups in order, covering `0..len()` without gaps.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StateLayout {
    groups: Vec<FeatureGroup>,
}

impl StateLayout {
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends a group of `len` features; returns its range.
    pub fn push(&mut self, name: impl Into<String>, len: usize, kind: FeatureKind) -> Range<usize> {
        let start = self.len();
        self.groups.push(FeatureGroup {
            name: name.into(),
            start,
            len,
            kind,
        });
        start..start + len
    }

    /// Builder form of [`push`](Self::push).
    pub fn with(mut self, name: impl Into<String>, len: usize, kind: FeatureKind) -> Self {
        self.push(name, len, kind);
        self
    }

    pub fn len(&self) -> usize {
        self.groups.last().map_or(0, |g| g.start + g.len)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn groups(&self) -> &[FeatureGroup] {
        &self.groups
    }

    pub fn group(&self, name: &str) -> Option<&FeatureGroup> {
        self.groups.iter().find(|g| g.name == name)
    }

    /// The group that holds feature `index`.
    pub fn group_of(&self, index: usize) -> Option<&FeatureGroup> {
        self.groups.iter().find(|g| g.range().contains(&index))
    }

    /// Per-feature lower and upper bounds, state_dim long each.
    pub fn bounds(&self) -> (Vec<f32>, Vec<f32>) {
        let mut low = Vec::with_capacity(self.len());
        let mut high = Vec::with_capacity(self.len());
        for g in &self.groups {
            let (l, h) = g.kind.bounds();
            low.extend(std::iter::repeat_n(l, g.len));
            high.extend(std::iter::repeat_n(h, g.len));
        }
        (low, high)
    }
}

/// Sizes and limits of an environment, fixed for its lifetime.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnvSpec {
    /// Human-readable name, e.g. `combat/3m`.
    pub name: String,
    pub n_agents: usize,
    pub obs_dim: usize,
    pub state_dim: usize,
    pub n_actions: usize,
    /// Steps after which an episode is truncated.
    pub episode_limit: usize,
    /// The action a finished (dead) agent must take, if the env has such agents.
    pub noop_action: Option<usize>,
    /// Bounds of an episode's return, used to discretise return-to-go prompts.
    pub return_bounds: (f32, f32),
    pub state_layout: StateLayout,
}

impl EnvSpec {
    /// Checks internal consistency; conformance and `build()` call it.
    pub fn validate(&self) -> Result<(), String> {
        if self.n_agents == 0 || self.n_actions == 0 || self.obs_dim == 0 {
            return Err("n_agents, n_actions and obs_dim must be positive".into());
        }
        if self.episode_limit == 0 {
            return Err("episode_limit must be positive".into());
        }
        if self.state_layout.len() != self.state_dim {
            return Err(format!(
                "state_layout covers {} features but state_dim is {}",
                self.state_layout.len(),
                self.state_dim
            ));
        }
        for g in self.state_layout.groups() {
            if let Err(reason) = g.kind.check() {
                return Err(format!("state_layout group `{}`: {reason}", g.name));
            }
        }
        if let Some(noop) = self.noop_action {
            if noop >= self.n_actions {
                return Err(format!(
                    "noop_action {noop} >= n_actions {}",
                    self.n_actions
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(kind: FeatureKind) -> EnvSpec {
        EnvSpec {
            name: "t".into(),
            n_agents: 1,
            obs_dim: 1,
            state_dim: 2,
            n_actions: 2,
            episode_limit: 5,
            noop_action: None,
            return_bounds: (0.0, 1.0),
            state_layout: StateLayout::new()
                .with("ok", 1, FeatureKind::Binary)
                .with("x", 1, kind),
        }
    }

    #[test]
    fn feature_bounds_a_decoder_cannot_use_are_refused_by_group() {
        let ok = [
            FeatureKind::Continuous {
                low: -1.0,
                high: 1.0,
            },
            FeatureKind::Continuous {
                low: 2.0,
                high: 2.0,
            },
            FeatureKind::Discrete {
                low: 0.0,
                high: 4.0,
                levels: 5,
            },
        ];
        for kind in ok {
            assert_eq!(spec(kind).validate(), Ok(()), "{kind:?}");
        }
        let bad = [
            FeatureKind::Continuous {
                low: 1.0,
                high: -1.0,
            },
            FeatureKind::Continuous {
                low: 0.0,
                high: f32::INFINITY,
            },
            FeatureKind::Continuous {
                low: f32::NAN,
                high: 1.0,
            },
            FeatureKind::Discrete {
                low: 1.0,
                high: 1.0,
                levels: 3,
            },
            FeatureKind::Discrete {
                low: 0.0,
                high: 1.0,
                levels: 1,
            },
        ];
        for kind in bad {
            let err = spec(kind).validate().unwrap_err();
            assert!(err.contains("group `x`"), "{kind:?}: {err}");
        }
    }
}
