//! The lockstep engine: N instances of the real firmware controller, an exact
//! f64 unicycle plant (eq. 1), a virtual leader, a simulated radio and flash,
//! and the checkers and metrics that read the swarm from outside.
//!
//! One control tick, for every robot in id order (see the README):
//! sense (pose + neighbours in range) → `firmware` step → integrate the plant
//! over `dt` with the command held. Everything is driven by one seed; nothing
//! depends on the wall clock, hash order or threads.
//!
//! The agents run behind a [`fleet::Fleet`]: in this process
//! ([`fleet::InProcess`]) or elsewhere (the `swarm-udp` crate's robot
//! processes); the world never asks which.

pub mod adversary;
pub mod assign;
pub mod attempts;
pub mod auction;
pub mod boot;
pub mod channel;
pub mod checker;
pub mod compare;
pub mod deliveries;
pub mod dst;
pub mod flash;
pub mod fleet;
pub mod grid;
pub mod inbox;
pub mod leader;
pub mod limit;
pub mod metrics;
pub mod near;
pub mod network;
pub mod outputs;
pub mod plant;
pub mod planted;
pub mod prefetch;
pub mod report;
pub mod scale;
pub mod scenario;
pub mod sensing;
pub mod starts;
pub mod sweep;
pub mod time;
pub mod trace;
pub mod wear;
pub mod world;

pub use scenario::{Scenario, ScenarioError};
pub use world::{RunResult, World};
