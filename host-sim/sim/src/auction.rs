//! The minimum-cost assignment of robots to goals at any size: Bertsekas'
//! auction on the short edges, then certified on every edge.
//!
//! The assignment cost ratio ([`crate::limit::assignment_cost_ratio`]) needs
//! min_σ Σ_i c(i, σ(i)) with c the squared distance. Kuhn–Munkres is O(N³)
//! over a dense matrix: 10¹² steps and 800 MB at 10 000 robots. The optimum
//! uses short edges almost only, so the auction is run on the edges no longer
//! than twice the bottleneck distance, and its answer is then checked against
//! **all** edges before it is believed.
//!
//! # Why the answer is exact
//!
//! Costs are integers ([`cost_units`]), multiplied by n + 1. The auction ends
//! with prices p and an assignment σ in ε-complementary slackness with ε = 1
//! on the scaled costs: c'(i, σ(i)) + p_σ(i) ≤ c'(i, j) + p_j + 1 for every
//! goal j. Summed over the robots, any other assignment τ costs at least
//! Σ c'(i, σ(i)) − n, so σ is within n < n + 1 of the optimum in scaled units:
//! within less than one unscaled unit, and costs are integers, so σ is optimal
//! (Bertsekas, "The auction algorithm", 1988, Prop. 1).
//!
//! The auction sees only the short edges, so that inequality is checked
//! afterwards for every goal j that could break it. Prices only rise from
//! 0, so a goal j can break it only if c'(i, j) < c'(i, σ(i)) + p_σ(i) −
//! min p: those are found with a [`Grid`] over the goals (or, for a robot
//! whose bound reaches past the grid's cells, by reading every goal). A goal
//! that breaks it becomes an edge of that robot, which bids again; the
//! others keep slackness, because prices never fall. The loop ends, since
//! each pass adds an edge, and when it ends the inequality holds on every
//! edge of the complete graph.
//!
//! ε starts at a quarter of the largest scaled edge cost and falls by
//! [`EPS_FACTOR`] per phase (ε-scaling), each phase starting from the last
//! phase's prices with every robot unassigned.

use crate::grid::Grid;
use crate::limit::{ShortEdges, dist2};
use std::collections::VecDeque;

/// Squared distances in these units (1 mm²) become the integer costs the
/// exact optimum needs; the rounding is far below any figure reported.
pub const COST_UNIT_M2: f64 = 1e-6;

/// How far ε falls from one phase to the next.
const EPS_FACTOR: i64 = 6;

/// Bids allowed per robot and phase before the auction gives up (it then
/// answers `None`): a guard against a bug that would otherwise hang a run,
/// far above the few bids per robot an auction on short edges takes.
const BIDS_PER_ROBOT_MAX: u64 = 100_000;

const FREE: u32 = u32::MAX;

/// The integer cost of sending the robot at `a` to the goal at `b`: the
/// squared distance in [`COST_UNIT_M2`].
pub fn cost_units(a: [f64; 2], b: [f64; 2]) -> i64 {
    (dist2(a, b) / COST_UNIT_M2).round() as i64
}

/// The optimal assignment of `starts` to as many `goals`: its total cost in
/// [`cost_units`] and each robot's goal. `None` if the counts differ, a
/// position is not finite, or the auction's guard trips.
pub fn min_cost_assignment(starts: &[[f64; 2]], goals: &[[f64; 2]]) -> Option<(i64, Vec<usize>)> {
    let b = crate::limit::bottleneck_m(starts, goals);
    if !b.is_finite() {
        return None;
    }
    // Twice the bottleneck admits a perfect matching (the bottleneck's own
    // does) and most of the optimum's edges; the certificate adds the rest.
    let r = (2.0 * b).max(f64::MIN_POSITIVE);
    min_cost_from_radius(starts, goals, r * r * (1.0 + 1e-12)).map(|(cost, sigma, _)| (cost, sigma))
}

/// [`min_cost_assignment`] starting from the edges within √`r2`, which must
/// admit a perfect matching; also returns how many edges the certificate
/// added (tests start from a tight radius to make it work).
fn min_cost_from_radius(starts: &[[f64; 2]], goals: &[[f64; 2]], r2: f64) -> Option<(i64, Vec<usize>, usize)> {
    let n = starts.len();
    let finite = |p: &[f64; 2]| p[0].is_finite() && p[1].is_finite();
    if goals.len() != n || !starts.iter().chain(goals).all(finite) || n >= FREE as usize {
        return None;
    }
    if n == 0 {
        return Some((0, Vec::new(), 0));
    }
    let (a, added) = solve(starts, goals, r2)?;
    let sigma: Vec<usize> = a.held.iter().map(|&g| g as usize).collect();
    let cost = sigma
        .iter()
        .enumerate()
        .map(|(i, &g)| cost_units(starts[i], goals[g]))
        .sum();
    Some((cost, sigma, added))
}

/// The ε-scaling phases down to ε = 1, then certificate and new bids until
/// no goal breaks slackness; with the number of edges the certificate added.
fn solve<'a>(starts: &'a [[f64; 2]], goals: &'a [[f64; 2]], r2: f64) -> Option<(Auction<'a>, usize)> {
    let mut a = Auction::new(starts, goals, r2)?;
    let mut eps = (a.max_edge_cost() / 4).max(1);
    loop {
        a.phase(eps)?;
        if eps == 1 {
            break;
        }
        eps = (eps / EPS_FACTOR).max(1);
    }
    let mut added = 0;
    loop {
        let broken = a.certify();
        if broken == 0 {
            return Some((a, added));
        }
        added += broken;
        a.rebid()?;
    }
}

/// The auction's state: edges per robot, prices per goal, who holds what.
struct Auction<'a> {
    starts: &'a [[f64; 2]],
    goals: &'a [[f64; 2]],
    /// n + 1: every cost is scaled by it, so that ε = 1 is exact.
    scale: i64,
    edges: Vec<Vec<u32>>,
    price: Vec<i64>,
    /// The robot holding each goal.
    owner: Vec<u32>,
    /// The goal each robot holds.
    held: Vec<u32>,
    /// Robots waiting to bid.
    queue: VecDeque<u32>,
    /// The certificate's robots that broke slackness, to bid again.
    broken: Vec<u32>,
}

impl<'a> Auction<'a> {
    /// `None` if some robot has no edge (no perfect matching).
    fn new(starts: &'a [[f64; 2]], goals: &'a [[f64; 2]], r2: f64) -> Option<Self> {
        let n = starts.len();
        let short = ShortEdges::within(starts, goals, r2);
        let edges: Vec<Vec<u32>> = (0..n).map(|i| short.of(i).to_vec()).collect();
        if edges.iter().any(Vec::is_empty) {
            return None;
        }
        Some(Auction {
            starts,
            goals,
            scale: n as i64 + 1,
            edges,
            price: vec![0; n],
            owner: vec![FREE; n],
            held: vec![FREE; n],
            queue: VecDeque::with_capacity(n),
            broken: Vec::new(),
        })
    }

    fn cost(&self, i: usize, j: usize) -> i64 {
        cost_units(self.starts[i], self.goals[j]) * self.scale
    }

    fn max_edge_cost(&self) -> i64 {
        (0..self.edges.len())
            .flat_map(|i| self.edges[i].iter().map(move |&j| (i, j as usize)))
            .map(|(i, j)| self.cost(i, j))
            .max()
            .unwrap_or(0)
    }

    /// One ε-scaling phase: every robot unassigned, prices kept, bids until
    /// every robot holds a goal.
    fn phase(&mut self, eps: i64) -> Option<()> {
        self.owner.fill(FREE);
        self.held.fill(FREE);
        self.queue.clear();
        self.queue.extend(0..self.held.len() as u32);
        self.bid_all(eps)
    }

    /// Bids (Gauss–Seidel: one robot at a time) until the queue is empty.
    fn bid_all(&mut self, eps: i64) -> Option<()> {
        let mut budget = BIDS_PER_ROBOT_MAX.saturating_mul(self.held.len() as u64);
        while let Some(i) = self.queue.pop_front() {
            budget = budget.checked_sub(1)?;
            let (j, raise) = self.bid(i as usize, eps)?;
            self.price[j] = self.price[j].checked_add(raise)?;
            let outbid = std::mem::replace(&mut self.owner[j], i);
            if outbid != FREE {
                self.held[outbid as usize] = FREE;
                self.queue.push_back(outbid);
            }
            self.held[i as usize] = j as u32;
        }
        Some(())
    }

    /// Robot `i`'s bid: its cheapest goal (cost plus price) and the raise that
    /// leaves that goal ε dearer than its second cheapest.
    fn bid(&self, i: usize, eps: i64) -> Option<(usize, i64)> {
        let (mut best, mut best_j, mut second) = (i64::MAX, None, i64::MAX);
        for &j in self.edges.get(i)? {
            let v = self.cost(i, j as usize).saturating_add(self.price[j as usize]);
            if v < best {
                (second, best, best_j) = (best, v, Some(j as usize));
            } else if v < second {
                second = v;
            }
        }
        // A robot with one edge has no second choice: any raise keeps its
        // slackness, and ε is the smallest.
        let raise = if second == i64::MAX { eps } else { second - best + eps };
        Some((best_j?, raise))
    }

    /// Checks ε-slackness (ε = 1) against every goal; each goal that breaks
    /// it becomes an edge, and its robot gives up its goal to bid again.
    /// Returns the number of edges added.
    fn certify(&mut self) -> usize {
        let n = self.held.len();
        let p_min = self.price.iter().copied().min().unwrap_or(0);
        // Robot i's slack bound in unscaled units: a goal j can beat its own
        // only if c(i, j) < c(i, σ(i)) + (p_σ(i) − min p) / (n + 1).
        let bound: Vec<i64> = (0..n)
            .map(|i| {
                let g = self.held[i] as usize;
                cost_units(self.starts[i], self.goals[g]) + (self.price[g] - p_min) / self.scale + 1
            })
            .collect();
        let radius = |units: i64| (units as f64 * COST_UNIT_M2).sqrt();
        // Cells fit most robots' bounds; a robot past them reads every goal.
        let mut sorted = bound.clone();
        sorted.sort_unstable();
        let cell_m = radius(sorted[(n - 1) * 99 / 100]).max(f64::MIN_POSITIVE);
        let grid = Grid::build(cell_m, self.goals.iter().copied().enumerate());
        let mut near = Vec::new();
        let mut added = 0;
        self.broken.clear();
        for (i, &bound_i) in bound.iter().enumerate() {
            if radius(bound_i) <= cell_m {
                grid.near_unsorted(self.starts[i], &mut near);
            } else {
                near.clear();
                near.extend(0..n);
            }
            let g = self.held[i] as usize;
            let mine = self.cost(i, g) + self.price[g];
            let mut broke = false;
            for &j in &near {
                if self.cost(i, j) + self.price[j] + 1 < mine && !self.edges[i].contains(&(j as u32)) {
                    self.edges[i].push(j as u32);
                    added += 1;
                    broke = true;
                }
            }
            if broke {
                self.broken.push(i as u32);
            }
        }
        added
    }

    /// The robots [`Self::certify`] found give up their goals and bid again
    /// at ε = 1.
    fn rebid(&mut self) -> Option<()> {
        self.queue.clear();
        for k in 0..self.broken.len() {
            let i = self.broken[k] as usize;
            let g = std::mem::replace(&mut self.held[i], FREE);
            if let Some(o) = self.owner.get_mut(g as usize) {
                *o = FREE;
            }
            self.queue.push_back(i as u32);
        }
        self.bid_all(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::limit::tests::{grid_goals_10k, scatter};
    use pathfinding::kuhn_munkres::kuhn_munkres_min;
    use pathfinding::matrix::Matrix;

    fn dense_optimum(starts: &[[f64; 2]], goals: &[[f64; 2]]) -> i64 {
        let w = Matrix::from_fn(starts.len(), goals.len(), |(i, j)| cost_units(starts[i], goals[j]));
        kuhn_munkres_min(&w).0
    }

    fn is_permutation(sigma: &[usize]) -> bool {
        let mut seen = vec![false; sigma.len()];
        sigma
            .iter()
            .all(|&g| g < seen.len() && !std::mem::replace(&mut seen[g], true))
    }

    #[test]
    fn test_the_auction_finds_the_dense_optimum() {
        for (trial, n) in [1, 2, 5, 17, 40, 90, 150].into_iter().enumerate() {
            let starts = scatter(n, 12.0, 7 + trial as u64);
            let goals = scatter(n, 12.0, 1000 + trial as u64);
            let (cost, sigma) = min_cost_assignment(&starts, &goals).expect("an assignment");
            assert!(is_permutation(&sigma), "n = {n}");
            let sum: i64 = sigma
                .iter()
                .enumerate()
                .map(|(i, &g)| cost_units(starts[i], goals[g]))
                .sum();
            assert_eq!(cost, sum, "n = {n}: the cost is the assignment's");
            assert_eq!(cost, dense_optimum(&starts, &goals), "n = {n}");
        }
    }

    #[test]
    fn test_the_certificate_adds_the_edges_the_optimum_needs() {
        // From the tightest radius (the bottleneck's) the optimum of squared
        // distances often needs a longer edge: the certificate must find it.
        let mut added_any = 0;
        for trial in 0..12u64 {
            let starts = scatter(60, 10.0, 31 + trial);
            let goals = scatter(60, 10.0, 500 + trial);
            let b = crate::limit::bottleneck_m(&starts, &goals);
            let r2 = b * b * (1.0 + 1e-12);
            let (cost, sigma, added) = min_cost_from_radius(&starts, &goals, r2).expect("an assignment");
            assert!(is_permutation(&sigma));
            assert_eq!(cost, dense_optimum(&starts, &goals), "trial {trial}");
            // The count is of the edges the auction ended with past the short ones.
            let (a, _) = solve(&starts, &goals, r2).expect("solved");
            let short = starts
                .iter()
                .flat_map(|&s| goals.iter().filter(move |&&g| dist2(s, g) <= r2))
                .count();
            let kept: usize = a.edges.iter().map(Vec::len).sum();
            assert_eq!(added, kept - short, "trial {trial}");
            // What the certificate promises: slackness against every goal.
            for i in 0..starts.len() {
                let g = a.held[i] as usize;
                let mine = a.cost(i, g) + a.price[g];
                for j in 0..goals.len() {
                    assert!(
                        mine <= a.cost(i, j) + a.price[j] + 1,
                        "trial {trial}: robot {i} would rather have {j}"
                    );
                }
            }
            added_any += added;
        }
        assert!(added_any > 0, "no trial needed an edge past the bottleneck");
    }

    #[test]
    fn test_the_certificate_finds_a_goal_cheaper_by_price_past_the_edges() {
        // Robot 0 holds goal A, 1 m away, at a high price; goal B is 3 m away
        // and free of charge, cheaper in all, but beyond the edges' radius
        // and farther than A: the certificate must add it and make robot 0
        // bid again.
        let starts = [[0.0, 0.0], [3.5, 0.0]];
        let goals = [[1.0, 0.0], [3.0, 0.0]];
        let mut a = Auction::new(&starts, &goals, 1.0 + 1e-9).expect("one edge each");
        assert_eq!(a.edges, vec![vec![0], vec![1]]);
        (a.held, a.owner) = (vec![0, 1], vec![0, 1]);
        a.price = vec![a.cost(0, 1), 0];
        assert_eq!(a.certify(), 1);
        assert_eq!((a.edges[0].as_slice(), a.broken.as_slice()), (&[0, 1][..], &[0][..]));
        // With A at no price, B is dearer by 8 m² and nothing breaks.
        a.price = vec![0, 0];
        assert_eq!(a.certify(), 0);
    }

    #[test]
    fn test_the_optimum_is_certified_for_ten_thousand_robots() {
        // The scale run's shape: 10 000 robots scattered over the 150 m square
        // of a 100 × 100 grid 1.5 m apart.
        let starts = scatter(10_000, 150.0, 42);
        let goals = grid_goals_10k();
        let (cost, sigma) = min_cost_assignment(&starts, &goals).expect("an assignment");
        assert!(is_permutation(&sigma));
        // No assignment costs less: the dual bound of the prices, over every
        // pair, is within n scaled units of it (weak duality), which for
        // integer costs scaled by n + 1 means equal.
        let n = starts.len();
        let b = crate::limit::bottleneck_m(&starts, &goals);
        let (a, _) = solve(&starts, &goals, 4.0 * b * b * (1.0 + 1e-12)).expect("solved");
        let primal: i64 = (0..n).map(|i| a.cost(i, a.held[i] as usize)).sum();
        let dual: i64 = (0..n)
            .map(|i| (0..n).map(|j| a.cost(i, j) + a.price[j]).min().unwrap())
            .sum::<i64>()
            - a.price.iter().sum::<i64>();
        assert!(primal - dual < a.scale, "gap {} ≥ n + 1", primal - dual);
        assert_eq!(primal / a.scale, cost);
        // And the identity assignment, robot k to goal k, costs more.
        let identity: i64 = (0..n).map(|k| cost_units(starts[k], goals[k])).sum();
        assert!(cost < identity);
    }

    #[test]
    fn test_bad_input_is_none() {
        let p = [[0.0, 0.0], [1.0, 0.0]];
        assert_eq!(min_cost_assignment(&p, &p[..1]), None);
        assert_eq!(min_cost_assignment(&[[f64::NAN, 0.0]], &[[0.0, 0.0]]), None);
        assert_eq!(min_cost_assignment(&[], &[]), Some((0, Vec::new())));
    }
}
