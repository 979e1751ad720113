//! The ownership checker: after every durable write, the goals the robots
//! own durably are a permutation (no goal lost, none held twice). It reads
//! only the records in each robot's simulated flash.
//!
//! Ownership rule (Section 9; `protocol::record` documents the same rule, and
//! this is a separate implementation of it on purpose): a robot owns its
//! recorded goal, except that a robot prepared in transaction T with nonce N
//! owns the goal it would take if its decider's durable record says T
//! committed with nonce N (the commit of that very preparation).
//!
//! A write changes what at most a few robots resolve to: the writer, and the
//! robots prepared with it as their decider. The checker keeps, for every
//! goal, how many robots resolve to it, and re-resolves only those robots
//! after each write, so a write costs O(1) at any swarm size, not O(N) (at
//! 10 000 robots the full check after every write was most of a run's time).
//! It is exact: a write after which any goal is held other than once is a
//! breach, and the full [`check_permutation`] then names the violations.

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
    /// Built from the records at the first write, kept up to date after.
    index: Option<Index>,
}

/// Who resolves to what, maintained write by write.
#[derive(Debug, Clone)]
struct Index {
    /// What each robot resolved to after the last write.
    resolved: Vec<Option<usize>>,
    /// The decider each robot's preparation names (in range), if any.
    decider_of: Vec<Option<usize>>,
    /// The robots prepared with each robot as their decider.
    dependents: Vec<Vec<usize>>,
    /// Robots resolving to each goal.
    holders: Vec<u32>,
    /// Goals not held by exactly one robot.
    wrong_goals: usize,
    /// Robots resolving to a goal outside the formation.
    out_of_range: usize,
}

impl Index {
    fn build(records: &[Option<DurableRecord>], goals: usize) -> Index {
        let n = records.len();
        let mut index = Index {
            resolved: vec![None; n],
            decider_of: vec![None; n],
            dependents: vec![Vec::new(); n],
            holders: vec![0; goals],
            wrong_goals: goals,
            out_of_range: 0,
        };
        for i in 0..n {
            index.refresh(records, i);
        }
        index
    }

    /// Robot `i`'s record changed: its decider link and what it, and those
    /// waiting on it, resolve to.
    fn after_write(&mut self, records: &[Option<DurableRecord>], i: usize) {
        self.refresh(records, i);
        // Lent out, not copied: resolving does not change who waits on whom.
        let waiting = self.dependents.get_mut(i).map(std::mem::take).unwrap_or_default();
        for &j in &waiting {
            self.resolve_again(records, j);
        }
        if let Some(list) = self.dependents.get_mut(i) {
            *list = waiting;
        }
    }

    fn refresh(&mut self, records: &[Option<DurableRecord>], i: usize) {
        let decider = records
            .get(i)
            .copied()
            .flatten()
            .and_then(|r| r.prepared)
            .map(|p| p.decider.index())
            .filter(|&d| d < records.len());
        if let Some(slot) = self.decider_of.get_mut(i)
            && *slot != decider
        {
            if let Some(old) = *slot
                && let Some(list) = self.dependents.get_mut(old)
            {
                list.retain(|&j| j != i);
            }
            if let Some(new) = decider
                && let Some(list) = self.dependents.get_mut(new)
            {
                list.push(i);
            }
            *slot = decider;
        }
        self.resolve_again(records, i);
    }

    fn resolve_again(&mut self, records: &[Option<DurableRecord>], i: usize) {
        let now = resolve_one(records, i);
        let Some(before) = self.resolved.get(i).copied() else {
            return;
        };
        if now != before {
            if let Some(g) = before {
                self.hold(g, false);
            }
            if let Some(g) = now {
                self.hold(g, true);
            }
            self.resolved[i] = now;
        }
    }

    /// One more (or one fewer) robot resolves to goal `g`.
    fn hold(&mut self, g: usize, more: bool) {
        let Some(count) = self.holders.get_mut(g) else {
            if more {
                self.out_of_range += 1;
            } else {
                self.out_of_range -= 1;
            }
            return;
        };
        let was_right = *count == 1;
        *count = if more { *count + 1 } else { *count - 1 };
        match (was_right, *count == 1) {
            (true, false) => self.wrong_goals += 1,
            (false, true) => self.wrong_goals -= 1,
            _ => {}
        }
    }

    fn is_permutation(&self) -> bool {
        self.wrong_goals == 0 && self.out_of_range == 0
    }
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
        let index = match &mut self.index {
            Some(index) if index.resolved.len() == records.len() && index.holders.len() == goals => {
                index.after_write(records, robot);
                index
            }
            slot => slot.insert(Index::build(records, goals)),
        };
        if index.is_permutation() {
            return None;
        }
        let violations = check_permutation(records, goals);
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
    (0..records.len()).map(|i| resolve_one(records, i)).collect()
}

/// The goal robot `i` durably owns (see [`resolve`]).
fn resolve_one(records: &[Option<DurableRecord>], i: usize) -> Option<usize> {
    let rec = records.get(i)?.as_ref()?;
    let Some(p) = rec.prepared else {
        return Some(rec.goal.index());
    };
    let decider = records.get(p.decider.index()).and_then(|d| d.as_ref());
    let committed = decider
        .and_then(|d| d.committed)
        .is_some_and(|c| c.txn == p.txn && c.nonce == p.nonce);
    Some(if committed { p.take.index() } else { rec.goal.index() })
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
        let commit = Committed {
            txn,
            participant: RobotId(1),
            gave: GoalId(0),
            nonce: 7,
        };
        decider.committed = Some(commit);
        assert_eq!(resolve(&[Some(decider), Some(participant)]), [Some(1), Some(0)]);
        assert!(check_permutation(&[Some(decider), Some(participant)], 2).is_empty());
        // A commit record for a different transaction does not count.
        decider.committed = Some(Committed {
            txn: TxnId { seq: 5, ..txn },
            ..commit
        });
        assert!(!check_permutation(&[Some(decider), Some(participant)], 2).is_empty());
        // Nor does a commit of the same transaction but another preparation
        // (an earlier one, whose outcome a stale frame might carry).
        decider.committed = Some(Committed { nonce: 6, ..commit });
        assert_eq!(resolve(&[Some(decider), Some(participant)]), [Some(1), Some(1)]);
        assert!(!check_permutation(&[Some(decider), Some(participant)], 2).is_empty());
    }

    /// The incremental checker finds a breach after exactly the writes after
    /// which the full check finds one, over random writes of plain,
    /// prepared, committed and missing records (deciders in and out of
    /// range, goals in and out of the formation).
    #[test]
    fn test_incremental_check_agrees_with_the_full_check_on_every_write() {
        let (n, goals) = (6usize, 6usize);
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut rnd = |k: u64| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x % k
        };
        let mut records: Vec<Option<DurableRecord>> = (0..n).map(|i| rec(i as u16)).collect();
        let mut checker = Ownership::default();
        let (mut breaches, mut fine) = (0, 0);
        for _ in 0..20_000 {
            let i = rnd(n as u64) as usize;
            let txn = TxnId {
                proposer: RobotId(rnd(n as u64 + 1) as u16),
                seq: rnd(2) as u32,
            };
            let mut r = DurableRecord::new(GoalId(rnd(goals as u64 + 1) as u16));
            match rnd(4) {
                0 => {}
                1 => {
                    r.prepared = Some(Prepared {
                        txn,
                        decider: RobotId(rnd(n as u64 + 1) as u16),
                        take: GoalId(rnd(goals as u64) as u16),
                        nonce: rnd(2) as u32,
                    })
                }
                2 => {
                    r.committed = Some(Committed {
                        txn,
                        participant: RobotId(rnd(n as u64) as u16),
                        gave: GoalId(rnd(goals as u64) as u16),
                        nonce: rnd(2) as u32,
                    })
                }
                _ => {}
            }
            let mut writes = vec![(i, if rnd(10) == 0 { None } else { Some(r) })];
            // Now and then every robot writes back its own goal, one write
            // at a time, so that permutations (and their breaking) occur.
            if rnd(3) == 0 {
                writes.extend((0..n).map(|k| (k, rec(k as u16))));
            }
            for (k, record) in writes {
                records[k] = record;
                let full = !check_permutation(&records, goals).is_empty();
                let fast = checker.after_write(Instant::ZERO, k, &records, goals).is_some();
                assert_eq!(fast, full, "after robot {k} wrote: {records:?}");
                if full {
                    breaches += 1;
                } else {
                    fine += 1;
                }
            }
        }
        assert!(breaches > 1000 && fine > 1000, "{breaches} breaches, {fine} fine");
    }
}
