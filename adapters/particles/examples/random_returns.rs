//! Test return and success rate of uniformly random legal actions on a recipe's `[env]`, the
//! baseline a learner must beat:
//! `cargo run --release -p iie-particles --example random_returns [-- <recipe> <episodes>]`
//! (default `recipes/particles_spread_qmix.toml`, 100 episodes). Success is the env's `won` flag.

use anyhow::Context;
use iie_framework::prelude::*;

// Linked only so that the `particles` kind is registered with typetag.
extern crate iie_particles as _;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args
        .first()
        .map_or("recipes/particles_spread_qmix.toml", String::as_str);
    let episodes: u64 = args
        .get(1)
        .map_or(Ok(100), |s| s.parse())
        .context("episodes must be a whole number")?;
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {path}"))?;
    let recipe: toml::Table = toml::from_str(&text).with_context(|| format!("parsing {path}"))?;
    let env_table = recipe
        .get("env")
        .with_context(|| format!("{path}: no [env] table"))?
        .clone();
    let config: Box<dyn EnvConfig> = env_table
        .try_into()
        .with_context(|| format!("{path}: [env] is not a particles env"))?;
    let mut env = config.build(0)?;
    let mut policy = RandomPolicy::new(env.spec().n_actions, 0);
    let (mut total, mut total_sq, mut wins, mut steps) = (0.0f64, 0.0f64, 0usize, 0usize);
    for seed in 0..episodes {
        let episode = rollout(env.as_mut(), &mut policy, seed, false)?;
        let ret: f64 = episode.rewards.iter().map(|&r| f64::from(r)).sum();
        total += ret;
        total_sq += ret * ret;
        wins += usize::from(episode.won);
        steps += episode.rewards.len();
    }
    let n = episodes as f64;
    let mean = total / n;
    let sd = (total_sq / n - mean * mean).max(0.0).sqrt();
    println!(
        "{path}: random policy, {episodes} episodes: mean return {mean:.3} (sd {sd:.3}), \
         win rate {:.3}, mean length {:.1}",
        wins as f64 / n,
        steps as f64 / n
    );
    Ok(())
}
