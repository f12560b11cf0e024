//! Where an env step's time goes: raw `mj_step` x frame_skip against a full env step
//! (controls, projection onto the state vector, kinematics, observations, reward).
//! `cargo run --release -p iie-mujoco --example overhead`.

use std::time::Instant;

use iie_framework::prelude::*;
use iie_mujoco::MujocoConfig;
use mujoco_rs::prelude::MjData;

fn main() -> anyhow::Result<()> {
    for scene in ["box_push", "halfcheetah_2x3"] {
        let mut env = MujocoConfig::new(scene).make()?;
        let frame_skip = env.scene().description.frame_skip;
        let n = 20_000;
        env.reset(0)?;
        let mut data = MjData::new(env.scene().model.clone());
        data.ctrl_mut().fill(0.5);
        let start = Instant::now();
        for _ in 0..n * frame_skip {
            data.step();
        }
        let raw = start.elapsed().as_secs_f64() / n as f64;
        let actions = vec![1; env.spec().n_agents];
        let start = Instant::now();
        let mut seed = 0;
        for _ in 0..n {
            if env.step(&actions)?.done() {
                seed += 1;
                env.reset(seed)?;
            }
        }
        let full = start.elapsed().as_secs_f64() / n as f64;
        println!(
            "{scene}: {frame_skip} x mj_step {:.1} us, env step {:.1} us ({:.0}% overhead)",
            raw * 1e6,
            full * 1e6,
            (full / raw - 1.0) * 100.0
        );
    }
    Ok(())
}
