//! Invariant checkers, one property a file (as TigerBeetle keeps its
//! checkers). They watch from outside the robots: what is durable (the
//! records in each robot's simulated flash), what is physically true (the
//! f64 plant) and what is on the air (read with the swarm key). They never
//! reach into a robot's state and never fix anything. The world routes
//! events to them; each returns a typed breach, which the DST maps to its
//! exit code ([`Breach::exit_code`]).
//!
//! - [`ownership`]: after every write, durable ownership is a permutation;
//! - [`proposition`]: every commit lowered the cost it was decided on (eq. 39);
//! - [`at_most_once`]: no link accepts a frame twice, or an unsealed one;
//! - [`nonce`]: no (key, nonce) seals two different messages, across wiped
//!   and restored flash;
//! - [`in_doubt`]: how long robots stay prepared without an outcome.

pub mod at_most_once;
pub mod in_doubt;
pub mod nonce;
pub mod ownership;
pub mod proposition;

pub use ownership::{Violation, check_permutation, resolve};
pub use proposition::pair_cost;
use std::fmt;

/// A breach one of the checkers saw.
#[derive(Debug, Clone, PartialEq)]
pub enum Breach {
    /// Durable ownership was not a permutation.
    Ownership(ownership::Breach),
    /// A committed swap raised the squared-error sum it decided on.
    Proposition(proposition::Breach),
    /// A link accepted a frame twice, or one no member sealed.
    AtMostOnce(at_most_once::Breach),
    /// A robot sealed two different frames under one nonce.
    Nonce(nonce::Breach),
}

impl Breach {
    /// The DST's exit code for this kind of breach (`dst::Failure::exit_code`).
    pub fn exit_code(&self) -> u8 {
        match self {
            Breach::Ownership(_) => 10,
            Breach::Proposition(_) => 11,
            Breach::AtMostOnce(_) => 16,
            Breach::Nonce(_) => 18,
        }
    }
}

impl fmt::Display for Breach {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Breach::Ownership(b) => write!(
                f,
                "t = {}: after robot {} wrote {:?}: {:?}",
                b.t, b.robot, b.record, b.violations
            ),
            Breach::Proposition(b) => write!(
                f,
                "t = {:.2} s: swap robot {} <-> {} raised the squared-error sum it decided on from {:.4} to {:.4}",
                b.t_s, b.decider, b.peer, b.before_m2, b.after_m2
            ),
            Breach::AtMostOnce(b) => write!(
                f,
                "t = {}: robot {} accepted a frame it had accepted before (or no authenticated frame), from {}{}",
                b.t,
                b.robot.0,
                b.from.0,
                b.attack.map_or(String::new(), |a| format!(" (attacker, {a:?})"))
            ),
            Breach::Nonce(b) => write!(
                f,
                "t = {}: robot {} sealed a second, different frame under nonce (salt {:#010x}, counter {})",
                b.t, b.robot.0, b.salt, b.counter
            ),
        }
    }
}

/// Every checker of a run, and the breaches they saw (the first of each kind).
#[derive(Debug, Clone, Default)]
pub struct Checkers {
    /// Durable ownership.
    pub ownership: ownership::Ownership,
    /// Propositions 2 and 3.
    pub proposition: proposition::Proposition,
    /// At most once.
    pub at_most_once: at_most_once::AtMostOnce,
    /// In doubt.
    pub in_doubt: in_doubt::InDoubt,
    /// Nonces.
    pub nonce: nonce::Nonces,
    /// The first breach of each kind, in the order seen.
    pub breaches: Vec<Breach>,
}

impl Checkers {
    /// Checkers for `robots` robots.
    pub fn new(robots: usize) -> Self {
        Checkers {
            in_doubt: in_doubt::InDoubt::new(robots),
            ..Checkers::default()
        }
    }

    /// Keeps `b` if it is the first of its kind.
    pub fn note(&mut self, b: Breach) {
        let kind = std::mem::discriminant(&b);
        if !self.breaches.iter().any(|x| std::mem::discriminant(x) == kind) {
            self.breaches.push(b);
        }
    }
}
