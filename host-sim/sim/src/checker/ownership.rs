//! The ownership checker: after every durable write, the goals the robots
//! own durably are a permutation (no goal lost, none held twice). It reads
//! only the records in each robot's simulated flash.
//!
//! Ownership rule (Section 9; `protocol::record` documents the same rule, and
//! this is a separate implementation of it on purpose): a robot owns its
//! recorded goal, except that a robot prepared in transaction T with nonce N
//! owns the goal it would take if its decider's durable record says T
//! committed with nonce N (the commit of that very preparation).

use protocol::Instant;
use protocol::record::DurableRecord;

/// A broken invariant, with enough detail to debug it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Violation {
    /// Two robots resolve to the same goal.
    GoalHeldTwice {
        /// The goal.
        goal: usize,
        /// The first robot holding it.
        first: usize,
        /// The second robot holding it.
        second: usize,
    },
    /// No robot resolves to this goal.
    GoalLost {
        /// The goal.
        goal: usize,
    },
    /// A record names a goal that does not exist.
    GoalOutOfRange {
        /// The robot.
        robot: usize,
        /// The goal it names.
        goal: usize,
    },
}

/// After robot `robot` wrote its record at `t`, ownership was not a permutation.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Breach {
    /// When.
    pub t: Instant,
    /// The robot whose write broke it.
    pub robot: usize,
    /// What its flash held then.
    pub record: Option<DurableRecord>,
    /// How it is broken.
    pub violations: Vec<Violation>,
}

/// Checks every robot's durable records after each write.
#[derive(Debug, Clone, Default)]
pub struct Ownership {
    /// Writes after which ownership was not a permutation.
    pub breaches: u64,
}

impl Ownership {
    /// After robot `robot` wrote at `t`: `records` is every robot's flash now.
    pub fn after_write(
        &mut self,
        t: Instant,
        robot: usize,
        records: &[Option<DurableRecord>],
        goals: usize,
    ) -> Option<Breach> {
        let violations = check_permutation(records, goals);
        if violations.is_empty() {
            return None;
        }
        self.breaches += 1;
        Some(Breach {
            t,
            robot,
            record: records.get(robot).copied().flatten(),
            violations,
        })
    }
}

/// The goal each robot durably owns, resolved by the ownership rule.
/// `records[i]` is robot i's record (None: no valid record in flash, which the
/// caller reports separately; such a robot resolves to no goal).
pub fn resolve(records: &[Option<DurableRecord>]) -> Vec<Option<usize>> {
    records
        .iter()
        .map(|rec| {
            let rec = rec.as_ref()?;
            let Some(p) = rec.prepared else {
                return Some(rec.goal.index());
            };
            let decider = records.get(p.decider.index()).and_then(|d| d.as_ref());
            let committed = decider
                .and_then(|d| d.committed)
                .is_some_and(|c| c.txn == p.txn && c.nonce == p.nonce);
            Some(if committed { p.take.index() } else { rec.goal.index() })
        })
        .collect()
}

/// Checks that the resolved ownership is a permutation of the `goals` goals
/// over the robots: every goal held exactly once.
pub fn check_permutation(records: &[Option<DurableRecord>], goals: usize) -> Vec<Violation> {
    let owned = resolve(records);
    let mut holder: Vec<Option<usize>> = vec![None; goals];
    let mut out = Vec::new();
    for (robot, g) in owned.iter().enumerate() {
        let Some(g) = *g else { continue };
        match holder.get_mut(g) {
            None => out.push(Violation::GoalOutOfRange { robot, goal: g }),
            Some(Some(first)) => out.push(Violation::GoalHeldTwice {
                goal: g,
                first: *first,
                second: robot,
            }),
            Some(slot) => *slot = Some(robot),
        }
    }
    for (goal, h) in holder.iter().enumerate() {
        if h.is_none() {
            out.push(Violation::GoalLost { goal });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::record::{Committed, Prepared};
    use protocol::wire::TxnId;
    use protocol::{GoalId, RobotId};

    fn rec(goal: u16) -> Option<DurableRecord> {
        Some(DurableRecord::new(GoalId(goal)))
    }

    #[test]
    fn test_plain_records_form_a_permutation() {
        assert!(check_permutation(&[rec(1), rec(0), rec(2)], 3).is_empty());
        let v = check_permutation(&[rec(1), rec(1), rec(2)], 3);
        assert!(v.contains(&Violation::GoalHeldTwice {
            goal: 1,
            first: 0,
            second: 1
        }));
        assert!(v.contains(&Violation::GoalLost { goal: 0 }));
        assert_eq!(check_permutation(&[rec(5)], 1).len(), 2);
    }

    #[test]
    fn test_prepared_robot_resolves_through_its_decider() {
        let txn = TxnId {
            proposer: RobotId(0),
            seq: 4,
        };
        // Robot 1 prepared to take goal 0 from robot 0, giving goal 1.
        let mut participant = DurableRecord::new(GoalId(1));
        participant.prepared = Some(Prepared {
            txn,
            decider: RobotId(0),
            take: GoalId(0),
            nonce: 7,
        });
        // Before the decision: decider still owns 0, participant 1.
        assert!(check_permutation(&[rec(0), Some(participant)], 2).is_empty());
        // At the commit point: the decider's record switches, and with it the
        // participant's resolved goal.
        let mut decider = DurableRecord::new(GoalId(1));
        decider.committed = Some(Committed {
            txn,
            participant: RobotId(1),
            gave: GoalId(0),
            nonce: 7,
        });
        assert_eq!(resolve(&[Some(decider), Some(participant)]), [Some(1), Some(0)]);
        assert!(check_permutation(&[Some(decider), Some(participant)], 2).is_empty());
        // A commit record for a different transaction does not count.
        decider.committed = Some(Committed {
            txn: TxnId { seq: 5, ..txn },
            participant: RobotId(1),
            gave: GoalId(0),
            nonce: 7,
        });
        assert!(!check_permutation(&[Some(decider), Some(participant)], 2).is_empty());
        // Nor does a commit of the same transaction but another preparation
        // (an earlier one, whose outcome a stale frame might carry).
        decider.committed = Some(Committed {
            txn,
            participant: RobotId(1),
            gave: GoalId(0),
            nonce: 6,
        });
        assert_eq!(resolve(&[Some(decider), Some(participant)]), [Some(1), Some(1)]);
        assert!(!check_permutation(&[Some(decider), Some(participant)], 2).is_empty());
    }
}
