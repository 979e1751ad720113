//! Types shared by every crate of the swarm (identifiers, time) and the
//! goal-exchange protocol of W. Kowalczyk 2019, Sections 5, 7, 8 and 9:
//!
//! * [`criterion`]: the switching function σ, eq. (32) and eq. (40);
//! * [`wire`]: postcard frames with a version byte and a CRC-32;
//! * [`record`]: the durable record in flash and the goal-ownership rule;
//! * [`swap`]: the sans-IO two-phase-commit state machine, [`swap::Swap`];
//! * [`rtt`]: its timers from measured round trips (RFC 6298);
//! * [`invariant`]: what [`swap::Swap`], [`auth::Sealer`] and
//!   [`auth::Opener`] report when a check of their internal invariants fails;
//! * [`auth`]: authenticated frames around the wire frames (Section 9's
//!   integrity against a hostile radio): ChaCha20-Poly1305, counters that
//!   never repeat, replays rejected across reboots.
//!
//! `no_std` (std only for unit tests), no heap, no `unsafe`, f32 throughout.
//! Time is passed in by the caller (sans-IO): nothing here reads a clock, a
//! radio, a random source or flash.
#![cfg_attr(not(test), no_std)]
#![deny(unsafe_code)]
// Firmware must not panic on any input: these are errors outside unit tests.
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::unreachable,
        clippy::todo,
        clippy::indexing_slicing
    )
)]
#![warn(missing_docs)]

pub mod auth;
mod codec;
pub mod criterion;
pub mod ids;
pub mod invariant;
pub mod record;
pub mod rtt;
pub mod swap;
pub mod time;
pub mod wire;

pub use ids::{GoalId, RobotId};
pub use invariant::InvariantError;
pub use time::{Duration, Instant};
