//! The framework's conformance suite against the bridge on mpe2.simple_spread_v3, and the
//! PettingZoo API test inside the worker.

#![allow(clippy::unwrap_used)] // tests may unwrap, helpers included

mod common;

use iie_framework::prelude::*;
use iie_pettingzoo::prelude::*;

iie_framework::conformance_tests!(
    simple_spread_n3,
    || -> Result<Box<dyn ResettableMultiAgentEnv>> {
        Ok(Box::new(PettingZooEnv::new(&common::simple_spread())?))
    }
);

#[test]
fn pettingzoo_parallel_api_test_passes_on_the_env_and_the_bridge() {
    let mut env = PettingZooEnv::new(&common::simple_spread()).unwrap();
    let report = env.parallel_api_test(200).unwrap();
    for run in [&report.env, &report.bridge] {
        assert!(
            run.output.contains("Passed Parallel API test"),
            "{report:?}"
        );
        assert!(run.warnings.is_empty(), "{report:?}");
    }
}

#[test]
fn parallel_api_test_failures_come_back_as_python_errors() {
    // The fault env raises on its second step, inside parallel_api_test too.
    let mut env = PettingZooEnv::new(&common::fault_env("raise", 2)).unwrap();
    let err = env.parallel_api_test(10).unwrap_err();
    assert!(
        matches!(&err, PettingZooError::Python { op: "parallel_api_test", kind, .. } if kind == "ValueError"),
        "{err}"
    );
}

#[test]
fn the_mpe_spec_names_its_state_and_supports_reset_to() {
    let mut env = PettingZooEnv::new(&common::simple_spread()).unwrap();
    let spec = env.spec();
    assert_eq!(spec.name, "pettingzoo/mpe2.simple_spread_v3");
    assert_eq!((spec.n_agents, spec.obs_dim, spec.n_actions), (3, 18, 5));
    assert_eq!(spec.episode_limit, 25);
    // 3 agents x (pos, vel) + 3 landmarks x pos
    assert_eq!(spec.state_dim, 18);
    assert!(spec.state_layout.group("agent_1.vel").is_some());
    assert!(spec.state_layout.group("landmark[2].pos").is_some());
    assert!(matches!(
        env.reset_support().map(|r| r.fidelity()),
        Some(Fidelity::Exact { .. })
    ));
    assert_eq!(env.agent_names(), ["agent_0", "agent_1", "agent_2"]);
}

#[test]
fn reset_to_puts_agents_where_asked() {
    let mut env = PettingZooEnv::new(&common::simple_spread()).unwrap();
    env.reset(3).unwrap();
    let mut values = env.state().to_vec();
    values[0] = 0.5; // agent_0.pos.x
    values[1] = -0.25;
    values[2] = 1.0; // agent_0.vel.x
    let target = ResetTarget {
        timestep: 10,
        values: values.clone(),
    };
    env.reset_to(&target).unwrap();
    assert_eq!(env.state(), &values[..]);
    assert_eq!(env.timestep(), 10);
    // obs of agent_0 is [vel, pos, ...]: the observation was recomputed, not stale
    assert_eq!(&env.agent_obs(0)[..4], &[1.0, 0.0, 0.5, -0.25]);
    // moving right from vel 1.0: x grows by vel*dt = 0.1 before the new velocity applies
    env.step(&[0, 0, 0]).unwrap();
    assert!((env.state()[0] - 0.6).abs() < 1e-6, "{:?}", env.state());
    // the limit continues from the target's timestep: 15 more steps end the episode
    let mut last = StepResult::default();
    for _ in 0..14 {
        last = env.step(&[0, 0, 0]).unwrap();
    }
    assert!(last.truncated && env.timestep() == 25, "{last:?}");
    assert!(matches!(env.step(&[0, 0, 0]), Err(Error::EpisodeFinished)));
}

#[test]
fn mpe_scenarios_with_setters_round_trip_in_python() {
    // Every scenario iie_mpe lists: reset_to(state) reproduces observations and the next steps.
    let python = common::simple_spread().resolve_python().unwrap();
    let out = std::process::Command::new(python)
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/python/mpe_round_trip.py"
        ))
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/python"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.contains("simple_spread_v3 ok") && text.contains("simple_reference_v3 ok"),
        "{text}"
    );
}

#[test]
fn the_bridges_fast_paths_match_its_general_path() {
    // The per-step shortcuts (plain rows, direct mpe2 field reads) against the general code.
    let python = common::simple_spread().resolve_python().unwrap();
    let out = std::process::Command::new(python)
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/python/bridge_fast_path.py"
        ))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.contains("simple_spread_v3 ok (96 of 100 steps on the fast path)")
            && text.contains("iie_fault_env {'info_mask': True} ok"),
        "{text}"
    );
}

#[test]
fn the_bridge_shows_what_pettingzoo_itself_returns() {
    // The same seed and actions straight through PettingZoo in a Python one-off.
    let script = r#"
import json, mpe2.simple_spread_v3 as m
env = m.parallel_env(N=3)
obs, _ = env.reset(seed=5)
out = [[float(x) for a in env.possible_agents for x in obs[a]]]
rewards = []
for acts in ([1, 2, 3], [4, 0, 2], [3, 3, 1]):
    obs, rew, *_ = env.step(dict(zip(env.possible_agents, acts)))
    out.append([float(x) for a in env.possible_agents for x in obs[a]])
    rewards.append(sum(rew.values()))
print(json.dumps({"obs": out, "rewards": rewards}))
"#;
    let python = common::simple_spread().resolve_python().unwrap();
    let out = std::process::Command::new(python)
        .args(["-c", script])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let expected: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let close = |got: &[f32], want: &serde_json::Value| {
        let want: Vec<f64> = serde_json::from_value(want.clone()).unwrap();
        assert_eq!(got.len(), want.len());
        for (g, w) in got.iter().zip(&want) {
            assert!((f64::from(*g) - w).abs() < 1e-6, "{got:?} vs {want:?}");
        }
    };
    let mut env = PettingZooEnv::new(&common::simple_spread()).unwrap();
    env.reset(5).unwrap();
    close(env.obs(), &expected["obs"][0]);
    for (k, acts) in [[1, 2, 3], [4, 0, 2], [3, 3, 1]].iter().enumerate() {
        let r = env.step(acts).unwrap();
        close(env.obs(), &expected["obs"][k + 1]);
        let want = expected["rewards"][k].as_f64().unwrap();
        assert!(
            (f64::from(r.reward) - want).abs() < 1e-4,
            "{} vs {want}",
            r.reward
        );
    }
}

/// The CPUs a process (or, with `None`, this thread) may run on, from /proc
/// (`Cpus_allowed_list`, e.g. "0-1" or "1").
fn allowed_cpus(pid: Option<u32>) -> String {
    let path = pid.map_or("/proc/thread-self/status".into(), |p| {
        format!("/proc/{p}/status")
    });
    let status = std::fs::read_to_string(path).unwrap();
    status
        .lines()
        .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
        .unwrap()
        .trim()
        .to_string()
}

#[test]
fn the_worker_is_pinned_to_the_callers_cpu_unless_the_recipe_says_not_to() {
    let before = allowed_cpus(None);
    let mut pinned = PettingZooEnv::new(&common::simple_spread()).unwrap();
    pinned.reset(0).unwrap();
    let cpu = pinned.worker_cpu().expect("pinning is allowed here");
    assert_eq!(allowed_cpus(Some(pinned.worker_pid())), cpu.to_string());
    // the caller is held on that CPU only while it waits
    assert_eq!(allowed_cpus(None), before);

    let config = PettingZooConfig {
        colocate: false,
        ..common::simple_spread()
    };
    let free = PettingZooEnv::new(&config).unwrap();
    assert_eq!(free.worker_cpu(), None);
    assert_eq!(allowed_cpus(Some(free.worker_pid())), allowed_cpus(None));
}

#[test]
fn a_polling_bridge_steps_exactly_as_a_sleeping_one() {
    let spinning = common::polling(common::simple_spread(), 2000);
    let mut sleeping = PettingZooEnv::new(&common::simple_spread()).unwrap();
    let mut polling = PettingZooEnv::new(&spinning).unwrap();
    let n = sleeping.spec().n_agents;
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
    for episode in 0..3 {
        sleeping.reset(episode).unwrap();
        polling.reset(episode).unwrap();
        for _ in 0..30 {
            let actions: Vec<usize> = (0..n)
                .map(|a| iie_framework::runner::sample_available(sleeping.agent_avail(a), &mut rng))
                .collect();
            let (a, b) = (
                sleeping.step(&actions).unwrap(),
                polling.step(&actions).unwrap(),
            );
            assert_eq!(a.reward.to_bits(), b.reward.to_bits());
            assert_eq!(sleeping.state(), polling.state());
            for agent in 0..n {
                assert_eq!(sleeping.agent_obs(agent), polling.agent_obs(agent));
            }
            if a.done() {
                assert!(b.done());
                break;
            }
        }
    }
}
