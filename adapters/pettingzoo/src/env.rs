//! The runtime env: a [`ResettableMultiAgentEnv`] whose dynamics run in the worker.

use std::time::Duration;

use serde::Deserialize;

use iie_framework::encoder::{LayoutEncoder, ResetTarget, StateResetEncoder};
use iie_framework::env::{Capabilities, ResettableMultiAgentEnv, StepResult};
use iie_framework::env_core::EnvCore;
use iie_framework::error::{Error, Result};
use iie_framework::reset_support::{Fidelity, ResetSupport};
use iie_framework::spec::{EnvSpec, FeatureKind, StateLayout};

use crate::config::PettingZooConfig;
use crate::error::PettingZooError;
use crate::protocol::{self, tag, ObsLayout};
use crate::worker::Worker;

/// The spec as the worker reports it.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WorkerSpec {
    name: String,
    agents: Vec<String>,
    n_agents: usize,
    obs_dim: usize,
    n_actions: usize,
    state_dim: usize,
    episode_limit: usize,
    layout: Vec<WorkerGroup>,
    reset_to: Option<WorkerResetTo>,
    return_bounds: Option<(f32, f32)>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WorkerGroup {
    name: String,
    len: usize,
    kind: FeatureKind,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WorkerResetTo {
    kind: String,
    tolerance: f32,
    deterministic: bool,
}

/// What `parallel_api_test` said, for the raw env and for the worker's bridge around it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct ApiTestReport {
    pub env: ApiTestRun,
    pub bridge: ApiTestRun,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct ApiTestRun {
    /// What the test printed ("Passed Parallel API test").
    pub output: String,
    /// Warnings raised from PettingZoo's code while it ran.
    pub warnings: Vec<String>,
}

/// The plain-Python baseline: the same env stepped in a Python loop inside the worker.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct PlainLoop {
    pub steps: u64,
    pub seconds: f64,
    /// The worker's CPU time (user + system) over the loop.
    pub cpu_seconds: f64,
    pub episodes: u64,
}

/// A PettingZoo parallel env running in a worker process.
#[derive(Debug)]
pub struct PettingZooEnv {
    worker: Worker,
    core: EnvCore,
    agents: Vec<String>,
    frame: ObsLayout,
    caps: Capabilities,
    /// Set when the worker can reset to a state.
    fidelity: Option<Fidelity>,
    encoder: LayoutEncoder,
    alive: Vec<bool>,
    seed: u64,
}

impl PettingZooEnv {
    /// Starts the worker, imports the env's module and builds the env.
    pub fn new(config: &PettingZooConfig) -> Result<Self, PettingZooError> {
        config.validate()?;
        if config.spin_us > 0 {
            // Two pollers on one CPU take turns stalling each other (see `spin_us`).
            if let Some(cpus @ 0..=1) = crate::colocate::usable_cpus() {
                return Err(PettingZooError::Config {
                    field: "spin_us",
                    reason: format!(
                        "{} needs two CPUs, one for each polling side; this process may run on {cpus}",
                        config.spin_us
                    ),
                });
            }
        }
        let python = config.resolve_python()?;
        let script = config.resolve_worker()?;
        let mut worker =
            Worker::spawn(&python, &script, Duration::from_secs_f64(config.timeout_s))?;
        if config.colocate {
            worker.colocate();
        }
        worker.spin(Duration::from_micros(config.spin_us.into()));
        let init = serde_json::json!({
            "spin_us": config.spin_us,
            "env": config.env,
            "kwargs": config.kwargs,
            "sys_path": config.resolve_sys_path(),
            "episode_limit": config.episode_limit,
        });
        protocol::begin(&mut worker.tx, tag::INIT);
        worker.tx.extend_from_slice(init.to_string().as_bytes());
        let reply = match worker.call("init") {
            Ok((tag::JSON, body)) => serde_json::from_slice::<WorkerSpec>(body)
                .map_err(|e| format!("the spec is not the expected JSON ({e})")),
            Ok((other, _)) => Err(format!("reply tag {other} to init")),
            // A failed import or constructor leaves nothing to drive: stop the worker.
            Err(e) if !e.is_fatal() => return Err(worker.fail(e)),
            Err(e) => return Err(e),
        };
        let ws = reply
            .map_err(|reason| worker.fail(PettingZooError::Protocol { op: "init", reason }))?;
        Self::from_spec(worker, ws, config)
    }

    fn from_spec(
        mut worker: Worker,
        ws: WorkerSpec,
        config: &PettingZooConfig,
    ) -> Result<Self, PettingZooError> {
        if let Err(reason) = check_spec(&ws) {
            return Err(worker.fail(PettingZooError::Protocol { op: "init", reason }));
        }
        let mut layout = StateLayout::new();
        for g in &ws.layout {
            layout.push(g.name.clone(), g.len, g.kind);
        }
        let n = ws.n_agents;
        let limit = ws.episode_limit;
        let spec = EnvSpec {
            name: format!("pettingzoo/{}", ws.name),
            n_agents: n,
            obs_dim: ws.obs_dim,
            state_dim: ws.state_dim,
            n_actions: ws.n_actions,
            episode_limit: limit,
            // Finished agents are padded: the framework's no-op is action 0, never sent.
            noop_action: Some(0),
            return_bounds: config
                .return_bounds
                .or(ws.return_bounds)
                .unwrap_or((-((limit * n) as f32), (limit * n) as f32)),
            state_layout: layout.clone(),
        };
        if let Err(reason) = spec.validate().and_then(|()| {
            if ws.agents.len() == n {
                Ok(())
            } else {
                Err(format!("{} agent names for {n} agents", ws.agents.len()))
            }
        }) {
            return Err(worker.fail(PettingZooError::Protocol {
                op: "init",
                reason: format!("inconsistent spec: {reason}"),
            }));
        }
        // check_spec has refused any other kind.
        let fidelity = ws.reset_to.as_ref().map(|r| match r.kind.as_str() {
            "exact" => Fidelity::Exact {
                tolerance: r.tolerance,
            },
            _ => Fidelity::Approximate {
                tolerance: r.tolerance,
            },
        });
        let caps = Capabilities {
            deterministic_transitions: ws.reset_to.as_ref().is_some_and(|r| r.deterministic),
            render: false,
        };
        let frame = ObsLayout {
            n_agents: n,
            obs_dim: ws.obs_dim,
            state_dim: ws.state_dim,
            n_actions: ws.n_actions,
        };
        Ok(Self {
            worker,
            encoder: LayoutEncoder::new(layout),
            fidelity,
            alive: vec![false; n],
            agents: ws.agents,
            core: EnvCore::new(spec),
            frame,
            caps,
            seed: 0,
        })
    }

    /// PettingZoo's agent names, in the framework's agent order.
    pub fn agent_names(&self) -> &[String] {
        &self.agents
    }

    /// The worker's process id.
    pub fn worker_pid(&self) -> u32 {
        self.worker.pid()
    }

    /// The CPU the worker is pinned to (`colocate`), if the kernel allowed it.
    pub fn worker_cpu(&self) -> Option<usize> {
        self.worker.pinned_cpu()
    }

    /// Whether a fault stopped (and reaped) the worker.
    pub fn worker_stopped(&self) -> bool {
        self.worker.is_stopped()
    }

    /// The tail of the worker's stderr (the env's own prints and warnings go there).
    pub fn worker_stderr(&self) -> String {
        self.worker.stderr()
    }

    /// Runs PettingZoo's `parallel_api_test` inside the worker on fresh instances of the env.
    pub fn parallel_api_test(&mut self, cycles: u32) -> Result<ApiTestReport, PettingZooError> {
        protocol::begin(&mut self.worker.tx, tag::API_TEST);
        self.worker.tx.extend_from_slice(&cycles.to_le_bytes());
        self.json("parallel_api_test")
    }

    /// One protocol round trip that changes nothing: the worker resends the current views.
    pub fn ping(&mut self) -> Result<(), PettingZooError> {
        protocol::begin(&mut self.worker.tx, tag::PING);
        self.exchange("ping").map(|_| ())
    }

    /// CPU seconds (user + system) the worker process has used so far.
    pub fn worker_cpu_seconds(&mut self) -> Result<f64, PettingZooError> {
        #[derive(Deserialize)]
        struct Cpu {
            cpu: f64,
        }
        protocol::begin(&mut self.worker.tx, tag::CPU);
        self.json::<Cpu>("worker_cpu_seconds").map(|c| c.cpu)
    }

    /// Steps a fresh instance of the env `steps` times in a plain Python loop (the baseline).
    pub fn plain_python_loop(
        &mut self,
        steps: u32,
        seed: u64,
    ) -> Result<PlainLoop, PettingZooError> {
        protocol::begin(&mut self.worker.tx, tag::BENCH);
        self.worker.tx.extend_from_slice(&steps.to_le_bytes());
        self.worker.tx.extend_from_slice(&seed.to_le_bytes());
        self.json("plain_python_loop")
    }

    fn json<T: for<'de> Deserialize<'de>>(
        &mut self,
        op: &'static str,
    ) -> Result<T, PettingZooError> {
        let parsed = match self.worker.call(op)? {
            (tag::JSON, body) => serde_json::from_slice(body).map_err(|e| e.to_string()),
            (other, _) => Err(format!("reply tag {other}, expected J")),
        };
        parsed.map_err(|reason| self.worker.fail(PettingZooError::Protocol { op, reason }))
    }

    /// Sends the request in `worker.tx` and loads the `O` reply into the views.
    fn exchange(&mut self, op: &'static str) -> Result<protocol::ObsHeader, PettingZooError> {
        let decoded = match self.worker.call(op) {
            Ok((tag::OBS, body)) => self.frame.decode(
                body,
                &mut self.core.obs,
                &mut self.core.state,
                &mut self.alive,
                &mut self.core.avail,
                op,
            ),
            Ok((other, _)) => Err(PettingZooError::Protocol {
                op,
                reason: format!("reply tag {other}, expected an observation frame"),
            }),
            Err(e) => {
                // A Python exception leaves the episode in an unknown state.
                self.core.abandon();
                return Err(e);
            }
        };
        decoded.map_err(|e| {
            self.core.abandon();
            self.worker.fail(e)
        })
    }

    fn all_finished(&self) -> bool {
        !self.alive.iter().any(|&a| a)
    }
}

impl ResettableMultiAgentEnv for PettingZooEnv {
    fn core(&self) -> &EnvCore {
        &self.core
    }

    fn reset(&mut self, seed: u64) -> Result<()> {
        protocol::begin(&mut self.worker.tx, tag::RESET);
        self.worker.tx.extend_from_slice(&seed.to_le_bytes());
        self.exchange("reset")?;
        self.seed = seed;
        let over = self.all_finished();
        self.core.start(0, over);
        Ok(())
    }

    fn step(&mut self, actions: &[usize]) -> Result<StepResult> {
        self.core.begin_step(actions)?;
        protocol::begin(&mut self.worker.tx, tag::STEP);
        for &a in actions {
            // check_actions bounded a by n_actions, which came from a u32-sized space
            self.worker.tx.extend_from_slice(&(a as u32).to_le_bytes());
        }
        let h = self.exchange("step")?;
        // The worker reports why the last agents left; the limit is enforced here as well, for
        // envs that would run on.
        let mut result = self.core.end_step(h.terminated);
        if h.truncated || self.all_finished() {
            self.core.truncate(&mut result);
        }
        result.reward = h.reward;
        result.won = h.won;
        Ok(result)
    }

    fn agent_alive(&self, agent: usize) -> bool {
        self.alive.get(agent).copied().unwrap_or(false)
    }

    fn capabilities(&self) -> Capabilities {
        self.caps
    }

    fn reset_support(&mut self) -> Option<&mut dyn ResetSupport> {
        if self.fidelity.is_some() {
            Some(self)
        } else {
            None
        }
    }
}

/// Reachable through `reset_support()` only when the worker declared `reset_to`; called
/// directly on an env without it, `reset_to` is [`Error::ResetToUnsupported`].
impl ResetSupport for PettingZooEnv {
    fn fidelity(&self) -> Fidelity {
        // Without worker support nothing is promised.
        self.fidelity.unwrap_or(Fidelity::Approximate {
            tolerance: f32::INFINITY,
        })
    }

    fn encoder(&self) -> &dyn StateResetEncoder {
        &self.encoder
    }

    fn reset_to(&mut self, target: &ResetTarget) -> Result<()> {
        if self.fidelity.is_none() {
            return Err(Error::ResetToUnsupported {
                env: self.core.spec().name.clone(),
            });
        }
        self.core.check_target_timestep(target)?;
        // Re-projecting guards against hand-made targets that skipped the encoder.
        let checked = self.encoder.decode(&target.values)?;
        protocol::begin(&mut self.worker.tx, tag::RESET_TO);
        let timestep = u32::try_from(target.timestep).map_err(|_| Error::InvalidTarget {
            reason: format!("timestep {} does not fit in u32", target.timestep),
        })?;
        self.worker.tx.extend_from_slice(&timestep.to_le_bytes());
        self.worker.tx.extend_from_slice(&self.seed.to_le_bytes());
        for v in &checked.target.values {
            self.worker.tx.extend_from_slice(&v.to_le_bytes());
        }
        self.exchange("reset_to")?;
        let over = self.all_finished();
        self.core.start(target.timestep, over);
        Ok(())
    }
}

/// The sizes a worker reports bound every buffer the bridge allocates and every frame it
/// reads: refuse ones no frame could carry (a step's reply holds all observations, the
/// state and the masks) before allocating for them; return bounds that are not a range; a
/// `reset_to` kind or tolerance the bridge does not know.
fn check_spec(ws: &WorkerSpec) -> Result<(), String> {
    if let Some(r) = &ws.reset_to {
        if !matches!(r.kind.as_str(), "exact" | "approximate") {
            return Err(format!(
                "reset_to.kind `{}`: the worker may say \"exact\" or \"approximate\"",
                r.kind
            ));
        }
        if !(r.tolerance.is_finite() && r.tolerance >= 0.0) {
            return Err(format!(
                "reset_to.tolerance {} must be finite and >= 0",
                r.tolerance
            ));
        }
    }
    if let Some((low, high)) = ws.return_bounds {
        if !(low.is_finite() && high.is_finite() && low <= high) {
            return Err(format!(
                "return_bounds ({low}, {high}) must be finite with low <= high"
            ));
        }
    }
    let frame_floats = protocol::MAX_FRAME / 4;
    let per_step = ws
        .n_agents
        .checked_mul(ws.obs_dim.saturating_add(ws.n_actions))
        .and_then(|v| v.checked_add(ws.state_dim));
    match per_step {
        Some(v) if v <= frame_floats => {}
        _ => {
            return Err(format!(
                "{} agents x ({} obs + {} actions) + {} state values do not fit a {} MiB frame",
                ws.n_agents,
                ws.obs_dim,
                ws.n_actions,
                ws.state_dim,
                protocol::MAX_FRAME >> 20
            ))
        }
    }
    if ws.episode_limit > MAX_EPISODE_LIMIT {
        return Err(format!(
            "episode_limit {} is above {MAX_EPISODE_LIMIT}",
            ws.episode_limit
        ));
    }
    let covered = ws
        .layout
        .iter()
        .try_fold(0usize, |sum, g| sum.checked_add(g.len));
    if covered.is_none_or(|c| c > frame_floats) {
        return Err("the state layout's group lengths overflow".into());
    }
    Ok(())
}

/// The longest episode the bridge accepts (episodes are buffered whole).
const MAX_EPISODE_LIMIT: usize = 1 << 20;

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(n_agents: usize, obs_dim: usize, extra: &str) -> WorkerSpec {
        let text = format!(
            r#"{{"name": "t", "agents": ["a"], "n_agents": {n_agents}, "obs_dim": {obs_dim},
            "n_actions": 5, "state_dim": 2, "episode_limit": 25,
            "layout": [{{"name": "s", "len": 2, "kind": {{"type": "binary"}}}}],
            "reset_to": null, "return_bounds": {extra}}}"#
        );
        serde_json::from_str(&text).expect("a worker spec")
    }

    #[test]
    fn worker_specs_no_frame_can_carry_are_refused_before_allocating() {
        assert_eq!(check_spec(&spec(3, 18, "null")), Ok(()));
        let err = check_spec(&spec(4096, 4096, "null")).unwrap_err();
        assert!(
            err.contains("4096 agents") && err.contains("64 MiB"),
            "{err}"
        );
        let err = check_spec(&spec(usize::MAX / 2, 3, "null")).unwrap_err();
        assert!(err.contains("do not fit"), "{err}");
        let err = check_spec(&spec(3, 18, "[5.0, -5.0]")).unwrap_err();
        assert!(err.contains("return_bounds"), "{err}");
    }
}
