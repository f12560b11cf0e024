//! The suite against the reference env (passes) and the broken fixtures (each caught by
//! exactly its own check; a check may have several).

use iie_framework::conformance::fixtures::{BrokenEnv, Defect};
use iie_framework::conformance::{run_all, Options, CHECKS};
use iie_framework::prelude::*;
use iie_framework::reference::{PredatorPrey, PredatorPreyConfig};

iie_framework::conformance_tests!(
    predator_prey_default,
    || -> Result<Box<dyn ResettableMultiAgentEnv>> {
        Ok(Box::new(PredatorPrey::new(PredatorPreyConfig::default())?))
    }
);

iie_framework::conformance_tests!(
    predator_prey_crowded,
    || -> Result<Box<dyn ResettableMultiAgentEnv>> {
        let config = PredatorPreyConfig {
            grid: 4,
            predators: 6,
            prey: 3,
            sight: 1,
            episode_limit: 15,
        };
        Ok(Box::new(PredatorPrey::new(config)?))
    }
);

#[test]
fn every_defect_is_caught_by_its_own_check_only() {
    let mut caught = Vec::new();
    for defect in Defect::ALL {
        let factory = move || -> Result<Box<dyn ResettableMultiAgentEnv>> {
            Ok(Box::new(BrokenEnv::new(defect)))
        };
        let report = run_all(&factory, &Options::default());
        let failed: Vec<&str> = report.failures().iter().map(|f| f.check).collect();
        assert_eq!(failed, vec![defect.caught_by()], "{defect:?}:\n{report}");
        let message = &report.failures()[0].message;
        assert!(
            message.len() > 40,
            "{defect:?}: the message should say how to fix it: {message}"
        );
        caught.push(defect.caught_by());
    }
    caught.sort_unstable();
    caught.dedup();
    let mut all: Vec<&str> = CHECKS.iter().map(|c| c.name).collect();
    all.sort_unstable();
    assert_eq!(
        caught, all,
        "every check needs a fixture that only it catches"
    );
}

#[test]
fn state_summary_failures_say_what_to_fix() {
    let message = |defect| {
        let factory = move || -> Result<Box<dyn ResettableMultiAgentEnv>> {
            Ok(Box::new(BrokenEnv::new(defect)))
        };
        iie_framework::conformance::run_check(
            "state_summary_is_declared",
            &factory,
            &Options::default(),
        )
        .expect_err("the check must catch it")
        .message
    };
    let m = message(Defect::UndeclaredSummary);
    assert!(
        m.contains("`prey_left`") && m.contains("Return it from state_summary_names()"),
        "{m}"
    );
    let m = message(Defect::NonFiniteSummary);
    assert!(
        m.contains("to NaN") && m.contains("leave a name unset"),
        "{m}"
    );
    let m = message(Defect::SummaryPanicsOnNan);
    assert!(
        m.contains("panicked") && m.contains("all NaN") && m.contains("imagined"),
        "{m}"
    );
}

#[test]
fn report_prints_pass_and_fail_lines() {
    let factory = || -> Result<Box<dyn ResettableMultiAgentEnv>> {
        Ok(Box::new(BrokenEnv::new(Defect::IgnoresSeed)))
    };
    let text = run_all(&factory, &Options::default()).to_string();
    assert!(text.contains("pass  spec_is_consistent"), "{text}");
    assert!(text.contains("FAIL  same_seed_same_rollout"), "{text}");
    assert!(text.contains("14 passed, 1 failed"), "{text}");
}

#[test]
fn preflight_catches_the_fast_defects_and_passes_the_reference_env() {
    let broken = |defect| {
        move || -> Result<Box<dyn ResettableMultiAgentEnv>> { Ok(Box::new(BrokenEnv::new(defect))) }
    };
    for defect in [
        Defect::SpecObsDimWrong,
        Defect::ObsInfinite,
        Defect::NoAvailableAction,
        Defect::UndeclaredMetric,
        Defect::UndeclaredSummary,
        Defect::NonFiniteSummary,
        Defect::SummaryPanicsOnNan,
    ] {
        let failure = iie_framework::conformance::preflight(&broken(defect), false)
            .expect_err("preflight must catch it");
        assert_eq!(failure.check, defect.caught_by(), "{defect:?}");
    }
    let nan = broken(Defect::NanTolerance);
    assert!(iie_framework::conformance::preflight(&nan, false).is_ok());
    let failure = iie_framework::conformance::preflight(&nan, true).expect_err("IIE needs it");
    assert_eq!(failure.check, "reset_tolerance_is_valid");
    let good = || -> Result<Box<dyn ResettableMultiAgentEnv>> {
        Ok(Box::new(PredatorPrey::new(PredatorPreyConfig::default())?))
    };
    assert!(iie_framework::conformance::preflight(&good, true).is_ok());
}
