//! The physical limit of a run, and how good its final assignment is.
//!
//! # The lower bound on convergence
//!
//! A robot moves at most v_max = ρ·ω_max (both wheels at ω_max; with
//! `platform.saturate = false` there is no top speed unless the scenario gives
//! `platform.v_max_mps`). A run has converged at T only if every robot is
//! within the tolerance ε of a distinct goal, and goals move with the leader
//! (eq. 2: g_m(t) = leader(t) + d_m). So for some assignment σ and every i,
//! |g_σ(i)(T) − p_i(0)| ≤ v_max·T + ε. The smallest such T is
//! `lower_bound_s`: no controller and no exchange protocol can converge
//! sooner. The leader's motion is counted exactly, by evaluating the goals
//! where the leader is at T. Whether an assignment exists within a radius is a
//! perfect bipartite matching on the edges that short (Kuhn–Munkres from the
//! `pathfinding` crate on 0/1 weights); T is found by bisection, which is
//! exact because the bottleneck distance D(T) changes at most at the leader's
//! speed v_l < v_max, so D(T) − v_max·T − ε falls strictly.
//! `lower_bound_distance_m` is D(T) at that T: the longest straight-line
//! distance some robot must cover.
//!
//! # The assignment cost ratio
//!
//! The paper's criterion σ (eqs. 32, 40) lowers Σ_i |g_σ(i) − p_i|², pairwise,
//! so it approximates the assignment that minimises that sum. The ratio is the
//! final assignment's sum over the optimal assignment's (Kuhn–Munkres), both
//! taken at the **initial positions and the goals at t = 0**: at the end every
//! robot sits on its goal, and the sum says nothing. 1 means the exchange
//! found the optimum.
//!
//! Both are O(N³) per matching; above [`MAX_ROBOTS`] robots they are not
//! computed (null in `summary.json`).

use pathfinding::kuhn_munkres::{kuhn_munkres, kuhn_munkres_min};
use pathfinding::matrix::Matrix;

/// Largest swarm the limits are computed for (Kuhn–Munkres is O(N³)).
pub const MAX_ROBOTS: usize = 256;

/// Squared distances in these units (1 mm²) become the integer weights
/// Kuhn–Munkres needs; the rounding is far below any figure reported.
const COST_UNIT_M2: f64 = 1e-6;

/// Bisection steps on T: the horizon over 2⁴⁰, well under a control step.
const BISECTION_STEPS: u32 = 40;

/// The lower bound of a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LowerBound {
    /// The earliest time any controller could converge, seconds.
    pub time_s: f64,
    /// The bottleneck distance to the goals at that time, metres.
    pub distance_m: f64,
}

/// True if every robot at `starts` can be given a distinct goal of `goals`
/// within `radius_m`: a perfect matching on the short edges.
pub fn assignable_within(starts: &[[f64; 2]], goals: &[[f64; 2]], radius_m: f64) -> bool {
    assignable_within_sq(starts, goals, radius_m * radius_m)
}

/// [`assignable_within`] for a squared radius, so that the bottleneck search
/// compares squared distances with themselves, free of rounding.
fn assignable_within_sq(starts: &[[f64; 2]], goals: &[[f64; 2]], r2: f64) -> bool {
    let n = starts.len();
    if n == 0 {
        return true;
    }
    if goals.len() < n {
        return false;
    }
    let short = Matrix::from_fn(n, goals.len(), |(i, j)| i64::from(dist2(starts[i], goals[j]) <= r2));
    kuhn_munkres(&short).0 == n as i64
}

/// The bottleneck assignment distance: the smallest radius within which every
/// robot can be given a distinct goal.
pub fn bottleneck_m(starts: &[[f64; 2]], goals: &[[f64; 2]]) -> f64 {
    let mut d: Vec<f64> = starts
        .iter()
        .flat_map(|s| goals.iter().map(move |g| dist2(*s, *g)))
        .collect();
    d.sort_by(f64::total_cmp);
    // The answer is one of the pairwise distances: binary search for the
    // first that admits a perfect matching.
    let (mut lo, mut hi) = (0usize, d.len().saturating_sub(1));
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        if assignable_within_sq(starts, goals, d[mid]) {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    d.get(lo).copied().unwrap_or(0.0).sqrt()
}

/// The smallest T ≤ `horizon_s` at which every robot could be within `tol_m`
/// of a distinct goal, `goals_at(T)`, driving straight at `v_max_mps`; None if
/// even the horizon is too short, or if the goals outrun the robots
/// (`leader_speed_mps` ≥ `v_max_mps`, where the bisection is not exact).
pub fn lower_bound(
    starts: &[[f64; 2]],
    goals_at: impl Fn(f64) -> Vec<[f64; 2]>,
    v_max_mps: f64,
    leader_speed_mps: f64,
    tol_m: f64,
    horizon_s: f64,
) -> Option<LowerBound> {
    let outrun = v_max_mps.partial_cmp(&leader_speed_mps.abs()) != Some(std::cmp::Ordering::Greater);
    if starts.len() > MAX_ROBOTS || outrun {
        return None;
    }
    let reachable = |t: f64| assignable_within(starts, &goals_at(t), v_max_mps * t + tol_m);
    if !reachable(horizon_s) {
        return None;
    }
    let (mut lo, mut hi) = (0.0, horizon_s);
    if reachable(0.0) {
        hi = 0.0;
    }
    for _ in 0..BISECTION_STEPS {
        let mid = 0.5 * (lo + hi);
        if reachable(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(LowerBound {
        time_s: hi,
        distance_m: bottleneck_m(starts, &goals_at(hi)),
    })
}

/// Σ_i |goals[assignment[i]] − starts[i]|² over the optimal assignment's, at
/// the same positions; None above [`MAX_ROBOTS`] or for a malformed
/// assignment. 1 when `assignment` is optimal.
pub fn assignment_cost_ratio(starts: &[[f64; 2]], goals: &[[f64; 2]], assignment: &[usize]) -> Option<f64> {
    let n = starts.len();
    if n == 0 || n > MAX_ROBOTS || goals.len() < n || assignment.len() != n {
        return None;
    }
    let cost = |i: usize, j: usize| (dist2(starts[i], goals[j]) / COST_UNIT_M2).round() as i64;
    let weights = Matrix::from_fn(n, goals.len(), |(i, j)| cost(i, j));
    let (optimal, _) = kuhn_munkres_min(&weights);
    let mut actual = 0i64;
    for (i, &g) in assignment.iter().enumerate() {
        if g >= goals.len() {
            return None;
        }
        actual += cost(i, g);
    }
    if optimal == 0 {
        return Some(if actual == 0 { 1.0 } else { f64::INFINITY });
    }
    Some(actual as f64 / optimal as f64)
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    dx * dx + dy * dy
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_bottleneck_by_hand() {
        // Two robots at x = 0 and x = 10, goals at x = 1 and x = 12: the
        // straight assignment has longest edge 2, the crossed one 12.
        let starts = [[0.0, 0.0], [10.0, 0.0]];
        let goals = [[1.0, 0.0], [12.0, 0.0]];
        assert_eq!(bottleneck_m(&starts, &goals), 2.0);
        assert!(assignable_within(&starts, &goals, 2.0));
        assert!(!assignable_within(&starts, &goals, 1.99));
    }

    /// Every permutation of 5 goals, for the brute-force checks.
    fn permutations(n: usize) -> Vec<Vec<usize>> {
        if n == 0 {
            return vec![vec![]];
        }
        let mut out = Vec::new();
        for p in permutations(n - 1) {
            for k in 0..n {
                let mut q = p.clone();
                q.insert(k, n - 1);
                out.push(q);
            }
        }
        out
    }

    #[test]
    fn test_bottleneck_and_optimum_match_brute_force() {
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut rnd = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 * 10.0
        };
        let perms = permutations(5);
        for _ in 0..50 {
            let starts: Vec<[f64; 2]> = (0..5).map(|_| [rnd(), rnd()]).collect();
            let goals: Vec<[f64; 2]> = (0..5).map(|_| [rnd(), rnd()]).collect();
            let longest = |p: &Vec<usize>| (0..5).map(|i| dist2(starts[i], goals[p[i]]).sqrt()).fold(0.0, f64::max);
            let sum = |p: &Vec<usize>| (0..5).map(|i| dist2(starts[i], goals[p[i]])).sum::<f64>();
            let best_max = perms.iter().map(longest).fold(f64::INFINITY, f64::min);
            assert_eq!(bottleneck_m(&starts, &goals), best_max);
            let best_sum = perms.iter().map(sum).fold(f64::INFINITY, f64::min);
            for p in &perms {
                let ratio = assignment_cost_ratio(&starts, &goals, p).unwrap();
                assert!(
                    (ratio - sum(p) / best_sum).abs() < 1e-4,
                    "{ratio} vs {}",
                    sum(p) / best_sum
                );
            }
        }
    }

    #[test]
    fn test_lower_bound_still_goals_is_distance_over_speed() {
        // One robot 6.05 m from a still goal at 0.5 m/s, tolerance 0.05 m:
        // T = (6.05 − 0.05)/0.5 = 12 s.
        let lb = lower_bound(&[[0.0, 0.0]], |_| vec![[6.05, 0.0]], 0.5, 0.0, 0.05, 100.0).unwrap();
        assert!((lb.time_s - 12.0).abs() < 1e-6, "{lb:?}");
        assert!((lb.distance_m - 6.05).abs() < 1e-9);
    }

    #[test]
    fn test_lower_bound_counts_the_leaders_motion() {
        // The goal starts 10 m away and comes toward the robot at 0.1 m/s; the
        // robot meets it when 0.5·T + 0.1·T = 10, T = 16.67 s (tolerance 0).
        let toward = |t: f64| vec![[10.0 - 0.1 * t, 0.0]];
        let lb = lower_bound(&[[0.0, 0.0]], toward, 0.5, 0.1, 0.0, 100.0).unwrap();
        assert!((lb.time_s - 10.0 / 0.6).abs() < 1e-6, "{lb:?}");
        // Going away: 0.5·T = 10 + 0.1·T, T = 25 s.
        let away = |t: f64| vec![[10.0 + 0.1 * t, 0.0]];
        let lb = lower_bound(&[[0.0, 0.0]], away, 0.5, 0.1, 0.0, 100.0).unwrap();
        assert!((lb.time_s - 25.0).abs() < 1e-6, "{lb:?}");
        // Out of reach within the horizon, or goals faster than robots: none.
        assert_eq!(lower_bound(&[[0.0, 0.0]], away, 0.5, 0.1, 0.0, 20.0), None);
        assert_eq!(lower_bound(&[[0.0, 0.0]], away, 0.1, 0.1, 0.0, 1e6), None);
    }

    #[test]
    fn test_cost_ratio_by_hand() {
        let starts = [[0.0, 0.0], [10.0, 0.0]];
        let goals = [[1.0, 0.0], [12.0, 0.0]];
        // Optimal (0, 1): 1 + 4 = 5. Crossed (1, 0): 144 + 81 = 225.
        assert_eq!(assignment_cost_ratio(&starts, &goals, &[0, 1]), Some(1.0));
        assert_eq!(assignment_cost_ratio(&starts, &goals, &[1, 0]), Some(45.0));
        assert_eq!(assignment_cost_ratio(&starts, &goals, &[0, 7]), None);
        assert_eq!(assignment_cost_ratio(&starts, &goals, &[0]), None);
    }
}
