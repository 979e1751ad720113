//! A uniform grid over the floor, so that sensing and the pair metrics cost
//! O(N) per tick at bounded density instead of O(N²).
//!
//! Cells are squares of side `cell_m` ≥ the sensing range, so every robot
//! within range of a point lies in the 3 × 3 cells around it. Cells go into
//! a fixed number of buckets (two to four per robot, at least 16), a column
//! of cells into consecutive buckets from a hash of the column, and the
//! robots are counting-sorted into them: a build is O(N) and a query reads
//! three runs of three buckets. There is no dense array over the floor (a
//! robot far away costs nothing) and no hash map (nothing depends on an
//! iteration order). Two cells may share a bucket; a query then also
//! returns robots from farther away, which every caller filters by distance
//! anyway. [`Grid::near`]'s candidates come back sorted by robot id, the
//! order in which the all-pairs scan the grid replaces inserted neighbours
//! (the firmware's APF sums in insertion order, so the order is part of the
//! result).

/// Robots bucketed by cell.
#[derive(Clone, Debug, Default)]
pub struct Grid {
    cell_m: f64,
    /// Buckets − 1 (the bucket count is a power of two).
    mask: usize,
    /// `ids[start[b]..start[b + 1]]` are the robots of bucket `b`.
    start: Vec<usize>,
    /// Robot ids, bucket by bucket, each bucket in the order given.
    ids: Vec<usize>,
    /// Their positions, beside them, so that a scan reads one run of memory
    /// instead of looking each robot up ([`Self::for_each_near`]).
    pts: Vec<[f64; 2]>,
    /// Scratch of [`Self::rebuild`]: (robot, bucket, position) in the order given.
    keys: Vec<(usize, usize, [f64; 2])>,
    /// Scratch of [`Self::rebuild`]: the next free slot of each bucket.
    fill: Vec<usize>,
}

impl Grid {
    /// The grid of `points` (robot id, position) with cells of `cell_m`.
    pub fn build(cell_m: f64, points: impl Iterator<Item = (usize, [f64; 2])>) -> Self {
        let mut g = Grid::default();
        g.rebuild(cell_m, points);
        g
    }

    /// [`Self::build`] into this grid's buffers, which stop allocating once
    /// they have grown to the swarm's size.
    pub fn rebuild(&mut self, cell_m: f64, points: impl Iterator<Item = (usize, [f64; 2])>) {
        self.cell_m = if cell_m.is_finite() && cell_m > 0.0 {
            cell_m
        } else {
            1.0
        };
        let (lo, _) = points.size_hint();
        self.keys.clear();
        self.keys.reserve(lo);
        // The mask must be known to bucket a point, and the count only after
        // the iterator ran: bucket by cell hash first, mask afterwards.
        let cell_m = self.cell_m;
        self.keys
            .extend(points.map(|(i, p)| (i, Self::bucket(Self::cell(cell_m, p)), p)));
        let buckets = (2 * self.keys.len()).next_power_of_two().max(16);
        self.mask = buckets - 1;
        self.start.clear();
        self.start.resize(buckets + 1, 0);
        for k in self.keys.iter_mut() {
            k.1 &= self.mask;
            if let Some(c) = self.start.get_mut(k.1 + 1) {
                *c += 1;
            }
        }
        for b in 0..buckets {
            self.start[b + 1] += self.start[b];
        }
        // Counting sort, stable: `fill[b]` is where bucket b's next id goes.
        self.fill.clone_from(&self.start);
        self.ids.clear();
        self.ids.resize(self.keys.len(), 0);
        self.pts.clear();
        self.pts.resize(self.keys.len(), [0.0; 2]);
        for &(i, b, p) in &self.keys {
            self.ids[self.fill[b]] = i;
            self.pts[self.fill[b]] = p;
            self.fill[b] += 1;
        }
    }

    /// The cell of `p`; a non-finite coordinate saturates (such a robot has
    /// no neighbours worth finding, and the firmware rejects it anyway).
    fn cell(cell_m: f64, p: [f64; 2]) -> (i64, i64) {
        ((p[0] / cell_m).floor() as i64, (p[1] / cell_m).floor() as i64)
    }

    /// A cell's bucket before masking: a multiplicative hash of the column
    /// (fixed constants, so every run buckets alike) plus the row, so that
    /// the cells of a column lie in consecutive buckets.
    fn bucket((c, r): (i64, i64)) -> usize {
        let h = (c as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        ((h ^ (h >> 29)).wrapping_add(r as u64)) as usize
    }

    /// Every robot in the 3 × 3 cells around `p` (and any others that share
    /// their buckets), sorted by id, into `out` (cleared first).
    pub fn near(&self, p: [f64; 2], out: &mut Vec<usize>) {
        self.near_unsorted(p, out);
        if !out.is_sorted() {
            out.sort_unstable();
        }
    }

    /// [`Self::near`] in bucket order: for a caller that keeps only a few of
    /// the candidates and sorts those (sorting all of them is most of a
    /// query's cost).
    pub fn near_unsorted(&self, p: [f64; 2], out: &mut Vec<usize>) {
        out.clear();
        self.for_each_run(p, |lo, hi| out.extend_from_slice(self.ids.get(lo..hi).unwrap_or(&[])));
    }

    /// Every candidate of [`Self::near_unsorted`], in its order, with the
    /// position it was built with: no list, and no look-up per candidate.
    pub fn for_each_near(&self, p: [f64; 2], mut f: impl FnMut(usize, [f64; 2])) {
        self.for_each_run(p, |lo, hi| {
            if let (Some(ids), Some(pts)) = (self.ids.get(lo..hi), self.pts.get(lo..hi)) {
                for (&i, &q) in ids.iter().zip(pts) {
                    f(i, q);
                }
            }
        });
    }

    /// The runs `lo..hi` of `ids` that hold the 3 × 3 cells around `p`.
    fn for_each_run(&self, p: [f64; 2], mut run: impl FnMut(usize, usize)) {
        let (c, r) = Self::cell(self.cell_m, p);
        let first = [c.saturating_sub(1), c, c.saturating_add(1)]
            .map(|col| Self::bucket((col, r.saturating_sub(1))) & self.mask);
        // The three runs of three buckets, unless two of them overlap (two
        // columns hashed within three buckets of each other, or a saturated
        // column read twice): then bucket by bucket, each once.
        let apart = |a: usize, b: usize| {
            let d = a.wrapping_sub(b) & self.mask;
            d >= 3 && d <= self.mask.saturating_sub(2)
        };
        if apart(first[0], first[1]) && apart(first[0], first[2]) && apart(first[1], first[2]) {
            for b in first {
                self.buckets(b, 3, &mut run);
            }
            return;
        }
        let mut seen = [usize::MAX; 9];
        let mut n = 0;
        for b in first.iter().flat_map(|&b| (0..3).map(move |k| (b + k) & self.mask)) {
            if !seen[..n].contains(&b) {
                seen[n] = b;
                n += 1;
                self.buckets(b, 1, &mut run);
            }
        }
    }

    /// The runs of `ids` of buckets `b .. b + count` (wrapping).
    fn buckets(&self, b: usize, count: usize, run: &mut impl FnMut(usize, usize)) {
        let end = b + count;
        let buckets = self.mask + 1;
        let runs = if end <= buckets {
            [(b, end), (0, 0)]
        } else {
            [(b, buckets), (0, end - buckets)]
        };
        for (from, to) in runs {
            if let (Some(&lo), Some(&hi)) = (self.start.get(from), self.start.get(to))
                && lo < hi
            {
                run(lo, hi);
            }
        }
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
    fn test_for_each_near_visits_the_unsorted_candidates_with_their_positions() {
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut rnd = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 * 30.0
        };
        let pts: Vec<[f64; 2]> = (0..300).map(|_| [rnd(), rnd()]).collect();
        // Ids that are not positions' indices, as the live robots' are not.
        let g = Grid::build(2.0, pts.iter().copied().enumerate().map(|(i, p)| (3 * i + 1, p)));
        let (mut ids, mut seen) = (Vec::new(), Vec::new());
        for p in &pts {
            g.near_unsorted(*p, &mut ids);
            seen.clear();
            g.for_each_near(*p, |i, q| seen.push((i, q)));
            assert_eq!(seen.iter().map(|s| s.0).collect::<Vec<_>>(), ids);
            assert!(seen.iter().all(|&(i, q)| pts[(i - 1) / 3] == q));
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
