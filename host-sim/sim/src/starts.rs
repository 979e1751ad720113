//! Random start positions at least a minimum distance apart, by rejection
//! sampling: uniform in the start square ([`random_starts`]), or each robot
//! near its own index's goal ([`near_goal_starts`], `swarm.start_near_goals_m`).
//!
//! A draw is kept if no robot placed so far is closer than the separation.
//! Placed robots are bucketed in square cells twice the separation wide, so
//! a draw is checked against the robots of its own and the eight adjacent
//! cells, not against every robot placed: O(N) for a swarm instead of O(N²)
//! (at 10 000 robots the scan of every pair was 0.7 G instructions). Cells
//! twice as wide as the separation leave half a cell of margin, so rounding
//! in the cell index cannot hide a robot that is too close: the kept draws
//! are exactly those of the scan, for the same draws of the generator.

use crate::plant::PlantState;
use crate::scenario::{Scenario, ScenarioError};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rustc_hash::FxHashMap;

/// Draws before the placement gives up.
const MAX_DRAWS: u64 = 1_000_000;

/// Placed positions, bucketed by cell for the separation test. The map is
/// only looked up by key, never walked, so its order reaches nothing.
struct Placed {
    sep2_m2: f64,
    cell_m: f64,
    cells: FxHashMap<(i64, i64), Vec<[f64; 2]>>,
}

impl Placed {
    fn new(separation_m: f64) -> Self {
        Placed {
            sep2_m2: separation_m * separation_m,
            cell_m: 2.0 * separation_m,
            cells: FxHashMap::default(),
        }
    }

    /// The cell of `p` (saturating far outside any start square).
    fn cell(&self, p: [f64; 2]) -> (i64, i64) {
        ((p[0] / self.cell_m).floor() as i64, (p[1] / self.cell_m).floor() as i64)
    }

    /// Whether `p` is at least the separation from every position placed.
    fn clear(&self, p: [f64; 2]) -> bool {
        if self.sep2_m2 == 0.0 {
            return true;
        }
        let (cx, cy) = self.cell(p);
        (-1..=1).all(|dx| {
            (-1..=1).all(|dy| {
                self.cells
                    .get(&(cx.saturating_add(dx), cy.saturating_add(dy)))
                    .is_none_or(|qs| {
                        qs.iter()
                            .all(|q| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) >= self.sep2_m2)
                    })
            })
        })
    }

    fn place(&mut self, p: [f64; 2]) {
        if self.sep2_m2 > 0.0 {
            self.cells.entry(self.cell(p)).or_default().push(p);
        }
    }
}

/// `s.robots` positions uniform in the start square, each at least
/// `s.start_min_separation_m` from those drawn before it, then a heading
/// for each, all from `rng` in this order.
pub fn random_starts(s: &Scenario, rng: &mut ChaCha8Rng) -> Result<Vec<PlantState>, ScenarioError> {
    let w = s.start_half_width_m;
    let mut placed = Placed::new(s.start_min_separation_m);
    let mut pos: Vec<[f64; 2]> = Vec::with_capacity(s.robots);
    for _ in 0..MAX_DRAWS {
        if pos.len() == s.robots {
            break;
        }
        let p = [rng.random_range(-w..w), rng.random_range(-w..w)];
        if placed.clear(p) {
            placed.place(p);
            pos.push(p);
        }
    }
    if pos.len() < s.robots {
        return Err(ScenarioError {
            key: "swarm.start_half_width_m".into(),
            message: format!(
                "cannot place {} robots at least {} m apart in a square of half width {w} m (placed {} after 10⁶ draws)",
                s.robots,
                s.start_min_separation_m,
                pos.len()
            ),
        });
    }
    Ok(with_headings(pos, rng))
}

/// Robot i's position uniform in the disk of radius `radius_m` around goal
/// i at t = 0, at least `s.start_min_separation_m` from the robots placed
/// before it, robot by robot; then a heading for each, all from `rng` in
/// this order.
pub fn near_goal_starts(s: &Scenario, radius_m: f64, rng: &mut ChaCha8Rng) -> Result<Vec<PlantState>, ScenarioError> {
    let mut placed = Placed::new(s.start_min_separation_m);
    let mut pos: Vec<[f64; 2]> = Vec::with_capacity(s.robots);
    let mut draws = 0u64;
    for i in 0..s.robots {
        let centre = s.goal_at_start(i);
        let p = loop {
            if draws == MAX_DRAWS {
                return Err(ScenarioError {
                    key: "swarm.start_near_goals_m".into(),
                    message: format!(
                        "cannot place robot {i} within {radius_m} m of its goal at least {} m from the {i} placed before it (after 10⁶ draws)",
                        s.start_min_separation_m
                    ),
                });
            }
            draws += 1;
            // Uniform in the disk: a point of its bounding square, kept if
            // inside. `random::<f64>()` is in [0, 1), so a radius of 0 draws
            // the centre itself.
            let (u, v) = (2.0 * rng.random::<f64>() - 1.0, 2.0 * rng.random::<f64>() - 1.0);
            if u * u + v * v > 1.0 {
                continue;
            }
            let p = [centre[0] + radius_m * u, centre[1] + radius_m * v];
            if placed.clear(p) {
                break p;
            }
        };
        placed.place(p);
        pos.push(p);
    }
    Ok(with_headings(pos, rng))
}

/// The positions with a heading uniform in [−π, π) each, drawn in turn.
fn with_headings(pos: Vec<[f64; 2]>, rng: &mut ChaCha8Rng) -> Vec<PlantState> {
    let pi = std::f64::consts::PI;
    pos.into_iter()
        .map(|p| PlantState {
            x_m: p[0],
            y_m: p[1],
            theta_rad: rng.random_range(-pi..pi),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// The scan of every pair that the cells replace.
    fn clear_by_scan(pos: &[[f64; 2]], p: [f64; 2], sep_m: f64) -> bool {
        pos.iter()
            .all(|q| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) >= sep_m * sep_m)
    }

    #[test]
    fn test_the_cells_keep_exactly_the_draws_a_scan_of_every_pair_keeps() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for sep_m in [0.0, 0.3, 1.0, 2.5] {
            let mut placed = Placed::new(sep_m);
            let mut pos = Vec::new();
            let (mut kept, mut refused) = (0, 0);
            for _ in 0..4000 {
                // Near misses on cell edges too: coordinates on a lattice of
                // the cell width, nudged by a few ulps.
                let p = if rng.random_bool(0.5) {
                    [rng.random_range(-20.0..20.0), rng.random_range(-20.0..20.0)]
                } else {
                    let k = f64::from(rng.random_range(-10i32..10));
                    [
                        k * 2.0 * sep_m + rng.random_range(-1e-12..1e-12),
                        rng.random_range(-5.0..5.0),
                    ]
                };
                let want = clear_by_scan(&pos, p, sep_m);
                assert_eq!(placed.clear(p), want, "{p:?} at separation {sep_m}");
                if want {
                    placed.place(p);
                    pos.push(p);
                    kept += 1;
                } else {
                    refused += 1;
                }
            }
            assert!(kept > 10, "{kept} kept at {sep_m}");
            assert!(sep_m == 0.0 || refused > 10, "{refused} refused at {sep_m}");
        }
    }

    /// A square too small for the robots at their separation is refused,
    /// naming the key and how many were placed; one that holds them all
    /// places every robot, each at least the separation from the others.
    #[test]
    fn test_a_start_square_too_small_is_refused_and_a_large_one_holds_every_robot() {
        let text = |robots: usize, w_m: f64| {
            format!(
                "[swarm]\nrobots = {robots}\nformation = \"grid\"\nstart_half_width_m = {w_m}\nstart_min_separation_m = 1.0\n"
            )
        };
        let tight = Scenario::parse("tight", &text(8, 0.6)).unwrap();
        let err = random_starts(&tight, &mut ChaCha8Rng::seed_from_u64(1)).unwrap_err();
        assert_eq!(err.key, "swarm.start_half_width_m");
        assert!(
            err.message.contains("cannot place 8 robots at least 1 m apart"),
            "{}",
            err.message
        );
        assert!(err.message.ends_with(" after 10⁶ draws)"), "{}", err.message);
        let roomy = Scenario::parse("roomy", &text(200, 20.0)).unwrap();
        let plants = random_starts(&roomy, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        assert_eq!(plants.len(), 200);
        for (i, a) in plants.iter().enumerate() {
            assert!(a.x_m.abs() < 20.0 && a.y_m.abs() < 20.0);
            for b in &plants[..i] {
                assert!((a.x_m - b.x_m).hypot(a.y_m - b.y_m) >= 1.0);
            }
        }
    }

    /// Near-goal starts put robot i within the radius of goal i at t = 0
    /// (the leader's start plus the displacement), the separation from every
    /// other; a radius of 0 puts it on its goal; a radius too small for the
    /// separation is refused, naming the key and the robot that did not fit.
    #[test]
    fn test_near_goal_starts_keep_each_robot_by_its_own_goal_and_apart() {
        let text = |radius_m: f64, sep_m: f64| {
            format!(
                "[swarm]\nrobots = 300\nformation = \"grid\"\nformation_spacing_m = 1.5\nstart_near_goals_m = {radius_m}\nstart_min_separation_m = {sep_m}\n[leader]\nx_m = 40.0\ny_m = -7.0\n"
            )
        };
        let s = Scenario::parse("near", &text(0.45, 0.6)).unwrap();
        let plants = near_goal_starts(&s, 0.45, &mut ChaCha8Rng::seed_from_u64(2)).unwrap();
        assert_eq!(plants.len(), 300);
        let mut farthest: f64 = 0.0;
        for (i, a) in plants.iter().enumerate() {
            let g = s.goal_at_start(i);
            let d = (a.x_m - g[0]).hypot(a.y_m - g[1]);
            assert!(d <= 0.45, "robot {i} starts {d} m from its goal");
            farthest = farthest.max(d);
            assert!(a.theta_rad.abs() <= std::f64::consts::PI);
            for b in &plants[..i] {
                assert!((a.x_m - b.x_m).hypot(a.y_m - b.y_m) >= 0.6);
            }
        }
        assert!(farthest > 0.4, "the disk is filled out to its edge: {farthest}");
        // And all around its centre: about a quarter of the robots in each
        // quadrant of their offsets.
        let mut quadrants = [0usize; 4];
        for (i, a) in plants.iter().enumerate() {
            let g = s.goal_at_start(i);
            quadrants[usize::from(a.x_m < g[0]) + 2 * usize::from(a.y_m < g[1])] += 1;
        }
        assert!(quadrants.iter().all(|&q| q > 50), "{quadrants:?}");
        let on_goals = near_goal_starts(&s, 0.0, &mut ChaCha8Rng::seed_from_u64(2)).unwrap();
        for (i, a) in on_goals.iter().enumerate() {
            assert_eq!([a.x_m, a.y_m], s.goal_at_start(i));
        }
        // Goals 1.5 m apart cannot hold robots 2 m apart within 0.1 m.
        let tight = Scenario::parse("tight", &text(0.1, 2.0)).unwrap();
        let err = near_goal_starts(&tight, 0.1, &mut ChaCha8Rng::seed_from_u64(2)).unwrap_err();
        assert_eq!(err.key, "swarm.start_near_goals_m");
        assert!(
            err.message.starts_with("cannot place robot 1 within 0.1 m"),
            "{}",
            err.message
        );
        assert!(err.message.ends_with("(after 10⁶ draws)"), "{}", err.message);
    }

    /// A position's cell is its coordinates over twice the separation,
    /// rounded down, so robots far apart land in cells of their own.
    #[test]
    fn test_placed_robots_are_bucketed_in_cells_twice_the_separation_wide() {
        let mut placed = Placed::new(1.0);
        assert_eq!(placed.cell([2.5, -0.1]), (1, -1));
        assert_eq!(placed.cell([-4.0, 3.99]), (-2, 1));
        for k in 0..10 {
            placed.place([5.0 * f64::from(k), -5.0 * f64::from(k)]);
        }
        assert_eq!(placed.cells.len(), 10);
        assert!(placed.cells.values().all(|qs| qs.len() == 1));
        // No separation: nothing to check against, nothing kept.
        let mut free = Placed::new(0.0);
        free.place([1.0, 1.0]);
        assert!(free.cells.is_empty() && free.clear([1.0, 1.0]));
    }

    #[test]
    fn test_a_draw_closer_than_the_separation_in_the_next_cell_is_refused() {
        let mut placed = Placed::new(1.0);
        placed.place([1.5, 0.0]);
        assert!(!placed.clear([2.25, 0.0]), "0.75 m apart across a cell edge (at 2 m)");
        assert!(!placed.clear([1.5, -0.5]), "in the cell below");
        assert!(placed.clear([2.5, 0.0]), "exactly the separation apart is allowed");
        assert!(placed.clear([-1.5, 0.0]));
    }
}
