//! Time, as smoltcp does it: integer microseconds in small newtypes.
//!
//! Integer time keeps lockstep simulation exact: 0.01 s is exactly 10 000 µs, so
//! a run never drifts because of rounding, and comparisons are total.

use core::fmt;
use core::ops::{Add, AddAssign, Sub};
use postcard::experimental::max_size::MaxSize;
use serde::{Deserialize, Serialize};

/// A point in time, in microseconds since an arbitrary epoch (boot, or the
/// start of a simulated run).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, MaxSize)]
pub struct Instant {
    /// Microseconds since the epoch (private: read it with
    /// [`as_micros`](Self::as_micros)).
    micros: u64,
}

/// A span of time in microseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, MaxSize)]
pub struct Duration {
    /// Length in microseconds (private: read it with
    /// [`as_micros`](Self::as_micros)).
    micros: u64,
}

impl Instant {
    /// The epoch.
    pub const ZERO: Instant = Instant { micros: 0 };

    /// An instant from microseconds.
    pub const fn from_micros(micros: u64) -> Self {
        Instant { micros }
    }

    /// An instant from milliseconds.
    pub const fn from_millis(millis: u64) -> Self {
        Instant {
            micros: millis.saturating_mul(1000),
        }
    }

    /// Microseconds since the epoch.
    pub const fn as_micros(self) -> u64 {
        self.micros
    }

    /// Seconds since the epoch, for control maths and reports.
    pub fn secs_f32(self) -> f32 {
        self.micros as f32 * 1e-6
    }

    /// Time elapsed since `earlier`; zero if `earlier` is later.
    pub const fn saturating_since(self, earlier: Instant) -> Duration {
        Duration {
            micros: self.micros.saturating_sub(earlier.micros),
        }
    }
}

impl Duration {
    /// Zero length.
    pub const ZERO: Duration = Duration { micros: 0 };

    /// A duration from microseconds.
    pub const fn from_micros(micros: u64) -> Self {
        Duration { micros }
    }

    /// A duration from milliseconds.
    pub const fn from_millis(millis: u64) -> Self {
        Duration {
            micros: millis.saturating_mul(1000),
        }
    }

    /// Length in microseconds.
    pub const fn as_micros(self) -> u64 {
        self.micros
    }

    /// A duration from seconds, rounded to the microsecond. Negative or
    /// non-finite input gives `None`.
    pub fn from_secs_f32(secs: f32) -> Option<Self> {
        if !secs.is_finite() || !(0.0..=1.8e13).contains(&secs) {
            return None;
        }
        Some(Duration {
            micros: (secs * 1e6 + 0.5) as u64,
        })
    }

    /// Length in seconds.
    pub fn secs_f32(self) -> f32 {
        self.micros as f32 * 1e-6
    }
}

impl Add<Duration> for Instant {
    type Output = Instant;
    fn add(self, rhs: Duration) -> Instant {
        Instant {
            micros: self.micros.saturating_add(rhs.micros),
        }
    }
}

impl AddAssign<Duration> for Instant {
    fn add_assign(&mut self, rhs: Duration) {
        *self = *self + rhs;
    }
}

impl Sub<Instant> for Instant {
    type Output = Duration;
    fn sub(self, rhs: Instant) -> Duration {
        self.saturating_since(rhs)
    }
}

impl Add for Duration {
    type Output = Duration;
    fn add(self, rhs: Duration) -> Duration {
        Duration {
            micros: self.micros.saturating_add(rhs.micros),
        }
    }
}

impl fmt::Display for Instant {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{:06}s", self.micros / 1_000_000, self.micros % 1_000_000)
    }
}

impl fmt::Display for Duration {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{:06}s", self.micros / 1_000_000, self.micros % 1_000_000)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_duration_from_secs_rejects_bad_values() {
        assert_eq!(Duration::from_secs_f32(f32::NAN), None);
        assert_eq!(Duration::from_secs_f32(-1.0), None);
        assert_eq!(Duration::from_secs_f32(0.01), Some(Duration::from_micros(10_000)));
    }

    #[test]
    fn test_secs_f32_of_instants_and_durations() {
        let close = |a: f32, b: f32| (a - b).abs() <= 1e-6 * b.abs();
        assert!(close(Instant::from_millis(2_500).secs_f32(), 2.5));
        assert!(close(Duration::from_millis(2_500).secs_f32(), 2.5));
        assert!(close(Instant::from_micros(250).secs_f32(), 250e-6));
        assert!(close(Duration::from_micros(250).secs_f32(), 250e-6));
        assert_eq!(Instant::ZERO.secs_f32(), 0.0);
    }

    #[test]
    fn test_durations_add_and_an_instant_advances_in_place() {
        let d = Duration::from_millis(1) + Duration::from_millis(2);
        assert_eq!(d, Duration::from_millis(3));
        assert_eq!(Duration::from_micros(u64::MAX) + d, Duration::from_micros(u64::MAX));
        let mut t = Instant::from_millis(10);
        t += Duration::from_millis(5);
        assert_eq!(t, Instant::from_millis(15));
    }

    #[test]
    fn test_time_display_seconds_and_micros() {
        assert_eq!(Instant::from_micros(1_000_500).to_string(), "1.000500s");
        assert_eq!(Duration::from_micros(2_000_007).to_string(), "2.000007s");
    }

    #[test]
    fn test_instant_arithmetic_saturates() {
        let t = Instant::from_millis(5);
        assert_eq!(Instant::ZERO - t, Duration::ZERO);
        assert_eq!(t - Instant::ZERO, Duration::from_millis(5));
        assert_eq!(
            Instant::from_micros(u64::MAX) + Duration::from_micros(1),
            Instant::from_micros(u64::MAX)
        );
    }
}
