//! SMAC's rewards, scaled so the best possible episode returns 20.
//!
//! Dense: damage dealt to enemy hp and shields, +10 per enemy killed, +200 for a win; nothing
//! for own losses. Sparse (the IIE paper's setting): only the kill and win terms. Damage counts
//! only below each enemy's lowest hp + shield so far, so enemy healing and regeneration cannot be
//! farmed and the total never exceeds the scale.

use serde::{Deserialize, Serialize};

use crate::sim::World;

pub const KILL_REWARD: f32 = 10.0;
pub const WIN_REWARD: f32 = 200.0;
pub const MAX_RETURN: f32 = 20.0;

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RewardMode {
    #[default]
    Dense,
    Sparse,
}

/// The best possible episode return under `mode` against `enemies` (their full hp + shield):
/// 20 with the dense reward; with the sparse one only the kill and win terms, e.g. 12.6 on 3m.
/// The spec's return bounds, so IIE's 20 return-to-go levels span returns that can happen
/// (on sparse 3m, 1, 2 and 3 kills get levels 1, 2 and 20 instead of 1, 1 and 13).
pub fn max_return(mode: RewardMode, enemies: impl Iterator<Item = f32>) -> f32 {
    if mode == RewardMode::Dense {
        return MAX_RETURN;
    }
    let (mut n, mut hp) = (0usize, 0.0f32);
    for h in enemies {
        n += 1;
        hp += h;
    }
    let terms = KILL_REWARD * n as f32 + WIN_REWARD;
    terms * MAX_RETURN / (terms + hp)
}

#[derive(Debug, Clone, PartialEq)]
pub struct RewardTracker {
    pub mode: RewardMode,
    /// Per enemy: the lowest hp + shield seen (hidden state, restored by full snapshots).
    pub low_water: Vec<f32>,
    was_alive: Vec<bool>,
    scale: f32,
}

impl RewardTracker {
    pub fn new(mode: RewardMode, n_enemies: usize) -> Self {
        Self {
            mode,
            low_water: vec![0.0; n_enemies],
            was_alive: vec![false; n_enemies],
            scale: 1.0,
        }
    }

    /// Starts counting from the world's current enemies; `low_water` from a snapshot if given.
    pub fn restart(&mut self, world: &World, low_water: Option<&[f32]>) {
        let enemies = &world.units[world.n_allies..];
        let mut max_total = KILL_REWARD * enemies.len() as f32 + WIN_REWARD;
        for (e, u) in enemies.iter().enumerate() {
            let s = u.stats();
            max_total += s.hp + s.shield;
            self.was_alive[e] = u.alive;
            let now = u.hp + u.shield;
            self.low_water[e] = low_water.map_or(now, |l| l[e].clamp(0.0, now));
        }
        self.scale = MAX_RETURN / max_total;
    }

    /// The step's reward; updates the low-water marks. Returns (reward, enemies killed).
    pub fn step(&mut self, world: &World, won: bool) -> (f32, usize) {
        let enemies = &world.units[world.n_allies..];
        let mut damage = 0.0;
        let mut kills = 0;
        for (e, u) in enemies.iter().enumerate() {
            let now = if u.alive { u.hp + u.shield } else { 0.0 };
            if now < self.low_water[e] {
                damage += self.low_water[e] - now;
                self.low_water[e] = now;
            }
            if self.was_alive[e] && !u.alive {
                kills += 1;
            }
            self.was_alive[e] = u.alive;
        }
        let mut raw = KILL_REWARD * kills as f32 + if won { WIN_REWARD } else { 0.0 };
        if self.mode == RewardMode::Dense {
            raw += damage;
        }
        (raw * self.scale, kills)
    }
}
