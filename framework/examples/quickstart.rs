//! The conformance report and a random-policy episode on the reference env, written to
//! `runs/quickstart/`: what `make run` shows until a learner is wired in.

use std::fs;
use std::path::Path;

use iie_framework::conformance::{run_all, Options};
use iie_framework::prelude::*;
use iie_framework::reference::{PredatorPrey, PredatorPreyConfig};
use iie_framework::replay_html::html_player;

fn main() -> anyhow::Result<()> {
    let config = PredatorPreyConfig::default();
    let factory = || -> Result<Box<dyn ResettableMultiAgentEnv>> {
        Ok(Box::new(PredatorPrey::new(config.clone())?))
    };
    let report = run_all(&factory, &Options::default());
    println!("{report}");

    let mut env = factory()?;
    let mut policy = RandomPolicy::new(env.spec().n_actions, 0);
    env.reset(0)?;
    policy.begin_episode(env.spec().n_agents);
    let mut frames = vec![env.render_svg().unwrap_or_default()];
    let mut captions = vec![String::new()];
    let mut actions = vec![0; env.spec().n_agents];
    let mut total = 0.0;
    loop {
        policy.act(env.obs(), env.avail_actions(), true, &mut actions);
        let r = env.step(&actions)?;
        total += r.reward;
        frames.push(env.render_svg().unwrap_or_default());
        captions.push(format!(
            "actions {actions:?} reward {} return {total}",
            r.reward
        ));
        if r.done() {
            println!(
                "random episode: {} steps, return {total}, won {}",
                env.timestep(),
                r.won
            );
            break;
        }
    }
    let dir = Path::new("runs/quickstart");
    fs::create_dir_all(dir)?;
    fs::write(dir.join("conformance.txt"), report.to_string())?;
    fs::write(
        dir.join("random_episode.html"),
        html_player(&env.spec().name, &frames, &captions),
    )?;
    println!(
        "wrote {}/conformance.txt and random_episode.html",
        dir.display()
    );
    if !report.passed() {
        anyhow::bail!("the reference env failed conformance");
    }
    Ok(())
}
