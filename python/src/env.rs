//! `Env`: one Rust env behind a small, fast method set; the Python faces build on it.

use std::sync::Mutex;

use iie_framework::env::StepResult;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::core::{parse_config, to_actions, Slot};
use crate::{extract_actions, poisoned, report_dict, to_py};

struct Inner {
    slot: Slot,
    actions: Vec<usize>,
    last: StepResult,
}

/// One environment: `Env(kind, config_json, seed)`. Episode `k` of `reset()` uses a seed
/// derived from `seed` and `k` (the first is `seed` itself); `reset(seed)` restarts that
/// schedule.
#[pyclass(module = "iie_envs._native", subclass)]
pub struct Env {
    // pyclasses must be Sync; the Rust envs are only Send.
    inner: Mutex<Inner>,
    spec_json: String,
}

impl std::fmt::Debug for Env {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Env").finish_non_exhaustive()
    }
}

impl Env {
    fn with<T>(&self, f: impl FnOnce(&mut Inner) -> PyResult<T>) -> PyResult<T> {
        let mut inner = self.inner.lock().map_err(poisoned)?;
        f(&mut inner)
    }
}

#[pymethods]
impl Env {
    #[new]
    fn new(kind: &str, config: &str, seed: u64) -> PyResult<Self> {
        let cfg = parse_config(kind, config).map_err(|e| to_py(&e, None))?;
        let slot =
            Slot::new(cfg.as_ref(), seed).map_err(|e| PyValueError::new_err(e.to_string()))?;
        let spec_json =
            serde_json::to_string(slot.spec()).map_err(|e| PyValueError::new_err(e.to_string()))?;
        let n = slot.spec().n_agents;
        Ok(Self {
            inner: Mutex::new(Inner {
                slot,
                actions: Vec::with_capacity(n),
                last: StepResult::default(),
            }),
            spec_json,
        })
    }

    /// The `EnvSpec` (sizes, limits, state layout) as JSON.
    fn spec_json(&self) -> &str {
        &self.spec_json
    }

    /// Starts the next episode (or, with `seed`, restarts the seed schedule there).
    #[pyo3(signature = (seed=None))]
    fn reset(&self, seed: Option<u64>) -> PyResult<()> {
        self.with(|i| {
            i.last = StepResult::default();
            i.slot.reset(seed).map_err(|e| to_py(&e, None))
        })
    }

    /// One action per agent; returns `(reward, terminated, truncated, won)`.
    fn step(&self, actions: &Bound<'_, PyAny>) -> PyResult<(f32, bool, bool, bool)> {
        let raw = extract_actions(actions)?;
        self.with(|i| {
            to_actions(&raw, &mut i.actions).map_err(PyValueError::new_err)?;
            let r = i.slot.step(&i.actions).map_err(|e| to_py(&e, None))?;
            i.last = r;
            Ok((r.reward, r.terminated, r.truncated, r.won))
        })
    }

    /// The last step's named metrics (dead counts, distances).
    fn metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        self.with(|i| {
            for (name, value) in i.last.metrics.iter() {
                d.set_item(name, value)?;
            }
            Ok(())
        })?;
        Ok(d)
    }

    /// Observations, `(n_agents, obs_dim)` float32 (a copy).
    fn obs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        self.with(|i| {
            let s = i.slot.spec();
            PyArray1::from_slice(py, i.slot.env.obs()).reshape([s.n_agents, s.obs_dim])
        })
    }

    /// Global state, `(state_dim,)` float32.
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        self.with(|i| Ok(PyArray1::from_slice(py, i.slot.env.state())))
    }

    /// Available-action mask, `(n_agents, n_actions)` int8.
    fn avail_actions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<i8>>> {
        self.with(|i| {
            let s = i.slot.spec();
            let mask: Vec<i8> = i
                .slot
                .env
                .avail_actions()
                .iter()
                .map(|&m| i8::from(m))
                .collect();
            PyArray1::from_vec(py, mask).reshape([s.n_agents, s.n_actions])
        })
    }

    /// One random available action per agent, `(n_agents,)` int64, from this env's own RNG.
    fn sample_actions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<i64>>> {
        self.with(|i| {
            let mut out = vec![0usize; i.slot.spec().n_agents];
            i.slot.sample_actions(&mut out);
            Ok(PyArray1::from_vec(
                py,
                out.into_iter().map(|a| a as i64).collect(),
            ))
        })
    }

    fn timestep(&self) -> PyResult<usize> {
        self.with(|i| Ok(i.slot.env.timestep()))
    }

    /// The seed schedule's base seed and how many episodes `reset` has started.
    fn seed(&self) -> PyResult<(u64, u64)> {
        self.with(|i| Ok((i.slot.seed, i.slot.episodes)))
    }

    /// The return and length of the running episode.
    fn episode_stats(&self) -> PyResult<(f64, usize)> {
        self.with(|i| Ok((i.slot.episode_return, i.slot.episode_length)))
    }

    /// An SVG (or HTML) rendering of the current state, or None if the env cannot render.
    fn render_svg(&self) -> PyResult<Option<String>> {
        self.with(|i| Ok(i.slot.env.render_svg()))
    }

    /// Puts the env into `state` (projected onto the layout first) at `timestep`; returns what
    /// the projection changed and the env's tolerance for `state()` afterwards.
    fn reset_to<'py>(
        &self,
        py: Python<'py>,
        state: PyReadonlyArray1<'py, f32>,
        timestep: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        let state = state.as_slice()?.to_vec();
        let (report, tolerance) = self.with(|i| {
            i.last = StepResult::default();
            i.slot
                .reset_to(&state, timestep)
                .map_err(|e| to_py(&e, None))
        })?;
        report_dict(py, &report, tolerance)
    }
}
