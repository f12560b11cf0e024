//! `iie_envs._native`: the Rust side of the `iie_envs` Python package. The PettingZoo and
//! SMAC-style faces are thin Python classes over [`env::Env`]; [`vec_env::VecEnv`] steps many
//! envs per call with the GIL released.

mod core;
mod env;
mod vec_env;

use iie_framework::error::Error;
use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::{PyNotImplementedError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Maps a Rust error to the Python exception a caller would expect, keeping the Rust message;
/// `context` (e.g. "env 3") goes in front.
pub(crate) fn to_py(e: &Error, context: Option<&str>) -> PyErr {
    let msg = match context {
        Some(c) => format!("{c}: {e}"),
        None => e.to_string(),
    };
    match e {
        Error::WrongActionCount { .. }
        | Error::IllegalAction { .. }
        | Error::InvalidTarget { .. }
        | Error::Decode(_)
        | Error::Config { .. } => PyValueError::new_err(msg),
        Error::ResetToUnsupported { .. } => PyNotImplementedError::new_err(msg),
        _ => PyRuntimeError::new_err(msg),
    }
}

pub(crate) fn poisoned<T>(_: T) -> PyErr {
    PyRuntimeError::new_err("the env is unusable: an earlier call panicked while holding it")
}

/// Reads actions from a 1-D integer numpy array or any sequence of ints.
pub(crate) fn extract_actions(actions: &Bound<'_, PyAny>) -> PyResult<Vec<i64>> {
    if let Ok(array) = actions.cast::<PyArray1<i64>>() {
        return Ok(array.readonly().as_slice()?.to_vec());
    }
    actions.extract::<Vec<i64>>().map_err(|_| {
        PyValueError::new_err("actions must be a 1-D sequence of ints (one per agent)")
    })
}

/// A projection report (what `reset_to` had to change) as a dict.
pub(crate) fn report_dict<'py>(
    py: Python<'py>,
    report: &iie_framework::encoder::ProjectionReport,
    tolerance: f32,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("distance", report.distance)?;
    d.set_item("max_abs", report.max_abs)?;
    d.set_item("clamped", report.clamped)?;
    d.set_item("infinite", report.infinite)?;
    d.set_item("snapped", report.snapped)?;
    d.set_item("tolerance", tolerance)?;
    Ok(d)
}

/// `(rewards, dones, obs, state, avail)`, see [`reference_rollout`].
type Rollout = (Vec<f32>, Vec<bool>, Vec<f32>, Vec<f32>, Vec<bool>);

/// Plays `actions` (`(steps, n_agents)`) on an env built straight from the config, with the
/// trait called directly (no `Slot`, no Python face): the tests' independent source of the
/// Rust env's numbers. Returns per-step `(reward, done)` and the obs, state and masks after
/// reset and after each step, flattened.
#[pyfunction]
fn reference_rollout(
    kind: &str,
    config: &str,
    seed: u64,
    actions: Vec<Vec<usize>>,
) -> PyResult<Rollout> {
    let cfg = core::parse_config(kind, config).map_err(|e| to_py(&e, None))?;
    let mut env = cfg.build(seed).map_err(|e| to_py(&e, None))?;
    env.reset(seed).map_err(|e| to_py(&e, None))?;
    let (mut rewards, mut dones) = (Vec::new(), Vec::new());
    let (mut obs, mut state, mut avail) = (Vec::new(), Vec::new(), Vec::new());
    let mut record = |env: &dyn iie_framework::env::ResettableMultiAgentEnv| {
        obs.extend_from_slice(env.obs());
        state.extend_from_slice(env.state());
        avail.extend_from_slice(env.avail_actions());
    };
    record(env.as_ref());
    for a in &actions {
        let r = env.step(a).map_err(|e| to_py(&e, None))?;
        rewards.push(r.reward);
        dones.push(r.done());
        record(env.as_ref());
        if r.done() {
            break;
        }
    }
    Ok((rewards, dones, obs, state, avail))
}

/// Steps per second of a pure Rust loop over one env (random available actions, resetting when
/// an episode ends), with the GIL released: the ceiling the Python loops are measured against.
#[pyfunction]
fn native_steps_per_second(
    py: Python<'_>,
    kind: &str,
    config: &str,
    steps: usize,
) -> PyResult<f64> {
    let cfg = core::parse_config(kind, config).map_err(|e| to_py(&e, None))?;
    let mut slot = core::Slot::new(cfg.as_ref(), 0).map_err(|e| to_py(&e, None))?;
    py.detach(|| {
        slot.reset(None)?;
        let mut actions = vec![0usize; slot.spec().n_agents];
        let start = std::time::Instant::now();
        for _ in 0..steps {
            slot.sample_actions(&mut actions);
            if slot.step(&actions)?.done() {
                slot.reset(None)?;
            }
        }
        Ok(steps as f64 / start.elapsed().as_secs_f64().max(1e-9))
    })
    .map_err(|e: Error| to_py(&e, None))
}

/// The env kinds `make` accepts.
#[pyfunction]
fn kinds() -> Vec<&'static str> {
    core::KINDS.to_vec()
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<env::Env>()?;
    m.add_class::<vec_env::VecEnv>()?;
    m.add_function(wrap_pyfunction!(kinds, m)?)?;
    m.add_function(wrap_pyfunction!(reference_rollout, m)?)?;
    m.add_function(wrap_pyfunction!(native_steps_per_second, m)?)?;
    Ok(())
}
