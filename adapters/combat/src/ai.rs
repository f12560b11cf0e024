//! The built-in enemy AI: attack-move toward the allied start. A unit keeps its target until the
//! target dies or leaves its scan range; a new target is whoever last hit it (if in scan range),
//! else the nearest hostile it can hit, damage dealers before healers. Healers heal the most
//! hurt friend in scan range, else follow the nearest fighting friend.

use crate::sim::{Intent, World};

pub(crate) fn decide(world: &mut World, i: usize) -> Intent {
    let u = world.units[i];
    let s = u.stats();
    if u.kind.is_healer() {
        return decide_healer(world, i);
    }
    let valid = |world: &World, t: i32| {
        if t < 0 {
            return false;
        }
        let v = &world.units[t as usize];
        v.alive && v.enemy != u.enemy && s.can_hit(v.stats()) && u.dist2(v) <= s.scan * s.scan
    };
    let mut target = u.target;
    if !valid(world, target) {
        target = if valid(world, u.attacker) {
            u.attacker
        } else {
            nearest_target(world, i)
        };
        world.units[i].target = target;
    }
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

/// Nearest hostile within scan range that `i` can hit, healers only if nothing else is there.
fn nearest_target(world: &World, i: usize) -> i32 {
    let u = &world.units[i];
    let s = u.stats();
    let scan2 = s.scan * s.scan;
    let mut best = (false, f32::INFINITY, -1i32);
    for (j, v) in world.units.iter().enumerate() {
        if !v.alive || v.enemy == u.enemy || !s.can_hit(v.stats()) {
            continue;
        }
        let d2 = u.dist2(v);
        if d2 > scan2 {
            continue;
        }
        let healer = v.kind.is_healer();
        if (healer, d2) < (best.0, best.1) || best.2 < 0 {
            best = (healer, d2, j as i32);
        }
    }
    best.2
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
