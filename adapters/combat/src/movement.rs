//! Movement: walking toward a goal, staying on the map and off forbidden terrain, and pushing
//! overlapping units apart (sweep and prune on x).

use crate::sim::{Body, World, DT, MOVE_SETUP};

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
        let u = &mut self.units[i];
        u.cooldown = u.cooldown.max(MOVE_SETUP);
    }

    /// Moves unit `i` to (x, y) clamped to the map, or as far along one axis as terrain allows.
    pub(crate) fn place(&mut self, i: usize, x: f32, y: f32) {
        let u = self.units[i];
        let s = u.stats();
        let r = s.radius;
        let x = x.clamp(r, self.terrain.width - r);
        let y = y.clamp(r, self.terrain.height - r);
        let t = &self.terrain;
        let (x, y) = if t.walkable(s, x, y) {
            (x, y)
        } else if t.walkable(s, x, u.y) {
            (x, u.y)
        } else if t.walkable(s, u.x, y) {
            (u.x, y)
        } else {
            (u.x, u.y)
        };
        self.units[i].x = x;
        self.units[i].y = y;
    }

    /// Pushes overlapping units of the same layer (ground or air) apart; static units stay.
    pub(crate) fn separate(&mut self) {
        // Positions changed by this tick's movement.
        for (b, u) in self.bodies.iter_mut().zip(&self.units) {
            b.x = u.x;
            b.y = u.y;
            b.alive = u.alive;
        }
        let n = self.bodies.len();
        if self.sweep.len() != n {
            self.sweep.clear();
            self.sweep.extend(0..n as u16);
            self.max_radius = self.bodies.iter().map(|b| b.radius).fold(0.0, f32::max);
        }
        // Insertion sort by (x, index): cheap on the nearly sorted order left by the last tick,
        // and a unique order whatever came before (reset_to continues exactly).
        let key = |b: &[Body], i: u16| (b[i as usize].x, i);
        for k in 1..n {
            let mut m = k;
            while m > 0 && key(&self.bodies, self.sweep[m - 1]) > key(&self.bodies, self.sweep[m]) {
                self.sweep.swap(m - 1, m);
                m -= 1;
            }
        }
        let reach = 2.0 * self.max_radius;
        for p in 0..n {
            let i = self.sweep[p] as usize;
            if !self.bodies[i].alive {
                continue;
            }
            for q in p + 1..n {
                let j = self.sweep[q] as usize;
                let (a, b) = (self.bodies[i], self.bodies[j]);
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
                    self.place(i, a.x - nx * overlap * wa, a.y - ny * overlap * wa);
                    self.bodies[i].x = self.units[i].x;
                    self.bodies[i].y = self.units[i].y;
                }
                if wb > 0.0 {
                    self.place(j, b.x + nx * overlap * wb, b.y + ny * overlap * wb);
                    self.bodies[j].x = self.units[j].x;
                    self.bodies[j].y = self.units[j].y;
                }
            }
        }
    }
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
