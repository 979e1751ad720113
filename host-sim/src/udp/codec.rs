//! The datagrams of the UDP transport.
//!
//! Three kinds, each one UDP datagram:
//! - [`Request`], world → robot: start, one tick, one delivery round, shutdown;
//! - [`ToWorld`], robot → world: hello, a failed start, the answer to a request;
//! - [`PeerFrame`], robot → robot: one firmware frame (`protocol::wire`), unchanged,
//!   with the [`Tag`] that lets the receiver handle it in the lockstep's order.
//!
//! Every datagram is [`VERSION`] and then one postcard message. Postcard is not
//! self-describing: append enum variants and fields only at the end, never
//! reorder them, and bump [`VERSION`] on any change. The golden-byte tests at
//! the bottom fail loudly if the format moves.
//!
//! The firmware types (`Output`, `Event`, ...) carry no serde derives (they are
//! `no_std` and the wire format of the MCU is `protocol::wire`), so this module
//! mirrors the fields the host needs and converts both ways without loss: every
//! `f32` travels as its four bytes, so the world sees bit-identical outputs.

use firmware::controller::{Fault, Output};
use firmware::tracking::{ControlTerms, Errors};
use firmware::{LeaderState, Point, Pose, Unicycle, Wheels};
use nalgebra::Vector2;
use protocol::record::DurableRecord;
use protocol::swap::{AbortReason, Event, Role};
use protocol::wire::{MAX_FRAME, TxnId};
use protocol::{GoalId, RobotId};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::fmt;

/// First byte of every datagram of this transport.
pub const VERSION: u8 = 1;

/// Largest datagram either side sends or accepts (the IPv4 UDP payload limit
/// is 65 507 bytes).
pub const MAX_DATAGRAM: usize = 65_000;

/// Names one peer datagram: the instant and delivery round of the lockstep in
/// which its sender produced it, the sender, and the position of the frame in
/// the sender's `poll_transmit` order within that round. Ordered by time first,
/// so the oldest entries of a receive buffer sort first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct Tag {
    /// `now` of the tick, microseconds.
    pub now_us: u64,
    /// Delivery round within the tick (0: the drain after `begin_tick`).
    pub round: u16,
    /// Sending robot.
    pub from: u16,
    /// Index among the sender's frames of that round.
    pub index: u16,
}

/// Robot → robot: one firmware frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PeerFrame {
    /// Which frame of the lockstep this is.
    pub tag: Tag,
    /// The `protocol::wire` frame, at most `MAX_FRAME` bytes.
    pub frame: Vec<u8>,
}

/// World → robot. The robot answers each `seq` exactly once and answers a
/// repeated `seq` (the world resends after a silence) with the same bytes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Request {
    /// Per robot, increasing from 1.
    pub seq: u32,
    /// What to do.
    pub body: Body,
}

/// The requests.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Body {
    /// Boot the agent from `record` and learn the peers' ports.
    Start(Start),
    /// One control tick begins: `begin_tick`, then (if `drain`) delivery round 0's drain.
    Tick(Tick),
    /// A later delivery round of the same tick.
    Round(Round),
    /// Answer with [`ToWorld::Bye`] and exit.
    Shutdown,
}

/// Start-up parameters the world decides.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Start {
    /// UDP port of every robot on 127.0.0.1, indexed by robot id.
    pub ports: Vec<u16>,
    /// The robot's first durable record (its initial goal, P(0)).
    pub record: DurableRecord,
    /// Probability with which the robot's socket drops each outgoing peer datagram.
    pub drop_probability: f64,
    /// Seed of those drops.
    pub drop_seed: u64,
    /// How long to wait for a peer datagram the world says was sent, microseconds.
    pub frame_wait_us: u64,
    /// How long a received peer datagram is kept for a later delivery, microseconds of simulated time.
    pub keep_us: u64,
    /// Fault injection: from this instant on, stop answering (a hung process).
    pub hang_at_us: Option<u64>,
}

/// A tick: what the motion-capture system and the leader broadcast say.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tick {
    /// `now`, microseconds.
    pub now_us: u64,
    /// Own pose [x, y, θ].
    pub pose: [f32; 3],
    /// Leader [x, y, θ, v, ω].
    pub leader: [f32; 5],
    /// Positions of the robots within sensing range, in the order the world
    /// offers them to `Sensors::neighbours` (robot id order).
    pub neighbours: Vec<[f32; 2]>,
    /// Run delivery round 0's drain (false when the exchange is off).
    pub drain: bool,
}

/// A delivery round: handle these frames, in this order, then drain.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Round {
    /// `now`, microseconds (the same as the tick's).
    pub now_us: u64,
    /// Round number within the tick.
    pub round: u16,
    /// Frames to hand to `handle_frame`, in the radio's delivery order.
    pub deliver: Vec<Tag>,
    /// Drain afterwards (false only after the last allowed round).
    pub drain: bool,
}

/// Robot → world.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum ToWorld {
    /// The robot process is up and waits for [`Body::Start`].
    Hello(Hello),
    /// The robot process cannot run; it exits after sending this.
    StartFailed {
        /// Robot id.
        id: u16,
        /// What went wrong, for the person running the world.
        message: String,
    },
    /// The answer to a [`Body::Start`], [`Body::Tick`] or [`Body::Round`].
    Reply(Reply),
    /// The answer to [`Body::Shutdown`].
    Bye {
        /// Robot id.
        id: u16,
        /// The request answered.
        seq: u32,
        /// What the robot's socket did.
        stats: RobotStats,
    },
}

/// First words of a robot process.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Hello {
    /// Robot id.
    pub id: u16,
    /// Hash of the sources the binary was built from ([`super::build_id`]).
    pub build: u64,
    /// Hash of the scenario it loaded ([`super::scenario_fingerprint`]).
    pub scenario: u64,
}

/// What one request made the agent do.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Reply {
    /// Robot id.
    pub id: u16,
    /// The request answered.
    pub seq: u32,
    /// Goal the robot durably owns after the request.
    pub owned_goal: u16,
    /// Frames `handle_frame` rejected.
    pub rejected: u32,
    /// Frames the world listed that never arrived within the wait (lost).
    pub missing: Vec<Tag>,
    /// After each durable write, in order: what the flash reads back.
    pub records: Vec<Option<DurableRecord>>,
    /// Every frame `poll_transmit` produced, in order (copies of what went on the air).
    pub sent: Vec<Sent>,
    /// Every `poll_event`, in order.
    pub events: Vec<WireEvent>,
    /// The wheel command for this tick if no further round reaches the robot
    /// (computed on a copy of the agent, see `udp::robot`).
    pub output: WireOutput,
}

/// One frame the robot sent.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sent {
    /// Receiver.
    pub to: u16,
    /// Its tag.
    pub tag: Tag,
    /// The frame.
    pub frame: Vec<u8>,
    /// False when the injected loss (`--udp-drop`) ate the datagram at the
    /// socket: the lockstep then does not make the receiver wait for it.
    pub on_air: bool,
}

/// Counters of one robot's socket, sent at shutdown.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RobotStats {
    /// Peer datagrams handed to the socket.
    pub peer_sent: u64,
    /// Peer datagrams dropped by the injected loss before the socket.
    pub peer_dropped: u64,
    /// Peer datagrams the socket refused to send.
    pub send_errors: u64,
    /// Peer datagrams received.
    pub peer_received: u64,
    /// Datagrams that did not decode or came from an unknown address.
    pub garbled: u64,
    /// Frames the world listed that never arrived within the wait.
    pub frames_missing: u64,
    /// Received peer datagrams that were never delivered before they expired.
    pub expired_unused: u64,
}

/// [`Role`] on the wire.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum WireRole {
    /// [`Role::Decider`].
    Decider,
    /// [`Role::Participant`].
    Participant,
}

/// [`AbortReason`] on the wire (same variants, same order).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum WireAbortReason {
    /// [`AbortReason::NoGain`].
    NoGain,
    /// [`AbortReason::PeerBusy`].
    PeerBusy,
    /// [`AbortReason::NoAnswer`].
    NoAnswer,
    /// [`AbortReason::Crossed`].
    Crossed,
    /// [`AbortReason::NoLongerHelps`].
    NoLongerHelps,
    /// [`AbortReason::UnknownGoal`].
    UnknownGoal,
    /// [`AbortReason::DeciderAborted`].
    DeciderAborted,
}

/// [`Event`] on the wire.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum WireEvent {
    /// [`Event::Committed`].
    Committed {
        /// The exchange.
        txn: TxnId,
        /// The other robot.
        peer: RobotId,
        /// Goal owned before.
        old_goal: GoalId,
        /// Goal owned now.
        new_goal: GoalId,
        /// Side.
        role: WireRole,
    },
    /// [`Event::Aborted`].
    Aborted {
        /// The exchange.
        txn: TxnId,
        /// The other robot.
        peer: RobotId,
        /// Why.
        reason: WireAbortReason,
    },
}

/// [`Fault`] on the wire.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum WireFault {
    /// [`Fault::NonFinitePose`].
    NonFinitePose,
    /// [`Fault::NonFiniteNeighbour`].
    NonFiniteNeighbour,
    /// [`Fault::NonFiniteReference`].
    NonFiniteReference,
    /// [`Fault::NonFiniteOutput`].
    NonFiniteOutput,
}

/// Every field of the controller's [`Output`], vectors as `[x, y]` and
/// unicycle commands as `[v, ω]`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct WireOutput {
    /// `fault`.
    pub fault: Option<WireFault>,
    /// `frozen`.
    pub frozen: bool,
    /// `goal`.
    pub goal: [f32; 2],
    /// `errors.p`.
    pub error_p: [f32; 2],
    /// `errors.e`.
    pub error_e: [f32; 2],
    /// `errors.e_theta_rad`.
    pub error_theta_rad: f32,
    /// `repulsion_e`.
    pub repulsion_e: [f32; 2],
    /// `correction`.
    pub correction: [f32; 2],
    /// `terms.tracking`.
    pub tracking: [f32; 2],
    /// `terms.repulsion`.
    pub repulsion: [f32; 2],
    /// `terms.total`.
    pub total: [f32; 2],
    /// `command`.
    pub command: [f32; 2],
    /// `wheels_unscaled` [right, left].
    pub wheels_unscaled: [f32; 2],
    /// `scale`.
    pub scale: f32,
    /// `wheels` [right, left].
    pub wheels: [f32; 2],
    /// `applied`.
    pub applied: [f32; 2],
    /// `nearest_neighbour_m`.
    pub nearest_neighbour_m: f32,
}

/// Why bytes are not a datagram of this transport.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CodecError {
    /// No bytes at all.
    Empty,
    /// The first byte is not [`VERSION`]; it is carried.
    WrongVersion(u8),
    /// Postcard could not decode the body, or a field is out of range.
    Malformed,
    /// Bytes were left after the body.
    TrailingBytes,
    /// The message does not fit [`MAX_DATAGRAM`] or the buffer.
    TooLarge,
}

impl fmt::Display for CodecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CodecError::Empty => f.write_str("empty datagram"),
            CodecError::WrongVersion(v) => write!(f, "datagram version {v}, expected {VERSION}"),
            CodecError::Malformed => f.write_str("malformed datagram"),
            CodecError::TrailingBytes => f.write_str("trailing bytes after the message"),
            CodecError::TooLarge => write!(f, "message larger than {MAX_DATAGRAM} bytes"),
        }
    }
}

impl std::error::Error for CodecError {}

/// Encodes `msg` into `buf`; returns the datagram's length.
pub fn encode<T: Serialize>(msg: &T, buf: &mut [u8]) -> Result<usize, CodecError> {
    let limit = buf.len().min(MAX_DATAGRAM);
    let (head, body) = buf[..limit].split_first_mut().ok_or(CodecError::TooLarge)?;
    *head = VERSION;
    let used = postcard::to_slice(msg, body).map_err(|_| CodecError::TooLarge)?.len();
    Ok(used + 1)
}

/// Encodes `msg` into a new vector.
pub fn to_vec<T: Serialize>(msg: &T) -> Result<Vec<u8>, CodecError> {
    let mut buf = vec![0u8; MAX_DATAGRAM];
    let len = encode(msg, &mut buf)?;
    buf.truncate(len);
    Ok(buf)
}

/// Decodes one datagram. Never panics.
pub fn decode<T: DeserializeOwned + Checked>(bytes: &[u8]) -> Result<T, CodecError> {
    let (&version, body) = bytes.split_first().ok_or(CodecError::Empty)?;
    if bytes.len() > MAX_DATAGRAM {
        return Err(CodecError::TooLarge);
    }
    if version != VERSION {
        return Err(CodecError::WrongVersion(version));
    }
    let (msg, rest) = postcard::take_from_bytes::<T>(body).map_err(|_| CodecError::Malformed)?;
    if !rest.is_empty() {
        return Err(CodecError::TrailingBytes);
    }
    if !msg.well_formed() {
        return Err(CodecError::Malformed);
    }
    Ok(msg)
}

/// Checks postcard cannot express: bounds on embedded firmware frames.
pub trait Checked {
    /// True when every field is within its bounds.
    fn well_formed(&self) -> bool;
}

impl Checked for PeerFrame {
    fn well_formed(&self) -> bool {
        self.frame.len() <= MAX_FRAME
    }
}

impl Checked for Request {
    fn well_formed(&self) -> bool {
        match &self.body {
            Body::Start(s) => (0.0..=1.0).contains(&s.drop_probability),
            _ => true,
        }
    }
}

impl Checked for ToWorld {
    fn well_formed(&self) -> bool {
        match self {
            ToWorld::Reply(r) => r.sent.iter().all(|s| s.frame.len() <= MAX_FRAME),
            _ => true,
        }
    }
}

impl From<Role> for WireRole {
    fn from(r: Role) -> Self {
        match r {
            Role::Decider => WireRole::Decider,
            Role::Participant => WireRole::Participant,
        }
    }
}

impl From<WireRole> for Role {
    fn from(r: WireRole) -> Self {
        match r {
            WireRole::Decider => Role::Decider,
            WireRole::Participant => Role::Participant,
        }
    }
}

impl From<AbortReason> for WireAbortReason {
    fn from(r: AbortReason) -> Self {
        match r {
            AbortReason::NoGain => WireAbortReason::NoGain,
            AbortReason::PeerBusy => WireAbortReason::PeerBusy,
            AbortReason::NoAnswer => WireAbortReason::NoAnswer,
            AbortReason::Crossed => WireAbortReason::Crossed,
            AbortReason::NoLongerHelps => WireAbortReason::NoLongerHelps,
            AbortReason::UnknownGoal => WireAbortReason::UnknownGoal,
            AbortReason::DeciderAborted => WireAbortReason::DeciderAborted,
        }
    }
}

impl From<WireAbortReason> for AbortReason {
    fn from(r: WireAbortReason) -> Self {
        match r {
            WireAbortReason::NoGain => AbortReason::NoGain,
            WireAbortReason::PeerBusy => AbortReason::PeerBusy,
            WireAbortReason::NoAnswer => AbortReason::NoAnswer,
            WireAbortReason::Crossed => AbortReason::Crossed,
            WireAbortReason::NoLongerHelps => AbortReason::NoLongerHelps,
            WireAbortReason::UnknownGoal => AbortReason::UnknownGoal,
            WireAbortReason::DeciderAborted => AbortReason::DeciderAborted,
        }
    }
}

impl From<Event> for WireEvent {
    fn from(e: Event) -> Self {
        match e {
            Event::Committed {
                txn,
                peer,
                old_goal,
                new_goal,
                role,
            } => WireEvent::Committed {
                txn,
                peer,
                old_goal,
                new_goal,
                role: role.into(),
            },
            Event::Aborted { txn, peer, reason } => WireEvent::Aborted {
                txn,
                peer,
                reason: reason.into(),
            },
        }
    }
}

impl From<WireEvent> for Event {
    fn from(e: WireEvent) -> Self {
        match e {
            WireEvent::Committed {
                txn,
                peer,
                old_goal,
                new_goal,
                role,
            } => Event::Committed {
                txn,
                peer,
                old_goal,
                new_goal,
                role: role.into(),
            },
            WireEvent::Aborted { txn, peer, reason } => Event::Aborted {
                txn,
                peer,
                reason: reason.into(),
            },
        }
    }
}

impl From<Fault> for WireFault {
    fn from(f: Fault) -> Self {
        match f {
            Fault::NonFinitePose => WireFault::NonFinitePose,
            Fault::NonFiniteNeighbour => WireFault::NonFiniteNeighbour,
            Fault::NonFiniteReference => WireFault::NonFiniteReference,
            Fault::NonFiniteOutput => WireFault::NonFiniteOutput,
        }
    }
}

impl From<WireFault> for Fault {
    fn from(f: WireFault) -> Self {
        match f {
            WireFault::NonFinitePose => Fault::NonFinitePose,
            WireFault::NonFiniteNeighbour => Fault::NonFiniteNeighbour,
            WireFault::NonFiniteReference => Fault::NonFiniteReference,
            WireFault::NonFiniteOutput => Fault::NonFiniteOutput,
        }
    }
}

fn v2(v: Vector2<f32>) -> [f32; 2] {
    [v.x, v.y]
}

fn uni(u: Unicycle) -> [f32; 2] {
    [u.v_mps, u.omega_radps]
}

fn to_uni(a: [f32; 2]) -> Unicycle {
    Unicycle {
        v_mps: a[0],
        omega_radps: a[1],
    }
}

fn wheels(w: Wheels) -> [f32; 2] {
    [w.right_radps, w.left_radps]
}

fn to_wheels(a: [f32; 2]) -> Wheels {
    Wheels {
        right_radps: a[0],
        left_radps: a[1],
    }
}

impl From<&Output> for WireOutput {
    fn from(o: &Output) -> Self {
        WireOutput {
            fault: o.fault.map(Into::into),
            frozen: o.frozen,
            goal: [o.goal.x_m, o.goal.y_m],
            error_p: v2(o.errors.p),
            error_e: v2(o.errors.e),
            error_theta_rad: o.errors.e_theta_rad,
            repulsion_e: v2(o.repulsion_e),
            correction: v2(o.correction),
            tracking: uni(o.terms.tracking),
            repulsion: uni(o.terms.repulsion),
            total: uni(o.terms.total),
            command: uni(o.command),
            wheels_unscaled: wheels(o.wheels_unscaled),
            scale: o.scale,
            wheels: wheels(o.wheels),
            applied: uni(o.applied),
            nearest_neighbour_m: o.nearest_neighbour_m,
        }
    }
}

impl From<&WireOutput> for Output {
    fn from(w: &WireOutput) -> Self {
        Output {
            fault: w.fault.map(Into::into),
            frozen: w.frozen,
            goal: Point {
                x_m: w.goal[0],
                y_m: w.goal[1],
            },
            errors: Errors {
                p: Vector2::new(w.error_p[0], w.error_p[1]),
                e: Vector2::new(w.error_e[0], w.error_e[1]),
                e_theta_rad: w.error_theta_rad,
            },
            repulsion_e: Vector2::new(w.repulsion_e[0], w.repulsion_e[1]),
            correction: Vector2::new(w.correction[0], w.correction[1]),
            terms: ControlTerms {
                tracking: to_uni(w.tracking),
                repulsion: to_uni(w.repulsion),
                total: to_uni(w.total),
            },
            command: to_uni(w.command),
            wheels_unscaled: to_wheels(w.wheels_unscaled),
            scale: w.scale,
            wheels: to_wheels(w.wheels),
            applied: to_uni(w.applied),
            nearest_neighbour_m: w.nearest_neighbour_m,
        }
    }
}

/// A pose on the wire.
pub fn pose_to_wire(p: &Pose) -> [f32; 3] {
    [p.x_m, p.y_m, p.theta_rad]
}

/// A pose off the wire.
pub fn pose_from_wire(a: [f32; 3]) -> Pose {
    Pose {
        x_m: a[0],
        y_m: a[1],
        theta_rad: a[2],
    }
}

/// The leader on the wire.
pub fn leader_to_wire(l: &LeaderState) -> [f32; 5] {
    [l.x_m, l.y_m, l.theta_rad, l.v_mps, l.omega_radps]
}

/// The leader off the wire.
pub fn leader_from_wire(a: [f32; 5]) -> LeaderState {
    LeaderState {
        x_m: a[0],
        y_m: a[1],
        theta_rad: a[2],
        v_mps: a[3],
        omega_radps: a[4],
    }
}
