//! The runtime environment: one MuJoCo model and data, stepped with discrete joint actions.

use std::sync::Arc;

use iie_framework::encoder::{ResetTarget, StateResetEncoder};
use iie_framework::env::{Capabilities, ResettableMultiAgentEnv, StepResult};
use iie_framework::env_core::EnvCore;
use iie_framework::reset_support::{Fidelity, ResetSupport};
use iie_framework::spec::EnvSpec;
use iie_framework::Result;
use mujoco_rs::prelude::{MjData, MjModel};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::encoder::MujocoEncoder;
use crate::error::MujocoError;
use crate::scene::Scene;
use crate::state_map::STATE_SPEC;

pub struct MujocoEnv {
    scene: Scene,
    data: MjData<Arc<MjModel>>,
    core: EnvCore,
    encoder: MujocoEncoder,
    /// f64 scratch for mj_getState / mj_setState.
    physics: Vec<f64>,
    ctrl: Vec<f64>,
}

impl std::fmt::Debug for MujocoEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MujocoEnv")
            .field("spec", &self.core.spec().name)
            .field("t", &self.core.timestep())
            .finish_non_exhaustive()
    }
}

impl MujocoEnv {
    pub fn new(scene: Scene) -> std::result::Result<Self, MujocoError> {
        let d = &scene.description;
        let n_agents = scene.agents.len();
        let obs_dim = scene
            .agents
            .iter()
            .map(|a| a.observe.iter().map(|o| o.width()).sum::<usize>())
            .max()
            .unwrap_or(0);
        let n_actions = scene.n_actions();
        let layout = scene.state_map.layout.clone();
        let spec = EnvSpec {
            name: format!("mujoco/{}", d.name),
            n_agents,
            obs_dim,
            state_dim: layout.len(),
            n_actions,
            episode_limit: d.episode_limit,
            noop_action: None,
            return_bounds: (d.return_bounds[0], d.return_bounds[1]),
            state_layout: layout,
        };
        spec.validate()
            .map_err(|reason| MujocoError::scene(&scene.file, "agents", reason))?;
        let physics = vec![0.0; spec.state_dim];
        let mut core = EnvCore::new(spec);
        for (a, agent) in scene.agents.iter().enumerate() {
            core.avail[a * n_actions..a * n_actions + agent.actions.n_actions()].fill(true);
        }
        let data = MjData::try_new(scene.model.clone())
            .map_err(|e| MujocoError::Sim(format!("cannot allocate mjData: {e}")))?;
        Ok(Self {
            encoder: MujocoEncoder::new(scene.state_map.clone()),
            physics,
            ctrl: vec![0.0; scene.model.ffi().nu as usize],
            data,
            core,
            scene,
        })
    }

    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The MuJoCo data, for diagnostics and tests.
    pub fn data(&self) -> &MjData<Arc<MjModel>> {
        &self.data
    }

    /// Rounds the simulator onto the state vector (f32, projected) and refreshes positions.
    fn settle(&mut self) -> Result<()> {
        let state = &mut self.core.state;
        self.data.read_state_into(STATE_SPEC, &mut self.physics);
        for (s, p) in state.iter_mut().zip(&self.physics) {
            *s = *p as f32;
        }
        if let Some(i) = state.iter().position(|v| !v.is_finite()) {
            let group = self
                .core
                .spec()
                .state_layout
                .group_of(i)
                .map_or("?", |g| g.name.as_str());
            return Err(MujocoError::Sim(format!(
                "the simulation diverged: `{group}` is {}",
                self.core.state[i]
            ))
            .into());
        }
        self.scene.state_map.project(&mut self.core.state);
        self.write_state(false)
    }

    /// Writes `self.state` into the simulator and recomputes positions: with `mj_forward`
    /// (`full`), or only `mj_kinematics`, which is all observations and rewards read; the next
    /// `mj_step` recomputes everything else from the state either way.
    fn write_state(&mut self, full: bool) -> Result<()> {
        for (p, s) in self.physics.iter_mut().zip(&self.core.state) {
            *p = f64::from(*s);
        }
        self.data
            .set_state(&self.physics, STATE_SPEC)
            .map_err(|e| MujocoError::Sim(format!("mj_setState: {e}")))?;
        if full {
            self.data.forward();
        } else {
            self.data.kinematics();
        }
        self.refresh_obs();
        Ok(())
    }

    fn refresh_obs(&mut self) {
        let d = self.core.spec().obs_dim;
        self.core.obs.fill(0.0);
        for (a, agent) in self.scene.agents.iter().enumerate() {
            let anchor = agent.anchor.map_or([0.0; 3], |b| self.data.xpos()[b]);
            let out = &mut self.core.obs[a * d..(a + 1) * d];
            let mut k = 0;
            for item in &agent.observe {
                item.write(&self.data, anchor, &mut out[k..k + item.width()]);
                k += item.width();
            }
        }
    }

    fn time_at(&self, t: usize) -> f64 {
        t as f64 * self.scene.dt
    }
}

impl ResettableMultiAgentEnv for MujocoEnv {
    fn core(&self) -> &EnvCore {
        &self.core
    }

    fn reset(&mut self, seed: u64) -> Result<()> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        if self.scene.model.ffi().nkey > 0 {
            self.data
                .reset_keyframe(0)
                .map_err(|e| MujocoError::Sim(format!("keyframe 0: {e}")))?;
        } else {
            self.data.reset();
        }
        let noise = &self.scene.qpos_noise;
        for (q, &w) in self.data.qpos_mut().iter_mut().zip(noise) {
            if w > 0.0 {
                *q += rng.random_range(-w..=w);
            }
        }
        let w = self.scene.description.reset.qvel_noise;
        if w > 0.0 {
            for v in self.data.qvel_mut().iter_mut() {
                *v += rng.random_range(-w..=w);
            }
        }
        self.data.ctrl_mut().fill(0.0);
        self.data.set_time(0.0);
        self.core.start(0, false);
        self.settle()
    }

    fn step(&mut self, actions: &[usize]) -> Result<StepResult> {
        self.core.begin_step(actions)?;
        for (agent, &action) in self.scene.agents.iter().zip(actions) {
            agent.actions.apply(action, &mut self.ctrl);
        }
        self.data.ctrl_mut().copy_from_slice(&self.ctrl);
        let before = self.scene.reward.before(&self.data);
        for _ in 0..self.scene.description.frame_skip {
            self.data.step();
        }
        self.settle()?;
        let outcome = self.scene.reward.after(&self.data, before, self.scene.dt);
        let mut result = self.core.end_step(outcome.success);
        result.reward = outcome.reward as f32;
        result.won = outcome.success;
        if outcome.distance.is_finite() {
            result.metrics.set("goal_distance", outcome.distance);
        }
        if outcome.velocity.is_finite() {
            result.metrics.set("forward_velocity", outcome.velocity);
        }
        Ok(result)
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities {
            deterministic_transitions: true,
            render: true,
        }
    }

    fn reset_support(&mut self) -> Option<&mut dyn ResetSupport> {
        Some(self)
    }

    /// Both are reported when the scene's reward defines them (finite).
    fn metric_names(&self) -> &[&'static str] {
        &["goal_distance", "forward_velocity"]
    }

    fn render_svg(&self) -> Option<String> {
        self.core
            .started()
            .then(|| self.scene.renderer.svg(&self.data))
    }
}

impl ResetSupport for MujocoEnv {
    fn fidelity(&self) -> Fidelity {
        // The simulator is rounded onto the f32 state vector after every step and the
        // solver is not warm-started, so a restored state continues bit for bit.
        Fidelity::Exact { tolerance: 0.0 }
    }

    fn encoder(&self) -> &dyn StateResetEncoder {
        &self.encoder
    }

    fn reset_to(&mut self, target: &ResetTarget) -> Result<()> {
        self.core.check_target(target)?;
        // Re-decoding guards against hand-made targets that skipped the encoder.
        let checked = self.encoder.decode(&target.values)?;
        // mj_resetData clears everything the state vector does not hold (ctrl, applied
        // forces, warm-start) so nothing leaks from the previous episode.
        self.data.reset();
        self.core.state.copy_from_slice(&checked.target.values);
        self.data.set_time(self.time_at(target.timestep));
        self.write_state(true)?;
        let over = self.scene.reward.success(&self.data).0;
        self.core.start(target.timestep, over);
        Ok(())
    }
}
