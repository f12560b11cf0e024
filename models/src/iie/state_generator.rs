//! What the generative returning baselines share (`returning = "cvae_gan" | "cg_diffusion"`):
//! a model of segment end states conditioned on s0 and the prompt, trained after every s0
//! episode on the same segments as the prompt generator, that proposes a state alone
//! ([`iie_framework::iie::Start::State`]). The imaginer samples the prompt (Algorithm 1) and
//! asks the generator for the state; the runner logs the generator's columns.

use std::path::Path;

use rand::RngCore;

use iie_framework::iie::{Prompt, Segment};

#[cfg(test)]
pub(crate) mod toy;

use crate::error::Result;

pub trait StateGenerator: std::fmt::Debug + Send {
    /// One optimizer step on `segments` (their s0, prompt and end state). A non-finite loss
    /// is an error: the run stops, as for the GPT's.
    fn train_step(&mut self, segments: &[&Segment], rng: &mut dyn RngCore) -> Result<()>;

    /// A state to start at, from `s0` under `prompt`.
    fn propose(&self, s0: &[f32], prompt: &Prompt, rng: &mut dyn RngCore) -> Vec<f32>;

    /// The metric columns it logs after the runner's.
    fn columns(&self) -> &'static [&'static str];

    /// The values of [`columns`](Self::columns) over the logging interval (a new one starts).
    fn take_row(&mut self) -> Vec<f64>;

    /// Writes its networks, optimizer states and open logging window as `<name>_*` in `dir`.
    fn save(&self, dir: &Path, name: &str) -> Result<()>;

    /// Restores what [`save`](Self::save) wrote.
    fn load(&mut self, dir: &Path, name: &str) -> Result<()>;
}

/// Writes a serde value as `<name>_window.json` (a generator's logging window; the GC-policy's
/// archive and counters with it).
pub(crate) fn save_json<T: serde::Serialize>(value: &T, dir: &Path, name: &str) -> Result<()> {
    use crate::error::ModelError;
    let path = dir.join(format!("{name}_window.json"));
    let json = serde_json::to_string(value).map_err(|e| ModelError::Checkpoint {
        path: path.display().to_string(),
        reason: e.to_string(),
    })?;
    std::fs::write(&path, json).map_err(|source| ModelError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// Reads what [`save_json`] wrote.
pub(crate) fn load_json<T: serde::de::DeserializeOwned>(dir: &Path, name: &str) -> Result<T> {
    use crate::error::ModelError;
    let path = dir.join(format!("{name}_window.json"));
    let text = std::fs::read_to_string(&path).map_err(|source| ModelError::Io {
        path: path.display().to_string(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| ModelError::Checkpoint {
        path: path.display().to_string(),
        reason: e.to_string(),
    })
}

/// The segments with transitions, and their initial and end states as flat rows: what the
/// generators train on.
pub(crate) struct EndStates<'a> {
    pub segments: Vec<&'a Segment>,
    pub s0: Vec<f32>,
    pub end: Vec<f32>,
}

pub(crate) fn end_states<'a>(segments: &[&'a Segment], state_dim: usize) -> EndStates<'a> {
    let segments: Vec<&Segment> = segments
        .iter()
        .copied()
        .filter(|s| !s.episode.is_empty())
        .collect();
    let mut s0 = Vec::with_capacity(segments.len() * state_dim);
    let mut end = Vec::with_capacity(segments.len() * state_dim);
    for g in &segments {
        s0.extend_from_slice(g.episode.state_at(0));
        end.extend_from_slice(g.episode.state_at(g.episode.len()));
    }
    EndStates { segments, s0, end }
}

/// `n` standard normal draws from `rng` (Box-Muller): generators draw all their noise from
/// the run's RNG, so a run is the same under a seed whichever thread used torch's generator.
pub(crate) fn normals(rng: &mut dyn RngCore, n: usize) -> Vec<f32> {
    use rand::Rng;
    (0..n)
        .map(|_| {
            let u1: f64 = rng.random_range(f64::EPSILON..1.0);
            let u2: f64 = rng.random();
            ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
        })
        .collect()
}

/// Checks a generator's per-feature bounds (`EnvSpec::state_layout.bounds()`); returns the
/// widths.
pub(crate) fn checked_widths(
    state_dim: usize,
    bounds: &(Vec<f32>, Vec<f32>),
    method: &str,
) -> std::result::Result<Vec<f32>, String> {
    let (low, high) = bounds;
    if low.len() != state_dim || high.len() != state_dim {
        return Err(format!(
            "state bounds have {} / {} features, the state {state_dim}",
            low.len(),
            high.len()
        ));
    }
    if let Some(i) =
        (0..state_dim).find(|&i| !(low[i].is_finite() && high[i].is_finite() && high[i] >= low[i]))
    {
        return Err(format!(
            "state feature {i} has bounds [{}, {}]: {method} needs finite ranges",
            low[i], high[i]
        ));
    }
    Ok(high.iter().zip(low).map(|(h, l)| h - l).collect())
}
