//! Behaviour of the shipped scenes: sizes, the encoder's projection, exact reset_to, the box
//! needing two robots, the cheetah's reward, success, configs and user scenes.
#![allow(clippy::unwrap_used)] // helpers outside #[test] fns; allow-unwrap-in-tests covers only those

use iie_framework::config::EnvConfig;
use iie_framework::prelude::*;
use iie_mujoco::prelude::*;

fn env(scene: &str) -> MujocoEnv {
    MujocoConfig::new(scene).make().unwrap()
}

fn index(env: &MujocoEnv, group: &str) -> usize {
    env.spec()
        .state_layout
        .group(group)
        .unwrap_or_else(|| panic!("no group {group}"))
        .start
}

/// A copy of the current state with some groups' first values replaced.
fn state_with(env: &MujocoEnv, values: &[(&str, f32)]) -> Vec<f32> {
    let mut s = env.state().to_vec();
    for &(group, v) in values {
        s[index(env, group)] = v;
    }
    s
}

fn reset_to(env: &mut MujocoEnv, state: &[f32], timestep: usize) {
    let mut target = env.encoder().decode(state).unwrap().target;
    target.timestep = timestep;
    env.reset_to(&target).unwrap();
}

#[test]
fn shipped_scenes_have_the_documented_sizes() {
    let b = env("box_push");
    let s = b.spec();
    assert_eq!((s.n_agents, s.n_actions, s.obs_dim), (3, 9, 22));
    assert_eq!(
        s.state_dim,
        6 + 7 + 6 + 6,
        "robots qpos, box qpos, robots qvel, box qvel"
    );
    assert_eq!(s.name, "mujoco/box_push");
    let c = env("halfcheetah_2x3");
    let s = c.spec();
    assert_eq!(
        (s.n_agents, s.n_actions, s.obs_dim, s.state_dim),
        (2, 27, 13, 18)
    );
    assert!((c.data().model().totalmass() - 14.0).abs() < 1e-9);
    assert!(c.avail_actions().iter().all(|&a| a));
}

#[test]
fn decode_rejects_nan_clamps_ranges_wraps_hinges_normalises_quaternions() {
    let mut c = env("halfcheetah_2x3");
    c.reset(1).unwrap();
    let enc = c.encoder();
    let mut s = c.state().to_vec();
    s[index(&c, "qpos.bshin")] = f32::NAN;
    match enc.decode(&s) {
        Err(DecodeError::NotANumber { group, .. }) => assert_eq!(group, "qpos.bshin"),
        other => panic!("NaN must be rejected, got {other:?}"),
    }
    let s = state_with(
        &c,
        &[
            ("qpos.bthigh", 5.0),
            ("qpos.rooty", 3.0 * std::f32::consts::PI / 2.0),
            ("qvel.ffoot", -1e9),
        ],
    );
    let d = enc.decode(&s).unwrap();
    let v = &d.target.values;
    assert!(
        (v[index(&c, "qpos.bthigh")] - (1.05 + 0.3)).abs() < 1e-6,
        "range + margin"
    );
    assert!(
        (v[index(&c, "qpos.rooty")] + std::f32::consts::PI / 2.0).abs() < 1e-5,
        "wrapped"
    );
    assert_eq!(v[index(&c, "qvel.ffoot")], -50.0);
    assert_eq!(d.report.clamped, 2);

    let mut b = env("box_push");
    b.reset(2).unwrap();
    let q = index(&b, "qpos.box.quat");
    let mut s = b.state().to_vec();
    s[q..q + 4].copy_from_slice(&[2.0, 0.0, 0.0, 2.0]);
    s[index(&b, "qpos.box.x")] = 9.0;
    let d = b.encoder().decode(&s).unwrap();
    let quat = &d.target.values[q..q + 4];
    let h = std::f32::consts::FRAC_1_SQRT_2;
    assert!(
        (quat[0] - h).abs() < 1e-6 && (quat[3] - h).abs() < 1e-6,
        "{quat:?}"
    );
    assert_eq!(d.target.values[index(&b, "qpos.box.x")], 1.8);
    // the decoded target is a valid reset and the simulator takes the normalised quaternion
    b.reset_to(&d.target).unwrap();
    assert_eq!(b.state(), d.target.values.as_slice());
}

#[test]
fn reset_to_an_edited_state_continues_from_its_timestep_bit_for_bit() {
    let mut a = env("halfcheetah_2x3");
    a.reset(3).unwrap();
    for _ in 0..7 {
        a.step(&[0, 26]).unwrap();
    }
    let edited = state_with(&a, &[("qvel.rootx", 2.0), ("qpos.fshin", 0.4)]);
    reset_to(&mut a, &edited, 7);
    assert_eq!(a.timestep(), 7);
    assert_eq!(a.state(), edited.as_slice());
    let mut b = env("halfcheetah_2x3");
    b.reset(99).unwrap();
    reset_to(&mut b, &edited, 7);
    for k in 0..20 {
        let ra = a.step(&[k % 27, (5 * k) % 27]).unwrap();
        let rb = b.step(&[k % 27, (5 * k) % 27]).unwrap();
        assert_eq!(a.state(), b.state(), "step {k}");
        assert_eq!(a.obs(), b.obs(), "step {k}");
        assert_eq!(ra.reward, rb.reward);
    }
    assert_eq!(a.timestep(), 27);
}

/// Robots' positions, the box's, everything else at rest.
fn place(b: &mut MujocoEnv, robots: [(f32, f32); 3], box_xy: (f32, f32)) {
    b.reset(0).unwrap();
    let mut s = vec![0.0; b.spec().state_dim];
    for (i, (x, y)) in robots.iter().enumerate() {
        s[index(b, &format!("qpos.r{i}_x"))] = *x;
        s[index(b, &format!("qpos.r{i}_y"))] = *y;
    }
    s[index(b, "qpos.box.x")] = box_xy.0;
    s[index(b, "qpos.box.y")] = box_xy.1;
    s[index(b, "qpos.box.z")] = 0.15;
    s[index(b, "qpos.box.quat")] = 1.0;
    reset_to(b, &s, 0);
}

/// Action with bins (x, y) for a robot: 0 = -20 N, 1 = 0, 2 = +20 N.
fn push(x: usize, y: usize) -> usize {
    3 * x + y
}

#[test]
fn one_robot_cannot_move_the_box_two_can() {
    let mut b = env("box_push");
    let box_x = |b: &MujocoEnv| b.state()[index(b, "qpos.box.x")];
    place(&mut b, [(-0.36, 0.0), (1.5, -1.5), (-1.5, 1.5)], (0.0, 0.0));
    let start = box_x(&b);
    for _ in 0..20 {
        b.step(&[push(2, 1), push(1, 1), push(1, 1)]).unwrap();
    }
    let alone = box_x(&b) - start;
    assert!(alone.abs() < 0.02, "one robot moved the box by {alone}");

    place(
        &mut b,
        [(-0.31, 0.1), (-0.31, -0.1), (-1.5, 1.5)],
        (0.0, 0.0),
    );
    let start = box_x(&b);
    for _ in 0..20 {
        b.step(&[push(2, 1), push(2, 1), push(1, 1)]).unwrap();
    }
    let together = box_x(&b) - start;
    assert!(
        together > 0.2,
        "two robots moved the box by only {together}"
    );
}

#[test]
fn pushing_the_box_onto_the_goal_wins_with_progress_and_bonus() {
    let mut b = env("box_push");
    place(
        &mut b,
        [(0.19, 0.12), (0.19, -0.12), (-1.5, 1.5)],
        (0.55, 0.0),
    );
    let mut total = 0.0;
    let mut last = None;
    for _ in 0..40 {
        let r = b.step(&[push(2, 1), push(2, 1), push(1, 1)]).unwrap();
        total += r.reward;
        if r.done() {
            last = Some(r);
            break;
        }
    }
    let r = last.expect("the box should reach the goal");
    assert!(r.terminated && r.won && !r.truncated, "{r:?}");
    assert!(r.metrics.get("goal_distance").unwrap() <= 0.25);
    // progress 10/m over at least 0.1 m, plus the bonus
    assert!(total > 10.9, "return {total}");
    assert!(matches!(b.step(&[4, 4, 4]), Err(Error::EpisodeFinished)));
}

#[test]
fn cheetah_reward_is_forward_velocity_minus_control_cost() {
    let mut c = env("halfcheetah_2x3");
    c.reset(4).unwrap();
    let x = index(&c, "qpos.rootx");
    let dt = 0.05;
    let before = c.state()[x];
    let r = c.step(&[13, 13]).unwrap(); // zero torque
    let expected = (c.state()[x] - before) / dt;
    assert!(
        (r.reward - expected).abs() < 1e-3,
        "{} vs {expected}",
        r.reward
    );
    let before = c.state()[x];
    let r = c.step(&[0, 26]).unwrap(); // all six at |ctrl| = 1
    let expected = (c.state()[x] - before) / dt - 0.1 * 6.0;
    assert!(
        (r.reward - expected).abs() < 1e-3,
        "{} vs {expected}",
        r.reward
    );
}

#[test]
fn configs_parse_from_toml_and_reject_unknown_keys() {
    #[derive(serde::Deserialize)]
    struct Recipe {
        env: Box<dyn EnvConfig>,
    }
    let recipe: Recipe = toml::from_str(
        "[env]\nkind = \"mujoco\"\nscene = \"box_push\"\nepisode_limit = 30\nbins = 5\n",
    )
    .unwrap();
    let e = recipe.env.build(0).unwrap();
    assert_eq!(e.spec().episode_limit, 30);
    assert_eq!(e.spec().n_actions, 25);
    let err = toml::from_str::<Recipe>(
        "[env]\nkind = \"mujoco\"\nscene = \"box_push\"\nepsiode_limit = 3\n",
    )
    .err()
    .unwrap()
    .to_string();
    assert!(err.contains("epsiode_limit"), "{err}");
    let err = MujocoConfig::new("nope").make().unwrap_err().to_string();
    assert!(
        err.contains("box_push") && err.contains("halfcheetah_2x3"),
        "{err}"
    );
}

const SCENE_XML: &str = include_str!("../scenes/box_push.xml");
const SCENE_TOML: &str = include_str!("../scenes/box_push.toml");

#[test]
fn a_user_scene_loads_from_scenes_dir_and_bad_fields_are_named() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("box_push.xml"), SCENE_XML).unwrap();
    std::fs::write(
        dir.path().join("mine.toml"),
        SCENE_TOML.replace("name = \"box_push\"", "name = \"mine\""),
    )
    .unwrap();
    let config = MujocoConfig {
        scenes_dir: Some(dir.path().to_path_buf()),
        ..MujocoConfig::new("mine")
    };
    let mut e = config.make().unwrap();
    assert_eq!(e.spec().name, "mujoco/mine");
    e.reset(0).unwrap();
    e.step(&[0, 1, 2]).unwrap();

    let cases = [
        (
            "\"r1_fx\", \"r1_fy\"",
            "\"r1_fx\", \"r9_fy\"",
            "agents[1].actuators",
            "r9_fy",
        ),
        ("[joints.box]", "[joints.boxx]", "joints.boxx", "no joint"),
        (
            "\"rel:body:box\", \"qvel:box\", \"rel:site:goal\", \"rel:body:r0\"",
            "\"rel:body:box\", \"qvel:box\", \"rel:site:goa\", \"rel:body:r0\"",
            "agents[1].observe[6]",
            "goa",
        ),
        (
            "within = 0.25",
            "within = -1.0",
            "reward.success.within",
            "positive",
        ),
    ];
    for (from, to, field, detail) in cases {
        assert!(SCENE_TOML.contains(from), "{from}");
        let path = dir.path().join("bad.toml");
        std::fs::write(&path, SCENE_TOML.replacen(from, to, 1)).unwrap();
        let err = MujocoConfig::new(path.to_str().unwrap())
            .make()
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("bad.toml") && err.contains(field) && err.contains(detail),
            "{err}"
        );
    }
    // an unlimited slide joint without bounds
    let path = dir.path().join("unbounded.toml");
    std::fs::write(
        &path,
        SCENE_TOML.replace("mjcf = \"box_push.xml\"", "mjcf = \"free.xml\""),
    )
    .unwrap();
    std::fs::write(
        dir.path().join("free.xml"),
        SCENE_XML.replace(
            "<joint name=\"r0_x\" axis=\"1 0 0\"/>",
            "<joint name=\"r0_x\" axis=\"1 0 0\" limited=\"false\"/>",
        ),
    )
    .unwrap();
    let err = MujocoConfig::new(path.to_str().unwrap())
        .make()
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("joints.r0_x") && err.contains("unlimited"),
        "{err}"
    );
    // unknown keys in the description
    std::fs::write(&path, format!("colour = 1\n{SCENE_TOML}")).unwrap();
    let err = MujocoConfig::new(path.to_str().unwrap())
        .make()
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("unbounded.toml") && err.contains("colour"),
        "{err}"
    );
}

#[test]
fn bench_rows_cover_both_scenes() {
    let rows = iie_mujoco::bench::bench_rows(true).unwrap();
    let cases: Vec<(&str, &str)> = rows
        .iter()
        .map(|r| (r.case.as_str(), r.metric.as_str()))
        .collect();
    assert_eq!(
        cases,
        [
            ("box_push", "steps_per_s"),
            ("box_push", "reset_to_per_s"),
            ("halfcheetah_2x3", "steps_per_s"),
            ("halfcheetah_2x3", "reset_to_per_s")
        ]
    );
    assert!(rows
        .iter()
        .all(|r| r.bench == "mujoco" && r.value.is_finite() && r.value > 0.0));
}

#[test]
fn render_draws_every_robot_and_follows_the_cheetah() {
    let mut b = env("box_push");
    assert!(b.render_svg().is_none(), "nothing to draw before reset");
    b.reset(0).unwrap();
    let svg = b.render_svg().unwrap();
    assert!(svg.starts_with("<svg") && svg.ends_with("</svg>"));
    assert_eq!(
        svg.matches("<circle").count(),
        4,
        "three robots and the goal: {svg}"
    );
    assert!(svg.contains("<polygon"), "box and walls");
    let mut c = env("halfcheetah_2x3");
    c.reset(0).unwrap();
    let first = c.render_svg().unwrap();
    assert!(
        first.matches("<line").count() >= 8,
        "floor and capsules: {first}"
    );
    let edited = state_with(&c, &[("qpos.rootx", 30.0)]);
    reset_to(&mut c, &edited, 0);
    assert_eq!(c.render_svg().unwrap(), first, "the view follows the torso");
}
