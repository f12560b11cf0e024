//! The built-in enemy AI: attack-move toward the allied start, firing at the nearest hostile in
//! weapon range; with none in range it turns on whoever just hit it, else keeps chasing its
//! target while the target is in scan range, else picks up the nearest hostile in acquisition
//! range. Damage dealers before healers. Healers heal the most
//! hurt friend in scan range, else follow the nearest fighting friend.

use crate::sim::{Intent, World};

/// A unit with nothing in weapon range turns on whoever hit it within this many seconds.
pub const ANSWER_WITHIN: f32 = 1.0;
/// How far beyond weapon range a moving unit picks up a new target.
pub const ACQUIRE_MARGIN: f32 = 1.0;

pub(crate) fn decide(world: &mut World, i: usize) -> Intent {
    let u = world.units[i];
    let s = u.stats();
    if u.kind.is_healer() {
        return decide_healer(world, i);
    }
    let in_scan = |world: &World, t: i32| {
        if t < 0 {
            return false;
        }
        let v = &world.units[t as usize];
        v.alive && v.enemy != u.enemy && s.can_hit(v.stats()) && u.dist2(v) <= s.scan * s.scan
    };
    // Like SC2's attack-move: the nearest hostile in weapon range is fired at; with none in
    // range the unit keeps chasing its target while it is in scan range, else answers whoever
    // hit it, else picks up the nearest hostile in acquisition range.
    let (near, acquire) = nearest_targets(world, i);
    let mut target = near;
    if target < 0 {
        target = if u.since_damage < ANSWER_WITHIN && in_scan(world, u.attacker) {
            u.attacker
        } else if in_scan(world, u.target) {
            u.target
        } else {
            acquire
        };
    }
    world.units[i].target = target;
    if target >= 0 {
        return world.engage(i, target as usize);
    }
    let (gx, gy) = world.ai_goal;
    let (dx, dy) = (gx - u.x, gy - u.y);
    if dx * dx + dy * dy > 1.0 {
        let (x, y) = world.waypoint(i, (gx, gy));
        Intent::goal(x, y)
    } else {
        world.auto(i)
    }
}

/// (nearest hostile in weapon range, nearest in acquisition range) that `i` can hit, healers
/// only if nothing else is there; -1 for none. One pass over the other team's packed bodies.
fn nearest_targets(world: &World, i: usize) -> (i32, i32) {
    let s = world.units[i].stats();
    let me = world.bodies[i];
    let margin = if s.speed > 0.0 {
        ACQUIRE_MARGIN
    } else {
        f32::INFINITY
    };
    // Loop invariants, hoisted: what this unit can hit and how far it reaches.
    let (hits_air, hits_ground, scan) = (s.hits_air, s.hits_ground, s.scan);
    let own_reach = s.range + me.radius;
    let hostiles = world.team(!world.units[i].enemy);
    // (healer, squared distance, index): fighters before healers, then the nearest.
    let mut in_reach = (true, f32::INFINITY, -1i32);
    let mut acquire = (true, f32::INFINITY, -1i32);
    let before = |healer: bool, d2: f32, best: (bool, f32, i32)| {
        if healer == best.0 {
            d2 < best.1
        } else {
            !healer
        }
    };
    for (j, v) in world.bodies[hostiles.clone()].iter().enumerate() {
        if !v.alive || !(if v.air { hits_air } else { hits_ground }) {
            continue;
        }
        let (dx, dy) = (v.x - me.x, v.y - me.y);
        let d2 = dx * dx + dy * dy;
        let reach = own_reach + v.radius;
        let limit = (reach + margin).min(scan);
        if d2 > limit * limit {
            continue;
        }
        let j = (hostiles.start + j) as i32;
        if before(v.healer, d2, acquire) {
            acquire = (v.healer, d2, j);
        }
        if d2 <= reach * reach && before(v.healer, d2, in_reach) {
            in_reach = (v.healer, d2, j);
        }
    }
    (in_reach.2, acquire.2)
}

fn decide_healer(world: &mut World, i: usize) -> Intent {
    let u = world.units[i];
    let s = u.stats();
    let scan2 = s.scan * s.scan;
    let mut hurt = (f32::INFINITY, -1i32);
    let mut follow = (f32::INFINITY, -1i32);
    for (j, v) in world.units.iter().enumerate() {
        if j == i || !v.alive || v.enemy != u.enemy {
            continue;
        }
        let vs = v.stats();
        let d2 = u.dist2(v);
        if !v.kind.is_healer() && d2 < follow.0 {
            follow = (d2, j as i32);
        }
        if vs.biological && v.hp < vs.hp && d2 <= scan2 {
            let frac = v.hp / vs.hp;
            if frac < hurt.0 {
                hurt = (frac, j as i32);
            }
        }
    }
    if hurt.1 >= 0 && u.energy > 0.0 {
        world.units[i].target = hurt.1;
        return world.engage_heal(i, hurt.1 as usize);
    }
    world.units[i].target = -1;
    if follow.1 >= 0 && follow.0 > 4.0 {
        let v = world.units[follow.1 as usize];
        return Intent::goal(v.x, v.y);
    }
    Intent::NONE
}
