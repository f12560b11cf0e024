//! State vector <-> reset target. `decode` projects any state onto one the simulator can take:
//! clamp to the layout, snap one-hots, zero dead units, fix unit types (from the map, or from
//! the state's type features on procedural maps), keep units on the map and off terrain they
//! cannot stand on. The target's values are the projected state itself.
//!
//! A unit with less than [`DEAD_BELOW_HP`] (1 hp) in the state is dead: an imagined state
//! that predicts a marine at hp fraction 0.02 (0.9 hp) describes a kill, as the IIE paper's
//! reset kills units below their health level. Survivors keep at least 1 hp.
//!
//! Hidden variables (enemy cooldowns and energy, AI targets, time since damage, reward
//! low-water marks) are not in the SMAC state. Allied cooldowns and medivac energy are (as
//! fractions); enemy weapon cooldowns are drawn uniformly within each unit's cooldown from
//! the env's seeded rng ([`draw_enemy_cooldowns`]: the same state and seed give the same
//! reset), so a reset battle does not start with every enemy ready to fire at once; enemy
//! energy starts at the unit's start energy, targets at none. Time since damage is what the
//! state implies: a unit at full shields has not been hit for at least the shield delay (its
//! shields regrew), so its clock starts there and it regenerates at once, as in the unbroken
//! battle; any other unit may have been hit a moment ago and starts at 0. A full
//! snapshot (`CombatEnv::snapshot`) appends all of them after the state so `reset_to`
//! continues bit for bit; a snapshot's units die only at 0 hp, as in the simulator.

use std::sync::Arc;

use iie_framework::encoder::{project_to_layout, Decoded, ResetTarget, StateResetEncoder};
use iie_framework::error::DecodeError;
use iie_framework::spec::StateLayout;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::map::{MapSpec, Roster};
use crate::obs::{Layout, TimestepFeatures};
use crate::sim::Unit;
use crate::units::UnitKind;

/// A unit with less hp than this in a decoded state is dead.
pub const DEAD_BELOW_HP: f32 = 1.0;
/// Slack under [`DEAD_BELOW_HP`], so that a survivor raised to 1 hp, written back as a
/// fraction and decoded again, cannot round below the line (decode stays a projection).
const DEAD_MARGIN: f32 = 1e-3;
/// Shield points under the maximum that still count as full (float round trip of the fraction).
const SHIELD_FULL_SLACK: f32 = 1e-3;

/// Hidden values per unit in a snapshot: x, y, hp, shield, cooldown, energy, since_damage,
/// target, attacker, low_water.
pub const HIDDEN_PER_UNIT: usize = 10;

/// Everything fixed about an env: the map, the layout, the state layout.
#[derive(Debug)]
pub struct Scenario {
    pub map: MapSpec,
    pub layout: Layout,
    pub state_layout: StateLayout,
}

impl Scenario {
    pub fn new(map: MapSpec) -> Self {
        Self::with_layout(Layout::new(&map), map)
    }

    /// With the timestep appended to the state and / or the observations (SMAC's
    /// `state_timestep_number` and `obs_timestep_number`).
    pub fn with_timesteps(map: MapSpec, features: TimestepFeatures, episode_limit: usize) -> Self {
        Self::with_layout(
            Layout::new(&map).with_timesteps(features, episode_limit),
            map,
        )
    }

    fn with_layout(layout: Layout, map: MapSpec) -> Self {
        let state_layout = layout.state_layout();
        Self {
            map,
            layout,
            state_layout,
        }
    }

    pub fn n_units(&self) -> usize {
        self.layout.n_allies + self.layout.n_enemies
    }

    pub fn hidden_len(&self) -> usize {
        self.n_units() * HIDDEN_PER_UNIT
    }
}

#[derive(Debug, Clone)]
pub struct CombatEncoder {
    scenario: Arc<Scenario>,
}

impl CombatEncoder {
    pub fn new(scenario: Arc<Scenario>) -> Self {
        Self { scenario }
    }

    /// The kind in unit slot `i` (allies first), given its type features.
    fn kind_of(&self, i: usize, type_features: &[f32]) -> UnitKind {
        let sc = &self.scenario;
        let na = sc.layout.n_allies;
        match &sc.map.roster {
            Roster::Fixed { allies, enemies } => {
                if i < na {
                    allies[i]
                } else {
                    enemies[i - na]
                }
            }
            Roster::Procedural(_) => {
                let best = type_features
                    .iter()
                    .enumerate()
                    .fold(
                        (0, f32::NEG_INFINITY),
                        |acc, (k, &v)| {
                            if v > acc.1 {
                                (k, v)
                            } else {
                                acc
                            }
                        },
                    )
                    .0;
                sc.layout.types[best]
            }
        }
    }

    /// The units and last actions a layout-projected state describes; units with less than
    /// `dead_below` hp are dead (0: only hp fraction 0 is).
    pub fn units_from_state(&self, v: &[f32], dead_below: f32) -> (Vec<Unit>, Vec<usize>) {
        let sc = &self.scenario;
        let l = &sc.layout;
        let bits = l.types.len();
        let (w, h) = (l.width, l.height);
        let mut units = Vec::with_capacity(sc.n_units());
        for i in 0..sc.n_units() {
            let ally = i < l.n_allies;
            let (off, shield_slot) = if ally {
                (l.state_ally(i), l.ally_shield)
            } else {
                (l.state_enemy(i - l.n_allies), l.enemy_shield)
            };
            let pos = off + if ally { 2 } else { 1 };
            let type_off = pos + 2 + usize::from(shield_slot);
            let kind = self.kind_of(i, &v[type_off..type_off + bits]);
            let s = kind.stats();
            let hp_frac = v[off];
            let hp = hp_frac * s.hp;
            if hp_frac <= 0.0 || hp < dead_below - DEAD_MARGIN {
                units.push(Unit::dead(kind, !ally));
                continue;
            }
            let x = (v[pos] * w + w / 2.0).clamp(s.radius, w - s.radius);
            let y = (v[pos + 1] * h + h / 2.0).clamp(s.radius, h - s.radius);
            let (x, y) = sc.map.terrain.nearest_walkable(s, x, y);
            let mut u = Unit::new(kind, !ally, x, y);
            u.hp = hp.max(dead_below).max(f32::MIN_POSITIVE);
            u.shield = if shield_slot {
                v[pos + 2] * s.shield
            } else {
                0.0
            };
            u.since_damage = if shield_slot && u.shield >= s.shield - SHIELD_FULL_SLACK {
                crate::sim::SHIELD_DELAY
            } else {
                0.0
            };
            if ally {
                let cd = v[off + 1];
                if s.max_energy > 0.0 {
                    u.energy = cd * s.max_energy;
                } else {
                    u.cooldown = cd * s.cooldown;
                }
            }
            units.push(u);
        }
        let last = (0..l.n_allies)
            .map(|i| {
                let o = l.state_last_action(i);
                v[o..o + l.n_actions]
                    .iter()
                    .position(|&x| x >= 0.5)
                    .unwrap_or(usize::MAX)
            })
            .collect();
        (units, last)
    }
}

impl CombatEncoder {
    /// `decode` with units below `dead_below` hp dead ([`DEAD_BELOW_HP`] for any state; 0
    /// for the state part of the env's own snapshot, whose hp the hidden values carry).
    pub fn decode_with(&self, state: &[f32], dead_below: f32) -> Result<Decoded, DecodeError> {
        let sc = &self.scenario;
        let (projected, mut report) = project_to_layout(&sc.state_layout, state)?;
        let (units, last) = self.units_from_state(&projected, dead_below);
        let mut values = vec![0.0; projected.len()];
        // The timestep feature snaps to a step the env can start at (below the limit).
        let timestep = sc.layout.timestep_of(&projected);
        let timestep_feature = sc.layout.timestep_feature(timestep).unwrap_or(0.0);
        sc.layout
            .write_state(&units, &last, timestep_feature, &mut values);
        // Count and measure what the unit-level projection changed on top of the layout's.
        report.snapped += projected
            .iter()
            .zip(&values)
            .filter(|(a, b)| a != b)
            .count();
        let (low, high) = sc.state_layout.bounds();
        let (mut sq, mut max_abs) = (0.0f64, 0.0f32);
        for i in 0..state.len() {
            let original = if state[i].is_infinite() {
                state[i].clamp(low[i], high[i])
            } else {
                state[i]
            };
            let d = (original - values[i]).abs();
            max_abs = max_abs.max(d);
            sq += f64::from(d) * f64::from(d);
        }
        report.distance = sq.sqrt() as f32;
        report.max_abs = max_abs;
        Ok(Decoded {
            target: ResetTarget { timestep, values },
            report,
        })
    }
}

impl StateResetEncoder for CombatEncoder {
    fn decode(&self, state: &[f32]) -> Result<Decoded, DecodeError> {
        self.decode_with(state, DEAD_BELOW_HP)
    }

    fn encode(&self, target: &ResetTarget) -> Vec<f32> {
        let n = self.scenario.state_layout.len().min(target.values.len());
        target.values[..n].to_vec()
    }
}

/// Gives every live enemy a weapon cooldown drawn uniformly in [0, its cooldown): the SMAC
/// state holds only the allies' cooldowns, and a battle caught mid-fight has weapons at every
/// point of their cycle (0 for all of them would hand the enemy a free first volley).
pub fn draw_enemy_cooldowns(units: &mut [Unit], n_allies: usize, rng: &mut ChaCha8Rng) {
    for u in units[n_allies..].iter_mut().filter(|u| u.alive) {
        let full = u.stats().cooldown;
        u.cooldown = if full > 0.0 {
            rng.random_range(0.0..full)
        } else {
            0.0
        };
    }
}

/// Writes the hidden values of `units` (and reward low-water marks) after a state.
pub fn write_hidden(units: &[Unit], n_allies: usize, low_water: &[f32], out: &mut Vec<f32>) {
    for (i, u) in units.iter().enumerate() {
        let low = if i >= n_allies {
            low_water[i - n_allies]
        } else {
            0.0
        };
        out.extend_from_slice(&[
            u.x,
            u.y,
            u.hp,
            u.shield,
            u.cooldown,
            u.energy,
            u.since_damage,
            u.target as f32,
            u.attacker as f32,
            low,
        ]);
    }
}

/// Overwrites live units' hidden values from a snapshot, clamped to what is valid; returns
/// the enemies' low-water marks.
pub fn apply_hidden(
    units: &mut [Unit],
    n_allies: usize,
    hidden: &[f32],
    map: &MapSpec,
) -> Result<Vec<f32>, String> {
    if let Some(i) = hidden.iter().position(|v| !v.is_finite()) {
        return Err(format!("hidden value {i} is {}", hidden[i]));
    }
    let n = units.len();
    let mut low_water = Vec::with_capacity(n - n_allies);
    for (i, u) in units.iter_mut().enumerate() {
        let hv = &hidden[i * HIDDEN_PER_UNIT..(i + 1) * HIDDEN_PER_UNIT];
        let s = u.stats();
        let index = |v: f32| {
            let k = v.round();
            if k >= 0.0 && (k as usize) < n {
                k as i32
            } else {
                -1
            }
        };
        if u.alive {
            let x = hv[0].clamp(s.radius, map.width - s.radius);
            let y = hv[1].clamp(s.radius, map.height - s.radius);
            (u.x, u.y) = map.terrain.nearest_walkable(s, x, y);
            u.hp = hv[2].clamp(f32::MIN_POSITIVE, s.hp);
            u.shield = hv[3].clamp(0.0, s.shield);
            u.cooldown = hv[4].clamp(0.0, s.cooldown.max(crate::sim::MOVE_SETUP));
            u.energy = hv[5].clamp(0.0, s.max_energy);
            u.since_damage = hv[6].clamp(0.0, crate::sim::SHIELD_DELAY);
            u.target = index(hv[7]);
            u.attacker = index(hv[8]);
        } else {
            (u.x, u.y) = (hv[0], hv[1]);
        }
        if i >= n_allies {
            low_water.push(hv[9].max(0.0));
        }
    }
    Ok(low_water)
}
