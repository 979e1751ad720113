//! The lockstep host harness: N instances of the real firmware controller, an
//! exact f64 unicycle plant (eq. 1), a virtual leader, and the checkers and
//! metrics that read the swarm from outside.
//!
//! One control tick, for every robot in id order (see the README):
//! sense (pose + neighbours in range) → `firmware` step → integrate the plant
//! over `dt` with the command held. Everything is driven by one seed; nothing
//! depends on the wall clock, hash order or threads.

pub mod adversary;
pub mod checker;
pub mod compare;
pub mod dst;
pub mod figures;
pub mod flash;
pub mod leader;
pub mod mcap_export;
pub mod metrics;
pub mod network;
pub mod plant;
pub mod report;
pub mod scenario;
pub mod sweep;
pub mod udp;
pub mod viewer;
pub mod world;

pub use scenario::{Scenario, ScenarioError};
pub use world::{RunResult, World};
