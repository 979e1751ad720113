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
//! # At scale
//!
//! Whether every robot can be given a goal within a radius is asked of the
//! short edges alone: a uniform grid over the goals ([`crate::grid::Grid`],
//! cells of the radius) lists each robot's, and Hopcroft–Karp finds a maximum
//! matching on them, O(E·√N) for E short edges. At bounded density E grows
//! as N, so the bound is computed for the 10 000-robot grid too. The radius
//! is approached from below (doubling), which keeps E near the answer's: a
//! horizon-wide radius at 10 000 robots would hold millions of edges. Neither
//! `pathfinding` (dense Kuhn–Munkres, O(N³), and max-flow) nor the small
//! `hopcroft-karp` crate (an edge list in hash maps) does this, so the
//! matching is written here, about fifty lines.
//!
//! The assignment cost ratio needs a minimum-cost assignment. Up to
//! [`MAX_ROBOTS`] robots that is the dense Kuhn–Munkres; above, Bertsekas'
//! auction on the edges within twice the bottleneck, certified optimal on
//! every edge ([`crate::auction`]): about 1.7 s at 10 000 robots, bottleneck
//! included. Above [`MAX_ROBOTS`] it needs as many goals as robots (null in
//! `summary.json` otherwise).

use crate::auction::{cost_units, min_cost_assignment};
use crate::grid::Grid;
use pathfinding::kuhn_munkres::kuhn_munkres_min;
use pathfinding::matrix::Matrix;

/// Largest swarm whose optimal assignment is Kuhn–Munkres's (dense, O(N³),
/// and the reference the auction is tested against); larger ones use the
/// auction.
pub const MAX_ROBOTS: usize = 256;

/// Bisection steps on T: the bracket (at most half the horizon) over 2⁴⁰,
/// well under a control step.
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
    if goals.len() < n || r2.is_nan() || r2 < 0.0 {
        return false;
    }
    let edges = ShortEdges::within(starts, goals, r2);
    edges.every_start_has_one() && max_matching(&edges, goals.len()) == n
}

/// Each start's goals within a radius, as compressed rows: the goals of
/// start `i` are `goal[row[i]..row[i + 1]]`.
pub(crate) struct ShortEdges {
    row: Vec<usize>,
    goal: Vec<u32>,
}

impl ShortEdges {
    /// The edges no longer than √`r2`, found in the 3 × 3 grid cells of side
    /// √`r2` around each start.
    pub(crate) fn within(starts: &[[f64; 2]], goals: &[[f64; 2]], r2: f64) -> Self {
        Self::band(starts, goals, -1.0, r2, |_| {})
    }

    /// The edges with `lo2` < d² ≤ `hi2`, each d² also handed to `seen`.
    fn band(starts: &[[f64; 2]], goals: &[[f64; 2]], lo2: f64, hi2: f64, mut seen: impl FnMut(f64)) -> Self {
        let grid = Grid::build(hi2.sqrt(), goals.iter().copied().enumerate());
        let mut near = Vec::new();
        let mut row = Vec::with_capacity(starts.len() + 1);
        let mut goal = Vec::new();
        row.push(0);
        for &s in starts {
            grid.near_unsorted(s, &mut near);
            for &j in &near {
                let d2 = goals.get(j).map_or(f64::INFINITY, |&g| dist2(s, g));
                if d2 > lo2 && d2 <= hi2 {
                    goal.push(j as u32);
                    seen(d2);
                }
            }
            row.push(goal.len());
        }
        ShortEdges { row, goal }
    }

    pub(crate) fn of(&self, i: usize) -> &[u32] {
        match (self.row.get(i), self.row.get(i + 1)) {
            (Some(&a), Some(&b)) => self.goal.get(a..b).unwrap_or(&[]),
            _ => &[],
        }
    }

    fn starts(&self) -> usize {
        self.row.len().saturating_sub(1)
    }

    /// A start with no goal in reach rules out a perfect matching at once.
    fn every_start_has_one(&self) -> bool {
        self.row.windows(2).all(|w| w[0] < w[1])
    }
}

const FREE: u32 = u32::MAX;
const UNREACHED: u32 = u32::MAX;

/// Hopcroft–Karp: the size of a maximum matching of starts to goals on
/// `edges`. A greedy pass first, then phases of a breadth-first layering from
/// the free starts and depth-first augmentation along it (iterative, so a
/// long alternating path cannot overflow the stack).
fn max_matching(edges: &ShortEdges, goals: usize) -> usize {
    let n = edges.starts();
    let mut mate_of_start = vec![FREE; n];
    let mut mate_of_goal = vec![FREE; goals];
    let mut matched = 0;
    for (i, m) in mate_of_start.iter_mut().enumerate() {
        if let Some(&g) = edges.of(i).iter().find(|&&g| mate_of_goal[g as usize] == FREE) {
            (*m, mate_of_goal[g as usize]) = (g, i as u32);
            matched += 1;
        }
    }
    let mut layer = vec![UNREACHED; n];
    let mut queue = Vec::with_capacity(n);
    let mut next_edge = vec![0usize; n];
    let mut stack = Vec::new();
    while matched < n {
        // Layers: free starts at 0, then each matched start one past the
        // start whose edge reaches its goal.
        queue.clear();
        for (i, &m) in mate_of_start.iter().enumerate() {
            layer[i] = if m == FREE { 0 } else { UNREACHED };
            if m == FREE {
                queue.push(i);
            }
        }
        let mut free_goal_reached = false;
        let mut head = 0;
        while let Some(&i) = queue.get(head) {
            head += 1;
            for &g in edges.of(i) {
                match mate_of_goal[g as usize] {
                    FREE => free_goal_reached = true,
                    k if layer[k as usize] == UNREACHED => {
                        layer[k as usize] = layer[i] + 1;
                        queue.push(k as usize);
                    }
                    _ => {}
                }
            }
        }
        if !free_goal_reached {
            break;
        }
        next_edge.fill(0);
        let before = matched;
        for root in 0..n {
            if mate_of_start[root] == FREE
                && augment(
                    root,
                    edges,
                    &mut layer,
                    &mut next_edge,
                    &mut stack,
                    &mut mate_of_start,
                    &mut mate_of_goal,
                )
            {
                matched += 1;
            }
        }
        // A layering that reached a free goal holds a shortest augmenting
        // path, which the search finds; should it ever not, stop rather than
        // loop.
        if matched == before {
            break;
        }
    }
    matched
}

/// One depth-first search for an augmenting path from the free start `root`
/// along the layers; on success the path's edges swap in and out of the
/// matching. A start found to lead nowhere leaves the layering.
fn augment(
    root: usize,
    edges: &ShortEdges,
    layer: &mut [u32],
    next_edge: &mut [usize],
    stack: &mut Vec<usize>,
    mate_of_start: &mut [u32],
    mate_of_goal: &mut [u32],
) -> bool {
    stack.clear();
    stack.push(root);
    while let Some(&i) = stack.last() {
        let goals_of_i = edges.of(i);
        let mut deeper = None;
        while let Some(&g) = goals_of_i.get(next_edge[i]) {
            match mate_of_goal[g as usize] {
                FREE => {
                    // Every start on the stack takes the goal its current edge
                    // leads to; the start above it took that goal's old mate.
                    for &s in stack.iter() {
                        if let Some(&h) = edges.of(s).get(next_edge[s]) {
                            mate_of_start[s] = h;
                            mate_of_goal[h as usize] = s as u32;
                        }
                    }
                    return true;
                }
                k if layer[k as usize] == layer[i].wrapping_add(1) => {
                    deeper = Some(k as usize);
                    break;
                }
                _ => next_edge[i] += 1,
            }
        }
        match deeper {
            Some(k) => stack.push(k),
            None => {
                layer[i] = UNREACHED;
                stack.pop();
                if let Some(&parent) = stack.last() {
                    next_edge[parent] += 1;
                }
            }
        }
    }
    false
}

/// The bottleneck assignment distance: the smallest radius within which every
/// robot can be given a distinct goal (infinite if there are fewer goals than
/// robots).
///
/// The answer is one of the pairwise distances. A radius that admits a
/// perfect matching is found by doubling from the mean spacing; the
/// distances between it and the last radius that did not are then sorted and
/// searched, so only edges near the answer are ever listed.
pub fn bottleneck_m(starts: &[[f64; 2]], goals: &[[f64; 2]]) -> f64 {
    if starts.is_empty() {
        return 0.0;
    }
    if goals.len() < starts.len() {
        return f64::INFINITY;
    }
    let mut lo2 = -1.0;
    let mut hi = mean_spacing_m(starts, goals);
    while !assignable_within_sq(starts, goals, hi * hi) {
        lo2 = hi * hi;
        hi *= 2.0;
        if !hi.is_finite() {
            return f64::INFINITY;
        }
    }
    let mut band = Vec::new();
    ShortEdges::band(starts, goals, lo2, hi * hi, |d2| band.push(d2));
    band.sort_by(f64::total_cmp);
    band.dedup();
    // The first distance of the band that admits a perfect matching (the
    // band's last one, hi² or under, always does).
    let first = band.partition_point(|&d2| !assignable_within_sq(starts, goals, d2));
    band.get(first).copied().unwrap_or(hi * hi).sqrt()
}

/// √(area / N) of the box around the starts and goals: where the doubling of
/// [`bottleneck_m`] begins (a positive length even if every point coincides).
fn mean_spacing_m(starts: &[[f64; 2]], goals: &[[f64; 2]]) -> f64 {
    let (mut min, mut max) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in starts
        .iter()
        .chain(goals)
        .filter(|p| p[0].is_finite() && p[1].is_finite())
    {
        for k in 0..2 {
            min[k] = min[k].min(p[k]);
            max[k] = max[k].max(p[k]);
        }
    }
    let side = (max[0] - min[0]).max(max[1] - min[1]);
    let spacing = side / (starts.len() as f64).sqrt();
    if spacing.is_finite() && spacing > 0.0 {
        spacing
    } else {
        1.0
    }
}

/// The smallest T ≤ `horizon_s` at which every robot could be within `tol_m`
/// of a distinct goal, `goals_at(T)`, driving straight at `v_max_mps`; None if
/// even the horizon is too short, or if the goals outrun the robots
/// (`leader_speed_mps` ≥ `v_max_mps`, where the bisection is not exact).
///
/// T is bracketed from below by doubling from the horizon / 2¹⁰, so that the
/// matchings asked about have radii near the answer's, then bisected.
pub fn lower_bound(
    starts: &[[f64; 2]],
    goals_at: impl Fn(f64) -> Vec<[f64; 2]>,
    v_max_mps: f64,
    leader_speed_mps: f64,
    tol_m: f64,
    horizon_s: f64,
) -> Option<LowerBound> {
    let outrun = v_max_mps.partial_cmp(&leader_speed_mps.abs()) != Some(std::cmp::Ordering::Greater);
    if outrun || horizon_s.is_nan() || horizon_s < 0.0 {
        return None;
    }
    let reachable = |t: f64| assignable_within(starts, &goals_at(t), v_max_mps * t + tol_m);
    let (mut lo, mut hi) = (0.0, 0.0);
    if !reachable(0.0) {
        hi = horizon_s / BRACKET_DOUBLINGS_MAX;
        while !reachable(hi) {
            if hi >= horizon_s {
                return None;
            }
            lo = hi;
            hi = (2.0 * hi).min(horizon_s);
        }
        for _ in 0..BISECTION_STEPS {
            let mid = 0.5 * (lo + hi);
            if reachable(mid) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
    }
    Some(LowerBound {
        time_s: hi,
        distance_m: bottleneck_m(starts, &goals_at(hi)),
    })
}

/// The first bracket of [`lower_bound`] is the horizon over this (2¹⁰).
const BRACKET_DOUBLINGS_MAX: f64 = 1024.0;

/// Σ_i |goals[assignment[i]] − starts[i]|² over the optimal assignment's, at
/// the same positions; None for a malformed assignment, or above
/// [`MAX_ROBOTS`] robots with more goals than robots. 1 when `assignment` is
/// optimal. Up to [`MAX_ROBOTS`] robots the optimum is Kuhn–Munkres's; above,
/// the certified auction's ([`crate::auction`]), which needs one goal per robot.
pub fn assignment_cost_ratio(starts: &[[f64; 2]], goals: &[[f64; 2]], assignment: &[usize]) -> Option<f64> {
    let n = starts.len();
    if n == 0 || goals.len() < n || assignment.len() != n || assignment.iter().any(|&g| g >= goals.len()) {
        return None;
    }
    let cost = |i: usize, j: usize| cost_units(starts[i], goals[j]);
    let optimal = if n <= MAX_ROBOTS {
        kuhn_munkres_min(&Matrix::from_fn(n, goals.len(), |(i, j)| cost(i, j))).0
    } else {
        min_cost_assignment(starts, goals)?.0
    };
    let actual: i64 = assignment.iter().enumerate().map(|(i, &g)| cost(i, g)).sum();
    if optimal == 0 {
        return Some(if actual == 0 { 1.0 } else { f64::INFINITY });
    }
    Some(actual as f64 / optimal as f64)
}

pub(crate) fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    dx * dx + dy * dy
}

#[cfg(test)]
pub(crate) mod tests {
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

    /// The dense matching the sparse one replaced: Kuhn–Munkres on 0/1
    /// weights over every pair.
    fn assignable_dense(starts: &[[f64; 2]], goals: &[[f64; 2]], r2: f64) -> bool {
        let short = Matrix::from_fn(starts.len(), goals.len(), |(i, j)| {
            i64::from(dist2(starts[i], goals[j]) <= r2)
        });
        pathfinding::kuhn_munkres::kuhn_munkres(&short).0 == starts.len() as i64
    }

    /// Uniform points in a square of side `side_m` (xorshift, fixed seed).
    /// The goals of a 100 × 100 grid 1.5 m apart (grid-10k's).
    pub(crate) fn grid_goals_10k() -> Vec<[f64; 2]> {
        (0..10_000)
            .map(|k| [1.5 * (k % 100) as f64, 1.5 * (k / 100) as f64])
            .collect()
    }

    pub(crate) fn scatter(n: usize, side_m: f64, seed: u64) -> Vec<[f64; 2]> {
        let mut x = seed | 1;
        let mut rnd = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 * side_m
        };
        (0..n).map(|_| [rnd(), rnd()]).collect()
    }

    #[test]
    fn test_sparse_matching_agrees_with_the_dense_one_at_every_radius() {
        // 60 robots and 70 goals in 10 m, clustered goals in some trials so
        // that Hall's condition fails in more ways than one start alone.
        for trial in 0..12u64 {
            let starts = scatter(60, 10.0, 0x9e37_79b9 + trial);
            let mut goals = scatter(70, if trial % 3 == 0 { 4.0 } else { 10.0 }, 0x5bd1_e995 + trial);
            goals.extend(scatter(5, 10.0, 77 + trial));
            for r in [0.0, 0.3, 0.7, 1.0, 1.5, 2.0, 3.0, 5.0, 8.0, 15.0] {
                let r2: f64 = r * r;
                assert_eq!(
                    assignable_within_sq(&starts, &goals, r2),
                    assignable_dense(&starts, &goals, r2),
                    "trial {trial}, radius {r}"
                );
            }
            // The bottleneck is the first pairwise distance the dense matching admits.
            let b = bottleneck_m(&starts, &goals);
            // (b² rounds: a hair over it is the pair's own d².)
            assert!(
                assignable_dense(&starts, &goals, b * b * (1.0 + 1e-12)),
                "trial {trial}: {b} admits none"
            );
            let below = starts
                .iter()
                .flat_map(|s| goals.iter().map(move |g| dist2(*s, *g)))
                .filter(|&d2| d2.sqrt() < b)
                .fold(0.0, f64::max);
            assert!(
                !assignable_dense(&starts, &goals, below),
                "trial {trial}: {below} below {b} admits one"
            );
        }
    }

    #[test]
    fn test_the_bound_is_computed_for_ten_thousand_robots() {
        // 10 000 robots scattered over the 150 m square of a 100 × 100 grid
        // 1.5 m apart, still goals, 0.6 m/s.
        let starts = scatter(10_000, 150.0, 42);
        let goals = grid_goals_10k();
        let lb = lower_bound(&starts, |_| goals.clone(), 0.6, 0.0, 0.05, 60.0).expect("within 60 s");
        assert!(lb.distance_m > 1.0 && lb.distance_m < 20.0, "{lb:?}");
        assert!((lb.time_s - (lb.distance_m - 0.05) / 0.6).abs() < 1e-6, "{lb:?}");
        // The radius is tight: just under it no assignment exists.
        assert!(assignable_within(&starts, &goals, lb.distance_m + 1e-9));
        assert!(!assignable_within(&starts, &goals, lb.distance_m - 1e-9));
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
    fn test_cost_ratio_above_the_dense_limit_is_kuhn_munkres_s() {
        // Past MAX_ROBOTS the optimum comes from the auction: the same ratio
        // as the dense optimum gives, for the identity and for the optimum.
        let n = MAX_ROBOTS + 44;
        let starts = scatter(n, 30.0, 3);
        let goals = scatter(n, 30.0, 4);
        let w = Matrix::from_fn(n, n, |(i, j)| cost_units(starts[i], goals[j]));
        let (dense, best) = kuhn_munkres_min(&w);
        let identity: Vec<usize> = (0..n).collect();
        let sum = |a: &[usize]| a.iter().enumerate().map(|(i, &g)| w[(i, g)]).sum::<i64>() as f64;
        assert_eq!(
            assignment_cost_ratio(&starts, &goals, &identity),
            Some(sum(&identity) / dense as f64)
        );
        assert_eq!(assignment_cost_ratio(&starts, &goals, &best), Some(1.0));
        // More goals than robots is Kuhn–Munkres's alone.
        assert_eq!(
            assignment_cost_ratio(&starts, &scatter(n + 1, 30.0, 5), &identity),
            None
        );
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
