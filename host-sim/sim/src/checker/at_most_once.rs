//! The at-most-once checker: no robot's link ever accepts the same frame
//! (sender, its salt, counter) twice, across reboots, wipes and restores of
//! either end's flash, nor a frame that no member sealed. (A wiped sender
//! uses its counters again under a new salt: those are new frames.) Notices
//! carry nothing for the protocol and are outside the rule
//! (`protocol::auth`).

use crate::adversary::{Attack, frame_id};
use protocol::{Instant, RobotId};
use rustc_hash::FxHashSet;

/// A robot's link accepted a frame it had accepted before, or no authenticated frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Breach {
    /// When.
    pub t: Instant,
    /// The receiver.
    pub robot: RobotId,
    /// The link-layer sender.
    pub from: RobotId,
    /// What the attacker meant by it, if it sent it.
    pub attack: Option<Attack>,
}

/// Every frame a link accepted, over all boots.
#[derive(Debug, Clone, Default)]
pub struct AtMostOnce {
    /// (receiver, sender, sender's salt, counter) of every accepted frame.
    /// Only ever asked whether it holds a frame, never walked, so its order
    /// cannot reach a run's outputs; a hash set asks one cache line where a
    /// B-tree of millions asks a few. Its hasher (rustc's Fx) has no keys.
    accepted: FxHashSet<(u16, u16, u32, u32)>,
    /// Frames accepted twice or unsealed.
    pub breaches: u64,
}

impl AtMostOnce {
    /// Robot `to`'s link accepted `bytes` (not a notice), which a member
    /// sealed under salt `salt` (`None`: no member sealed them). `Ok(())`
    /// for a first acceptance.
    pub fn accepted(
        &mut self,
        t: Instant,
        from: RobotId,
        to: RobotId,
        bytes: &[u8],
        salt: Option<u32>,
        attack: Option<Attack>,
    ) -> Result<(), Breach> {
        let first = salt
            .and_then(|salt| frame_id(to, salt, bytes))
            .is_some_and(|id| self.accepted.insert(id));
        if first {
            return Ok(());
        }
        self.breaches += 1;
        Err(Breach {
            t,
            robot: to,
            from,
            attack,
        })
    }
}
