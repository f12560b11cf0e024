//! Unit types and their StarCraft II statistics (the values SMAClite uses; see
//! `shared/reference/combat.md`). Speeds, cooldowns and rates are per second of game time.

use serde::{Deserialize, Serialize};

/// Every unit the simulator knows. Map files name them in snake_case (`spine_crawler`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UnitKind {
    Marine,
    Marauder,
    Medivac,
    Stalker,
    Zealot,
    Colossus,
    Zergling,
    Baneling,
    Hydralisk,
    SpineCrawler,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Race {
    Terran,
    Protoss,
    Zerg,
}

/// Armor attributes that bonus damage refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Attribute {
    Light,
    Armored,
}

/// What a unit does to its target when it fires.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Weapon {
    /// `attacks` hits of `damage` (+ `bonus` against `bonus_vs`) on one target.
    Direct {
        damage: f32,
        attacks: u8,
        bonus: f32,
        bonus_vs: Option<Attribute>,
    },
    /// Like `Direct`, and every hit also strikes hostile ground units on a segment `length` long
    /// and `width` wide through the target, perpendicular to the line of fire (colossus).
    Line {
        damage: f32,
        attacks: u8,
        bonus: f32,
        bonus_vs: Option<Attribute>,
        length: f32,
        width: f32,
    },
    /// Explodes on contact: `damage` to every hostile ground unit within `radius`; the unit dies.
    Kamikaze { damage: f32, radius: f32 },
    /// Heals friendly biological units at `rate` hp/s, paying one energy per `hp_per_energy`.
    Heal { rate: f32, hp_per_energy: f32 },
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnitStats {
    pub kind: UnitKind,
    pub name: &'static str,
    pub race: Race,
    pub hp: f32,
    pub shield: f32,
    pub armor: f32,
    pub weapon: Weapon,
    /// Seconds between attacks (0 for kamikaze and healers).
    pub cooldown: f32,
    pub speed: f32,
    /// Attack range beyond both units' edges.
    pub range: f32,
    pub radius: f32,
    pub sight: f32,
    /// How far the built-in AI looks for targets.
    pub scan: f32,
    pub attribute: Attribute,
    pub biological: bool,
    pub air: bool,
    pub hits_ground: bool,
    pub hits_air: bool,
    /// Walks over cliff cells (colossus).
    pub cliff_walker: bool,
    /// hp regenerated per second (zergling).
    pub regen: f32,
    /// Maximum energy (medivac); 0 for units without energy.
    pub max_energy: f32,
    pub start_energy: f32,
    pub energy_regen: f32,
}

/// Melee weapons reach this far beyond touching.
pub const MELEE_RANGE: f32 = 0.1;
/// A medivac's healing, hp per second (SC2 at Faster speed).
pub const MEDIVAC_HEAL_RATE: f32 = 12.6;

const fn direct(damage: f32, attacks: u8, bonus: f32, bonus_vs: Option<Attribute>) -> Weapon {
    Weapon::Direct {
        damage,
        attacks,
        bonus,
        bonus_vs,
    }
}

const BASE: UnitStats = UnitStats {
    kind: UnitKind::Marine,
    name: "marine",
    race: Race::Terran,
    hp: 45.0,
    shield: 0.0,
    armor: 0.0,
    weapon: direct(6.0, 1, 0.0, None),
    cooldown: 0.61,
    speed: 3.15,
    range: 5.0,
    radius: 0.375,
    sight: 9.0,
    scan: 9.0,
    attribute: Attribute::Light,
    biological: true,
    air: false,
    hits_ground: true,
    hits_air: true,
    cliff_walker: false,
    regen: 0.0,
    max_energy: 0.0,
    start_energy: 0.0,
    energy_regen: 0.0,
};

/// The table, indexed by `UnitKind as usize`.
static STATS: [UnitStats; 10] = [
    BASE,
    UnitStats {
        kind: UnitKind::Marauder,
        name: "marauder",
        hp: 125.0,
        armor: 1.0,
        weapon: direct(10.0, 1, 10.0, Some(Attribute::Armored)),
        cooldown: 1.07,
        range: 6.0,
        radius: 0.5625,
        sight: 10.0,
        scan: 10.0,
        attribute: Attribute::Armored,
        hits_air: false,
        ..BASE
    },
    UnitStats {
        kind: UnitKind::Medivac,
        name: "medivac",
        hp: 150.0,
        armor: 1.0,
        // Per second of the game's Faster speed, like every other rate in this table (a
        // marine fires every 0.61 s, a medivac flies 3.5 per second): 12.6 hp/s and 0.7875
        // energy/s. The Normal-speed figures (9 hp/s, 0.5625/s) made healing 1.4x too slow.
        weapon: Weapon::Heal {
            rate: MEDIVAC_HEAL_RATE,
            hp_per_energy: 3.0,
        },
        cooldown: 0.0,
        speed: 3.5,
        range: 4.0,
        radius: 0.75,
        sight: 11.0,
        scan: 11.0,
        attribute: Attribute::Armored,
        biological: false,
        air: true,
        hits_ground: false,
        hits_air: false,
        max_energy: 200.0,
        start_energy: 50.0,
        energy_regen: 0.7875,
        ..BASE
    },
    UnitStats {
        kind: UnitKind::Stalker,
        name: "stalker",
        race: Race::Protoss,
        hp: 80.0,
        shield: 80.0,
        armor: 1.0,
        weapon: direct(13.0, 1, 5.0, Some(Attribute::Armored)),
        cooldown: 1.34,
        speed: 4.13,
        range: 6.0,
        radius: 0.625,
        sight: 10.0,
        scan: 10.0,
        attribute: Attribute::Armored,
        biological: false,
        ..BASE
    },
    UnitStats {
        kind: UnitKind::Zealot,
        name: "zealot",
        race: Race::Protoss,
        hp: 100.0,
        shield: 50.0,
        armor: 1.0,
        weapon: direct(8.0, 2, 0.0, None),
        cooldown: 0.86,
        range: MELEE_RANGE,
        radius: 0.5,
        hits_air: false,
        ..BASE
    },
    UnitStats {
        kind: UnitKind::Colossus,
        name: "colossus",
        race: Race::Protoss,
        hp: 200.0,
        shield: 150.0,
        armor: 1.0,
        weapon: Weapon::Line {
            damage: 10.0,
            attacks: 2,
            bonus: 5.0,
            bonus_vs: Some(Attribute::Light),
            length: 2.8,
            width: 0.3,
        },
        cooldown: 1.07,
        range: 7.0,
        radius: 1.0,
        sight: 10.0,
        scan: 10.0,
        attribute: Attribute::Armored,
        biological: false,
        hits_air: false,
        cliff_walker: true,
        ..BASE
    },
    UnitStats {
        kind: UnitKind::Zergling,
        name: "zergling",
        race: Race::Zerg,
        hp: 35.0,
        weapon: direct(5.0, 1, 0.0, None),
        cooldown: 0.497,
        speed: 4.13,
        range: MELEE_RANGE,
        sight: 8.0,
        scan: 8.0,
        hits_air: false,
        regen: 0.38,
        ..BASE
    },
    UnitStats {
        kind: UnitKind::Baneling,
        name: "baneling",
        race: Race::Zerg,
        hp: 30.0,
        weapon: Weapon::Kamikaze {
            damage: 80.0,
            radius: 2.2,
        },
        cooldown: 0.0,
        range: 0.25,
        sight: 8.0,
        scan: 8.0,
        hits_air: false,
        ..BASE
    },
    UnitStats {
        kind: UnitKind::Hydralisk,
        name: "hydralisk",
        race: Race::Zerg,
        hp: 90.0,
        weapon: direct(12.0, 1, 0.0, None),
        cooldown: 0.59,
        radius: 0.625,
        ..BASE
    },
    UnitStats {
        kind: UnitKind::SpineCrawler,
        name: "spine_crawler",
        race: Race::Zerg,
        hp: 300.0,
        armor: 2.0,
        weapon: direct(25.0, 1, 0.0, None),
        cooldown: 1.32,
        speed: 0.0,
        range: 7.0,
        radius: 0.5,
        sight: 11.0,
        scan: 10.0,
        attribute: Attribute::Armored,
        hits_air: false,
        ..BASE
    },
];

impl UnitKind {
    pub const ALL: [UnitKind; 10] = [
        UnitKind::Marine,
        UnitKind::Marauder,
        UnitKind::Medivac,
        UnitKind::Stalker,
        UnitKind::Zealot,
        UnitKind::Colossus,
        UnitKind::Zergling,
        UnitKind::Baneling,
        UnitKind::Hydralisk,
        UnitKind::SpineCrawler,
    ];

    #[inline]
    pub fn stats(self) -> &'static UnitStats {
        &STATS[self as usize]
    }

    pub fn name(self) -> &'static str {
        self.stats().name
    }

    pub fn is_healer(self) -> bool {
        matches!(self.stats().weapon, Weapon::Heal { .. })
    }

    /// Melee units reach only just past touching.
    pub fn is_melee(self) -> bool {
        self.stats().range <= 0.3
    }
}

impl UnitStats {
    /// Whether a unit of these stats can shoot `target`.
    #[inline]
    pub fn can_hit(&self, target: &UnitStats) -> bool {
        if target.air {
            self.hits_air
        } else {
            self.hits_ground
        }
    }

    /// Damage of one hit on `target` before shields and armor.
    #[inline]
    pub fn hit_damage(&self, target: &UnitStats) -> f32 {
        let (damage, bonus, bonus_vs) = match self.weapon {
            Weapon::Direct {
                damage,
                bonus,
                bonus_vs,
                ..
            }
            | Weapon::Line {
                damage,
                bonus,
                bonus_vs,
                ..
            } => (damage, bonus, bonus_vs),
            Weapon::Kamikaze { damage, .. } => (damage, 0.0, None),
            Weapon::Heal { .. } => (0.0, 0.0, None),
        };
        if bonus_vs == Some(target.attribute) {
            damage + bonus
        } else {
            damage
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_is_indexed_by_kind() {
        for kind in UnitKind::ALL {
            assert_eq!(kind.stats().kind, kind, "{kind:?}");
        }
    }

    #[test]
    fn bonus_damage_applies_to_the_right_attribute() {
        let marauder = UnitKind::Marauder.stats();
        assert_eq!(marauder.hit_damage(UnitKind::Stalker.stats()), 20.0);
        assert_eq!(marauder.hit_damage(UnitKind::Zealot.stats()), 10.0);
        let colossus = UnitKind::Colossus.stats();
        assert_eq!(colossus.hit_damage(UnitKind::Zergling.stats()), 15.0);
        assert!(!UnitKind::Zealot.stats().can_hit(UnitKind::Medivac.stats()));
        assert!(UnitKind::Marine.stats().can_hit(UnitKind::Medivac.stats()));
        assert!(UnitKind::Zealot.is_melee() && UnitKind::Baneling.is_melee());
        assert!(!UnitKind::Marine.is_melee());
    }
}
