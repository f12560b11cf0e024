//! A hand-written box_push controller, to show what a good joint policy reaches (random legal
//! actions score about 0): each robot takes a slot behind the box on the box-goal line, then
//! all push through it. `cargo run --release -p iie-mujoco --example scripted_push [-- <episodes>]`.

use iie_framework::prelude::*;
use iie_mujoco::{MujocoConfig, MujocoEnv};

const SLOTS: [f64; 3] = [-0.22, 0.0, 0.22];

fn bin(d: f64) -> usize {
    if d > 0.03 {
        2
    } else if d < -0.03 {
        0
    } else {
        1
    }
}

fn actions(env: &MujocoEnv) -> Vec<usize> {
    let data = env.data();
    let at = |g: &str| {
        let layout = &env.spec().state_layout;
        f64::from(env.state()[layout.group(g).map_or(0, |g| g.start)])
    };
    let goal = data.site_xpos()[0];
    let (bx, by) = (at("qpos.box.x"), at("qpos.box.y"));
    let (ux, uy) = (goal[0] - bx, goal[1] - by);
    let norm = ux.hypot(uy).max(1e-9);
    let (ux, uy) = (ux / norm, uy / norm);
    (0..3)
        .map(|i| {
            let (rx, ry) = (at(&format!("qpos.r{i}_x")), at(&format!("qpos.r{i}_y")));
            // the slot: just behind the box's back face, offset sideways
            let (sx, sy) = (
                bx - ux * 0.37 - uy * SLOTS[i],
                by - uy * 0.37 + ux * SLOTS[i],
            );
            let (dx, dy) = (sx - rx, sy - ry);
            let behind = (rx - bx) * ux + (ry - by) * uy < -0.3;
            let (tx, ty) = if behind && dx.hypot(dy) < 0.12 {
                (ux + dx, uy + dy) // in the slot: push toward the goal, keep the slot
            } else {
                (dx, dy)
            };
            3 * bin(tx) + bin(ty)
        })
        .collect()
}

fn main() -> anyhow::Result<()> {
    let episodes: u64 = std::env::args().nth(1).map_or(Ok(100), |s| s.parse())?;
    let mut env = MujocoConfig::new("box_push").make()?;
    let (mut total, mut wins, mut steps) = (0.0f64, 0, 0);
    for seed in 0..episodes {
        env.reset(seed)?;
        loop {
            let r = env.step(&actions(&env))?;
            total += f64::from(r.reward);
            steps += 1;
            if r.done() {
                wins += usize::from(r.won);
                break;
            }
        }
    }
    let n = episodes as f64;
    println!(
        "box_push: scripted policy, {episodes} episodes: mean return {:.3}, win rate {:.3}, mean length {:.1}",
        total / n,
        wins as f64 / n,
        steps as f64 / n
    );
    Ok(())
}
