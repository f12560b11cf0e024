//! A user scene written only as MJCF + TOML, with what the shipped scenes lack: a ball joint
//! (quaternion in the state), an unlimited spring-free hinge (wrapped), and an actuator with
//! activation dynamics (act in the state). It must pass the whole conformance suite.

use iie_framework::conformance::{run_all, Options};
use iie_framework::prelude::*;
use iie_mujoco::MujocoConfig;

const XML: &str = r#"<mujoco>
  <option timestep="0.005"/>
  <worldbody>
    <geom type="plane" size="2 2 0.1"/>
    <body name="pole" pos="0 0 1">
      <joint name="swing" type="hinge" axis="0 1 0" damping="0.05"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.5" size="0.04" mass="1"/>
      <body name="tip" pos="0 0 -0.5">
        <joint name="wrist" type="ball" damping="0.05"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" mass="0.3"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <general name="push" joint="swing" dyntype="filter" dynprm="0.05" ctrlrange="-1 1" gear="5" actlimited="true" actrange="-1 1"/>
    <motor name="twist" joint="swing" ctrlrange="-2 2"/>
  </actuator>
</mujoco>"#;

const TOML: &str = r#"
name = "pendulum"
mjcf = "pendulum.xml"
frame_skip = 4
episode_limit = 30
qvel_limit = 40.0
return_bounds = [-100.0, 100.0]

[reset]
qpos_noise = 0.5
qvel_noise = 0.5

[reward]
progress = { from = "body:tip", to = "body:pole", weight = 1.0 }

[[agents]]
name = "a"
actuators = ["push"]
bins = 5
observe = ["qpos:swing", "qvel:swing"]

[[agents]]
name = "b"
actuators = ["twist"]
observe = ["qpos:wrist", "qvel:wrist", "pos:body:tip"]
"#;

#[test]
fn a_scene_with_ball_joint_wrapped_hinge_and_activation_passes_conformance() {
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::write(dir.path().join("pendulum.xml"), XML).expect("write xml");
    let toml_path = dir.path().join("pendulum.toml");
    std::fs::write(&toml_path, TOML).expect("write toml");
    let config = MujocoConfig::new(toml_path.to_str().expect("utf-8 path"));
    let env = config.make().expect("the scene loads");
    let spec = env.spec();
    let groups: Vec<&str> = spec
        .state_layout
        .groups()
        .iter()
        .map(|g| g.name.as_str())
        .collect();
    assert_eq!(
        groups,
        [
            "qpos.swing",
            "qpos.wrist.quat",
            "qvel.swing",
            "qvel.wrist",
            "act.push"
        ]
    );
    assert_eq!((spec.n_actions, spec.obs_dim), (5, 10));
    // agent b has 3 actions; the rest of its mask is off
    assert_eq!(env.agent_avail(1), &[true, true, true, false, false]);

    let factory = || -> Result<Box<dyn ResettableMultiAgentEnv>> { Ok(Box::new(config.make()?)) };
    let report = run_all(&factory, &Options::default());
    assert!(report.passed(), "{report}");
}

/// Reset noise the sampler cannot draw from (non-finite or so wide that `[-w, w]` overflows)
/// is refused when the scene loads, naming the file and the field, instead of panicking at
/// the first reset.
#[test]
fn reset_noise_out_of_range_is_refused_naming_the_field() {
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::write(dir.path().join("pendulum.xml"), XML).expect("write xml");
    for (from, to, field) in [
        ("qpos_noise = 0.5", "qpos_noise = inf", "reset.qpos_noise"),
        ("qvel_noise = 0.5", "qvel_noise = 1e308", "reset.qvel_noise"),
        ("qvel_noise = 0.5", "qvel_noise = -1.0", "reset.qvel_noise"),
    ] {
        let toml_path = dir.path().join("pendulum.toml");
        std::fs::write(&toml_path, TOML.replace(from, to)).expect("write toml");
        let config = MujocoConfig::new(toml_path.to_str().expect("utf-8 path"));
        let err = config.make().expect_err(to).to_string();
        assert!(
            err.contains("pendulum.toml") && err.contains(field) && err.contains("0..=1e6"),
            "{to}: {err}"
        );
    }
}
