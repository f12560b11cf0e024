//! `VecEnv`: N envs of one config stepped in one call on numpy arrays, in parallel with the GIL
//! released, resetting finished envs in the same call.
//!
//! Each env keeps its own seed schedule and RNG, so results do not depend on which thread ran
//! it: env `i` of a `VecEnv` plays exactly what `Env(kind, config, seeds[i])` plays.

use std::sync::Mutex;

use iie_framework::env::{check_actions, StepResult};
use iie_framework::error::Error;
use numpy::ndarray::Array;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1};
use numpy::{PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rayon::prelude::*;

use crate::core::{parse_config, Slot};
use crate::{poisoned, report_dict, to_py};

/// One env and what its last step left behind.
struct Lane {
    slot: Slot,
    actions: Vec<usize>,
    result: StepResult,
    /// The views an ending step left, before the auto-reset replaced them.
    next_obs: Vec<f32>,
    next_state: Vec<f32>,
    next_avail: Vec<bool>,
    /// Return and length of the episode this step ended (or of the running one).
    episode_return: f64,
    episode_length: usize,
    error: Option<Error>,
}

impl Lane {
    fn next_obs(&self) -> &[f32] {
        if self.result.done() {
            &self.next_obs
        } else {
            self.slot.env.obs()
        }
    }

    fn next_state(&self) -> &[f32] {
        if self.result.done() {
            &self.next_state
        } else {
            self.slot.env.state()
        }
    }

    fn next_avail(&self) -> &[bool] {
        if self.result.done() {
            &self.next_avail
        } else {
            self.slot.env.avail_actions()
        }
    }

    /// Steps, keeps the next views, and starts the next episode if this one ended.
    fn advance(&mut self) {
        self.error = None;
        match self.slot.step(&self.actions) {
            Ok(r) => {
                self.result = r;
                self.episode_return = self.slot.episode_return;
                self.episode_length = self.slot.episode_length;
                if r.done() {
                    // Only an ending step needs its views kept: the reset replaces them.
                    let env = &self.slot.env;
                    self.next_obs.clear();
                    self.next_obs.extend_from_slice(env.obs());
                    self.next_state.clear();
                    self.next_state.extend_from_slice(env.state());
                    self.next_avail.clear();
                    self.next_avail.extend_from_slice(env.avail_actions());
                    if let Err(e) = self.slot.reset(None) {
                        self.error = Some(e);
                    }
                }
            }
            Err(e) => self.error = Some(e),
        }
    }
}

struct Inner {
    lanes: Vec<Lane>,
    pool: Option<rayon::ThreadPool>,
}

/// `VecEnv(kind, config_json, seeds, num_threads=0)`: one env per seed; `num_threads=0` uses
/// rayon's global pool (every core).
#[pyclass(module = "iie_envs._native", subclass)]
pub struct VecEnv {
    inner: Mutex<Inner>,
    spec_json: String,
    n_agents: usize,
    obs_dim: usize,
    state_dim: usize,
    n_actions: usize,
}

impl std::fmt::Debug for VecEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VecEnv").finish_non_exhaustive()
    }
}

type Views<'py> = (
    Bound<'py, PyArray3<f32>>,
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray3<i8>>,
);

impl VecEnv {
    fn run(inner: &mut Inner, f: impl Fn(&mut Lane) + Sync + Send) {
        let threads = inner
            .pool
            .as_ref()
            .map_or_else(rayon::current_num_threads, |p| p.current_num_threads());
        if threads <= 1 || inner.lanes.len() == 1 {
            // Waking a pool thread costs more than it brings with nothing to share.
            inner.lanes.iter_mut().for_each(f);
            return;
        }
        match &inner.pool {
            // Small jobs: on a busy machine a descheduled thread then holds back little work.
            Some(pool) => pool.install(|| inner.lanes.par_iter_mut().with_max_len(4).for_each(&f)),
            None => inner.lanes.par_iter_mut().with_max_len(4).for_each(&f),
        }
    }

    fn first_error(inner: &mut Inner) -> PyResult<()> {
        for (i, lane) in inner.lanes.iter_mut().enumerate() {
            if let Some(e) = lane.error.take() {
                return Err(to_py(&e, Some(&format!("env {i}"))));
            }
        }
        Ok(())
    }

    /// Stacks one view of every lane into a `(n_envs, rows, cols)` array.
    fn stack<'py, T: numpy::Element + Copy, S: Copy>(
        &self,
        py: Python<'py>,
        lanes: &[Lane],
        rows: usize,
        cols: usize,
        view: impl Fn(&Lane) -> &[S],
        map: impl Fn(S) -> T,
    ) -> PyResult<Bound<'py, numpy::PyArray<T, numpy::Ix3>>> {
        let mut out = Vec::with_capacity(lanes.len() * rows * cols);
        for lane in lanes {
            out.extend(view(lane).iter().map(|&v| map(v)));
        }
        let array = Array::from_shape_vec((lanes.len(), rows, cols), out)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(array.into_pyarray(py))
    }

    fn views<'py>(&self, py: Python<'py>, lanes: &[Lane]) -> PyResult<Views<'py>> {
        let (na, od, sd, nx) = (self.n_agents, self.obs_dim, self.state_dim, self.n_actions);
        let obs = self.stack(py, lanes, na, od, |l| l.slot.env.obs(), |v| v)?;
        let state = self.stack(py, lanes, 1, sd, |l| l.slot.env.state(), |v| v)?;
        let avail = self.stack(py, lanes, na, nx, |l| l.slot.env.avail_actions(), i8::from)?;
        Ok((obs, state.reshape([lanes.len(), sd])?, avail))
    }
}

#[pymethods]
impl VecEnv {
    #[new]
    #[pyo3(signature = (kind, config, seeds, num_threads=0))]
    fn new(kind: &str, config: &str, seeds: Vec<u64>, num_threads: usize) -> PyResult<Self> {
        if seeds.is_empty() {
            return Err(PyValueError::new_err(
                "VecEnv needs at least one seed (one per env)",
            ));
        }
        let cfg = parse_config(kind, config).map_err(|e| to_py(&e, None))?;
        let mut lanes = Vec::with_capacity(seeds.len());
        for &seed in &seeds {
            let slot =
                Slot::new(cfg.as_ref(), seed).map_err(|e| PyValueError::new_err(e.to_string()))?;
            let n = slot.spec().n_agents;
            lanes.push(Lane {
                slot,
                actions: vec![0; n],
                result: StepResult::default(),
                next_obs: Vec::new(),
                next_state: Vec::new(),
                next_avail: Vec::new(),
                episode_return: 0.0,
                episode_length: 0,
                error: None,
            });
        }
        let pool = match num_threads {
            0 => None,
            n => Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build()
                    .map_err(|e| PyValueError::new_err(e.to_string()))?,
            ),
        };
        let spec = lanes
            .first()
            .map(|l| l.slot.spec().clone())
            .ok_or_else(|| PyValueError::new_err("VecEnv needs at least one env"))?;
        // The stacked arrays need one shape: an env whose build seed changed its sizes cannot
        // share a VecEnv.
        if let Some(i) = lanes.iter().position(|l| *l.slot.spec() != spec) {
            return Err(PyValueError::new_err(format!(
                "env {i} (seed {}) has a different spec from env 0; use one VecEnv per shape",
                seeds[i]
            )));
        }
        Ok(Self {
            spec_json: serde_json::to_string(&spec)
                .map_err(|e| PyValueError::new_err(e.to_string()))?,
            n_agents: spec.n_agents,
            obs_dim: spec.obs_dim,
            state_dim: spec.state_dim,
            n_actions: spec.n_actions,
            inner: Mutex::new(Inner { lanes, pool }),
        })
    }

    fn spec_json(&self) -> &str {
        &self.spec_json
    }

    fn __len__(&self) -> PyResult<usize> {
        Ok(self.inner.lock().map_err(poisoned)?.lanes.len())
    }

    /// Resets every env (with `seeds`, restarts their seed schedules); returns
    /// `(obs, state, avail_actions)`.
    #[pyo3(signature = (seeds=None))]
    fn reset<'py>(&self, py: Python<'py>, seeds: Option<Vec<u64>>) -> PyResult<Views<'py>> {
        let mut inner = self.inner.lock().map_err(poisoned)?;
        if let Some(s) = &seeds {
            if s.len() != inner.lanes.len() {
                return Err(PyValueError::new_err(format!(
                    "expected {} seeds (one per env), got {}",
                    inner.lanes.len(),
                    s.len()
                )));
            }
        }
        let seeds = seeds.map(|s| s.into_iter().map(Some).collect::<Vec<_>>());
        for (i, lane) in inner.lanes.iter_mut().enumerate() {
            let seed = seeds.as_ref().and_then(|s| s[i]);
            if let Err(e) = lane.slot.reset(seed) {
                return Err(to_py(&e, Some(&format!("env {i}"))));
            }
        }
        self.views(py, &inner.lanes)
    }

    /// Steps every env with `actions` (`(n_envs, n_agents)` int64). Returns
    /// `(obs, state, avail_actions, reward, terminated, truncated, info)`; finished envs are
    /// already reset, and `info` holds the views before that reset (`next_obs`, `next_state`,
    /// `next_avail_actions`), `won`, `episode_return` and `episode_length`. Every action is
    /// checked before any env moves, so a bad one changes nothing.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, i64>,
    ) -> PyResult<(
        Bound<'py, PyArray3<f32>>,
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray3<i8>>,
        Bound<'py, PyArray1<f32>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyDict>,
    )> {
        let mut guard = self.inner.lock().map_err(poisoned)?;
        let inner = &mut *guard;
        let n = inner.lanes.len();
        if actions.shape() != [n, self.n_agents] {
            return Err(PyValueError::new_err(format!(
                "actions must have shape ({n}, {}) (n_envs, n_agents), got {:?}",
                self.n_agents,
                actions.shape()
            )));
        }
        let raw = actions.as_array();
        for (i, lane) in inner.lanes.iter_mut().enumerate() {
            for (agent, slot) in lane.actions.iter_mut().enumerate() {
                let a = raw[[i, agent]];
                *slot = usize::try_from(a).map_err(|_| {
                    PyValueError::new_err(format!("env {i}: agent {agent}: action {a} is negative"))
                })?;
            }
            let env = &lane.slot.env;
            if !lane.slot.started {
                return Err(to_py(&Error::NotReset, Some(&format!("env {i}"))));
            }
            check_actions(env.spec(), env.avail_actions(), &lane.actions)
                .map_err(|e| to_py(&e, Some(&format!("env {i}"))))?;
        }
        py.detach(|| Self::run(inner, Lane::advance));
        Self::first_error(inner)?;
        let (obs, state, avail) = self.views(py, &inner.lanes)?;
        let lanes = &inner.lanes;
        let (na, od, sd, nx) = (self.n_agents, self.obs_dim, self.state_dim, self.n_actions);
        let info = PyDict::new(py);
        // A lane that did not end is still in the episode its step ended in.
        let next_obs = self.stack(py, lanes, na, od, Lane::next_obs, |v| v)?;
        info.set_item("next_obs", next_obs)?;
        let next_state = self.stack(py, lanes, 1, sd, Lane::next_state, |v| v)?;
        info.set_item("next_state", next_state.reshape([n, sd])?)?;
        let next_avail = self.stack(py, lanes, na, nx, Lane::next_avail, i8::from)?;
        info.set_item("next_avail_actions", next_avail)?;
        let col = |f: fn(&Lane) -> bool| lanes.iter().map(f).collect::<Vec<bool>>();
        info.set_item("won", PyArray1::from_vec(py, col(|l| l.result.won)))?;
        let ret: Vec<f64> = lanes.iter().map(|l| l.episode_return).collect();
        info.set_item("episode_return", PyArray1::from_vec(py, ret))?;
        let len: Vec<i64> = lanes.iter().map(|l| l.episode_length as i64).collect();
        info.set_item("episode_length", PyArray1::from_vec(py, len))?;
        let reward: Vec<f32> = lanes.iter().map(|l| l.result.reward).collect();
        Ok((
            obs,
            state,
            avail,
            PyArray1::from_vec(py, reward),
            PyArray1::from_vec(py, col(|l| l.result.terminated)),
            PyArray1::from_vec(py, col(|l| l.result.truncated)),
            info,
        ))
    }

    /// Current `(obs, state, avail_actions)` without stepping.
    fn views_now<'py>(&self, py: Python<'py>) -> PyResult<Views<'py>> {
        let inner = self.inner.lock().map_err(poisoned)?;
        self.views(py, &inner.lanes)
    }

    /// Random available actions, `(n_envs, n_agents)` int64, each env from its own RNG.
    fn sample_actions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<i64>>> {
        let mut inner = self.inner.lock().map_err(poisoned)?;
        let mut out = Vec::with_capacity(inner.lanes.len() * self.n_agents);
        let mut row = vec![0usize; self.n_agents];
        for lane in inner.lanes.iter_mut() {
            lane.slot.sample_actions(&mut row);
            out.extend(row.iter().map(|&a| a as i64));
        }
        PyArray1::from_vec(py, out).reshape([inner.lanes.len(), self.n_agents])
    }

    /// Puts env `index` into `state` at `timestep` (see `Env.reset_to`).
    fn reset_to<'py>(
        &self,
        py: Python<'py>,
        index: usize,
        state: PyReadonlyArray1<'py, f32>,
        timestep: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        let state = state.as_slice()?.to_vec();
        let mut inner = self.inner.lock().map_err(poisoned)?;
        let n = inner.lanes.len();
        let lane = inner
            .lanes
            .get_mut(index)
            .ok_or_else(|| PyValueError::new_err(format!("env index {index} >= n_envs {n}")))?;
        let (report, tolerance) = lane
            .slot
            .reset_to(&state, timestep)
            .map_err(|e| to_py(&e, Some(&format!("env {index}"))))?;
        report_dict(py, &report, tolerance)
    }
}
