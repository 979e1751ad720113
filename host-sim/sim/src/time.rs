//! Seconds as f64 on the host. The firmware's clock ([`protocol::Instant`],
//! [`protocol::Duration`]) counts integer microseconds and has no floating
//! point of its own; the host's plant and reports work in f64 seconds.

use protocol::{Duration, Instant};

/// A firmware time value in f64 seconds.
pub trait Seconds {
    /// The value in seconds.
    fn as_secs_f64(&self) -> f64;
}

impl Seconds for Instant {
    fn as_secs_f64(&self) -> f64 {
        self.as_micros() as f64 * 1e-6
    }
}

impl Seconds for Duration {
    fn as_secs_f64(&self) -> f64 {
        self.as_micros() as f64 * 1e-6
    }
}
