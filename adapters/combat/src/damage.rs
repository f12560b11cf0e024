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
