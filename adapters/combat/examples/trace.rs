//! Prints a battle step by step: `cargo run -p iie-combat --example trace -- 3m focus 0`.

use iie_combat::policies::ScriptedPolicy;
use iie_combat::CombatConfig;
use iie_framework::prelude::*;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let map = args.get(1).map_or("3m", String::as_str);
    let tactic = args.get(2).map_or("focus", String::as_str);
    let seed: u64 = args.get(3).map_or(Ok(0), |s| s.parse())?;
    let mut env = CombatConfig::new(map).build_env()?;
    env.reset(seed)?;
    let mut policy = match tactic {
        "random" => ScriptedPolicy::random(&env, seed),
        "stand" => ScriptedPolicy::stand(&env),
        "kite" => ScriptedPolicy::kiting(&env),
        _ => ScriptedPolicy::focus_fire(&env),
    };
    let mut actions = vec![0; env.spec().n_agents];
    loop {
        policy.act(env.obs(), env.avail_actions(), false, &mut actions);
        let r = env.step(&actions)?;
        let units: Vec<String> = env
            .world()
            .units
            .iter()
            .map(|u| {
                format!(
                    "{}{}({:.1},{:.1} {:.0}/{:.0} t{})",
                    if u.enemy { "E" } else { "A" },
                    u.kind.name().chars().next().unwrap_or('?'),
                    u.x,
                    u.y,
                    u.hp,
                    u.shield,
                    u.target
                )
            })
            .collect();
        println!(
            "t{:3} a{:?} r{:.2} {}",
            env.timestep(),
            actions,
            r.reward,
            units.join(" ")
        );
        if r.done() {
            println!("won {}", r.won);
            break;
        }
    }
    Ok(())
}
