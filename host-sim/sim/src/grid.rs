//! A uniform grid over the floor, so that sensing and the pair metrics cost
//! O(N) per tick at bounded density instead of O(N²).
//!
//! Cells are squares of side `cell_m` ≥ the sensing range, so every robot
//! within range of a point lies in the 3 × 3 cells around it. The grid is a
//! vector of (cell, robot) sorted once per tick, and a query is three binary
//! searches (one per column of cells): no hash map, so nothing depends on
//! an iteration order, and the candidates come back sorted by robot id, the
//! order in which the all-pairs scan it replaces inserted neighbours (the
//! firmware's APF sums in insertion order, so the order is part of the
//! result).

/// Robots bucketed by cell.
#[derive(Clone, Debug, Default)]
pub struct Grid {
    cell_m: f64,
    /// (column, row, robot), sorted.
    entries: Vec<(i64, i64, usize)>,
}

impl Grid {
    /// The grid of `points` (robot id, position) with cells of `cell_m`.
    pub fn build(cell_m: f64, points: impl Iterator<Item = (usize, [f64; 2])>) -> Self {
        let cell_m = if cell_m.is_finite() && cell_m > 0.0 {
            cell_m
        } else {
            1.0
        };
        let mut entries: Vec<(i64, i64, usize)> = points
            .map(|(i, p)| {
                let (c, r) = Self::cell(cell_m, p);
                (c, r, i)
            })
            .collect();
        entries.sort_unstable();
        Grid { cell_m, entries }
    }

    /// The cell of `p`; a non-finite coordinate saturates (such a robot has
    /// no neighbours worth finding, and the firmware rejects it anyway).
    fn cell(cell_m: f64, p: [f64; 2]) -> (i64, i64) {
        ((p[0] / cell_m).floor() as i64, (p[1] / cell_m).floor() as i64)
    }

    /// Every robot in the 3 × 3 cells around `p`, sorted by id, into `out`
    /// (cleared first).
    pub fn near(&self, p: [f64; 2], out: &mut Vec<usize>) {
        out.clear();
        let (c, r) = Self::cell(self.cell_m, p);
        for col in [c.saturating_sub(1), c, c.saturating_add(1)] {
            let lo = self
                .entries
                .partition_point(|&(ec, er, _)| (ec, er) < (col, r.saturating_sub(1)));
            let hi = self
                .entries
                .partition_point(|&(ec, er, _)| (ec, er) <= (col, r.saturating_add(1)));
            out.extend(self.entries.get(lo..hi).unwrap_or(&[]).iter().map(|e| e.2));
            if col == i64::MAX {
                break;
            }
        }
        out.sort_unstable();
        out.dedup();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_near_finds_every_point_within_one_cell_and_sorts_them() {
        // A pseudo-random cloud; every pair within the cell size must be
        // among each other's candidates, and candidates come sorted.
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut rnd = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 * 40.0 - 20.0
        };
        let pts: Vec<[f64; 2]> = (0..400).map(|_| [rnd(), rnd()]).collect();
        let g = Grid::build(3.0, pts.iter().copied().enumerate());
        let mut out = Vec::new();
        for (i, p) in pts.iter().enumerate() {
            g.near(*p, &mut out);
            assert!(out.windows(2).all(|w| w[0] < w[1]));
            assert!(out.contains(&i));
            for (j, q) in pts.iter().enumerate() {
                let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
                if d <= 3.0 {
                    assert!(out.contains(&j), "{i} and {j} at {d} m");
                }
            }
        }
    }

    #[test]
    fn test_extreme_coordinates_do_not_panic() {
        let pts = [[f64::MAX, -f64::MAX], [f64::NAN, 0.0], [0.0, 0.0]];
        let g = Grid::build(3.0, pts.iter().copied().enumerate());
        let mut out = Vec::new();
        g.near([0.0, 0.0], &mut out);
        assert!(out.contains(&2));
        g.near([f64::MAX, f64::MAX], &mut out);
    }
}
