//! Returns and win rates of uniformly random legal actions, the baseline a learner must beat:
//! `cargo run --release -p iie-mujoco --example random_returns [-- <scene> <episodes> [<action>]]`;
//! with `<action>` every agent always takes that action instead (a scripted reference).

use iie_framework::prelude::*;
use iie_mujoco::MujocoConfig;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let scene = args.first().map_or("box_push", String::as_str);
    let episodes: u64 = args.get(1).map_or(Ok(100), |s| s.parse())?;
    let constant: Option<usize> = args.get(2).map(|s| s.parse()).transpose()?;
    let mut env = MujocoConfig::new(scene).make()?;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let (mut total, mut wins) = (0.0f64, 0);
    let mut actions = Vec::new();
    for seed in 0..episodes {
        env.reset(seed)?;
        loop {
            actions.clear();
            actions.extend((0..env.spec().n_agents).map(|a| {
                constant.unwrap_or_else(|| sample_available(env.agent_avail(a), &mut rng))
            }));
            let r = env.step(&actions)?;
            total += f64::from(r.reward);
            if r.done() {
                wins += usize::from(r.won);
                break;
            }
        }
    }
    println!(
        "{scene}: {} policy, {episodes} episodes: mean return {:.3}, win rate {:.3}",
        constant.map_or("random".to_string(), |a| format!("constant action {a}")),
        total / episodes as f64,
        wins as f64 / episodes as f64
    );
    Ok(())
}
