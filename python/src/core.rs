//! The Python-free core: building an env from a kind and a JSON config, seeding episodes, and
//! stepping with the checks the boundary needs (finite numbers, no panics).

use std::panic::{catch_unwind, AssertUnwindSafe};

use iie_framework::config::EnvConfig;
use iie_framework::encoder::ProjectionReport;
use iie_framework::env::{ResettableMultiAgentEnv, StepResult};
use iie_framework::error::{Error, Result};
use iie_framework::reference::PredatorPreyConfig;
use iie_framework::runner::sample_available;
use iie_framework::spec::EnvSpec;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The env kinds this package builds, as `make(kind, ...)` names them.
pub const KINDS: [&str; 4] = ["combat", "particles", "mujoco", "predator_prey"];

/// Parses `config` (a JSON object of the kwargs) as the kind's own config, so a misspelt key
/// gets that config's "unknown field" error.
pub fn parse_config(kind: &str, config: &str) -> Result<Box<dyn EnvConfig>> {
    fn parse<T: EnvConfig + serde::de::DeserializeOwned + 'static>(
        kind: &str,
        config: &str,
    ) -> Result<Box<dyn EnvConfig>> {
        serde_json::from_str::<T>(config)
            .map(|c| Box::new(c) as Box<dyn EnvConfig>)
            .map_err(|e| Error::Config {
                field: kind.into(),
                reason: e.to_string(),
            })
    }
    // Naming each config type also keeps every adapter crate linked into the extension.
    match kind {
        "combat" => parse::<iie_combat::CombatConfig>(kind, config),
        "particles" => parse::<iie_particles::config::ParticlesConfig>(kind, config),
        "mujoco" => parse::<iie_mujoco::config::MujocoConfig>(kind, config),
        "predator_prey" => parse::<PredatorPreyConfig>(kind, config),
        other => Err(Error::Config {
            field: "kind".into(),
            reason: format!(
                "unknown env kind `{other}`; valid kinds: {}",
                KINDS.join(", ")
            ),
        }),
    }
}

/// The seed of episode `k` of an env seeded `seed`: `seed` itself first (so `reset()` matches
/// the Rust env's `reset(seed)`), then a splitmix64 mix, so env `i`'s later episodes do not
/// replay env `i + 1`'s.
pub fn episode_seed(seed: u64, k: u64) -> u64 {
    if k == 0 {
        return seed;
    }
    let mut z = seed.wrapping_add(k.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The only function that touches the trait's reset-to-state API (`capabilities`, `encoder`,
/// `reset_to`), so porting to a new reset-to-state API changes this one place. Projects `state`
/// onto the layout, continues from `timestep`, and returns what the projection did and the
/// env's tolerance for `state()` afterwards.
pub fn reset_to_state(
    env: &mut dyn ResettableMultiAgentEnv,
    state: &[f32],
    timestep: usize,
) -> Result<(ProjectionReport, f32)> {
    let name = env.spec().name.clone();
    let support = env
        .reset_support()
        .ok_or(Error::ResetToUnsupported { env: name })?;
    let tolerance = support.fidelity().tolerance();
    let mut decoded = support.encoder().decode(state)?;
    decoded.target.timestep = timestep;
    support.reset_to(&decoded.target)?;
    Ok((decoded.report, tolerance))
}

fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| (*s).to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

/// Runs `f` on the env, turning a panic into an error so none crosses into Python (or out of
/// a rayon task).
fn guarded<T>(
    env: &mut Box<dyn ResettableMultiAgentEnv>,
    step: usize,
    f: impl FnOnce(&mut Box<dyn ResettableMultiAgentEnv>) -> Result<T>,
) -> Result<T> {
    match catch_unwind(AssertUnwindSafe(|| f(env))) {
        Ok(out) => out,
        Err(panic) => Err(Error::BadStep {
            env: env.spec().name.clone(),
            step,
            what: format!("internal panic: {}", panic_message(panic.as_ref())),
        }),
    }
}

/// One env with its seed schedule and its own RNG (never shared across threads).
pub struct Slot {
    pub env: Box<dyn ResettableMultiAgentEnv>,
    pub seed: u64,
    /// Episodes started with `reset` (not `reset_to`).
    pub episodes: u64,
    rng: ChaCha8Rng,
    /// Return and length of the running episode.
    pub episode_return: f64,
    pub episode_length: usize,
    /// Whether `reset` or `reset_to` has succeeded (the views are valid).
    pub started: bool,
}

impl std::fmt::Debug for Slot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Slot")
            .field("env", &self.env.spec().name)
            .field("seed", &self.seed)
            .field("episodes", &self.episodes)
            .finish()
    }
}

impl Slot {
    pub fn new(config: &dyn EnvConfig, seed: u64) -> Result<Self> {
        let env = catch_unwind(AssertUnwindSafe(|| config.build(seed))).unwrap_or_else(|p| {
            Err(Error::Config {
                field: "env".into(),
                reason: format!("building the env panicked: {}", panic_message(p.as_ref())),
            })
        })?;
        env.spec().validate().map_err(|reason| Error::Config {
            field: "spec".into(),
            reason,
        })?;
        Ok(Self {
            env,
            seed,
            episodes: 0,
            rng: ChaCha8Rng::seed_from_u64(episode_seed(seed, u64::MAX)),
            episode_return: 0.0,
            episode_length: 0,
            started: false,
        })
    }

    pub fn spec(&self) -> &EnvSpec {
        self.env.spec()
    }

    /// Starts the next episode of the schedule, or restarts the schedule at `seed`.
    pub fn reset(&mut self, seed: Option<u64>) -> Result<()> {
        if let Some(seed) = seed {
            self.seed = seed;
            self.episodes = 0;
            self.rng = ChaCha8Rng::seed_from_u64(episode_seed(seed, u64::MAX));
        }
        let s = episode_seed(self.seed, self.episodes);
        self.episodes += 1;
        self.started = false;
        guarded(&mut self.env, 0, |e| e.reset(s))?;
        self.started = true;
        self.episode_return = 0.0;
        self.episode_length = 0;
        self.check_views()
    }

    pub fn step(&mut self, actions: &[usize]) -> Result<StepResult> {
        let t = self.env.timestep();
        let result = guarded(&mut self.env, t, |e| e.step(actions))?;
        if !result.reward.is_finite() {
            return Err(Error::BadStep {
                env: self.spec().name.clone(),
                step: t,
                what: format!("non-finite reward {}", result.reward),
            });
        }
        self.episode_return += f64::from(result.reward);
        self.episode_length += 1;
        self.check_views()?;
        Ok(result)
    }

    pub fn reset_to(&mut self, state: &[f32], timestep: usize) -> Result<(ProjectionReport, f32)> {
        let out = guarded(&mut self.env, timestep, |e| {
            reset_to_state(e.as_mut(), state, timestep)
        })?;
        self.started = true;
        self.episode_return = 0.0;
        self.episode_length = 0;
        self.check_views()?;
        Ok(out)
    }

    /// One random available action per agent, from this slot's own RNG.
    pub fn sample_actions(&mut self, out: &mut [usize]) {
        let n = self.env.spec().n_actions;
        let avail = self.env.avail_actions();
        for (agent, slot) in out.iter_mut().enumerate() {
            *slot = avail
                .get(agent * n..(agent + 1) * n)
                .map_or(0, |mask| sample_available(mask, &mut self.rng));
        }
    }

    /// Views of the documented lengths, and finite: caught here, where they appear, rather than
    /// as NaN losses in a learner.
    fn check_views(&self) -> Result<()> {
        let spec = self.env.spec();
        let bad = |what: String| {
            Err(Error::BadStep {
                env: spec.name.clone(),
                step: self.env.timestep(),
                what,
            })
        };
        let (obs, state) = (self.env.obs(), self.env.state());
        if obs.len() != spec.n_agents * spec.obs_dim
            || state.len() != spec.state_dim
            || self.env.avail_actions().len() != spec.n_agents * spec.n_actions
        {
            return bad("a view has the wrong length".into());
        }
        if let Some(i) = obs.iter().position(|v| !v.is_finite()) {
            return bad(format!(
                "non-finite observation {} (agent {}, feature {})",
                obs[i],
                i / spec.obs_dim,
                i % spec.obs_dim
            ));
        }
        if let Some(i) = state.iter().position(|v| !v.is_finite()) {
            return bad(format!("non-finite state feature {i}: {}", state[i]));
        }
        Ok(())
    }
}

/// Converts Python-side actions (any integer type) to indices; negatives are refused here,
/// the env checks the rest.
pub fn to_actions(raw: &[i64], out: &mut Vec<usize>) -> std::result::Result<(), String> {
    out.clear();
    for (agent, &a) in raw.iter().enumerate() {
        out.push(usize::try_from(a).map_err(|_| format!("agent {agent}: action {a} is negative"))?);
    }
    Ok(())
}
