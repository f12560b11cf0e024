//! Writes a few `render_svg` frames per shipped scene, for a look by eye:
//! `cargo run -p iie-mujoco --example svg_frames -- <dir>`.

use iie_framework::prelude::*;
use iie_mujoco::MujocoConfig;

fn main() -> anyhow::Result<()> {
    let dir = std::env::args().nth(1).unwrap_or_else(|| ".".into());
    for scene in ["box_push", "halfcheetah_2x3"] {
        let mut env = MujocoConfig::new(scene).make()?;
        env.reset(0)?;
        let n = env.spec().n_agents;
        for frame in 0..3 {
            let svg = env.render_svg().ok_or_else(|| anyhow::anyhow!("no svg"))?;
            std::fs::write(format!("{dir}/{scene}_{frame}.svg"), svg)?;
            for _ in 0..10 {
                env.step(&vec![frame % env.spec().n_actions; n])?;
            }
        }
    }
    Ok(())
}
