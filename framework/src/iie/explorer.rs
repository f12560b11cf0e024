//! Initialize and explore (Algorithm 2, lines 2-13) on any env with `reset_to`: imagine a
//! prefix from s0, decode its last state through the env's encoder, `reset_to` it (with the
//! episode clock restarted, or continuing at the prefix's length), warm the policy's recurrent
//! state over the imagined steps, explore until the env ends the episode, and stitch. Falls
//! back to s0, counting why, when imagination or decoding fails, the projection moves the
//! state too far, or the imagined state is already terminal. A walk ([`Start::Walk`], the
//! GC-policy baseline) uses no `reset_to`: see [`crate::iie::walk`].

use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::encoder::ProjectionReport;
use crate::env::ResettableMultiAgentEnv;
use crate::episode::Episode;
use crate::error::{Error, Result};
use crate::iie::diagnostics::{rms_diff, IieDiagnostics};
use crate::iie::prompt::Prompt;
use crate::iie::rollout::PromptCursor;
use crate::iie::segments::truncate_episode;
use crate::runner::{play, Policy, RandomPolicy};

/// A policy whose recurrent state can be advanced over steps it did not choose (the imagined
/// prefix): the agent network runs on the imagined observations with the imagined actions as
/// its "last action" input, and the actions it would pick are discarded.
pub trait WarmStartPolicy: Policy {
    fn warm_step(&mut self, obs: &[f32], avail: &[bool], actions: &[usize]);
}

impl WarmStartPolicy for RandomPolicy {
    /// Stateless: nothing to warm.
    fn warm_step(&mut self, _obs: &[f32], _avail: &[bool], _actions: &[usize]) {}
}

/// Where an initialized episode starts: what a returning method proposes.
#[derive(Debug, Clone, PartialEq)]
// One start per episode: boxing the prefix would buy nothing but an allocation.
#[allow(clippy::large_enum_variant)]
pub enum Start {
    /// A prefix from s0 (imagined, or a recorded one): the env is reset to its last state, the
    /// policy's recurrent state is warmed over it, and it is stitched before the explored part.
    Prefix(Episode),
    /// A state alone, with no path to it (generative baselines: CVAE-GAN, CG-diffusion): the
    /// env is reset there with the clock at 0, the policy starts fresh, and the episode is
    /// the explored part only.
    State(Vec<f32>),
    /// A goal to walk to in the real env (GC-policy): from the env's s0, the returning
    /// method's goal-conditioned policy picks the agents' actions
    /// ([`Imagine::walk_actions`]) for at most `min(goal.timestep_to_go, max_steps)` steps,
    /// the exploring policy's recurrent state warmed over them, then the exploring policy
    /// takes over. No `reset_to`: the episode clock runs on, and the whole episode is real.
    Walk { goal: Prompt, max_steps: usize },
}

/// Produces an imagined prefix from the env's initial state. The returned episode starts at
/// `(obs0, s0, avail0)`; its transitions are imagined (it may be empty: nothing to imagine).
pub trait Imagine {
    fn imagine(
        &mut self,
        s0: &[f32],
        obs0: &[f32],
        avail0: &[bool],
        rng: &mut dyn RngCore,
    ) -> Result<Episode>;

    /// What to start at. The default is the imagined prefix; a method that proposes only a
    /// state overrides this (and may answer `imagine` with its own path, or an error).
    fn propose(
        &mut self,
        s0: &[f32],
        obs0: &[f32],
        avail0: &[bool],
        rng: &mut dyn RngCore,
    ) -> Result<Start> {
        self.imagine(s0, obs0, avail0, rng).map(Start::Prefix)
    }

    /// With [`Start::Walk`]: writes one action per agent, among those `avail` allows, for the
    /// real `state` on the way to the goal whose prompt `cursor` tracks (T and R move with
    /// the real steps and rewards). An error ends the walk and the episode starts at s0.
    fn walk_actions(
        &mut self,
        _cursor: &PromptCursor,
        _state: &[f32],
        _avail: &[bool],
        _rng: &mut dyn RngCore,
        _actions: &mut [usize],
    ) -> Result<()> {
        Err(Error::Config {
            field: "iie.returning".into(),
            reason: "this returning method proposed a walk but cannot walk".into(),
        })
    }

    /// After a walk of `steps` real steps: the state it reached (for diagnostics).
    fn walk_ended(&mut self, _state: &[f32], _steps: usize) {}
}

/// What the episode clock does at `reset_to`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExploreClock {
    /// The env restarts its step counter at the imagined state (SMAC's reset does): the real
    /// part gets the whole episode limit and the stitched episode may be longer than it
    /// (Algorithm 2 explores "until the environment is terminated").
    #[default]
    Restart,
    /// The env continues at the prefix's length: the stitched episode fits the limit and the
    /// real part gets only `E_max - T` steps.
    Continue,
}

/// Where an "imagined" start comes from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitializeSource {
    /// The GPT's imagined prefix (IIE).
    #[default]
    Imagined,
    /// The control that isolates the imagination: the retrieved demonstration itself, a real
    /// recorded segment, replaces the imagined prefix (same prompt, same retrieval, same
    /// decode and `reset_to` of its last state, same GRU warm-up), so any difference from
    /// `Imagined` is the model's.
    Restore,
    /// A generative model's proposed state, without a prefix ([`Start::State`]).
    Generated,
    /// A goal-conditioned policy walks there in the real env ([`Start::Walk`]).
    Walked,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InitializeConfig {
    /// Largest accepted per-feature RMS of the decode projection,
    /// `ProjectionReport::distance / sqrt(state_dim)`; beyond it the episode starts at s0.
    pub max_projection_rms: f32,
    pub clock: ExploreClock,
}

impl Default for InitializeConfig {
    fn default() -> Self {
        Self {
            max_projection_rms: 0.25,
            clock: ExploreClock::Restart,
        }
    }
}

/// Why an imagined initialisation fell back to s0.
#[derive(Debug, Clone, PartialEq)]
pub enum FallbackReason {
    /// The imagined prefix had no transitions (T = 0).
    Empty,
    ImagineFailed(String),
    /// The env has no encoder / `reset_to`.
    NoEncoder,
    DecodeFailed(String),
    TooFar {
        rms: f32,
    },
    ResetFailed(String),
    /// The imagined state is already terminal: nothing left to explore.
    Terminal,
}

impl FallbackReason {
    /// The kind in a word: `decode_failed` (a missing encoder too), `too_far`, `terminal` and
    /// `empty` are also the `iie_fallback_<kind>` metrics; `imagine_failed`, `reset_failed`.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Empty => "empty",
            Self::ImagineFailed(_) => "imagine_failed",
            Self::NoEncoder | Self::DecodeFailed(_) => "decode_failed",
            Self::TooFar { .. } => "too_far",
            Self::ResetFailed(_) => "reset_failed",
            Self::Terminal => "terminal",
        }
    }
}

/// One explored episode and how it began.
#[derive(Debug, Clone, PartialEq)]
pub struct IieEpisode {
    /// Stitched (imagined prefix, then explored) or plain from s0.
    pub episode: Episode,
    pub from_imagination: bool,
    pub fallback: Option<FallbackReason>,
    /// Leading real steps a [`Start::Walk`] took before the exploring policy did (0 otherwise).
    pub walked: usize,
}

/// Runs episodes with or without imagination and keeps the diagnostics.
#[derive(Debug, Clone, Default)]
pub struct IieExplorer {
    pub config: InitializeConfig,
    pub diagnostics: IieDiagnostics,
}

impl IieExplorer {
    pub fn new(config: InitializeConfig) -> Self {
        Self {
            config,
            diagnostics: IieDiagnostics::default(),
        }
    }

    /// Decodes the prefix's last state and resets the env there, at timestep 0 (`Restart`) or
    /// the prefix length (`Continue`). On error the env may be anywhere: reset it before
    /// playing.
    pub fn initialize(
        &mut self,
        env: &mut dyn ResettableMultiAgentEnv,
        prefix: &Episode,
    ) -> std::result::Result<ProjectionReport, FallbackReason> {
        let t = prefix.len();
        if t == 0 {
            return Err(FallbackReason::Empty);
        }
        self.reset_env_to(env, prefix.state_at(t), t)
    }

    /// Decodes `state` and resets the env there, its clock at 0 (`Restart`) or `t`
    /// (`Continue`; a state without a prefix has `t = 0`).
    fn reset_env_to(
        &mut self,
        env: &mut dyn ResettableMultiAgentEnv,
        state: &[f32],
        t: usize,
    ) -> std::result::Result<ProjectionReport, FallbackReason> {
        let state_dim = env.spec().state_dim;
        if state.len() != state_dim {
            return Err(FallbackReason::DecodeFailed(format!(
                "the proposed state has {} features, the env's state {state_dim}",
                state.len()
            )));
        }
        let env = env.reset_support().ok_or(FallbackReason::NoEncoder)?;
        let decoded = env
            .encoder()
            .decode(state)
            .map_err(|e| FallbackReason::DecodeFailed(e.to_string()))?;
        let dim = state_dim.max(1) as f32;
        let rms = decoded.report.distance / dim.sqrt();
        if !rms.is_finite() || rms > self.config.max_projection_rms {
            return Err(FallbackReason::TooFar { rms });
        }
        let mut target = decoded.target;
        target.timestep = match self.config.clock {
            ExploreClock::Restart => 0,
            ExploreClock::Continue => t,
        };
        env.reset_to(&target)
            .map_err(|e| FallbackReason::ResetFailed(e.to_string()))?;
        Ok(decoded.report)
    }

    fn count_fallback(&mut self, reason: &FallbackReason) {
        let d = &mut self.diagnostics;
        match reason {
            FallbackReason::Empty => d.fallback_empty += 1,
            FallbackReason::ImagineFailed(_) => d.fallback_imagine_failed += 1,
            FallbackReason::NoEncoder | FallbackReason::DecodeFailed(_) => {
                d.fallback_decode_failed += 1
            }
            FallbackReason::TooFar { .. } => d.fallback_too_far += 1,
            FallbackReason::ResetFailed(_) => d.fallback_reset_failed += 1,
            FallbackReason::Terminal => d.fallback_terminal += 1,
        }
    }

    /// Plays one training episode from `env.reset(seed)`. With an imaginer, tries to start at
    /// the imagined state (Algorithm 2's `z > alpha` branch); without one, or on fallback,
    /// plays from s0.
    pub fn run_episode(
        &mut self,
        env: &mut dyn ResettableMultiAgentEnv,
        policy: &mut dyn WarmStartPolicy,
        imaginer: Option<&mut dyn Imagine>,
        seed: u64,
        explore: bool,
        rng: &mut dyn RngCore,
    ) -> Result<IieEpisode> {
        env.reset(seed)?;
        self.diagnostics.episodes += 1;
        let n = env.spec().n_agents;
        let Some(imaginer) = imaginer else {
            policy.begin_episode(n);
            let episode = play(env, policy, explore)?;
            return Ok(IieEpisode {
                episode,
                from_imagination: false,
                fallback: None,
                walked: 0,
            });
        };
        self.diagnostics.imagination_requested += 1;
        let reason = match self.imagine_and_explore(env, policy, imaginer, explore, rng)? {
            Ok((episode, walked)) => {
                return Ok(IieEpisode {
                    episode,
                    from_imagination: true,
                    fallback: None,
                    walked,
                })
            }
            Err(reason) => reason,
        };
        self.count_fallback(&reason);
        env.reset(seed)?;
        policy.begin_episode(n);
        let episode = play(env, policy, explore)?;
        Ok(IieEpisode {
            episode,
            from_imagination: false,
            fallback: Some(reason),
            walked: 0,
        })
    }

    /// Outer `Err`: the env failed while playing (propagate). Inner `Err`: fall back to s0.
    /// `Ok`: the episode and how many leading steps a walk took.
    fn imagine_and_explore(
        &mut self,
        env: &mut dyn ResettableMultiAgentEnv,
        policy: &mut dyn WarmStartPolicy,
        imaginer: &mut dyn Imagine,
        explore: bool,
        rng: &mut dyn RngCore,
    ) -> Result<std::result::Result<(Episode, usize), FallbackReason>> {
        let prefix = match imaginer.propose(env.state(), env.obs(), env.avail_actions(), rng) {
            Ok(Start::Prefix(p)) => p,
            Ok(Start::State(state)) => {
                let played = self.explore_from_state(env, policy, &state, explore)?;
                return Ok(played.map(|e| (e, 0)));
            }
            Ok(Start::Walk { goal, max_steps }) => {
                let walk = crate::iie::walk::Walk {
                    goal,
                    max_steps,
                    explore,
                };
                return self.walk_and_explore(env, policy, imaginer, walk, rng);
            }
            Err(e) => return Ok(Err(FallbackReason::ImagineFailed(e.to_string()))),
        };
        // reset_to needs a timestep below the episode limit; a prefix is at most E_max - 1
        // long either way (a longer one could not come from a real episode).
        let limit = env.spec().episode_limit.saturating_sub(1);
        let prefix = if prefix.len() > limit {
            truncate_episode(&prefix, limit)
        } else {
            prefix
        };
        // A non-finite prediction would otherwise reach replay (clamping keeps NaN) and
        // surface only later as a non-finite loss.
        if let Some(what) = prefix.first_non_finite() {
            let what = format!("the imagined prefix's {what}");
            return Ok(Err(FallbackReason::ImagineFailed(what)));
        }
        let report = match self.initialize(env, &prefix) {
            Ok(r) => r,
            Err(reason) => return Ok(Err(reason)),
        };
        let t = prefix.len();
        let d = &mut self.diagnostics;
        d.projection_distance_sum += f64::from(report.distance);
        d.projection_count += 1;
        d.state_error_sum += rms_diff(prefix.state_at(t), env.state());
        d.obs_error_sum += rms_diff(prefix.obs_at(t), env.obs());
        d.error_count += 1;

        let s = prefix.shape;
        let mut actions = vec![0usize; s.n_agents];
        let mut avail = vec![false; s.n_agents * s.n_actions];
        policy.begin_episode(s.n_agents);
        for step in 0..t {
            for (a, &u) in actions.iter_mut().zip(prefix.actions_at(step)) {
                *a = u as usize;
            }
            let w = s.n_agents * s.n_actions;
            for (m, &v) in avail
                .iter_mut()
                .zip(&prefix.avail[step * w..(step + 1) * w])
            {
                *m = v > 0.5;
            }
            policy.warm_step(prefix.obs_at(step), &avail, &actions);
        }
        let rest = match play(env, policy, explore) {
            Ok(rest) => rest,
            Err(Error::EpisodeFinished) => return Ok(Err(FallbackReason::Terminal)),
            Err(e) => return Err(e),
        };
        self.diagnostics.started_from_imagination += 1;
        self.diagnostics.imagined_steps_sum += t as u64;
        Ok(Ok((Episode::stitch(prefix, &rest), 0)))
    }

    /// [`Start::State`]: reset to the proposed state and explore from it; the episode is
    /// the explored part alone.
    fn explore_from_state(
        &mut self,
        env: &mut dyn ResettableMultiAgentEnv,
        policy: &mut dyn WarmStartPolicy,
        state: &[f32],
        explore: bool,
    ) -> Result<std::result::Result<Episode, FallbackReason>> {
        if let Some(i) = state.iter().position(|v| !v.is_finite()) {
            let what = format!("the proposed state's feature {i} is {}", state[i]);
            return Ok(Err(FallbackReason::ImagineFailed(what)));
        }
        let report = match self.reset_env_to(env, state, 0) {
            Ok(r) => r,
            Err(reason) => return Ok(Err(reason)),
        };
        // The projection distance is this start's state error; there are no predicted
        // observations to compare, so the prefix error means leave it out.
        let d = &mut self.diagnostics;
        d.projection_distance_sum += f64::from(report.distance);
        d.projection_count += 1;
        policy.begin_episode(env.spec().n_agents);
        let rest = match play(env, policy, explore) {
            Ok(rest) => rest,
            Err(Error::EpisodeFinished) => return Ok(Err(FallbackReason::Terminal)),
            Err(e) => return Err(e),
        };
        self.diagnostics.started_from_imagination += 1;
        Ok(Ok(rest))
    }
}

#[cfg(test)]
#[path = "explorer_tests.rs"]
mod tests;
