//! The checks of reset support: the declared tolerance, `reset_to` round trips, and the
//! encoder's laws (never panics, is a projection). Envs without reset support pass them.

use std::panic::{catch_unwind, AssertUnwindSafe};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::checks::{build, max_abs_diff, play, random_actions, reset, step_cap, CheckResult};
use super::{EnvFactory, Options};
use crate::encoder::ResetTarget;
use crate::reset_support::ResetSupport;

pub(super) fn reset_tolerance_is_valid(factory: &EnvFactory<'_>, o: &Options) -> CheckResult {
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

pub(super) fn reset_to_round_trip(factory: &EnvFactory<'_>, o: &Options) -> CheckResult {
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

pub(super) fn decode_survives_garbage(factory: &EnvFactory<'_>, o: &Options) -> CheckResult {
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

pub(super) fn decode_is_projection(factory: &EnvFactory<'_>, o: &Options) -> CheckResult {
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
