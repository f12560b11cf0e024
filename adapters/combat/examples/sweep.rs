//! Win rates of scripted tactics: `cargo run --release -p iie-combat --example sweep -- 2m_vs_1z`.

use iie_combat::policies::{ScriptedPolicy, Tactic};
use iie_combat::CombatConfig;
use iie_framework::prelude::*;

fn main() -> anyhow::Result<()> {
    let map = std::env::args().nth(1).unwrap_or_else(|| "2m_vs_1z".into());
    let mut env = CombatConfig::new(&map).build_env()?;
    let tactics = [
        ("random", Tactic::Random),
        ("stand", Tactic::Stand),
        ("focus", Tactic::FocusFire),
        ("kite2", Tactic::Kite { danger: 2.0 }),
        ("kite1.6", Tactic::Kite { danger: 1.6 }),
        ("kite2.5", Tactic::Kite { danger: 2.5 }),
    ];
    for (name, tactic) in tactics {
        let (mut wins, mut ret) = (0, 0.0);
        let n = 100;
        for seed in 0..n {
            let mut p = ScriptedPolicy::new(&env, tactic, seed);
            let ep = rollout(&mut env, &mut p, seed, false)?;
            wins += usize::from(ep.won);
            ret += ep.episode_return();
        }
        println!(
            "{map} {name}: win {:.2} return {:.2}",
            wins as f64 / n as f64,
            ret / n as f32
        );
    }
    Ok(())
}
