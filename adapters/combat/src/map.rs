//! Maps as data: TOML files naming the teams, start points, step limit and terrain. The SMAC
//! registry and the SMACv2-style procedural scenarios are built in (embedded files); a
//! `maps_dir` adds or overrides maps without recompiling.
//!
//! ```toml
//! episode_limit = 60
//! allies = [{ unit = "marine", count = 3 }]
//! enemies = [{ unit = "marine", count = 3 }]
//! # optional: size = [32, 32], ally_start = [9, 16], enemy_start = [23, 16],
//! # type_one_hot = true, terrain = """ rows, top first: . ground, ^ cliff, # blocked """
//! ```

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;

use crate::error::CombatError;
use crate::terrain::Terrain;
use crate::units::{Race, UnitKind};

macro_rules! builtin {
    ($($name:literal),* $(,)?) => {
        &[$(($name, include_str!(concat!("../maps/", $name, ".toml")))),*]
    };
}

/// Built-in map files, by name.
pub const BUILTIN_MAPS: &[(&str, &str)] = builtin!(
    "3m",
    "8m",
    "25m",
    "5m_vs_6m",
    "8m_vs_9m",
    "10m_vs_11m",
    "27m_vs_30m",
    "MMM",
    "MMM2",
    "2s3z",
    "3s5z",
    "3s5z_vs_3s6z",
    "3s_vs_3z",
    "3s_vs_4z",
    "3s_vs_5z",
    "2m_vs_1z",
    "6h_vs_8z",
    "corridor",
    "2c_vs_64zg",
    "2s_vs_1sc",
    "bane_vs_bane",
    "so_many_baneling",
    "protoss_5v5",
    "terran_5v5",
    "zerg_5v5",
    "protoss_10v11",
    "terran_10v11",
    "zerg_10v11",
);

/// Names of the built-in maps, in registry order.
pub fn map_names() -> Vec<String> {
    BUILTIN_MAPS.iter().map(|(n, _)| (*n).to_string()).collect()
}

/// Names of the `*.toml` maps in `dir`, sorted.
pub fn map_names_in(dir: &Path) -> Result<Vec<String>, CombatError> {
    let entries = std::fs::read_dir(dir).map_err(|source| CombatError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    let mut names: Vec<String> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
        .collect();
    names.sort();
    Ok(names)
}

/// The most units a team may have: SMAC's largest map has 64 (2c_vs_64zg); beyond a few
/// hundred the per-agent observations (which grow with the square of the unit count) stop
/// fitting in memory.
pub const MAX_TEAM: usize = 128;

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Group {
    pub unit: UnitKind,
    pub count: usize,
}

/// SMACv2-style team generation.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Procedural {
    pub race: Race,
    pub n_allies: usize,
    pub n_enemies: usize,
    /// Unit-type probabilities; every unit must belong to `race`.
    pub weights: BTreeMap<UnitKind, f64>,
    /// Probability of a "surround" start (else "reflect").
    #[serde(default = "half")]
    pub surround_probability: f64,
}

fn half() -> f64 {
    0.5
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct MapFile {
    #[serde(default)]
    description: String,
    episode_limit: usize,
    #[serde(default = "default_size")]
    size: [f32; 2],
    ally_start: Option<[f32; 2]>,
    enemy_start: Option<[f32; 2]>,
    #[serde(default)]
    allies: Vec<Group>,
    #[serde(default)]
    enemies: Vec<Group>,
    type_one_hot: Option<bool>,
    terrain: Option<String>,
    procedural: Option<Procedural>,
}

fn default_size() -> [f32; 2] {
    [32.0, 32.0]
}

/// Who fights: fixed teams, or teams drawn per episode.
#[derive(Debug, Clone, PartialEq)]
pub enum Roster {
    Fixed {
        allies: Vec<UnitKind>,
        enemies: Vec<UnitKind>,
    },
    Procedural(Procedural),
}

/// A validated map.
#[derive(Debug, Clone, PartialEq)]
pub struct MapSpec {
    pub name: String,
    pub description: String,
    pub episode_limit: usize,
    pub width: f32,
    pub height: f32,
    pub ally_start: (f32, f32),
    pub enemy_start: (f32, f32),
    pub roster: Roster,
    pub terrain: Terrain,
    /// Unit types with a one-hot slot in obs and state (empty: no type features).
    pub types: Vec<UnitKind>,
}

impl MapSpec {
    pub fn n_allies(&self) -> usize {
        match &self.roster {
            Roster::Fixed { allies, .. } => allies.len(),
            Roster::Procedural(p) => p.n_allies,
        }
    }

    pub fn n_enemies(&self) -> usize {
        match &self.roster {
            Roster::Fixed { enemies, .. } => enemies.len(),
            Roster::Procedural(p) => p.n_enemies,
        }
    }

    pub fn is_procedural(&self) -> bool {
        matches!(self.roster, Roster::Procedural(_))
    }

    /// Whether either team can field protoss units (which have shield features).
    pub fn shields(&self) -> (bool, bool) {
        let protoss = |kinds: &[UnitKind]| {
            kinds
                .iter()
                .any(|k| k.stats().race == crate::units::Race::Protoss)
        };
        match &self.roster {
            Roster::Fixed { allies, enemies } => (protoss(allies), protoss(enemies)),
            Roster::Procedural(p) => {
                let s = p.race == Race::Protoss;
                (s, s)
            }
        }
    }

    /// Parses a map file's text; `path` names it in errors.
    pub fn parse(name: &str, path: &str, text: &str) -> Result<Self, CombatError> {
        let file: MapFile =
            toml::from_str(text).map_err(|e| CombatError::map_file(path, e.to_string()))?;
        let err = |reason: String| CombatError::map_file(path, reason);
        if file.episode_limit == 0 {
            return Err(err("`episode_limit` must be positive".into()));
        }
        let [width, height] = file.size;
        if !(width >= 4.0 && height >= 4.0 && width <= 256.0 && height <= 256.0) {
            return Err(err(format!(
                "`size` {width} x {height} must be between 4 and 256 on each side"
            )));
        }
        let terrain = match &file.terrain {
            Some(text) => {
                Terrain::parse(width, height, text).map_err(|e| err(format!("`terrain`: {e}")))?
            }
            None => Terrain::open(width, height),
        };
        let point = |p: Option<[f32; 2]>, default: (f32, f32), field: &str| {
            let (x, y) = p.map_or(default, |[x, y]| (x, y));
            if terrain.in_bounds(x, y) {
                Ok((x, y))
            } else {
                Err(err(format!(
                    "`{field}` ({x}, {y}) lies outside the {width} x {height} map"
                )))
            }
        };
        let ally_start = point(file.ally_start, (width * 0.28, height * 0.5), "ally_start")?;
        let enemy_start = point(
            file.enemy_start,
            (width * 0.72, height * 0.5),
            "enemy_start",
        )?;
        let (roster, types) = match file.procedural {
            Some(p) => {
                if !file.allies.is_empty() || !file.enemies.is_empty() {
                    return Err(err(
                        "a procedural map draws its teams; remove `allies` and `enemies`".into(),
                    ));
                }
                if p.n_allies == 0 || p.n_enemies == 0 {
                    return Err(err(
                        "`procedural.n_allies` and `n_enemies` must be positive".into(),
                    ));
                }
                if p.n_allies.max(p.n_enemies) > MAX_TEAM {
                    return Err(err(format!(
                        "`procedural.n_allies` and `n_enemies` may be at most {MAX_TEAM}"
                    )));
                }
                let total: f64 = p.weights.values().sum();
                if p.weights.values().any(|w| !w.is_finite() || *w < 0.0)
                    || !total.is_finite()
                    || total <= 0.0
                {
                    return Err(err(
                        "`procedural.weights` must be finite and non-negative with a positive, \
                         finite sum"
                            .into(),
                    ));
                }
                if let Some(k) = p.weights.keys().find(|k| k.stats().race != p.race) {
                    return Err(err(format!(
                        "`procedural.weights` names {} which is not {:?}",
                        k.name(),
                        p.race
                    )));
                }
                if !(0.0..=1.0).contains(&p.surround_probability) {
                    return Err(err(
                        "`procedural.surround_probability` must be in [0, 1]".into()
                    ));
                }
                let types: Vec<UnitKind> = p.weights.keys().copied().collect();
                (Roster::Procedural(p), types)
            }
            None => {
                for (team, groups) in [("allies", &file.allies), ("enemies", &file.enemies)] {
                    let n = groups.iter().fold(0usize, |n, g| n.saturating_add(g.count));
                    if n > MAX_TEAM {
                        return Err(err(format!(
                            "`{team}` has {n} units; a team may have at most {MAX_TEAM}"
                        )));
                    }
                }
                let expand = |groups: &[Group]| -> Vec<UnitKind> {
                    groups
                        .iter()
                        .flat_map(|g| std::iter::repeat_n(g.unit, g.count))
                        .collect()
                };
                let (allies, enemies) = (expand(&file.allies), expand(&file.enemies));
                if allies.is_empty() || enemies.is_empty() {
                    return Err(err(
                        "both `allies` and `enemies` need at least one unit".into()
                    ));
                }
                // SMAC gives type features only to maps where a team mixes unit types.
                let mixed = |k: &[UnitKind]| k.iter().any(|u| *u != k[0]);
                let one_hot = file
                    .type_one_hot
                    .unwrap_or(mixed(&allies) || mixed(&enemies));
                let mut types: Vec<UnitKind> = Vec::new();
                if one_hot {
                    for k in allies.iter().chain(&enemies) {
                        if !types.contains(k) {
                            types.push(*k);
                        }
                    }
                }
                (Roster::Fixed { allies, enemies }, types)
            }
        };
        Ok(Self {
            name: name.to_string(),
            description: file.description,
            episode_limit: file.episode_limit,
            width,
            height,
            ally_start,
            enemy_start,
            roster,
            terrain,
            types,
        })
    }

    /// Loads `name` from `maps_dir` (if given and it holds `<name>.toml`) or the built-ins.
    pub fn load(name: &str, maps_dir: Option<&Path>) -> Result<Self, CombatError> {
        if let Some(dir) = maps_dir {
            let path = dir.join(format!("{name}.toml"));
            if path.is_file() {
                let text = std::fs::read_to_string(&path).map_err(|source| CombatError::Io {
                    path: path.display().to_string(),
                    source,
                })?;
                return Self::parse(name, &path.display().to_string(), &text);
            }
        }
        if let Some((_, text)) = BUILTIN_MAPS.iter().find(|(n, _)| *n == name) {
            return Self::parse(name, &format!("<built-in>/{name}.toml"), text);
        }
        let mut available = map_names();
        if let Some(dir) = maps_dir {
            available.extend(map_names_in(dir)?);
        }
        Err(CombatError::UnknownMap {
            name: name.to_string(),
            available,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_map_parses() {
        for (name, text) in BUILTIN_MAPS {
            let map = MapSpec::parse(name, name, text).unwrap_or_else(|e| panic!("{e}"));
            assert!(map.n_allies() > 0 && map.n_enemies() > 0);
        }
        assert_eq!(map_names().len(), 28);
    }

    #[test]
    fn unknown_map_lists_the_available_ones() {
        let err = MapSpec::load("4m", None).unwrap_err().to_string();
        assert!(
            err.contains("unknown map `4m`") && err.contains("3m, 8m"),
            "{err}"
        );
    }

    #[test]
    fn bad_files_name_the_file_and_field() {
        let err = MapSpec::parse(
            "x",
            "maps/x.toml",
            "episode_limit = 5\nallies = [{ unit = \"marin\", count = 1 }]\nenemies = []",
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("maps/x.toml") && err.contains("marine"),
            "{err}"
        );
        let err = MapSpec::parse("x", "x.toml", "episode_limit = 5\nspeed = 3").unwrap_err();
        assert!(err.to_string().contains("speed"), "{err}");
    }

    #[test]
    fn procedural_weights_must_be_finite() {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/maps/protoss_5v5.toml"
        ))
        .unwrap();
        assert!(MapSpec::parse("p", "p.toml", &text).is_ok());
        for bad in ["colossus = inf", "colossus = nan", "colossus = -0.1"] {
            let text = text.replace("colossus = 0.10", bad);
            let err = MapSpec::parse("p", "p.toml", &text)
                .unwrap_err()
                .to_string();
            assert!(
                err.contains("p.toml") && err.contains("procedural.weights"),
                "{bad}: {err}"
            );
        }
    }

    #[test]
    fn teams_and_terrain_have_a_size_limit() {
        let big = "episode_limit = 5\nallies = [{ unit = \"marine\", count = 129 }]\n\
                   enemies = [{ unit = \"marine\", count = 1 }]";
        let err = MapSpec::parse("x", "x.toml", big).unwrap_err().to_string();
        assert!(
            err.contains("x.toml") && err.contains("at most 128"),
            "{err}"
        );
        let ok = big.replace("129", "128");
        assert!(MapSpec::parse("x", "x.toml", &ok).is_ok());
        let rows = format!("{}\n", ".".repeat(64)).repeat(65);
        let terrain = format!("size = [64, 64]\nterrain = \"\"\"\n{rows}\"\"\"\n");
        let err = MapSpec::parse("x", "x.toml", &format!("{terrain}{ok}"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("`terrain`") && err.contains("65 x 64"),
            "{err}"
        );
    }

    #[test]
    fn type_features_follow_smac() {
        let types = |n: &str| MapSpec::load(n, None).unwrap().types.len();
        assert_eq!(types("3m"), 0);
        assert_eq!(types("3s_vs_5z"), 0);
        assert_eq!(types("MMM"), 3);
        assert_eq!(types("2s3z"), 2);
        assert_eq!(types("bane_vs_bane"), 2);
        assert_eq!(types("protoss_5v5"), 3);
    }
}
