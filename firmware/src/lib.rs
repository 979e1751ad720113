//! The code that runs on each robot's microcontroller.
//!
//! `no_std`, no heap, `f32` throughout (the Cortex-M4F has a single-precision
//! FPU). Time is passed in by the caller; nothing here reads a clock.
//!
//! The per-robot controller implements W. Kowalczyk, "Formation Control and
//! Distributed Goal Assignment for Multi-Agent Non-Holonomic Systems" (2019):
//!
//! ```text
//! errors (5)(6) → APF (3)(4) → corrections (15) → control (16)
//!   → freeze (Assumption 2) → minimum speed (Assumption 3) → wheels (41)–(43)
//! ```
//!
//! Modules, one per concept:
//! - [`apf`]: the artificial potential, eqs. (3), (4), and its gradient (8), (12)–(15);
//! - [`tracking`]: the errors (5), (6) and the control law (16) with Assumption 3;
//! - [`vfo`]: a second law, vector-field orientation on the corrected error
//!   (`control.law = "vfo"`), for still formations and speed;
//! - [`freeze`]: the reference freeze of Assumption 2;
//! - [`wheels`]: differential-drive conversion and the scaling of eqs. (41)–(43);
//! - [`neighbours`]: the fixed-capacity set of sensed neighbours;
//! - [`controller`]: one control step that ties them together;
//! - [`agent`]: the robot: controller, goal exchange and schedule, and the
//!   authenticated radio link (under its [`agent::SwarmKey`]) it sends and
//!   receives through;
//! - [`params`]: gains, radii and platform constants, validated once;
//! - `replay` (feature `serde`, on by default): one robot's recorded inputs
//!   replayed through the agent, with its outputs encoded and digested (the
//!   host and the MCU image share it);
//! - [`digest`]: the one digest (FNV-1a) of output streams.
//!
//! # Example
//!
//! ```
//! use firmware::{Controller, ControlParams, Platform, Reference, Sensors, Pose, Point};
//! use protocol::Instant;
//!
//! let mut ctl = Controller::new(ControlParams::paper(), Platform::paper(true)).unwrap();
//! let mut sensors = Sensors::new(Pose { x_m: 0.0, y_m: -1.0, theta_rad: 0.0 });
//! sensors.neighbours.insert(sensors.pose.position(), Point { x_m: 5.0, y_m: 5.0 });
//! let reference = Reference::fixed_goal(0.0, 0.0);
//! let out = ctl.step(Instant::ZERO, &sensors, &reference);
//! assert!(out.fault.is_none());
//! // The goal is straight to the robot's left, so it turns left (eq. 16).
//! assert!(out.command.omega_radps > 0.0);
//! assert!(out.wheels.right_radps.abs() <= 48.6 && out.wheels.left_radps.abs() <= 48.6);
//! ```
#![cfg_attr(not(test), no_std)]
#![deny(unsafe_code)]
// Firmware must not panic on any input: these are errors outside unit tests
// (the same list as the protocol crate's).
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

/// Gives each item inside the derives of the types the host carries
/// (parameters, records, tapes): with the `serde` feature, serde's
/// `Serialize` and `Deserialize` and postcard's `MaxSize`, the layout being
/// the fields in order. Each item keeps its own `#[derive]` for the rest.
macro_rules! carried {
    ($($item:item)*) => {
        $(
            #[cfg_attr(
                feature = "serde",
                derive(serde::Serialize, serde::Deserialize, postcard::experimental::max_size::MaxSize)
            )]
            $item
        )*
    };
}

pub mod agent;
pub mod apf;
pub mod controller;
pub mod digest;
pub mod freeze;
pub mod math;
pub mod neighbours;
pub mod params;
#[cfg(feature = "serde")]
pub mod replay;
pub mod tracking;
pub mod types;
pub mod vfo;
pub mod wheels;

pub use controller::{Controller, Fault, Output};
pub use neighbours::{MAX_NEIGHBOURS, NeighbourSet, Neighbours};
pub use params::{ControlParams, Law, ParamError, Platform};
pub use types::{LeaderState, Point, Pose, Reference, Sensors, Unicycle, Wheels};
