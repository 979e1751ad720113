//! The two-party goal exchange as a sans-IO state machine: Section 7's
//! distributed exchange made atomic as Section 9 asks, by two-phase commit
//! with presumed abort and the proposer as coordinator.
//!
//! # The exchange
//!
//! ```text
//!  proposer k (decider)                          responder l (participant)
//!  reserve seq ─────▶ Propose{pos_k, m} ─────▶ σ (eq. 32/40) with its own pos_l, n
//!                                                 σ = 0: ◀── Vote::NoGain
//!                                                 σ = 1: persist prepared{take m}
//!  σ again at the decision instant  ◀──────────── Vote::Yes{pos_l, n}
//!  σ = 1: persist goal = n, committed   (the single commit point, eq. 33)
//!         Decision{commit} ───────────────────▶  persist goal = m, prepared = None
//!  forget committed, persist ◀────────────────── Ack
//! ```
//!
//! A participant in doubt asks again with `Query`; the decider answers from
//! its record and, for an exchange it does not know, with abort (presumed
//! abort: the decider only forgets a commit after the Ack). Every reply is
//! matched on the full [`TxnId`] and the peer, so a stale frame of an older
//! exchange never touches a newer one.
//!
//! The participant keeps nothing of an exchange once it has applied the
//! outcome: it is free for the next exchange, with any proposer, as soon as
//! its goal is durable. A later copy of the commit Decision, which matches no
//! preparation any more, is acknowledged again and never applied
//! (`on_decision` argues why that is true).
//!
//! Every outcome is moreover bound to one *preparation*: the participant
//! takes a fresh nonce from its sequence counter whenever it prepares, its
//! Vote::Yes carries it, the decider commits that nonce, and Decisions,
//! Queries and Acks carry it. Only a Decision with the prepared nonce
//! resolves a preparation, and a Query is answered with commit only for the
//! committed nonce. So a delayed copy of an old Propose that prepares a
//! finished exchange again (once a reboot lost the volatile guard) can never
//! be resolved to commit, over a radio that duplicates and reorders.
//!
//! # Flash writes
//!
//! The record is written only where safety needs it: on preparing, on the
//! commit point, and on each resolution (the participant's outcome, the
//! decider's Ack). Sequence
//! numbers (transaction ids and nonces) come from a counter in RAM under a
//! durable reservation, [`DurableRecord::seq_reserved`], extended by
//! [`SwapConfig::seq_block`] only when used up; so a Propose, which most
//! often ends in Vote::NoGain, costs a write once per block, and a formation
//! that has converged (every σ = 0) writes almost never.
//!
//! # Departures from the paper
//!
//! Section 9 suggests TCP and an external coordinator process. Here the link
//! is a lossy datagram radio, so retransmission, duplicate suppression and the
//! coordinator are part of this state machine; the coordinator is the
//! proposer itself. 2PC blocks a prepared participant while its decider is
//! unreachable (Gray & Lamport: 2PC is Paxos Commit with zero faults); the
//! participant then keeps its old goal, which is always safe, and keeps
//! asking. A permanently dead decider would need a third party (a witness or
//! a fencing epoch), which this crate does not provide.

use crate::criterion::swap_helps;
use crate::ids::{GoalId, RobotId};
use crate::invariant::InvariantError;
use crate::record::{Committed, DurableRecord, Prepared};
use crate::rtt::{MAX_QUERY, RttEstimator};
use crate::time::{Duration, Instant};
use crate::wire::{self, DecodeError, Header, Message, TxnId, Vote};
use core::fmt;
use postcard::experimental::max_size::MaxSize;
use serde::{Deserialize, Serialize};

/// Tuning of the exchange. Every retry is bounded or periodic: nothing here
/// can make a robot send faster than one frame per interval per exchange.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize)]
pub struct SwapConfig {
    /// The exponent n of σ, eq. (40); 2 gives eq. (32), the one covered by
    /// Propositions 2 and 3.
    pub exponent_n: u8,
    /// Interval between copies of a Propose, and of a Decision awaiting its
    /// Ack, before any round trip was measured: the initial retransmission
    /// timeout of [`crate::rtt::RttEstimator`], which then follows the
    /// measured round trips (RFC 6298).
    pub retransmit: Duration,
    /// Propose copies sent before giving up (at least one is always sent).
    pub propose_attempts: u8,
    /// Interval between Queries of a participant in doubt, before any round
    /// trip was measured; then it follows the retransmission timeout in the
    /// ratio `query_interval / retransmit`, up to [`crate::rtt::MAX_QUERY`].
    pub query_interval: Duration,
    /// Sequence numbers reserved per flash write (at least 1 is used): a
    /// Propose writes the record only when the reservation is used up, and
    /// a reboot skips what is left of it. Larger blocks mean fewer writes
    /// but burn the u32 space faster across reboots: 2^16 gives one write
    /// per 65 536 proposals and 65 536 boots, as the sealer's epochs do.
    pub seq_block: u32,
}

impl SwapConfig {
    /// n = 2 (eq. 32), 50 ms retransmission, 4 attempts, 200 ms queries,
    /// 2^16 sequence numbers per reservation.
    pub const DEFAULT: SwapConfig = SwapConfig {
        exponent_n: 2,
        retransmit: Duration::from_millis(50),
        propose_attempts: 4,
        query_interval: Duration::from_millis(200),
        seq_block: 1 << 16,
    };
}

impl Default for SwapConfig {
    fn default() -> Self {
        SwapConfig::DEFAULT
    }
}

/// Goal geometry: where each goal is now, eq. (29) (x̄_id = x_l + d_ix), which
/// the robot computes from the shared leader reference and the displacement
/// table.
pub trait GoalPositions {
    /// Position of `goal` in metres, or `None` for a goal the robot does not know.
    fn goal_position_m(&self, goal: GoalId) -> Option<[f32; 2]>;
}

/// A table of goal positions indexed by [`GoalId::index`].
impl<const N: usize> GoalPositions for [[f32; 2]; N] {
    fn goal_position_m(&self, goal: GoalId) -> Option<[f32; 2]> {
        self.get(goal.index()).copied()
    }
}

/// What σ needs from the robot at the instant of a call: its own position and
/// the goal geometry.
#[derive(Clone, Copy)]
pub struct View<'a> {
    /// This robot's position, metres, world frame.
    pub position_m: [f32; 2],
    /// Positions of the goals.
    pub goals: &'a dyn GoalPositions,
}

/// Which side of an exchange this robot was on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize)]
pub enum Role {
    /// Proposed and decided it.
    Decider,
    /// Voted on it and applied the decider's outcome.
    Participant,
}

/// Why an exchange ended without a swap.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize)]
pub enum AbortReason {
    /// The responder's σ was 0 (Section 7: "if it is negative the robots disconnect").
    NoGain,
    /// The responder was in another exchange (Section 9: "should be rejected").
    PeerBusy,
    /// No vote after `propose_attempts` Proposes.
    NoAnswer,
    /// Crossed proposals: the peer has the lower id, so its proposal won.
    Crossed,
    /// σ evaluated again by the decider at the decision instant was 0.
    NoLongerHelps,
    /// A goal of the exchange has no known position, so σ cannot be evaluated.
    UnknownGoal,
    /// Participant: the decider decided abort, or proved it never will commit.
    DeciderAborted,
}

impl AbortReason {
    /// Every reason, in declaration (and so wire) order.
    pub const ALL: [AbortReason; 7] = [
        AbortReason::NoGain,
        AbortReason::PeerBusy,
        AbortReason::NoAnswer,
        AbortReason::Crossed,
        AbortReason::NoLongerHelps,
        AbortReason::UnknownGoal,
        AbortReason::DeciderAborted,
    ];
}

/// Something the application should know. Released by [`Swap::poll_event`]
/// only once the record it follows from is durable.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize)]
pub enum Event {
    /// The goals were exchanged (eq. 33): this robot now durably owns `new_goal`.
    Committed {
        /// The exchange.
        txn: TxnId,
        /// The other robot.
        peer: RobotId,
        /// Goal owned before.
        old_goal: GoalId,
        /// Goal owned now.
        new_goal: GoalId,
        /// Side of the exchange.
        role: Role,
    },
    /// The exchange ended without a swap; the owned goal is unchanged.
    Aborted {
        /// The exchange.
        txn: TxnId,
        /// The other robot.
        peer: RobotId,
        /// Why.
        reason: AbortReason,
    },
}

/// Diagnostics. Every counter saturates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Frames rejected: shorter than version and checksum, or longer than
    /// [`wire::MAX_FRAME`].
    pub bad_length: u32,
    /// Frames rejected: unknown protocol version.
    pub wrong_version: u32,
    /// Frames rejected: checksum mismatch.
    pub bad_checksum: u32,
    /// Frames rejected: body not decodable, or bytes left over.
    pub malformed: u32,
    /// Frames rejected: addressed to another robot.
    pub not_for_me: u32,
    /// Frames rejected: header sender differs from the link-layer sender.
    pub sender_mismatch: u32,
    /// Frames rejected: the transaction cannot belong to sender and receiver.
    pub foreign_txn: u32,
    /// Copies of frames already acted on (answered again or ignored).
    pub duplicates: u32,
    /// Frames of an exchange no longer tracked (answered by presumed abort or ignored).
    pub stale: u32,
    /// Replies or events dropped because their queue was full (the peer retries).
    pub dropped: u32,
    /// `handle_persisted` tokens that were not the latest record's.
    pub stale_persist_tokens: u32,
}

/// Why [`Swap::handle`] rejected a frame. A rejected frame changes nothing
/// but a counter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameError {
    /// The bytes are not a frame.
    Decode(DecodeError),
    /// The header names another receiver.
    NotForMe,
    /// The header's sender is not the link-layer sender (or is this robot).
    SenderMismatch,
    /// A Propose or Decision whose transaction is not the sender's, or a
    /// Vote, Query or Ack whose transaction is not this robot's.
    ForeignTxn,
}

/// Why [`Swap::propose`] refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProposeError {
    /// In an exchange already (collecting votes, or prepared).
    Busy,
    /// A committed exchange still waits for its Ack; a decider never proposes
    /// while it holds a commit record.
    AwaitingAck,
    /// The peer is this robot.
    SelfPeer,
    /// The sequence numbers are used up; transaction ids must never repeat.
    SeqExhausted,
    /// The robot's own position is not finite.
    BadPosition,
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FrameError::Decode(e) => write!(f, "undecodable frame: {e}"),
            FrameError::NotForMe => f.write_str("frame addressed to another robot"),
            FrameError::SenderMismatch => f.write_str("header sender is not the link sender"),
            FrameError::ForeignTxn => f.write_str("transaction belongs to neither end"),
        }
    }
}

impl fmt::Display for ProposeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ProposeError::Busy => "already in an exchange",
            ProposeError::AwaitingAck => "a committed exchange awaits its ack",
            ProposeError::SelfPeer => "cannot exchange with oneself",
            ProposeError::SeqExhausted => "transaction sequence numbers exhausted",
            ProposeError::BadPosition => "own position is not finite",
        })
    }
}

impl core::error::Error for FrameError {}
impl core::error::Error for ProposeError {}

/// Replies waiting for the record to be durable. Three cover the worst case of
/// one exchange as decider, one as participant and one refusal; beyond that a
/// reply is dropped and counted, and the asker's retransmission recovers.
const REPLY_CAPACITY: usize = 3;

/// Events waiting for the application. One call produces at most two (a
/// crossed proposal dropped, or an old exchange aborted, before a new one
/// starts); a host that drains after every call, as documented, never loses
/// one. An overflow is counted in `Counters::dropped`; the durable record and
/// `Swap::owned_goal` remain the truth.
const EVENT_CAPACITY: usize = 2;

/// The coordinator's volatile phase. Lost on reboot, which is safe: nothing
/// durable depends on it (presumed abort).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Proposal {
    /// Not proposing.
    Idle,
    /// Propose sent (or waiting to be), collecting the vote. `record.goal`
    /// cannot change in this phase: the robot is neither prepared nor holding
    /// a commit, and those are the only ways the goal changes.
    /// The position sent in the Propose (Section 7: "sends its position") is
    /// `Swap::reported_position_m`.
    /// The exchange is `TxnId { proposer: me, seq }` (see `Swap::collecting`),
    /// kept as its `seq` alone so `Swap` fits its budget.
    Collecting {
        seq: u32,
        peer: RobotId,
        /// Copies sent so far.
        sends: u8,
        /// When the first copy left, µs, wrapping (an RTT sample when the
        /// vote answers that only copy: Karn's rule). 32 bits keep `Swap`
        /// in its budget; a round trip is far shorter than their 71 minutes.
        first_sent_us: u32,
    },
}

/// Kinds of timer. A timer's deadline is when its periodic message is next
/// due; `poll_transmit` sends it and re-arms the timer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Timer {
    /// The coordinator's: Propose copies while collecting, Decision copies
    /// while holding a commit. Never both: a decider with a commit never
    /// proposes.
    Retransmit,
    /// The participant's: Query while prepared.
    Query,
}

/// An optional deadline in 8 bytes rather than the 16 of `Option<Instant>`
/// (the whole state machine has 256): `u64::MAX` µs, an instant half a
/// million years after boot, stands for "not armed".
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Deadline(u64);

impl Deadline {
    const NEVER: Deadline = Deadline(u64::MAX);

    fn new(at: Option<Instant>) -> Self {
        // An armed deadline saturates one µs short of NEVER.
        at.map_or(Deadline::NEVER, |at| Deadline(at.as_micros().min(u64::MAX - 1)))
    }

    fn get(self) -> Option<Instant> {
        (self != Deadline::NEVER).then_some(Instant::from_micros(self.0))
    }
}

/// Timers as data: one optional deadline per [`Timer`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Timers {
    retransmit: Deadline,
    query: Deadline,
}

impl Timers {
    const NONE: Timers = Timers {
        retransmit: Deadline::NEVER,
        query: Deadline::NEVER,
    };

    fn set(&mut self, timer: Timer, at: Option<Instant>) {
        let slot = match timer {
            Timer::Retransmit => &mut self.retransmit,
            Timer::Query => &mut self.query,
        };
        *slot = Deadline::new(at);
    }

    fn get(&self, timer: Timer) -> Option<Instant> {
        match timer {
            Timer::Retransmit => self.retransmit.get(),
            Timer::Query => self.query.get(),
        }
    }

    fn is_due(&self, timer: Timer, now: Instant) -> bool {
        self.get(timer).is_some_and(|at| at <= now)
    }

    fn earliest(&self) -> Option<Instant> {
        [self.retransmit.get(), self.query.get()].into_iter().flatten().min()
    }
}

/// A one-shot answer to a frame, built into a [`Message`] when it leaves.
/// The receiver is always `peer`, and the exchange's proposer is `peer` for
/// a participant's reply (votes, Ack) and this robot for a decider's
/// (Decisions), so the transaction is stored as its `seq` alone: 12 bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Reply {
    peer: RobotId,
    seq: u32,
    /// The preparation the reply is about (unused by NoGain and Busy).
    nonce: u32,
    kind: ReplyKind,
}

impl Reply {
    fn txn(&self, me: RobotId) -> TxnId {
        let proposer = if self.kind.is_decider_reply() { me } else { self.peer };
        TxnId {
            proposer,
            seq: self.seq,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ReplyKind {
    /// Vote::Yes with `Swap::reported_position_m` and the owned goal.
    VoteYes,
    VoteNoGain,
    VoteBusy,
    Commit,
    Abort,
    Ack,
}

impl ReplyKind {
    /// Sent by the exchange's decider (so the proposer is this robot).
    fn is_decider_reply(self) -> bool {
        matches!(self, ReplyKind::Commit | ReplyKind::Abort)
    }
}

/// A bounded FIFO kept compact at the front, so no index is ever needed.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Fifo<T: Copy, const N: usize>([Option<T>; N]);

impl<T: Copy + PartialEq, const N: usize> Fifo<T, N> {
    const EMPTY: Self = Fifo([None; N]);

    /// Appends `item` unless an equal one is queued; `false` if full.
    fn push(&mut self, item: T) -> bool {
        if self.0.iter().flatten().any(|queued| *queued == item) {
            return true;
        }
        match self.0.iter_mut().find(|slot| slot.is_none()) {
            Some(slot) => {
                *slot = Some(item);
                true
            }
            None => false,
        }
    }

    fn front(&self) -> Option<T> {
        self.0.first().copied().flatten()
    }

    fn pop(&mut self) -> Option<T> {
        // Shift every slot one place to the front; the old front falls out.
        // (`rotate_left` would do the same but carries a panicking assert.)
        let mut carry = None;
        for slot in self.0.iter_mut().rev() {
            carry = core::mem::replace(slot, carry);
        }
        carry
    }

    /// Drops every item for which `keep` is false, keeping the order.
    fn retain(&mut self, keep: impl Fn(&T) -> bool) {
        let mut kept = Self::EMPTY;
        for item in self.0.iter().flatten().filter(|item| keep(item)) {
            kept.push(*item);
        }
        *self = kept;
    }
}

/// Which source a transmitted message came from, to update it once sent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Source {
    Decision,
    Query,
    Propose,
    Reply,
}

/// One robot's side of the goal exchange (Sections 7 and 9), sans-IO: no
/// clock, radio, random source or flash inside. The same code runs on the MCU,
/// in unit tests and in the host simulator.
///
/// # Methods
///
/// * **Getters:** [`me`](Self::me), [`record`](Self::record),
///   [`owned_goal`](Self::owned_goal), [`is_idle`](Self::is_idle),
///   [`in_doubt`](Self::in_doubt), [`counters`](Self::counters).
/// * **`handle_*`, input:** [`handle`](Self::handle) for a received frame,
///   [`handle_timeout`](Self::handle_timeout) when [`poll_timeout`](Self::poll_timeout)
///   has passed, [`handle_persisted`](Self::handle_persisted) when a record
///   from [`poll_persist`](Self::poll_persist) is durable in flash.
/// * **Commands:** [`propose`](Self::propose) an exchange to a peer.
/// * **`poll_*`, output:** [`poll_persist`](Self::poll_persist),
///   [`poll_transmit`](Self::poll_transmit), [`poll_event`](Self::poll_event),
///   [`poll_timeout`](Self::poll_timeout).
///
/// # Call order
///
/// Boot with [`Swap::new`] from the record last read back from flash. Then,
/// after every `handle_*` call or command:
///
/// 1. drain `poll_persist`, write each record to flash, and report it with
///    `handle_persisted(token)`;
/// 2. drain `poll_transmit` and send each frame;
/// 3. drain `poll_event`;
/// 4. call `handle_timeout` when `poll_timeout` has passed.
///
/// Time must be monotonic across calls. While a record handed out by
/// `poll_persist` is not yet reported durable, `poll_transmit` and
/// `poll_event` return `None`: no frame or event that depends on an
/// unpersisted record can ever leave, whatever the host does ("persist, then
/// send" is structural).
#[derive(Clone, Debug)]
pub struct Swap {
    me: RobotId,
    config: SwapConfig,
    /// The latest record; durable once `persisted_version == version`.
    record: DurableRecord,
    /// Bumped on every change of `record`.
    version: u32,
    /// Latest version reported durable by `handle_persisted`.
    persisted_version: u32,
    /// Latest version handed out by `poll_persist`.
    handed_out_version: u32,
    /// `record.goal` as of the last durable record.
    durable_goal: GoalId,
    /// The next transaction seq or preparation nonce; at most
    /// `record.seq_reserved`, and every one used is below it.
    next_seq: u32,
    proposal: Proposal,
    timers: Timers,
    /// Round trips measured (per robot, see `crate::rtt`): the source of
    /// every retransmission and query interval.
    rtt: RttEstimator,
    /// Position this robot reports: in its Propose while collecting, in its
    /// Vote::Yes while prepared (the freshest, from the latest Propose of the
    /// prepared exchange). One slot serves both because a robot is never
    /// collecting and prepared at once.
    reported_position_m: [f32; 2],
    /// Last exchange resolved as participant since boot: older copies of its
    /// Propose are ignored rather than prepared again (which would be safe
    /// after an abort, and after a commit too thanks to the nonce binding,
    /// but wasteful). A robot never resolves its own exchange as participant,
    /// so a proposer equal to `me` stands for "none" (4 bytes less than an
    /// `Option`).
    last_resolved: TxnId,
    replies: Fifo<Reply, REPLY_CAPACITY>,
    events: Fifo<Event, EVENT_CAPACITY>,
    counters: Counters,
}

// The state machine fits its memory budget on every target, checked at compile time.
// 256 bytes until the round-trip estimator (12 bytes) and the first Propose's
// send time (4) came in; 272 until the sequence counter in RAM (4) and its
// block size in the config (4) came in: 280 on x86-64.
const _: () = assert!(core::mem::size_of::<Swap>() <= 280);

impl Swap {
    /// Boots from the durable `record` (a fresh robot: `DurableRecord::new(goal)`).
    /// A proposal in progress before the reboot is gone (presumed abort; its
    /// sequence number was persisted, so it is never reused). With `prepared`
    /// the robot resumes querying its decider at once, with `committed` it
    /// resumes sending the Decision at once.
    pub fn new(me: RobotId, config: SwapConfig, record: DurableRecord, now: Instant) -> Self {
        // Mutant for the model checker (tests/model.rs), never on by default:
        // the transaction counter is lost at every reboot, so ids repeat.
        #[cfg(feature = "mutant-volatile-seq")]
        let record = DurableRecord {
            seq_reserved: 0,
            ..record
        };
        let mut timers = Timers::NONE;
        if record.committed.is_some() {
            timers.set(Timer::Retransmit, Some(now));
        }
        if record.prepared.is_some() {
            timers.set(Timer::Query, Some(now));
        }
        Swap {
            me,
            config,
            record,
            version: 0,
            persisted_version: 0,
            handed_out_version: 0,
            durable_goal: record.goal,
            // What is left of the block reserved before the reboot is
            // skipped: some of it may have been used.
            next_seq: record.seq_reserved,
            proposal: Proposal::Idle,
            timers,
            rtt: RttEstimator::NEW,
            // Unknown until a Propose brings a view; a NaN position makes any
            // σ false, so it could never cause a swap.
            reported_position_m: [f32::NAN; 2],
            last_resolved: TxnId { proposer: me, seq: 0 },
            replies: Fifo::EMPTY,
            events: Fifo::EMPTY,
            counters: Counters::default(),
        }
    }

    // ----- getters -----

    /// This robot.
    pub fn me(&self) -> RobotId {
        self.me
    }

    /// The round-trip estimate every timer follows (`crate::rtt`).
    pub fn rtt(&self) -> &RttEstimator {
        &self.rtt
    }

    /// The latest record: what is durable, or what `poll_persist` hands out
    /// (or is about to) for the host to make durable.
    pub fn record(&self) -> &DurableRecord {
        &self.record
    }

    /// The goal of the last durable record. The controller tracks this one,
    /// also while in doubt (a prepared robot keeps its goal until it learns
    /// the outcome; Section 9: a failed exchange "is not critical").
    pub fn owned_goal(&self) -> GoalId {
        self.durable_goal
    }

    /// Not in any exchange and holding no commit: [`propose`](Self::propose) may succeed.
    pub fn is_idle(&self) -> bool {
        matches!(self.proposal, Proposal::Idle) && self.record.prepared.is_none() && self.record.committed.is_none()
    }

    /// The exchange this robot is prepared in and whose outcome it does not know.
    pub fn in_doubt(&self) -> Option<TxnId> {
        self.record.prepared.map(|p| p.txn)
    }

    /// Diagnostics.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// Checks the invariants every reachable state obeys, in both
    /// directions where there is one (a timer is armed *iff* a state needs
    /// it): for tests, simulators and fuzzers to call after every step, so
    /// a bug shows at the step that made it. Returns the first broken one;
    /// never panics.
    pub fn check_invariants(&self) -> Result<(), InvariantError> {
        let r = &self.record;
        // persisted <= handed out <= version, each counted back from the
        // version because it wraps.
        if self.version.wrapping_sub(self.handed_out_version) > self.version.wrapping_sub(self.persisted_version) {
            return Err(InvariantError::PersistOrder);
        }
        // What the controller tracks is the latest record once it is durable.
        if self.is_persisted() && self.durable_goal != r.goal {
            return Err(InvariantError::DurableGoal);
        }
        if self.next_seq > r.seq_reserved {
            return Err(InvariantError::SeqNotAllocated);
        }
        let collecting = self.collecting();
        if let Some((txn, peer, sends)) = collecting {
            // `propose` needs `is_idle`, and neither preparing nor
            // committing leaves the proposal collecting.
            if r.prepared.is_some() || r.committed.is_some() {
                return Err(InvariantError::CollectingWhileBusy);
            }
            if txn.seq >= self.next_seq {
                return Err(InvariantError::SeqNotAllocated);
            }
            if peer == self.me {
                return Err(InvariantError::ForeignRecord);
            }
            if sends > self.max_propose_sends() {
                return Err(InvariantError::ProposeSends);
            }
            if !self.reported_position_m.iter().all(|c| c.is_finite()) {
                return Err(InvariantError::ReportedPosition);
            }
        }
        if let Some(p) = r.prepared {
            // Prepared from a Propose, which only its proposer may send.
            if p.decider != p.txn.proposer || p.decider == self.me {
                return Err(InvariantError::ForeignRecord);
            }
            if p.nonce >= self.next_seq {
                return Err(InvariantError::SeqNotAllocated);
            }
        }
        if let Some(c) = r.committed {
            if c.txn.proposer != self.me || c.participant == self.me {
                return Err(InvariantError::ForeignRecord);
            }
            if c.txn.seq >= self.next_seq {
                return Err(InvariantError::SeqNotAllocated);
            }
        }
        // Timers as data: armed exactly while a periodic message may be due.
        let retransmits = collecting.is_some() || r.committed.is_some();
        if self.timers.get(Timer::Retransmit).is_some() != retransmits {
            return Err(InvariantError::RetransmitTimer);
        }
        let queries = r.prepared.is_some();
        if self.timers.get(Timer::Query).is_some() != queries {
            return Err(InvariantError::QueryTimer);
        }
        // A Vote::Yes leaves only for the preparation the record holds;
        // resolving it drops the queued copies (`resolve_prepared`).
        let me = self.me;
        let holds = |reply: &Reply| {
            r.prepared
                .is_some_and(|p| p.txn == reply.txn(me) && p.nonce == reply.nonce)
        };
        if self
            .replies
            .0
            .iter()
            .flatten()
            .any(|reply| reply.kind == ReplyKind::VoteYes && !holds(reply))
        {
            return Err(InvariantError::UnpreparedVote);
        }
        Ok(())
    }

    /// The exchange being collected, its peer and the Propose copies sent.
    fn collecting(&self) -> Option<(TxnId, RobotId, u8)> {
        match self.proposal {
            Proposal::Idle => None,
            Proposal::Collecting { seq, peer, sends, .. } => Some((TxnId { proposer: self.me, seq }, peer, sends)),
        }
    }

    // ----- handle_* -----

    /// Handles one received frame. `from` is the link-layer sender. `view`
    /// gives this robot's position and goal geometry for σ. A rejected frame
    /// changes nothing but a counter; an accepted frame that belongs to no
    /// tracked exchange is answered by presumed abort or ignored, and counted.
    pub fn handle(&mut self, now: Instant, from: RobotId, frame: &[u8], view: &View) -> Result<(), FrameError> {
        let (header, msg) = wire::decode(frame).map_err(|e| {
            self.count_decode_error(e);
            FrameError::Decode(e)
        })?;
        self.check_addressing(from, &header, &msg)?;
        match msg {
            Message::Propose { txn, position_m, goal } => self.on_propose(now, from, txn, position_m, goal, view),
            Message::Vote { txn, vote } => self.on_vote(now, from, txn, vote, view),
            Message::Decision { txn, commit, nonce } => self.on_decision(txn, commit, nonce),
            Message::Query { txn, nonce } => self.on_query(from, txn, nonce),
            Message::Ack { txn, nonce } => self.on_ack(from, txn, nonce),
        }
        Ok(())
    }

    /// Handles expired timers: gives up a proposal once `propose_attempts`
    /// copies went unanswered for `retransmit` each. Periodic messages whose
    /// timer expired are due and leave through `poll_transmit`.
    pub fn handle_timeout(&mut self, now: Instant) {
        if let Some((txn, peer, sends)) = self.collecting() {
            let exhausted = sends >= self.max_propose_sends();
            if exhausted && self.timers.is_due(Timer::Retransmit, now) {
                // The last copy's timer expired too (RFC 6298 §5.5): the next
                // exchange starts from the backed-off timeout.
                self.rtt.on_timeout();
                // Presumed abort: nothing durable to undo.
                self.end_proposal(txn, peer, AbortReason::NoAnswer);
            }
        }
    }

    /// The host reports that the record handed out with `token` by
    /// [`poll_persist`](Self::poll_persist) is durable. A token of an older
    /// record is counted and ignored: the newer one is still to be persisted.
    pub fn handle_persisted(&mut self, token: u32) {
        if token == self.version && token == self.handed_out_version {
            self.persisted_version = token;
            self.durable_goal = self.record.goal;
        } else {
            bump(&mut self.counters.stale_persist_tokens);
        }
    }

    // ----- commands -----

    /// Proposes a goal exchange to `peer` (Section 7: this robot is the i-th,
    /// sending its position and goal). Allocates the transaction id from the
    /// sequence counter, reserving a new block in the record when the last
    /// one is used up; the Propose leaves only once a reservation covering
    /// its id is durable, so an id is never reused, not even across a reboot.
    pub fn propose(&mut self, now: Instant, peer: RobotId, view: &View) -> Result<TxnId, ProposeError> {
        if peer == self.me {
            return Err(ProposeError::SelfPeer);
        }
        if self.record.committed.is_some() {
            return Err(ProposeError::AwaitingAck);
        }
        if !self.is_idle() {
            return Err(ProposeError::Busy);
        }
        if !view.position_m.iter().all(|c| c.is_finite()) {
            return Err(ProposeError::BadPosition);
        }
        let (seq, seq_reserved) = self.allocate_seq().ok_or(ProposeError::SeqExhausted)?;
        self.next_seq = seq.wrapping_add(1);
        // A no-op (no flash write) while the block lasts.
        self.write_record(DurableRecord {
            seq_reserved,
            ..self.record
        });
        let txn = TxnId { proposer: self.me, seq };
        self.proposal = Proposal::Collecting {
            seq,
            peer,
            sends: 0,
            first_sent_us: now.as_micros() as u32,
        };
        self.reported_position_m = view.position_m;
        // Due at once; it leaves as soon as the reservation is durable.
        self.timers.set(Timer::Retransmit, Some(now));
        Ok(txn)
    }

    // ----- poll_* -----

    /// The latest record, if it changed since the last call, with the token
    /// to pass to [`handle_persisted`](Self::handle_persisted) once it is in
    /// flash. Intermediate records are coalesced: persisting the latest is enough.
    pub fn poll_persist(&mut self) -> Option<(u32, DurableRecord)> {
        if self.handed_out_version == self.version {
            return None;
        }
        self.handed_out_version = self.version;
        Some((self.version, self.record))
    }

    /// The next frame to send, encoded into `buf` (use `[u8; wire::MAX_FRAME]`),
    /// as (receiver, length). `None` while the latest record is not durable.
    pub fn poll_transmit(&mut self, now: Instant, buf: &mut [u8]) -> Option<(RobotId, usize)> {
        // Persist, then send: nothing leaves while a record waits for flash.
        if !self.is_persisted() {
            return None;
        }
        let (to, msg, source) = self.next_message(now)?;
        let header = Header { from: self.me, to };
        // A buffer too small keeps the message due; the host passed a bad buffer.
        let len = wire::encode(&header, &msg, buf).ok()?;
        self.mark_sent(now, source);
        Some((to, len))
    }

    /// The next event. `None` while the latest record is not durable, so an
    /// event never reports what flash does not hold yet.
    pub fn poll_event(&mut self) -> Option<Event> {
        if !self.is_persisted() {
            return None;
        }
        self.events.pop()
    }

    /// When to call [`handle_timeout`](Self::handle_timeout) and
    /// [`poll_transmit`](Self::poll_transmit) next. `None` while waiting for
    /// `handle_persisted` (nothing can happen before it) or when no timer runs.
    pub fn poll_timeout(&self) -> Option<Instant> {
        if !self.is_persisted() {
            return None;
        }
        self.timers.earliest()
    }

    // ----- responder (participant) -----

    fn on_propose(&mut self, now: Instant, from: RobotId, txn: TxnId, position_m: [f32; 2], goal: GoalId, view: &View) {
        if !self.participant_may_prepare(from, txn, view) {
            return;
        }
        if let Some((mine, peer, _)) = self.collecting() {
            // Crossed proposals: the lower id's proposal wins. The loser drops
            // its own, still undecided, proposal and answers as responder.
            if peer == from && from < self.me {
                self.end_proposal(mine, peer, AbortReason::Crossed);
            } else {
                self.reply(from, txn, 0, ReplyKind::VoteBusy);
                return;
            }
        }
        self.respond(now, from, txn, position_m, goal, view);
    }

    /// Settles what an earlier exchange implies for a new Propose; `false`
    /// when the Propose has been fully answered (or ignored) here.
    fn participant_may_prepare(&mut self, from: RobotId, txn: TxnId, view: &View) -> bool {
        if let Some(p) = self.record.prepared {
            if p.txn == txn {
                // Our Vote::Yes was lost or is slow: vote again, freshest position.
                bump(&mut self.counters.duplicates);
                self.reported_position_m = view.position_m;
                self.reply(from, txn, p.nonce, ReplyKind::VoteYes);
                return false;
            }
            if !is_newer_from_same_proposer(txn, p.txn) {
                self.refuse_or_ignore(from, txn, p.txn);
                return false;
            }
            // A newer Propose from our decider proves it holds no commit of
            // p.txn (it never proposes while holding one, and we never acked
            // p.txn): p.txn is aborted for good.
            self.resolve_prepared(p, false);
        }
        let r = self.last_resolved;
        if r.proposer != self.me && r.proposer == txn.proposer && txn.seq <= r.seq {
            bump(&mut self.counters.stale);
            return false;
        }
        true
    }

    /// Busy for another proposer; a copy of an older Propose of the exchange
    /// `current` belongs to is stale and ignored.
    fn refuse_or_ignore(&mut self, from: RobotId, txn: TxnId, current: TxnId) {
        if txn.proposer == current.proposer {
            bump(&mut self.counters.stale);
        } else {
            self.reply(from, txn, 0, ReplyKind::VoteBusy);
        }
    }

    /// An idle responder's verdict (Section 7: "the second robot computes
    /// switching function (32)").
    fn respond(&mut self, now: Instant, from: RobotId, txn: TxnId, position_m: [f32; 2], goal: GoalId, view: &View) {
        let own_goal = self.record.goal;
        // The responder is robot k holding m; the proposer is robot l holding n.
        let helps = goal != own_goal && self.sigma(view.position_m, own_goal, position_m, goal, view) == Some(true);
        if !helps {
            self.reply(from, txn, 0, ReplyKind::VoteNoGain);
            return;
        }
        // A fresh nonce for this preparation, from the same counter as
        // transaction ids: never reused, not even across reboots.
        let Some((nonce, seq_reserved)) = self.allocate_seq() else {
            self.reply(from, txn, 0, ReplyKind::VoteBusy);
            return;
        };
        self.next_seq = nonce.wrapping_add(1);
        // Prepare before voting yes: the Yes leaves only once this is durable.
        let prepared = Prepared {
            txn,
            decider: from,
            take: goal,
            nonce,
        };
        #[cfg(not(feature = "mutant-no-persist-prepared"))]
        self.write_record(DurableRecord {
            seq_reserved,
            prepared: Some(prepared),
            ..self.record
        });
        // Mutant for the model checker (tests/model.rs), never on by default:
        // prepared only in RAM, so the Yes leaves before flash holds it.
        #[cfg(feature = "mutant-no-persist-prepared")]
        {
            self.record.seq_reserved = seq_reserved;
            self.record.prepared = Some(prepared);
        }
        self.reported_position_m = view.position_m;
        self.reply(from, txn, nonce, ReplyKind::VoteYes);
        self.timers
            .set(Timer::Query, Some(now + interval(self.query_interval())));
    }

    fn on_decision(&mut self, txn: TxnId, commit: bool, nonce: u32) {
        // Matched on the full transaction id and the preparation's nonce: a
        // stale Decision of an older exchange with the same decider, or of an
        // earlier preparation of this very exchange, must never resolve the
        // current one.
        #[cfg(not(feature = "mutant-decision-ignores-txn"))]
        let same = |p: &Prepared| p.txn == txn && p.nonce == nonce;
        // Mutant for the model checker (tests/model.rs), never on by default:
        // any Decision from the decider resolves whatever is prepared.
        #[cfg(feature = "mutant-decision-ignores-txn")]
        let same = |p: &Prepared| p.decider == txn.proposer;
        if let Some(p) = self.record.prepared.filter(same) {
            self.resolve_prepared(p, commit);
            return;
        }
        if commit {
            // A commit of a preparation this robot does not hold: it applied
            // it already, and its Ack was lost or is slow. Acknowledge again,
            // never apply. That is the only way to get here: the decider
            // commits only the nonce of a Vote::Yes, which leaves only once
            // its preparation is durable, and that preparation ends only in
            // this commit (the decider never sends abort for a commit it
            // holds, nor proposes again while holding one, and a reboot keeps
            // the preparation). So the Ack is true, and the decider may
            // forget its commit.
            bump(&mut self.counters.duplicates);
            self.reply(txn.proposer, txn, nonce, ReplyKind::Ack);
        } else {
            bump(&mut self.counters.stale);
        }
    }

    /// Applies the decider's outcome for the prepared exchange `p`.
    fn resolve_prepared(&mut self, p: Prepared, commit: bool) {
        let old_goal = self.record.goal;
        let mut record = DurableRecord {
            prepared: None,
            ..self.record
        };
        let event = if commit {
            // Eq. (33)/(35): this robot now tracks the decider's former goal.
            record.goal = p.take;
            let role = Role::Participant;
            Event::Committed {
                txn: p.txn,
                peer: p.decider,
                old_goal,
                new_goal: p.take,
                role,
            }
        } else {
            Event::Aborted {
                txn: p.txn,
                peer: p.decider,
                reason: AbortReason::DeciderAborted,
            }
        };
        self.write_record(record);
        self.last_resolved = p.txn;
        let me = self.me;
        self.replies
            .retain(|r| !(r.kind == ReplyKind::VoteYes && r.txn(me) == p.txn));
        self.reply(p.decider, p.txn, p.nonce, ReplyKind::Ack);
        self.emit(event);
        // Nothing is left to ask: a lost Ack is answered by the decider's
        // next Decision copy.
        self.timers.set(Timer::Query, None);
    }

    // ----- proposer (decider) -----

    fn on_vote(&mut self, now: Instant, from: RobotId, txn: TxnId, vote: Vote, view: &View) {
        match self.collecting() {
            Some((mine, peer, sends)) if mine == txn && peer == from => {
                if let (1, Proposal::Collecting { first_sent_us, .. }) = (sends, self.proposal) {
                    // Karn's rule: only the vote to a Propose sent once is a sample.
                    let rtt_us = (now.as_micros() as u32).wrapping_sub(first_sent_us);
                    self.rtt.on_sample(Duration::from_micros(u64::from(rtt_us)));
                }
                match vote {
                    Vote::Yes {
                        position_m,
                        goal,
                        nonce,
                    } => self.decide(now, txn, peer, nonce, position_m, goal, view),
                    Vote::NoGain => self.end_proposal(txn, peer, AbortReason::NoGain),
                    Vote::Busy => self.end_proposal(txn, peer, AbortReason::PeerBusy),
                }
            }
            _ => self.on_untracked_vote(from, txn, vote),
        }
    }

    /// A vote for an exchange not being collected: a copy, or stale.
    fn on_untracked_vote(&mut self, from: RobotId, txn: TxnId, vote: Vote) {
        let Vote::Yes { nonce, .. } = vote else {
            bump(&mut self.counters.stale);
            return;
        };
        if self.holds_commit(txn, from, nonce) {
            bump(&mut self.counters.duplicates);
            self.reply(from, txn, nonce, ReplyKind::Commit);
        } else {
            // Presumed abort: a preparation we do not track was never
            // committed and never will be; release the prepared responder.
            bump(&mut self.counters.stale);
            self.reply(from, txn, nonce, ReplyKind::Abort);
        }
    }

    /// The decision at instant t_s (Section 5): σ again with this robot's
    /// current position, so the swap lowers V at the moment it happens
    /// (Propositions 2 and 3), not at the moment it was proposed.
    #[allow(clippy::too_many_arguments)]
    fn decide(
        &mut self,
        now: Instant,
        txn: TxnId,
        peer: RobotId,
        nonce: u32,
        peer_position_m: [f32; 2],
        peer_goal: GoalId,
        view: &View,
    ) {
        let own_goal = self.record.goal;
        let verdict = if peer_goal == own_goal {
            Some(false)
        } else {
            self.sigma(view.position_m, own_goal, peer_position_m, peer_goal, view)
        };
        match verdict {
            Some(true) => self.commit(now, txn, peer, nonce, peer_goal),
            Some(false) => self.abort_decided(txn, peer, nonce, AbortReason::NoLongerHelps),
            None => self.abort_decided(txn, peer, nonce, AbortReason::UnknownGoal),
        }
    }

    /// The single commit point: eq. (33) applied to this robot's record. The
    /// participant's goal switches through the ownership rule at the same
    /// instant this record becomes durable.
    fn commit(&mut self, now: Instant, txn: TxnId, peer: RobotId, nonce: u32, peer_goal: GoalId) {
        let old_goal = self.record.goal;
        let committed = Committed {
            txn,
            participant: peer,
            gave: old_goal,
            nonce,
        };
        self.write_record(DurableRecord {
            goal: peer_goal,
            committed: Some(committed),
            ..self.record
        });
        self.proposal = Proposal::Idle;
        // Due at once; it leaves when the commit is durable, then every `retransmit`.
        self.timers.set(Timer::Retransmit, Some(now));
        let role = Role::Decider;
        self.emit(Event::Committed {
            txn,
            peer,
            old_goal,
            new_goal: peer_goal,
            role,
        });
    }

    /// Abort after a Yes: tell the prepared participant now rather than on
    /// its next Query. Nothing durable to write (presumed abort).
    fn abort_decided(&mut self, txn: TxnId, peer: RobotId, nonce: u32, reason: AbortReason) {
        self.reply(peer, txn, nonce, ReplyKind::Abort);
        self.end_proposal(txn, peer, reason);
    }

    fn end_proposal(&mut self, txn: TxnId, peer: RobotId, reason: AbortReason) {
        self.proposal = Proposal::Idle;
        self.timers.set(Timer::Retransmit, None);
        self.emit(Event::Aborted { txn, peer, reason });
    }

    fn on_query(&mut self, from: RobotId, txn: TxnId, nonce: u32) {
        if self.holds_commit(txn, from, nonce) {
            self.reply(from, txn, nonce, ReplyKind::Commit);
        } else if self
            .record
            .committed
            .is_some_and(|c| c.txn == txn && c.participant != from)
        {
            // Our commit, asked by a robot that is not its participant.
            bump(&mut self.counters.stale);
        } else if self.collecting().is_some_and(|(mine, _, _)| mine == txn) {
            // Still collecting: the outcome is not decided; a vote will come or time out.
            bump(&mut self.counters.stale);
        } else {
            // Presumed abort: no commit record of this preparation means it
            // was never committed (a commit of the same exchange with another
            // nonce was of another preparation, which this one can never be).
            self.reply(from, txn, nonce, ReplyKind::Abort);
        }
    }

    fn on_ack(&mut self, from: RobotId, txn: TxnId, nonce: u32) {
        if self.holds_commit(txn, from, nonce) {
            // The participant applied the commit durably: forget it.
            self.write_record(DurableRecord {
                committed: None,
                ..self.record
            });
            self.timers.set(Timer::Retransmit, None);
        } else {
            bump(&mut self.counters.duplicates);
        }
    }

    fn holds_commit(&self, txn: TxnId, participant: RobotId, nonce: u32) -> bool {
        self.record
            .committed
            .is_some_and(|c| c.txn == txn && c.participant == participant && c.nonce == nonce)
    }

    // ----- output plumbing -----

    /// The first due message: Decisions first (they finish exchanges), then
    /// Queries, Proposes, and one-shot replies.
    fn next_message(&self, now: Instant) -> Option<(RobotId, Message, Source)> {
        self.due_decision(now)
            .or_else(|| self.due_query(now))
            .or_else(|| self.due_propose(now))
            .or_else(|| self.front_reply())
    }

    fn due_decision(&self, now: Instant) -> Option<(RobotId, Message, Source)> {
        let c = self.record.committed?;
        self.timers.is_due(Timer::Retransmit, now).then_some((
            c.participant,
            Message::Decision {
                txn: c.txn,
                commit: true,
                nonce: c.nonce,
            },
            Source::Decision,
        ))
    }

    fn due_query(&self, now: Instant) -> Option<(RobotId, Message, Source)> {
        if !self.timers.is_due(Timer::Query, now) {
            return None;
        }
        let Prepared { txn, nonce, .. } = self.record.prepared?;
        Some((txn.proposer, Message::Query { txn, nonce }, Source::Query))
    }

    fn due_propose(&self, now: Instant) -> Option<(RobotId, Message, Source)> {
        let (txn, peer, sends) = self.collecting()?;
        let due = sends < self.max_propose_sends() && self.timers.is_due(Timer::Retransmit, now);
        let position_m = self.reported_position_m;
        let goal = self.record.goal;
        due.then_some((peer, Message::Propose { txn, position_m, goal }, Source::Propose))
    }

    fn front_reply(&self) -> Option<(RobotId, Message, Source)> {
        let reply = self.replies.front()?;
        let (to, txn, nonce) = (reply.peer, reply.txn(self.me), reply.nonce);
        let msg = match reply.kind {
            ReplyKind::VoteYes => {
                let vote = Vote::Yes {
                    position_m: self.reported_position_m,
                    goal: self.record.goal,
                    nonce,
                };
                Message::Vote { txn, vote }
            }
            ReplyKind::VoteNoGain => Message::Vote {
                txn,
                vote: Vote::NoGain,
            },
            ReplyKind::VoteBusy => Message::Vote { txn, vote: Vote::Busy },
            ReplyKind::Commit => Message::Decision {
                txn,
                commit: true,
                nonce,
            },
            ReplyKind::Abort => Message::Decision {
                txn,
                commit: false,
                nonce,
            },
            ReplyKind::Ack => Message::Ack { txn, nonce },
        };
        Some((to, msg, Source::Reply))
    }

    fn mark_sent(&mut self, now: Instant, source: Source) {
        match source {
            Source::Decision => self.rearm(Timer::Retransmit, now, self.rto()),
            Source::Query => self.rearm(Timer::Query, now, self.query_interval()),
            Source::Propose => {
                if let Proposal::Collecting {
                    sends, first_sent_us, ..
                } = &mut self.proposal
                {
                    if *sends == 0 {
                        *first_sent_us = now.as_micros() as u32;
                    } else {
                        // The last copy's timer expired unanswered (RFC 6298 §5.5).
                        self.rtt.on_timeout();
                    }
                    *sends = sends.saturating_add(1);
                }
                self.rearm(Timer::Retransmit, now, self.rto());
            }
            Source::Reply => {
                self.replies.pop();
            }
        }
    }

    /// The in-doubt query interval: the configured one scaled as the
    /// retransmission timeout is (`crate::rtt`).
    fn query_interval(&self) -> Duration {
        self.rtt
            .scaled(self.config.retransmit, self.config.query_interval, MAX_QUERY)
    }

    /// The retransmission timeout (`crate::rtt`); the configured interval
    /// until a round trip is measured.
    fn rto(&self) -> Duration {
        self.rtt.rto(self.config.retransmit)
    }

    fn rearm(&mut self, timer: Timer, now: Instant, period: Duration) {
        self.timers.set(timer, Some(now + interval(period)));
    }

    fn reply(&mut self, to: RobotId, txn: TxnId, nonce: u32, kind: ReplyKind) {
        let reply = Reply {
            peer: to,
            seq: txn.seq,
            nonce,
            kind,
        };
        // Every caller replies to the exchange's other robot, so the compact
        // form always rebuilds `txn`; anything else is dropped, not misrouted.
        if reply.txn(self.me) != txn || !self.replies.push(reply) {
            bump(&mut self.counters.dropped);
        }
    }

    fn emit(&mut self, event: Event) {
        if !self.events.push(event) {
            bump(&mut self.counters.dropped);
        }
    }

    // ----- record and helpers -----

    /// The next sequence number, and the reservation the record must hold
    /// (durably, before the number leaves in a frame): the current one while
    /// the block lasts, one `seq_block` further when it is used up. `None`
    /// once the u32 space is exhausted.
    fn allocate_seq(&self) -> Option<(u32, u32)> {
        let seq = self.next_seq;
        let after = seq.checked_add(1)?;
        let reserved = if after <= self.record.seq_reserved {
            self.record.seq_reserved
        } else {
            seq.saturating_add(self.config.seq_block.max(1))
        };
        Some((seq, reserved))
    }

    fn write_record(&mut self, record: DurableRecord) {
        if record != self.record {
            self.record = record;
            self.version = self.version.wrapping_add(1);
        }
    }

    fn is_persisted(&self) -> bool {
        self.persisted_version == self.version
    }

    /// At least one Propose is always sent.
    fn max_propose_sends(&self) -> u8 {
        self.config.propose_attempts.max(1)
    }

    /// Eq. (40) (eq. 32 for n = 2) with robot k at `pos_k` holding `goal_m`
    /// and robot l at `pos_l` holding `goal_n`; `None` if a goal is unknown.
    fn sigma(&self, pos_k: [f32; 2], goal_m: GoalId, pos_l: [f32; 2], goal_n: GoalId, view: &View) -> Option<bool> {
        let m = view.goals.goal_position_m(goal_m)?;
        let n = view.goals.goal_position_m(goal_n)?;
        Some(swap_helps(self.config.exponent_n, pos_k, m, pos_l, n))
    }

    fn check_addressing(&mut self, from: RobotId, header: &Header, msg: &Message) -> Result<(), FrameError> {
        if header.to != self.me {
            bump(&mut self.counters.not_for_me);
            return Err(FrameError::NotForMe);
        }
        if header.from != from || from == self.me {
            bump(&mut self.counters.sender_mismatch);
            return Err(FrameError::SenderMismatch);
        }
        // Propose and Decision come from the exchange's proposer; Vote, Query
        // and Ack go to it.
        let owner = match msg {
            Message::Propose { .. } | Message::Decision { .. } => from,
            Message::Vote { .. } | Message::Query { .. } | Message::Ack { .. } => self.me,
        };
        if msg.txn().proposer != owner {
            bump(&mut self.counters.foreign_txn);
            return Err(FrameError::ForeignTxn);
        }
        Ok(())
    }

    fn count_decode_error(&mut self, error: DecodeError) {
        let counter = match error {
            DecodeError::TooShort | DecodeError::TooLong => &mut self.counters.bad_length,
            DecodeError::WrongVersion(_) => &mut self.counters.wrong_version,
            DecodeError::BadChecksum => &mut self.counters.bad_checksum,
            DecodeError::Malformed | DecodeError::TrailingBytes => &mut self.counters.malformed,
        };
        bump(counter);
    }
}

/// `txn` is a later exchange of the proposer of `earlier`. Sequence numbers of
/// one proposer only grow, so this orders its exchanges in time.
fn is_newer_from_same_proposer(txn: TxnId, earlier: TxnId) -> bool {
    txn.proposer == earlier.proposer && txn.seq > earlier.seq
}

/// A timer period of at least 1 µs, so a zero setting cannot make
/// `poll_transmit` return the same message forever at one instant.
fn interval(period: Duration) -> Duration {
    period.max(Duration::from_micros(1))
}

fn bump(counter: &mut u32) {
    *counter = counter.saturating_add(1);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::MAX_FRAME;
    use proptest::prelude::*;

    #[test]
    fn test_abort_reason_all_is_every_reason_in_wire_order() {
        for (k, r) in AbortReason::ALL.into_iter().enumerate() {
            // Exhaustive: a new reason fails to compile here until it is listed.
            let declared = match r {
                AbortReason::NoGain => 0,
                AbortReason::PeerBusy => 1,
                AbortReason::NoAnswer => 2,
                AbortReason::Crossed => 3,
                AbortReason::NoLongerHelps => 4,
                AbortReason::UnknownGoal => 5,
                AbortReason::DeciderAborted => 6,
            };
            assert_eq!(declared, k, "{r:?}");
            let mut buf = [0u8; 1];
            assert_eq!(postcard::to_slice(&r, &mut buf).unwrap(), [k as u8], "{r:?}");
        }
    }

    const A: RobotId = RobotId(1);
    const B: RobotId = RobotId(2);
    const C: RobotId = RobotId(3);
    const G0: GoalId = GoalId(0);
    const G1: GoalId = GoalId(1);
    const G2: GoalId = GoalId(2);

    /// Fig. 7 geometry: A at (0, 0) holds G1 at (2, 2), B at (0, 2) holds G0
    /// at (2, 0). The assignment crosses, so σ = 1 for both robots.
    const GOALS: [[f32; 2]; 3] = [[2.0, 0.0], [2.0, 2.0], [5.0, 5.0]];
    const POS_A: [f32; 2] = [0.0, 0.0];
    const POS_B: [f32; 2] = [0.0, 2.0];
    /// A position of A from which exchanging with B no longer helps.
    const POS_A_NEAR_G1: [f32; 2] = [2.0, 2.5];

    const CONFIG: SwapConfig = SwapConfig {
        exponent_n: 2,
        retransmit: Duration::from_millis(100),
        propose_attempts: 3,
        query_interval: Duration::from_millis(200),
        // One number per write, so every record below shows each number
        // taken; `test_seq_block_*` cover larger blocks.
        seq_block: 1,
    };

    const TXN_A: TxnId = TxnId { proposer: A, seq: 0 };
    /// B's preparation of TXN_A, with B's first nonce.
    const PREPARED_A: Prepared = Prepared {
        txn: TXN_A,
        decider: A,
        take: G1,
        nonce: 0,
    };

    fn t(ms: u64) -> Instant {
        Instant::from_millis(ms)
    }

    fn view(position_m: [f32; 2]) -> View<'static> {
        View {
            position_m,
            goals: &GOALS,
        }
    }

    /// The invariants hold; every helper below checks them after its step,
    /// so every test asserts them in every state it passes through.
    #[track_caller]
    fn checked(swap: &Swap) {
        assert_eq!(swap.check_invariants(), Ok(()), "{swap:?}");
    }

    /// Drains `poll_persist` and reports the record durable, as flash would.
    fn persist(swap: &mut Swap) -> Option<DurableRecord> {
        checked(swap);
        let (token, record) = swap.poll_persist()?;
        checked(swap);
        swap.handle_persisted(token);
        checked(swap);
        Some(record)
    }

    /// Every frame `swap` sends at `now`, decoded.
    fn sent(swap: &mut Swap, now: Instant) -> Vec<(RobotId, Message)> {
        let mut out = Vec::new();
        let mut buf = [0u8; MAX_FRAME];
        checked(swap);
        while let Some((to, len)) = swap.poll_transmit(now, &mut buf) {
            checked(swap);
            let (header, msg) = wire::decode(&buf[..len]).unwrap();
            assert_eq!(header, Header { from: swap.me(), to });
            out.push((to, msg));
            assert!(out.len() < 20, "poll_transmit must run dry");
        }
        out
    }

    fn events(swap: &mut Swap) -> Vec<Event> {
        let events = std::iter::from_fn(|| swap.poll_event()).collect();
        checked(swap);
        events
    }

    fn frame(from: RobotId, to: RobotId, msg: Message) -> Vec<u8> {
        let mut buf = [0u8; MAX_FRAME];
        let len = wire::encode(&Header { from, to }, &msg, &mut buf).unwrap();
        buf[..len].to_vec()
    }

    fn deliver(
        swap: &mut Swap,
        now: Instant,
        from: RobotId,
        msg: Message,
        position_m: [f32; 2],
    ) -> Result<(), FrameError> {
        let bytes = frame(from, swap.me(), msg);
        let result = swap.handle(now, from, &bytes, &view(position_m));
        checked(swap);
        result
    }

    fn propose_msg() -> Message {
        Message::Propose {
            txn: TXN_A,
            position_m: POS_A,
            goal: G1,
        }
    }

    fn yes_msg() -> Message {
        Message::Vote {
            txn: TXN_A,
            vote: Vote::Yes {
                position_m: POS_B,
                goal: G0,
                nonce: 0,
            },
        }
    }

    /// A Decision for B's first preparation (nonce 0, B's counter when it prepared).
    fn decision(txn: TxnId, commit: bool) -> Message {
        Message::Decision { txn, commit, nonce: 0 }
    }

    fn vote(txn: TxnId, vote: Vote) -> Message {
        Message::Vote { txn, vote }
    }

    fn swap_a() -> Swap {
        booted(A, DurableRecord::new(G1), t(0))
    }

    fn swap_b() -> Swap {
        booted(B, DurableRecord::new(G0), t(0))
    }

    fn booted(me: RobotId, durable: DurableRecord, now: Instant) -> Swap {
        let swap = Swap::new(me, CONFIG, durable, now);
        checked(&swap);
        swap
    }

    // ----- fixtures: one per state -----

    /// A proposed TXN_A to B; the Propose left at t = 0.
    fn swap_proposing() -> Swap {
        let mut a = swap_a();
        let txn = a.propose(t(0), B, &view(POS_A)).unwrap();
        assert_eq!(txn, TXN_A);
        assert_eq!(persist(&mut a).unwrap().seq_reserved, 1);
        assert_eq!(sent(&mut a, t(0)), [(B, propose_msg())]);
        assert!(!a.is_idle());
        a
    }

    /// B prepared TXN_A; its Vote::Yes left at t = 10.
    fn swap_prepared() -> Swap {
        let mut b = swap_b();
        deliver(&mut b, t(10), A, propose_msg(), POS_B).unwrap();
        assert!(sent(&mut b, t(10)).is_empty(), "no Yes before prepared is durable");
        let record = persist(&mut b).unwrap();
        assert_eq!(
            record.prepared,
            Some(Prepared {
                txn: TXN_A,
                decider: A,
                take: G1,
                nonce: 0
            })
        );
        assert_eq!(record.goal, G0);
        assert_eq!(sent(&mut b, t(10)), [(A, yes_msg())]);
        assert_eq!(b.in_doubt(), Some(TXN_A));
        assert_eq!(b.owned_goal(), G0);
        b
    }

    /// A committed TXN_A at t = 20; its Decision left, the Ack is awaited.
    fn swap_committed_awaiting_ack() -> Swap {
        let mut a = swap_proposing();
        deliver(&mut a, t(20), B, yes_msg(), POS_A).unwrap();
        assert!(
            sent(&mut a, t(20)).is_empty(),
            "no Decision before the commit is durable"
        );
        assert!(events(&mut a).is_empty(), "no event before the commit is durable");
        assert_eq!(a.owned_goal(), G1);
        let record = persist(&mut a).unwrap();
        assert_eq!(record.goal, G0);
        assert_eq!(
            record.committed,
            Some(Committed {
                txn: TXN_A,
                participant: B,
                gave: G1,
                nonce: 0
            })
        );
        assert_eq!(a.owned_goal(), G0);
        assert_eq!(sent(&mut a, t(20)), [(B, decision(TXN_A, true))]);
        let role = Role::Decider;
        let committed = Event::Committed {
            txn: TXN_A,
            peer: B,
            old_goal: G1,
            new_goal: G0,
            role,
        };
        assert_eq!(events(&mut a), [committed]);
        a
    }

    /// B applied the commit of TXN_A at t = 30; its Ack left.
    fn swap_applied() -> Swap {
        let mut b = swap_prepared();
        deliver(&mut b, t(30), A, decision(TXN_A, true), POS_B).unwrap();
        assert!(sent(&mut b, t(30)).is_empty(), "no Ack before the outcome is durable");
        let record = persist(&mut b).unwrap();
        assert_eq!((record.goal, record.prepared), (G1, None));
        assert_eq!(sent(&mut b, t(30)), [(A, Message::Ack { txn: TXN_A, nonce: 0 })]);
        let role = Role::Participant;
        let committed = Event::Committed {
            txn: TXN_A,
            peer: A,
            old_goal: G0,
            new_goal: G1,
            role,
        };
        assert_eq!(events(&mut b), [committed]);
        assert_eq!(b.in_doubt(), None);
        assert_eq!(b.poll_timeout(), None, "nothing left to ask");
        b
    }

    fn aborted(txn: TxnId, peer: RobotId, reason: AbortReason) -> Event {
        Event::Aborted { txn, peer, reason }
    }

    // ----- idle -----

    #[test]
    fn test_idle_fixtures_are_consistent() {
        swap_applied();
        swap_committed_awaiting_ack();
    }

    #[test]
    fn test_idle_propose_sends_only_after_persist() {
        let mut a = swap_a();
        assert!(a.is_idle());
        a.propose(t(0), B, &view(POS_A)).unwrap();
        assert!(sent(&mut a, t(0)).is_empty());
        assert_eq!(a.poll_timeout(), None, "waiting for flash, not for time");
        let (token, record) = a.poll_persist().unwrap();
        assert_eq!(a.poll_persist(), None, "handed out once");
        assert!(sent(&mut a, t(5)).is_empty(), "handed out is not durable");
        a.handle_persisted(token.wrapping_add(7));
        assert!(sent(&mut a, t(5)).is_empty(), "a wrong token is not durable");
        assert_eq!(a.counters().stale_persist_tokens, 1);
        a.handle_persisted(token);
        assert_eq!(record.seq_reserved, 1);
        assert_eq!(sent(&mut a, t(5)), [(B, propose_msg())]);
        assert_eq!(a.poll_timeout(), Some(t(105)));
    }

    #[test]
    fn test_idle_propose_refusals() {
        let mut a = swap_a();
        assert_eq!(a.propose(t(0), A, &view(POS_A)), Err(ProposeError::SelfPeer));
        assert_eq!(
            a.propose(t(0), B, &view([f32::NAN, 0.0])),
            Err(ProposeError::BadPosition)
        );
        let record = DurableRecord {
            seq_reserved: u32::MAX,
            ..DurableRecord::new(G1)
        };
        let mut full = booted(A, record, t(0));
        assert_eq!(full.propose(t(0), B, &view(POS_A)), Err(ProposeError::SeqExhausted));
        assert_eq!(a.poll_persist(), None);
        assert_eq!(full.poll_persist(), None);
    }

    #[test]
    fn test_idle_propose_without_gain_gets_no_gain() {
        let mut b = swap_b();
        let msg = Message::Propose {
            txn: TXN_A,
            position_m: POS_A_NEAR_G1,
            goal: G1,
        };
        deliver(&mut b, t(0), A, msg, POS_B).unwrap();
        assert_eq!(b.poll_persist(), None, "a no vote needs no record");
        assert_eq!(sent(&mut b, t(0)), [(A, vote(TXN_A, Vote::NoGain))]);
        assert!(b.is_idle());
    }

    #[test]
    fn test_idle_propose_of_same_or_unknown_goal_gets_no_gain() {
        let mut b = swap_b();
        let same = Message::Propose {
            txn: TXN_A,
            position_m: [9.0, 9.0],
            goal: G0,
        };
        deliver(&mut b, t(0), A, same, POS_B).unwrap();
        let txn = TxnId { proposer: A, seq: 1 };
        let unknown = Message::Propose {
            txn,
            position_m: POS_A,
            goal: GoalId(9),
        };
        deliver(&mut b, t(0), A, unknown, POS_B).unwrap();
        let nan = Message::Propose {
            txn: TxnId { proposer: C, seq: 0 },
            position_m: [f32::NAN; 2],
            goal: G1,
        };
        deliver(&mut b, t(0), C, nan, POS_B).unwrap();
        assert_eq!(b.poll_persist(), None);
        let no = Vote::NoGain;
        let expected = [
            (A, vote(TXN_A, no)),
            (A, vote(txn, no)),
            (C, vote(TxnId { proposer: C, seq: 0 }, no)),
        ];
        assert_eq!(sent(&mut b, t(0)), expected);
    }

    #[test]
    fn test_idle_query_for_unknown_txn_answers_abort() {
        let mut a = swap_a();
        deliver(&mut a, t(0), B, Message::Query { txn: TXN_A, nonce: 0 }, POS_A).unwrap();
        assert_eq!(sent(&mut a, t(0)), [(B, decision(TXN_A, false))]);
        assert_eq!(a.poll_persist(), None);
    }

    #[test]
    fn test_idle_commit_for_unknown_preparation_is_acked_never_applied() {
        let mut b = swap_b();
        deliver(&mut b, t(0), A, decision(TXN_A, true), POS_B).unwrap();
        assert_eq!(b.poll_persist(), None);
        assert_eq!(b.record().goal, G0);
        // A commit of a preparation B does not hold was applied already
        // (`on_decision`): acked again, never applied.
        assert_eq!(sent(&mut b, t(0)), [(A, Message::Ack { txn: TXN_A, nonce: 0 })]);
        assert_eq!(b.counters().duplicates, 1);
        assert!(events(&mut b).is_empty());
        // An abort of it is stale: nothing to do.
        deliver(&mut b, t(0), A, decision(TXN_A, false), POS_B).unwrap();
        assert_eq!(b.counters().stale, 1);
        assert!(sent(&mut b, t(0)).is_empty());
        assert!(events(&mut b).is_empty());
    }

    #[test]
    fn test_idle_stale_vote_yes_answers_abort() {
        let mut a = swap_a();
        deliver(&mut a, t(0), B, yes_msg(), POS_A).unwrap();
        assert_eq!(sent(&mut a, t(0)), [(B, decision(TXN_A, false))]);
        deliver(&mut a, t(0), B, vote(TXN_A, Vote::NoGain), POS_A).unwrap();
        assert!(sent(&mut a, t(0)).is_empty());
        assert_eq!(a.poll_persist(), None);
        assert_eq!(a.counters().stale, 2);
    }

    #[test]
    fn test_idle_rejects_bad_frames_without_change() {
        let mut b = swap_b();
        let before = *b.record();
        let v = view(POS_B);
        let good = frame(A, B, propose_msg());
        let mut flipped = good.clone();
        flipped[6] ^= 1;
        assert_eq!(
            b.handle(t(0), A, &flipped, &v),
            Err(FrameError::Decode(DecodeError::BadChecksum))
        );
        assert_eq!(
            b.handle(t(0), A, &good[..3], &v),
            Err(FrameError::Decode(DecodeError::TooShort))
        );
        let to_c = frame(A, C, propose_msg());
        assert_eq!(b.handle(t(0), A, &to_c, &v), Err(FrameError::NotForMe));
        assert_eq!(b.handle(t(0), C, &good, &v), Err(FrameError::SenderMismatch));
        let from_me = frame(B, B, propose_msg());
        assert_eq!(b.handle(t(0), B, &from_me, &v), Err(FrameError::SenderMismatch));
        // C relays a Propose of A's exchange: not C's transaction.
        let relayed = frame(C, B, propose_msg());
        assert_eq!(b.handle(t(0), C, &relayed, &v), Err(FrameError::ForeignTxn));
        // A Query about C's transaction sent to B: B does not decide it.
        let query = frame(
            A,
            B,
            Message::Query {
                txn: TxnId { proposer: C, seq: 0 },
                nonce: 0,
            },
        );
        assert_eq!(b.handle(t(0), A, &query, &v), Err(FrameError::ForeignTxn));
        assert_eq!(b.record(), &before);
        assert_eq!(b.poll_persist(), None);
        assert!(sent(&mut b, t(0)).is_empty());
        let c = b.counters();
        let counts = (
            c.bad_checksum,
            c.bad_length,
            c.not_for_me,
            c.sender_mismatch,
            c.foreign_txn,
        );
        assert_eq!(counts, (1, 1, 1, 2, 2));
    }

    // ----- proposing -----

    #[test]
    fn test_proposing_vote_lost_retransmits_then_aborts() {
        let mut a = swap_proposing();
        assert_eq!(a.poll_timeout(), Some(t(100)));
        a.handle_timeout(t(99));
        assert!(sent(&mut a, t(99)).is_empty());
        a.handle_timeout(t(100));
        assert_eq!(sent(&mut a, t(100)), [(B, propose_msg())]);
        // Each copy doubles the timeout (RFC 6298 §5.5): 100, then 200 ms.
        assert_eq!(a.poll_timeout(), Some(t(300)));
        a.handle_timeout(t(299));
        assert!(sent(&mut a, t(299)).is_empty());
        a.handle_timeout(t(300));
        assert_eq!(sent(&mut a, t(300)), [(B, propose_msg())]);
        assert_eq!(a.rtt().backoff(), 2);
        // Three copies sent: the next deadline, 400 ms on, gives up.
        assert_eq!(a.poll_timeout(), Some(t(700)));
        a.handle_timeout(t(700));
        assert!(sent(&mut a, t(700)).is_empty());
        // The backoff is kept for the next exchange (RFC 6298 §5.7).
        assert_eq!(a.rtt().backoff(), 3);
        assert_eq!(events(&mut a), [aborted(TXN_A, B, AbortReason::NoAnswer)]);
        assert!(a.is_idle());
        assert_eq!(a.poll_timeout(), None);
        assert_eq!(a.poll_persist(), None, "presumed abort: nothing durable to undo");
    }

    #[test]
    fn test_proposing_vote_to_a_retransmitted_propose_is_no_rtt_sample() {
        // Karn's rule: the vote may answer either copy.
        let mut a = swap_proposing();
        a.handle_timeout(t(100));
        assert_eq!(sent(&mut a, t(100)), [(B, propose_msg())]);
        deliver(&mut a, t(150), B, yes_msg(), POS_A).unwrap();
        assert_eq!((a.rtt().samples(), a.rtt().smoothed()), (0, None));
        // A vote to a Propose sent once is one, whatever the vote.
        let mut a = swap_proposing();
        let no_gain = vote(TXN_A, Vote::NoGain);
        deliver(&mut a, t(30), B, no_gain, POS_A).unwrap();
        assert_eq!(a.rtt().smoothed(), Some(Duration::from_millis(30)));
    }

    #[test]
    fn test_proposing_vote_no_gain_or_busy_aborts() {
        for (v, reason) in [(Vote::NoGain, AbortReason::NoGain), (Vote::Busy, AbortReason::PeerBusy)] {
            let mut a = swap_proposing();
            deliver(&mut a, t(20), B, vote(TXN_A, v), POS_A).unwrap();
            assert_eq!(events(&mut a), [aborted(TXN_A, B, reason)]);
            assert!(a.is_idle());
            assert!(sent(&mut a, t(500)).is_empty());
            // Duplicate of the vote: stale now.
            deliver(&mut a, t(30), B, vote(TXN_A, v), POS_A).unwrap();
            assert!(events(&mut a).is_empty());
        }
    }

    #[test]
    fn test_proposing_vote_yes_no_longer_helps_aborts() {
        let mut a = swap_proposing();
        // A moved towards G1 while the vote was in flight: σ is 0 at t_s.
        deliver(&mut a, t(20), B, yes_msg(), POS_A_NEAR_G1).unwrap();
        assert_eq!(a.poll_persist(), None);
        assert_eq!(sent(&mut a, t(20)), [(B, decision(TXN_A, false))]);
        assert_eq!(events(&mut a), [aborted(TXN_A, B, AbortReason::NoLongerHelps)]);
        assert_eq!(a.record().goal, G1);
    }

    #[test]
    fn test_proposing_vote_yes_with_unknown_or_same_goal_aborts() {
        let mut a = swap_proposing();
        let bogus = vote(
            TXN_A,
            Vote::Yes {
                position_m: POS_B,
                goal: GoalId(40),
                nonce: 0,
            },
        );
        deliver(&mut a, t(20), B, bogus, POS_A).unwrap();
        assert_eq!(events(&mut a), [aborted(TXN_A, B, AbortReason::UnknownGoal)]);
        let mut a = swap_proposing();
        let same = vote(
            TXN_A,
            Vote::Yes {
                position_m: POS_B,
                goal: G1,
                nonce: 0,
            },
        );
        deliver(&mut a, t(20), B, same, POS_A).unwrap();
        assert_eq!(events(&mut a), [aborted(TXN_A, B, AbortReason::NoLongerHelps)]);
        assert_eq!(a.poll_persist(), None);
    }

    #[test]
    fn test_proposing_is_busy_for_others() {
        let mut a = swap_proposing();
        let txn_c = TxnId { proposer: C, seq: 4 };
        let msg = Message::Propose {
            txn: txn_c,
            position_m: [1.0, 1.0],
            goal: G2,
        };
        deliver(&mut a, t(10), C, msg, POS_A).unwrap();
        assert_eq!(sent(&mut a, t(10)), [(C, vote(txn_c, Vote::Busy))]);
        assert_eq!(a.propose(t(10), C, &view(POS_A)), Err(ProposeError::Busy));
        assert_eq!(a.poll_persist(), None);
    }

    #[test]
    fn test_proposing_query_is_ignored_while_collecting() {
        let mut a = swap_proposing();
        deliver(&mut a, t(10), B, Message::Query { txn: TXN_A, nonce: 0 }, POS_A).unwrap();
        assert!(sent(&mut a, t(10)).is_empty());
    }

    #[test]
    fn test_proposing_yes_from_wrong_peer_does_not_decide() {
        let mut a = swap_proposing();
        let yes_c = vote(
            TXN_A,
            Vote::Yes {
                position_m: [1.0, 1.0],
                goal: G2,
                nonce: 0,
            },
        );
        deliver(&mut a, t(10), C, yes_c, POS_A).unwrap();
        assert_eq!(sent(&mut a, t(10)), [(C, decision(TXN_A, false))]);
        assert_eq!(a.poll_persist(), None);
        // Still collecting from B.
        deliver(&mut a, t(20), B, yes_msg(), POS_A).unwrap();
        assert_eq!(persist(&mut a).unwrap().goal, G0);
    }

    #[test]
    fn test_proposing_stale_frame_from_older_txn_changes_nothing() {
        let mut a = swap_proposing();
        deliver(&mut a, t(20), B, vote(TXN_A, Vote::Busy), POS_A).unwrap();
        events(&mut a);
        let txn1 = a.propose(t(50), B, &view(POS_A)).unwrap();
        assert_eq!(txn1, TxnId { proposer: A, seq: 1 });
        persist(&mut a);
        sent(&mut a, t(50));
        // A delayed Yes for the older exchange: presumed abort, no effect on txn1.
        deliver(&mut a, t(60), B, yes_msg(), POS_A).unwrap();
        assert_eq!(a.poll_persist(), None);
        assert_eq!(sent(&mut a, t(60)), [(B, decision(TXN_A, false))]);
        assert!(events(&mut a).is_empty());
        let yes1 = vote(
            txn1,
            Vote::Yes {
                position_m: POS_B,
                goal: G0,
                nonce: 0,
            },
        );
        deliver(&mut a, t(70), B, yes1, POS_A).unwrap();
        assert_eq!(persist(&mut a).unwrap().committed.map(|c| c.txn), Some(txn1));
    }

    #[test]
    fn test_proposing_crossed_proposals_lower_id_wins() {
        let mut a = swap_proposing();
        let mut b = swap_b();
        let txn_b = b.propose(t(0), A, &view(POS_B)).unwrap();
        persist(&mut b);
        let propose_b = Message::Propose {
            txn: txn_b,
            position_m: POS_B,
            goal: G0,
        };
        assert_eq!(sent(&mut b, t(0)), [(A, propose_b)]);
        // A has the lower id: it keeps its own proposal and refuses B's.
        deliver(&mut a, t(5), B, propose_b, POS_A).unwrap();
        assert_eq!(sent(&mut a, t(5)), [(B, vote(txn_b, Vote::Busy))]);
        // B drops its proposal and answers A's as responder.
        deliver(&mut b, t(6), A, propose_msg(), POS_B).unwrap();
        persist(&mut b);
        // B's own proposal used seq 0, so its preparation's nonce is 1.
        let yes = vote(
            TXN_A,
            Vote::Yes {
                position_m: POS_B,
                goal: G0,
                nonce: 1,
            },
        );
        assert_eq!(sent(&mut b, t(6)), [(A, yes)]);
        assert_eq!(events(&mut b), [aborted(txn_b, A, AbortReason::Crossed)]);
        // The Busy for B's dropped proposal is stale at B.
        deliver(&mut b, t(7), A, vote(txn_b, Vote::Busy), POS_B).unwrap();
        assert_eq!(b.in_doubt(), Some(TXN_A));
        assert!(events(&mut b).is_empty());
    }

    // ----- prepared -----

    #[test]
    fn test_prepared_duplicate_propose_resends_yes() {
        let mut b = swap_prepared();
        let moved = [0.1, 2.0];
        deliver(&mut b, t(100), A, propose_msg(), moved).unwrap();
        assert_eq!(b.poll_persist(), None);
        let yes = vote(
            TXN_A,
            Vote::Yes {
                position_m: moved,
                goal: G0,
                nonce: 0,
            },
        );
        assert_eq!(sent(&mut b, t(100)), [(A, yes)]);
        assert_eq!(b.counters().duplicates, 1);
    }

    #[test]
    fn test_prepared_is_busy_for_others_and_cannot_propose() {
        let mut b = swap_prepared();
        let txn_c = TxnId { proposer: C, seq: 0 };
        let msg = Message::Propose {
            txn: txn_c,
            position_m: [1.0, 1.0],
            goal: G2,
        };
        deliver(&mut b, t(20), C, msg, POS_B).unwrap();
        assert_eq!(sent(&mut b, t(20)), [(C, vote(txn_c, Vote::Busy))]);
        assert_eq!(b.propose(t(20), C, &view(POS_B)), Err(ProposeError::Busy));
        assert!(!b.is_idle());
    }

    #[test]
    fn test_prepared_decision_lost_queries_until_outcome() {
        let mut b = swap_prepared();
        assert_eq!(b.poll_timeout(), Some(t(210)));
        b.handle_timeout(t(210));
        assert_eq!(sent(&mut b, t(210)), [(A, Message::Query { txn: TXN_A, nonce: 0 })]);
        b.handle_timeout(t(410));
        assert_eq!(sent(&mut b, t(410)), [(A, Message::Query { txn: TXN_A, nonce: 0 })]);
        // The answer, at last: abort.
        deliver(&mut b, t(420), A, decision(TXN_A, false), POS_B).unwrap();
        assert!(sent(&mut b, t(420)).is_empty());
        let record = persist(&mut b).unwrap();
        assert_eq!((record.goal, record.prepared), (G0, None));
        assert_eq!(sent(&mut b, t(420)), [(A, Message::Ack { txn: TXN_A, nonce: 0 })]);
        assert_eq!(events(&mut b), [aborted(TXN_A, A, AbortReason::DeciderAborted)]);
        assert_eq!(b.poll_timeout(), None, "no more queries");
        assert!(b.is_idle());
    }

    #[test]
    fn test_prepared_decision_for_other_txn_is_never_applied() {
        let mut b = swap_prepared();
        let other = TxnId { proposer: A, seq: 7 };
        // A commit we are not prepared in: acked (it was applied before),
        // never applied; an abort of it is ignored.
        deliver(&mut b, t(20), A, decision(other, true), POS_B).unwrap();
        deliver(&mut b, t(20), A, decision(other, false), POS_B).unwrap();
        let txn_c = TxnId { proposer: C, seq: 0 };
        deliver(&mut b, t(20), C, decision(txn_c, true), POS_B).unwrap();
        assert_eq!(b.poll_persist(), None);
        let acks = [
            (A, Message::Ack { txn: other, nonce: 0 }),
            (C, Message::Ack { txn: txn_c, nonce: 0 }),
        ];
        assert_eq!(sent(&mut b, t(20)), acks);
        assert_eq!(b.in_doubt(), Some(TXN_A));
        assert_eq!(b.record().goal, G0);
    }

    #[test]
    fn test_prepared_decision_for_other_preparation_is_never_applied() {
        // The hazard the nonce exists for: a stale outcome of an earlier
        // preparation of the very same exchange.
        let mut b = swap_prepared();
        for commit in [true, false] {
            let msg = Message::Decision {
                txn: TXN_A,
                commit,
                nonce: 9,
            };
            deliver(&mut b, t(20), A, msg, POS_B).unwrap();
        }
        assert_eq!(b.poll_persist(), None);
        // The commit of nonce 9 was of an earlier preparation, applied then.
        assert_eq!(sent(&mut b, t(20)), [(A, Message::Ack { txn: TXN_A, nonce: 9 })]);
        assert!(events(&mut b).is_empty());
        assert_eq!(b.in_doubt(), Some(TXN_A));
        assert_eq!(b.record().goal, G0);
    }

    #[test]
    fn test_stale_propose_after_reboot_prepares_with_fresh_nonce_never_commits() {
        // The model checker's counterexample on a plaintext radio, condensed:
        // B applied TXN_A (nonce 0), learned A forgot it, rebooted (losing
        // `last_resolved`); a late copy of A's Propose prepares TXN_A again.
        let record = DurableRecord {
            seq_reserved: 1,
            ..DurableRecord::new(G0)
        };
        let mut b = booted(B, record, t(0));
        deliver(&mut b, t(10), A, propose_msg(), POS_B).unwrap();
        let p = persist(&mut b).unwrap().prepared.unwrap();
        assert_eq!((p.txn, p.nonce), (TXN_A, 1), "a fresh nonce, never 0 again");
        assert_eq!(b.record().seq_reserved, 2);
        // A late copy of A's old commit (nonce 0) is acked (B applied it
        // before the reboot), never applied to the new preparation.
        deliver(&mut b, t(20), A, decision(TXN_A, true), POS_B).unwrap();
        assert_eq!(b.poll_persist(), None);
        assert_eq!(b.record().goal, G0);
        assert_eq!(b.in_doubt(), Some(TXN_A));
        // A knows no commit of (TXN_A, 1): presumed abort releases B.
        let mut a = swap_a();
        deliver(&mut a, t(30), B, Message::Query { txn: TXN_A, nonce: 1 }, POS_A).unwrap();
        let answer = Message::Decision {
            txn: TXN_A,
            commit: false,
            nonce: 1,
        };
        assert_eq!(sent(&mut a, t(30)), [(B, answer)]);
        deliver(&mut b, t(40), A, answer, POS_B).unwrap();
        assert_eq!(persist(&mut b).unwrap().prepared, None);
        assert_eq!(b.record().goal, G0);
    }

    #[test]
    fn test_committed_query_or_ack_with_other_nonce_is_not_the_commit() {
        let mut a = swap_committed_awaiting_ack();
        // An Ack of another preparation does not release the commit.
        deliver(&mut a, t(30), B, Message::Ack { txn: TXN_A, nonce: 5 }, POS_A).unwrap();
        assert_eq!(a.poll_persist(), None);
        assert!(a.record().committed.is_some());
        // A Query about another preparation of TXN_A: presumed abort for it.
        deliver(&mut a, t(30), B, Message::Query { txn: TXN_A, nonce: 5 }, POS_A).unwrap();
        let abort = Message::Decision {
            txn: TXN_A,
            commit: false,
            nonce: 5,
        };
        assert_eq!(sent(&mut a, t(30)), [(B, abort)]);
    }

    #[test]
    fn test_prepared_older_propose_is_decider_reply_is_stale() {
        let record = DurableRecord {
            prepared: Some(Prepared {
                txn: TxnId { proposer: A, seq: 3 },
                decider: A,
                take: G1,
                nonce: 0,
            }),
            // Nonce 0 was taken from seq_reserved when B prepared.
            seq_reserved: 1,
            ..DurableRecord::new(G0)
        };
        let mut b = booted(B, record, t(0));
        sent(&mut b, t(0));
        deliver(&mut b, t(1), A, propose_msg(), POS_B).unwrap();
        assert!(sent(&mut b, t(1)).is_empty());
        assert_eq!(b.counters().stale, 1);
    }

    #[test]
    fn test_prepared_newer_propose_is_decider_reply_aborts_old_exchange() {
        let mut b = swap_prepared();
        let txn1 = TxnId { proposer: A, seq: 1 };
        let msg = Message::Propose {
            txn: txn1,
            position_m: POS_A,
            goal: G1,
        };
        deliver(&mut b, t(50), A, msg, POS_B).unwrap();
        let record = persist(&mut b).unwrap();
        assert_eq!(record.prepared.map(|p| p.txn), Some(txn1));
        let yes1 = vote(
            txn1,
            Vote::Yes {
                position_m: POS_B,
                goal: G0,
                nonce: 1,
            },
        );
        assert_eq!(
            sent(&mut b, t(50)),
            [(A, Message::Ack { txn: TXN_A, nonce: 0 }), (A, yes1)]
        );
        assert_eq!(events(&mut b), [aborted(TXN_A, A, AbortReason::DeciderAborted)]);
    }

    // ----- committed, awaiting the Ack -----

    #[test]
    fn test_committed_ack_lost_resends_decision_until_ack() {
        let mut a = swap_committed_awaiting_ack();
        // The Propose, sent once at 0, was answered at 20 ms: SRTT 20,
        // RTTVAR 10, RTO = 20 + 4 × 10 = 60 ms after the Decision left at 20.
        assert_eq!(a.rtt().smoothed(), Some(Duration::from_millis(20)));
        assert_eq!(a.poll_timeout(), Some(t(80)));
        a.handle_timeout(t(80));
        assert_eq!(sent(&mut a, t(80)), [(B, decision(TXN_A, true))]);
        a.handle_timeout(t(140));
        assert_eq!(sent(&mut a, t(140)), [(B, decision(TXN_A, true))]);
        deliver(&mut a, t(230), B, Message::Ack { txn: TXN_A, nonce: 0 }, POS_A).unwrap();
        let record = persist(&mut a).unwrap();
        assert_eq!((record.goal, record.committed), (G0, None));
        assert!(sent(&mut a, t(1000)).is_empty());
        assert_eq!(a.poll_timeout(), None);
        assert!(a.is_idle());
        // Duplicate Ack: nothing.
        deliver(&mut a, t(240), B, Message::Ack { txn: TXN_A, nonce: 0 }, POS_A).unwrap();
        assert_eq!(a.poll_persist(), None);
        assert_eq!(a.counters().duplicates, 1);
    }

    #[test]
    fn test_committed_ack_from_wrong_peer_or_txn_is_ignored() {
        let mut a = swap_committed_awaiting_ack();
        deliver(&mut a, t(30), C, Message::Ack { txn: TXN_A, nonce: 0 }, POS_A).unwrap();
        let other = TxnId { proposer: A, seq: 9 };
        deliver(&mut a, t(30), B, Message::Ack { txn: other, nonce: 0 }, POS_A).unwrap();
        assert_eq!(a.poll_persist(), None);
        assert!(a.record().committed.is_some());
    }

    #[test]
    fn test_committed_query_and_duplicate_yes_answer_commit() {
        let mut a = swap_committed_awaiting_ack();
        deliver(&mut a, t(30), B, Message::Query { txn: TXN_A, nonce: 0 }, POS_A).unwrap();
        assert_eq!(sent(&mut a, t(30)), [(B, decision(TXN_A, true))]);
        deliver(&mut a, t(40), B, yes_msg(), POS_A).unwrap();
        assert_eq!(sent(&mut a, t(40)), [(B, decision(TXN_A, true))]);
        // Someone else asking about our commit learns nothing.
        deliver(&mut a, t(50), C, Message::Query { txn: TXN_A, nonce: 0 }, POS_A).unwrap();
        assert!(sent(&mut a, t(50)).is_empty());
        assert_eq!(a.poll_persist(), None);
    }

    #[test]
    fn test_committed_cannot_propose() {
        let mut a = swap_committed_awaiting_ack();
        assert!(!a.is_idle());
        assert_eq!(a.propose(t(30), C, &view(POS_A)), Err(ProposeError::AwaitingAck));
    }

    #[test]
    fn test_committed_still_responds_to_others() {
        let mut a = swap_committed_awaiting_ack();
        // A has moved near G2 while C sits on A's goal G0 holding G2.
        let a_now = [5.0, 4.0];
        let txn_c = TxnId { proposer: C, seq: 0 };
        let msg = Message::Propose {
            txn: txn_c,
            position_m: [2.0, 1.0],
            goal: G2,
        };
        deliver(&mut a, t(30), C, msg, a_now).unwrap();
        let record = persist(&mut a).unwrap();
        assert_eq!(
            record.prepared,
            Some(Prepared {
                txn: txn_c,
                decider: C,
                take: G2,
                nonce: 1
            })
        );
        assert_eq!(record.committed.map(|c| c.txn), Some(TXN_A), "both coexist");
        let yes = vote(
            txn_c,
            Vote::Yes {
                position_m: a_now,
                goal: G0,
                nonce: 1,
            },
        );
        assert_eq!(sent(&mut a, t(30)), [(C, yes)]);
    }

    #[test]
    fn test_committed_stale_yes_after_ack_answers_abort() {
        let mut a = swap_committed_awaiting_ack();
        deliver(&mut a, t(30), B, Message::Ack { txn: TXN_A, nonce: 0 }, POS_A).unwrap();
        persist(&mut a);
        deliver(&mut a, t(40), B, yes_msg(), POS_A).unwrap();
        assert_eq!(sent(&mut a, t(40)), [(B, decision(TXN_A, false))]);
    }

    // ----- applied: nothing kept, free for the next exchange -----

    #[test]
    fn test_applied_duplicate_decision_reacks_never_reapplies() {
        let mut b = swap_applied();
        deliver(&mut b, t(40), A, decision(TXN_A, true), POS_B).unwrap();
        assert_eq!(b.poll_persist(), None);
        assert_eq!(sent(&mut b, t(40)), [(A, Message::Ack { txn: TXN_A, nonce: 0 })]);
        assert!(events(&mut b).is_empty());
        assert_eq!(b.record().goal, G1);
    }

    #[test]
    fn test_applied_stale_propose_is_ignored_until_a_reboot() {
        let mut b = swap_applied();
        // A delayed copy of the finished exchange's Propose: ignored.
        deliver(&mut b, t(40), A, propose_msg(), POS_B).unwrap();
        assert_eq!(b.poll_persist(), None);
        assert!(sent(&mut b, t(40)).is_empty());
        assert_eq!(b.counters().stale, 1);
    }

    #[test]
    fn test_applied_stale_propose_after_reboot_prepares_a_nonce_never_committed() {
        // A still holds the commit of (TXN_A, nonce 0) (B's Acks lost) and
        // B, rebooted and on another goal, prepares a delayed copy of A's
        // Propose again: under nonce 1, which A never committed, so the
        // ownership rule gives B its own goal, and A's answer is abort.
        let record = DurableRecord {
            seq_reserved: 1,
            ..DurableRecord::new(G2)
        };
        let mut b = booted(B, record, t(0));
        deliver(&mut b, t(10), A, propose_msg(), [-1.0, -1.0]).unwrap();
        let p = persist(&mut b).unwrap().prepared.unwrap();
        assert_eq!((p.txn, p.nonce), (TXN_A, 1));
        let mut a = swap_committed_awaiting_ack();
        let yes = Message::Vote {
            txn: TXN_A,
            vote: Vote::Yes {
                position_m: [-1.0, -1.0],
                goal: G2,
                nonce: 1,
            },
        };
        deliver(&mut a, t(40), B, yes, POS_A).unwrap();
        let abort = Message::Decision {
            txn: TXN_A,
            commit: false,
            nonce: 1,
        };
        assert_eq!(sent(&mut a, t(40)), [(B, abort)]);
        assert_eq!(a.record().committed.map(|c| c.nonce), Some(0));
    }

    #[test]
    fn test_applied_prepares_for_another_proposer_at_once() {
        let mut b = swap_applied();
        let txn_c = TxnId { proposer: C, seq: 0 };
        // C holds G2 at B's side of the floor and stands where G1 is.
        let msg = Message::Propose {
            txn: txn_c,
            position_m: [1.0, 0.0],
            goal: G2,
        };
        deliver(&mut b, t(40), C, msg, [1.0, 1.0]).unwrap();
        let record = persist(&mut b).unwrap();
        assert_eq!(
            record.prepared.map(|p| (p.txn, p.decider, p.take)),
            Some((txn_c, C, G2))
        );
        assert!(matches!(
            sent(&mut b, t(40))[..],
            [(
                C,
                Message::Vote {
                    vote: Vote::Yes { .. },
                    ..
                }
            )]
        ));
        // A's late Decision copy is still acked, and leaves C's preparation alone.
        deliver(&mut b, t(50), A, decision(TXN_A, true), [1.0, 1.0]).unwrap();
        assert_eq!(sent(&mut b, t(50)), [(A, Message::Ack { txn: TXN_A, nonce: 0 })]);
        assert_eq!(b.in_doubt(), Some(txn_c));
    }

    #[test]
    fn test_applied_newer_propose_from_the_decider_prepares() {
        let mut b = swap_applied();
        let txn1 = TxnId { proposer: A, seq: 1 };
        // A (now on G0, at B's old side) proposes again; σ favours swapping back.
        let msg = Message::Propose {
            txn: txn1,
            position_m: [0.0, 2.0],
            goal: G0,
        };
        deliver(&mut b, t(50), A, msg, POS_A).unwrap();
        let record = persist(&mut b).unwrap();
        assert_eq!(record.prepared.map(|p| p.txn), Some(txn1));
    }

    // ----- reboots at each step: rebuilt from the last persisted record -----

    fn reboot(me: RobotId, durable: DurableRecord, now: Instant) -> Swap {
        booted(me, durable, now)
    }

    #[test]
    fn test_reboot_before_propose_persisted_sends_nothing() {
        let mut a = swap_a();
        a.propose(t(0), B, &view(POS_A)).unwrap();
        assert!(sent(&mut a, t(0)).is_empty());
        // Power lost before flash: the old record, and nothing ever left.
        let mut a = reboot(A, DurableRecord::new(G1), t(5));
        assert!(a.is_idle());
        assert!(sent(&mut a, t(5)).is_empty());
        // Seq 0 is used again, which is safe: no frame ever carried it.
        assert_eq!(a.propose(t(6), B, &view(POS_A)), Ok(TXN_A));
    }

    #[test]
    fn test_reboot_while_proposing_presumes_abort() {
        let a = swap_proposing();
        let mut a = reboot(A, *a.record(), t(50));
        assert!(a.is_idle());
        assert!(sent(&mut a, t(50)).is_empty());
        // B's late Yes meets presumed abort; the next id is fresh.
        deliver(&mut a, t(60), B, yes_msg(), POS_A).unwrap();
        assert_eq!(sent(&mut a, t(60)), [(B, decision(TXN_A, false))]);
        assert_eq!(a.propose(t(70), B, &view(POS_A)), Ok(TxnId { proposer: A, seq: 1 }));
    }

    #[test]
    fn test_reboot_before_prepared_persisted_never_voted() {
        let mut b = swap_b();
        deliver(&mut b, t(10), A, propose_msg(), POS_B).unwrap();
        assert!(sent(&mut b, t(10)).is_empty());
        let mut b = reboot(B, DurableRecord::new(G0), t(20));
        assert!(b.is_idle());
        assert!(sent(&mut b, t(20)).is_empty());
        // A retransmits; B prepares afresh.
        deliver(&mut b, t(100), A, propose_msg(), POS_B).unwrap();
        persist(&mut b);
        assert_eq!(sent(&mut b, t(100)), [(A, yes_msg())]);
    }

    #[test]
    fn test_reboot_prepared_resumes_querying_at_once() {
        let b = swap_prepared();
        let mut b = reboot(B, *b.record(), t(50));
        assert_eq!(b.in_doubt(), Some(TXN_A));
        assert_eq!(sent(&mut b, t(50)), [(A, Message::Query { txn: TXN_A, nonce: 0 })]);
        assert_eq!(b.poll_timeout(), Some(t(250)));
        // Duplicate Propose after the reboot: vote again with the current position.
        deliver(&mut b, t(60), A, propose_msg(), POS_B).unwrap();
        assert_eq!(sent(&mut b, t(60)), [(A, yes_msg())]);
    }

    #[test]
    fn test_reboot_before_commit_persisted_presumes_abort() {
        let mut a = swap_proposing();
        let durable = *a.record();
        deliver(&mut a, t(20), B, yes_msg(), POS_A).unwrap();
        assert!(sent(&mut a, t(20)).is_empty());
        let mut a = reboot(A, durable, t(30));
        assert_eq!(a.owned_goal(), G1);
        deliver(&mut a, t(40), B, Message::Query { txn: TXN_A, nonce: 0 }, POS_A).unwrap();
        assert_eq!(sent(&mut a, t(40)), [(B, decision(TXN_A, false))]);
    }

    #[test]
    fn test_reboot_committed_resends_decision_at_once() {
        let a = swap_committed_awaiting_ack();
        let mut a = reboot(A, *a.record(), t(50));
        assert_eq!(a.owned_goal(), G0);
        assert_eq!(sent(&mut a, t(50)), [(B, decision(TXN_A, true))]);
        assert_eq!(a.poll_timeout(), Some(t(150)));
        assert_eq!(a.propose(t(50), C, &view(POS_A)), Err(ProposeError::AwaitingAck));
    }

    #[test]
    fn test_reboot_before_outcome_persisted_stays_in_doubt() {
        let mut b = swap_prepared();
        let durable = *b.record();
        deliver(&mut b, t(30), A, decision(TXN_A, true), POS_B).unwrap();
        assert!(sent(&mut b, t(30)).is_empty(), "no Ack before durable");
        let mut b = reboot(B, durable, t(40));
        assert_eq!(b.owned_goal(), G0);
        assert_eq!(sent(&mut b, t(40)), [(A, Message::Query { txn: TXN_A, nonce: 0 })]);
        deliver(&mut b, t(50), A, decision(TXN_A, true), POS_B).unwrap();
        assert_eq!(persist(&mut b).unwrap().goal, G1);
    }

    #[test]
    fn test_reboot_applied_is_idle() {
        let b = swap_applied();
        let mut b = reboot(B, *b.record(), t(50));
        assert!(sent(&mut b, t(50)).is_empty());
        assert_eq!(b.poll_timeout(), None);
        assert!(b.is_idle());
        assert_eq!(b.owned_goal(), G1);
    }

    #[test]
    fn test_reboot_before_ack_persisted_resends_decision() {
        let mut a = swap_committed_awaiting_ack();
        let durable = *a.record();
        deliver(&mut a, t(30), B, Message::Ack { txn: TXN_A, nonce: 0 }, POS_A).unwrap();
        let mut a = reboot(A, durable, t(40));
        assert_eq!(sent(&mut a, t(40)), [(B, decision(TXN_A, true))]);
    }

    // ----- resources and robustness -----

    #[test]
    fn test_size_of_swap_fits_budget() {
        let size = core::mem::size_of::<Swap>();
        std::println!("size_of::<Swap>() = {size} bytes");
        assert!(size <= 280, "Swap is {size} bytes");
    }

    #[test]
    fn test_zero_intervals_do_not_spin() {
        let config = SwapConfig {
            retransmit: Duration::ZERO,
            query_interval: Duration::ZERO,
            ..CONFIG
        };
        let mut a = Swap::new(A, config, DurableRecord::new(G1), t(0));
        a.propose(t(0), B, &view(POS_A)).unwrap();
        persist(&mut a);
        assert_eq!(sent(&mut a, t(0)).len(), 1);
    }

    #[test]
    fn test_reply_queue_overflow_is_counted() {
        let mut a = swap_a();
        for seq in 0..5 {
            let txn = TxnId { proposer: A, seq };
            deliver(&mut a, t(0), B, Message::Query { txn, nonce: 0 }, POS_A).unwrap();
        }
        assert_eq!(sent(&mut a, t(0)).len(), REPLY_CAPACITY);
        assert_eq!(a.counters().dropped, 5 - REPLY_CAPACITY as u32);
    }

    // ----- guards the mutation run found untested -----

    #[test]
    fn test_idle_abort_for_unknown_txn_is_counted_stale() {
        let mut b = swap_b();
        deliver(&mut b, t(0), A, decision(TXN_A, false), POS_B).unwrap();
        assert_eq!(b.poll_persist(), None);
        assert!(sent(&mut b, t(0)).is_empty());
        assert_eq!((b.counters().stale, b.counters().duplicates), (1, 0));
    }

    #[test]
    fn test_prepared_newer_propose_of_other_proposer_is_busy() {
        let mut b = swap_prepared();
        // A higher seq, but of another proposer: it says nothing about TXN_A.
        let txn_c = TxnId { proposer: C, seq: 5 };
        let msg = Message::Propose {
            txn: txn_c,
            position_m: [1.0, 1.0],
            goal: G2,
        };
        deliver(&mut b, t(20), C, msg, POS_B).unwrap();
        assert_eq!(b.poll_persist(), None);
        assert_eq!(sent(&mut b, t(20)), [(C, vote(txn_c, Vote::Busy))]);
        assert_eq!(b.in_doubt(), Some(TXN_A));
        assert!(events(&mut b).is_empty());
    }

    #[test]
    fn test_prepared_aborted_then_copy_of_its_propose_is_ignored() {
        let mut b = swap_prepared();
        deliver(&mut b, t(20), A, decision(TXN_A, false), POS_B).unwrap();
        persist(&mut b).unwrap();
        assert_eq!(sent(&mut b, t(20)), [(A, Message::Ack { txn: TXN_A, nonce: 0 })]);
        // A late copy of the Propose of the exchange just resolved.
        let stale_before = b.counters().stale;
        deliver(&mut b, t(30), A, propose_msg(), POS_B).unwrap();
        assert_eq!(b.poll_persist(), None, "never prepared again");
        assert!(sent(&mut b, t(30)).is_empty());
        assert_eq!(b.counters().stale, stale_before + 1);
    }

    #[test]
    fn test_prepared_aborted_then_other_proposer_same_seq_is_answered() {
        let mut b = swap_prepared();
        deliver(&mut b, t(20), A, decision(TXN_A, false), POS_B).unwrap();
        persist(&mut b).unwrap();
        sent(&mut b, t(20));
        // Seq 0 again, but C's: B's guard for A's exchanges must not hide it.
        let txn_c = TxnId { proposer: C, seq: 0 };
        let msg = Message::Propose {
            txn: txn_c,
            position_m: [1.0, 1.0],
            goal: G2,
        };
        deliver(&mut b, t(30), C, msg, POS_B).unwrap();
        persist(&mut b);
        let answers = sent(&mut b, t(30));
        assert!(
            matches!(answers[..], [(C, Message::Vote { txn, .. })] if txn == txn_c),
            "{answers:?}"
        );
    }

    #[test]
    fn test_proposing_token_never_handed_out_is_stale() {
        let mut a = swap_a();
        a.propose(t(0), B, &view(POS_A)).unwrap();
        // The token the next poll_persist would hand out, reported too early
        // (say, a token of the previous boot): nothing may leave yet.
        a.handle_persisted(1);
        assert_eq!(a.counters().stale_persist_tokens, 1);
        assert!(sent(&mut a, t(0)).is_empty());
        persist(&mut a).unwrap();
        assert_eq!(sent(&mut a, t(0)), [(B, propose_msg())]);
    }

    #[test]
    fn test_prepared_token_of_an_older_record_is_stale() {
        let mut b = swap_b();
        deliver(&mut b, t(10), A, propose_msg(), POS_B).unwrap();
        let (old, _) = b.poll_persist().unwrap();
        // A newer record (the outcome) before flash reports the older one.
        deliver(&mut b, t(20), A, decision(TXN_A, true), POS_B).unwrap();
        b.handle_persisted(old);
        checked(&b);
        assert_eq!(b.counters().stale_persist_tokens, 1);
        assert_eq!(b.owned_goal(), G0, "the commit is not durable");
        assert!(sent(&mut b, t(20)).is_empty());
        assert_eq!(persist(&mut b).unwrap().goal, G1);
        assert_eq!(b.owned_goal(), G1);
    }

    #[test]
    fn test_errors_display_distinct_messages() {
        let frame_errors = [
            FrameError::Decode(DecodeError::BadChecksum),
            FrameError::NotForMe,
            FrameError::SenderMismatch,
            FrameError::ForeignTxn,
        ];
        let propose_errors = [
            ProposeError::Busy,
            ProposeError::AwaitingAck,
            ProposeError::SelfPeer,
            ProposeError::SeqExhausted,
            ProposeError::BadPosition,
        ];
        let texts: Vec<String> = frame_errors
            .iter()
            .map(ToString::to_string)
            .chain(propose_errors.iter().map(ToString::to_string))
            .collect();
        let distinct: std::collections::BTreeSet<&String> = texts.iter().collect();
        assert_eq!(distinct.len(), texts.len(), "{texts:?}");
        assert!(texts.iter().all(|t| !t.is_empty()));
        assert_eq!(texts[0], "undecodable frame: bad checksum");
    }

    // ----- invariants: each one can break, and says which -----

    #[track_caller]
    fn broken(swap: &Swap, expected: InvariantError) {
        assert_eq!(swap.check_invariants(), Err(expected), "{swap:?}");
    }

    const PREPARED_C: Prepared = Prepared {
        txn: TxnId { proposer: C, seq: 0 },
        decider: C,
        take: G2,
        nonce: 0,
    };

    #[test]
    fn test_invariants_hold_in_every_fixture() {
        for swap in all_fixtures() {
            assert_eq!(swap.check_invariants(), Ok(()), "{swap:?}");
        }
    }

    #[test]
    fn test_invariants_persist_token_ahead_of_hand_out() {
        let mut a = swap_proposing();
        a.handed_out_version = 0;
        broken(&a, InvariantError::PersistOrder);
    }

    #[test]
    fn test_invariants_durable_goal_differs_once_persisted() {
        let mut a = swap_committed_awaiting_ack();
        a.durable_goal = G1;
        broken(&a, InvariantError::DurableGoal);
        // Before the commit is durable the old goal is the right one.
        let mut a = swap_proposing();
        deliver(&mut a, t(20), B, yes_msg(), POS_A).unwrap();
        assert_eq!((a.owned_goal(), a.record().goal), (G1, G0));
    }

    #[test]
    fn test_invariants_collecting_while_prepared_or_committed() {
        let mut a = swap_proposing();
        a.record.prepared = Some(PREPARED_C);
        broken(&a, InvariantError::CollectingWhileBusy);
        let mut a = swap_proposing();
        a.record.committed = Some(Committed {
            txn: TXN_A,
            participant: B,
            gave: G1,
            nonce: 0,
        });
        broken(&a, InvariantError::CollectingWhileBusy);
    }

    #[test]
    fn test_invariants_collecting_seq_not_below_seq_reserved() {
        let mut a = swap_proposing();
        a.record.seq_reserved = 0;
        broken(&a, InvariantError::SeqNotAllocated);
    }

    #[test]
    fn test_invariants_collecting_with_self() {
        let mut a = swap_proposing();
        a.proposal = Proposal::Collecting {
            seq: 0,
            peer: A,
            sends: 1,
            first_sent_us: 0,
        };
        broken(&a, InvariantError::ForeignRecord);
    }

    #[test]
    fn test_invariants_collecting_more_sends_than_attempts() {
        let mut a = swap_proposing();
        // Copies at 100 and 300 ms (the timeout doubles).
        for at in [100, 300] {
            a.handle_timeout(t(at));
            assert_eq!(sent(&mut a, t(at)), [(B, propose_msg())]);
        }
        assert_eq!(a.collecting().map(|c| c.2), Some(CONFIG.propose_attempts));
        a.proposal = Proposal::Collecting {
            seq: 0,
            peer: B,
            sends: CONFIG.propose_attempts + 1,
            first_sent_us: 0,
        };
        broken(&a, InvariantError::ProposeSends);
    }

    #[test]
    fn test_invariants_collecting_with_unknown_position() {
        let mut a = swap_proposing();
        a.reported_position_m = [0.0, f32::NAN];
        broken(&a, InvariantError::ReportedPosition);
    }

    #[test]
    fn test_invariants_prepared_for_a_foreign_decider() {
        let mut b = swap_prepared();
        b.record.prepared = Some(Prepared {
            decider: C,
            ..PREPARED_A
        });
        broken(&b, InvariantError::ForeignRecord);
        let mut b = swap_prepared();
        let own = TxnId { proposer: B, seq: 0 };
        b.record.prepared = Some(Prepared {
            txn: own,
            decider: B,
            ..PREPARED_A
        });
        broken(&b, InvariantError::ForeignRecord);
    }

    #[test]
    fn test_invariants_prepared_nonce_not_below_seq_reserved() {
        let mut b = swap_prepared();
        b.record.seq_reserved = 0;
        broken(&b, InvariantError::SeqNotAllocated);
    }

    #[test]
    fn test_invariants_committed_foreign_txn_or_self_participant() {
        let mut a = swap_committed_awaiting_ack();
        let c = a.record.committed.unwrap();
        a.record.committed = Some(Committed {
            txn: TxnId { proposer: B, seq: 0 },
            ..c
        });
        broken(&a, InvariantError::ForeignRecord);
        a.record.committed = Some(Committed { participant: A, ..c });
        broken(&a, InvariantError::ForeignRecord);
        a.record.committed = Some(c);
        a.record.seq_reserved = 0;
        broken(&a, InvariantError::SeqNotAllocated);
    }

    #[test]
    fn test_invariants_retransmit_timer_iff_collecting_or_committed() {
        let mut a = swap_proposing();
        a.timers.set(Timer::Retransmit, None);
        broken(&a, InvariantError::RetransmitTimer);
        let mut a = swap_committed_awaiting_ack();
        a.timers.set(Timer::Retransmit, None);
        broken(&a, InvariantError::RetransmitTimer);
        let mut a = swap_a();
        a.timers.set(Timer::Retransmit, Some(t(5)));
        broken(&a, InvariantError::RetransmitTimer);
    }

    #[test]
    fn test_invariants_query_timer_iff_prepared() {
        let mut b = swap_prepared();
        b.timers.set(Timer::Query, None);
        broken(&b, InvariantError::QueryTimer);
        let mut b = swap_applied();
        b.timers.set(Timer::Query, Some(t(5)));
        broken(&b, InvariantError::QueryTimer);
        let mut b = swap_b();
        b.timers.set(Timer::Query, Some(t(5)));
        broken(&b, InvariantError::QueryTimer);
    }

    #[test]
    fn test_invariants_queued_yes_without_its_preparation() {
        let yes = |seq, nonce| Reply {
            peer: A,
            seq,
            nonce,
            kind: ReplyKind::VoteYes,
        };
        let mut b = swap_b();
        assert!(b.replies.push(yes(0, 0)));
        broken(&b, InvariantError::UnpreparedVote);
        let mut b = swap_prepared();
        assert!(b.replies.push(yes(0, 0)));
        assert_eq!(b.check_invariants(), Ok(()), "the prepared one");
        assert!(b.replies.push(yes(0, 7)));
        broken(&b, InvariantError::UnpreparedVote);
        let mut b = swap_prepared();
        assert!(b.replies.push(yes(3, 0)));
        broken(&b, InvariantError::UnpreparedVote);
    }

    fn all_fixtures() -> Vec<Swap> {
        vec![
            swap_a(),
            swap_b(),
            swap_proposing(),
            swap_prepared(),
            swap_committed_awaiting_ack(),
            swap_applied(),
        ]
    }

    proptest! {
        #[test]
        fn prop_arbitrary_bytes_never_panic_and_change_nothing(
            bytes in proptest::collection::vec(any::<u8>(), 0..80),
            from in 0u16..5,
        ) {
            for mut swap in all_fixtures() {
                let before = *swap.record();
                let _ = swap.handle(t(1000), RobotId(from), &bytes, &view(POS_A));
                prop_assert_eq!(swap.record(), &before);
                prop_assert_eq!(swap.poll_persist(), None);
            }
        }

        #[test]
        fn prop_arbitrary_valid_frames_never_panic(
            msg in crate::wire::tests::arb_message(),
            from in 0u16..5,
            position in [-10.0f32..10.0, -10.0f32..10.0],
        ) {
            for mut swap in all_fixtures() {
                let bytes = frame(RobotId(from), swap.me(), msg);
                let _ = swap.handle(t(1000), RobotId(from), &bytes, &view(position));
                prop_assert_eq!(swap.check_invariants(), Ok(()));
                persist(&mut swap);
                sent(&mut swap, t(1000));
                events(&mut swap);
            }
        }
    }

    // ----- sequence blocks: a Propose writes flash once per block -----

    fn swap_a_block(block: u32, record: DurableRecord) -> Swap {
        let config = SwapConfig {
            seq_block: block,
            ..CONFIG
        };
        let a = Swap::new(A, config, record, t(0));
        checked(&a);
        a
    }

    /// Proposes to B at `at`, which answers NoGain; returns the record
    /// written for the proposal, if any, and the txn.
    fn propose_refused(a: &mut Swap, at: u64) -> (Option<DurableRecord>, TxnId) {
        let txn = a.propose(t(at), B, &view(POS_A)).unwrap();
        let written = persist(a);
        assert_eq!(sent(a, t(at)).len(), 1, "the Propose leaves");
        deliver(a, t(at + 1), B, vote(txn, Vote::NoGain), POS_A).unwrap();
        assert!(a.is_idle());
        assert_eq!(a.poll_persist(), None, "NoGain writes nothing");
        (written, txn)
    }

    #[test]
    fn test_seq_block_propose_without_commit_writes_once_per_block() {
        let mut a = swap_a_block(4, DurableRecord::new(G1));
        let mut writes = 0;
        for k in 0..9u32 {
            let (written, txn) = propose_refused(&mut a, u64::from(k) * 10);
            assert_eq!(txn.seq, k, "ids are consecutive within a boot");
            if let Some(r) = written {
                writes += 1;
                assert_eq!(r.seq_reserved, k + 4, "reserved at {k}");
                assert_eq!(k % 4, 0, "a write only when a block is used up");
            }
        }
        assert_eq!(writes, 3, "seqs 0, 4 and 8 each open a block");
    }

    #[test]
    fn test_seq_block_reboot_resumes_past_the_reservation() {
        let mut a = swap_a_block(4, DurableRecord::new(G1));
        let (written, _) = propose_refused(&mut a, 0);
        let durable = written.unwrap();
        // Seq 1 is used in RAM only; a reboot must not hand it out again.
        propose_refused(&mut a, 10);
        let mut a = swap_a_block(4, durable);
        let (written, txn) = propose_refused(&mut a, 20);
        assert_eq!(txn.seq, 4, "the rest of the block is skipped");
        assert_eq!(written.map(|r| r.seq_reserved), Some(8));
    }

    #[test]
    fn test_seq_block_prepare_takes_its_nonce_under_the_reservation() {
        let config = SwapConfig { seq_block: 4, ..CONFIG };
        let mut b = Swap::new(B, config, DurableRecord::new(G0), t(0));
        deliver(&mut b, t(0), A, propose_msg(), POS_B).unwrap();
        let r = persist(&mut b).unwrap();
        let p = r.prepared.unwrap();
        // One write holds both the preparation and the block its nonce is from.
        assert_eq!((p.nonce, r.seq_reserved), (0, 4));
    }

    #[test]
    fn test_seq_block_exhausted_near_u32_max() {
        let record = DurableRecord {
            seq_reserved: u32::MAX - 1,
            ..DurableRecord::new(G1)
        };
        let mut a = swap_a_block(1 << 16, record);
        let (written, txn) = propose_refused(&mut a, 0);
        assert_eq!(txn.seq, u32::MAX - 1);
        assert_eq!(written.map(|r| r.seq_reserved), Some(u32::MAX), "saturates");
        assert_eq!(a.propose(t(10), B, &view(POS_A)), Err(ProposeError::SeqExhausted));
        assert_eq!(a.poll_persist(), None);
    }

    #[test]
    fn test_seq_block_default_reserves_65536_numbers_per_write() {
        // The documented default: one write per 2^16 proposals, as the
        // sealer's epochs.
        let mut a = Swap::new(A, SwapConfig::default(), DurableRecord::new(G1), t(0));
        let (written, _) = propose_refused(&mut a, 0);
        assert_eq!(written.map(|r| r.seq_reserved), Some(1 << 16));
        let (written, txn) = propose_refused(&mut a, 10);
        assert_eq!((written, txn.seq), (None, 1), "the block lasts");
    }

    #[test]
    fn test_event_queue_counts_only_the_events_it_drops() {
        let mut a = swap_a();
        // Three proposals refused, their events not drained: the queue
        // holds EVENT_CAPACITY (2), the third is dropped and counted.
        let mut txns = Vec::new();
        for (k, dropped) in [(0u64, 0), (1, 0), (2, 1)] {
            txns.push(propose_refused(&mut a, k * 10).1);
            assert_eq!(a.counters().dropped, dropped, "after proposal {k}");
        }
        let expected = [
            aborted(txns[0], B, AbortReason::NoGain),
            aborted(txns[1], B, AbortReason::NoGain),
        ];
        assert_eq!(events(&mut a), expected);
    }

    #[test]
    fn test_proposing_no_copy_beyond_the_attempts_when_transmit_comes_first() {
        // At the last copy's deadline the host may drain poll_transmit
        // before it calls handle_timeout: the deadline only gives up, and
        // sends nothing more (CONFIG: 3 attempts).
        let mut a = swap_proposing();
        for at in [100, 300] {
            assert_eq!(sent(&mut a, t(at)), [(B, propose_msg())], "copy at {at} ms");
        }
        assert_eq!(a.poll_timeout(), Some(t(700)));
        assert!(sent(&mut a, t(700)).is_empty(), "three copies were sent");
        a.handle_timeout(t(700));
        assert_eq!(events(&mut a), [aborted(TXN_A, B, AbortReason::NoAnswer)]);
    }

    #[test]
    fn test_resolving_withdraws_only_the_yes_votes_of_its_preparation() {
        // B below its own goal G0: exchanging with A at POS_A does not help.
        const POS_B_AWAY: [f32; 2] = [2.0, -1.0];
        // Three frames of A reach B before it drains poll_transmit (one
        // radio burst). The first copy of TXN_A finds B away: NoGain. The
        // second finds it at POS_B: it prepares and votes Yes. A newer
        // Propose then proves TXN_A aborted (A gave up on it).
        let mut b = swap_b();
        deliver(&mut b, t(0), A, propose_msg(), POS_B_AWAY).unwrap();
        deliver(&mut b, t(1), A, propose_msg(), POS_B).unwrap();
        assert_eq!(b.in_doubt(), Some(TXN_A));
        let txn_1 = TxnId { proposer: A, seq: 1 };
        let newer = Message::Propose {
            txn: txn_1,
            position_m: POS_A,
            goal: G1,
        };
        deliver(&mut b, t(2), A, newer, POS_B_AWAY).unwrap();
        assert_eq!(b.in_doubt(), None);
        persist(&mut b).unwrap();
        // The Yes for the aborted preparation is withdrawn; the NoGain
        // already given for TXN_A still leaves, in order.
        let expected = [
            (A, vote(TXN_A, Vote::NoGain)),
            (A, Message::Ack { txn: TXN_A, nonce: 0 }),
            (A, vote(txn_1, Vote::NoGain)),
        ];
        assert_eq!(sent(&mut b, t(2)), expected);
    }
}
