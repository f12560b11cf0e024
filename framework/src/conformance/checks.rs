//! The checks themselves. Each returns `Err(message)` where the message says what was seen and
//! how to fix it; each checks only its own rule, so one defect fails one check. The checks of
//! reset support live in `reset_checks`.

use std::panic::{catch_unwind, AssertUnwindSafe};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::reset_checks::{
    decode_is_projection, decode_survives_garbage, reset_to_round_trip, reset_tolerance_is_valid,
};
use super::{Check, EnvFactory, Options};
use crate::env::{Metrics, ResettableMultiAgentEnv, StepResult};
use crate::error::Error;
use crate::runner::sample_available;

pub(super) type Env = Box<dyn ResettableMultiAgentEnv>;
pub(super) type CheckResult = Result<(), String>;

pub const CHECKS: &[Check] = &[
    Check {
        name: "spec_is_consistent",
        rule: "the spec is valid and matches the sizes of obs, state and masks",
        run: spec_is_consistent,
    },
    Check {
        name: "values_are_finite_and_in_layout",
        rule: "obs and state are finite and the state lies within its layout's bounds",
        run: values_are_finite_and_in_layout,
    },
    Check {
        name: "every_agent_has_an_action",
        rule: "every agent has an available action; finished agents only the no-op",
        run: every_agent_has_an_action,
    },
    Check {
        name: "illegal_action_is_error",
        rule: "an unavailable or out-of-range action is an error and changes nothing",
        run: illegal_action_is_error,
    },
    Check {
        name: "wrong_action_count_is_error",
        rule: "too few or too many actions is an error",
        run: wrong_action_count_is_error,
    },
    Check {
        name: "step_after_end_is_error",
        rule: "stepping a finished episode is an error",
        run: step_after_end_is_error,
    },
    Check {
        name: "step_before_reset_is_error",
        rule: "stepping an env that was never reset is an error",
        run: step_before_reset_is_error,
    },
    Check {
        name: "episodes_end_by_limit",
        rule: "episodes end by episode_limit, with truncated set when the limit ends them",
        run: episodes_end_by_limit,
    },
    Check {
        name: "same_seed_same_rollout",
        rule: "the same seed and actions give the same rollout",
        run: same_seed_same_rollout,
    },
    Check {
        name: "metrics_are_declared",
        rule: "every metric a step reports is one of metric_names(): at most 8, no repeats",
        run: metrics_are_declared,
    },
    Check {
        name: "state_summary_is_declared",
        rule: "state_summary sets only names from state_summary_names() (at most 8, no repeats), finite on real states, and never panics",
        run: state_summary_is_declared,
    },
    Check {
        name: "reset_tolerance_is_valid",
        rule: "a declared reset_to tolerance is finite and non-negative",
        run: reset_tolerance_is_valid,
    },
    Check {
        name: "reset_to_round_trip",
        rule:
            "reset_to(decode(state())) reproduces the state (and, if deterministic, the next steps)",
        run: reset_to_round_trip,
    },
    Check {
        name: "decode_survives_garbage",
        rule: "decode never panics and whatever it accepts, reset_to accepts",
        run: decode_survives_garbage,
    },
    Check {
        name: "decode_is_projection",
        rule: "decode(encode(decode(x))) equals decode(x)",
        run: decode_is_projection,
    },
];

pub(super) fn build(factory: &EnvFactory<'_>) -> Result<Env, String> {
    factory().map_err(|e| format!("the env factory failed: {e}"))
}

pub(super) fn reset(env: &mut Env, seed: u64) -> CheckResult {
    env.reset(seed)
        .map_err(|e| format!("reset({seed}) failed: {e}"))
}

/// Random legal actions for every agent.
pub(super) fn random_actions(env: &Env, rng: &mut ChaCha8Rng, out: &mut Vec<usize>) {
    let spec = env.spec();
    out.clear();
    out.extend((0..spec.n_agents).map(|a| sample_available(env.agent_avail(a), rng)));
}

/// At most this many steps are played in one episode before a check gives up on it ending.
pub(super) fn step_cap(env: &Env) -> usize {
    env.spec().episode_limit * 2 + 10
}

/// Plays random legal actions until the episode ends or `max_steps` pass; returns the last
/// step's result, if the episode ended.
pub(super) fn play(
    env: &mut Env,
    rng: &mut ChaCha8Rng,
    max_steps: usize,
) -> Result<Option<StepResult>, String> {
    let mut actions = Vec::new();
    for _ in 0..max_steps {
        random_actions(env, rng, &mut actions);
        let r = env
            .step(&actions)
            .map_err(|e| format!("step({actions:?}) with available actions failed: {e}"))?;
        if r.done() {
            return Ok(Some(r));
        }
    }
    Ok(None)
}

pub(super) fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

fn spec_is_consistent(factory: &EnvFactory<'_>, o: &Options) -> CheckResult {
    let mut env = build(factory)?;
    env.spec()
        .validate()
        .map_err(|e| format!("invalid spec: {e}. Fix the EnvSpec the env builds."))?;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for &seed in &o.seeds {
        reset(&mut env, seed)?;
        for step in 0..=env.spec().episode_limit {
            let spec = env.spec();
            let sizes = [
                (
                    "obs()",
                    env.obs().len(),
                    spec.n_agents * spec.obs_dim,
                    "n_agents * obs_dim",
                ),
                ("state()", env.state().len(), spec.state_dim, "state_dim"),
                (
                    "avail_actions()",
                    env.avail_actions().len(),
                    spec.n_agents * spec.n_actions,
                    "n_agents * n_actions",
                ),
            ];
            for (what, got, want, formula) in sizes {
                if got != want {
                    return Err(format!(
                        "{what} has {got} values at step {step} but the spec says {formula} = {want}. Make the spec's sizes match what the env writes."
                    ));
                }
            }
            if play(&mut env, &mut rng, 1)?.is_some() {
                break;
            }
        }
    }
    Ok(())
}

fn values_are_finite_and_in_layout(factory: &EnvFactory<'_>, o: &Options) -> CheckResult {
    let mut env = build(factory)?;
    let (low, high) = env.spec().state_layout.bounds();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for &seed in &o.seeds {
        reset(&mut env, seed)?;
        for step in 0..step_cap(&env) {
            if let Some(i) = env.obs().iter().position(|v| !v.is_finite()) {
                return Err(format!(
                    "obs()[{i}] is {} at step {step}. Observations must be finite.",
                    env.obs()[i]
                ));
            }
            for (i, &v) in env.state().iter().enumerate() {
                if !v.is_finite() || v < low[i] - 1e-6 || v > high[i] + 1e-6 {
                    let group = env
                        .spec()
                        .state_layout
                        .group_of(i)
                        .map_or("?", |g| g.name.as_str())
                        .to_string();
                    return Err(format!(
                        "state()[{i}] (`{group}`) is {v} at step {step}, outside its layout bounds [{}, {}]. Fix the state or widen the group's FeatureKind.",
                        low[i], high[i]
                    ));
                }
            }
            if play(&mut env, &mut rng, 1)?.is_some() {
                break;
            }
        }
    }
    Ok(())
}

fn every_agent_has_an_action(factory: &EnvFactory<'_>, o: &Options) -> CheckResult {
    let mut env = build(factory)?;
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    for &seed in &o.seeds {
        reset(&mut env, seed)?;
        for step in 0..step_cap(&env) {
            let spec = env.spec().clone();
            for a in 0..spec.n_agents {
                let mask = env.agent_avail(a);
                if !mask.iter().any(|&m| m) {
                    return Err(format!(
                        "agent {a} has no available action at step {step}. Every agent needs at least one (finished agents: the no-op)."
                    ));
                }
                if !env.agent_alive(a) {
                    let Some(noop) = spec.noop_action else {
                        return Err(format!(
                            "agent {a} is not alive at step {step} but the spec has no noop_action. Set EnvSpec::noop_action."
                        ));
                    };
                    if mask.iter().enumerate().any(|(i, &m)| m != (i == noop)) {
                        return Err(format!(
                            "agent {a} is not alive at step {step} but its mask is {mask:?}; a finished agent may only take the no-op {noop}."
                        ));
                    }
                }
            }
            if play(&mut env, &mut rng, 1)?.is_some() {
                break;
            }
        }
    }
    Ok(())
}

fn illegal_action_is_error(factory: &EnvFactory<'_>, o: &Options) -> CheckResult {
    let mut env = build(factory)?;
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let mut actions = Vec::new();
    let n_actions = env.spec().n_actions;
    for &seed in &o.seeds {
        reset(&mut env, seed)?;
        for _ in 0..step_cap(&env) {
            // An agent without any action is every_agent_has_an_action's failure.
            if (0..env.spec().n_agents).any(|a| !env.agent_avail(a).contains(&true)) {
                break;
            }
            random_actions(&env, &mut rng, &mut actions);
            let before = env.state().to_vec();
            let out_of_range = {
                let mut a = actions.clone();
                a[0] = n_actions;
                a
            };
            let mut probes = vec![out_of_range];
            for agent in 0..env.spec().n_agents {
                if let Some(bad) = env.agent_avail(agent).iter().position(|&m| !m) {
                    let mut a = actions.clone();
                    a[agent] = bad;
                    probes.push(a);
                    break;
                }
            }
            for probe in probes {
                match env.step(&probe) {
                    Err(Error::IllegalAction { .. }) => {}
                    Err(e) => {
                        return Err(format!("step({probe:?}) with an unavailable action gave `{e}`; return Error::IllegalAction."))
                    }
                    Ok(_) => {
                        return Err(format!(
                            "step({probe:?}) was accepted although an action is unavailable. Validate actions against the mask (EnvCore::begin_step does) before applying them."
                        ))
                    }
                }
                if env.state() != before.as_slice() {
                    return Err("a rejected step changed the state. Validate all actions before changing anything.".into());
                }
            }
            if env
                .step(&actions)
                .map_err(|e| format!("legal step failed: {e}"))?
                .done()
            {
                break;
            }
        }
    }
    Ok(())
}

fn wrong_action_count_is_error(factory: &EnvFactory<'_>, o: &Options) -> CheckResult {
    let mut env = build(factory)?;
    let mut rng = ChaCha8Rng::seed_from_u64(19);
    let mut actions = Vec::new();
    reset(&mut env, o.seeds[0])?;
    random_actions(&env, &mut rng, &mut actions);
    let n = actions.len();
    let mut probes = vec![actions[..n - 1].to_vec(), Vec::new()];
    let mut long = actions.clone();
    long.push(actions[0]);
    probes.push(long);
    for probe in probes {
        match env.step(&probe) {
            Err(Error::WrongActionCount { .. }) => {}
            Err(e) => return Err(format!("step() with {} actions for {n} agents gave `{e}`; return Error::WrongActionCount.", probe.len())),
            Ok(_) => {
                return Err(format!(
                    "step() accepted {} actions for {n} agents. Reject a wrong count with Error::WrongActionCount.",
                    probe.len()
                ))
            }
        }
    }
    Ok(())
}

fn step_after_end_is_error(factory: &EnvFactory<'_>, o: &Options) -> CheckResult {
    let mut env = build(factory)?;
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let mut actions = Vec::new();
    for &seed in &o.seeds {
        reset(&mut env, seed)?;
        let cap = step_cap(&env);
        // An episode that never ends is episodes_end_by_limit's failure, not this check's.
        if play(&mut env, &mut rng, cap)?.is_none() {
            continue;
        }
        random_actions(&env, &mut rng, &mut actions);
        match env.step(&actions) {
            Err(Error::EpisodeFinished) => {}
            Err(e) => return Err(format!("stepping a finished episode gave `{e}`; return Error::EpisodeFinished.")),
            Ok(_) => {
                return Err("step() after the episode ended was accepted. Track `done` and return Error::EpisodeFinished until reset.".into())
            }
        }
    }
    Ok(())
}

fn step_before_reset_is_error(factory: &EnvFactory<'_>, _: &Options) -> CheckResult {
    let mut env = build(factory)?;
    // The masks mean nothing before a reset, so the probe is the no-op (or action 0) for all.
    let spec = env.spec();
    let actions = vec![spec.noop_action.unwrap_or(0); spec.n_agents];
    match env.step(&actions) {
        Err(Error::NotReset) => Ok(()),
        Err(e) => Err(format!("step() before any reset gave `{e}`; return Error::NotReset (EnvCore::begin_step does).")),
        Ok(_) => Err("step() before any reset was accepted. Refuse it with Error::NotReset until reset(seed) or reset_to(target) starts an episode (EnvCore::begin_step does).".into()),
    }
}

fn episodes_end_by_limit(factory: &EnvFactory<'_>, o: &Options) -> CheckResult {
    let mut env = build(factory)?;
    let limit = env.spec().episode_limit;
    let mut rng = ChaCha8Rng::seed_from_u64(29);
    let mut actions = Vec::new();
    for &seed in &o.seeds {
        reset(&mut env, seed)?;
        if env.timestep() != 0 {
            return Err(format!(
                "timestep() is {} right after reset; it must be 0.",
                env.timestep()
            ));
        }
        let mut ended = false;
        for t in 1..=limit {
            random_actions(&env, &mut rng, &mut actions);
            let r = env
                .step(&actions)
                .map_err(|e| format!("legal step failed: {e}"))?;
            if env.timestep() != t {
                return Err(format!(
                    "timestep() is {} after {t} steps. Count steps in timestep().",
                    env.timestep()
                ));
            }
            if r.truncated && t < limit {
                return Err(format!("truncated at step {t}, before episode_limit {limit}. Truncate only at the limit."));
            }
            if r.truncated && r.terminated {
                return Err(format!("step {t} is both terminated and truncated; a limit hit on a terminal step is `terminated` only."));
            }
            if r.done() {
                ended = true;
                break;
            }
        }
        if !ended {
            return Err(format!(
                "an episode (seed {seed}) did not end within episode_limit = {limit} steps. Set truncated = true when timestep reaches the limit."
            ));
        }
    }
    Ok(())
}

fn metrics_are_declared(factory: &EnvFactory<'_>, o: &Options) -> CheckResult {
    let mut env = build(factory)?;
    let declared = declared_names(env.metric_names(), "metric_names")?;
    for &seed in &o.seeds {
        reset(&mut env, seed)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut actions = Vec::new();
        for step in 0..step_cap(&env) {
            random_actions(&env, &mut rng, &mut actions);
            let r = env
                .step(&actions)
                .map_err(|e| format!("legal step failed: {e}"))?;
            if let Some((name, _)) = r.metrics.iter().find(|(n, _)| !declared.contains(n)) {
                return Err(format!(
                    "step {step} after reset({seed}) reports metric `{name}`, which metric_names() does not list ({declared:?}); training would drop it. Return it from metric_names()."
                ));
            }
            if r.done() {
                break;
            }
        }
    }
    Ok(())
}

/// Names declared by `names()` (`what` in messages): at most [`Metrics::CAPACITY`], no repeats.
fn declared_names(names: &[&'static str], what: &str) -> Result<Vec<&'static str>, String> {
    if names.len() > Metrics::CAPACITY {
        return Err(format!(
            "{what}() lists {} names; a Metrics carries at most {}. Report fewer.",
            names.len(),
            Metrics::CAPACITY
        ));
    }
    if let Some(repeat) = names
        .iter()
        .enumerate()
        .find(|(i, n)| names[..*i].contains(n))
    {
        return Err(format!(
            "{what}() lists `{}` twice. List each name once.",
            repeat.1
        ));
    }
    Ok(names.to_vec())
}

/// Vectors no env produces, as an imagination model might: state_summary must survive them.
fn garbage_states(state_dim: usize) -> Vec<(&'static str, Vec<f32>)> {
    let alternating = |a: f32, b: f32| {
        (0..state_dim)
            .map(|i| if i % 2 == 0 { a } else { b })
            .collect()
    };
    vec![
        ("all NaN", vec![f32::NAN; state_dim]),
        ("+-infinity", alternating(f32::INFINITY, f32::NEG_INFINITY)),
        ("+-1e9", alternating(1e9, -1e9)),
        ("all -1", vec![-1.0; state_dim]),
        ("empty", Vec::new()),
        ("one value too many", vec![0.5; state_dim + 1]),
        ("one value too few", vec![0.5; state_dim.saturating_sub(1)]),
    ]
}

fn state_summary_is_declared(factory: &EnvFactory<'_>, o: &Options) -> CheckResult {
    let mut env = build(factory)?;
    let declared = declared_names(env.state_summary_names(), "state_summary_names")?;
    let undeclared = |summary: &Metrics| summary.iter().find(|(n, _)| !declared.contains(n));
    for &seed in &o.seeds {
        reset(&mut env, seed)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut actions = Vec::new();
        let cap = step_cap(&env);
        let mut done = false;
        // The state after reset and after every step, the terminal one included.
        for step in 0..=cap {
            let summary = env.state_summary(env.state());
            if let Some((name, _)) = undeclared(&summary) {
                return Err(format!(
                    "state_summary(state()) at step {step} after reset({seed}) sets `{name}`, which state_summary_names() does not list ({declared:?}); a runner would drop it. Return it from state_summary_names()."
                ));
            }
            if let Some((name, value)) = summary.iter().find(|(_, v)| !v.is_finite()) {
                return Err(format!(
                    "state_summary(state()) at step {step} after reset({seed}) sets `{name}` to {value}. Values must be finite; leave a name unset where it is not defined for the state (e.g. a distance when no pair is alive)."
                ));
            }
            if done || step == cap {
                break;
            }
            random_actions(&env, &mut rng, &mut actions);
            done = env
                .step(&actions)
                .map_err(|e| format!("legal step failed: {e}"))?
                .done();
        }
    }
    for (what, state) in garbage_states(env.spec().state_dim) {
        let summary = catch_unwind(AssertUnwindSafe(|| env.state_summary(&state))).map_err(|_| {
            format!(
                "state_summary panicked on a state vector that is {what}. It may be given imagined states: read values with `get`, treat non-finite ones as missing, and return Metrics::default() for a vector of the wrong length."
            )
        })?;
        if let Some((name, _)) = undeclared(&summary) {
            return Err(format!(
                "state_summary on a state vector that is {what} sets `{name}`, which state_summary_names() does not list ({declared:?}). Return it from state_summary_names()."
            ));
        }
    }
    Ok(())
}

fn same_seed_same_rollout(factory: &EnvFactory<'_>, o: &Options) -> CheckResult {
    let mut a = build(factory)?;
    let mut b = build(factory)?;
    for &seed in &o.seeds {
        // `b` plays another episode first, so leftover state from earlier episodes shows up.
        reset(&mut b, seed.wrapping_add(1000))?;
        play(&mut b, &mut ChaCha8Rng::seed_from_u64(1), 5)?;
        reset(&mut a, seed)?;
        reset(&mut b, seed)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut actions = Vec::new();
        for step in 0..step_cap(&a) {
            if a.obs() != b.obs()
                || a.state() != b.state()
                || a.avail_actions() != b.avail_actions()
            {
                return Err(format!(
                    "two envs reset with seed {seed} differ at step {step}. Derive all randomness from the seed passed to reset (e.g. a ChaCha8Rng seeded there) and clear all episode state in reset."
                ));
            }
            random_actions(&a, &mut rng, &mut actions);
            let ra = a
                .step(&actions)
                .map_err(|e| format!("legal step failed: {e}"))?;
            let rb = b
                .step(&actions)
                .map_err(|e| format!("legal step failed: {e}"))?;
            if ra.reward != rb.reward || ra.done() != rb.done() {
                return Err(format!("two envs reset with seed {seed} returned different rewards or ends at step {step}. Derive all randomness from the seed."));
            }
            if ra.done() {
                break;
            }
        }
    }
    Ok(())
}
