//! What the exchanges tried, seen from the air (issue 11, item 5): proposals
//! started, aborts by reason, and the Propose → Vote round trips.
//!
//! The world reads every frame with the swarm key (its monitor), so this is
//! measured from outside the robots, like the checkers: a proposal is
//! *started* when the first Propose of its transaction goes on the air, and
//! its round trip is the time from that Propose to the proposer's
//! acceptance of a Vote for it. As the robots' own estimator does
//! (`protocol::rtt`, Karn's rule), only a Propose sent once gives a sample,
//! so these are the samples the RFC 6298 estimator took, measured host-side
//! (the estimator keeps no samples, only SRTT and RTTVAR).

use protocol::swap::AbortReason;
use protocol::{Instant, RobotId};
use rustc_hash::FxHashMap;

/// Aborts, one counter per `protocol::swap::AbortReason`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct AbortCounts {
    /// The responder's σ was 0.
    pub no_gain: u64,
    /// The responder was in another exchange.
    pub peer_busy: u64,
    /// No vote after every Propose (the give-up timeout).
    pub no_answer: u64,
    /// Crossed proposals; the lower id's won.
    pub crossed: u64,
    /// σ at the decision instant was 0.
    pub no_longer_helps: u64,
    /// A goal of the exchange had no known position.
    pub unknown_goal: u64,
    /// The decider decided abort (participant side).
    pub decider_aborted: u64,
}

impl AbortCounts {
    /// Counts one abort.
    pub fn add(&mut self, reason: AbortReason) {
        // Exhaustive: a new reason must get a counter (and a summary key).
        let c = match reason {
            AbortReason::NoGain => &mut self.no_gain,
            AbortReason::PeerBusy => &mut self.peer_busy,
            AbortReason::NoAnswer => &mut self.no_answer,
            AbortReason::Crossed => &mut self.crossed,
            AbortReason::NoLongerHelps => &mut self.no_longer_helps,
            AbortReason::UnknownGoal => &mut self.unknown_goal,
            AbortReason::DeciderAborted => &mut self.decider_aborted,
        };
        *c += 1;
    }

    /// All of them.
    pub fn total(&self) -> u64 {
        self.no_gain
            + self.peer_busy
            + self.no_answer
            + self.crossed
            + self.no_longer_helps
            + self.unknown_goal
            + self.decider_aborted
    }
}

/// Round-trip percentiles, seconds (nearest rank).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RttPercentiles {
    /// Samples taken.
    pub samples: u64,
    /// Median.
    pub p50_s: f64,
    /// 90th percentile.
    pub p90_s: f64,
    /// 99th percentile.
    pub p99_s: f64,
    /// Largest.
    pub max_s: f64,
}

impl RttPercentiles {
    /// Nearest-rank percentiles of `samples_us` (None if empty).
    pub fn of(samples_us: &[u64]) -> Option<Self> {
        if samples_us.is_empty() {
            return None;
        }
        let mut v = samples_us.to_vec();
        v.sort_unstable();
        let rank = |p: f64| {
            let k = ((p / 100.0) * v.len() as f64).ceil() as usize;
            // Divided, not multiplied by 1e-6: 50 000 µs is then exactly 0.05 s.
            v[k.clamp(1, v.len()) - 1] as f64 / 1e6
        };
        Some(RttPercentiles {
            samples: v.len() as u64,
            p50_s: rank(50.0),
            p90_s: rank(90.0),
            p99_s: rank(99.0),
            max_s: rank(100.0),
        })
    }
}

/// A transaction whose Propose was seen on the air.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Proposal {
    first_sent: Instant,
    copies: u32,
    /// A Vote reached the proposer already (one sample per transaction).
    answered: bool,
}

/// The tally the world keeps.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Attempts {
    /// Proposals started (distinct transactions with a Propose on the air).
    pub started: u64,
    /// Aborts at the proposer, by reason (they sum to `swap_aborts`).
    pub aborts: AbortCounts,
    /// Aborts at the participant, by reason.
    pub participant_aborts: AbortCounts,
    /// Propose → Vote round trips, µs, in the order taken.
    pub rtt_us: Vec<u64>,
    /// Transactions by (proposer, seq): hundreds of thousands in a large
    /// swarm's run, only ever asked for one (never walked, so no order
    /// reaches an output), which a hash map answers in a cache line or two.
    proposals: FxHashMap<(u16, u32), Proposal>,
}

impl Attempts {
    /// A Propose of transaction (proposer, seq) went on the air at `now`.
    pub fn propose_sent(&mut self, now: Instant, txn: (u16, u32)) {
        let started = &mut self.started;
        self.proposals
            .entry(txn)
            .and_modify(|p| p.copies += 1)
            .or_insert_with(|| {
                *started += 1;
                Proposal {
                    first_sent: now,
                    copies: 1,
                    answered: false,
                }
            });
    }

    /// Robot `to` accepted a Vote of transaction `txn` at `now`.
    pub fn vote_accepted(&mut self, now: Instant, to: RobotId, txn: (u16, u32)) {
        if txn.0 != to.0 {
            return;
        }
        if let Some(p) = self.proposals.get_mut(&txn)
            && !p.answered
        {
            p.answered = true;
            // Karn's rule, as the robot's estimator applies it.
            if p.copies == 1 {
                self.rtt_us.push((now - p.first_sent).as_micros());
            }
        }
    }

    /// The percentiles of the round trips so far.
    pub fn rtt(&self) -> Option<RttPercentiles> {
        RttPercentiles::of(&self.rtt_us)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_abort_counts_sum_to_the_aborts() {
        let mut c = AbortCounts::default();
        // Every reason once, and one twice.
        let mut reasons = [AbortReason::NoGain; 8];
        reasons[..7].copy_from_slice(&AbortReason::ALL);
        for r in reasons {
            c.add(r);
        }
        assert_eq!(c.total(), reasons.len() as u64);
        assert_eq!((c.no_gain, c.decider_aborted), (2, 1));
    }

    #[test]
    fn test_round_trip_only_of_a_propose_sent_once() {
        let mut a = Attempts::default();
        let ms = Instant::from_millis;
        a.propose_sent(ms(10), (1, 7));
        a.vote_accepted(ms(40), RobotId(1), (1, 7));
        // A second vote for it is no second sample.
        a.vote_accepted(ms(50), RobotId(1), (1, 7));
        // Retransmitted: no sample (Karn), but still one proposal.
        a.propose_sent(ms(100), (2, 1));
        a.propose_sent(ms(150), (2, 1));
        a.vote_accepted(ms(160), RobotId(2), (2, 1));
        // A vote that reached someone else than the proposer is not a round trip.
        a.propose_sent(ms(200), (3, 1));
        a.vote_accepted(ms(210), RobotId(4), (3, 1));
        assert_eq!(a.started, 3);
        assert_eq!(a.rtt_us, [30_000]);
    }

    #[test]
    fn test_percentiles_by_nearest_rank() {
        let v: Vec<u64> = (1..=100).map(|k| k * 1000).collect();
        let p = RttPercentiles::of(&v).unwrap();
        assert_eq!(
            (p.samples, p.p50_s, p.p90_s, p.p99_s, p.max_s),
            (100, 0.05, 0.09, 0.099, 0.1)
        );
        assert_eq!(RttPercentiles::of(&[]), None);
        let one = RttPercentiles::of(&[7]).unwrap();
        assert_eq!((one.p50_s, one.max_s), (7e-6, 7e-6));
    }
}
