//! The proposition checker: Propositions 2 and 3, checked at the decider's
//! commit. On the positions the decision used (the decider's own sensed
//! position at that instant, and the one the responder's Yes vote carried,
//! read off the wire), the swap must lower the sum of squared position errors
//! of the two robots (eq. 39). A tolerance of 1e-4 m² absorbs f32 rounding.
//!
//! The same sum on the *true* positions is also computed. Under delay the
//! vote's position is stale, so it can go up without any fault: counted, not
//! a breach.

use std::collections::BTreeMap;

/// f32 rounding of the sums, m².
pub const TOLERANCE_M2: f64 = 1e-4;

/// Sum of squared position errors of robots k and l (the terms V_pk + V_pl of
/// eq. 39, without the factor 1/2) when k tracks `goal_k` and l tracks `goal_l`.
pub fn pair_cost(pos_k: [f64; 2], goal_k: [f64; 2], pos_l: [f64; 2], goal_l: [f64; 2]) -> f64 {
    let sq = |p: [f64; 2], g: [f64; 2]| (g[0] - p[0]).powi(2) + (g[1] - p[1]).powi(2);
    sq(pos_k, goal_k) + sq(pos_l, goal_l)
}

/// A committed swap raised the squared-error sum it was decided on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Breach {
    /// Decision time.
    pub t_s: f64,
    /// The decider.
    pub decider: usize,
    /// The participant.
    pub peer: usize,
    /// The sum before the swap, on the positions used, m².
    pub before_m2: f64,
    /// The sum after it (NaN: no vote was seen for the transaction).
    pub after_m2: f64,
}

/// One committed swap, as the checker needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Commit {
    /// Decision time.
    pub t_s: f64,
    /// The decider and its participant.
    pub decider: usize,
    /// The participant.
    pub peer: usize,
    /// The transaction (proposer, seq).
    pub txn: (u16, u32),
    /// The decider's own position as it sensed it.
    pub used_own: [f64; 2],
    /// True positions of decider and participant now.
    pub true_own: [f64; 2],
    /// True position of the participant now.
    pub true_peer: [f64; 2],
    /// Live positions of the decider's goal before and after.
    pub goal_before: [f64; 2],
    /// Live position of the goal the decider takes.
    pub goal_after: [f64; 2],
}

/// Watches Yes votes on the wire and every commit.
#[derive(Debug, Clone, Default)]
pub struct Proposition {
    /// Positions carried by Yes votes delivered, by transaction (the first
    /// one the decider accepted: it decides on the first it receives).
    votes: BTreeMap<(u16, u32), [f32; 2]>,
    /// Commits that raised the sum they were decided on.
    pub breaches: u64,
    /// Commits that raised the sum on the true positions (stale votes).
    pub stale_increases: u64,
}

impl Proposition {
    /// A Yes vote of transaction `txn` carrying `position_m` reached its decider.
    pub fn vote(&mut self, txn: (u16, u32), position_m: [f32; 2]) {
        self.votes.entry(txn).or_insert(position_m);
    }

    /// The proposer of `txn` aborted it: its vote is no longer needed.
    pub fn aborted(&mut self, txn: (u16, u32)) {
        self.votes.remove(&txn);
    }

    /// The decider committed.
    pub fn committed(&mut self, c: &Commit) -> Option<Breach> {
        let used_peer = self
            .votes
            .remove(&c.txn)
            .map_or([f64::NAN; 2], |p| [f64::from(p[0]), f64::from(p[1])]);
        let before = pair_cost(c.used_own, c.goal_before, used_peer, c.goal_after);
        let after = pair_cost(c.used_own, c.goal_after, used_peer, c.goal_before);
        let true_before = pair_cost(c.true_own, c.goal_before, c.true_peer, c.goal_after);
        let true_after = pair_cost(c.true_own, c.goal_after, c.true_peer, c.goal_before);
        if true_after > true_before + TOLERANCE_M2 {
            self.stale_increases += 1;
        }
        if after.is_nan() || after > before + TOLERANCE_M2 {
            self.breaches += 1;
            return Some(Breach {
                t_s: c.t_s,
                decider: c.decider,
                peer: c.peer,
                before_m2: before,
                after_m2: after,
            });
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn commit(own: [f64; 2], peer_true: [f64; 2]) -> Commit {
        Commit {
            t_s: 1.0,
            decider: 0,
            peer: 1,
            txn: (0, 1),
            used_own: own,
            true_own: own,
            true_peer: peer_true,
            goal_before: [0.0, 0.0],
            goal_after: [10.0, 0.0],
        }
    }

    #[test]
    fn test_a_swap_that_lowers_the_sum_passes() {
        let mut p = Proposition::default();
        // Decider at 10 m tracking the goal at 0; participant at 0 tracking 10.
        p.vote((0, 1), [0.0, 0.0]);
        assert_eq!(p.committed(&commit([10.0, 0.0], [0.0, 0.0])), None);
        assert_eq!(p.breaches, 0);
    }

    #[test]
    fn test_a_swap_that_raises_the_sum_is_a_breach() {
        let mut p = Proposition::default();
        p.vote((0, 1), [10.0, 0.0]);
        let b = p.committed(&commit([0.0, 0.0], [10.0, 0.0])).expect("breach");
        assert_eq!((b.before_m2, b.after_m2), (0.0, 200.0));
        assert_eq!((p.breaches, p.stale_increases), (1, 1));
    }

    #[test]
    fn test_a_commit_without_a_vote_is_a_breach() {
        let mut p = Proposition::default();
        assert!(
            p.committed(&commit([10.0, 0.0], [0.0, 0.0]))
                .is_some_and(|b| b.after_m2.is_nan())
        );
    }

    #[test]
    fn test_the_first_vote_counts_and_an_abort_forgets_it() {
        let mut p = Proposition::default();
        p.vote((0, 1), [0.0, 0.0]);
        p.vote((0, 1), [10.0, 0.0]);
        assert_eq!(p.committed(&commit([10.0, 0.0], [0.0, 0.0])), None);
        p.vote((0, 2), [0.0, 0.0]);
        p.aborted((0, 2));
        assert!(p.votes.is_empty());
    }
}
