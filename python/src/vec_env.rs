//! `VecEnv`: N envs of one config stepped in one call on numpy arrays, in parallel with the GIL
//! released, resetting finished envs in the same call.
//!
//! Each env keeps its own seed schedule and RNG, so results do not depend on which thread ran
//! it: env `i` of a `VecEnv` plays exactly what `Env(kind, config, seeds[i])` plays.

use std::sync::Mutex;

use iie_framework::env::{check_actions, ResettableMultiAgentEnv, StepResult};
use iie_framework::error::Error;
use iie_framework::lane_pool::LanePool;
use numpy::ndarray::Array;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1};
use numpy::{PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::core::{parse_config, Slot};
use crate::{poisoned, report_dict, to_py};

/// One env and the actions of its next step.
struct Lane {
    slot: Slot,
    actions: Vec<usize>,
}

/// What one lane's step returns besides its views.
#[derive(Default)]
struct Outcome {
    result: StepResult,
    /// Return and length of the episode this step ended (or of the running one).
    episode_return: f64,
    episode_length: usize,
    error: Option<Error>,
}

/// One lane's rows of the arrays a step returns. Every per-lane pass (checking actions,
/// stepping, writing views, sampling) runs on the thread that owns the lane: serial passes
/// under the GIL (stacking views, then reading each env's masks and results) pulled every
/// env's memory across cores and kept two threads at ~1.2x one (3m).
struct LaneRows<'a> {
    obs: &'a mut [f32],
    state: &'a mut [f32],
    avail: &'a mut [i8],
    next_obs: &'a mut [f32],
    next_state: &'a mut [f32],
    next_avail: &'a mut [i8],
    outcome: &'a mut Outcome,
}

/// One lane's row of the actions array and what checking it found.
struct ActionRow<'a> {
    actions: &'a [i64],
    error: Option<BadActions>,
}

enum BadActions {
    Negative { agent: usize, action: i64 },
    Env(Error),
}

impl BadActions {
    fn into_py(self, env: usize) -> PyErr {
        match self {
            Self::Negative { agent, action } => PyValueError::new_err(format!(
                "env {env}: agent {agent}: action {action} is negative"
            )),
            Self::Env(e) => to_py(&e, Some(&format!("env {env}"))),
        }
    }
}

fn write_views(
    env: &dyn ResettableMultiAgentEnv,
    obs: &mut [f32],
    state: &mut [f32],
    avail: &mut [i8],
) {
    obs.copy_from_slice(env.obs());
    state.copy_from_slice(env.state());
    for (out, &a) in avail.iter_mut().zip(env.avail_actions()) {
        *out = i8::from(a);
    }
}

impl Lane {
    /// Takes this lane's actions from `row`, or says why they cannot be played.
    fn take_actions(&mut self, row: &mut ActionRow<'_>) {
        for (agent, (slot, &a)) in self.actions.iter_mut().zip(row.actions).enumerate() {
            match usize::try_from(a) {
                Ok(a) => *slot = a,
                Err(_) => {
                    row.error = Some(BadActions::Negative { agent, action: a });
                    return;
                }
            }
        }
        let env = &self.slot.env;
        let checked = if self.slot.started {
            check_actions(env.spec(), env.avail_actions(), &self.actions)
        } else {
            Err(Error::NotReset)
        };
        row.error = checked.err().map(BadActions::Env);
    }

    /// Steps, writes the next views, and starts the next episode if this one ended (writing
    /// its first views as the current ones).
    fn advance(&mut self, rows: &mut LaneRows<'_>) {
        let out = &mut *rows.outcome;
        out.error = None;
        match self.slot.step(&self.actions) {
            Ok(r) => {
                out.result = r;
                out.episode_return = self.slot.episode_return;
                out.episode_length = self.slot.episode_length;
                let env = self.slot.env.as_ref();
                write_views(env, rows.next_obs, rows.next_state, rows.next_avail);
                if r.done() {
                    if let Err(e) = self.slot.reset(None) {
                        out.error = Some(e);
                        return;
                    }
                    let env = self.slot.env.as_ref();
                    write_views(env, rows.obs, rows.state, rows.avail);
                } else {
                    rows.obs.copy_from_slice(rows.next_obs);
                    rows.state.copy_from_slice(rows.next_state);
                    rows.avail.copy_from_slice(rows.next_avail);
                }
            }
            Err(e) => out.error = Some(e),
        }
    }
}

struct Inner {
    lanes: Vec<Lane>,
    /// The calling thread and `num_threads - 1` helpers.
    pool: LanePool,
}

/// A `(n, rows, cols)` array that takes over `data` without copying it.
fn array3<T: numpy::Element>(
    py: Python<'_>,
    data: Vec<T>,
    n: usize,
    rows: usize,
    cols: usize,
) -> PyResult<Bound<'_, PyArray3<T>>> {
    let array = Array::from_shape_vec((n, rows, cols), data)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(array.into_pyarray(py))
}

/// `VecEnv(kind, config_json, seeds, num_threads=0)`: one env per seed, stepped on
/// `num_threads` threads (the caller and `num_threads - 1` helpers; 0: one per core).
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
    /// Runs `f` on every lane with its rows on the calling thread alone: for passes so cheap
    /// per lane (checking actions, sampling them) that a pool round trip costs more.
    fn run_inline<R>(inner: &mut Inner, rows: &mut [R], f: impl Fn(&mut Lane, &mut R)) {
        inner
            .lanes
            .iter_mut()
            .zip(rows.iter_mut())
            .for_each(|(l, r)| f(l, r));
    }

    /// Runs `f` on every lane with its rows, on the calling thread and the pool's helpers
    /// (see [`LanePool`] for why the caller works too).
    fn run<R: Send>(
        inner: &mut Inner,
        rows: &mut [R],
        f: impl Fn(&mut Lane, &mut R) + Sync + Send,
    ) {
        let mut pairs: Vec<(&mut Lane, &mut R)> =
            inner.lanes.iter_mut().zip(rows.iter_mut()).collect();
        inner.pool.for_each(&mut pairs, |(lane, row)| f(lane, row));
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
            });
        }
        let pool = LanePool::new(num_threads).map_err(|e| to_py(&e, None))?;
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
        let raw = raw.as_standard_layout();
        let raw = raw
            .as_slice()
            .ok_or_else(|| PyValueError::new_err("actions: expected a contiguous array"))?;
        let na = self.n_agents;
        // Every action is checked before any env moves, so a bad one changes nothing.
        let mut checks: Vec<ActionRow<'_>> = raw
            .chunks(na.max(1))
            .map(|actions| ActionRow {
                actions,
                error: None,
            })
            .collect();
        Self::run_inline(inner, &mut checks, Lane::take_actions);
        if let Some((i, e)) = checks
            .iter_mut()
            .enumerate()
            .find_map(|(i, c)| c.error.take().map(|e| (i, e)))
        {
            return Err(e.into_py(i));
        }
        drop(checks);
        let (od, sd, nx) = (self.obs_dim, self.state_dim, self.n_actions);
        let mut obs = vec![0f32; n * na * od];
        let mut state = vec![0f32; n * sd];
        let mut avail = vec![0i8; n * na * nx];
        let (mut next_obs, mut next_state, mut next_avail) =
            (obs.clone(), state.clone(), avail.clone());
        let mut outcomes: Vec<Outcome> = (0..n).map(|_| Outcome::default()).collect();
        let mut rows: Vec<LaneRows<'_>> = obs
            .chunks_mut(na * od)
            .zip(state.chunks_mut(sd))
            .zip(avail.chunks_mut(na * nx))
            .zip(next_obs.chunks_mut(na * od))
            .zip(next_state.chunks_mut(sd))
            .zip(next_avail.chunks_mut(na * nx))
            .zip(outcomes.iter_mut())
            .map(
                |((((((obs, state), avail), next_obs), next_state), next_avail), outcome)| {
                    LaneRows {
                        obs,
                        state,
                        avail,
                        next_obs,
                        next_state,
                        next_avail,
                        outcome,
                    }
                },
            )
            .collect();
        py.detach(|| Self::run(inner, &mut rows, Lane::advance));
        drop(rows);
        for (i, out) in outcomes.iter_mut().enumerate() {
            if let Some(e) = out.error.take() {
                return Err(to_py(&e, Some(&format!("env {i}"))));
            }
        }
        let info = PyDict::new(py);
        // A lane that did not end is still in the episode its step ended in.
        info.set_item("next_obs", array3(py, next_obs, n, na, od)?)?;
        info.set_item(
            "next_state",
            array3(py, next_state, n, 1, sd)?.reshape([n, sd])?,
        )?;
        info.set_item("next_avail_actions", array3(py, next_avail, n, na, nx)?)?;
        let (obs, state, avail) = (
            array3(py, obs, n, na, od)?,
            array3(py, state, n, 1, sd)?.reshape([n, sd])?,
            array3(py, avail, n, na, nx)?,
        );
        let col = |f: fn(&Outcome) -> bool| outcomes.iter().map(f).collect::<Vec<bool>>();
        info.set_item("won", PyArray1::from_vec(py, col(|o| o.result.won)))?;
        let ret: Vec<f64> = outcomes.iter().map(|o| o.episode_return).collect();
        info.set_item("episode_return", PyArray1::from_vec(py, ret))?;
        let len: Vec<i64> = outcomes.iter().map(|o| o.episode_length as i64).collect();
        info.set_item("episode_length", PyArray1::from_vec(py, len))?;
        let reward: Vec<f32> = outcomes.iter().map(|o| o.result.reward).collect();
        Ok((
            obs,
            state,
            avail,
            PyArray1::from_vec(py, reward),
            PyArray1::from_vec(py, col(|o| o.result.terminated)),
            PyArray1::from_vec(py, col(|o| o.result.truncated)),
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
        let inner = &mut *inner;
        let na = self.n_agents;
        let mut out = vec![0i64; inner.lanes.len() * na];
        let mut rows: Vec<&mut [i64]> = out.chunks_mut(na.max(1)).collect();
        Self::run_inline(inner, &mut rows, |lane, row| {
            lane.slot.sample_actions(&mut lane.actions);
            for (o, &a) in row.iter_mut().zip(&lane.actions) {
                *o = a as i64;
            }
        });
        drop(rows);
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
