//! The walkable grid: open ground, cliffs (crossed only by cliff walkers and air units) and
//! blocked cells (air only), on square cells of the map's size.

use crate::units::UnitStats;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cell {
    Ground,
    Cliff,
    Blocked,
}

impl Cell {
    fn from_char(c: char) -> Option<Self> {
        match c {
            '.' => Some(Self::Ground),
            '^' => Some(Self::Cliff),
            '#' => Some(Self::Blocked),
            _ => None,
        }
    }

    fn to_char(self) -> char {
        match self {
            Self::Ground => '.',
            Self::Cliff => '^',
            Self::Blocked => '#',
        }
    }
}

/// The most terrain cells a map may have: navigation keeps a distance table of cells^2 `u16`s
/// per mobility (64 x 64 cells: 32 MiB each, and no path longer than a `u16`). SMAC's
/// terrain maps here use 32 x 32.
pub const MAX_CELLS: usize = 4096;

#[derive(Debug, Clone, PartialEq)]
pub struct Terrain {
    pub width: f32,
    pub height: f32,
    pub cols: usize,
    pub rows: usize,
    /// Row-major from y = 0 upwards; empty means all ground.
    cells: Vec<Cell>,
}

impl Terrain {
    pub fn open(width: f32, height: f32) -> Self {
        Self {
            width,
            height,
            cols: 1,
            rows: 1,
            cells: Vec::new(),
        }
    }

    /// Parses rows written top (largest y) first: `.` ground, `^` cliff, `#` blocked.
    pub fn parse(width: f32, height: f32, text: &str) -> Result<Self, String> {
        let lines: Vec<&str> = text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .collect();
        let rows = lines.len();
        let cols = lines.first().map_or(0, |l| l.chars().count());
        if rows == 0 || cols == 0 {
            return Err("terrain has no rows".into());
        }
        if rows.saturating_mul(cols) > MAX_CELLS {
            return Err(format!(
                "terrain has {rows} x {cols} cells; at most {MAX_CELLS} (e.g. 64 x 64) are allowed"
            ));
        }
        let mut cells = vec![Cell::Ground; rows * cols];
        for (i, line) in lines.iter().enumerate() {
            if line.chars().count() != cols {
                return Err(format!(
                    "terrain row {} has {} cells, the first row has {cols}",
                    i + 1,
                    line.chars().count()
                ));
            }
            let row = rows - 1 - i;
            for (col, c) in line.chars().enumerate() {
                cells[row * cols + col] = Cell::from_char(c).ok_or_else(|| {
                    format!(
                        "terrain row {} has `{c}`; allowed: `.` ground, `^` cliff, `#` blocked",
                        i + 1
                    )
                })?;
            }
        }
        Ok(Self {
            width,
            height,
            cols,
            rows,
            cells,
        })
    }

    pub fn is_open(&self) -> bool {
        self.cells.is_empty()
    }

    #[inline]
    pub fn in_bounds(&self, x: f32, y: f32) -> bool {
        x >= 0.0 && y >= 0.0 && x < self.width && y < self.height
    }

    #[inline]
    pub fn cell(&self, x: f32, y: f32) -> Cell {
        if self.cells.is_empty() {
            return Cell::Ground;
        }
        let col = ((x / self.width * self.cols as f32) as usize).min(self.cols - 1);
        let row = ((y / self.height * self.rows as f32) as usize).min(self.rows - 1);
        self.cells[row * self.cols + col]
    }

    /// Whether a unit with `stats` may stand at (x, y).
    #[inline]
    pub fn walkable(&self, stats: &UnitStats, x: f32, y: f32) -> bool {
        if !self.in_bounds(x, y) {
            return false;
        }
        match self.cell(x, y) {
            Cell::Ground => true,
            Cell::Cliff => stats.cliff_walker || stats.air,
            Cell::Blocked => stats.air,
        }
    }

    /// The centre of the walkable cell nearest to (x, y) for `stats` (or (x, y) if walkable).
    pub fn nearest_walkable(&self, stats: &UnitStats, x: f32, y: f32) -> (f32, f32) {
        if self.walkable(stats, x, y) {
            return (x, y);
        }
        let (cw, ch) = self.cell_size();
        let mut best = (f32::INFINITY, x, y);
        for row in 0..self.rows {
            for col in 0..self.cols {
                let cx = (col as f32 + 0.5) * cw;
                let cy = (row as f32 + 0.5) * ch;
                if self.walkable(stats, cx, cy) {
                    let d = (cx - x).powi(2) + (cy - y).powi(2);
                    if d < best.0 {
                        best = (d, cx, cy);
                    }
                }
            }
        }
        (best.1, best.2)
    }

    pub fn cell_size(&self) -> (f32, f32) {
        (
            self.width / self.cols as f32,
            self.height / self.rows as f32,
        )
    }

    /// Non-ground cells as (col, row, cell), for rendering.
    pub fn features(&self) -> impl Iterator<Item = (usize, usize, Cell)> + '_ {
        self.cells
            .iter()
            .enumerate()
            .filter(|(_, c)| **c != Cell::Ground)
            .map(|(i, c)| (i % self.cols, i / self.cols, *c))
    }

    /// The grid as map-file text (top row first).
    pub fn to_text(&self) -> String {
        let mut out = String::new();
        for row in (0..self.rows).rev() {
            for col in 0..self.cols {
                out.push(self.cells[row * self.cols + col].to_char());
            }
            out.push('\n');
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::units::UnitKind;

    #[test]
    fn cliffs_stop_zerglings_but_not_colossi_or_air() {
        let t = Terrain::parse(4.0, 2.0, "..^#\n....").unwrap();
        let (ling, colossus, medivac) = (
            UnitKind::Zergling.stats(),
            UnitKind::Colossus.stats(),
            UnitKind::Medivac.stats(),
        );
        assert!(t.walkable(ling, 2.5, 0.5));
        assert!(!t.walkable(ling, 2.5, 1.5));
        assert!(t.walkable(colossus, 2.5, 1.5) && !t.walkable(colossus, 3.5, 1.5));
        assert!(t.walkable(medivac, 3.5, 1.5));
        assert!(!t.walkable(medivac, 4.5, 1.5), "out of bounds");
        assert_eq!(t.nearest_walkable(ling, 3.6, 1.6), (3.5, 0.5));
        assert_eq!(t.to_text(), "..^#\n....\n");
    }

    #[test]
    fn bad_terrain_names_the_row_and_the_allowed_cells() {
        let err = Terrain::parse(2.0, 2.0, "..\n.x").unwrap_err();
        assert!(err.contains("row 2") && err.contains("`^` cliff"), "{err}");
        assert!(Terrain::parse(2.0, 2.0, "..\n...").is_err());
    }
}
