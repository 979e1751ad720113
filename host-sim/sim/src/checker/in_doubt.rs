//! The in-doubt tracker: how long any robot's flash has said "prepared in
//! T" (the participant cannot know the outcome). Read from the durable
//! records only. The bound after healing is the DST's to judge
//! (`dst::IN_DOUBT_BOUND_S`); this keeps the longest episode of the run.

use crate::time::Seconds;
use protocol::Instant;
use protocol::record::DurableRecord;
use protocol::wire::TxnId;

/// Since when each robot has been in doubt, and the longest episode.
#[derive(Debug, Clone, Default)]
pub struct InDoubt {
    since: Vec<Option<(TxnId, Instant)>>,
    /// Longest time any robot's flash said it was prepared, seconds.
    pub max_s: f64,
}

impl InDoubt {
    /// Tracks `robots` robots.
    pub fn new(robots: usize) -> Self {
        InDoubt {
            since: vec![None; robots],
            max_s: 0.0,
        }
    }

    /// Robot `i`'s flash holds `record` from `now` on.
    pub fn after_write(&mut self, i: usize, record: Option<&DurableRecord>, now: Instant) {
        let prepared = record.and_then(|r| r.prepared).map(|p| p.txn);
        let Some(since) = self.since.get_mut(i) else {
            return;
        };
        match (*since, prepared) {
            (Some((t, _)), Some(p)) if t == p => {}
            (old, p) => {
                if let Some((_, start)) = old {
                    self.max_s = self.max_s.max((now - start).as_secs_f64());
                }
                *since = p.map(|t| (t, now));
            }
        }
    }

    /// The run ends at `now`: episodes still open count up to it.
    pub fn close(&mut self, now: Instant) {
        for (_, start) in self.since.iter().flatten() {
            self.max_s = self.max_s.max((now - *start).as_secs_f64());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::record::Prepared;
    use protocol::{GoalId, RobotId};

    #[test]
    fn test_an_episode_lasts_from_prepare_to_resolution() {
        let txn = TxnId {
            proposer: RobotId(1),
            seq: 3,
        };
        let mut prepared = DurableRecord::new(GoalId(0));
        prepared.prepared = Some(Prepared {
            txn,
            decider: RobotId(1),
            take: GoalId(1),
            nonce: 1,
        });
        let mut d = InDoubt::new(2);
        d.after_write(0, Some(&prepared), Instant::from_millis(100));
        // The same preparation written again does not restart the clock.
        d.after_write(0, Some(&prepared), Instant::from_millis(200));
        d.after_write(0, Some(&DurableRecord::new(GoalId(1))), Instant::from_millis(600));
        assert!((d.max_s - 0.5).abs() < 1e-12);
        d.after_write(1, Some(&prepared), Instant::from_millis(700));
        d.close(Instant::from_millis(1700));
        assert!((d.max_s - 1.0).abs() < 1e-12);
    }
}
