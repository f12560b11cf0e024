//! Path steering on maps with terrain: all-pairs grid distances per mobility class, so a ground
//! unit walks around a cliff (through a ramp) instead of pressing against it.
//!
//! Built once per terrain and shared; a step only reads it.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex, OnceLock};

use crate::terrain::{Cell, Terrain};
use crate::units::UnitStats;

const UNREACHABLE: u16 = u16::MAX;

/// Which cells a unit may enter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mobility {
    Ground,
    CliffWalker,
    Air,
}

impl Mobility {
    pub fn of(stats: &UnitStats) -> Self {
        if stats.air {
            Self::Air
        } else if stats.cliff_walker {
            Self::CliffWalker
        } else {
            Self::Ground
        }
    }

    fn enters(self, cell: Cell) -> bool {
        matches!(
            (self, cell),
            (_, Cell::Ground) | (Self::Air, _) | (Self::CliffWalker, Cell::Cliff)
        )
    }
}

/// Distances (in cell steps, 8-connected) from every cell to every cell, for one mobility.
#[derive(Debug)]
struct DistanceTable {
    cells: usize,
    /// `dist[goal * cells + from]`.
    dist: Vec<u16>,
}

#[derive(Debug)]
pub struct NavGrid {
    terrain: Terrain,
    ground: DistanceTable,
    cliff_walker: DistanceTable,
}

const NEIGHBOURS: [(i32, i32); 8] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (1, -1),
    (-1, 1),
    (-1, -1),
];

impl NavGrid {
    /// The shared grid for `terrain` (built on first use).
    pub fn shared(terrain: &Terrain) -> Arc<NavGrid> {
        static CACHE: OnceLock<Mutex<HashMap<String, Arc<NavGrid>>>> = OnceLock::new();
        let key = format!(
            "{}x{}\n{}",
            terrain.width,
            terrain.height,
            terrain.to_text()
        );
        let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
        let mut guard = match cache.lock() {
            Ok(g) => g,
            Err(poisoned) => poisoned.into_inner(),
        };
        guard
            .entry(key)
            .or_insert_with(|| Arc::new(NavGrid::build(terrain)))
            .clone()
    }

    fn build(terrain: &Terrain) -> Self {
        Self {
            terrain: terrain.clone(),
            ground: table(terrain, Mobility::Ground),
            cliff_walker: table(terrain, Mobility::CliffWalker),
        }
    }

    fn cell_index(&self, x: f32, y: f32) -> usize {
        let t = &self.terrain;
        let col = ((x / t.width * t.cols as f32).max(0.0) as usize).min(t.cols - 1);
        let row = ((y / t.height * t.rows as f32).max(0.0) as usize).min(t.rows - 1);
        row * t.cols + col
    }

    fn centre(&self, index: usize) -> (f32, f32) {
        let (cw, ch) = self.terrain.cell_size();
        let (col, row) = (index % self.terrain.cols, index / self.terrain.cols);
        ((col as f32 + 0.5) * cw, (row as f32 + 0.5) * ch)
    }

    /// The point a unit at `from` should head for to reach `to`: `to` itself when walking
    /// straight makes progress, else the centre of the neighbouring cell closest to the goal.
    pub fn waypoint(&self, mobility: Mobility, from: (f32, f32), to: (f32, f32)) -> (f32, f32) {
        let table = match mobility {
            Mobility::Air => return to,
            Mobility::Ground => &self.ground,
            Mobility::CliffWalker => &self.cliff_walker,
        };
        let (cs, cg) = (self.cell_index(from.0, from.1), self.cell_index(to.0, to.1));
        if cs == cg {
            return to;
        }
        let dist = &table.dist[cg * table.cells..(cg + 1) * table.cells];
        if dist[cs] == UNREACHABLE {
            return to;
        }
        let (dx, dy) = (to.0 - from.0, to.1 - from.1);
        let len = (dx * dx + dy * dy).sqrt().max(1e-6);
        let (cw, _) = self.terrain.cell_size();
        let ahead = self.cell_index(from.0 + dx / len * cw, from.1 + dy / len * cw);
        if dist[ahead] != UNREACHABLE && dist[ahead] < dist[cs] {
            return to;
        }
        let (cols, rows) = (self.terrain.cols as i32, self.terrain.rows as i32);
        let (col, row) = (
            (cs % self.terrain.cols) as i32,
            (cs / self.terrain.cols) as i32,
        );
        let mut best = (dist[cs], cs);
        for (nx, ny) in NEIGHBOURS {
            let (c, r) = (col + nx, row + ny);
            if c < 0 || r < 0 || c >= cols || r >= rows {
                continue;
            }
            let n = (r * cols + c) as usize;
            if dist[n] < best.0 {
                best = (dist[n], n);
            }
        }
        if best.1 == cs {
            to
        } else {
            self.centre(best.1)
        }
    }
}

/// Breadth-first distances from every goal cell; diagonal steps only where both orthogonal
/// neighbours are open, so paths never cut a blocked corner.
fn table(terrain: &Terrain, mobility: Mobility) -> DistanceTable {
    let (cols, rows) = (terrain.cols, terrain.rows);
    let cells = cols * rows;
    let (cw, ch) = terrain.cell_size();
    let open: Vec<bool> = (0..cells)
        .map(|i| {
            let (c, r) = (i % cols, i / cols);
            mobility.enters(terrain.cell((c as f32 + 0.5) * cw, (r as f32 + 0.5) * ch))
        })
        .collect();
    let mut dist = vec![UNREACHABLE; cells * cells];
    let mut queue = VecDeque::with_capacity(cells);
    for goal in 0..cells {
        if !open[goal] {
            continue;
        }
        let d = &mut dist[goal * cells..(goal + 1) * cells];
        d[goal] = 0;
        queue.clear();
        queue.push_back(goal);
        while let Some(i) = queue.pop_front() {
            let (c, r) = ((i % cols) as i32, (i / cols) as i32);
            for (nx, ny) in NEIGHBOURS {
                let (x, y) = (c + nx, r + ny);
                if x < 0 || y < 0 || x >= cols as i32 || y >= rows as i32 {
                    continue;
                }
                let n = y as usize * cols + x as usize;
                if !open[n] || d[n] != UNREACHABLE {
                    continue;
                }
                if nx != 0 && ny != 0 {
                    let side_a = r as usize * cols + x as usize;
                    let side_b = y as usize * cols + c as usize;
                    if !open[side_a] || !open[side_b] {
                        continue;
                    }
                }
                d[n] = d[i] + 1;
                queue.push_back(n);
            }
        }
    }
    DistanceTable { cells, dist }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::units::UnitKind;

    #[test]
    fn ground_units_route_through_the_ramp_and_colossi_go_straight() {
        // A cliff wall at x = 2 with a gap (ramp) at the bottom row.
        let terrain = Terrain::parse(5.0, 5.0, "..^..\n..^..\n..^..\n..^..\n.....").unwrap();
        let nav = NavGrid::shared(&terrain);
        let ling = Mobility::of(UnitKind::Zergling.stats());
        let (wx, wy) = nav.waypoint(ling, (4.5, 3.5), (0.5, 3.5));
        assert!(wy < 3.5, "heads down toward the ramp, got ({wx}, {wy})");
        let colossus = Mobility::of(UnitKind::Colossus.stats());
        assert_eq!(nav.waypoint(colossus, (4.5, 3.5), (0.5, 3.5)), (0.5, 3.5));
    }
}
