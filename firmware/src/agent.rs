//! The robot agent: the controller plus the goal-exchange protocol.
//!
//! The agent holds its own goal index (its column of the paper's permutation
//! matrix P, eq. 30, kept locally by each robot; no global permutation exists
//! anywhere) and hands the controller the goal it *durably* owns. While it is
//! in doubt about an exchange it keeps tracking that last durably owned goal.
//!
//! # Exchange schedule
//!
//! Every `period` (default 0.1 s) an idle robot may propose one exchange.
//! Robots know each other's addresses in advance (Section 7: "robots need to
//! know the network addresses of other robots"); whom to ask is
//! [`Schedule::partners`]:
//!
//! * [`Partners::Gain`] (the default of the simulator's scenarios): every
//!   robot broadcasts a **beacon** (its position and owned goal, 41 bytes,
//!   authenticated: `protocol::auth`) every `beacon_period` and at once when
//!   its goal changes. A robot keeps the [`CANDIDATES`] peers heard most
//!   worth asking: those of which it is the pair's designated proposer
//!   ([`proposes_to`], so two robots never ask each other at once), ranked
//!   by the gain of eq. (40) ([`protocol::criterion::gain`]) between what
//!   they said and where it is now. Each period it proposes to the best one
//!   whose gain exceeds `min_gain` and that it has not asked since its last
//!   beacon, and to no one otherwise. A stale beacon costs at most a NoGain
//!   abort: the responder and the decider evaluate σ afresh at their
//!   instants (Section 9), so safety never rests on a beacon.
//! * [`Partners::Random`] (the first design): one partner drawn uniformly
//!   at random from the other robots of the roster (ids `0..roster`), every
//!   period, beacons off. A partner out of radio range simply never
//!   answers, and that attempt aborts after the protocol's retransmissions.
//!
//! ## Beacons that change nothing
//!
//! In a dense swarm a robot hears a hundred beacons a second, and checking a
//! beacon's tag is most of what one costs. Most change nothing: half come
//! from peers this robot does not propose to, and of the rest most rank below
//! every candidate it keeps. So a beacon is opened only if it could change
//! something: the link's table ([`protocol::auth::Opener::peek_beacon`]: a
//! peer's first salt, a free window) or the candidates (a kept peer's fresh
//! word, a free slot, a better gain than the worst). Any other is dropped
//! unverified ([`RxError::Unheeded`]). Its unverified body serves only to
//! find that it changes nothing, so a forged beacon can at most be dropped,
//! never heeded, and the robot ends in the state that opening it would have
//! left (only the link's counters differ).
//!
//! With [`Schedule::start_quiet`] set, a robot stands still after boot,
//! trading, until its goal has not changed for that long ([`Robot::holding`])
//! or a neighbour comes inside R, so that a slow radio's exchange settles
//! before the robots commit to paths.
//!
//! The first attempt and the first beacon are offset by a random fraction of
//! their periods so that robots do not all act in the same tick. The random
//! draws come from a small xorshift generator seeded from the robot id, a
//! swarm seed and (for the beacons) the boot's entropy; it is part of the
//! agent, not of the protocol state machine, which has no randomness.
//!
//! # Call order, each control period
//!
//! 1. [`Robot::begin_tick`] with the time, own pose and the leader: timeouts and
//!    the scheduled proposal.
//! 2. Exchange frames: [`Robot::handle_frame`] for each received frame; then
//!    [`Robot::drain`]: [`Robot::poll_persist`] (write to flash, then
//!    [`Robot::handle_persisted`]), then [`Robot::poll_transmit`] and
//!    [`Robot::poll_event`], each loop bounded.
//! 3. [`Robot::control`] with the sensors: the controller tracks the owned goal.
//!
//! # Frames on the air are authenticated
//!
//! Section 9 assumes the robots' links are encrypted; the agent makes that
//! assumption true. Every frame it sends is sealed by [`protocol::auth::Sealer`]
//! (ChaCha20-Poly1305 under the swarm's key, a per-sender counter that never
//! repeats) and every frame it receives is opened by [`protocol::auth::Opener`]
//! (tag under this robot's current salt, swarm, receiver, known sender,
//! per-peer replay window) before [`Swap`] sees a byte of it, so the radio
//! carries `protocol::auth` envelopes, never plaintext. `Swap` itself is
//! unchanged: it only ever handles plaintext a swarm member sent, at most
//! once. The key comes from the robot's configuration ([`SwarmKey::new`]);
//! no key is compiled into the firmware. The link has one durable record of
//! its own besides the swap record (the sealer's epoch, written once per
//! boot), and [`Robot::poll_persist`] hands out both as a [`Persist`].
//! Replay windows live in RAM: every boot draws a new salt from
//! [`BootRecords::entropy`], under which no frame sealed earlier verifies,
//! however old the flash it booted from.

use crate::controller::{Controller, Output};
use crate::params::{ControlParams, ParamError, Platform};
use crate::types::{LeaderState, Point, Pose, Reference, Sensors, Unicycle, Wheels};
use heapless::Vec;
use protocol::auth::{
    AuthCounters, BEACON_BODY_LEN, BeaconVerdict, MAX_PLAINTEXT, MAX_SEALED, OpenError, Opener, SEALER_RECORD_LEN,
    SealCounters, Sealer, SealerRecord,
};
use protocol::record::{DurableRecord, RECORD_MAX};
use protocol::swap::{AbortReason, Event, FrameError, GoalPositions, Swap, SwapConfig, View};
use protocol::wire::{EncodeError, MAX_FRAME};
use protocol::{Duration, GoalId, Instant, RobotId};

/// The formation: the displacement d_m of every goal from the leader (eq. 29),
/// shared by all robots. Either a table of up to `GOALS` displacements (any
/// shape; the paper's circle, eq. 2) or a grid given by three numbers, which
/// costs the same few bytes for 10 000 goals as for 4: a robot's memory does
/// not grow with the swarm.
#[derive(Clone, Debug)]
pub struct Formation<const GOALS: usize> {
    shape: Shape<GOALS>,
}

#[derive(Clone, Debug)]
enum Shape<const GOALS: usize> {
    Table(Vec<Point, GOALS>),
    Grid(Grid),
}

/// `count` goals in rows of `columns`, `spacing_m` apart, centred on the
/// leader: goal m is in column m mod columns and row ⌊m / columns⌋ (x along
/// the columns, y along the rows; the last row may be short).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Grid {
    count: u16,
    columns: u16,
    /// From `count` and `columns` ([`Grid::rows_of`]), kept: every goal
    /// position needs it.
    rows: u16,
    spacing_m: f32,
}

/// Largest displacement a goal may have, m: positions are f32 on the robot,
/// whose step at 10 km is about 1 mm.
pub const FORMATION_EXTENT_MAX_M: f32 = 10_000.0;

impl Grid {
    /// Rows of `count` goals in rows of `columns`, the last perhaps short (0
    /// for no column, which `grid` refuses; checked division keeps a panic
    /// out of the image all the same).
    fn rows_of(count: u16, columns: u16) -> u16 {
        let full = count.checked_div(columns).unwrap_or(0);
        let short = count.checked_rem(columns).unwrap_or(0);
        full.saturating_add(u16::from(short != 0))
    }

    /// Eq. (29)'s d_m for this shape.
    fn displacement(&self, m: u16) -> Option<Point> {
        if m >= self.count {
            return None;
        }
        let (col, row) = (m.checked_rem(self.columns)?, m.checked_div(self.columns)?);
        let centre = |i: u16, n: u16| (f32::from(i) - f32::from(n.saturating_sub(1)) * 0.5) * self.spacing_m;
        Some(Point {
            x_m: centre(col, self.columns),
            y_m: centre(row, self.rows),
        })
    }
}

/// Why a formation or agent cannot be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AgentError {
    /// More goals than the compile-time capacity.
    TooManyGoals,
    /// A displacement is not finite.
    NonFiniteGoal,
    /// The durable record names a goal outside the formation.
    GoalOutOfRange,
    /// The roster is empty or smaller than the formation.
    BadRoster,
    /// A controller parameter is invalid.
    Param(ParamError),
    /// A grid formation with no goal or no column, or wider than
    /// [`FORMATION_EXTENT_MAX_M`].
    BadShape,
}

impl core::fmt::Display for AgentError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            AgentError::TooManyGoals => f.write_str("more goals than the formation capacity"),
            AgentError::NonFiniteGoal => f.write_str("a goal displacement is not finite"),
            AgentError::GoalOutOfRange => f.write_str("the durable record names a goal outside the formation"),
            AgentError::BadRoster => f.write_str("the roster must list at least one robot"),
            AgentError::Param(e) => write!(f, "{e}"),
            AgentError::BadShape => f.write_str("a grid formation needs goals, columns, and an extent within 10 km"),
        }
    }
}

/// The message of a wrapped [`ParamError`] is part of `Display`, so `source`
/// is left at `None` (a reporter would otherwise print it twice).
impl core::error::Error for AgentError {}

impl<const GOALS: usize> Formation<GOALS> {
    /// A formation from goal displacements.
    pub fn new(displacements: &[Point]) -> Result<Self, AgentError> {
        Self::from_points(displacements.iter().copied())
    }

    /// A formation from goal displacements produced one by one (for example
    /// decoded from bytes), without a slice of them in memory first.
    pub fn from_points(displacements: impl IntoIterator<Item = Point>) -> Result<Self, AgentError> {
        let mut v = Vec::new();
        for d in displacements {
            if !d.is_finite() {
                return Err(AgentError::NonFiniteGoal);
            }
            v.push(d).map_err(|_| AgentError::TooManyGoals)?;
        }
        Ok(Formation { shape: Shape::Table(v) })
    }

    /// `count` goals on a grid of `columns` columns, `spacing_m` apart,
    /// centred on the leader (goal m: column m mod columns, row
    /// ⌊m / columns⌋). Any count up to 65 535, in a few bytes. Refused:
    /// no goal or no column, a spacing that is not finite and positive, or
    /// a goal farther than [`FORMATION_EXTENT_MAX_M`] on either axis.
    pub fn grid(count: u16, columns: u16, spacing_m: f32) -> Result<Self, AgentError> {
        if count == 0 || columns == 0 {
            return Err(AgentError::BadShape);
        }
        if !(spacing_m.is_finite() && spacing_m > 0.0) {
            return Err(AgentError::NonFiniteGoal);
        }
        let columns = columns.min(count);
        let grid = Grid {
            count,
            columns,
            rows: Grid::rows_of(count, columns),
            spacing_m,
        };
        // The corner goals are the farthest: goal 0 and the last of row 0.
        let far = grid.rows.max(grid.columns);
        if f32::from(far) * spacing_m * 0.5 > FORMATION_EXTENT_MAX_M {
            return Err(AgentError::BadShape);
        }
        Ok(Formation {
            shape: Shape::Grid(grid),
        })
    }

    /// Number of goals.
    pub fn len(&self) -> usize {
        match &self.shape {
            Shape::Table(v) => v.len(),
            Shape::Grid(g) => usize::from(g.count),
        }
    }

    /// True when there is no goal.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Displacement d_m of goal m (eq. 29); `None` for a goal outside the formation.
    pub fn displacement(&self, goal: GoalId) -> Option<Point> {
        match &self.shape {
            Shape::Table(v) => v.get(goal.index()).copied(),
            Shape::Grid(g) => g.displacement(goal.0),
        }
    }
}

/// Goal positions at one instant: eq. (29), x̄_md = x_l + d_mx, ȳ_md = y_l + d_my,
/// with the live leader (a goal's position does not depend on who owns it or on
/// anyone's freeze).
struct GoalsAt<'a, const GOALS: usize> {
    formation: &'a Formation<GOALS>,
    leader: LeaderState,
}

impl<const GOALS: usize> GoalPositions for GoalsAt<'_, GOALS> {
    fn goal_position_m(&self, goal: GoalId) -> Option<[f32; 2]> {
        let d = self.formation.displacement(goal)?;
        Some([self.leader.x_m + d.x_m, self.leader.y_m + d.y_m])
    }
}

carried! {
    /// When and with whom a robot proposes exchanges.
    #[derive(Clone, Copy, Debug, PartialEq)]
    pub struct Schedule {
        /// Propose at all (false in the paper's Simulation 1).
        pub enabled: bool,
        /// At most one attempt per period when idle.
        pub period: Duration,
        /// Robot ids are `0..roster`.
        pub roster: u16,
        /// Seed of the partner draws, shared by the swarm (each robot mixes in its id).
        pub seed: u32,
        /// Whom to propose to.
        pub partners: Partners,
        /// The start-up hold: after boot the robot stands still (wheels at
        /// zero, the exchange running) until it has committed no exchange
        /// for this long, so that the goals are traded before the robots
        /// commit to paths, not while they drive ([`Robot::holding`]).
        /// `Duration::ZERO`: no hold, the paper's concurrent exchange.
        pub start_quiet: Duration,
        /// The hold ends this long after boot at the latest, however busy
        /// the exchange still is.
        pub start_hold_max: Duration,
    }

    /// How a robot chooses the partner of its next proposal (module documentation).
    #[derive(Clone, Copy, Debug, PartialEq)]
    pub enum Partners {
        /// Uniformly at random from the roster; no beacons.
        Random,
        /// The best candidate heard in beacons, by the gain of eq. (40).
        Gain(GainSchedule),
    }

    /// The beacons and the threshold of [`Partners::Gain`].
    #[derive(Clone, Copy, Debug, PartialEq)]
    pub struct GainSchedule {
        /// Between two beacons of this robot (one more whenever its goal changes).
        pub beacon_period: Duration,
        /// A candidate heard longer ago than this is not asked.
        pub max_age: Duration,
        /// Propose only for an estimated gain of eq. (40) above this, in mⁿ
        /// (m² for the paper's n = 2). It absorbs how far robots move between
        /// a beacon and the proposal.
        pub min_gain: f32,
        /// The longest time between two periodic beacons of a settled robot.
        /// After each periodic beacon sent within `settled_m` of its goal
        /// point, its goal unchanged, the next one waits twice as long as the
        /// last, up to this; any other beacon resets the interval to
        /// `beacon_period` (Trickle's rule, RFC 6206: talk while things
        /// change, go quiet while they hold). Equal to `beacon_period`: one
        /// beacon a period, always.
        pub beacon_period_max: Duration,
        /// How near its goal point a robot must be for its beacons to slow
        /// down, in m.
        pub settled_m: f32,
        /// Backoff after contention, on a shared channel: when this robot's own
        /// attempt ends with the peer busy, no answer or crossed proposals, its
        /// next proposal waits a random time between half and all of a backoff
        /// that doubles with each such attempt in a row (from one `period`),
        /// up to this; a commit or a NoGain (no contention) clears it.
        /// `Duration::ZERO`: no backoff, one attempt a period.
        pub backoff_max: Duration,
    }
}

impl GainSchedule {
    /// Beacons every second, candidates up to 2.5 s old, any positive
    /// gain, no backoff: the paper's radio, with room for every frame.
    pub const DEFAULT: GainSchedule = GainSchedule {
        beacon_period: Duration::from_millis(1000),
        max_age: Duration::from_millis(2500),
        min_gain: 0.0,
        beacon_period_max: Duration::from_millis(1000),
        settled_m: 0.0,
        backoff_max: Duration::ZERO,
    };
}

/// Candidates a robot keeps from the beacons it hears ([`Partners::Gain`]):
/// the memory is this, not the roster.
pub const CANDIDATES: usize = 8;

/// Peers whose link state (replay window, learned salt) a robot holds at
/// once, by default: more than the 47 peers of the paper's 48-robot swarm,
/// so the paper's runs never give one up, and more than the about 140 robots
/// a 10 m radio reaches in a grid 1.5 m apart (`scenarios/grid-10k.toml`).
/// Beyond it the link gives up the least recently used window, rotating its
/// session first when every window holds a floor (`protocol::auth`, "A
/// bounded table of peers"). That costs the exchange dearly: with 64
/// windows a still grid of 400 robots that all hear each other formed in
/// 20.0 s, and one of 1000 robots with a 20 m range never did in 30 s;
/// with 256, in 10.6 s and 11.2 s (docs/choices.md). 24 bytes each.
pub const LINK_PEERS: usize = 256;

/// Whether `me` is the one of the pair {me, peer} that proposes: the lower id
/// when the ids' sum is even, the higher when it is odd, so that every robot
/// proposes to about half its peers and two robots never propose to each
/// other from the same beacons (which would abort both as crossed).
pub fn proposes_to(me: RobotId, peer: RobotId) -> bool {
    let even = (me.0 as u32 + peer.0 as u32).is_multiple_of(2);
    me != peer && ((me.0 < peer.0) == even)
}

/// Where a word heard from a peer goes in the candidates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Slot {
    /// The peer is kept at this index: the fresher word replaces the older.
    Kept(usize),
    /// A free slot.
    Free,
    /// The table is full and this index holds the stalest or least promising.
    Replaces(usize),
}

/// What a beacon said about one peer, and whether it was asked since.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Candidate {
    peer: RobotId,
    goal: GoalId,
    /// The goal's displacement d (eq. 29), worked out once when heard.
    goal_d: Point,
    position_m: [f32; 2],
    heard_at: Instant,
    asked: bool,
}

/// The least promising candidate of a full table and its score, as
/// [`Robot::candidate_slot`] last found them, and what the scores were
/// worked out from: good while all of that is unchanged. A large swarm
/// hears many beacons a tick; each then costs one gain, not one per
/// candidate.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Worst {
    of: WorstOf,
    k: usize,
    score: f32,
}

/// Everything a candidate's score depends on but the table itself (any
/// change to the table drops [`Worst`]): the time (staleness), this robot's
/// goal position and position, and the leader's position (the candidates'
/// goal positions), as bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct WorstOf {
    now: Instant,
    mine: Option<[u32; 2]>,
    position: [u32; 2],
    leader: [u32; 2],
}

fn bits([x, y]: [f32; 2]) -> [u32; 2] {
    [x.to_bits(), y.to_bits()]
}

/// A beacon's body (`protocol::auth::BEACON_BODY_LEN` bytes): the sender's
/// position (x, y as f32 LE, metres) and owned goal (u16 LE).
fn beacon_body(position_m: [f32; 2], goal: GoalId) -> [u8; BEACON_BODY_LEN] {
    let mut b = [0u8; BEACON_BODY_LEN];
    let [x0, x1, x2, x3] = position_m[0].to_le_bytes();
    let [y0, y1, y2, y3] = position_m[1].to_le_bytes();
    let [g0, g1] = goal.0.to_le_bytes();
    b.copy_from_slice(&[x0, x1, x2, x3, y0, y1, y2, y3, g0, g1]);
    b
}

fn parse_beacon(b: &[u8; BEACON_BODY_LEN]) -> ([f32; 2], GoalId) {
    let [x0, x1, x2, x3, y0, y1, y2, y3, g0, g1] = *b;
    (
        [
            f32::from_le_bytes([x0, x1, x2, x3]),
            f32::from_le_bytes([y0, y1, y2, y3]),
        ],
        GoalId(u16::from_le_bytes([g0, g1])),
    )
}

carried! {
    /// The swarm's identity and shared 256-bit key, from configuration: what
    /// [`Robot::new`] hands the link's [`Sealer`] and [`Opener`]. No key is
    /// compiled into the firmware, and `Debug` never prints it.
    #[derive(Clone, Copy, PartialEq, Eq)]
    pub struct SwarmKey {
        swarm_id: u16,
        key: [u8; 32],
    }
}

impl SwarmKey {
    /// The key of swarm `swarm_id`. Robots of one swarm share both; a frame
    /// of another swarm is dropped before any cryptography.
    pub const fn new(swarm_id: u16, key: [u8; 32]) -> Self {
        SwarmKey { swarm_id, key }
    }

    /// The swarm id carried in every frame header.
    pub fn swarm_id(&self) -> u16 {
        self.swarm_id
    }

    /// The key bytes (for the sealer and opener; never logged).
    pub fn key(&self) -> &[u8; 32] {
        &self.key
    }
}

impl core::fmt::Debug for SwarmKey {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        // The key is a secret: only its swarm is shown.
        f.debug_struct("SwarmKey")
            .field("swarm_id", &self.swarm_id)
            .field("key", &"<redacted>")
            .finish()
    }
}

carried! {
    /// Everything a robot boots from: the records it reads back from flash, and
    /// the fresh randomness of this boot.
    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    pub struct BootRecords {
        /// The goal exchange's record (owned goal, transaction state).
        pub swap: DurableRecord,
        /// The authenticated link's counter reservation (its epoch).
        pub sealer: SealerRecord,
        /// Not from flash: 64 bits drawn at this boot from the MCU's hardware
        /// RNG (the host draws them from the run's seed and the boot's number).
        /// They salt the link's nonces and bind the frames sent to this robot,
        /// so that a wiped or restored flash, which sets the records back, can
        /// neither repeat a nonce nor let an old frame in (`protocol::auth`).
        /// Never store it: a value read back from flash may be old.
        pub entropy: u64,
    }
}

impl BootRecords {
    /// The records of a robot that never ran: it owns `goal`; `entropy` is
    /// this boot's randomness.
    pub fn fresh(goal: GoalId, entropy: u64) -> Self {
        BootRecords {
            swap: DurableRecord::new(goal),
            sealer: SealerRecord::FRESH,
            entropy,
        }
    }
}

carried! {
    /// Which durable record a [`Persist`] is, so the host keeps each in its own
    /// storage (each is replaced whole by its next write).
    #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
    pub enum RecordKind {
        /// [`DurableRecord`].
        Swap,
        /// [`SealerRecord`].
        Sealer,
    }

    /// A record to write to flash; report it with [`Robot::handle_persisted`]
    /// and its [`PersistToken`] once it is durable.
    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    pub enum Persist {
        /// The goal exchange's record.
        Swap(DurableRecord),
        /// The sealer's counter reservation.
        Sealer(SealerRecord),
    }
}

/// Largest encoded [`Persist`].
pub const PERSIST_MAX: usize = if RECORD_MAX > SEALER_RECORD_LEN {
    RECORD_MAX
} else {
    SEALER_RECORD_LEN
};

impl Persist {
    /// The record's encoding (the bytes flash must hold; each kind carries
    /// its own version byte and CRC-32) into `buf` (use a `[u8; PERSIST_MAX]`);
    /// returns the length.
    pub fn encode(&self, buf: &mut [u8]) -> Result<usize, EncodeError> {
        match self {
            Persist::Swap(r) => r.encode(buf),
            Persist::Sealer(r) => r.encode(buf),
        }
    }

    /// Which record this is.
    pub fn kind(&self) -> RecordKind {
        match self {
            Persist::Swap(_) => RecordKind::Swap,
            Persist::Sealer(_) => RecordKind::Sealer,
        }
    }
}

carried! {
    /// Names one handed-out record for [`Robot::handle_persisted`].
    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    pub struct PersistToken {
        /// Which record.
        pub kind: RecordKind,
        /// The token of that record's state machine.
        pub token: u32,
    }
}

/// Bound on the records one [`Robot::drain`] persists. Each durable write
/// releases at most one further record per state machine (swap, sealer), so a
/// drain persists two or three at most; the bound only caps a misbehaving agent.
pub const DRAIN_MAX_PERSISTS: usize = 8;
/// Bound on the frames one [`Robot::drain`] transmits: notices (at most one
/// per peer) plus the protocol's handful of queued frames fit easily.
pub const DRAIN_MAX_FRAMES: usize = 256;
/// Bound on the events one [`Robot::drain`] releases (the protocol queues two).
pub const DRAIN_MAX_EVENTS: usize = 16;

/// What the caller does with a drain's outputs.
pub trait DrainIo {
    /// Makes `record` durable. `Durable`: the write completed and the robot goes on (the drain then calls `handle_persisted`). `Crashed`: power was lost during or right after the write; the drain stops at once, before anything that depends on the record is sent.
    fn persist(&mut self, record: &Persist) -> PersistOutcome;
    /// Puts one sealed frame on the air.
    fn transmit(&mut self, to: RobotId, frame: &[u8]);
    /// One protocol event.
    fn event(&mut self, event: Event);
}

/// How a [`DrainIo::persist`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PersistOutcome {
    /// The write completed; the robot learns so (`handle_persisted`).
    Durable,
    /// Power was lost during or right after the write: the robot never learns
    /// whether it completed, and the caller reboots it from flash.
    Crashed,
}

/// What one [`Robot::drain`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Drained {
    /// Something was persisted (or a persist crashed), sent, or released.
    pub did_work: bool,
    /// A persist returned [`PersistOutcome::Crashed`]; the drain stopped there.
    pub crashed: bool,
    /// A loop stopped at its `DRAIN_MAX_*` bound; what is left waits, queued,
    /// for the next drain.
    pub bound_hit: bool,
}

/// Why a received frame changed nothing but a counter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RxError {
    /// The link refused it: malformed, another swarm, forged or tampered,
    /// replayed, unknown sender, ... (counted in [`Robot::auth_counters`]).
    Auth(OpenError),
    /// Authentic, but the protocol refused its plaintext.
    Frame(FrameError),
    /// An authentic beacon with a position that is not finite or a goal
    /// outside the formation: ignored.
    Beacon,
    /// A beacon that would have changed nothing, dropped without checking
    /// its tag (module doc, "Beacons that change nothing"). Not the
    /// sender's fault: whether it was authentic is not known. It leaves a
    /// [`Robot::drain`] nothing new: a host may skip draining a robot that
    /// heard only these since its last drain found nothing.
    Unheeded,
}

impl core::fmt::Display for RxError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            RxError::Auth(e) => write!(f, "link: {e}"),
            RxError::Frame(e) => write!(f, "protocol: {e}"),
            RxError::Beacon => f.write_str("beacon: position not finite or goal outside the formation"),
            RxError::Unheeded => f.write_str("beacon: would change nothing, left unverified"),
        }
    }
}

/// The wrapped error's message is part of `Display`, so `source` is left at
/// `None` (a reporter would otherwise print it twice).
impl core::error::Error for RxError {}

/// One robot: controller, protocol, authenticated link, formation and schedule.
#[derive(Clone, Debug)]
pub struct Robot<const GOALS: usize, const PEERS: usize = LINK_PEERS> {
    id: RobotId,
    controller: Controller,
    swap: Swap,
    sealer: Sealer,
    opener: Opener<PEERS>,
    /// Frames the protocol produced that could not be sealed (lost; the
    /// protocol retransmits).
    seal_failures: u32,
    formation: Formation<GOALS>,
    schedule: Schedule,
    swap_config: SwapConfig,
    next_attempt: Instant,
    rng: u32,
    /// Peers worth asking, from their beacons ([`Partners::Gain`]).
    candidates: Vec<Candidate, CANDIDATES>,
    /// The full table's least promising candidate, while it holds ([`Worst`]).
    worst: Option<Worst>,
    /// When the next periodic beacon is due.
    next_beacon: Instant,
    /// The goal the last beacon announced (`None`: none sent this boot).
    beaconed_goal: Option<GoalId>,
    /// A beacon waits for `poll_transmit`.
    beacon_due: bool,
    /// From the last periodic beacon to the next ([`GainSchedule::beacon_period_max`]).
    beacon_interval: Duration,
    /// The wait added to the next proposal after contention
    /// ([`GainSchedule::backoff_max`]); zero when there was none.
    backoff: Duration,
    /// The latest pose and leader, used to evaluate σ when frames arrive.
    position_m: [f32; 2],
    leader: LeaderState,
    /// This boot's start, the last time the owned goal changed (a commit)
    /// and the goal then, for the start-up hold ([`Schedule::start_quiet`]).
    booted_at: Instant,
    last_commit: Instant,
    hold_goal: GoalId,
    /// The start-up hold is over for this boot.
    moving: bool,
}

impl<const GOALS: usize, const PEERS: usize> Robot<GOALS, PEERS> {
    /// Boots a robot from its durable records (a fresh robot:
    /// [`BootRecords::fresh`]) with the swarm key of its configuration.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        id: RobotId,
        params: ControlParams,
        platform: Platform,
        formation: Formation<GOALS>,
        schedule: Schedule,
        swap_config: SwapConfig,
        key: &SwarmKey,
        records: BootRecords,
        now: Instant,
    ) -> Result<Self, AgentError> {
        let controller = Controller::new(params, platform).map_err(AgentError::Param)?;
        let BootRecords {
            swap: record,
            sealer,
            entropy,
        } = records;
        if record.goal.index() >= formation.len() {
            return Err(AgentError::GoalOutOfRange);
        }
        if schedule.roster == 0 {
            return Err(AgentError::BadRoster);
        }
        let (rng, first_attempt) = first_draw(id, &schedule, now);
        let next_beacon = first_beacon(id, &schedule, entropy, now);
        Ok(Robot {
            id,
            controller,
            swap: Swap::new(id, swap_config, record, now),
            sealer: Sealer::new(key.swarm_id(), id, key.key(), sealer, entropy),
            // Every other id of the roster is a peer; PEERS of them hold a
            // window at a time.
            opener: Opener::new(key.swarm_id(), id, key.key(), schedule.roster),
            seal_failures: 0,
            formation,
            schedule,
            next_attempt: first_attempt,
            swap_config,
            rng,
            candidates: Vec::new(),
            worst: None,
            next_beacon,
            beaconed_goal: None,
            beacon_due: false,
            beacon_interval: beacon_period(&schedule),
            backoff: Duration::ZERO,
            position_m: [f32::NAN, f32::NAN],
            leader: LeaderState::default(),
            booted_at: now,
            last_commit: now,
            hold_goal: record.goal,
            moving: false,
        })
    }

    /// Boots this robot again from its durable records, in place, as a
    /// reset does: everything but the configuration (and flash) is lost.
    /// The same as building it anew with [`Robot::new`], without a second
    /// agent on the stack.
    pub fn reboot(&mut self, records: BootRecords, now: Instant) -> Result<(), AgentError> {
        if records.swap.goal.index() >= self.formation.len() {
            return Err(AgentError::GoalOutOfRange);
        }
        self.controller.reset();
        self.swap = Swap::new(self.id, self.swap_config, records.swap, now);
        self.sealer.restart(records.sealer, records.entropy);
        self.opener.reset();
        self.seal_failures = 0;
        (self.rng, self.next_attempt) = first_draw(self.id, &self.schedule, now);
        self.candidates.clear();
        self.worst = None;
        self.next_beacon = first_beacon(self.id, &self.schedule, records.entropy, now);
        self.beaconed_goal = None;
        self.beacon_due = false;
        self.beacon_interval = beacon_period(&self.schedule);
        self.backoff = Duration::ZERO;
        self.position_m = [f32::NAN, f32::NAN];
        self.leader = LeaderState::default();
        (self.booted_at, self.last_commit, self.moving) = (now, now, false);
        self.hold_goal = self.owned_goal();
        Ok(())
    }

    /// This robot's id.
    pub fn id(&self) -> RobotId {
        self.id
    }

    /// The goal this robot durably owns, which the controller tracks.
    pub fn owned_goal(&self) -> GoalId {
        self.swap.owned_goal()
    }

    /// The protocol state machine (read only).
    pub fn swap(&self) -> &Swap {
        &self.swap
    }

    /// The controller (read only).
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// Step 1 of a control period: remember pose and leader, fire due
    /// protocol timeouts, and propose if the schedule says so.
    pub fn begin_tick(&mut self, now: Instant, pose: &Pose, leader: &LeaderState) {
        self.position_m = [pose.x_m, pose.y_m];
        self.leader = *leader;
        if self.swap.poll_timeout().is_some_and(|t| t <= now) {
            self.swap.handle_timeout(now);
        }
        if !self.schedule.enabled || !pose.is_finite() || !leader.is_finite() {
            return;
        }
        self.schedule_beacon(now);
        if now < self.next_attempt {
            return;
        }
        self.next_attempt = now + self.schedule.period;
        if self.schedule.roster < 2 || !self.swap.is_idle() {
            return;
        }
        let peer = match self.schedule.partners {
            Partners::Random => {
                let others = self.schedule.roster as u32 - 1;
                let k = xorshift(&mut self.rng) % others;
                RobotId(((self.id.0 as u32 + 1 + k) % self.schedule.roster as u32) as u16)
            }
            Partners::Gain(g) => match self.best_candidate(now, &g) {
                Some(peer) => peer,
                None => return,
            },
        };
        let goals = GoalsAt {
            formation: &self.formation,
            leader: self.leader,
        };
        let view = View {
            position_m: self.position_m,
            goals: &goals,
        };
        // Busy is the only failure and is checked above; an error costs one period.
        let _ = self.swap.propose(now, peer, &view);
    }

    /// The link's receive counters: accepted, and each rejection by reason.
    pub fn auth_counters(&self) -> &AuthCounters {
        self.opener.counters()
    }

    /// The link's send counters.
    pub fn seal_counters(&self) -> &SealCounters {
        self.sealer.counters()
    }

    /// Frames the protocol produced that could not be sealed (lost, and
    /// retransmitted by the protocol).
    pub fn seal_failures(&self) -> u32 {
        self.seal_failures
    }

    /// This robot's link epoch, once durable (see `protocol::auth`).
    pub fn link_epoch(&self) -> Option<u16> {
        self.sealer.epoch()
    }

    /// This robot's link salt (see `protocol::auth`): in the nonce of every
    /// frame it seals, and what every frame sent to it is bound to.
    pub fn link_salt(&self) -> u32 {
        self.sealer.salt()
    }

    /// The first broken internal invariant of the exchange, the sealer or
    /// the opener, in that order (see `protocol::InvariantError`): for
    /// simulators and tests to check after every step.
    pub fn check_invariants(&self) -> Result<(), protocol::InvariantError> {
        self.swap.check_invariants()?;
        self.sealer.check_invariants()?;
        self.opener.check_invariants()
    }

    /// Step 2: one received frame, as it came off the air. It is opened by
    /// the link first; a rejected frame changes nothing but a counter (and,
    /// when its tag fails, a notice due to its sender). A notice teaches the
    /// link the sender's salt and ends there. A sender whose counters went
    /// back ([`OpenError::Rewound`]: its flash was wiped or restored) makes
    /// the link start a new session, so that it can be heard again and no
    /// frame sealed before is accepted (`protocol::auth`).
    pub fn handle_frame(&mut self, now: Instant, from: RobotId, frame: &[u8]) -> Result<(), RxError> {
        self.handle_frame_judged(now, from, frame, None)
    }

    /// [`Self::handle_frame`], with a beacon's tag judged once for every
    /// robot that hears it ([`protocol::auth::BeaconVerdict`], heeded only
    /// for the very frame, sender and key it was found for). The robot ends
    /// as `handle_frame` would leave it, and answers the same.
    pub fn handle_frame_judged(
        &mut self,
        now: Instant,
        from: RobotId,
        frame: &[u8],
        verdict: Option<&BeaconVerdict<'_>>,
    ) -> Result<(), RxError> {
        if protocol::auth::is_beacon(frame) {
            return self.handle_beacon(now, from, frame, verdict);
        }
        let mut plain = [0u8; MAX_SEALED];
        let opened = self.opener.open(from, frame, self.sealer.session(), &mut plain);
        if matches!(opened, Err(OpenError::Rewound | OpenError::TableFull)) {
            self.sealer.rotate();
            self.opener.rotated();
        }
        let plaintext = opened.map_err(RxError::Auth)?;
        if plaintext.is_empty() {
            return Ok(());
        }
        self.heard_busy_propose(now, from, plaintext);
        let goals = GoalsAt {
            formation: &self.formation,
            leader: self.leader,
        };
        let view = View {
            position_m: self.position_m,
            goals: &goals,
        };
        self.swap.handle(now, from, plaintext, &view).map_err(RxError::Frame)
    }

    /// Where the memory lies that handling a received frame reads first, as
    /// (address, bytes): the link's lookup tables
    /// ([`protocol::auth::Opener::lookup_tables`]), the candidates a beacon
    /// is ranked against and the fields its gain reads. Nothing is read
    /// through the addresses here. A host that hands frames to thousands of
    /// robots in turn, whose states no cache holds (16 KiB each in the
    /// simulator), fetches the next robot's ahead of its turn, so that the
    /// misses overlap instead of following one another; a robot on its own
    /// radio has no use for it.
    pub fn frame_working_set(&self) -> [(*const u8, usize); 8] {
        use protocol::auth::region;
        let [ids, salted, link] = self.opener.lookup_tables();
        [
            ids,
            salted,
            link,
            region(&self.candidates),
            region(&self.worst),
            region(&self.position_m),
            region(&self.leader),
            region(&self.schedule),
        ]
    }

    /// The verdict on `frame`'s tag, if it is a beacon from `from`, for every
    /// robot of this swarm ([`Self::handle_frame_judged`]).
    pub fn judge_beacon<'f>(&self, from: RobotId, frame: &'f [u8]) -> Option<BeaconVerdict<'f>> {
        self.opener.judge_beacon(from, frame)
    }

    /// The next record to write to flash, with its token: the swap record
    /// first, then the link's.
    pub fn poll_persist(&mut self) -> Option<(PersistToken, Persist)> {
        if let Some((token, r)) = self.swap.poll_persist() {
            return Some((token_of(RecordKind::Swap, token), Persist::Swap(r)));
        }
        let (token, r) = self.sealer.poll_persist()?;
        Some((token_of(RecordKind::Sealer, token), Persist::Sealer(r)))
    }

    /// The record handed out with this token is durable.
    pub fn handle_persisted(&mut self, token: PersistToken) {
        match token.kind {
            RecordKind::Swap => self.swap.handle_persisted(token.token),
            RecordKind::Sealer => self.sealer.handle_persisted(token.token),
        }
    }

    /// The next frame to send, sealed: (receiver, length written into `buf`,
    /// at most [`MAX_SEALED`] bytes). Notices go first. `None` also while the
    /// sealer has no durable counter left: the protocol's frames then wait,
    /// not lost, until the reservation from `poll_persist` is reported durable.
    pub fn poll_transmit(&mut self, now: Instant, buf: &mut [u8]) -> Option<(RobotId, usize)> {
        if !self.sealer.is_ready() {
            return None;
        }
        if let Some(peer) = self.opener.take_notice(now) {
            return match self.sealer.seal_notice(peer, self.opener.peer_salt(peer), buf) {
                Ok(sealed) => Some((peer, sealed)),
                Err(_) => {
                    self.seal_failures = self.seal_failures.saturating_add(1);
                    None
                }
            };
        }
        let mut plain = [0u8; MAX_PLAINTEXT];
        match self.swap.poll_transmit(now, &mut plain) {
            Some((to, len)) => self.seal(to, plain.get(..len)?, buf),
            // The exchange's frames first; the beacon when they are out.
            None => self.poll_beacon(buf),
        }
    }

    /// Seals for `to`'s salt as last heard from it.
    fn seal(&mut self, to: RobotId, plaintext: &[u8], buf: &mut [u8]) -> Option<(RobotId, usize)> {
        match self.sealer.seal(to, self.opener.peer_salt(to), plaintext, buf) {
            Ok(sealed) => Some((to, sealed)),
            Err(_) => {
                // A buffer too small or exhausted counters: the frame is
                // lost like one the radio dropped, and the protocol retransmits.
                self.seal_failures = self.seal_failures.saturating_add(1);
                None
            }
        }
    }

    /// The next protocol event (swap committed or aborted).
    pub fn poll_event(&mut self) -> Option<Event> {
        let event = self.swap.poll_event()?;
        self.back_off(&event);
        Some(event)
    }

    /// Widens or clears the backoff ([`GainSchedule::backoff_max`]) by how
    /// an exchange ended, and pushes the next proposal back by the wait.
    fn back_off(&mut self, event: &Event) {
        let Partners::Gain(g) = self.schedule.partners else {
            return;
        };
        if g.backoff_max.as_micros() == 0 {
            return;
        }
        match *event {
            Event::Aborted { txn, reason, .. } if txn.proposer == self.id => match reason {
                AbortReason::PeerBusy | AbortReason::NoAnswer | AbortReason::Crossed => {
                    let doubled = self
                        .backoff
                        .as_micros()
                        .saturating_mul(2)
                        .max(self.schedule.period.as_micros());
                    self.backoff = Duration::from_micros(doubled.min(g.backoff_max.as_micros()));
                    let half = self.backoff.as_micros() / 2;
                    let jitter = if half > 0 {
                        xorshift(&mut self.rng) as u64 % half
                    } else {
                        0
                    };
                    self.next_attempt += Duration::from_micros(half + jitter);
                }
                _ => self.backoff = Duration::ZERO,
            },
            Event::Committed { .. } => self.backoff = Duration::ZERO,
            Event::Aborted { .. } => {}
        }
    }

    /// Step 2's outputs, in the one order every caller uses (the host's
    /// worlds, the replay, the MCU image):
    ///
    /// 1. persist: every [`Robot::poll_persist`] record goes to
    ///    [`DrainIo::persist`]; when it comes back `Durable` the drain calls
    ///    [`Robot::handle_persisted`] and goes on; when it comes back `Crashed`
    ///    the drain returns at once (`crashed`), before any frame or event, so
    ///    nothing that depends on the record has left;
    /// 2. transmit: every sealed frame of [`Robot::poll_transmit`] goes to
    ///    [`DrainIo::transmit`];
    /// 3. events: every [`Robot::poll_event`] goes to [`DrainIo::event`].
    ///
    /// Each loop stops after [`DRAIN_MAX_PERSISTS`], [`DRAIN_MAX_FRAMES`] and
    /// [`DRAIN_MAX_EVENTS`] items respectively (`bound_hit`); nothing is lost
    /// then, the rest waits for the next drain. `did_work` is true exactly when
    /// a record was persisted (or its write crashed), a frame was sent or an
    /// event released.
    pub fn drain(&mut self, now: Instant, io: &mut impl DrainIo) -> Drained {
        self.drain_bounded(now, io, [DRAIN_MAX_PERSISTS, DRAIN_MAX_FRAMES, DRAIN_MAX_EVENTS])
    }

    /// [`Robot::drain`] with the bounds `[persists, frames, events]` (tests use small ones).
    fn drain_bounded(&mut self, now: Instant, io: &mut impl DrainIo, bounds: [usize; 3]) -> Drained {
        let [max_persists, max_frames, max_events] = bounds;
        let mut d = Drained::default();
        let mut persisted = 0;
        while persisted < max_persists {
            let Some((token, record)) = self.poll_persist() else {
                break;
            };
            persisted += 1;
            d.did_work = true;
            match io.persist(&record) {
                PersistOutcome::Durable => self.handle_persisted(token),
                PersistOutcome::Crashed => {
                    d.crashed = true;
                    return d;
                }
            }
        }
        d.bound_hit |= persisted == max_persists;
        let mut buf = [0u8; MAX_FRAME];
        let mut sent = 0;
        while sent < max_frames {
            let Some((to, len)) = self.poll_transmit(now, &mut buf) else {
                break;
            };
            sent += 1;
            d.did_work = true;
            io.transmit(to, buf.get(..len).unwrap_or(&buf));
        }
        d.bound_hit |= sent == max_frames;
        let mut released = 0;
        while released < max_events {
            let Some(ev) = self.poll_event() else {
                break;
            };
            released += 1;
            d.did_work = true;
            io.event(ev);
        }
        d.bound_hit |= released == max_events;
        d
    }

    /// A beacon is due every `beacon_period`, and at once when the owned goal
    /// changed since the last one (so that nobody keeps asking for a goal
    /// this robot gave away).
    fn schedule_beacon(&mut self, now: Instant) {
        let Partners::Gain(g) = self.schedule.partners else {
            return;
        };
        let moved_on = self.beaconed_goal.is_some_and(|goal| goal != self.owned_goal());
        if now >= self.next_beacon || moved_on {
            self.beacon_due = true;
            let longer = self
                .beacon_interval
                .as_micros()
                .saturating_mul(2)
                .min(g.beacon_period_max.as_micros());
            self.beacon_interval = if !moved_on && self.beaconed_goal.is_some() && self.settled(&g) {
                Duration::from_micros(longer.max(g.beacon_period.as_micros()))
            } else {
                g.beacon_period
            };
            self.next_beacon = now + self.beacon_interval;
        }
    }

    /// Within `settled_m` of its goal point ([`GainSchedule::beacon_period_max`]).
    fn settled(&self, g: &GainSchedule) -> bool {
        let goals = GoalsAt {
            formation: &self.formation,
            leader: self.leader,
        };
        goals.goal_position_m(self.owned_goal()).is_some_and(|p| {
            let (dx, dy) = (self.position_m[0] - p[0], self.position_m[1] - p[1]);
            dx * dx + dy * dy <= g.settled_m * g.settled_m
        })
    }

    /// The position of the goal this robot owns now (eq. 29).
    fn own_goal_m(&self) -> Option<[f32; 2]> {
        self.goals_at().goal_position_m(self.owned_goal())
    }

    fn goals_at(&self) -> GoalsAt<'_, GOALS> {
        GoalsAt {
            formation: &self.formation,
            leader: self.leader,
        }
    }

    /// The estimated drop of criterion (40) if this robot and `c` exchanged
    /// their goals, from `c`'s beacon and this robot's latest pose, with
    /// `mine` this robot's goal position ([`Self::own_goal_m`]), worked out
    /// once for a scan of the candidates.
    fn gain_from(&self, mine: Option<[f32; 2]>, c: &Candidate) -> f32 {
        // Eq. (29) from the kept displacement: the same sum goal_position_m makes.
        let theirs = [self.leader.x_m + c.goal_d.x_m, self.leader.y_m + c.goal_d.y_m];
        match mine {
            Some(mine) => {
                protocol::criterion::gain(self.swap_config.exponent_n, self.position_m, mine, c.position_m, theirs)
            }
            None => f32::NEG_INFINITY,
        }
    }

    /// The candidate to ask now, marked asked: fresh, not asked since its
    /// beacon, the largest estimated gain above `min_gain`.
    fn best_candidate(&mut self, now: Instant, g: &GainSchedule) -> Option<RobotId> {
        let mut best: Option<(usize, f32)> = None;
        let mine = self.own_goal_m();
        for (k, c) in self.candidates.iter().enumerate() {
            if c.asked || now.saturating_since(c.heard_at) > g.max_age {
                continue;
            }
            let gain = self.gain_from(mine, c);
            if gain > g.min_gain && best.is_none_or(|(_, b)| gain > b) {
                best = Some((k, gain));
            }
        }
        let c = self.candidates.get_mut(best?.0)?;
        c.asked = true;
        Some(c.peer)
    }

    /// A beacon `frame` from `from`: opened and heard if it could change
    /// something, else dropped unverified (module doc, "Beacons that change
    /// nothing"). The robot ends as opening it would have left it.
    fn handle_beacon(
        &mut self,
        now: Instant,
        from: RobotId,
        frame: &[u8],
        verdict: Option<&BeaconVerdict<'_>>,
    ) -> Result<(), RxError> {
        // An invalid body is opened, so that an authentic one is reported as such.
        let peeked = self
            .opener
            .peek_beacon(from, frame)
            .map(|body| parse_beacon(&body))
            .filter(|&(position_m, goal)| self.valid_beacon(position_m, goal))
            .map(|(position_m, goal)| (position_m, goal, self.beacon_slot(now, from, position_m, goal)));
        if let Some((_, _, None)) = peeked {
            return Err(RxError::Unheeded);
        }
        let body = self
            .opener
            .open_beacon_judged(from, frame, verdict)
            .map_err(RxError::Auth)?;
        match peeked {
            // The opened body is the peeked bytes: the slot found stands.
            Some((position_m, goal, Some(slot))) => {
                self.keep_at(slot, now, from, position_m, goal);
                Ok(())
            }
            _ => self.heard_beacon(now, from, &body),
        }
    }

    /// Where `from`'s beacon goes in the candidates: only if this robot
    /// proposes to it ([`proposes_to`]).
    fn beacon_slot(&mut self, now: Instant, from: RobotId, position_m: [f32; 2], goal: GoalId) -> Option<Slot> {
        proposes_to(self.id, from)
            .then(|| self.candidate_slot(now, from, position_m, goal))
            .flatten()
    }

    /// A position that is finite and a goal of the formation.
    fn valid_beacon(&self, position_m: [f32; 2], goal: GoalId) -> bool {
        position_m[0].is_finite() && position_m[1].is_finite() && goal.index() < self.formation.len()
    }

    /// Keeps what `from`'s beacon said if this robot proposes to it
    /// ([`proposes_to`]) and it is among the [`CANDIDATES`] most worth asking.
    fn heard_beacon(&mut self, now: Instant, from: RobotId, body: &[u8; BEACON_BODY_LEN]) -> Result<(), RxError> {
        let (position_m, goal) = parse_beacon(body);
        if !self.valid_beacon(position_m, goal) {
            return Err(RxError::Beacon);
        }
        if let Some(slot) = self.beacon_slot(now, from, position_m, goal) {
            self.keep_at(slot, now, from, position_m, goal);
        }
        Ok(())
    }

    /// A Propose that arrives while this robot is busy with an exchange of
    /// its own is answered Busy by the protocol; the proposer thought the
    /// pair worth an exchange, so this robot keeps it as a candidate to ask
    /// back once idle, whoever the pair's designated proposer is (if both
    /// ask at once, the protocol lets the lower id's proposal win).
    fn heard_busy_propose(&mut self, now: Instant, from: RobotId, plaintext: &[u8]) {
        if self.swap.is_idle() {
            return;
        }
        if let Ok((_, protocol::wire::Message::Propose { position_m, goal, .. })) = protocol::wire::decode(plaintext)
            && position_m[0].is_finite()
            && position_m[1].is_finite()
            && goal.index() < self.formation.len()
        {
            self.keep_candidate(now, from, position_m, goal);
        }
    }

    /// Keeps (`from`, at `position_m`, holding `goal`) if it is among the
    /// [`CANDIDATES`] most worth asking: a fresher word from a kept peer
    /// replaces the older, and a full table drops its stalest entry or, if
    /// none is stale, its least promising one for a better one.
    fn keep_candidate(&mut self, now: Instant, from: RobotId, position_m: [f32; 2], goal: GoalId) {
        if let Some(slot) = self.candidate_slot(now, from, position_m, goal) {
            self.keep_at(slot, now, from, position_m, goal);
        }
    }

    /// Puts what [`Self::keep_candidate`] keeps into `slot`, found by
    /// [`Self::candidate_slot`] for the same word.
    fn keep_at(&mut self, slot: Slot, now: Instant, from: RobotId, position_m: [f32; 2], goal: GoalId) {
        let fresh = self.candidate(now, from, position_m, goal);
        self.worst = None;
        match slot {
            Slot::Free => {
                let _ = self.candidates.push(fresh);
            }
            Slot::Kept(k) | Slot::Replaces(k) => {
                if let Some(c) = self.candidates.get_mut(k) {
                    *c = fresh;
                }
            }
        }
    }

    /// What (`from`, at `position_m`, holding `goal`) heard at `now` is as
    /// a candidate. A goal outside the formation (which its callers refuse
    /// first) would get a displacement of NaN, so a gain of −∞.
    fn candidate(&self, now: Instant, from: RobotId, position_m: [f32; 2], goal: GoalId) -> Candidate {
        let nowhere = Point {
            x_m: f32::NAN,
            y_m: f32::NAN,
        };
        Candidate {
            peer: from,
            goal,
            goal_d: self.formation.displacement(goal).unwrap_or(nowhere),
            position_m,
            heard_at: now,
            asked: false,
        }
    }

    /// Where [`Self::keep_candidate`] would keep (`from`, at `position_m`,
    /// holding `goal`) heard at `now`; `None`: nowhere, it changes nothing.
    fn candidate_slot(&mut self, now: Instant, from: RobotId, position_m: [f32; 2], goal: GoalId) -> Option<Slot> {
        let Partners::Gain(g) = self.schedule.partners else {
            return None;
        };
        if let Some(k) = self.candidates.iter().position(|c| c.peer == from) {
            return Some(Slot::Kept(k));
        }
        if !self.candidates.is_full() {
            return Some(Slot::Free);
        }
        // Full: the stalest if it is too old, else the lowest estimated gain.
        let mine = self.own_goal_m();
        let of = WorstOf {
            now,
            mine: mine.map(bits),
            position: bits(self.position_m),
            leader: bits([self.leader.x_m, self.leader.y_m]),
        };
        let (k, worst_gain) = match self.worst {
            Some(w) if w.of == of => (w.k, w.score),
            _ => {
                let (k, score) = self.least_promising(now, &g, mine)?;
                self.worst = Some(Worst { of, k, score });
                (k, score)
            }
        };
        let fresh = self.candidate(now, from, position_m, goal);
        let new_gain = self.gain_from(mine, &fresh);
        (new_gain > worst_gain).then_some(Slot::Replaces(k))
    }

    /// The candidate a better one would replace, and its score: the first
    /// too old to ask, else the first with the lowest estimated gain.
    fn least_promising(&self, now: Instant, g: &GainSchedule, mine: Option<[f32; 2]>) -> Option<(usize, f32)> {
        let score = |c: &Candidate| {
            if now.saturating_since(c.heard_at) > g.max_age {
                f32::NEG_INFINITY
            } else {
                self.gain_from(mine, c)
            }
        };
        self.candidates
            .iter()
            .enumerate()
            .map(|(k, c)| (k, score(c)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// The beacon due, sealed into `buf`, if the pose is known.
    fn poll_beacon(&mut self, buf: &mut [u8]) -> Option<(RobotId, usize)> {
        if !(self.beacon_due && self.position_m[0].is_finite() && self.position_m[1].is_finite()) {
            return None;
        }
        self.beacon_due = false;
        let goal = self.owned_goal();
        match self.sealer.seal_beacon(&beacon_body(self.position_m, goal), buf) {
            Ok(len) => {
                self.beaconed_goal = Some(goal);
                Some((RobotId::BROADCAST, len))
            }
            Err(_) => {
                self.seal_failures = self.seal_failures.saturating_add(1);
                None
            }
        }
    }

    /// Candidates kept from beacons, for diagnostics: (peer, goal, asked).
    pub fn candidates(&self) -> impl Iterator<Item = (RobotId, GoalId, bool)> + '_ {
        self.candidates.iter().map(|c| (c.peer, c.goal, c.asked))
    }

    /// Step 3: one control step toward the durably owned goal.
    pub fn control(&mut self, now: Instant, sensors: &Sensors) -> Output {
        // The record's goal was range-checked at boot and every goal the
        // protocol hands out comes from a peer's record; an unknown one stops
        // the wheels through a non-finite reference rather than panicking.
        let displacement = self.formation.displacement(self.owned_goal()).unwrap_or(Point {
            x_m: f32::NAN,
            y_m: f32::NAN,
        });
        let reference = Reference {
            leader: self.leader,
            displacement,
        };
        let out = self.controller.step(now, sensors, &reference);
        // A held robot would leave all of the avoidance to the other robot;
        // the paper's argument (eqs. 3, 4, 15) needs both to react. Once
        // moving (after the first step when there is no hold) this costs
        // nothing.
        if !self.moving && self.neighbour_within_avoidance(sensors) {
            self.moving = true;
        }
        if self.holding(now) { Self::held(out) } else { out }
    }

    /// Whether a sensed neighbour is inside the avoidance region, closer
    /// than R (eq. 3), where the APF acts. Non-finite readings are not
    /// "near": the controller already stops the wheels on them.
    fn neighbour_within_avoidance(&self, sensors: &Sensors) -> bool {
        let radius_m = self.controller.params().avoidance_radius_m;
        let own = sensors.pose;
        sensors.neighbours.iter().any(|q| {
            let (dx_m, dy_m) = (q.x_m - own.x_m, q.y_m - own.y_m);
            dx_m * dx_m + dy_m * dy_m < radius_m * radius_m
        })
    }

    /// Whether the start-up hold keeps the wheels at zero now
    /// ([`Schedule::start_quiet`]): the exchange is enabled, this boot is
    /// younger than `start_hold_max`, and the owned goal last changed (or
    /// the robot booted) less than `start_quiet` ago. A change is seen at
    /// the first call after it ([`Robot::control`] calls this every step),
    /// however the caller drains the events. Once the hold ends it stays
    /// ended until the next boot, so a later commit never stops a moving
    /// robot. A neighbour inside the avoidance region R ends it too
    /// ([`Robot::control`]), so that both robots of a close pair react.
    pub fn holding(&mut self, now: Instant) -> bool {
        let goal = self.owned_goal();
        if goal != self.hold_goal {
            (self.hold_goal, self.last_commit) = (goal, now);
        }
        let s = &self.schedule;
        let hold = !self.moving
            && s.enabled
            && now.saturating_since(self.booted_at) < s.start_hold_max
            && now.saturating_since(self.last_commit) < s.start_quiet;
        self.moving |= !hold;
        hold
    }

    /// `out` with the motors stopped: the step's diagnostics are kept, and
    /// the wheels and the motion they produce are zero.
    fn held(out: Output) -> Output {
        Output {
            wheels: Wheels::default(),
            applied: Unicycle::default(),
            ..out
        }
    }
}

/// The partner generator's seed and the first attempt: offset by a random
/// fraction of the period so that robots do not all propose in one tick.
fn first_draw(id: RobotId, schedule: &Schedule, now: Instant) -> (u32, Instant) {
    let mut rng = (schedule.seed ^ (id.0 as u32).wrapping_mul(0x9E37_79B9)) | 1;
    let offset_us = if schedule.period.as_micros() > 0 {
        xorshift(&mut rng) as u64 % schedule.period.as_micros()
    } else {
        0
    };
    (rng, now + Duration::from_micros(offset_us))
}

/// The period of the first beacons ([`GainSchedule::beacon_period`]).
fn beacon_period(schedule: &Schedule) -> Duration {
    match schedule.partners {
        Partners::Gain(g) => g.beacon_period,
        Partners::Random => Duration::ZERO,
    }
}

/// The first beacon: a random fraction of the beacon period after boot,
/// drawn from this boot's entropy so that a swarm booted together spreads
/// its beacons over the period.
fn first_beacon(id: RobotId, schedule: &Schedule, entropy: u64, now: Instant) -> Instant {
    let Partners::Gain(g) = schedule.partners else {
        return now;
    };
    let mut rng = ((entropy ^ (entropy >> 32)) as u32 ^ (id.0 as u32).wrapping_mul(0x85EB_CA6B)) | 1;
    let offset_us = if g.beacon_period.as_micros() > 0 {
        xorshift(&mut rng) as u64 % g.beacon_period.as_micros()
    } else {
        0
    };
    now + Duration::from_micros(offset_us)
}

fn token_of(kind: RecordKind, token: u32) -> PersistToken {
    PersistToken { kind, token }
}

/// xorshift32 (Marsaglia): tiny, deterministic, good enough to pick partners.
fn xorshift(state: &mut u32) -> u32 {
    let mut x = *state;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    *state = x;
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::swap::SwapConfig;
    use protocol::wire::TxnId;

    /// A test key; real keys come from each robot's configuration.
    const KEY: SwarmKey = SwarmKey::new(0x5A, [0x42; 32]);

    /// The first boot's entropy in these tests (salts differ by robot id
    /// anyway: the id is in every nonce).
    const ENTROPY: u64 = 0xE17E_0001;

    fn formation() -> Formation<8> {
        Formation::new(&[Point { x_m: 0.0, y_m: 0.0 }, Point { x_m: 3.0, y_m: 0.0 }]).unwrap()
    }

    /// Robot `id` of a swarm of `roster`, proposing every 0.1 s if `enabled`.
    fn boot(
        id: u16,
        roster: u16,
        enabled: bool,
        key: &SwarmKey,
        records: BootRecords,
        now: Instant,
    ) -> Result<Robot<8>, AgentError> {
        let schedule = Schedule {
            enabled,
            period: Duration::from_millis(100),
            roster,
            seed: 7,
            partners: Partners::Random,
            start_quiet: Duration::ZERO,
            start_hold_max: Duration::ZERO,
        };
        Robot::new(
            RobotId(id),
            ControlParams::paper(),
            Platform::paper(true),
            formation(),
            schedule,
            SwapConfig::DEFAULT,
            key,
            records,
            now,
        )
    }

    fn robot(id: u16, goal: u16, enabled: bool) -> Robot<8> {
        boot(
            id,
            2,
            enabled,
            &KEY,
            BootRecords::fresh(GoalId(goal), ENTROPY),
            Instant::ZERO,
        )
        .unwrap()
    }

    /// Robot 1's records after a reboot of `b`: its swap record, the next epoch.
    fn rebooted_records(b: &Robot<8>) -> BootRecords {
        BootRecords {
            swap: *b.swap().record(),
            sealer: protocol::auth::SealerRecord {
                reserved: protocol::auth::EPOCH_LEN,
            },
            entropy: ENTROPY + 1,
        }
    }

    fn pose(x: f32) -> Pose {
        Pose {
            x_m: x,
            y_m: 0.0,
            theta_rad: 0.0,
        }
    }

    /// One robot's outputs: persists everything, then delivers its frames to
    /// `other`. Returns (records persisted, frames sent); every frame is also
    /// appended to `air`, as a listener on the radio would hear it.
    fn pump_heard(
        me: &mut Robot<8>,
        other: &mut Robot<8>,
        now: Instant,
        air: &mut std::vec::Vec<std::vec::Vec<u8>>,
    ) -> (usize, usize) {
        let (mut persisted, mut frames) = (0, 0);
        while let Some((token, _)) = me.poll_persist() {
            me.handle_persisted(token);
            persisted += 1;
        }
        let mut buf = [0u8; 64];
        while let Some((_, len)) = me.poll_transmit(now, &mut buf) {
            air.push(buf[..len].to_vec());
            let _ = other.handle_frame(now, me.id(), &buf[..len]);
            frames += 1;
        }
        while me.poll_event().is_some() {}
        (persisted, frames)
    }

    /// Runs two robots with an ideal link until quiet; returns the frames
    /// sent, and every frame heard.
    fn settle_heard(a: &mut Robot<8>, b: &mut Robot<8>, now: Instant) -> (usize, std::vec::Vec<std::vec::Vec<u8>>) {
        let (mut frames, mut air) = (0, std::vec::Vec::new());
        for _ in 0..20 {
            let (pa, fa) = pump_heard(a, b, now, &mut air);
            let (pb, fb) = pump_heard(b, a, now, &mut air);
            frames += fa + fb;
            if pa + fa + pb + fb == 0 {
                break;
            }
        }
        (frames, air)
    }

    /// Runs two robots with an ideal link until quiet; returns the frames sent.
    fn settle(a: &mut Robot<8>, b: &mut Robot<8>, now: Instant) -> usize {
        settle_heard(a, b, now).0
    }

    /// Starts tick `k` (10 ms apart) with robot `a` at x = `xa` and `b` at
    /// x = `xb`, the leader standing at the origin; returns its time.
    fn tick(a: &mut Robot<8>, b: &mut Robot<8>, k: u64, (xa, xb): (f32, f32)) -> Instant {
        let now = Instant::from_millis(10 * k);
        let leader = LeaderState::default();
        a.begin_tick(now, &pose(xa), &leader);
        b.begin_tick(now, &pose(xb), &leader);
        now
    }

    /// Robot `id` of a swarm of `roster` choosing partners by gain, with
    /// goals 0..roster spread 3 m apart on the x axis.
    fn gain_robot(id: u16, roster: u16, goal: u16) -> Robot<8> {
        gain_robot_in(id, roster, goal)
    }

    /// [`gain_robot`] with room for `GOALS` goals and `PEERS` link windows.
    fn gain_robot_in<const GOALS: usize, const PEERS: usize>(id: u16, roster: u16, goal: u16) -> Robot<GOALS, PEERS> {
        let goals: std::vec::Vec<Point> = (0..roster)
            .map(|k| Point {
                x_m: 3.0 * k as f32,
                y_m: 0.0,
            })
            .collect();
        gain_robot_with(id, roster, goal, Formation::new(&goals).unwrap())
    }

    /// [`gain_robot`] with the formation `formation`.
    fn gain_robot_with<const GOALS: usize, const PEERS: usize>(
        id: u16,
        roster: u16,
        goal: u16,
        formation: Formation<GOALS>,
    ) -> Robot<GOALS, PEERS> {
        Robot::new(
            RobotId(id),
            ControlParams::paper(),
            Platform::paper(true),
            formation,
            Schedule {
                enabled: true,
                period: Duration::from_millis(100),
                roster,
                seed: 7,
                partners: Partners::Gain(GainSchedule::DEFAULT),
                start_quiet: Duration::ZERO,
                start_hold_max: Duration::ZERO,
            },
            SwapConfig::DEFAULT,
            &KEY,
            BootRecords::fresh(GoalId(goal), ENTROPY + id as u64),
            Instant::ZERO,
        )
        .unwrap()
    }

    /// What [`pump_all`] saw.
    #[derive(Default, Debug)]
    struct Heard {
        data_frames: usize,
        beacons: usize,
        aborted: usize,
        committed: usize,
    }

    /// Every frame robot `k` sends goes to everyone it names (all, for a
    /// beacon); persists complete at once.
    fn pump_all(robots: &mut [Robot<8>], now: Instant, heard: &mut Heard) {
        for _ in 0..20 {
            let mut quiet = true;
            for k in 0..robots.len() {
                while let Some((token, _)) = robots[k].poll_persist() {
                    robots[k].handle_persisted(token);
                }
                let mut buf = [0u8; 64];
                while let Some((to, len)) = robots[k].poll_transmit(now, &mut buf) {
                    quiet = false;
                    let from = robots[k].id();
                    if to == RobotId::BROADCAST {
                        heard.beacons += 1;
                    } else if buf[0] == protocol::auth::AUTH_VERSION {
                        heard.data_frames += 1;
                    }
                    for r in robots.iter_mut() {
                        if r.id() != from && (to == RobotId::BROADCAST || to == r.id()) {
                            let _ = r.handle_frame(now, from, &buf[..len]);
                        }
                    }
                }
                while let Some(e) = robots[k].poll_event() {
                    match e {
                        Event::Aborted { .. } => heard.aborted += 1,
                        Event::Committed { .. } => heard.committed += 1,
                    }
                }
            }
            if quiet {
                break;
            }
        }
    }

    /// The working set a host prefetches lies inside the robot, region by
    /// region, none empty and no two overlapping, and holds what a beacon
    /// reads: the candidates' entries, the pose and the link's tables.
    #[test]
    fn test_the_frame_working_set_is_the_robots_own_disjoint_memory() {
        // Robot 0 proposes to robot 2, and hears its beacon: a crossed pair.
        let (mut r, mut peer) = (gain_robot(0, 3, 2), gain_robot(2, 3, 0));
        let leader = LeaderState::default();
        let mut buf = [0u8; MAX_FRAME];
        for k in 0..300u64 {
            let now = Instant::from_millis(10 * k);
            r.begin_tick(now, &pose(0.0), &leader);
            peer.begin_tick(now, &pose(6.0), &leader);
            while let Some((token, _)) = peer.poll_persist() {
                peer.handle_persisted(token);
            }
            while let Some((to, len)) = peer.poll_transmit(now, &mut buf) {
                if to == RobotId::BROADCAST {
                    let _ = r.handle_frame(now, RobotId(2), &buf[..len]);
                }
            }
            if !r.candidates.is_empty() {
                break;
            }
        }
        let base = &r as *const Robot<8> as usize;
        let end = base + core::mem::size_of::<Robot<8>>();
        let set = r.frame_working_set();
        for (k, &(p, bytes)) in set.iter().enumerate() {
            let p = p as usize;
            assert!(
                bytes > 0 && p >= base && p + bytes <= end,
                "region {k} outside the robot"
            );
            for &(q, other) in set.iter().skip(k + 1) {
                let q = q as usize;
                assert!(p + bytes <= q || q + other <= p, "region {k} overlaps another");
            }
        }
        let held = |field: usize| {
            set.iter()
                .any(|&(p, bytes)| (p as usize..p as usize + bytes).contains(&field))
        };
        assert!(!r.candidates.is_empty(), "the peer's beacon was kept");
        assert!(held(r.candidates.as_ptr() as usize), "the candidates");
        assert!(held(&r.position_m as *const _ as usize), "the pose");
        let opener = &r.opener as *const _ as usize..&r.opener as *const _ as usize + core::mem::size_of_val(&r.opener);
        for &(p, bytes) in set.iter().take(3) {
            assert!(
                opener.contains(&(p as usize)) && opener.contains(&(p as usize + bytes - 1)),
                "the link's tables"
            );
        }
    }

    #[test]
    fn test_every_pair_has_exactly_one_designated_proposer() {
        for i in 0..40u16 {
            assert!(!proposes_to(RobotId(i), RobotId(i)));
            let mine = (0..40u16).filter(|&j| proposes_to(RobotId(i), RobotId(j))).count();
            assert!((19..=20).contains(&mine), "robot {i} proposes to {mine} of 39");
            for j in 0..40u16 {
                if i != j {
                    assert_ne!(proposes_to(RobotId(i), RobotId(j)), proposes_to(RobotId(j), RobotId(i)));
                }
            }
        }
    }

    #[test]
    fn test_gain_partners_swap_a_crossed_pair_from_beacons_alone() {
        // Robots 0 and 2 (0 proposes: even sum) stand on each other's goals,
        // robot 1 on its own; 0 and 2 know nothing of each other but beacons.
        let mut robots = [gain_robot(0, 3, 2), gain_robot(1, 3, 1), gain_robot(2, 3, 0)];
        let xs = [0.0, 3.0, 6.0];
        let leader = LeaderState::default();
        let mut heard = Heard::default();
        for k in 0..300u64 {
            let now = Instant::from_millis(10 * k);
            for (r, x) in robots.iter_mut().zip(xs) {
                r.begin_tick(now, &pose(x), &leader);
            }
            pump_all(&mut robots, now, &mut heard);
        }
        let goals: std::vec::Vec<u16> = robots.iter().map(|r| r.owned_goal().0).collect();
        assert_eq!(goals, [0, 1, 2], "the crossed pair swapped, the third kept its goal");
        // No proposal was wasted: every exchange proposed was made (each
        // lowers criterion (32); robot 1 may take part on the way, since
        // 0 <-> 1 helps too), and each side reports its commit.
        assert_eq!(heard.aborted, 0, "{heard:?}");
        assert!(heard.committed >= 2 && heard.committed % 2 == 0, "{heard:?}");
        // One beacon a second each (3 s), and one more per goal change.
        assert!(
            heard.beacons >= 9 && heard.beacons <= 9 + heard.committed / 2 * 2,
            "{heard:?}"
        );
    }

    #[test]
    fn test_gain_partners_never_propose_when_nothing_helps() {
        let mut robots = [gain_robot(0, 3, 0), gain_robot(1, 3, 1), gain_robot(2, 3, 2)];
        let leader = LeaderState::default();
        let mut heard = Heard::default();
        for k in 0..300u64 {
            let now = Instant::from_millis(10 * k);
            for (i, r) in robots.iter_mut().enumerate() {
                r.begin_tick(now, &pose(3.0 * i as f32 + 0.2), &leader);
            }
            pump_all(&mut robots, now, &mut heard);
        }
        // Beacons only: not one data frame, so not one proposal.
        assert_eq!(
            (heard.data_frames, heard.aborted, heard.committed),
            (0, 0, 0),
            "{heard:?}"
        );
        assert!(heard.beacons >= 9, "{heard:?}");
    }

    /// [`gain_robot`] with its own [`GainSchedule`].
    fn paced_robot(id: u16, roster: u16, goal: u16, g: GainSchedule) -> Robot<8> {
        let mut r = gain_robot(id, roster, goal);
        r.schedule.partners = Partners::Gain(g);
        r
    }

    /// Beacons sent by 3 robots standing `off_m` from their goals for 40 s.
    fn beacons_in_40_s(g: GainSchedule, off_m: f32) -> usize {
        let mut robots = [
            paced_robot(0, 3, 0, g),
            paced_robot(1, 3, 1, g),
            paced_robot(2, 3, 2, g),
        ];
        let leader = LeaderState::default();
        let mut heard = Heard::default();
        for k in 0..4000u64 {
            let now = Instant::from_millis(10 * k);
            for (i, r) in robots.iter_mut().enumerate() {
                r.begin_tick(now, &pose(3.0 * i as f32 + off_m), &leader);
            }
            pump_all(&mut robots, now, &mut heard);
        }
        assert_eq!(heard.data_frames, 0, "nothing helps, so nothing is proposed: {heard:?}");
        heard.beacons
    }

    #[test]
    fn test_a_settled_robot_beacons_ever_less_often_up_to_the_maximum() {
        let g = GainSchedule {
            beacon_period_max: Duration::from_millis(8000),
            settled_m: 0.1,
            ..GainSchedule::DEFAULT
        };
        // Settled: after the first beacon the intervals are 1, 2, 4, then
        // 8 s: beacons near 0, 1, 3, 7, 15, 23, 31 and 39 s, 8 each.
        let settled = beacons_in_40_s(g, 0.0);
        assert!((3 * 7..=3 * 9).contains(&settled), "{settled} beacons");
        // 0.5 m off their goals they are not settled: one a second.
        let moving = beacons_in_40_s(g, 0.5);
        assert!((3 * 39..=3 * 41).contains(&moving), "{moving} beacons");
        // Without a longer maximum, settled robots keep one a second too.
        assert_eq!(beacons_in_40_s(GainSchedule::DEFAULT, 0.0), moving);
    }

    #[test]
    fn test_settled_means_within_settled_m_of_the_goal_point_off_both_axes() {
        let g = GainSchedule {
            beacon_period_max: Duration::from_millis(8000),
            settled_m: 0.1,
            ..GainSchedule::DEFAULT
        };
        // Robot 1 owns goal 1, 3 m ahead of a leader standing at (0, 2):
        // its goal point is (3, 2) on the floor, off both axes.
        let leader = LeaderState {
            y_m: 2.0,
            ..LeaderState::default()
        };
        let cases = [
            (0.0, 0.0, true),
            (0.08, 0.0, true),
            (0.0, -0.08, true),
            (0.06, 0.06, true),
            (0.12, 0.0, false),
            (0.0, 0.12, false),
            (0.08, 0.08, false),
        ];
        for (dx, dy, settled) in cases {
            let mut r = paced_robot(1, 3, 1, g);
            let at = Pose {
                x_m: 3.0 + dx,
                y_m: 2.0 + dy,
                theta_rad: 0.0,
            };
            r.begin_tick(Instant::from_millis(10), &at, &leader);
            assert_eq!(r.settled(&g), settled, "{dx} m, {dy} m off");
        }
    }

    /// Robot 0 of 3, its contention backoff capped at `max`.
    fn backing_off_robot(max: Duration) -> Robot<8> {
        let g = GainSchedule {
            backoff_max: max,
            ..GainSchedule::DEFAULT
        };
        paced_robot(0, 3, 0, g)
    }

    /// Robot 0's own exchange (seq 1), or robot 2's (`mine` false), with
    /// robot 1, aborted for `reason`.
    fn aborted_with_robot_1(mine: bool, reason: AbortReason) -> Event {
        let proposer = RobotId(if mine { 0 } else { 2 });
        Event::Aborted {
            txn: TxnId { proposer, seq: 1 },
            peer: RobotId(1),
            reason,
        }
    }

    #[test]
    fn test_backoff_jitter_spreads_over_the_second_half_of_the_backoff() {
        // At the 0.8 s maximum every contended attempt waits 0.4 s plus a
        // jitter drawn over [0, 0.4 s): twenty draws must not all be zero,
        // nor all crowd the bottom of the range.
        let mut r = backing_off_robot(Duration::from_millis(800));
        let busy = aborted_with_robot_1(true, AbortReason::PeerBusy);
        let mut jitters_us = std::vec::Vec::new();
        for _ in 0..24 {
            let before = r.next_attempt;
            r.back_off(&busy);
            jitters_us.push((r.next_attempt - before).as_micros() - r.backoff.as_micros() / 2);
        }
        let at_max = &jitters_us[4..];
        assert_eq!(r.backoff, Duration::from_millis(800));
        assert!(at_max.iter().all(|&j| j < 400_000), "{at_max:?}");
        assert!(at_max.iter().any(|&j| j > 200_000), "{at_max:?}");
        assert!(at_max.iter().any(|&j| j < 200_000), "{at_max:?}");
        // A backoff of 1 µs has no half to draw a jitter over (and no
        // remainder by zero).
        let mut r = backing_off_robot(Duration::from_micros(1));
        r.schedule.period = Duration::from_micros(1);
        let before = r.next_attempt;
        r.back_off(&busy);
        assert_eq!((r.backoff, r.next_attempt), (Duration::from_micros(1), before));
    }

    #[test]
    fn test_contention_backs_the_next_proposal_off_exponentially_and_a_commit_clears_it() {
        let mut r = backing_off_robot(Duration::from_millis(800));
        let abort = |mine, reason| aborted_with_robot_1(mine, reason);
        // Each contended attempt doubles the backoff from one period (0.1 s)
        // up to 0.8 s, and pushes the next attempt back by half to all of it.
        let reasons = [
            AbortReason::PeerBusy,
            AbortReason::NoAnswer,
            AbortReason::Crossed,
            AbortReason::PeerBusy,
            AbortReason::PeerBusy,
        ];
        for (reason, backoff_ms) in reasons.into_iter().zip([100u64, 200, 400, 800, 800]) {
            let before = r.next_attempt;
            r.back_off(&abort(true, reason));
            assert_eq!(r.backoff, Duration::from_millis(backoff_ms), "{reason:?}");
            let pushed_us = (r.next_attempt - before).as_micros();
            assert!(
                (backoff_ms * 500..backoff_ms * 1000).contains(&pushed_us),
                "{pushed_us} µs"
            );
        }
        // Someone else's exchange, aborted, is no contention of this robot's.
        let theirs = TxnId {
            proposer: RobotId(2),
            seq: 1,
        };
        let before = r.next_attempt;
        r.back_off(&abort(false, AbortReason::PeerBusy));
        assert_eq!((r.backoff, r.next_attempt), (Duration::from_millis(800), before));
        // A commit clears it; so does a NoGain (a wrong guess, not contention).
        r.back_off(&Event::Committed {
            txn: theirs,
            peer: RobotId(2),
            old_goal: GoalId(0),
            new_goal: GoalId(2),
            role: protocol::swap::Role::Participant,
        });
        assert_eq!(r.backoff, Duration::ZERO);
        r.back_off(&abort(true, AbortReason::PeerBusy));
        r.back_off(&abort(true, AbortReason::NoGain));
        assert_eq!(r.backoff, Duration::ZERO);
        // Off by default: one attempt a period whatever happens.
        let mut plain = gain_robot(0, 3, 0);
        let before = plain.next_attempt;
        plain.back_off(&abort(true, AbortReason::PeerBusy));
        assert_eq!((plain.backoff, plain.next_attempt), (Duration::ZERO, before));
    }

    #[test]
    fn test_candidates_are_bounded_and_keep_the_most_promising() {
        // Robot 0 of 8 goals at x = 0, 3, ..., 21 holds goal 7 (21 m away)
        // while standing at 0; peers standing on their own goals gain it more
        // the closer to robot 0 they stand. More peers than CANDIDATES beacon.
        let roster = 8;
        let mut me = gain_robot(0, roster, 7);
        let now = Instant::from_millis(1);
        me.begin_tick(now, &pose(0.0), &LeaderState::default());
        let mut peers: std::vec::Vec<Robot<8>> = (1..roster).map(|id| gain_robot(id, roster, id)).collect();
        let mut heard = 0;
        for p in peers.iter_mut() {
            let x = 3.0 * p.id().0 as f32;
            p.begin_tick(Instant::from_millis(2000), &pose(x), &LeaderState::default());
            let mut buf = [0u8; 64];
            while let Some((token, _)) = p.poll_persist() {
                p.handle_persisted(token);
            }
            while let Some((to, len)) = p.poll_transmit(now, &mut buf) {
                if to == RobotId::BROADCAST {
                    assert_eq!(me.handle_frame(now, p.id(), &buf[..len]), Ok(()));
                    heard += 1;
                }
            }
        }
        assert_eq!(heard, roster as usize - 1);
        let kept: std::vec::Vec<u16> = me.candidates().map(|(peer, _, _)| peer.0).collect();
        assert!(kept.len() <= CANDIDATES);
        // Only the peers robot 0 is the designated proposer for.
        assert!(kept.iter().all(|&p| proposes_to(RobotId(0), RobotId(p))), "{kept:?}");
        assert_eq!(kept, [2, 4, 6]);
    }

    /// What the link knows of its peers: (peer, floor, salt) for each window.
    fn link_view<const G: usize, const P: usize>(r: &Robot<G, P>) -> std::vec::Vec<(u16, Option<u32>, u32)> {
        r.opener
            .peers()
            .map(|p| (p.0, r.opener.floor(p), r.opener.peer_salt(p)))
            .collect()
    }

    /// Robot 0 of `roster` (goals 3 m apart on the x axis, 4 link windows)
    /// and its peers, each with its sealer persisted so it can beacon.
    fn beacon_swarm(roster: u16) -> (Robot<40, 4>, std::vec::Vec<Robot<40, 4>>) {
        let me = gain_robot_in(0, roster, roster - 1);
        let mut peers: std::vec::Vec<Robot<40, 4>> = (1..roster).map(|id| gain_robot_in(id, roster, id)).collect();
        for p in peers.iter_mut() {
            while let Some((token, _)) = p.poll_persist() {
                p.handle_persisted(token);
            }
        }
        (me, peers)
    }

    #[test]
    fn test_an_unheeded_beacon_is_one_whose_opening_would_have_changed_nothing() {
        // Robot 0 of 40 (goals 3 m apart on the x axis) with 4 link windows
        // hears beacons from random peers, at random positions and goals,
        // some invalid and some forged, while it moves. Each beacon is also
        // opened, always, on a copy: a beacon left unverified must leave the
        // candidates and the link exactly as opening it did; any other must
        // give the same result and state.
        let roster = 40;
        let (mut me, mut peers) = beacon_swarm(roster);
        let mut rng = 0x2545_f491_u32;
        let mut next = |m: u32| xorshift(&mut rng) % m;
        let (mut unheeded, mut heeded, mut opened_unheeded_kinds) = (0, 0, [false; 2]);
        for step in 0..3000u64 {
            let now = Instant::from_millis(10 * step);
            me.begin_tick(now, &pose(next(120) as f32), &LeaderState::default());
            let k = next(peers.len() as u32) as usize;
            let position = match next(20) {
                0 => [f32::NAN, 0.0],
                _ => [next(130) as f32 - 5.0, next(7) as f32 - 3.0],
            };
            let goal = GoalId(next(42) as u16);
            let Some(p) = peers.get_mut(k) else { continue };
            let mut buf = [0u8; 64];
            let len = p.sealer.seal_beacon(&beacon_body(position, goal), &mut buf).unwrap();
            let forged = next(5) == 0;
            if forged {
                buf[len - 1] ^= 1;
            }
            let from = p.id();
            let had_window = me.opener.peers().any(|q| q == from);
            let mut opened = me.clone();
            let want = opened
                .opener
                .open_beacon(from, &buf[..len])
                .map_err(RxError::Auth)
                .and_then(|body| opened.heard_beacon(now, from, &body));
            // The tag judged once, by the sender itself (any member would do):
            // a twin that takes the verdict answers and ends as `me`.
            let verdict = p.judge_beacon(from, &buf[..len]);
            assert_eq!(verdict.map(|v| v.authentic()), Some(!forged), "step {step}");
            let mut judged = me.clone();
            let got_judged = judged.handle_frame_judged(now, from, &buf[..len], verdict.as_ref());
            let got = me.handle_frame(now, from, &buf[..len]);
            assert_eq!(got_judged, got, "step {step}");
            assert_eq!(format!("{judged:?}"), format!("{me:?}"), "step {step}");
            if got == Err(RxError::Unheeded) {
                unheeded += 1;
                opened_unheeded_kinds[usize::from(had_window)] = true;
            } else {
                assert_eq!(got, want, "step {step}");
                heeded += 1;
            }
            assert_eq!(
                format!("{:?}", me.candidates),
                format!("{:?}", opened.candidates),
                "step {step}"
            );
            assert_eq!(link_view(&me), link_view(&opened), "step {step}");
        }
        // Both kinds of beacon, and both reasons the link needs nothing: a
        // window with the salt, and no window with none free.
        assert!(unheeded > 500 && heeded > 500, "{unheeded} unheeded, {heeded} heeded");
        assert_eq!(opened_unheeded_kinds, [true, true]);
        assert_eq!(me.candidates().count(), CANDIDATES);
    }

    #[test]
    fn test_the_kept_least_promising_candidate_gives_the_choices_a_fresh_scan_gives() {
        // Two copies of robot 0 of 120, near its goal (x = 180 m), hear the
        // same beacons, eight a tick, mostly from peers on their own goals
        // (seldom worth keeping, so the table holds for a while). Between
        // ticks one thing changes: the robot moves, the leader moves, or
        // time jumps past the candidates' age; or nothing but 10 ms. One
        // copy forgets its kept least promising candidate before every
        // beacon, so it scans the table each time: both must keep the same
        // candidates and give the same results.
        const G: usize = 120;
        let roster = 120;
        let mut me: Robot<G, 64> = gain_robot_in(0, roster, 60);
        let mut scans = me.clone();
        let mut peers: std::vec::Vec<Robot<G, 64>> = (1..roster).map(|id| gain_robot_in(id, roster, id)).collect();
        for p in peers.iter_mut() {
            while let Some((token, _)) = p.poll_persist() {
                p.handle_persisted(token);
            }
        }
        let mut rng = 0x9e37_79b9_u32;
        let mut next = |m: u32| xorshift(&mut rng) % m;
        let (mut now_ms, mut at, mut leader) = (0u64, pose(180.0), LeaderState::default());
        let (mut kept_used, mut changed) = (0, 0);
        for step in 0..8000 {
            if step % 8 == 0 {
                now_ms += 10;
                match next(16) {
                    0..=3 => at = pose(next(360) as f32),
                    4..=7 => leader.x_m = next(5) as f32 * 0.5,
                    8 => now_ms += 2500,
                    _ => {}
                }
                me.begin_tick(Instant::from_millis(now_ms), &at, &leader);
                scans.begin_tick(Instant::from_millis(now_ms), &at, &leader);
            }
            let now = Instant::from_millis(now_ms);
            let Some(p) = peers.get_mut(next(roster as u32 - 1) as usize) else {
                continue;
            };
            let goal = next(120);
            let position = match next(10) {
                0 => [next(370) as f32 - 5.0, next(7) as f32 - 3.0],
                _ => [3.0 * goal as f32, 0.0],
            };
            let mut buf = [0u8; 64];
            let len = p
                .sealer
                .seal_beacon(&beacon_body(position, GoalId(goal as u16)), &mut buf)
                .unwrap();
            kept_used += usize::from(me.worst.is_some_and(|w| w.of.now == now));
            scans.worst = None;
            let before = me.candidates.clone();
            let got = me.handle_frame(now, p.id(), &buf[..len]);
            assert_eq!(got, scans.handle_frame(now, p.id(), &buf[..len]), "step {step}");
            assert_eq!(me.candidates, scans.candidates, "step {step}");
            changed += usize::from(me.candidates != before);
        }
        assert!(me.candidates.is_full());
        assert!(kept_used > 2000 && changed > 100, "{kept_used} kept, {changed} changes");
        // The table held still, each thing the scores depend on changed on
        // its own: the slot found must be the fresh scan's every time.
        let (mut replaces, mut t_ms) = (0, now_ms);
        for step in 0..4000 {
            match next(4) {
                0 => at = pose(next(360) as f32),
                1 => leader.x_m = next(5) as f32 * 0.5,
                2 => t_ms += next(2) as u64 * 2000,
                _ => {}
            }
            let now = Instant::from_millis(t_ms);
            me.position_m = [at.x_m, at.y_m];
            me.leader = leader;
            let goal = GoalId(next(120) as u16);
            let (from, position) = (RobotId(1 + next(119) as u16), [next(370) as f32, 0.0]);
            let mut fresh = me.clone();
            fresh.worst = None;
            let slot = me.candidate_slot(now, from, position, goal);
            assert_eq!(slot, fresh.candidate_slot(now, from, position, goal), "step {step}");
            replaces += usize::from(matches!(slot, Some(Slot::Replaces(_))));
        }
        assert!(replaces > 500, "{replaces} replacements found");
    }

    #[test]
    fn test_a_full_candidate_table_keeps_the_best_gains_and_gives_up_the_stale_first() {
        // Robot 0 of a 64-goal grid (8 columns, 1.5 m) around a leader away
        // from the origin hears beacons from 24 peers it proposes to, at
        // scattered positions and goals. It keeps the 8 best by eq. (40),
        // worked out here from the goal positions of eq. (29).
        let roster = 64;
        let formation = || Formation::<64>::grid(roster, 8, 1.5).unwrap();
        let mut me: Robot<64> = gain_robot_with(0, roster, 63, formation());
        let leader = LeaderState {
            x_m: 5.0,
            y_m: -3.0,
            ..LeaderState::default()
        };
        let start = Instant::from_millis(1000);
        me.begin_tick(start, &pose(1.0), &leader);
        let goal_m = |g: u16| {
            let d = formation().displacement(GoalId(g)).unwrap();
            [leader.x_m + d.x_m, leader.y_m + d.y_m]
        };
        let hear = |me: &mut Robot<64>, now: Instant, peer: u16, position_m: [f32; 2], goal: u16| {
            me.keep_candidate(now, RobotId(peer), position_m, GoalId(goal));
        };
        let peers: std::vec::Vec<u16> = (1..roster)
            .filter(|&p| proposes_to(RobotId(0), RobotId(p)))
            .take(24)
            .collect();
        let mut expected: std::vec::Vec<(f32, u16)> = std::vec::Vec::new();
        for (k, &p) in peers.iter().enumerate() {
            let position_m = [(k as f32 * 1.7) % 9.0 - 2.0, (k as f32 * 2.3) % 7.0 - 4.0];
            let goal = (k as u16 * 11) % roster;
            hear(&mut me, start, p, position_m, goal);
            let gain = protocol::criterion::gain(2, [1.0, 0.0], goal_m(63), position_m, goal_m(goal));
            expected.push((gain, p));
        }
        expected.sort_by(|a, b| b.0.total_cmp(&a.0));
        let mut best: std::vec::Vec<u16> = expected.iter().take(CANDIDATES).map(|e| e.1).collect();
        best.sort_unstable();
        let mut kept: std::vec::Vec<u16> = me.candidates().map(|(peer, _, _)| peer.0).collect();
        kept.sort_unstable();
        assert_eq!(kept, best);
        // A peer saying exactly what the worst kept one said does not take its place.
        let worst = expected[CANDIDATES - 1];
        let (k, _) = peers.iter().enumerate().find(|(_, p)| **p == worst.1).unwrap();
        let same = (
            [(k as f32 * 1.7) % 9.0 - 2.0, (k as f32 * 2.3) % 7.0 - 4.0],
            (k as u16 * 11) % roster,
        );
        let newcomer = *peers.last().unwrap() + 2;
        assert!(proposes_to(RobotId(0), RobotId(newcomer)) && !best.contains(&newcomer));
        hear(&mut me, start, newcomer, same.0, same.1);
        assert!(
            me.candidates().all(|(peer, _, _)| peer.0 != newcomer),
            "a tie replaced the worst"
        );
        // A poor one: not kept while the kept are fresh, exactly max_age old
        // included; kept once they are older.
        let max_age = GainSchedule::DEFAULT.max_age;
        // Standing where robot 0 stands, holding its goal: a gain of 0.
        let poor = ([1.0, 0.0], 63);
        let poor_gain = protocol::criterion::gain(2, [1.0, 0.0], goal_m(63), poor.0, goal_m(poor.1));
        assert!(poor_gain < worst.0, "{poor_gain} against {}", worst.0);
        hear(&mut me, start + max_age, newcomer, poor.0, poor.1);
        assert!(
            me.candidates().all(|(peer, _, _)| peer.0 != newcomer),
            "kept against fresh ones"
        );
        hear(
            &mut me,
            start + max_age + Duration::from_millis(1),
            newcomer,
            poor.0,
            poor.1,
        );
        assert!(
            me.candidates().any(|(peer, _, _)| peer.0 == newcomer),
            "not kept against stale ones"
        );
    }

    #[test]
    fn test_a_beacon_with_bad_data_changes_nothing() {
        let mut a = gain_robot(0, 3, 0);
        let mut b = gain_robot(2, 3, 2);
        let now = Instant::from_millis(2000);
        while let Some((token, _)) = b.poll_persist() {
            b.handle_persisted(token);
        }
        for (pos, goal) in [
            ([f32::NAN, 0.0], 1),
            ([0.0, f32::INFINITY], 1),
            ([0.0, 0.0], 9),
            ([0.0, 0.0], 3),
        ] {
            let mut buf = [0u8; 64];
            let len = b.sealer.seal_beacon(&beacon_body(pos, GoalId(goal)), &mut buf).unwrap();
            assert_eq!(a.handle_frame(now, b.id(), &buf[..len]), Err(RxError::Beacon));
        }
        assert_eq!(a.candidates().count(), 0);
    }

    #[test]
    fn test_formation_rejects_bad_input() {
        assert_eq!(
            Formation::<1>::new(&[Point::default(), Point::default()]).unwrap_err(),
            AgentError::TooManyGoals
        );
        assert_eq!(
            Formation::<4>::new(&[Point {
                x_m: f32::NAN,
                y_m: 0.0
            }])
            .unwrap_err(),
            AgentError::NonFiniteGoal
        );
    }

    #[test]
    fn test_record_naming_unknown_goal_is_rejected() {
        let r = boot(0, 2, true, &KEY, BootRecords::fresh(GoalId(5), ENTROPY), Instant::ZERO);
        assert_eq!(r.unwrap_err(), AgentError::GoalOutOfRange);
    }

    #[test]
    fn test_disabled_schedule_never_sends() {
        let (mut a, mut b) = (robot(0, 0, false), robot(1, 1, false));
        for k in 0..100u64 {
            let now = tick(&mut a, &mut b, k, (3.0, 0.0));
            assert_eq!(settle(&mut a, &mut b, now), 0);
        }
        assert_eq!((a.owned_goal(), b.owned_goal()), (GoalId(0), GoalId(1)));
    }

    #[test]
    fn test_swap_happens_when_it_helps_and_controller_follows() {
        // Robot 0 stands on goal 1 and robot 1 on goal 0: criterion (32) says swap.
        let (mut a, mut b) = (robot(0, 0, true), robot(1, 1, true));
        let mut swapped_at = None;
        for k in 0..100u64 {
            let now = tick(&mut a, &mut b, k, (3.0, 0.0));
            settle(&mut a, &mut b, now);
            if a.owned_goal() == GoalId(1) && swapped_at.is_none() {
                swapped_at = Some(k);
            }
        }
        assert!(
            swapped_at.is_some_and(|k| k < 20),
            "one attempt per 0.1 s: {swapped_at:?}"
        );
        assert_eq!((a.owned_goal(), b.owned_goal()), (GoalId(1), GoalId(0)));
        // The controller now tracks the new goal: robot 0 is on it, so v is small.
        let out = a.control(Instant::from_millis(1000), &Sensors::new(pose(3.0)));
        assert!(out.errors.p.norm() < 1e-6, "{:?}", out.errors.p);
    }

    /// Robots 0 (on goal 0) and 1 (on goal 1) with the start-up hold.
    fn held_pair(quiet_ms: u64, max_ms: u64, enabled: bool) -> (Robot<8>, Robot<8>) {
        let (mut a, mut b) = (robot(0, 0, enabled), robot(1, 1, enabled));
        for r in [&mut a, &mut b] {
            r.schedule.start_quiet = Duration::from_millis(quiet_ms);
            r.schedule.start_hold_max = Duration::from_millis(max_ms);
        }
        (a, b)
    }

    /// Robot `r`'s step at `now` from 5 m behind every goal: whether the
    /// controller commands motion, and whether the motors get it (wheels or
    /// the motion they produce); the hold stops only the second.
    fn wheels_far(r: &mut Robot<8>, now: Instant) -> (bool, bool) {
        let out = r.control(now, &Sensors::new(pose(-5.0)));
        let driven = out.command.v_mps != 0.0;
        let wheels = out.wheels.right_radps != 0.0 || out.wheels.left_radps != 0.0;
        let applied = out.applied.v_mps != 0.0 || out.applied.omega_radps != 0.0;
        (driven, wheels || applied)
    }

    #[test]
    fn test_start_hold_stops_the_wheels_until_no_commit_for_start_quiet_then_never_again() {
        // Robot 0 stands on goal 1 and robot 1 on goal 0: they swap at once,
        // which starts the quiet second again.
        let (mut a, mut b) = held_pair(1000, 10_000, true);
        let mut committed_ms = None;
        for k in 0..300u64 {
            let now = tick(&mut a, &mut b, k, (3.0, 0.0));
            settle(&mut a, &mut b, now);
            if b.owned_goal() == GoalId(0) && committed_ms.is_none() {
                committed_ms = Some(10 * k);
            }
            let (driven, wheels) = wheels_far(&mut b, now);
            assert!(driven, "the step itself still runs (diagnostics kept) at {k}");
            let quiet_from = committed_ms.unwrap_or(0);
            assert_eq!(
                wheels,
                10 * k >= quiet_from + 1000,
                "tick {k}, commit at {committed_ms:?} ms"
            );
        }
        assert!(committed_ms.is_some_and(|t| t > 0 && t < 500), "{committed_ms:?}");
        // Moving now: a later commit does not stop it again.
        let late = Instant::from_millis(3000);
        b.last_commit = late;
        assert!(!b.holding(late));
        assert!(wheels_far(&mut b, late).1);
    }

    #[test]
    fn test_start_hold_ends_at_its_maximum_and_starts_again_at_each_boot() {
        let (_, mut b) = held_pair(1000, 400, true);
        for ms in [0, 100, 399] {
            b.last_commit = Instant::from_millis(ms);
            assert!(b.holding(Instant::from_millis(ms)), "{ms} ms");
        }
        // Still within the quiet time of the last commit, but past the maximum.
        b.last_commit = Instant::from_millis(399);
        assert!(!b.holding(Instant::from_millis(400)));
        assert!(wheels_far(&mut b, Instant::from_millis(410)).1);
        // A reboot is a new start: the robot holds again, from the reboot.
        let records = rebooted_records(&b);
        b.reboot(records, Instant::from_millis(5000)).unwrap();
        assert!(b.holding(Instant::from_millis(5000)));
        assert!(!wheels_far(&mut b, Instant::from_millis(5100)).1);
        assert!(wheels_far(&mut b, Instant::from_millis(5400)).1);
    }

    /// Robot `r`'s step at `(x_m, y_m)`, away from every goal, with one
    /// neighbour `offset_m` from it: whether the motors get the motion.
    fn wheels_with_neighbour(r: &mut Robot<8>, now: Instant, (x_m, y_m): (f32, f32), offset_m: (f32, f32)) -> bool {
        let mut sensors = Sensors::new(Pose {
            x_m,
            y_m,
            theta_rad: 0.0,
        });
        let q = Point {
            x_m: x_m + offset_m.0,
            y_m: y_m + offset_m.1,
        };
        sensors.neighbours.insert(sensors.pose.position(), q);
        let out = r.control(now, &sensors);
        out.wheels.right_radps != 0.0 || out.wheels.left_radps != 0.0
    }

    #[test]
    fn test_a_neighbour_inside_the_avoidance_region_ends_the_start_hold_for_good() {
        let (_, mut b) = held_pair(1000, 10_000, true);
        let radius_m = b.controller().params().avoidance_radius_m;
        let ms = Instant::from_millis;
        // Exactly R away is outside: eq. (3)'s region is r < l < R.
        assert!(
            !wheels_with_neighbour(&mut b, ms(0), (0.0, 1.0), (radius_m, 0.0)),
            "at R: held"
        );
        // 1.06 R away on a diagonal, from a robot off both axes.
        let outside = 0.75 * radius_m;
        assert!(
            !wheels_with_neighbour(&mut b, ms(10), (-5.0, 1.0), (outside, outside)),
            "outside R: held"
        );
        assert!(!wheels_far(&mut b, ms(20)).1, "still held");
        let inside = 0.65 * radius_m;
        assert!(
            wheels_with_neighbour(&mut b, ms(30), (0.1, 1.0), (inside, inside)),
            "0.92 R away: both robots of the pair must react"
        );
        assert!(
            wheels_far(&mut b, ms(40)).1,
            "the hold stays ended once the neighbour has gone"
        );
    }

    #[test]
    fn test_no_start_hold_without_the_exchange_or_with_zero_quiet() {
        let (_, mut off) = held_pair(1000, 10_000, false);
        assert!(wheels_far(&mut off, Instant::ZERO).1, "exchange disabled: no hold");
        let (_, mut zero) = held_pair(0, 0, true);
        assert!(
            wheels_far(&mut zero, Instant::ZERO).1,
            "start_quiet = 0: the paper's behaviour"
        );
    }

    #[test]
    fn test_no_swap_when_it_does_not_help() {
        let (mut a, mut b) = (robot(0, 0, true), robot(1, 1, true));
        for k in 0..100u64 {
            let now = tick(&mut a, &mut b, k, (0.1, 2.9));
            settle(&mut a, &mut b, now);
        }
        assert_eq!((a.owned_goal(), b.owned_goal()), (GoalId(0), GoalId(1)));
    }

    #[test]
    fn test_non_finite_pose_does_not_propose() {
        let (mut a, mut b) = (robot(0, 0, true), robot(1, 1, true));
        let leader = LeaderState::default();
        for k in 0..50u64 {
            let now = Instant::from_millis(10 * k);
            a.begin_tick(
                now,
                &Pose {
                    x_m: f32::NAN,
                    y_m: 0.0,
                    theta_rad: 0.0,
                },
                &leader,
            );
            let mut buf = [0u8; 64];
            assert!(a.poll_transmit(now, &mut buf).is_none());
            b.begin_tick(now, &pose(0.0), &leader);
        }
        let _ = settle(&mut a, &mut b, Instant::from_millis(500));
        assert_eq!(a.owned_goal(), GoalId(0));
    }

    /// Robot 0 on goal 1 and robot 1 on goal 0 (a swap helps); returns the
    /// frames robot 0 sent while they swapped.
    fn swap_once(a: &mut Robot<8>, b: &mut Robot<8>) -> std::vec::Vec<std::vec::Vec<u8>> {
        let mut heard = std::vec::Vec::new();
        for k in 0..100u64 {
            let now = tick(a, b, k, (3.0, 0.0));
            heard.extend(settle_heard(a, b, now).1);
        }
        heard
    }

    #[test]
    fn test_frames_on_the_air_are_sealed_and_fit_the_radio() {
        let (mut a, mut b) = (robot(0, 0, true), robot(1, 1, true));
        let heard = swap_once(&mut a, &mut b);
        assert_eq!((a.owned_goal(), b.owned_goal()), (GoalId(1), GoalId(0)));
        assert!(!heard.is_empty());
        for f in &heard {
            assert!(
                protocol::auth::Envelope::parse(f).is_some(),
                "every frame is an envelope or a notice"
            );
            assert!(f.len() <= protocol::wire::MAX_FRAME, "{} bytes", f.len());
            // No plaintext frame decodes from what is on the air.
            assert!(protocol::wire::decode(f).is_err());
        }
        // The first frames meet a robot whose salt the sender has not
        // learned: refused, and answered with notices, never replays.
        let (ca, cb) = (a.auth_counters(), b.auth_counters());
        assert!(ca.notices_sent + cb.notices_sent >= 1, "{ca:?} {cb:?}");
        assert_eq!(ca.replayed + cb.replayed + ca.rewound + cb.rewound, 0);
        assert!(ca.accepted > 0 && cb.accepted > 0);
    }

    #[test]
    fn test_replayed_and_forged_frames_change_nothing() {
        let (mut a, mut b) = (robot(0, 0, true), robot(1, 1, true));
        let heard = swap_once(&mut a, &mut b);
        let before = (a.owned_goal(), b.owned_goal(), *a.swap().record(), *b.swap().record());
        let refused_before = |r: &Robot<8>| r.auth_counters().replayed + r.auth_counters().bad_tag;
        let refused_at_start = refused_before(&a) + refused_before(&b);
        let now = Instant::from_millis(2000);
        for f in &heard {
            // Every old frame again, to both: replays, never accepted.
            for r in [&mut a, &mut b] {
                let from = RobotId(1 - r.id().0);
                match r.handle_frame(now, from, f) {
                    Err(e) => assert!(matches!(e, RxError::Auth(_)), "{e:?}"),
                    // A notice is not bound to its receiver: it only teaches a salt.
                    Ok(()) => assert!(protocol::auth::is_notice(f), "a replayed frame was accepted"),
                }
            }
            // The same frame with one bit flipped: forged.
            let mut t = f.clone();
            let last = t.len() - 1;
            t[last] ^= 1;
            let to = protocol::RobotId(u16::from_le_bytes([t[5], t[6]]));
            let r = if to == a.id() { &mut a } else { &mut b };
            let from = RobotId(1 - r.id().0);
            assert_eq!(r.handle_frame(now, from, &t), Err(RxError::Auth(OpenError::BadTag)));
        }
        // Every data frame was refused by its receiver (as a replay, or, for
        // those once sealed before the salts were known, as a bad tag), and
        // its flipped copy as a bad tag.
        let data = heard.iter().filter(|f| !protocol::auth::is_notice(f)).count() as u32;
        assert!(a.auth_counters().replayed + b.auth_counters().replayed > 0);
        assert!(refused_before(&a) + refused_before(&b) - refused_at_start >= 2 * data);
        assert_eq!(
            before,
            (a.owned_goal(), b.owned_goal(), *a.swap().record(), *b.swap().record())
        );
    }

    #[test]
    fn test_a_robot_with_another_key_never_swaps() {
        let mut a = robot(0, 0, true);
        let other_key = SwarmKey::new(0x5A, [0x43; 32]);
        let mut b = boot(
            1,
            2,
            true,
            &other_key,
            BootRecords::fresh(GoalId(1), ENTROPY),
            Instant::ZERO,
        )
        .unwrap();
        swap_once(&mut a, &mut b);
        assert_eq!((a.owned_goal(), b.owned_goal()), (GoalId(0), GoalId(1)));
        assert!(a.auth_counters().bad_tag > 0 && b.auth_counters().bad_tag > 0);
        assert_eq!(a.auth_counters().accepted + b.auth_counters().accepted, 0);
    }

    #[test]
    fn test_frames_wait_for_a_durable_counter() {
        let (mut a, mut b) = (robot(0, 0, true), robot(1, 1, true));
        let leader = LeaderState::default();
        let mut buf = [0u8; 64];
        // A host that never persists: the swap record is persisted, the
        // sealer's first reservation is not, so nothing leaves.
        let mut held = std::vec::Vec::new();
        for k in 0..20u64 {
            let now = Instant::from_millis(10 * k);
            a.begin_tick(now, &pose(3.0), &leader);
            while let Some((token, p)) = a.poll_persist() {
                if p.kind() == RecordKind::Sealer {
                    held.push(token);
                } else {
                    a.handle_persisted(token);
                }
            }
            assert!(
                a.poll_transmit(now, &mut buf).is_none(),
                "sent without a durable counter"
            );
        }
        assert!(!a.swap().is_idle(), "robot 0 proposed and holds its frame");
        for token in held {
            a.handle_persisted(token);
        }
        while let Some((token, _)) = b.poll_persist() {
            b.handle_persisted(token);
        }
        let now = Instant::from_millis(200);
        let (to, len) = a.poll_transmit(now, &mut buf).expect("the held Propose goes out");
        let env = protocol::auth::Envelope::parse(&buf[..len]).expect("an envelope");
        assert_eq!((to, env.to, env.notice), (b.id(), b.id(), false));
        // B has not learned A's salt yet: it answers with a notice.
        assert_eq!(
            b.handle_frame(now, a.id(), &buf[..len]),
            Err(RxError::Auth(OpenError::BadTag))
        );
        assert!(
            b.poll_transmit(now, &mut buf)
                .is_some_and(|(to, len)| to == a.id() && protocol::auth::is_notice(&buf[..len]))
        );
    }

    #[test]
    fn test_grid_formation_places_goals_in_rows_centred_on_the_leader() {
        let g: Formation<1> = Formation::grid(5, 2, 1.5).unwrap();
        let at = |m: u16| g.displacement(GoalId(m)).map(|p| (p.x_m, p.y_m));
        // Three rows of two (the last short), 1.5 m apart, centred.
        assert_eq!(g.len(), 5);
        assert_eq!(at(0), Some((-0.75, -1.5)));
        assert_eq!(at(1), Some((0.75, -1.5)));
        assert_eq!(at(2), Some((-0.75, 0.0)));
        assert_eq!(at(4), Some((-0.75, 1.5)));
        assert_eq!(at(5), None);
        // 10 000 goals in a formation of capacity 1: the grid holds no table.
        let big: Formation<1> = Formation::grid(10_000, 100, 1.5).unwrap();
        assert_eq!(
            big.displacement(GoalId(9_999)).map(|p| (p.x_m, p.y_m)),
            Some((74.25, 74.25))
        );
        // More columns than goals is one row.
        let row: Formation<1> = Formation::grid(3, 10, 1.0).unwrap();
        assert_eq!(row.displacement(GoalId(2)).map(|p| (p.x_m, p.y_m)), Some((1.0, 0.0)));
        for (count, columns, spacing) in [(0, 1, 1.0), (1, 0, 1.0), (65_535, 1, 1.0)] {
            assert_eq!(
                Formation::<1>::grid(count, columns, spacing).unwrap_err(),
                AgentError::BadShape
            );
        }
        for spacing in [0.0, -1.0, f32::NAN, f32::INFINITY] {
            assert_eq!(
                Formation::<1>::grid(4, 2, spacing).unwrap_err(),
                AgentError::NonFiniteGoal
            );
        }
    }

    #[test]
    fn test_a_robot_of_a_10000_goal_grid_boots_on_any_goal_of_it() {
        let boot_on = |goal: u16| {
            Robot::<1>::new(
                RobotId(9_999),
                ControlParams::paper(),
                Platform::paper(true),
                Formation::grid(10_000, 100, 1.5).unwrap(),
                Schedule {
                    enabled: true,
                    period: Duration::from_millis(100),
                    roster: 10_000,
                    seed: 7,
                    partners: Partners::Gain(GainSchedule::DEFAULT),
                    start_quiet: Duration::ZERO,
                    start_hold_max: Duration::ZERO,
                },
                SwapConfig::DEFAULT,
                &KEY,
                BootRecords::fresh(GoalId(goal), ENTROPY),
                Instant::ZERO,
            )
        };
        assert!(boot_on(9_999).is_ok());
        assert_eq!(boot_on(10_000).unwrap_err(), AgentError::GoalOutOfRange);
    }

    #[test]
    fn test_a_roster_far_larger_than_the_link_table_boots() {
        // The link holds PEERS windows, whatever the roster (protocol::auth,
        // "A bounded table of peers"); a robot of 65 535 boots like one of 2.
        for roster in [10, 1_000, u16::MAX] {
            let r = boot(
                0,
                roster,
                true,
                &KEY,
                BootRecords::fresh(GoalId(0), ENTROPY),
                Instant::ZERO,
            );
            assert!(r.is_ok(), "roster {roster}: {r:?}");
        }
    }

    #[test]
    fn test_a_rebooted_robot_is_reached_again_after_one_notice() {
        let (mut a, mut b) = (robot(0, 0, true), robot(1, 1, true));
        swap_once(&mut a, &mut b);
        assert_eq!((a.owned_goal(), b.owned_goal()), (GoalId(1), GoalId(0)));
        // B reboots from its flash: new epoch and salt, empty replay windows.
        let mut b = boot(1, 2, true, &KEY, rebooted_records(&b), Instant::from_millis(1000)).unwrap();
        // Robot 0 now stands on goal 0 and robot 1 on goal 1: a swap helps again.
        let mut swapped = None;
        for k in 100..200u64 {
            let now = tick(&mut a, &mut b, k, (0.0, 3.0));
            settle(&mut a, &mut b, now);
            if a.owned_goal() == GoalId(0) && swapped.is_none() {
                swapped = Some(k);
            }
        }
        assert_eq!(b.link_epoch(), Some(1));
        assert!(b.auth_counters().notices_sent >= 1, "{:?}", b.auth_counters());
        assert!(swapped.is_some(), "never swapped after the reboot");
        assert_eq!((a.owned_goal(), b.owned_goal()), (GoalId(0), GoalId(1)));
    }

    #[test]
    fn test_reboot_in_place_is_a_new_boot() {
        let (mut a, mut b) = (robot(0, 0, true), robot(1, 1, true));
        swap_once(&mut a, &mut b);
        let records = rebooted_records(&b);
        let now = Instant::from_millis(1000);
        let mut fresh = boot(1, 2, true, &KEY, records, now).unwrap();
        b.reboot(records, now).unwrap();
        assert_eq!(std::format!("{b:?}"), std::format!("{fresh:?}"));
        let mut bad = records;
        bad.swap.goal = GoalId(7);
        assert_eq!(fresh.reboot(bad, now), Err(AgentError::GoalOutOfRange));
    }

    /// What a drain handed out, in order.
    #[derive(Debug, Clone, PartialEq)]
    enum Io {
        Persist(RecordKind),
        Transmit(RobotId, std::vec::Vec<u8>),
        Event(Event),
    }

    /// A [`DrainIo`] that logs, and crashes at the `crash_at`-th persist.
    #[derive(Default)]
    struct Log {
        items: std::vec::Vec<Io>,
        crash_at: Option<usize>,
        persists: usize,
    }

    impl DrainIo for Log {
        fn persist(&mut self, record: &Persist) -> PersistOutcome {
            self.items.push(Io::Persist(record.kind()));
            self.persists += 1;
            if self.crash_at == Some(self.persists) {
                PersistOutcome::Crashed
            } else {
                PersistOutcome::Durable
            }
        }

        fn transmit(&mut self, to: RobotId, frame: &[u8]) {
            self.items.push(Io::Transmit(to, frame.to_vec()));
        }

        fn event(&mut self, event: Event) {
            self.items.push(Io::Event(event));
        }
    }

    /// A beacon left unheeded leaves a drain nothing new: a drain right
    /// after it hands out what a drain right before it would have, whether
    /// the robot had something to drain or not (a host that runs thousands
    /// of robots drains only the receivers of a frame it heeded). Robot 0
    /// of 40 with 4 windows hears beacons from random peers while it moves,
    /// proposes and beacons on its own schedule, and is drained now and then.
    #[test]
    fn test_an_unheeded_beacon_leaves_a_drain_nothing_new() {
        let roster = 40;
        let (mut me, mut peers) = beacon_swarm(roster);
        let mut rng = 0x1b87_3593_u32;
        let mut next = |m: u32| xorshift(&mut rng) % m;
        let (mut idle, mut busy) = (0, 0);
        for step in 0..3000u64 {
            let now = Instant::from_millis(10 * step);
            me.begin_tick(now, &pose(next(120) as f32), &LeaderState::default());
            let Some(p) = peers.get_mut(next(roster as u32 - 1) as usize) else {
                continue;
            };
            let position = [next(130) as f32 - 5.0, next(7) as f32 - 3.0];
            let mut buf = [0u8; 64];
            let len = p
                .sealer
                .seal_beacon(&beacon_body(position, GoalId(next(40) as u16)), &mut buf)
                .unwrap();
            let before = me.clone();
            if me.handle_frame(now, p.id(), &buf[..len]) == Err(RxError::Unheeded) {
                let (mut after_log, mut before_log) = (Log::default(), Log::default());
                me.clone().drain(now, &mut after_log);
                before.clone().drain(now, &mut before_log);
                assert_eq!(after_log.items, before_log.items, "step {step}");
                if before_log.items.is_empty() {
                    idle += 1;
                } else {
                    busy += 1;
                }
            }
            if next(8) == 0 {
                me.drain(now, &mut Log::default());
            }
        }
        assert!(idle > 200 && busy > 200, "{idle} idle, {busy} with something to drain");
    }

    /// 0 persist, 1 transmit, 2 event.
    fn rank(io: &Io) -> u8 {
        match io {
            Io::Persist(_) => 0,
            Io::Transmit(..) => 1,
            Io::Event(_) => 2,
        }
    }

    #[test]
    fn test_drain_persists_then_transmits_then_releases_events() {
        let (mut a, mut b) = (robot(0, 0, true), robot(1, 1, true));
        let (mut saw_all_three, mut committed) = (false, false);
        for k in 0..100u64 {
            let now = tick(&mut a, &mut b, k, (3.0, 0.0));
            for _ in 0..20 {
                let (mut la, mut lb) = (Log::default(), Log::default());
                let (da, db) = (a.drain(now, &mut la), b.drain(now, &mut lb));
                for (d, log, to) in [(da, &la, &mut b), (db, &lb, &mut a)] {
                    assert_eq!(d.did_work, !log.items.is_empty());
                    assert!(!d.crashed && !d.bound_hit, "{d:?}");
                    assert!(
                        log.items.windows(2).all(|w| rank(&w[0]) <= rank(&w[1])),
                        "{:?}",
                        log.items
                    );
                    saw_all_three |= [0, 1, 2].iter().all(|r| log.items.iter().any(|i| rank(i) == *r));
                    for item in &log.items {
                        match item {
                            Io::Transmit(dest, frame) => {
                                assert_eq!(*dest, to.id());
                                let _ = to.handle_frame(now, RobotId(1 - to.id().0), frame);
                            }
                            Io::Event(Event::Committed { .. }) => committed = true,
                            _ => {}
                        }
                    }
                }
                if la.items.is_empty() && lb.items.is_empty() {
                    break;
                }
            }
        }
        assert!(committed, "the robots swapped through drain alone");
        assert!(saw_all_three, "one drain persisted, sent and released an event");
        assert_eq!((a.owned_goal(), b.owned_goal()), (GoalId(1), GoalId(0)));
    }

    #[test]
    fn test_a_crashed_persist_stops_the_drain_before_any_frame() {
        let mut a = robot(0, 0, true);
        let now = Instant::from_millis(200);
        a.begin_tick(now, &pose(3.0), &LeaderState::default());
        let mut log = Log {
            crash_at: Some(1),
            ..Log::default()
        };
        let d = a.drain(now, &mut log);
        assert_eq!(
            d,
            Drained {
                did_work: true,
                crashed: true,
                bound_hit: false
            }
        );
        assert_eq!(log.items.len(), 1, "{:?}", log.items);
        assert!(matches!(log.items[0], Io::Persist(_)));
        // The robot never learned the write finished: nothing may leave yet.
        let mut buf = [0u8; MAX_FRAME];
        assert!(a.poll_transmit(now, &mut buf).is_none());
        // A drain with nothing to do did no work.
        let mut idle = robot(1, 1, false);
        let mut log = Log::default();
        let _ = idle.drain(now, &mut log);
        assert_eq!(idle.drain(now, &mut Log::default()), Drained::default());
    }

    #[test]
    fn test_drain_stops_at_its_bound_and_loses_nothing() {
        let mut a = robot(0, 0, true);
        let now = Instant::from_millis(200);
        a.begin_tick(now, &pose(3.0), &LeaderState::default());
        // Two records wait (the swap record with the proposal's sequence
        // number, the sealer's first reservation); persist one per drain.
        let mut first = Log::default();
        let d = a.drain_bounded(now, &mut first, [1, 8, 8]);
        assert!(d.bound_hit && d.did_work && !d.crashed, "{d:?}");
        assert_eq!(
            first.items.len(),
            1,
            "frames wait for the second record: {:?}",
            first.items
        );
        let mut second = Log::default();
        let d = a.drain_bounded(now, &mut second, [1, 8, 8]);
        assert!(d.bound_hit, "{d:?}");
        assert!(matches!(second.items[0], Io::Persist(_)));
        assert_ne!(first.items[0], second.items[0], "each record once");
        assert!(
            matches!(second.items[1..], [Io::Transmit(..)]),
            "the Propose leaves once both are durable: {:?}",
            second.items
        );
        // Nothing left.
        assert!(!a.drain(now, &mut Log::default()).did_work);
    }

    #[test]
    fn test_key_is_not_printed() {
        let text = std::format!("{KEY:?} {:?}", robot(0, 0, true));
        assert!(!text.contains("66, 66"), "{text}");
    }
}
