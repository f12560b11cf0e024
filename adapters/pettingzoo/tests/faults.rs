//! Fault injection: every way the worker can fail gives its typed error, promptly, with the
//! child reaped. The faults come from tests/python/iie_fault_env.py.

#![allow(clippy::unwrap_used)] // tests may unwrap, helpers included

mod common;

use std::time::{Duration, Instant};

use iie_framework::prelude::*;
use iie_pettingzoo::prelude::*;

/// Steps with legal actions until an error; returns it, the pid and how long the failing step
/// took.
fn fail_at_step(fault: &str) -> (PettingZooError, PettingZooEnv, Duration) {
    fail_at_step_with(common::fault_env(fault, 2))
}

fn fail_at_step_with(config: PettingZooConfig) -> (PettingZooError, PettingZooEnv, Duration) {
    let mut env = PettingZooEnv::new(&config).unwrap();
    env.reset(0).unwrap();
    env.step(&[0, 0]).unwrap();
    let start = Instant::now();
    let err = env.step(&[0, 0]).unwrap_err();
    let took = start.elapsed();
    let Error::Adapter { source, .. } = err else {
        panic!("expected an adapter error, got {err}")
    };
    let pz = *source
        .downcast::<PettingZooError>()
        .expect("the adapter error is a PettingZooError");
    (pz, env, took)
}

fn assert_reaped(env: &PettingZooEnv) {
    assert!(env.worker_stopped());
    assert!(
        !common::process_exists(env.worker_pid()),
        "worker {} was not reaped",
        env.worker_pid()
    );
}

#[test]
fn a_raising_env_forwards_the_traceback_and_keeps_the_worker() {
    let (err, mut env, _) = fail_at_step("raise");
    match &err {
        PettingZooError::Python {
            op: "step",
            kind,
            message,
            traceback,
        } => {
            assert_eq!(kind, "ValueError");
            assert!(message.contains("injected failure at step 2"), "{err}");
            assert!(
                traceback.contains("iie_fault_env.py") && traceback.contains("_misbehave"),
                "{err}"
            );
        }
        other => panic!("expected a Python error, got {other}"),
    }
    // the worker lives on, but the episode must be restarted
    assert!(!env.worker_stopped());
    assert!(matches!(env.step(&[0, 0]), Err(Error::NotReset)));
    env.reset(1).unwrap();
    env.step(&[0, 0]).unwrap();
}

#[test]
fn an_exiting_worker_reports_its_exit_code() {
    let (err, env, _) = fail_at_step("exit");
    assert!(
        matches!(&err, PettingZooError::Exited { op: "step", status, .. } if status == "exit code 3"),
        "{err}"
    );
    assert_reaped(&env);
}

#[test]
fn a_crashing_worker_reports_the_signal() {
    let (err, env, _) = fail_at_step("crash");
    assert!(
        matches!(&err, PettingZooError::Exited { status, .. } if status.contains("SIGSEGV")),
        "{err}"
    );
    assert_reaped(&env);
}

#[test]
fn a_hanging_worker_times_out_and_is_killed() {
    let (err, mut env, took) = fail_at_step("hang");
    assert!(
        matches!(&err, PettingZooError::Timeout { op: "step", seconds, .. } if *seconds == 5.0),
        "{err}"
    );
    assert!(took < Duration::from_secs(8), "took {took:?}");
    assert_reaped(&env);
    // later calls say why instead of touching a dead pipe
    let later = env.reset(0).unwrap_err().to_string();
    assert!(
        later.contains("stopped by an earlier fault") && later.contains("did not answer step"),
        "{later}"
    );
}

#[test]
fn a_polling_bridge_reports_exits_crashes_and_hangs_as_a_sleeping_one_does() {
    let spinning = |fault| common::polling(common::fault_env(fault, 2), 2000);
    let (err, env, _) = fail_at_step_with(spinning("exit"));
    assert!(
        matches!(&err, PettingZooError::Exited { op: "step", status, .. } if status == "exit code 3"),
        "{err}"
    );
    assert_reaped(&env);
    let (err, env, _) = fail_at_step_with(spinning("crash"));
    assert!(
        matches!(&err, PettingZooError::Exited { status, .. } if status.contains("SIGSEGV")),
        "{err}"
    );
    assert_reaped(&env);
    let (err, env, took) = fail_at_step_with(spinning("hang"));
    assert!(
        matches!(&err, PettingZooError::Timeout { op: "step", seconds, .. } if *seconds == 5.0),
        "{err}"
    );
    assert!(took < Duration::from_secs(8), "took {took:?}");
    assert_reaped(&env);
}

fn thread_cpu_seconds() -> f64 {
    let t = rustix::time::clock_gettime(rustix::time::ClockId::ThreadCPUTime);
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

/// CPU seconds this thread spends in a step the env makes last 0.2 s, and the worker's CPU
/// seconds while this thread then idles 0.1 s before the next request.
fn cpu_while_waiting(config: PettingZooConfig) -> (f64, f64) {
    let mut env = PettingZooEnv::new(&config).unwrap();
    env.reset(0).unwrap();
    let own = thread_cpu_seconds();
    env.step(&[0, 0]).unwrap(); // step 1: the slow one
    let own = thread_cpu_seconds() - own;
    let worker = env.worker_cpu_seconds().unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let worker = env.worker_cpu_seconds().unwrap() - worker;
    (own, worker)
}

#[test]
fn with_spin_us_both_sides_poll_and_without_it_both_sleep() {
    let slow = common::fault_env("slow", 1);
    let polling = common::polling(slow.clone(), 80_000);
    let sleeping = PettingZooConfig {
        colocate: false,
        ..slow
    };
    let (own, worker) = cpu_while_waiting(polling);
    // Each side burns its 80 ms budget before it sleeps (alone: ~80 ms each; the bound leaves
    // room for tests running beside it on a small machine). Sleeping, both use well under 1 ms.
    assert!(
        own > 0.015 && worker > 0.015,
        "polling: {own} s here, {worker} s in the worker"
    );
    let (own, worker) = cpu_while_waiting(sleeping);
    assert!(
        own < 0.005 && worker < 0.005,
        "sleeping: {own} s here, {worker} s in the worker"
    );
}

#[test]
fn spin_us_is_refused_where_the_process_has_one_cpu() {
    use rustix::thread::{sched_getaffinity, sched_setaffinity, CpuSet};
    let config = common::polling(common::simple_spread(), 2000);
    let mine = sched_getaffinity(None).unwrap();
    let mut one = CpuSet::new();
    one.set((0..CpuSet::MAX_CPU).find(|&c| mine.is_set(c)).unwrap());
    sched_setaffinity(None, &one).unwrap();
    let refused = PettingZooEnv::new(&config);
    sched_setaffinity(None, &mine).unwrap();
    let err = refused.unwrap_err().to_string();
    assert!(
        err.contains("`spin_us`") && err.contains("two CPUs") && err.contains("on 1"),
        "{err}"
    );
}

#[test]
fn garbage_on_the_channel_is_a_protocol_error() {
    let (err, env, took) = fail_at_step("garbage");
    assert!(
        matches!(&err, PettingZooError::Protocol { op: "step", reason } if reason.contains("not speaking the protocol")),
        "{err}"
    );
    assert!(
        took < Duration::from_secs(2),
        "a garbage length must not be waited for: {took:?}"
    );
    assert_reaped(&env);
}

#[test]
fn a_frame_of_the_wrong_size_is_a_protocol_error() {
    let (err, env, _) = fail_at_step("wrong_size");
    assert!(
        matches!(&err, PettingZooError::Protocol { reason, .. } if reason.contains("observation frame of 8 bytes")),
        "{err}"
    );
    assert_reaped(&env);
}

#[test]
fn a_frame_cut_short_times_out() {
    // 3 of 8 promised body bytes, then silence: the deadline covers the whole frame
    let (err, env, took) = fail_at_step("partial");
    assert!(
        matches!(&err, PettingZooError::Timeout { op: "step", .. }),
        "{err}"
    );
    assert!(took < Duration::from_secs(8), "took {took:?}");
    assert_reaped(&env);
}

#[test]
fn prints_from_the_env_go_to_stderr_not_the_channel() {
    let mut env = PettingZooEnv::new(&common::fault_env("print", 1)).unwrap();
    env.reset(0).unwrap();
    env.step(&[0, 0]).unwrap();
    env.step(&[0, 0]).unwrap();
    std::thread::sleep(Duration::from_millis(100));
    assert!(
        env.worker_stderr().contains("a stray print"),
        "{}",
        env.worker_stderr()
    );
}

#[test]
fn constructor_and_import_failures_are_python_errors_at_build() {
    let err = PettingZooEnv::new(&common::fault_env("init", 0)).unwrap_err();
    assert!(
        matches!(&err, PettingZooError::Python { op: "init", message, traceback, .. }
            if message.contains("constructor refused") && traceback.contains("iie_fault_env.py")),
        "{err}"
    );
    let err = PettingZooEnv::new(&PettingZooConfig::new("no_such_module_xyz")).unwrap_err();
    assert!(
        matches!(&err, PettingZooError::Python { kind, .. } if kind == "ModuleNotFoundError"),
        "{err}"
    );
    let err =
        PettingZooEnv::new(&common::simple_spread().kwarg("continuous_actions", true)).unwrap_err();
    assert!(err.to_string().contains("only Discrete actions"), "{err}");
}

#[test]
fn a_constructor_that_hangs_times_out_at_build() {
    let start = Instant::now();
    let err = PettingZooEnv::new(&common::fault_env("init_hang", 0)).unwrap_err();
    assert!(
        matches!(&err, PettingZooError::Timeout { op: "init", .. }),
        "{err}"
    );
    assert!(start.elapsed() < Duration::from_secs(10));
}

#[test]
fn a_missing_interpreter_is_a_config_error() {
    let config = PettingZooConfig {
        python: Some("/no/such/python".into()),
        ..common::simple_spread()
    };
    let err = PettingZooEnv::new(&config).unwrap_err();
    assert!(
        matches!(
            err,
            PettingZooError::Config {
                field: "python",
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn masks_are_honoured_and_departed_agents_are_padded() {
    let mut config = common::fault_env("none", 0);
    config.kwargs.insert("leave_at".into(), 2.into());
    let mut env = PettingZooEnv::new(&config).unwrap();
    let spec = env.spec().clone();
    // Discrete(3) and Discrete(4) pad to 4 actions; obs 2 and 3 pad to 3
    assert_eq!((spec.n_actions, spec.obs_dim), (4, 3));
    assert!(env.reset_support().is_none());
    env.reset(0).unwrap();
    assert_eq!(env.agent_avail(0), &[true, true, true, false]);
    assert_eq!(env.agent_avail(1), &[true, false, true, false]);
    assert!(matches!(
        env.step(&[0, 1]),
        Err(Error::IllegalAction {
            agent: 1,
            action: 1,
            ..
        })
    ));
    let r = env.step(&[2, 2]).unwrap();
    assert_eq!(r.reward, 4.0);
    assert_eq!(env.agent_avail(1), &[true, false, true, true]); // odd step: 3 allowed
    env.step(&[1, 3]).unwrap(); // agent_0 leaves here
    assert!(!env.agent_alive(0) && env.agent_alive(1));
    assert_eq!(env.agent_obs(0), &[0.0, 0.0, 0.0]);
    assert_eq!(env.agent_avail(0), &[true, false, false, false]);
    assert!(
        env.step(&[1, 0]).is_err(),
        "a departed agent may only take the no-op"
    );
    // the env asserts it gets no action for departed agents: the no-op is never sent
    let mut last = env.step(&[0, 0]).unwrap();
    while !last.done() {
        last = env.step(&[0, 0]).unwrap();
    }
    assert!(last.truncated && env.timestep() == 6);
    assert!(matches!(
        env.reset_to(&ResetTarget {
            timestep: 0,
            values: vec![]
        }),
        Err(Error::ResetToUnsupported { .. })
    ));
}

#[test]
fn masks_in_infos_are_honoured_too() {
    let mut config = common::fault_env("none", 0);
    config.kwargs.insert("info_mask".into(), true.into());
    let mut env = PettingZooEnv::new(&config).unwrap();
    env.reset(0).unwrap();
    assert_eq!(env.agent_avail(0), &[true, false, true, false]);
    assert!(matches!(
        env.step(&[1, 0]),
        Err(Error::IllegalAction { agent: 0, .. })
    ));
    env.step(&[2, 0]).unwrap();
    assert_eq!(env.agent_avail(0), &[true, false, true, false]);
}

#[test]
fn dropping_the_env_reaps_the_worker() {
    let env = PettingZooEnv::new(&common::fault_env("none", 0)).unwrap();
    let pid = env.worker_pid();
    assert!(common::process_exists(pid));
    drop(env);
    assert!(!common::process_exists(pid));
}

#[test]
fn the_config_builds_through_typetag() {
    let table: toml::Table = toml::from_str(
        "kind = \"pettingzoo\"\nenv = \"mpe2.simple_spread_v3\"\nkwargs = { N = 2 }\ntimeout_s = 20",
    )
    .unwrap();
    let config: Box<dyn EnvConfig> = table.try_into().unwrap();
    let env = config.build(0).unwrap();
    assert_eq!(env.spec().n_agents, 2);
    let bad: Result<Box<dyn EnvConfig>, _> =
        toml::from_str::<toml::Table>("kind = \"pettingzoo\"\nenv = \"m\"\ntimeout = 2")
            .unwrap()
            .try_into();
    assert!(bad
        .unwrap_err()
        .to_string()
        .contains("unknown field `timeout`"));
}
