//! Types shared by every crate of the swarm: robot and goal identifiers and time.
//!
//! `no_std`, no heap. Time is passed in by the caller (sans-IO): nothing here
//! reads a clock.
#![no_std]
#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod ids;
pub mod time;

pub use ids::{GoalId, RobotId};
pub use time::{Duration, Instant};
