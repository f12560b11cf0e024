//! The SMAC layout of observations, global state and action masks, and the code that writes
//! them from the world into the env's preallocated buffers.
//!
//! Actions: 0 no-op (dead units only), 1 stop, 2-5 move north, south, east, west, then one
//! attack per enemy (healers: one heal per ally).

use iie_framework::spec::{FeatureKind, StateLayout};

use crate::encoder::DEAD_BELOW_HP;
use crate::map::MapSpec;
use crate::sim::{Unit, World};
use crate::units::UnitKind;

pub const NOOP: usize = 0;
pub const STOP: usize = 1;
pub const N_MOVES: usize = 4;
/// Actions before the first attack action.
pub const FIRST_TARGET: usize = 6;
/// Unit vectors of north, south, east, west.
pub const MOVE_DIRS: [(f32, f32); 4] = [(0.0, 1.0), (0.0, -1.0), (1.0, 0.0), (-1.0, 0.0)];
/// SMAC's fixed observation ranges.
pub const SIGHT_RANGE: f32 = 9.0;
pub const SHOOT_RANGE: f32 = 6.0;
/// SMACv2 raises melee attack range to this for the attack mask.
pub const MIN_SHOOT_RANGE_V2: f32 = 2.0;

/// Sizes and offsets of every feature group; scripted policies read observations through it.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    pub n_allies: usize,
    pub n_enemies: usize,
    pub n_actions: usize,
    /// Kinds with a one-hot slot (empty: no type features).
    pub types: Vec<UnitKind>,
    pub ally_shield: bool,
    pub enemy_shield: bool,
    /// SMACv2: own normalised position in the observation, real unit ranges.
    pub smacv2: bool,
    pub width: f32,
    pub height: f32,
    pub enemy_feats: usize,
    pub ally_feats: usize,
    pub own_feats: usize,
    pub obs_dim: usize,
    pub ally_state_feats: usize,
    pub enemy_state_feats: usize,
    /// `Some(episode_limit)` when the state ends with the timestep as a fraction of the limit
    /// (SMAC's `state_timestep_number`).
    pub state_timestep: Option<usize>,
    /// `Some(episode_limit)` when every agent's observation ends with the timestep as a
    /// fraction of the limit (SMAC's `obs_timestep_number`).
    pub obs_timestep: Option<usize>,
    pub state_dim: usize,
}

/// Where the timestep, as a fraction of the step limit, is appended: to the global state
/// (SMAC's `state_timestep_number`) and to each agent's observation (`obs_timestep_number`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TimestepFeatures {
    pub state: bool,
    pub obs: bool,
}

impl Layout {
    pub fn new(map: &MapSpec) -> Self {
        let (ally_shield, enemy_shield) = map.shields();
        let (na, ne) = (map.n_allies(), map.n_enemies());
        let bits = map.types.len();
        let (sa, se) = (usize::from(ally_shield), usize::from(enemy_shield));
        let smacv2 = map.is_procedural();
        let enemy_feats = 5 + se + bits;
        let ally_feats = 5 + sa + bits;
        let own_feats = 1 + sa + bits + if smacv2 { 2 } else { 0 };
        let n_actions = FIRST_TARGET + ne;
        let ally_state_feats = 4 + sa + bits;
        let enemy_state_feats = 3 + se + bits;
        Self {
            n_allies: na,
            n_enemies: ne,
            n_actions,
            types: map.types.clone(),
            ally_shield,
            enemy_shield,
            smacv2,
            width: map.width,
            height: map.height,
            enemy_feats,
            ally_feats,
            own_feats,
            obs_dim: N_MOVES + ne * enemy_feats + (na - 1) * ally_feats + own_feats,
            ally_state_feats,
            enemy_state_feats,
            state_timestep: None,
            obs_timestep: None,
            state_dim: na * ally_state_feats + ne * enemy_state_feats + na * n_actions,
        }
    }

    /// The same layout with the timestep appended to the state, as a fraction of
    /// `episode_limit` (SMAC's `state_timestep_number`).
    pub fn with_state_timestep(mut self, episode_limit: usize) -> Self {
        if self.state_timestep.is_none() {
            self.state_dim += 1;
        }
        self.state_timestep = Some(episode_limit);
        self
    }

    /// The same layout with the timestep appended to every agent's observation, as a fraction
    /// of `episode_limit` (SMAC's `obs_timestep_number`).
    pub fn with_obs_timestep(mut self, episode_limit: usize) -> Self {
        if self.obs_timestep.is_none() {
            self.obs_dim += 1;
        }
        self.obs_timestep = Some(episode_limit);
        self
    }

    /// The layout with the timestep features `features` asks for.
    pub fn with_timesteps(self, features: TimestepFeatures, episode_limit: usize) -> Self {
        let l = if features.state {
            self.with_state_timestep(episode_limit)
        } else {
            self
        };
        if features.obs {
            l.with_obs_timestep(episode_limit)
        } else {
            l
        }
    }

    /// The state's timestep feature at `timestep`, where the layout has one.
    pub fn timestep_feature(&self, timestep: usize) -> Option<f32> {
        self.state_timestep
            .map(|limit| fraction_of(timestep, limit))
    }

    /// The timestep a state's timestep feature stands for (0 without one), below the limit.
    pub fn timestep_of(&self, state: &[f32]) -> usize {
        match self.state_timestep {
            Some(limit) if limit > 0 => {
                let frac = state[self.state_dim - 1];
                let t = (frac * limit as f32).round();
                if t.is_finite() && t > 0.0 {
                    (t as usize).min(limit - 1)
                } else {
                    0
                }
            }
            _ => 0,
        }
    }

    pub fn type_index(&self, kind: UnitKind) -> Option<usize> {
        self.types.iter().position(|k| *k == kind)
    }

    /// Offset of enemy `e`'s features in an agent's observation.
    pub fn obs_enemy(&self, e: usize) -> usize {
        N_MOVES + e * self.enemy_feats
    }

    /// Offset of the `k`-th other ally (allies in order, skipping the observer).
    pub fn obs_ally(&self, k: usize) -> usize {
        N_MOVES + self.n_enemies * self.enemy_feats + k * self.ally_feats
    }

    pub fn obs_own(&self) -> usize {
        self.obs_ally(self.n_allies - 1)
    }

    pub fn state_ally(&self, i: usize) -> usize {
        i * self.ally_state_feats
    }

    pub fn state_enemy(&self, e: usize) -> usize {
        self.n_allies * self.ally_state_feats + e * self.enemy_state_feats
    }

    pub fn state_last_action(&self, i: usize) -> usize {
        self.state_enemy(self.n_enemies) + i * self.n_actions
    }

    /// The global state's feature groups, SMAC order.
    pub fn state_layout(&self) -> StateLayout {
        let unit = FeatureKind::Continuous {
            low: 0.0,
            high: 1.0,
        };
        let centred = FeatureKind::Continuous {
            low: -0.5,
            high: 0.5,
        };
        let one_hot = FeatureKind::OneHot { allow_none: true };
        let bits = self.types.len();
        let mut l = StateLayout::new();
        for i in 0..self.n_allies {
            l.push(format!("ally[{i}].health"), 1, unit);
            l.push(format!("ally[{i}].cooldown"), 1, unit);
            l.push(format!("ally[{i}].x"), 1, centred);
            l.push(format!("ally[{i}].y"), 1, centred);
            if self.ally_shield {
                l.push(format!("ally[{i}].shield"), 1, unit);
            }
            if bits > 0 {
                l.push(format!("ally[{i}].type"), bits, one_hot);
            }
        }
        for e in 0..self.n_enemies {
            l.push(format!("enemy[{e}].health"), 1, unit);
            l.push(format!("enemy[{e}].x"), 1, centred);
            l.push(format!("enemy[{e}].y"), 1, centred);
            if self.enemy_shield {
                l.push(format!("enemy[{e}].shield"), 1, unit);
            }
            if bits > 0 {
                l.push(format!("enemy[{e}].type"), bits, one_hot);
            }
        }
        for i in 0..self.n_allies {
            l.push(format!("last_action[{i}]"), self.n_actions, one_hot);
        }
        if self.state_timestep.is_some() {
            l.push("timestep".to_string(), 1, unit);
        }
        l
    }

    fn sight(&self, u: &Unit) -> f32 {
        if self.smacv2 {
            u.stats().sight
        } else {
            SIGHT_RANGE
        }
    }

    /// Centre distance under which `u` may be ordered to attack (or heal) `v`.
    fn shoot_range(&self, u: &Unit, v: &Unit) -> f32 {
        if self.smacv2 {
            u.reach(v, u.stats().range.max(MIN_SHOOT_RANGE_V2))
        } else {
            SHOOT_RANGE
        }
    }

    /// Whether agent `i` may take target action `FIRST_TARGET + k`.
    pub fn target_available(&self, world: &World, i: usize, k: usize) -> bool {
        let u = &world.units[i];
        let t = if u.kind.is_healer() {
            if k >= self.n_allies || k == i {
                return false;
            }
            let v = &world.units[k];
            let vs = v.stats();
            if !v.alive || v.kind.is_healer() || !vs.biological {
                return false;
            }
            v
        } else {
            let v = &world.units[self.n_allies + k];
            if !v.alive || !u.stats().can_hit(v.stats()) {
                return false;
            }
            v
        };
        let r = self.shoot_range(u, t);
        u.dist2(t) < r * r
    }

    /// Writes masks, observations and state from `world`. `last_actions[i]` is `usize::MAX`
    /// before an agent's first action; `timestep` is the episode's step count.
    pub fn write_views(
        &self,
        world: &World,
        last_actions: &[usize],
        timestep: usize,
        obs: &mut [f32],
        state: &mut [f32],
        avail: &mut [bool],
    ) {
        let timestep_feature = self.timestep_feature(timestep).unwrap_or(0.0);
        let na = self.n_allies;
        for i in 0..na {
            let mask = &mut avail[i * self.n_actions..(i + 1) * self.n_actions];
            mask.fill(false);
            let u = &world.units[i];
            if !u.alive {
                mask[NOOP] = true;
                continue;
            }
            mask[STOP] = true;
            for (m, (dx, dy)) in MOVE_DIRS.iter().enumerate() {
                let s = u.stats();
                mask[2 + m] = world.terrain.walkable(s, u.x + dx, u.y + dy);
            }
            for k in 0..self.n_enemies {
                mask[FIRST_TARGET + k] = self.target_available(world, i, k);
            }
        }
        obs.fill(0.0);
        for i in 0..na {
            let u = &world.units[i];
            let o = &mut obs[i * self.obs_dim..(i + 1) * self.obs_dim];
            // As SMAC, a dead agent's observation is zeros but for the timestep.
            if let Some(limit) = self.obs_timestep {
                o[self.obs_dim - 1] = fraction_of(timestep, limit);
            }
            if !u.alive {
                continue;
            }
            let mask = &avail[i * self.n_actions..(i + 1) * self.n_actions];
            for m in 0..N_MOVES {
                o[m] = f32::from(u8::from(mask[2 + m]));
            }
            let sight = self.sight(u);
            let healer = u.kind.is_healer();
            for e in 0..self.n_enemies {
                let v = &world.units[na + e];
                let off = self.obs_enemy(e);
                let attackable = !healer && mask[FIRST_TARGET + e];
                self.write_seen(u, v, sight, attackable, self.enemy_shield, &mut o[off..]);
            }
            for (k, j) in (0..na).filter(|&j| j != i).enumerate() {
                let off = self.obs_ally(k);
                self.write_seen(
                    u,
                    &world.units[j],
                    sight,
                    true,
                    self.ally_shield,
                    &mut o[off..],
                );
            }
            let mut off = self.obs_own();
            off += self.write_health(u, self.ally_shield, &mut o[off..]);
            if self.smacv2 {
                o[off] = u.x / self.width;
                o[off + 1] = u.y / self.height;
            }
        }
        self.write_state(&world.units, last_actions, timestep_feature, state);
    }

    /// One seen unit: [flag, dist, dx, dy, hp, (shield), type]; zeros when out of sight.
    fn write_seen(&self, u: &Unit, v: &Unit, sight: f32, flag: bool, shield: bool, o: &mut [f32]) {
        if !v.alive {
            return;
        }
        let (dx, dy) = (v.x - u.x, v.y - u.y);
        let d = (dx * dx + dy * dy).sqrt();
        if d >= sight {
            return;
        }
        o[0] = f32::from(u8::from(flag));
        o[1] = d / sight;
        o[2] = dx / sight;
        o[3] = dy / sight;
        self.write_health(v, shield, &mut o[4..]);
    }

    /// [hp, (shield), type one-hot]; returns how many features it wrote.
    fn write_health(&self, v: &Unit, shield: bool, o: &mut [f32]) -> usize {
        let s = v.stats();
        o[0] = shown_hp(v) / s.hp;
        let mut n = 1;
        if shield {
            o[1] = if s.shield > 0.0 {
                v.shield / s.shield
            } else {
                0.0
            };
            n += 1;
        }
        if let Some(t) = self.type_index(v.kind) {
            o[n + t] = 1.0;
        }
        n + self.types.len()
    }

    /// The global state: allies, enemies, last actions (dead units are all zeros), and with
    /// [`Self::state_timestep`] the timestep feature (`timestep_feature`; ignored without).
    pub fn write_state(
        &self,
        units: &[Unit],
        last_actions: &[usize],
        timestep_feature: f32,
        state: &mut [f32],
    ) {
        state.fill(0.0);
        if self.state_timestep.is_some() {
            state[self.state_dim - 1] = timestep_feature;
        }
        let (cx, cy) = (self.width / 2.0, self.height / 2.0);
        for (i, u) in units.iter().enumerate() {
            if !u.alive {
                continue;
            }
            let s = u.stats();
            let ally = i < self.n_allies;
            let mut off = if ally {
                self.state_ally(i)
            } else {
                self.state_enemy(i - self.n_allies)
            };
            state[off] = shown_hp(u) / s.hp;
            off += 1;
            if ally {
                state[off] = if s.max_energy > 0.0 {
                    u.energy / s.max_energy
                } else if s.cooldown > 0.0 {
                    (u.cooldown / s.cooldown).min(1.0)
                } else {
                    0.0
                };
                off += 1;
            }
            state[off] = (u.x - cx) / self.width;
            state[off + 1] = (u.y - cy) / self.height;
            off += 2;
            if (ally && self.ally_shield) || (!ally && self.enemy_shield) {
                state[off] = if s.shield > 0.0 {
                    u.shield / s.shield
                } else {
                    0.0
                };
                off += 1;
            }
            if let Some(t) = self.type_index(u.kind) {
                state[off + t] = 1.0;
            }
        }
        for (i, &a) in last_actions.iter().enumerate() {
            if a < self.n_actions {
                state[self.state_last_action(i) + a] = 1.0;
            }
        }
    }
}

/// `timestep / limit`, at most 1.
fn fraction_of(timestep: usize, limit: usize) -> f32 {
    (timestep as f32 / limit.max(1) as f32).min(1.0)
}

/// The hp a live unit shows in observations and state: at least [`DEAD_BELOW_HP`] (regeneration,
/// healing and shield remainders leave fractions below 1), because the encoder reads less as a
/// kill; the simulator itself keeps the exact value and kills at 0.
#[inline]
fn shown_hp(u: &Unit) -> f32 {
    u.hp.max(DEAD_BELOW_HP)
}
