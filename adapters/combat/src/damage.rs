//! Resolving attacks and heals: shields, armor, bonus damage, multi-attack, colossus line
//! splash, baneling explosions, medivac healing.

use crate::sim::{World, DT};
use crate::units::Weapon;

impl World {
    /// Applies one hit; shields absorb first, armor reduces what reaches hp.
    pub(crate) fn hit(&mut self, from: usize, to: usize, damage: f32) {
        let v = &mut self.units[to];
        if !v.alive || v.hp <= 0.0 {
            return;
        }
        let armor = v.stats().armor;
        let mut rest = damage;
        if v.shield > 0.0 {
            let absorbed = v.shield.min(rest);
            v.shield -= absorbed;
            rest -= absorbed;
        }
        if rest > 0.0 {
            v.hp = (v.hp - (rest - armor).max(0.5)).max(0.0);
        }
        v.since_damage = 0.0;
        v.attacker = from as i32;
    }

    pub(crate) fn strike(&mut self, i: usize, t: usize) {
        let u = self.units[i];
        let s = u.stats();
        self.strikes.push((i as u16, t as u16, false));
        match s.weapon {
            Weapon::Direct { attacks, .. } => {
                let damage = s.hit_damage(self.units[t].stats());
                for _ in 0..attacks {
                    self.hit(i, t, damage);
                }
                self.units[i].cooldown = s.cooldown;
            }
            Weapon::Line {
                attacks,
                length,
                width,
                ..
            } => {
                let v = self.units[t];
                let (dx, dy) = (v.x - u.x, v.y - u.y);
                let len = (dx * dx + dy * dy).sqrt().max(1e-6);
                // The beam sweeps across the line of fire, centred on the target.
                let (px, py) = (-dy / len, dx / len);
                for _ in 0..attacks {
                    self.hit(i, t, s.hit_damage(v.stats()));
                    for k in 0..self.units.len() {
                        let w = self.units[k];
                        if k == t || !w.alive || w.enemy == u.enemy || !s.can_hit(w.stats()) {
                            continue;
                        }
                        let (wx, wy) = (w.x - v.x, w.y - v.y);
                        let along = (wx * px + wy * py).clamp(-length / 2.0, length / 2.0);
                        let (cx, cy) = (wx - along * px, wy - along * py);
                        let near = width / 2.0 + w.stats().radius;
                        if cx * cx + cy * cy <= near * near {
                            self.hit(i, k, s.hit_damage(w.stats()));
                        }
                    }
                }
                self.units[i].cooldown = s.cooldown;
            }
            Weapon::Kamikaze { damage, radius } => {
                for k in 0..self.units.len() {
                    let w = self.units[k];
                    if !w.alive || w.enemy == u.enemy || !s.can_hit(w.stats()) {
                        continue;
                    }
                    let near = radius + w.stats().radius;
                    if u.dist2(&w) <= near * near {
                        self.hit(i, k, damage);
                    }
                }
                self.units[i].hp = 0.0;
            }
            Weapon::Heal { .. } => {}
        }
    }

    pub(crate) fn heal(&mut self, i: usize, t: usize) {
        let Weapon::Heal {
            rate,
            hp_per_energy,
        } = self.units[i].stats().weapon
        else {
            return;
        };
        // A unit brought to 0 hp died when it was hit (removed at the end of the tick):
        // healing cannot bring it back.
        if self.units[t].hp <= 0.0 {
            return;
        }
        let missing = self.units[t].stats().hp - self.units[t].hp;
        let amount = (rate * DT)
            .min(missing)
            .min(self.units[i].energy * hp_per_energy);
        if amount <= 0.0 {
            return;
        }
        self.units[t].hp += amount;
        self.units[i].energy = (self.units[i].energy - amount / hp_per_energy).max(0.0);
        self.strikes.push((i as u16, t as u16, true));
    }
}

#[cfg(test)]
mod tests {
    use crate::sim::{Order, Unit, World};
    use crate::terrain::Terrain;
    use crate::units::UnitKind;

    fn world(units: &[(UnitKind, bool, f32, f32)], n_allies: usize) -> World {
        let mut w = World::new(
            Terrain::open(32.0, 32.0),
            units.len(),
            n_allies,
            (9.0, 16.0),
        );
        for &(k, enemy, x, y) in units {
            w.units.push(Unit::new(k, enemy, x, y));
        }
        w
    }

    #[test]
    fn shields_absorb_first_and_armor_only_reduces_hp_damage() {
        let mut w = world(
            &[
                (UnitKind::Marine, false, 10.0, 10.0),
                (UnitKind::Zealot, true, 14.0, 10.0),
            ],
            1,
        );
        w.units[1].shield = 4.0;
        w.hit(0, 1, 6.0); // 4 to shields, 2 - 1 armor = 1 to hp
        assert_eq!((w.units[1].shield, w.units[1].hp), (0.0, 99.0));
        assert_eq!(w.units[1].attacker, 0);
        w.hit(0, 1, 6.0);
        assert_eq!(w.units[1].hp, 94.0);
    }

    #[test]
    fn colossus_beam_hits_a_line_across_the_line_of_fire() {
        let mut w = world(
            &[
                (UnitKind::Colossus, false, 10.0, 10.0),
                (UnitKind::Zergling, true, 16.0, 10.0),
                (UnitKind::Zergling, true, 16.0, 11.2), // on the beam, across the line of fire
                (UnitKind::Zergling, true, 17.5, 10.0), // behind the target: not on the beam
            ],
            1,
        );
        w.strike(0, 1);
        let hp: Vec<f32> = w.units[1..].iter().map(|u| u.hp).collect();
        assert_eq!(hp, vec![5.0, 5.0, 35.0], "two hits of 15 vs light");
    }

    #[test]
    fn baneling_explodes_on_everyone_near_and_dies() {
        let mut w = world(
            &[
                (UnitKind::Baneling, false, 10.0, 10.0),
                (UnitKind::Zealot, true, 10.9, 10.0),
                (UnitKind::Zealot, true, 12.5, 10.0),
                (UnitKind::Zealot, true, 14.0, 10.0),
            ],
            1,
        );
        w.strike(0, 1);
        let health: Vec<f32> = w.units[1..].iter().map(|u| u.hp + u.shield).collect();
        assert_eq!(health, vec![71.0, 71.0, 150.0]);
        assert_eq!(w.units[0].hp, 0.0);
        w.tick();
        assert!(!w.units[0].alive);
    }

    #[test]
    fn medivac_heals_12_6_hp_per_second_for_one_energy_per_3_hp_and_stops_when_full() {
        let mut w = world(
            &[
                (UnitKind::Medivac, false, 10.0, 10.0),
                (UnitKind::Marine, false, 11.0, 10.0),
            ],
            2,
        );
        w.units[1].hp = 30.0;
        w.orders[0] = Order::Heal(1);
        w.step();
        w.step(); // one second
        assert!((w.units[1].hp - 42.6).abs() < 1e-3, "{}", w.units[1].hp);
        w.step(); // only 2.4 hp were missing
        assert_eq!(w.units[1].hp, 45.0);
        // 15 hp healed at 3 hp per energy, 1.5 s of regeneration at 0.7875/s.
        let spent = 50.0 + 1.5 * 0.7875 - w.units[0].energy;
        assert!((spent - 5.0).abs() < 1e-3, "{spent}");
    }

    /// A marine killed in a tick stays dead although a medivac is healing it, on either side
    /// (allies resolve first, so a heal in the same pass revived enemy kills only).
    #[test]
    fn a_unit_killed_this_tick_is_not_healed_back_on_either_side() {
        for medivac_enemy in [true, false] {
            let (healer, victim) = (
                (UnitKind::Medivac, medivac_enemy, 14.0, 10.0),
                (UnitKind::Marine, medivac_enemy, 13.0, 10.0),
            );
            let shooter = (UnitKind::Marine, !medivac_enemy, 9.0, 10.0);
            let (units, n_allies) = if medivac_enemy {
                ([shooter, healer, victim], 1)
            } else {
                ([healer, victim, shooter], 2)
            };
            let mut w = world(&units, n_allies);
            let (v, h, s) = if medivac_enemy { (2, 1, 0) } else { (1, 0, 2) };
            w.units[v].hp = 3.0;
            w.orders[h] = Order::Heal(v);
            // An allied shooter is ordered; the enemy AI fires at the nearest fighter in range.
            if medivac_enemy {
                w.orders[s] = Order::Attack(v);
            }
            w.tick();
            assert!(
                !w.units[v].alive,
                "medivac enemy {medivac_enemy}: {:?}",
                w.units[v]
            );
        }
    }
}
