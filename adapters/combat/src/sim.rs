//! The battle itself: units, orders and one game tick (1/16 s). A tick decides every unit's
//! intent from the tick's starting state, then resolves attacks and heals, then movement and
//! unit-unit separation, then deaths, cooldowns and regeneration. Nothing here allocates.

use std::sync::Arc;

use crate::nav::{Mobility, NavGrid};
use crate::terrain::Terrain;
use crate::units::{UnitKind, UnitStats};

/// Game ticks per second.
pub const TICKS_PER_SECOND: f32 = 16.0;
pub const DT: f32 = 1.0 / TICKS_PER_SECOND;
/// Ticks per environment step (SMAC's `step_mul`).
pub const TICKS_PER_STEP: usize = 8;
/// Distance a move action targets (SMAC's `move_amount`).
pub const MOVE_AMOUNT: f32 = 2.0;
/// Shields regenerate after this long without damage.
pub const SHIELD_DELAY: f32 = 10.0;
pub const SHIELD_REGEN: f32 = 2.0;
/// A unit that walked must stand this long before it can fire (turning and weapon setup): the
/// defender's edge, and what makes stutter-step kiting pay.
pub const MOVE_SETUP: f32 = 2.0 * DT;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unit {
    pub kind: UnitKind,
    pub enemy: bool,
    pub x: f32,
    pub y: f32,
    pub hp: f32,
    pub shield: f32,
    /// Seconds until the weapon is ready.
    pub cooldown: f32,
    pub energy: f32,
    /// Seconds since last damaged, capped at [`SHIELD_DELAY`].
    pub since_damage: f32,
    /// The built-in AI's current target (-1: none).
    pub target: i32,
    /// Who last damaged this unit (-1: nobody).
    pub attacker: i32,
    pub alive: bool,
}

impl Unit {
    pub fn new(kind: UnitKind, enemy: bool, x: f32, y: f32) -> Self {
        let s = kind.stats();
        Self {
            kind,
            enemy,
            x,
            y,
            hp: s.hp,
            shield: s.shield,
            cooldown: 0.0,
            energy: s.start_energy,
            since_damage: SHIELD_DELAY,
            target: -1,
            attacker: -1,
            alive: true,
        }
    }

    /// A dead unit: zero everything, keep the kind and team.
    pub fn dead(kind: UnitKind, enemy: bool) -> Self {
        Self {
            hp: 0.0,
            shield: 0.0,
            energy: 0.0,
            since_damage: 0.0,
            alive: false,
            ..Self::new(kind, enemy, 0.0, 0.0)
        }
    }

    #[inline]
    pub fn stats(&self) -> &'static UnitStats {
        self.kind.stats()
    }

    #[inline]
    pub fn dist2(&self, other: &Unit) -> f32 {
        let (dx, dy) = (other.x - self.x, other.y - self.y);
        dx * dx + dy * dy
    }

    /// Centre distance below which `self` reaches `other` with a reach of `range`.
    #[inline]
    pub fn reach(&self, other: &Unit, range: f32) -> f32 {
        range + self.stats().radius + other.stats().radius
    }
}

/// What an agent was told to do this step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Order {
    Idle,
    Move { x: f32, y: f32 },
    Attack(usize),
    Heal(usize),
}

/// One unit's decision for one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Intent {
    pub goal: Option<(f32, f32)>,
    pub strike: i32,
    pub heal: i32,
}

impl Intent {
    pub const NONE: Intent = Intent {
        goal: None,
        strike: -1,
        heal: -1,
    };
    pub fn goal(x: f32, y: f32) -> Self {
        Self {
            goal: Some((x, y)),
            ..Self::NONE
        }
    }
}

/// What target searches and separation read of a unit, packed small and refreshed each tick
/// (the hot loops stay in cache instead of walking whole `Unit`s and the stats table). 16
/// bytes, so a copy is one load; the team is the index range (`World::team`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct Body {
    pub x: f32,
    pub y: f32,
    pub radius: f32,
    pub alive: bool,
    pub air: bool,
    pub healer: bool,
    pub mobile: bool,
}

// The packing the comment above promises.
const _: () = assert!(std::mem::size_of::<Body>() == 16);

/// An attack or heal this step, for rendering: (from, to, is_heal).
pub type Strike = (u16, u16, bool);

#[derive(Debug, Clone)]
pub struct World {
    /// Allies (the agents) first, then enemies.
    pub units: Vec<Unit>,
    pub n_allies: usize,
    pub orders: Vec<Order>,
    pub(crate) intents: Vec<Intent>,
    pub terrain: Terrain,
    pub(crate) nav: Option<Arc<NavGrid>>,
    /// Where the built-in AI attack-moves to when it has no target.
    pub ai_goal: (f32, f32),
    /// Recompute `ai_goal` as the allies' centroid every step (procedural scenarios).
    pub ai_goal_follows_allies: bool,
    pub strikes: Vec<Strike>,
    pub(crate) bodies: Vec<Body>,
    /// The unit type each body's type-derived fields were filled from.
    pub(crate) body_kinds: Vec<Option<UnitKind>>,
    /// Unit indices sorted by (x, index), for the separation sweep (kept between ticks: nearly
    /// sorted). Each entry packs x's order-preserving bits above the index, see `sweep_key`.
    pub(crate) sweep: Vec<u64>,
    /// The largest radius of the current units (of any type change): the sweep's reach.
    pub(crate) max_radius: f32,
}

impl World {
    pub fn new(terrain: Terrain, n_units: usize, n_allies: usize, ai_goal: (f32, f32)) -> Self {
        let nav = (!terrain.is_open()).then(|| NavGrid::shared(&terrain));
        Self {
            units: Vec::with_capacity(n_units),
            n_allies,
            orders: vec![Order::Idle; n_units],
            intents: vec![Intent::NONE; n_units],
            terrain,
            nav,
            ai_goal,
            ai_goal_follows_allies: false,
            strikes: Vec::with_capacity(n_units * (TICKS_PER_STEP + 1)),
            bodies: Vec::with_capacity(n_units),
            body_kinds: Vec::with_capacity(n_units),
            sweep: Vec::with_capacity(n_units),
            max_radius: 0.0,
        }
    }

    /// Indices of one team's units: the allies (`enemy` false) come first, then the enemies.
    #[inline]
    pub fn team(&self, enemy: bool) -> std::ops::Range<usize> {
        if enemy {
            self.n_allies..self.units.len()
        } else {
            0..self.n_allies
        }
    }

    #[inline]
    pub fn hostile(&self, a: usize, b: usize) -> bool {
        self.units[a].enemy != self.units[b].enemy
    }

    /// The point to head for on the way to `goal` (around terrain if there is any).
    #[inline]
    pub(crate) fn waypoint(&self, i: usize, goal: (f32, f32)) -> (f32, f32) {
        match &self.nav {
            Some(nav) => {
                let u = &self.units[i];
                nav.waypoint(Mobility::of(u.stats()), (u.x, u.y), goal)
            }
            None => goal,
        }
    }

    /// Plays one environment step (8 ticks) under the current orders.
    pub fn step(&mut self) {
        self.strikes.clear();
        if self.ai_goal_follows_allies {
            let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
            for u in self.units[..self.n_allies].iter().filter(|u| u.alive) {
                sx += u.x;
                sy += u.y;
                n += 1.0;
            }
            if n > 0.0 {
                self.ai_goal = (sx / n, sy / n);
            }
        }
        for _ in 0..TICKS_PER_STEP {
            self.tick();
        }
    }

    fn refresh_bodies(&mut self) {
        let n = self.units.len();
        if self.bodies.len() != n {
            self.bodies.resize(n, Body::default());
            self.body_kinds.clear();
        }
        self.body_kinds.resize(n, None);
        // What follows from the unit type is refreshed only when a type changes (a reset to
        // a procedural map's new teams); positions and deaths every tick.
        let mut retyped = false;
        let cached = self.bodies.iter_mut().zip(&mut self.body_kinds);
        for ((b, kind), u) in cached.zip(&self.units) {
            if *kind != Some(u.kind) {
                let s = u.stats();
                b.radius = s.radius;
                b.air = s.air;
                b.healer = u.kind.is_healer();
                b.mobile = s.speed > 0.0;
                *kind = Some(u.kind);
                retyped = true;
            }
            (b.x, b.y, b.alive) = (u.x, u.y, u.alive);
        }
        if retyped {
            self.max_radius = self.bodies.iter().map(|b| b.radius).fold(0.0, f32::max);
        }
    }

    pub fn tick(&mut self) {
        self.refresh_bodies();
        for i in 0..self.units.len() {
            self.intents[i] = if !self.units[i].alive {
                Intent::NONE
            } else if i < self.n_allies {
                self.decide_agent(i)
            } else {
                crate::ai::decide(self, i)
            };
        }
        // Every attack lands before any heal, so a unit killed this tick stays dead whichever
        // team's healer comes first in unit order (allies resolve before enemies: healing in
        // the same pass let the enemy medivac revive marines the allies had just killed).
        for i in 0..self.units.len() {
            let strike = self.intents[i].strike;
            if strike >= 0 {
                self.strike(i, strike as usize);
            }
        }
        for i in 0..self.units.len() {
            let heal = self.intents[i].heal;
            if heal >= 0 {
                self.heal(i, heal as usize);
            }
        }
        for i in 0..self.units.len() {
            if let Some(goal) = self.intents[i].goal {
                self.move_toward(i, goal);
            }
        }
        self.separate();
        self.finish_tick();
    }

    fn decide_agent(&self, i: usize) -> Intent {
        match self.orders[i] {
            Order::Move { x, y } => Intent::goal(x, y),
            Order::Attack(t) if self.units[t].alive => self.engage(i, t),
            Order::Heal(t)
                if self.units[t].alive && self.units[t].hp < self.units[t].stats().hp =>
            {
                self.engage_heal(i, t)
            }
            _ => self.auto(i),
        }
    }

    /// Attack `t`: fire when in range and ready, hold while cooling down, else close in.
    pub(crate) fn engage(&self, i: usize, t: usize) -> Intent {
        let (u, v) = (&self.units[i], &self.units[t]);
        let reach = u.reach(v, u.stats().range);
        if u.dist2(v) <= reach * reach {
            if u.cooldown <= 0.0 {
                Intent {
                    strike: t as i32,
                    ..Intent::NONE
                }
            } else {
                Intent::NONE
            }
        } else {
            let (x, y) = self.waypoint(i, (v.x, v.y));
            Intent::goal(x, y)
        }
    }

    pub(crate) fn engage_heal(&self, i: usize, t: usize) -> Intent {
        let (u, v) = (&self.units[i], &self.units[t]);
        let reach = u.reach(v, u.stats().range);
        if u.dist2(v) <= reach * reach {
            if u.energy > 0.0 {
                Intent {
                    heal: t as i32,
                    ..Intent::NONE
                }
            } else {
                Intent::NONE
            }
        } else {
            Intent::goal(v.x, v.y)
        }
    }

    /// Standing still: fire at the nearest hostile in range (heal the most hurt friend in
    /// range, for healers), never move.
    pub(crate) fn auto(&self, i: usize) -> Intent {
        let u = &self.units[i];
        let s = u.stats();
        let healer = u.kind.is_healer();
        // A fighter cooling down and a healer out of energy have nothing to do.
        if if healer {
            u.energy <= 0.0
        } else {
            u.cooldown > 0.0
        } {
            return Intent::NONE;
        }
        let me = self.bodies[i];
        // Healers look at friends, fighters at hostiles.
        let team = self.team(u.enemy == healer);
        let (hits_air, hits_ground, range) = (s.hits_air, s.hits_ground, s.range);
        let mut best = (f32::INFINITY, -1i32);
        for (j, b) in self.bodies[team.clone()].iter().enumerate() {
            let j = team.start + j;
            // Only a healer's own team holds `i` itself.
            if !b.alive || (healer && j == i) {
                continue;
            }
            if !healer && !(if b.air { hits_air } else { hits_ground }) {
                continue;
            }
            let reach = range + me.radius + b.radius;
            let (dx, dy) = (b.x - me.x, b.y - me.y);
            let d2 = dx * dx + dy * dy;
            if d2 > reach * reach {
                continue;
            }
            let score = if healer {
                let v = &self.units[j];
                let vs = v.stats();
                if !vs.biological || v.hp >= vs.hp {
                    continue;
                }
                v.hp / vs.hp
            } else {
                d2
            };
            if score < best.0 {
                best = (score, j as i32);
            }
        }
        if best.1 < 0 {
            Intent::NONE
        } else if healer {
            Intent {
                heal: best.1,
                ..Intent::NONE
            }
        } else {
            Intent {
                strike: best.1,
                ..Intent::NONE
            }
        }
    }

    fn finish_tick(&mut self) {
        for u in self.units.iter_mut() {
            if !u.alive {
                continue;
            }
            if u.hp <= 0.0 {
                *u = Unit {
                    x: u.x,
                    y: u.y,
                    ..Unit::dead(u.kind, u.enemy)
                };
                continue;
            }
            let s = u.stats();
            u.cooldown = (u.cooldown - DT).max(0.0);
            u.since_damage = (u.since_damage + DT).min(SHIELD_DELAY);
            if u.since_damage >= SHIELD_DELAY && u.shield < s.shield {
                u.shield = (u.shield + SHIELD_REGEN * DT).min(s.shield);
            }
            if s.regen > 0.0 {
                u.hp = (u.hp + s.regen * DT).min(s.hp);
            }
            if s.max_energy > 0.0 {
                u.energy = (u.energy + s.energy_regen * DT).min(s.max_energy);
            }
        }
    }

    /// Live units on each side, counting a side with only healers left as beaten (SMAC).
    pub fn fighting(&self) -> (usize, usize) {
        let count = |units: &[Unit]| {
            let alive = units.iter().filter(|u| u.alive).count();
            let healers = units
                .iter()
                .filter(|u| u.alive && u.kind.is_healer())
                .count();
            if alive == healers {
                0
            } else {
                alive
            }
        };
        (
            count(&self.units[..self.n_allies]),
            count(&self.units[self.n_allies..]),
        )
    }
}
