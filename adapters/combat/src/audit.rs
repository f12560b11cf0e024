//! Behaviour audit: how scripted tactics fare on a map over many seeds (win rate, episode
//! length, dense return, enemies killed, allies lost). `examples/audit.rs` prints it for every
//! fixed map; `tests/fidelity.rs` asserts on it.

use iie_framework::env::ResettableMultiAgentEnv;
use iie_framework::error::Result;
use iie_framework::runner::Policy;

use crate::config::CombatConfig;
use crate::policies::{ScriptedPolicy, Tactic};

/// Means over the seeds of one (map, tactic) pair.
#[derive(Debug, Clone, PartialEq)]
pub struct AuditRow {
    pub map: String,
    pub tactic: &'static str,
    pub episodes: usize,
    pub win_rate: f64,
    pub length: f64,
    /// Dense return (SMAC's reward, at most 20), whatever reward the map runs with.
    pub dense_return: f64,
    pub enemies_killed: f64,
    pub allies_lost: f64,
    pub n_allies: usize,
    pub n_enemies: usize,
}

/// The tactics the audit reports, with the names it prints.
pub const AUDIT_TACTICS: [(&str, Tactic); 3] = [
    ("random", Tactic::Random),
    ("stand", Tactic::Stand),
    ("focus_fire", Tactic::FocusFire),
];

/// Plays `map` with `tactic` on seeds `0..episodes` (policy seeded like the env, so random
/// play differs per episode) and averages.
pub fn audit(map: &str, name: &'static str, tactic: Tactic, episodes: u64) -> Result<AuditRow> {
    let mut env = CombatConfig::new(map).build_env()?;
    let (n_allies, n_enemies) = (env.layout().n_allies, env.layout().n_enemies);
    let mut actions = vec![0; n_allies];
    let (mut wins, mut length, mut ret, mut killed, mut lost) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for seed in 0..episodes {
        let mut policy = ScriptedPolicy::new(&env, tactic, seed);
        env.reset(seed)?;
        policy.begin_episode(n_allies);
        loop {
            policy.act(env.obs(), env.avail_actions(), false, &mut actions);
            let r = env.step(&actions)?;
            ret += f64::from(r.reward);
            if r.done() {
                wins += f64::from(u8::from(r.won));
                length += env.timestep() as f64;
                killed += r.metrics.get("dead_enemies").unwrap_or(0.0);
                lost += r.metrics.get("dead_allies").unwrap_or(0.0);
                break;
            }
        }
    }
    let n = episodes.max(1) as f64;
    Ok(AuditRow {
        map: map.to_string(),
        tactic: name,
        episodes: episodes as usize,
        win_rate: wins / n,
        length: length / n,
        dense_return: ret / n,
        enemies_killed: killed / n,
        allies_lost: lost / n,
        n_allies,
        n_enemies,
    })
}

impl AuditRow {
    /// Markdown table header matching [`AuditRow::markdown`].
    pub const HEADER: &'static str = "| map | tactic | win rate | length | dense return | \
        enemies killed | allies lost |\n|---|---|---|---|---|---|---|";

    pub fn markdown(&self) -> String {
        format!(
            "| {} | {} | {:.2} | {:.1} | {:.2} | {:.2} / {} | {:.2} / {} |",
            self.map,
            self.tactic,
            self.win_rate,
            self.length,
            self.dense_return,
            self.enemies_killed,
            self.n_enemies,
            self.allies_lost,
            self.n_allies
        )
    }

    /// One JSON object (map names are plain identifiers: no escaping needed beyond quotes).
    pub fn json(&self) -> String {
        format!(
            "{{\"map\":{:?},\"tactic\":{:?},\"episodes\":{},\"win_rate\":{:.4},\"length\":{:.2},\
             \"dense_return\":{:.4},\"enemies_killed\":{:.3},\"allies_lost\":{:.3},\
             \"n_allies\":{},\"n_enemies\":{}}}",
            self.map,
            self.tactic,
            self.episodes,
            self.win_rate,
            self.length,
            self.dense_return,
            self.enemies_killed,
            self.allies_lost,
            self.n_allies,
            self.n_enemies
        )
    }
}
