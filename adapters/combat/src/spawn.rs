//! Start-of-episode placement: block formations at the map's start points for fixed maps;
//! drawn teams with "reflect" or "surround" starts for SMACv2-style procedural maps.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::map::{MapSpec, Procedural, Roster};
use crate::sim::Unit;
use crate::terrain::Terrain;
use crate::units::UnitKind;

/// Fills `units` (allies first) for a new episode; returns the AI's attack-move goal.
pub fn spawn(map: &MapSpec, rng: &mut ChaCha8Rng, units: &mut Vec<Unit>) -> (f32, f32) {
    units.clear();
    match &map.roster {
        Roster::Fixed { allies, enemies } => {
            formation(map, allies, false, map.ally_start, rng, units);
            formation(map, enemies, true, map.enemy_start, rng, units);
            map.ally_start
        }
        Roster::Procedural(p) => procedural(map, p, rng, units),
    }
}

/// A block of columns centred on `start`, jittered a little per seed.
fn formation(
    map: &MapSpec,
    kinds: &[UnitKind],
    enemy: bool,
    start: (f32, f32),
    rng: &mut ChaCha8Rng,
    units: &mut Vec<Unit>,
) {
    let n = kinds.len();
    let rows = (n as f32).sqrt().ceil() as usize;
    let cols = n.div_ceil(rows);
    let spacing = kinds
        .iter()
        .map(|k| k.stats().radius * 2.0)
        .fold(0.0, f32::max)
        + 0.25;
    let facing = if enemy { 1.0 } else { -1.0 };
    for (i, &kind) in kinds.iter().enumerate() {
        let (col, row) = (i / rows, i % rows);
        let jx = rng.random_range(-0.15..0.15) * spacing;
        let jy = rng.random_range(-0.15..0.15) * spacing;
        let x = start.0 + facing * (col as f32 - (cols - 1) as f32 / 2.0) * spacing + jx;
        let y = start.1 + (row as f32 - (rows - 1) as f32 / 2.0) * spacing + jy;
        units.push(placed(&map.terrain, kind, enemy, x, y));
    }
}

fn placed(terrain: &Terrain, kind: UnitKind, enemy: bool, x: f32, y: f32) -> Unit {
    let s = kind.stats();
    let x = x.clamp(s.radius, terrain.width - s.radius);
    let y = y.clamp(s.radius, terrain.height - s.radius);
    let (x, y) = terrain.nearest_walkable(s, x, y);
    Unit::new(kind, enemy, x, y)
}

fn draw_kind(p: &Procedural, rng: &mut ChaCha8Rng) -> UnitKind {
    let total: f64 = p.weights.values().sum();
    let mut r = rng.random_range(0.0..total);
    for (&kind, &w) in &p.weights {
        if r < w {
            return kind;
        }
        r -= w;
    }
    *p.weights
        .keys()
        .next_back()
        .expect("procedural weights are validated non-empty")
}

fn procedural(
    map: &MapSpec,
    p: &Procedural,
    rng: &mut ChaCha8Rng,
    units: &mut Vec<Unit>,
) -> (f32, f32) {
    let allies: Vec<UnitKind> = (0..p.n_allies).map(|_| draw_kind(p, rng)).collect();
    // The enemy mirrors the allied team; extra enemies are drawn from the same weights.
    let enemies: Vec<UnitKind> = (0..p.n_enemies)
        .map(|e| allies.get(e).copied().unwrap_or_else(|| draw_kind(p, rng)))
        .collect();
    let (w, h) = (map.width, map.height);
    let surround = rng.random_bool(p.surround_probability);
    if surround {
        let (cx, cy) = (w / 2.0, h / 2.0);
        for &k in &allies {
            let (x, y) = (
                cx + rng.random_range(-2.0..2.0),
                cy + rng.random_range(-2.0..2.0),
            );
            units.push(placed(&map.terrain, k, false, x, y));
        }
        let offset = w.min(h) * 0.25;
        let corners = [(1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)];
        for (e, &k) in enemies.iter().enumerate() {
            let (sx, sy) = corners[e % 4];
            let (x, y) = (
                cx + sx * offset + rng.random_range(-1.5..1.5),
                cy + sy * offset + rng.random_range(-1.5..1.5),
            );
            units.push(placed(&map.terrain, k, true, x, y));
        }
        (cx, cy)
    } else {
        let mut sum = (0.0, 0.0);
        let mut spots = Vec::with_capacity(p.n_enemies);
        for &k in &allies {
            let (x, y) = (
                rng.random_range(w * 0.06..w * 0.44),
                rng.random_range(h * 0.2..h * 0.8),
            );
            let u = placed(&map.terrain, k, false, x, y);
            sum = (sum.0 + u.x, sum.1 + u.y);
            spots.push((x, y));
            units.push(u);
        }
        for (e, &k) in enemies.iter().enumerate() {
            let (x, y) = spots.get(e).copied().unwrap_or_else(|| {
                (
                    rng.random_range(w * 0.06..w * 0.44),
                    rng.random_range(h * 0.2..h * 0.8),
                )
            });
            units.push(placed(&map.terrain, k, true, w - x, y));
        }
        let n = p.n_allies as f32;
        (sum.0 / n, sum.1 / n)
    }
}
