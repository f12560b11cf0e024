//! Scripted baselines that act from observations only (like a learned agent would): random,
//! standing still, focus fire, and kiting for ranged-vs-melee maps.

use iie_framework::runner::{sample_available, Policy};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::map::Roster;
use crate::obs::{Layout, FIRST_TARGET, MOVE_DIRS, NOOP, N_MOVES, SHOOT_RANGE, SIGHT_RANGE, STOP};
use crate::sim::MOVE_AMOUNT;
use crate::units::UnitKind;
use crate::CombatEnv;

/// Hold position while an approaching enemy is farther than this.
pub const HOLD_BEYOND: f32 = 6.0;
/// An agent that saw no enemy for this many steps goes looking for one.
pub const SEARCH_AFTER: usize = 10;
/// A kiting unit spreads from its allies up to this distance.
pub const SPREAD: f32 = 5.0;

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Tactic {
    /// Uniform over available actions.
    Random,
    /// Always `stop` (units still fire at whatever walks into range).
    Stand,
    /// Attack the enemy in range that dies soonest (fewest own hits), else close in on the
    /// nearest visible one, else search (where an enemy was last seen, then the enemy's side);
    /// healers heal the most hurt ally.
    FocusFire,
    /// Focus fire, but step away from melee enemies closer than `danger`.
    Kite { danger: f32 },
}

#[derive(Debug, Clone)]
pub struct ScriptedPolicy {
    tactic: Tactic,
    layout: Layout,
    /// Kinds by slot where the map fixes them (None on procedural maps: read from obs).
    allies: Option<Vec<UnitKind>>,
    enemies: Option<Vec<UnitKind>>,
    rng: ChaCha8Rng,
    /// Each agent's distance to its nearest visible enemy at the last step.
    last_nearest: Vec<f32>,
    /// Where each agent last saw an enemy, relative to itself in map units and dead-reckoned
    /// through its own moves since; None before the first sighting or once it got there.
    last_seen: Vec<Option<(f32, f32)>>,
    /// Steps since each agent last saw an enemy (or since the episode began).
    unseen_for: Vec<usize>,
    /// Unit vector from the allied to the enemy start on fixed maps: the side a learned agent
    /// knows the enemy comes from, searched when nothing was ever seen.
    enemy_side: Option<(f32, f32)>,
}

impl ScriptedPolicy {
    pub fn new(env: &CombatEnv, tactic: Tactic, seed: u64) -> Self {
        let map = env.map();
        let (allies, enemies) = match &map.roster {
            Roster::Fixed { allies, enemies } => (Some(allies.clone()), Some(enemies.clone())),
            Roster::Procedural(_) => (None, None),
        };
        // Procedural starts (reflect or surround) put the enemy on no fixed side.
        let (dx, dy) = (
            map.enemy_start.0 - map.ally_start.0,
            map.enemy_start.1 - map.ally_start.1,
        );
        let d = dx.hypot(dy);
        let enemy_side = (allies.is_some() && d > 0.0).then(|| (dx / d, dy / d));
        Self {
            tactic,
            layout: env.layout().clone(),
            allies,
            enemies,
            rng: ChaCha8Rng::seed_from_u64(seed),
            last_nearest: vec![f32::INFINITY; env.layout().n_allies],
            last_seen: vec![None; env.layout().n_allies],
            unseen_for: vec![0; env.layout().n_allies],
            enemy_side,
        }
    }

    pub fn random(env: &CombatEnv, seed: u64) -> Self {
        Self::new(env, Tactic::Random, seed)
    }

    pub fn focus_fire(env: &CombatEnv) -> Self {
        Self::new(env, Tactic::FocusFire, 0)
    }

    pub fn kiting(env: &CombatEnv) -> Self {
        Self::new(env, Tactic::Kite { danger: 2.0 }, 0)
    }

    pub fn stand(env: &CombatEnv) -> Self {
        Self::new(env, Tactic::Stand, 0)
    }

    /// The kind a one-hot at `o[..bits]` names, if the layout has type features.
    fn kind_from_bits(&self, o: &[f32]) -> Option<UnitKind> {
        let bits = self.layout.types.len();
        o[..bits]
            .iter()
            .position(|&v| v > 0.5)
            .map(|k| self.layout.types[k])
    }

    fn own_kind(&self, agent: usize, o: &[f32]) -> Option<UnitKind> {
        if let Some(a) = &self.allies {
            return Some(a[agent]);
        }
        let off = self.layout.obs_own() + 1 + usize::from(self.layout.ally_shield);
        self.kind_from_bits(&o[off..])
    }

    fn enemy_kind(&self, e: usize, o: &[f32]) -> Option<UnitKind> {
        if let Some(en) = &self.enemies {
            return Some(en[e]);
        }
        let off = self.layout.obs_enemy(e) + 5 + usize::from(self.layout.enemy_shield);
        self.kind_from_bits(&o[off..])
    }

    fn sight(&self, kind: Option<UnitKind>) -> f32 {
        match kind {
            Some(k) if self.layout.smacv2 => k.stats().sight,
            _ => SIGHT_RANGE,
        }
    }

    fn act_one(&mut self, agent: usize, o: &[f32], mask: &[bool]) -> usize {
        if !mask[STOP] {
            return NOOP;
        }
        let danger = match self.tactic {
            Tactic::Random => return sample_available(mask, &mut self.rng),
            Tactic::Stand => return STOP,
            Tactic::FocusFire => None,
            Tactic::Kite { danger } => Some(danger),
        };
        let kind = self.own_kind(agent, o);
        let sight = self.sight(kind);
        if kind.is_some_and(UnitKind::is_healer) {
            return self.heal(agent, o, mask, sight);
        }
        let l = &self.layout;
        let enemy_shield = usize::from(l.enemy_shield);
        let mut weakest = (f32::INFINITY, usize::MAX);
        let mut nearest = (f32::INFINITY, 0.0, 0.0);
        let mut threat = (f32::INFINITY, 0.0, 0.0);
        for e in 0..l.n_enemies {
            let f = &o[l.obs_enemy(e)..];
            if f[4] <= 0.0 {
                continue; // dead or out of sight: all zeros
            }
            let shield = if enemy_shield > 0 { f[5] } else { 0.0 };
            let health = match (kind, self.enemy_kind(e, o)) {
                (Some(me), Some(them)) => hits_to_kill(me, them, f[4], shield),
                // Unknown types: fractions are all there is.
                _ => f[4] + shield,
            };
            if mask[FIRST_TARGET + e] && health < weakest.0 {
                weakest = (health, e);
            }
            let d = f[1] * sight;
            if d < nearest.0 {
                nearest = (d, f[2], f[3]);
            }
            let melee = self.enemy_kind(e, o).is_some_and(UnitKind::is_melee);
            if melee && d < threat.0 {
                threat = (d, f[2], f[3]);
            }
        }
        // Close in on the nearest enemy, unless it is already coming: then hold together and
        // let it walk into range rather than arriving one by one.
        let coming = nearest.0 < self.last_nearest[agent] - 0.25 && nearest.0 > HOLD_BEYOND;
        self.last_nearest[agent] = nearest.0;
        if nearest.0.is_finite() {
            self.last_seen[agent] = Some((nearest.1 * sight, nearest.2 * sight));
            self.unseen_for[agent] = 0;
        } else {
            self.unseen_for[agent] += 1;
        }
        if let Some(danger) = danger {
            if threat.0 < danger {
                let allies = self.allies_centre(o).map(|(x, y)| (x * sight, y * sight));
                if let Some(a) = flee(mask, threat.1 * sight, threat.2 * sight, allies) {
                    return a;
                }
            }
        }
        if weakest.1 != usize::MAX {
            return FIRST_TARGET + weakest.1;
        }
        if nearest.0.is_finite() {
            if !coming || self.fight_started(o, sight) {
                if let Some(a) = approach(mask, nearest.1, nearest.2) {
                    return a;
                }
            }
            return STOP;
        }
        self.search(agent, o, mask)
    }

    /// Whether a visible ally has lost hp or shields: a fight is on somewhere.
    fn ally_hurt(&self, o: &[f32]) -> bool {
        let l = &self.layout;
        (0..l.n_allies - 1).any(|k| {
            let a = &o[l.obs_ally(k)..];
            a[0] > 0.0 && (a[4] < 1.0 || (l.ally_shield && a[5] < 1.0))
        })
    }

    /// Nothing in sight: head for where an enemy was last seen, else for the enemy's side of
    /// the map (standing still would wait forever for a static or idle enemy, 2s_vs_1sc).
    fn search(&mut self, agent: usize, o: &[f32], mask: &[bool]) -> usize {
        // An enemy attack-moving at us shows up within a few steps: waiting keeps the
        // defender's edge. Search once a visible ally is hurt (a fight out of sight) or
        // nothing came for a while.
        let side = self
            .enemy_side
            .filter(|_| self.unseen_for[agent] > SEARCH_AFTER || self.ally_hurt(o));
        let goal = self.last_seen[agent]
            .filter(|&(dx, dy)| dx.hypot(dy) > MOVE_AMOUNT)
            .or(side);
        let Some((dx, dy)) = goal else {
            return STOP;
        };
        let Some(a) = approach(mask, dx, dy) else {
            return STOP;
        };
        // Dead reckoning: the remembered spot moves opposite to this step's move.
        self.last_seen[agent] = self.last_seen[agent]
            .filter(|&(x, y)| x.hypot(y) > MOVE_AMOUNT)
            .map(|(x, y)| {
                let (mx, my) = MOVE_DIRS[a - 2];
                (x - mx * MOVE_AMOUNT, y - my * MOVE_AMOUNT)
            });
        a
    }

    /// Whether a visible ally already has a visible enemy within shoot range: then everyone
    /// joins instead of holding.
    fn fight_started(&self, o: &[f32], sight: f32) -> bool {
        let l = &self.layout;
        (0..l.n_allies - 1).any(|k| {
            let a = &o[l.obs_ally(k)..];
            a[0] > 0.0
                && (0..l.n_enemies).any(|e| {
                    let f = &o[l.obs_enemy(e)..];
                    f[4] > 0.0 && (f[2] - a[2]).hypot(f[3] - a[3]) * sight < SHOOT_RANGE
                })
        })
    }

    /// Mean relative position (in sight units) of the visible allies.
    fn allies_centre(&self, o: &[f32]) -> Option<(f32, f32)> {
        let l = &self.layout;
        let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
        for k in 0..l.n_allies - 1 {
            let f = &o[l.obs_ally(k)..];
            if f[0] > 0.0 {
                sx += f[2];
                sy += f[3];
                n += 1.0;
            }
        }
        (n > 0.0).then(|| (sx / n, sy / n))
    }

    /// Heal the most hurt ally in reach; else stay near the allies' centre.
    fn heal(&self, agent: usize, o: &[f32], mask: &[bool], sight: f32) -> usize {
        let l = &self.layout;
        let mut hurt = (1.0f32, usize::MAX);
        let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
        for j in (0..l.n_allies).filter(|&j| j != agent) {
            let k = if j < agent { j } else { j - 1 };
            let f = &o[l.obs_ally(k)..];
            if f[0] <= 0.0 {
                continue;
            }
            sx += f[2];
            sy += f[3];
            n += 1.0;
            if j < l.n_enemies && mask[FIRST_TARGET + j] && f[4] < hurt.0 {
                hurt = (f[4], j);
            }
        }
        if hurt.1 != usize::MAX {
            return FIRST_TARGET + hurt.1;
        }
        if n > 0.0 && (sx / n).hypot(sy / n) * sight > 2.0 {
            if let Some(a) = approach(mask, sx / n, sy / n) {
                return a;
            }
        }
        STOP
    }
}

/// How many of `me`'s hits `them` takes at these hp and shield fractions: the target that
/// dies soonest is the one worth focusing (by fraction alone, a medivac at 90% looked weaker
/// than a full marine although it takes four times as many marine shots).
fn hits_to_kill(me: UnitKind, them: UnitKind, hp: f32, shield: f32) -> f32 {
    let (ms, ts) = (me.stats(), them.stats());
    let damage = ms.hit_damage(ts).max(1.0);
    ts.shield * shield / damage + ts.hp * hp / (damage - ts.armor).max(0.5)
}

/// The available move most aligned with (dx, dy).
fn approach(mask: &[bool], dx: f32, dy: f32) -> Option<usize> {
    (0..N_MOVES)
        .filter(|&m| mask[2 + m])
        .map(|m| (MOVE_DIRS[m].0 * dx + MOVE_DIRS[m].1 * dy, m))
        .filter(|(score, _)| *score > 0.0)
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, m)| 2 + m)
}

/// The available move that leaves the threat at (dx, dy) farthest away and splits from the
/// allies at `allies` (relative centre), so the chaser can only follow one of them.
fn flee(mask: &[bool], dx: f32, dy: f32, allies: Option<(f32, f32)>) -> Option<usize> {
    (0..N_MOVES)
        .filter(|&m| mask[2 + m])
        .map(|m| {
            let (mx, my) = MOVE_DIRS[m];
            let away = (dx - mx * 2.0).hypot(dy - my * 2.0);
            let apart = allies.map_or(0.0, |(ax, ay)| (ax - mx * 2.0).hypot(ay - my * 2.0));
            (away + 0.3 * apart.min(SPREAD), m)
        })
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, m)| 2 + m)
}

impl Policy for ScriptedPolicy {
    fn begin_episode(&mut self, _n_agents: usize) {
        self.last_nearest.fill(f32::INFINITY);
        self.last_seen.fill(None);
        self.unseen_for.fill(0);
    }

    fn act(&mut self, obs: &[f32], avail: &[bool], _explore: bool, actions: &mut [usize]) {
        let (d, n) = (self.layout.obs_dim, self.layout.n_actions);
        for (agent, a) in actions.iter_mut().enumerate() {
            *a = self.act_one(
                agent,
                &obs[agent * d..(agent + 1) * d],
                &avail[agent * n..(agent + 1) * n],
            );
        }
    }
}
