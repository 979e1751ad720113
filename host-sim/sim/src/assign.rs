//! The initial goal assignment P(0) (`swarm.assignment`), drawn from the
//! seed after the start poses.

use crate::scenario::{Assignment, Scenario};
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

/// Robot i's first goal, for every robot.
pub fn initial_goals(s: &Scenario, rng: &mut ChaCha8Rng) -> Vec<usize> {
    let mut goal_of: Vec<usize> = (0..s.robots).collect();
    match &s.assignment {
        Assignment::Random => goal_of.shuffle(rng),
        Assignment::Identity => {}
        Assignment::Explicit(p) => goal_of.clone_from(p),
        Assignment::Local { block_m } => goal_of = local(s, *block_m, rng),
    }
    goal_of
}

/// The block of side `block_m` that goal `g` lies in at t = 0.
fn block_of(s: &Scenario, g: usize, block_m: f64) -> (i64, i64) {
    let p = s.goal_at_start(g);
    ((p[0] / block_m).floor() as i64, (p[1] / block_m).floor() as i64)
}

/// [`Assignment::Local`]: the goals of each block permuted among the robots
/// of the same indices, one block after another in the order of their
/// coordinates, each block's goals in index order.
fn local(s: &Scenario, block_m: f64, rng: &mut ChaCha8Rng) -> Vec<usize> {
    let mut goal_of: Vec<usize> = (0..s.robots).collect();
    let mut by_block: Vec<((i64, i64), usize)> = (0..s.robots).map(|g| (block_of(s, g, block_m), g)).collect();
    by_block.sort_unstable();
    for run in by_block.chunk_by(|a, b| a.0 == b.0) {
        let members: Vec<usize> = run.iter().map(|&(_, g)| g).collect();
        let mut goals = members.clone();
        goals.shuffle(rng);
        for (i, g) in members.into_iter().zip(goals) {
            if let Some(slot) = goal_of.get_mut(i) {
                *slot = g;
            }
        }
    }
    goal_of
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn grid(extra: &str) -> Scenario {
        let text = format!(
            "[swarm]\nrobots = 400\nformation = \"grid\"\nformation_spacing_m = 1.5\nstart_min_separation_m = 0.6\n{extra}\n[leader]\nx_m = 3.0\ny_m = -2.0\n"
        );
        Scenario::parse("grid", &text).unwrap()
    }

    /// How far the goal given to a robot furthest lies from its own
    /// index's goal, m.
    fn farthest_m(s: &Scenario, goal_of: &[usize]) -> f64 {
        goal_of
            .iter()
            .enumerate()
            .map(|(i, &g)| {
                let (a, b) = (s.goal_at_start(i), s.goal_at_start(g));
                (a[0] - b[0]).hypot(a[1] - b[1])
            })
            .fold(0.0, f64::max)
    }

    fn is_permutation(goal_of: &[usize]) -> bool {
        let mut seen = vec![false; goal_of.len()];
        goal_of
            .iter()
            .all(|&g| g < seen.len() && !std::mem::replace(&mut seen[g], true))
    }

    /// A local assignment is a permutation that keeps every goal in its
    /// block, moves most robots off their own index's goal, and is the
    /// seed's: the same draws give the same assignment.
    #[test]
    fn test_a_local_assignment_permutes_the_goals_within_their_blocks_only() {
        let s = grid("assignment = \"local\"\nassignment_block_m = 6.0");
        let goal_of = initial_goals(&s, &mut ChaCha8Rng::seed_from_u64(3));
        assert!(is_permutation(&goal_of));
        for (i, &g) in goal_of.iter().enumerate() {
            assert_eq!(block_of(&s, i, 6.0), block_of(&s, g, 6.0), "robot {i} given goal {g}");
        }
        let moved = goal_of.iter().enumerate().filter(|&(i, &g)| i != g).count();
        assert!(moved > 300, "{moved} of 400 moved");
        // 16 goals to a 6 m block of a 1.5 m grid: at most its diagonal away.
        let far = farthest_m(&s, &goal_of);
        assert!(far > 3.0 && far < 6.0 * 2f64.sqrt(), "{far}");
        assert_eq!(goal_of, initial_goals(&s, &mut ChaCha8Rng::seed_from_u64(3)));
        assert_ne!(goal_of, initial_goals(&s, &mut ChaCha8Rng::seed_from_u64(4)));
    }

    /// Blocks are squares of the given side: one as wide as the formation
    /// holds every goal, and one smaller than the spacing holds one goal
    /// each, which leaves every robot its own index's goal.
    #[test]
    fn test_the_block_side_sets_how_far_a_goal_may_move() {
        let one = grid("assignment = \"local\"\nassignment_block_m = 1.0");
        let goal_of = initial_goals(&one, &mut ChaCha8Rng::seed_from_u64(1));
        assert_eq!(goal_of, (0..400).collect::<Vec<_>>());
        let all = grid("assignment = \"local\"\nassignment_block_m = 1000.0");
        let goal_of = initial_goals(&all, &mut ChaCha8Rng::seed_from_u64(1));
        assert!(is_permutation(&goal_of));
        let far = farthest_m(&all, &goal_of);
        assert!(far > 15.0, "{far}: one block is the whole 30 m grid");
    }

    /// The other assignments are what they say.
    #[test]
    fn test_random_identity_and_explicit_assignments() {
        let random = initial_goals(&grid(""), &mut ChaCha8Rng::seed_from_u64(1));
        assert!(is_permutation(&random) && random != (0..400).collect::<Vec<_>>());
        let identity = initial_goals(&grid("assignment = \"identity\""), &mut ChaCha8Rng::seed_from_u64(1));
        assert_eq!(identity, (0..400).collect::<Vec<_>>());
        let list: Vec<String> = (0..400).rev().map(|g| g.to_string()).collect();
        let explicit = grid(&format!("assignment = [{}]", list.join(", ")));
        let goal_of = initial_goals(&explicit, &mut ChaCha8Rng::seed_from_u64(1));
        assert_eq!(goal_of, (0..400).rev().collect::<Vec<_>>());
    }
}
