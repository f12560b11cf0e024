//! The checks themselves. Each returns `Err(message)` where the message says what was seen and
//! how to fix it; each checks only its own rule, so one defect fails one check.

use std::panic::{catch_unwind, AssertUnwindSafe};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{Check, EnvFactory, Options};
use crate::encoder::ResetTarget;
use crate::env::{ResettableMultiAgentEnv, StepResult};
use crate::error::Error;
use crate::reset_support::ResetSupport;
use crate::runner::sample_available;

type Env = Box<dyn ResettableMultiAgentEnv>;
type CheckResult = Result<(), String>;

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

fn build(factory: &EnvFactory<'_>) -> Result<Env, String> {
    factory().map_err(|e| format!("the env factory failed: {e}"))
}

fn reset(env: &mut Env, seed: u64) -> CheckResult {
    env.reset(seed)
        .map_err(|e| format!("reset({seed}) failed: {e}"))
}

/// Random legal actions for every agent.
fn random_actions(env: &Env, rng: &mut ChaCha8Rng, out: &mut Vec<usize>) {
    let spec = env.spec();
    out.clear();
    out.extend((0..spec.n_agents).map(|a| sample_available(env.agent_avail(a), rng)));
}

/// At most this many steps are played in one episode before a check gives up on it ending.
fn step_cap(env: &Env) -> usize {
    env.spec().episode_limit * 2 + 10
}

/// Plays random legal actions until the episode ends or `max_steps` pass; returns the last
/// step's result, if the episode ended.
fn play(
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

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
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

fn reset_tolerance_is_valid(factory: &EnvFactory<'_>, o: &Options) -> CheckResult {
    let mut env = build(factory)?;
    reset(&mut env, o.seeds[0])?;
    let Some(support) = env.reset_support() else {
        return Ok(());
    };
    let tolerance = support.fidelity().tolerance();
    if !(tolerance.is_finite() && tolerance >= 0.0) {
        return Err(format!(
            "reset_to tolerance {tolerance} must be finite and non-negative; with it the round-trip checks cannot fail. Declare the largest difference reset_to can leave in Fidelity."
        ));
    }
    Ok(())
}

/// The decoded target of `env`'s current state, continuing at its timestep.
fn decode_current(env: &dyn ResetSupport) -> Result<ResetTarget, String> {
    let mut target = env
        .encoder()
        .decode(env.state())
        .map_err(|e| format!("decode(state()) of a state the env itself produced failed: {e}. decode must accept every reachable state."))?
        .target;
    target.timestep = env.timestep();
    Ok(target)
}

fn reset_to_round_trip(factory: &EnvFactory<'_>, o: &Options) -> CheckResult {
    let mut a = build(factory)?;
    let Some(fidelity) = a.reset_support().map(|s| s.fidelity()) else {
        return Ok(());
    };
    let tolerance = fidelity.tolerance();
    let exact = fidelity.is_exact() && a.capabilities().deterministic_transitions;
    let mut b = build(factory)?;
    for &seed in &o.seeds {
        for &warmup in &o.warmup_steps {
            reset(&mut a, seed)?;
            let mut rng = ChaCha8Rng::seed_from_u64(seed * 31 + warmup as u64);
            if play(&mut a, &mut rng, warmup)?.is_some() {
                continue;
            }
            let target = decode_current(a.reset_support().ok_or("reset support vanished")?)?;
            reset(&mut b, seed.wrapping_add(777))?;
            b.reset_support()
                .ok_or("a second env from the factory has no reset support")?
                .reset_to(&target)
                .map_err(|e| {
                    format!("reset_to(decode(state())) failed after {warmup} steps: {e}")
                })?;
            let d = max_abs_diff(a.state(), b.state());
            if d > tolerance {
                return Err(format!(
                    "after {warmup} random steps (seed {seed}), reset_to(decode(state())) gives a state that differs by {d} (tolerance {tolerance}). reset_to must restore every feature decode produced."
                ));
            }
            if b.timestep() != a.timestep() {
                return Err(format!("reset_to set timestep {} but the target says {}. Continue the episode from target.timestep.", b.timestep(), a.timestep()));
            }
            if !exact {
                continue;
            }
            let mut actions = Vec::new();
            for k in 0..step_cap(&a) {
                random_actions(&a, &mut rng, &mut actions);
                if a.avail_actions() != b.avail_actions() {
                    return Err(format!("{k} steps after reset_to, the action masks differ from the original env's. Restore everything the masks depend on."));
                }
                let ra = a
                    .step(&actions)
                    .map_err(|e| format!("legal step failed: {e}"))?;
                let rb = b
                    .step(&actions)
                    .map_err(|e| format!("step after reset_to failed: {e}"))?;
                let d = max_abs_diff(a.state(), b.state()).max(max_abs_diff(a.obs(), b.obs()));
                if d > tolerance
                    || (ra.reward - rb.reward).abs() > tolerance
                    || ra.done() != rb.done()
                {
                    return Err(format!(
                        "{} steps after reset_to under the same actions, the env diverges from the original (max diff {d}, rewards {} vs {}). The env declares exact reset and deterministic transitions: restore hidden state too (cooldowns, timers, counters) or declare Approximate.",
                        k + 1, ra.reward, rb.reward
                    ));
                }
                if ra.done() {
                    break;
                }
            }
        }
    }
    Ok(())
}

fn garbage_inputs(state: &[f32]) -> Vec<(&'static str, Vec<f32>)> {
    let n = state.len();
    let mut rng_noise = ChaCha8Rng::seed_from_u64(99);
    let noisy: Vec<f32> = state
        .iter()
        .map(|v| v + 5.0 * (rand::Rng::random::<f32>(&mut rng_noise) - 0.5))
        .collect();
    let mut one_nan = state.to_vec();
    if let Some(v) = one_nan.get_mut(n / 2) {
        *v = f32::NAN;
    }
    vec![
        ("all NaN", vec![f32::NAN; n]),
        ("one NaN", one_nan),
        ("+infinity", vec![f32::INFINITY; n]),
        ("-infinity", vec![f32::NEG_INFINITY; n]),
        ("huge", vec![1e30; n]),
        ("huge negative", vec![-1e30; n]),
        ("zeros", vec![0.0; n]),
        ("noisy", noisy),
        ("empty", Vec::new()),
        ("short", state[..n / 2].to_vec()),
        ("long", [state, state].concat()),
    ]
}

fn decode_survives_garbage(factory: &EnvFactory<'_>, o: &Options) -> CheckResult {
    let mut env = build(factory)?;
    if env.reset_support().is_none() {
        return Ok(());
    }
    reset(&mut env, o.seeds[0])?;
    play(&mut env, &mut ChaCha8Rng::seed_from_u64(3), 3)?;
    let state = env.state().to_vec();
    let (low, high) = env.spec().state_layout.bounds();
    let mut fresh = build(factory)?;
    let env = env.reset_support().ok_or("reset support vanished")?;
    for (what, input) in garbage_inputs(&state) {
        let enc = env.encoder();
        let decoded = catch_unwind(AssertUnwindSafe(|| enc.decode(&input)))
            .map_err(|_| format!("decode panicked on a {what} vector. Return a DecodeError (NaN, wrong length) or clamp (infinities, huge values) instead."))?;
        let Ok(decoded) = decoded else { continue };
        let report = decoded.report;
        if !report.distance.is_finite() && what != "huge" && what != "huge negative" {
            return Err(format!(
                "decode's report on a {what} vector has a non-finite distance {}.",
                report.distance
            ));
        }
        reset(&mut fresh, 5)?;
        fresh.reset_support()
            .ok_or("a second env from the factory has no reset support")?
            .reset_to(&decoded.target)
            .map_err(|e| format!("decode accepted a {what} vector but reset_to rejected the target: {e}. decode must only return targets reset_to can take."))?;
        for (i, &v) in fresh.state().iter().enumerate() {
            if !v.is_finite() || v < low[i] - 1e-6 || v > high[i] + 1e-6 {
                return Err(format!("after reset_to(decode({what} vector)) state()[{i}] = {v} is outside the layout. decode must project into the layout."));
            }
        }
    }
    Ok(())
}

fn decode_is_projection(factory: &EnvFactory<'_>, o: &Options) -> CheckResult {
    let mut env = build(factory)?;
    if env.reset_support().is_none() {
        return Ok(());
    }
    let mut tried = 0;
    for &seed in &o.seeds {
        reset(&mut env, seed)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed + 5);
        for _ in 0..4 {
            if play(&mut env, &mut rng, 2)?.is_some() {
                break;
            }
            let state = env.state().to_vec();
            let enc = env
                .reset_support()
                .ok_or("reset support vanished")?
                .encoder();
            // NaN inputs cannot decode; how decode treats them is decode_survives_garbage's rule.
            for (what, input) in garbage_inputs(&state)
                .into_iter()
                .filter(|(_, v)| !v.iter().any(|x| x.is_nan()))
            {
                let Ok(once) = enc.decode(&input) else {
                    continue;
                };
                tried += 1;
                let again = enc.decode(&enc.encode(&once.target)).map_err(|e| {
                    format!("decode(encode(decode({what} vector))) failed: {e}. encode must produce a state decode accepts.")
                })?;
                let d = max_abs_diff(&once.target.values, &again.target.values);
                if once.target.values.len() != again.target.values.len() || d > 1e-6 {
                    return Err(format!(
                        "decode is not a projection: decoding a {what} vector a second time moved it by {d}. decode's output must be a fixed point (clamp, then snap, once)."
                    ));
                }
            }
        }
    }
    if tried == 0 {
        return Err("decode rejected every probe (the env's own states, noisy and clamped variants). It must accept reachable states.".into());
    }
    Ok(())
}
