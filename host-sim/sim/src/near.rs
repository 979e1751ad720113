//! Neighbour lists with a skin (Verlet lists, as molecular dynamics keeps
//! them): for every robot, the robots within `range + skin` of it when the
//! lists were made, ascending by id. Until some robot has moved half the
//! skin from where it was then, every pair within `range` now is still in
//! them (each end moved at most half the skin), so a tick scans a robot's
//! list instead of the 3 x 3 grid cells around it, and needs no sort: the
//! list is in id order already.
//!
//! The lists only ever stand in for a superset. Every caller tests each
//! listed pair's distance, computed from this tick's positions exactly as
//! before, so a result does not depend on when the lists were last made.

use crate::grid::Grid;

/// Per-robot lists of the robots that may be within a range.
#[derive(Clone, Debug, Default)]
pub struct NearLists {
    range_m: f64,
    skin_m: f64,
    /// Where each robot was when the lists were made.
    anchors: Vec<[f64; 2]>,
    /// `ids[start[i]..start[i + 1]]` are robot i's, ascending.
    start: Vec<usize>,
    ids: Vec<u32>,
    /// Lists made since [`Self::new`] (a figure for tests and benchmarks).
    builds: u64,
    grid: Grid,
}

/// Robots per rayon task when the lists are made.
const LIST_CHUNK: usize = 64;

impl NearLists {
    /// Lists for pairs within `range_m`, kept with a skin of `skin_m`
    /// (both positive and finite; anything else makes a fresh list every
    /// tick, which is always right).
    pub fn new(range_m: f64, skin_m: f64) -> Self {
        NearLists {
            range_m,
            skin_m,
            ..NearLists::default()
        }
    }

    /// Makes the lists anew if they may miss a pair within the range now:
    /// none made yet, another number of robots, or some robot farther than
    /// half the skin (less a margin for rounding) from where it was. Dead
    /// robots are on no list made while they are dead; a robot that dies
    /// later stays on the lists it was on, so callers skip it.
    pub fn refresh(&mut self, positions: &[[f64; 2]], alive: &[bool]) {
        if self.still_good(positions) {
            return;
        }
        self.rebuild(positions, alive);
    }

    /// True if every robot is within (just under) half the skin of its anchor.
    fn still_good(&self, positions: &[[f64; 2]]) -> bool {
        // `start` has one entry more than `anchors`: both are made together.
        if self.anchors.len() != positions.len() {
            return false;
        }
        let half = 0.49 * self.skin_m;
        let limit_m2 = half * half;
        // `<=` fails for NaN: a robot at NaN makes lists every tick.
        positions.iter().zip(&self.anchors).all(|(p, a)| {
            let (dx, dy) = (p[0] - a[0], p[1] - a[1]);
            dx * dx + dy * dy <= limit_m2
        })
    }

    fn rebuild(&mut self, positions: &[[f64; 2]], alive: &[bool]) {
        let reach_m = self.range_m + self.skin_m;
        let live = |i: usize| alive.get(i).copied().unwrap_or(false);
        self.grid.rebuild(
            reach_m,
            (0..positions.len()).filter(|&i| live(i)).map(|i| (i, positions[i])),
        );
        // A pair just beyond the reach by rounding is kept: a superset is fine.
        let reach_m2 = reach_m * reach_m * (1.0 + 1e-9);
        self.anchors.clear();
        self.anchors.extend_from_slice(positions);
        // Each robot's list on any core; collected in id order, so the
        // lists do not depend on the number of threads.
        use rayon::prelude::*;
        let grid = &self.grid;
        let lists: Vec<Vec<u32>> = (0..positions.len())
            .into_par_iter()
            .with_min_len(LIST_CHUNK)
            .map(|i| {
                let mut list = Vec::new();
                if let (Some(&p), true) = (positions.get(i), live(i)) {
                    grid.for_each_near(p, |j, q| {
                        let d2 = (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
                        // NaN is kept: the caller's own test decides.
                        if j != i && (d2 <= reach_m2 || d2.is_nan()) {
                            list.push(j as u32);
                        }
                    });
                    list.sort_unstable();
                }
                list
            })
            .collect();
        self.start.clear();
        self.ids.clear();
        self.start.push(0);
        for list in lists {
            self.ids.extend_from_slice(&list);
            self.start.push(self.ids.len());
        }
        self.builds += 1;
    }

    /// Robot `i`'s list, ascending (empty for an unknown robot).
    pub fn near(&self, i: usize) -> &[u32] {
        match (self.start.get(i), self.start.get(i + 1)) {
            (Some(&lo), Some(&hi)) => self.ids.get(lo..hi).unwrap_or(&[]),
            _ => &[],
        }
    }

    /// The range the lists are for.
    pub fn range_m(&self) -> f64 {
        self.range_m
    }

    /// How many times the lists were made.
    pub fn builds(&self) -> u64 {
        self.builds
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Robots on random walks: at every step, each robot's list must hold
    /// every live robot within the range, and be ascending, while the lists
    /// are made far fewer times than there are steps.
    #[test]
    fn test_the_lists_hold_every_pair_within_range_as_the_robots_move() {
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut rnd = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        let n = 300;
        let mut pts: Vec<[f64; 2]> = (0..n).map(|_| [30.0 * rnd(), 30.0 * rnd()]).collect();
        let mut alive = vec![true; n];
        let (range_m, step_m) = (3.0, 0.02);
        let mut lists = NearLists::new(range_m, 0.5);
        let (mut pairs, steps) = (0, 400);
        for t in 0..steps {
            if t == 100 {
                alive[7] = false;
            }
            for (k, p) in pts.iter_mut().enumerate() {
                // Some robots run, most creep, one stands still.
                let v = if k % 10 == 0 { 2.0 * step_m } else { step_m * rnd() };
                p[0] += v * (rnd() - 0.5) * 2.0;
                p[1] += v * (rnd() - 0.5) * 2.0;
            }
            pts[3] = [15.0, 15.0];
            let before = lists.builds();
            lists.refresh(&pts, &alive);
            let made = lists.builds() > before;
            for i in (0..n).filter(|&i| alive[i]) {
                let near = lists.near(i);
                // Just made, a list holds no robot beyond the range and the
                // skin: what a tick then scans stays near what is in range.
                if made {
                    let reach_m = range_m + 0.5;
                    for &j in near {
                        let q = pts[j as usize];
                        let d = ((pts[i][0] - q[0]).powi(2) + (pts[i][1] - q[1]).powi(2)).sqrt();
                        assert!(d <= reach_m * (1.0 + 1e-6), "step {t}: {j} listed for {i} at {d} m");
                    }
                }
                assert!(
                    near.windows(2).all(|w| w[0] < w[1]),
                    "step {t}: robot {i}'s list is ascending"
                );
                for j in (0..n).filter(|&j| j != i && alive[j]) {
                    let d2 = (pts[i][0] - pts[j][0]).powi(2) + (pts[i][1] - pts[j][1]).powi(2);
                    if d2 <= range_m * range_m {
                        pairs += 1;
                        assert!(near.contains(&(j as u32)), "step {t}: {j} within range of {i}");
                    }
                }
            }
        }
        assert!(pairs > 100 * steps, "{pairs} pairs within range");
        // The fast robots move 2 cm a step at most (both axes), a quarter
        // skin in about 9 steps; the lists last at least that long.
        assert!(
            lists.builds() < steps as u64 / 4,
            "{} builds in {steps} steps",
            lists.builds()
        );
        assert!(lists.builds() > 1, "the lists were made anew as robots moved");
    }

    #[test]
    fn test_a_robot_at_nan_or_a_new_swarm_size_makes_the_lists_anew() {
        let mut lists = NearLists::new(1.0, 0.2);
        let mut pts = vec![[0.0, 0.0], [0.5, 0.0], [5.0, 5.0]];
        let alive = vec![true; 3];
        lists.refresh(&pts, &alive);
        lists.refresh(&pts, &alive);
        assert_eq!(lists.builds(), 1);
        assert_eq!(lists.near(0), [1]);
        assert_eq!(lists.near(2), [] as [u32; 0]);
        pts[2] = [f64::NAN, 0.0];
        lists.refresh(&pts, &alive);
        lists.refresh(&pts, &alive);
        assert_eq!(lists.builds(), 3);
        pts.push([0.0, 0.6]);
        lists.refresh(&pts, &[true; 4]);
        // The robot at NaN is listed wherever the grid put it: each caller's
        // own distance test (false for NaN) leaves it out.
        assert_eq!(lists.near(3), [0, 1, 2]);
        lists.refresh(&pts, &[true, true, false, true]);
        assert_eq!(
            lists.near(3),
            [0, 1],
            "a dead robot is on no list made while it is dead"
        );
        assert_eq!(lists.near(9), [] as [u32; 0]);
    }
}
