//! Movement: walking toward a goal, staying on the map and off forbidden terrain, and pushing
//! overlapping units apart (sweep and prune on x).

use crate::sim::{Unit, World, DT, MOVE_SETUP};
use crate::terrain::Terrain;

impl World {
    /// Walks toward `goal` at the unit's speed, sliding along terrain it may not enter.
    pub(crate) fn move_toward(&mut self, i: usize, goal: (f32, f32)) {
        let u = self.units[i];
        let s = u.stats();
        if s.speed <= 0.0 {
            return;
        }
        let (dx, dy) = (goal.0 - u.x, goal.1 - u.y);
        let d = (dx * dx + dy * dy).sqrt();
        if d < 1e-6 {
            return;
        }
        let step = s.speed * DT;
        let (nx, ny) = if d <= step {
            goal
        } else {
            (u.x + dx / d * step, u.y + dy / d * step)
        };
        self.place(i, nx, ny);
        // Keep the packed copy current for the separation sweep.
        let (b, u) = (&mut self.bodies[i], &self.units[i]);
        (b.x, b.y) = (u.x, u.y);
        let u = &mut self.units[i];
        u.cooldown = u.cooldown.max(MOVE_SETUP);
    }

    /// Moves unit `i` to (x, y) clamped to the map, or as far along one axis as terrain allows.
    #[inline]
    pub(crate) fn place(&mut self, i: usize, x: f32, y: f32) {
        place(&self.terrain, &mut self.units[i], x, y);
    }

    /// Pushes overlapping units of the same layer (ground or air) apart; static units stay.
    pub(crate) fn separate(&mut self) {
        // `bodies` is current: refreshed at the start of the tick, positions kept up to date by
        // `move_toward`, and nobody dies before `finish_tick`.
        let n = self.bodies.len();
        if self.sweep.len() != n {
            self.sweep.clear();
            self.sweep.extend(0..n as u64);
        }
        // Insertion sort by (x, index): cheap on the nearly sorted order left by the last tick,
        // and a unique order whatever came before (reset_to continues exactly). The packed keys
        // compare as integers in exactly that order.
        for entry in self.sweep.iter_mut() {
            let i = (*entry & INDEX_MASK) as usize;
            *entry = sweep_key(self.bodies[i].x, i);
        }
        for k in 1..n {
            let key = self.sweep[k];
            let mut m = k;
            while m > 0 && self.sweep[m - 1] > key {
                self.sweep[m] = self.sweep[m - 1];
                m -= 1;
            }
            self.sweep[m] = key;
        }
        let reach = 2.0 * self.max_radius;
        let Self {
            units,
            bodies,
            sweep,
            terrain,
            ..
        } = self;
        let (units, bodies, sweep) = (&mut units[..n], &mut bodies[..n], &sweep[..n]);
        for (p, &entry) in sweep.iter().enumerate() {
            let i = (entry & INDEX_MASK) as usize;
            let mut a = bodies[i];
            if !a.alive {
                continue;
            }
            for &other in &sweep[p + 1..] {
                let j = (other & INDEX_MASK) as usize;
                let b = bodies[j];
                let dx = b.x - a.x;
                if dx >= reach {
                    break;
                }
                let min = a.radius + b.radius;
                if dx.abs() >= min || !b.alive || a.air != b.air {
                    continue;
                }
                let dy = b.y - a.y;
                let d2 = dx * dx + dy * dy;
                if d2 >= min * min {
                    continue;
                }
                let d = d2.sqrt();
                let (nx, ny) = if d > 1e-6 {
                    (dx / d, dy / d)
                } else {
                    (1.0, 0.0)
                };
                let overlap = min - d;
                let (wa, wb) = match (a.mobile, b.mobile) {
                    (true, true) => (0.5, 0.5),
                    (true, false) => (1.0, 0.0),
                    (false, true) => (0.0, 1.0),
                    (false, false) => continue,
                };
                if wa > 0.0 {
                    let u = &mut units[i];
                    place(terrain, u, a.x - nx * overlap * wa, a.y - ny * overlap * wa);
                    (a.x, a.y) = (u.x, u.y);
                    bodies[i] = a;
                }
                if wb > 0.0 {
                    let v = &mut units[j];
                    place(terrain, v, b.x + nx * overlap * wb, b.y + ny * overlap * wb);
                    (bodies[j].x, bodies[j].y) = (v.x, v.y);
                }
            }
        }
    }
}

/// Moves `u` to (x, y) clamped to the map, or as far along one axis as `terrain` allows.
#[inline(always)]
fn place(terrain: &Terrain, u: &mut Unit, x: f32, y: f32) {
    let s = u.stats();
    let r = s.radius;
    let x = x.clamp(r, terrain.width - r);
    let y = y.clamp(r, terrain.height - r);
    if terrain.is_open() && terrain.in_bounds(x, y) {
        // Open ground: in bounds is walkable (the common case, without the cell lookups).
        (u.x, u.y) = (x, y);
        return;
    }
    (u.x, u.y) = if terrain.walkable(s, x, y) {
        (x, y)
    } else if terrain.walkable(s, x, u.y) {
        (x, u.y)
    } else if terrain.walkable(s, u.x, y) {
        (u.x, y)
    } else {
        (u.x, u.y)
    };
}

/// The low bits of a sweep entry: the unit index.
const INDEX_MASK: u64 = 0xffff;

/// A sweep entry: `x` mapped to bits that order as unsigned integers exactly as the floats
/// compare (-0 and +0 equal; positions are never NaN), then the index as the tie-break.
#[inline]
fn sweep_key(x: f32, i: usize) -> u64 {
    let bits = (x + 0.0).to_bits();
    let ordered = if bits >> 31 == 1 {
        !bits
    } else {
        bits | 1 << 31
    };
    u64::from(ordered) << 16 | i as u64
}

#[cfg(test)]
mod tests {
    use crate::map::MapSpec;
    use crate::sim::{Order, Unit, World};
    use crate::terrain::Cell;
    use crate::units::UnitKind;

    #[test]
    fn zerglings_walk_around_the_cliff_that_colossi_cross() {
        let map = MapSpec::load("2c_vs_64zg", None).unwrap();
        let mut w = World::new(map.terrain.clone(), 2, 1, (6.0, 16.0));
        w.units
            .push(Unit::new(UnitKind::Colossus, false, 18.0, 16.0));
        w.units
            .push(Unit::new(UnitKind::Zergling, true, 20.0, 16.0));
        w.units[1].target = -1;
        // The colossus walks west across the ridge (x 14..17) and waits on the far side.
        w.orders[0] = Order::Move { x: 6.0, y: 16.0 };
        let mut crossed_cliff = false;
        for _ in 0..40 {
            w.step();
            let c = w.units[0];
            crossed_cliff |= w.terrain.cell(c.x, c.y) == Cell::Cliff;
            let z = w.units[1];
            assert_ne!(w.terrain.cell(z.x, z.y), Cell::Cliff, "zergling on a cliff");
            if z.x < 13.0 {
                break;
            }
        }
        assert!(crossed_cliff, "the colossus walked over the cliff");
        let z = w.units[1];
        assert!(
            z.x < 13.0,
            "the zergling found the way around: ({}, {})",
            z.x,
            z.y
        );
    }

    #[test]
    fn overlapping_units_are_pushed_apart() {
        let map = MapSpec::load("3m", None).unwrap();
        let mut w = World::new(map.terrain.clone(), 2, 2, (9.0, 16.0));
        w.units.push(Unit::new(UnitKind::Marine, false, 10.0, 10.0));
        w.units.push(Unit::new(UnitKind::Marine, false, 10.1, 10.0));
        w.tick();
        let (a, b) = (w.units[0], w.units[1]);
        assert!(a.dist2(&b).sqrt() >= 0.75 - 1e-4, "{a:?} {b:?}");
    }
}
