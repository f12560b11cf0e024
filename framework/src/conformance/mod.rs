//! The adapter conformance suite: named checks, each with a failure message that says how to
//! fix the env (in the spirit of Gymnasium's `check_env` and PettingZoo's `parallel_api_test`).
//!
//! Stamp it into an adapter's tests with one line:
//!
//! ```ignore
//! iie_framework::conformance_tests!(predator_prey, || {
//!     Ok(Box::new(PredatorPrey::new(PredatorPreyConfig::default())?))
//! });
//! ```
//!
//! or call [`run_all`] for a printable [`Report`].

mod checks;
pub mod fixtures;
mod reset_checks;

use std::fmt;
use std::panic::{catch_unwind, AssertUnwindSafe};

use crate::env::ResettableMultiAgentEnv;
use crate::error::Result;

pub use checks::CHECKS;

/// Makes a fresh env. Each check builds the envs it needs.
pub type EnvFactory<'a> = dyn Fn() -> Result<Box<dyn ResettableMultiAgentEnv>> + 'a;

/// How hard the suite plays the env.
#[derive(Debug, Clone)]
pub struct Options {
    /// Seeds used for random episodes.
    pub seeds: Vec<u64>,
    /// Steps of random play before a state is captured for reset checks.
    pub warmup_steps: Vec<usize>,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            seeds: vec![0, 1, 2],
            warmup_steps: vec![0, 1, 3, 7, 15],
        }
    }
}

/// One named rule.
#[derive(Debug, Clone, Copy)]
pub struct Check {
    pub name: &'static str,
    /// What the rule asks, in one sentence.
    pub rule: &'static str,
    pub run: fn(&EnvFactory<'_>, &Options) -> Result<(), String>,
}

/// A failed check: what went wrong and how to fix it.
#[derive(Debug, Clone, PartialEq)]
pub struct Failure {
    pub check: &'static str,
    pub message: String,
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "conformance check `{}` failed: {}",
            self.check, self.message
        )
    }
}

/// Runs one check by name, turning a panic inside the env into a failure.
pub fn run_check(name: &str, factory: &EnvFactory<'_>, options: &Options) -> Result<(), Failure> {
    let check = CHECKS
        .iter()
        .find(|c| c.name == name)
        .unwrap_or_else(|| panic!("no conformance check named `{name}`"));
    let outcome = catch_unwind(AssertUnwindSafe(|| (check.run)(factory, options)));
    let message = match outcome {
        Ok(Ok(())) => return Ok(()),
        Ok(Err(message)) => message,
        Err(panic) => {
            let what = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| (*s).to_string()))
                .unwrap_or_default();
            format!(
                "the env panicked ({what}). Return an iie_framework::Error instead of panicking."
            )
        }
    };
    Err(Failure {
        check: check.name,
        message,
    })
}

/// Asserts one check passes; what the stamped `#[test]`s call.
#[track_caller]
pub fn assert_check(name: &str, factory: &EnvFactory<'_>) {
    if let Err(failure) = run_check(name, factory, &Options::default()) {
        panic!("{failure}");
    }
}

/// Every check's outcome.
#[derive(Debug, Clone)]
pub struct Report {
    pub env: String,
    pub results: Vec<(&'static str, Result<(), Failure>)>,
}

impl Report {
    pub fn passed(&self) -> bool {
        self.results.iter().all(|(_, r)| r.is_ok())
    }

    pub fn failures(&self) -> Vec<&Failure> {
        self.results
            .iter()
            .filter_map(|(_, r)| r.as_ref().err())
            .collect()
    }
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "conformance: {}", self.env)?;
        for (name, result) in &self.results {
            match result {
                Ok(()) => writeln!(f, "  pass  {name}")?,
                Err(failure) => writeln!(f, "  FAIL  {name}: {}", failure.message)?,
            }
        }
        let failed = self.failures().len();
        write!(
            f,
            "  {} passed, {failed} failed",
            self.results.len() - failed
        )
    }
}

/// Runs every check.
pub fn run_all(factory: &EnvFactory<'_>, options: &Options) -> Report {
    let env = factory().map_or_else(
        |e| format!("(factory failed: {e})"),
        |e| e.spec().name.clone(),
    );
    let results = CHECKS
        .iter()
        .map(|c| (c.name, run_check(c.name, factory, options)))
        .collect();
    Report { env, results }
}

/// The fast checks a trainer runs before it starts: sizes, finite values in the declared
/// layout, a legal action for every agent, declared metrics and state summaries, and (when IIE
/// will call `reset_to`) a valid reset tolerance. One seed, no warm-up sweep: a fraction of a
/// second on the built-in envs.
pub const PREFLIGHT: [&str; 5] = [
    "spec_is_consistent",
    "values_are_finite_and_in_layout",
    "every_agent_has_an_action",
    "metrics_are_declared",
    "state_summary_is_declared",
];

/// Runs [`PREFLIGHT`] (plus `reset_tolerance_is_valid` when `resets` is true), stopping at
/// the first failure.
pub fn preflight(factory: &EnvFactory<'_>, resets: bool) -> Result<(), Failure> {
    let options = Options {
        seeds: vec![0],
        warmup_steps: vec![0],
    };
    let extra = resets.then_some("reset_tolerance_is_valid");
    for name in PREFLIGHT.into_iter().chain(extra) {
        run_check(name, factory, &options)?;
    }
    Ok(())
}

/// Stamps one `#[test]` per conformance check into a module named `$module`.
///
/// `$factory` is an expression of type `Fn() -> iie_framework::Result<Box<dyn ResettableMultiAgentEnv>>`.
#[macro_export]
macro_rules! conformance_tests {
    ($module:ident, $factory:expr) => {
        mod $module {
            #[allow(unused_imports)]
            use super::*;
            $crate::conformance_tests!(@tests $factory;
                spec_is_consistent,
                values_are_finite_and_in_layout,
                every_agent_has_an_action,
                illegal_action_is_error,
                wrong_action_count_is_error,
                step_after_end_is_error,
                step_before_reset_is_error,
                episodes_end_by_limit,
                same_seed_same_rollout,
                metrics_are_declared,
                state_summary_is_declared,
                reset_tolerance_is_valid,
                reset_to_round_trip,
                decode_survives_garbage,
                decode_is_projection
            );
        }
    };
    (@tests $factory:expr; $($check:ident),*) => {
        $(
            #[test]
            fn $check() {
                let factory = $factory;
                $crate::conformance::assert_check(stringify!($check), &factory);
            }
        )*
    };
}
