//! Which internal invariant of a state machine broke, as returned by
//! [`Swap::check_invariants`](crate::swap::Swap::check_invariants),
//! [`Sealer::check_invariants`](crate::auth::Sealer::check_invariants) and
//! [`Opener::check_invariants`](crate::auth::Opener::check_invariants).
//!
//! The checks are for tests, simulators and fuzzers (TigerBeetle style: the
//! state is asserted after every step, so a bug shows where it happens, not
//! where its damage is noticed). They return a value and never panic: the
//! firmware may call them too and decide what a broken state costs.

use core::fmt;

/// One broken invariant. Every variant names one rule that every reachable
/// state obeys; a state that breaks it is a bug of the state machine (or of
/// a host that fed it a record it never wrote).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InvariantError {
    // ----- Swap -----
    /// The persist tokens are out of order: a record was reported durable
    /// that was never handed out, or handed out that was never written.
    PersistOrder,
    /// The latest record is durable but `owned_goal` is not its goal.
    DurableGoal,
    /// Collecting votes while prepared or holding a commit: a robot is in
    /// one exchange of its own at a time, and only when in no other.
    CollectingWhileBusy,
    /// A transaction seq or preparation nonce in use is not below the
    /// sequence counter, or the counter is past the durable reservation
    /// `seq_reserved`, so a later one could repeat it.
    SeqNotAllocated,
    /// More Propose copies sent than `propose_attempts` allows.
    ProposeSends,
    /// Collecting with a position that is not finite (a Propose would carry it).
    ReportedPosition,
    /// The retransmit timer is armed but nothing is collected or committed,
    /// or something is and the timer is not armed.
    RetransmitTimer,
    /// The query timer is armed but nothing is prepared, or something is
    /// and the timer is not armed.
    QueryTimer,
    /// An exchange being collected, prepared or committed whose
    /// robots are not the right ones (the decider is the proposer, the
    /// other robot is not this one).
    ForeignRecord,
    /// A queued Vote::Yes that is not for the prepared exchange and its
    /// nonce: it would vote yes for a preparation flash does not hold.
    UnpreparedVote,
    // ----- Sealer -----
    /// The sealer's next counter is beyond its durable reservation, or the
    /// durable reservation beyond the one asked for.
    SealerOrder,
    /// The reservation asked for is neither the durable one nor one epoch past it.
    SealerReservation,
    /// A reservation that does not end at an epoch boundary.
    SealerAlignment,
    /// More durable counters unused than the sealer ever reserves ahead
    /// (a reboot would abandon more than it must).
    SealerSurplus,
    /// The sealer's persist tokens are out of order.
    SealerPersistOrder,
    /// The sealer's salt is the one no robot has, or not its boot's current one.
    SealerSalt,
    // ----- Opener -----
    /// A window has a floor but no salt it was set under, or a salt but no floor.
    WindowSalt,
    /// A window that never sent a notice has a notice time, or has a notice
    /// due while the opener believes none is (it would never be sent).
    NoticeClock,
    /// Two windows for one peer, or a window for this robot itself.
    DuplicateWindow,
    /// The flag kept beside a window for the beacon peek does not say
    /// whether the window holds its peer's salt.
    SaltFlag,
}

impl fmt::Display for InvariantError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            InvariantError::PersistOrder => "swap: persist tokens out of order",
            InvariantError::DurableGoal => "swap: owned goal is not the durable goal",
            InvariantError::CollectingWhileBusy => "swap: collecting votes while prepared or committed",
            InvariantError::SeqNotAllocated => {
                "swap: a seq or nonce in use is not below the counter, or the counter is past seq_reserved"
            }
            InvariantError::ProposeSends => "swap: more Propose copies than allowed",
            InvariantError::ReportedPosition => "swap: collecting with a non-finite position",
            InvariantError::RetransmitTimer => "swap: retransmit timer inconsistent with the exchange",
            InvariantError::QueryTimer => "swap: query timer inconsistent with the record",
            InvariantError::ForeignRecord => "swap: an exchange in the record names the wrong robots",
            InvariantError::UnpreparedVote => "swap: a queued yes vote for a preparation not held",
            InvariantError::SealerOrder => "sealer: next counter beyond the durable reservation",
            InvariantError::SealerReservation => "sealer: reservation asked for is not one epoch ahead",
            InvariantError::SealerAlignment => "sealer: reservation not at an epoch boundary",
            InvariantError::SealerSurplus => "sealer: more durable counters unused than reserved ahead",
            InvariantError::SealerPersistOrder => "sealer: persist tokens out of order",
            InvariantError::SealerSalt => "sealer: salt is none, or not the boot's current one",
            InvariantError::WindowSalt => "opener: window floor and its salt disagree",
            InvariantError::NoticeClock => "opener: notice time without a notice, or a notice due but hidden",
            InvariantError::DuplicateWindow => "opener: two windows for one peer, or one for itself",
            InvariantError::SaltFlag => "opener: a window's salt flag disagrees with its salt",
        })
    }
}

impl core::error::Error for InvariantError {}

#[cfg(test)]
mod tests {
    use super::*;
    use std::string::ToString;

    #[test]
    fn test_invariant_errors_display_distinct_messages() {
        use InvariantError as E;
        let all = [
            E::PersistOrder,
            E::DurableGoal,
            E::CollectingWhileBusy,
            E::SeqNotAllocated,
            E::ProposeSends,
            E::ReportedPosition,
            E::RetransmitTimer,
            E::QueryTimer,
            E::ForeignRecord,
            E::UnpreparedVote,
            E::SealerOrder,
            E::SealerReservation,
            E::SealerAlignment,
            E::SealerSurplus,
            E::SealerPersistOrder,
            E::SealerSalt,
            E::WindowSalt,
            E::NoticeClock,
            E::DuplicateWindow,
            E::SaltFlag,
        ];
        let texts: std::collections::BTreeSet<std::string::String> = all.iter().map(|e| e.to_string()).collect();
        assert_eq!(texts.len(), all.len());
        assert!(texts.iter().all(|t| !t.is_empty()));
    }
}
