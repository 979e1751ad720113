//! Timers from measured round trips: the retransmission timeout of RFC 6298
//! ("Computing TCP's Retransmission Timer"), as quinn-proto's `RttEstimator`
//! keeps it for RFC 9002's probe timeout, as data inside the sans-IO
//! [`crate::swap::Swap`].
//!
//! * **Samples** come from a Propose answered by a Vote, timed from the
//!   Propose's first copy, and only when that was its only copy (Karn's
//!   rule, RFC 6298 §3: the vote of a retransmitted Propose may answer either
//!   copy). A Vote of any kind answers the Propose, so NoGain and Busy give
//!   samples too.
//! * **Smoothing** (RFC 6298 §2.2–2.3): the first sample R sets SRTT = R and
//!   RTTVAR = R/2; each later one RTTVAR = ¾·RTTVAR + ¼·|SRTT − R|, then
//!   SRTT = ⅞·SRTT + ⅛·R. RTO = SRTT + max(G, 4·RTTVAR), G = [`MIN_RTO`]
//!   (the robots' control period: nothing is looked at more often).
//! * **Before any sample** the RTO is the configured retransmission interval
//!   (`SwapConfig::retransmit`): today's fixed value is the initial estimate
//!   (RFC 6298 §2.1 uses 1 s there; a swarm radio is far quicker).
//! * **Backoff** (§5.5): every retransmission of a Propose doubles the RTO,
//!   and the doubling is kept for later exchanges until a valid sample
//!   (§5.7), so that a slow radio quickly stops being flooded and the next
//!   Propose, sent once, gives a sample.
//! * **Bounds**: the RTO is clamped to [[`MIN_RTO`], [`MAX_RTO`]] before and
//!   after backoff. [`MAX_RTO`] (1 s) keeps the in-doubt query interval, which
//!   follows the RTO in the ratio of the configured intervals, at most
//!   [`MAX_QUERY`], so that an exchange in doubt is resolved within the DST's
//!   bound after a heal.
//!
//! One estimator per robot, not per peer: the state machine is one exchange
//! at a time and has a fixed memory budget (16 bytes here against a table of
//! the roster's size), and the robots of one swarm share one radio whose
//! delay does not depend much on the peer. A far peer's slow answer raises
//! the estimate for a near one (a longer timeout, never a lost exchange); a
//! near one's lowers it, and the far peer's next Propose then backs off.

use crate::time::Duration;

/// The RTO's floor and the clock granularity G of RFC 6298: the control
/// period of the paper's robots (10 ms).
pub const MIN_RTO: Duration = Duration::from_millis(10);

/// The RTO's ceiling, backoff included.
pub const MAX_RTO: Duration = Duration::from_millis(1000);

/// The in-doubt query interval's ceiling. The DST's in-doubt bound after a
/// heal is 2 s, and a query may be lost to a salt its decider changed
/// during the faults (its notice teaches the new one): two query intervals,
/// a notice and a round trip must fit. At 1 s they did not (DST seed 25 of
/// paper-sim3 was in doubt 2.74 s after the heal).
pub const MAX_QUERY: Duration = Duration::from_millis(500);

/// Doublings at most (2⁷ × 10 ms > [`MAX_RTO`] already).
pub const MAX_BACKOFF: u8 = 7;

/// Smoothed round-trip time and its variation (RFC 6298), with the backoff
/// of the timeouts since the last valid sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RttEstimator {
    /// SRTT, µs (0 before the first sample).
    srtt_us: u32,
    /// RTTVAR, µs.
    rttvar_us: u32,
    /// Valid samples taken (saturating).
    samples: u16,
    /// Doublings of the RTO since the last valid sample.
    backoff: u8,
}

impl RttEstimator {
    /// An estimator without samples. The initial RTO is not stored (the
    /// caller's configuration holds it; [`rto`](Self::rto) takes it).
    pub const NEW: RttEstimator = RttEstimator {
        srtt_us: 0,
        rttvar_us: 0,
        samples: 0,
        backoff: 0,
    };

    /// One valid round trip (Karn's rule is the caller's: never from a
    /// retransmitted message). Resets the backoff (RFC 6298 §5.7).
    pub fn on_sample(&mut self, rtt: Duration) {
        let r = rtt.as_micros().min(u64::from(u32::MAX)) as u32;
        if self.samples == 0 {
            // §2.2.
            self.srtt_us = r;
            self.rttvar_us = r / 2;
        } else {
            // §2.3, β = 1/4 then α = 1/8, in integers.
            let err = self.srtt_us.abs_diff(r);
            self.rttvar_us = ((3 * u64::from(self.rttvar_us) + u64::from(err)) / 4) as u32;
            self.srtt_us = ((7 * u64::from(self.srtt_us) + u64::from(r)) / 8) as u32;
        }
        self.samples = self.samples.saturating_add(1);
        self.backoff = 0;
    }

    /// A retransmission timer expired: the RTO doubles (§5.5), up to [`MAX_RTO`].
    pub fn on_timeout(&mut self) {
        self.backoff = self.backoff.saturating_add(1).min(MAX_BACKOFF);
    }

    /// The retransmission timeout now: SRTT + max(G, 4·RTTVAR), or
    /// `initial` before any sample, clamped, doubled per backoff, clamped.
    pub fn rto(&self, initial: Duration) -> Duration {
        let base = if self.samples == 0 {
            initial.as_micros()
        } else {
            let var = (4 * u64::from(self.rttvar_us)).max(MIN_RTO.as_micros());
            u64::from(self.srtt_us) + var
        };
        let base = u64::from(clamp_us(base));
        Duration::from_micros(u64::from(clamp_us(base << self.backoff)))
    }

    /// `value` scaled as the RTO is scaled from `initial_rto`, within
    /// [[`MIN_RTO`], `ceiling`]: how the in-doubt query interval follows the
    /// round trips (its configured value is its initial value).
    pub fn scaled(&self, initial_rto: Duration, value: Duration, ceiling: Duration) -> Duration {
        let initial_us = u64::from(clamp_us(initial_rto.as_micros()));
        let scaled =
            u128::from(value.as_micros()) * u128::from(self.rto(initial_rto).as_micros()) / u128::from(initial_us);
        let us = (scaled.min(u128::from(u64::MAX)) as u64)
            .clamp(MIN_RTO.as_micros(), ceiling.as_micros().max(MIN_RTO.as_micros()));
        Duration::from_micros(us)
    }

    /// SRTT, once there is a sample.
    pub fn smoothed(&self) -> Option<Duration> {
        (self.samples > 0).then_some(Duration::from_micros(u64::from(self.srtt_us)))
    }

    /// RTTVAR, once there is a sample.
    pub fn variation(&self) -> Option<Duration> {
        (self.samples > 0).then_some(Duration::from_micros(u64::from(self.rttvar_us)))
    }

    /// Valid samples taken since boot (saturating).
    pub fn samples(&self) -> u16 {
        self.samples
    }

    /// Doublings since the last valid sample.
    pub fn backoff(&self) -> u8 {
        self.backoff
    }
}

/// `us` within [[`MIN_RTO`], [`MAX_RTO`]], as u32 µs.
const fn clamp_us(us: u64) -> u32 {
    let lo = MIN_RTO.as_micros();
    let hi = MAX_RTO.as_micros();
    let c = if us < lo {
        lo
    } else if us > hi {
        hi
    } else {
        us
    };
    c as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    /// A new estimator given these round trips, in milliseconds, in order.
    fn after(samples_ms: &[u64]) -> RttEstimator {
        let mut e = RttEstimator::NEW;
        for &s in samples_ms {
            e.on_sample(ms(s));
        }
        e
    }

    #[test]
    fn test_rto_is_the_initial_value_before_any_sample() {
        let e = RttEstimator::NEW;
        assert_eq!((e.rto(ms(50)), e.smoothed(), e.samples()), (ms(50), None, 0));
    }

    #[test]
    fn test_first_sample_sets_srtt_and_half_variation_rfc6298_2_2() {
        let e = after(&[200]);
        assert_eq!((e.smoothed(), e.variation()), (Some(ms(200)), Some(ms(100))));
        // 200 + 4 × 100.
        assert_eq!(e.rto(ms(50)), ms(600));
    }

    #[test]
    fn test_later_samples_smooth_by_one_eighth_and_one_quarter_rfc6298_2_3() {
        let e = after(&[200, 120]);
        // RTTVAR = 3/4·100 + 1/4·|200 − 120| = 95; SRTT = 7/8·200 + 1/8·120 = 190.
        assert_eq!((e.smoothed(), e.variation()), (Some(ms(190)), Some(ms(95))));
        assert_eq!(e.rto(ms(50)), ms(570));
    }

    #[test]
    fn test_variation_floor_is_the_granularity() {
        let e = after(&[30; 100]);
        // RTTVAR decays to 0: RTO = SRTT + G.
        assert_eq!(e.rto(ms(50)), ms(40));
    }

    #[test]
    fn test_timeouts_double_until_the_ceiling_and_a_sample_resets() {
        let mut e = RttEstimator::NEW;
        let mut seen = Vec::new();
        for _ in 0..10 {
            seen.push(e.rto(ms(50)).as_micros() / 1000);
            e.on_timeout();
        }
        assert_eq!(seen, [50, 100, 200, 400, 800, 1000, 1000, 1000, 1000, 1000]);
        assert_eq!(e.backoff(), MAX_BACKOFF);
        e.on_sample(ms(20));
        assert_eq!((e.backoff(), e.rto(ms(50))), (0, ms(60)));
    }

    #[test]
    fn test_bounds_hold_for_extreme_settings_and_samples() {
        assert_eq!(RttEstimator::NEW.rto(Duration::ZERO), MIN_RTO);
        assert_eq!(RttEstimator::NEW.rto(Duration::from_micros(u64::MAX)), MAX_RTO);
        let mut e = RttEstimator::NEW;
        e.on_sample(Duration::from_micros(u64::MAX));
        assert_eq!(e.rto(ms(50)), MAX_RTO);
        e.on_sample(Duration::ZERO);
        assert!(e.rto(ms(50)) >= MIN_RTO && e.rto(ms(50)) <= MAX_RTO);
    }

    #[test]
    fn test_query_interval_follows_the_rto_in_the_configured_ratio() {
        let mut e = RttEstimator::NEW;
        assert_eq!(e.scaled(ms(50), ms(200), MAX_QUERY), ms(200), "the initial value");
        e.on_sample(ms(100));
        // RTO 300 ms: the query interval is 4 × that, within its ceiling.
        assert_eq!(e.scaled(ms(50), ms(200), MAX_QUERY), MAX_QUERY);
        let mut quick = RttEstimator::NEW;
        for _ in 0..100 {
            quick.on_sample(ms(1));
        }
        // RTO 11 ms → 44 ms.
        assert_eq!(quick.scaled(ms(50), ms(200), MAX_QUERY), ms(44));
    }

    #[test]
    fn test_samples_are_counted_and_the_variation_known_only_after_one() {
        let mut e = RttEstimator::NEW;
        assert_eq!((e.variation(), e.samples()), (None, 0));
        // A timeout measures nothing (Karn's rule is the caller's).
        e.on_timeout();
        assert_eq!((e.variation(), e.samples()), (None, 0));
        for n in 1..=3u16 {
            e.on_sample(ms(20));
            assert_eq!(e.samples(), n);
        }
        // 10 ms, then 3/4 of it twice (the error is 0).
        assert_eq!(e.variation(), Some(Duration::from_micros(5_625)));
    }
}
