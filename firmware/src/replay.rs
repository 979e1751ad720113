//! Replay of one robot's recorded inputs, shared by the host and the MCU image.
//!
//! A *tape* holds everything one robot's agent was given during a host-sim
//! run, in the order the calls were made: its configuration, then every
//! `begin_tick`, received frame, drain of its protocol outputs and control
//! step, each with its time ([`TapeEvent`], the one type of a recorded
//! firmware call: the host records them, the tape stores them, the replay
//! decodes them). [`replay`] feeds a tape to a fresh [`Robot`] and hands every
//! output it produces (wheel speeds, records to persist, frames sent,
//! protocol events) to a [`Harness`] as one postcard-encoded [`OutRecord`],
//! and folds them into a [`Digest`]. The host and the Cortex-M4F image run
//! this same code on the same tape, so their output streams can be compared
//! byte for byte.
//!
//! Nothing here allocates or panics on any input: a tape is decoded from a
//! byte slice with postcard's `take_from_bytes`, and a malformed one is a
//! [`TapeError`] with the offset where decoding stopped.
//!
//! # Tape format (version 9)
//!
//! ```text
//! "KWTP" TAPE_VERSION:u8                      magic and version, then postcard records:
//! HeaderRecord                                robot, schedule, control, platform, swap
//!                                             config, swarm key, boot time, boot records
//!                                             (version 5: with the boot's entropy; version 6: the
//!                                             schedule says how partners are chosen; version 8:
//!                                             with its beacon slow-down and backoff; version 9:
//!                                             swap records of record version 3),
//!                                             goal count, grid (version 7: None, or the
//!                                             columns and spacing of a grid formation)
//! Point × goal count                          the displacements d_m (eq. 29); none
//!                                             for a grid, which is its three numbers
//! Entry::Call(CallRecord) ...                 one per recorded call, in order; a
//!   Point × n                                 Control call (now, pose, n:u8) is followed
//!                                             by its n neighbours, in insertion order
//! Entry::End(End)                             what the host's replay produced
//! ```
//!
//! No record holds a whole neighbour list: the replay decodes a Control
//! call's neighbours one at a time straight into the robot's [`Sensors`].
//! (These bytes are those of the first version-3 tapes, where the list was
//! one postcard `Vec`: its varint length is the same byte as `n` for n ≤ 127.)
//!
//! Every record is plain postcard (varint integers, `f32` as 4 bytes LE,
//! enums as a varint variant index); the enums are append-only, and the
//! golden-byte tests below pin every kind of record.
//!
//! A tape is test data that stands in for a robot's configuration store, so
//! it carries the (simulation's) swarm key; the firmware never holds one of
//! its own. Frames on a tape are sealed, exactly as they were on the air.

use crate::agent::{AgentError, BootRecords, DrainIo, Formation, Persist, PersistOutcome, Robot, Schedule, SwarmKey};
#[cfg(test)]
use crate::agent::{GainSchedule, Partners};
use crate::controller::{Fault, Output};
use crate::neighbours::MAX_NEIGHBOURS;
use crate::params::{ControlParams, Platform};
use crate::types::{LeaderState, Point, Pose, Sensors, Wheels};
use heapless::Vec;
use postcard::experimental::max_size::MaxSize;
use protocol::swap::{Event, SwapConfig};
use protocol::wire::MAX_FRAME;
use protocol::{Instant, RobotId};
use serde::{Deserialize, Serialize};

pub use crate::digest::{Digest, Emit};

/// First bytes of every tape.
pub const TAPE_MAGIC: [u8; 4] = *b"KWTP";
/// Version byte after the magic. Bump it on any incompatible change.
pub const TAPE_VERSION: u8 = 10;
/// Largest encoded [`OutRecord`] (its postcard `MaxSize`).
pub const OUT_RECORD_MAX: usize = OutRecord::POSTCARD_MAX_SIZE;
/// Largest encoded tape [`Entry`] (a Control call's neighbours are records of their own).
pub const ENTRY_MAX: usize = Entry::POSTCARD_MAX_SIZE;
/// Largest encoded header record.
pub const HEADER_MAX: usize = HeaderRecord::POSTCARD_MAX_SIZE;
/// Bytes of one encoded goal displacement or neighbour (two `f32`, fixed
/// width in postcard).
const GOAL_LEN: usize = Point::POSTCARD_MAX_SIZE;

/// Why a tape could not be recorded or replayed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TapeError {
    /// The magic or version is wrong.
    NotATape,
    /// The tape ended inside a record.
    Truncated {
        /// Byte offset where the incomplete record starts.
        at: usize,
    },
    /// A record does not decode (unknown variant, bad bool, over capacity, ...).
    Malformed {
        /// Byte offset where the record starts.
        at: usize,
    },
    /// A frame or neighbour list is larger than a tape event holds.
    TooLong,
    /// The tape has no End record.
    NoEnd,
    /// The configuration is rejected by the agent.
    Agent(AgentError),
    /// A drain stopped at one of its bounds (`agent::DRAIN_MAX_*`).
    DrainUnbounded,
    /// A record did not fit its buffer (cannot happen: buffers are its `MaxSize`).
    Encode,
}

impl core::fmt::Display for TapeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            TapeError::NotATape => write!(f, "not a version-{TAPE_VERSION} tape"),
            TapeError::Truncated { at } => write!(f, "tape truncated in the record at byte {at}"),
            TapeError::Malformed { at } => write!(f, "malformed record at byte {at}"),
            TapeError::TooLong => f.write_str("a frame or neighbour list is too long for a tape event"),
            TapeError::NoEnd => f.write_str("tape has no End record"),
            TapeError::Agent(e) => write!(f, "agent rejects the tape's configuration: {e}"),
            TapeError::DrainUnbounded => f.write_str("a drain stopped at its bound"),
            TapeError::Encode => f.write_str("a record did not fit its buffer"),
        }
    }
}

/// The wrapped [`AgentError`]'s message is part of `Display`, so `source` is
/// left at `None` (a reporter would otherwise print it twice).
impl core::error::Error for TapeError {}

/// The tape's first record: the agent's configuration.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, MaxSize)]
struct HeaderRecord {
    robot: RobotId,
    schedule: Schedule,
    params: ControlParams,
    platform: Platform,
    swap: SwapConfig,
    key: SwarmKey,
    boot: Instant,
    records: BootRecords,
    goals: u16,
    grid: Option<GridRecord>,
}

/// A grid formation on a tape ([`Formation::grid`]): the goal count is the
/// header's, and no displacement follows the header.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, MaxSize)]
pub struct GridRecord {
    /// Goals per row.
    pub columns: u16,
    /// Between neighbouring goals, m.
    pub spacing_m: f32,
}

/// Decodes one `T` from the front of `bytes`, which start at tape offset `at`;
/// returns it and the rest.
fn take<'a, T: Deserialize<'a>>(bytes: &'a [u8], at: usize) -> Result<(T, &'a [u8]), TapeError> {
    postcard::take_from_bytes(bytes).map_err(|e| match e {
        postcard::Error::DeserializeUnexpectedEnd => TapeError::Truncated { at },
        _ => TapeError::Malformed { at },
    })
}

/// Encodes `value` into `buf` and hands the bytes to `out`.
fn put<T: Serialize>(out: &mut impl Emit, value: &T, buf: &mut [u8]) -> Result<(), TapeError> {
    let bytes = postcard::to_slice(value, buf).map_err(|_| TapeError::Encode)?;
    out.emit(bytes);
    Ok(())
}

/// The agent's configuration as stored at the head of a tape.
#[derive(Clone, Copy, Debug)]
pub struct Header<'a> {
    /// The robot the tape was recorded for.
    pub robot: RobotId,
    /// Its exchange schedule.
    pub schedule: Schedule,
    /// Controller parameters.
    pub params: ControlParams,
    /// Platform constants.
    pub platform: Platform,
    /// Protocol tuning.
    pub swap: SwapConfig,
    /// When the robot booted.
    pub boot: Instant,
    /// The swarm key of its configuration.
    pub key: SwarmKey,
    /// The durable records it booted from.
    pub records: BootRecords,
    /// The goal displacements, `count` postcard `Point`s of [`GOAL_LEN`]
    /// bytes (none for a grid).
    goals: &'a [u8],
    goal_count: u16,
    grid: Option<GridRecord>,
}

impl Header<'_> {
    /// Number of goals of the formation.
    pub fn goal_count(&self) -> usize {
        usize::from(self.goal_count)
    }

    /// The grid, if the formation is one.
    pub fn grid(&self) -> Option<GridRecord> {
        self.grid
    }

    /// Displacement d_m of goal `m` (eq. 29).
    pub fn goal(&self, m: usize) -> Option<Point> {
        if let Some(g) = self.grid {
            let m = u16::try_from(m).ok()?;
            let grid: Formation<1> = Formation::grid(self.goal_count, g.columns, g.spacing_m).ok()?;
            return grid.displacement(protocol::GoalId(m));
        }
        let at = m.checked_mul(GOAL_LEN)?;
        postcard::from_bytes(self.goals.get(at..at.checked_add(GOAL_LEN)?)?).ok()
    }

    /// The formation, if it fits `GOALS` (a grid always does).
    pub fn formation<const GOALS: usize>(&self) -> Result<Formation<GOALS>, TapeError> {
        if let Some(g) = self.grid {
            return Formation::grid(self.goal_count, g.columns, g.spacing_m).map_err(TapeError::Agent);
        }
        // `parse` checked that every entry decodes; NaN would be refused anyway.
        let points = self.goals.chunks_exact(GOAL_LEN).map(|c| {
            postcard::from_bytes(c).unwrap_or(Point {
                x_m: f32::NAN,
                y_m: f32::NAN,
            })
        });
        Formation::from_points(points).map_err(TapeError::Agent)
    }

    /// Reboots `robot` (booted from this header) in place to the recorded
    /// boot state, without a second agent on the stack.
    pub fn reboot<const GOALS: usize>(&self, robot: &mut Robot<GOALS>) -> Result<(), TapeError> {
        robot.reboot(self.records, self.boot).map_err(TapeError::Agent)
    }

    /// A robot booted as the recorded one was.
    pub fn boot<const GOALS: usize>(&self) -> Result<Robot<GOALS>, TapeError> {
        Robot::new(
            self.robot,
            self.params,
            self.platform,
            self.formation()?,
            self.schedule,
            self.swap,
            &self.key,
            self.records,
            self.boot,
        )
        .map_err(TapeError::Agent)
    }
}

/// Defines [`TapeEvent`], [`CallRecord`] and the replay loop's `Step` with
/// the same calls, in the same order (a [`CallRecord`]'s variant index on the
/// tape is its call's): only their `Control` variants, and what follows it,
/// differ.
macro_rules! recorded_calls {
    (
        $(#[$meta:meta])*
        $vis:vis enum $name:ident {
            $(#[$control_doc:meta])*
            Control { $($control:tt)* },
            $($rest:tt)*
        }
    ) => {
        $(#[$meta])*
        $vis enum $name {
            /// `Robot::begin_tick(now, pose, leader)`.
            BeginTick {
                /// Time.
                now: Instant,
                /// Own pose.
                pose: Pose,
                /// Leader state.
                leader: LeaderState,
            },
            /// `Robot::handle_frame(now, from, bytes)`.
            Frame {
                /// Time.
                now: Instant,
                /// Link-layer sender.
                from: RobotId,
                /// The frame, as it came off the air (at most a radio frame).
                bytes: Vec<u8, MAX_FRAME>,
            },
            /// `Robot::drain(now, ..)`: persist, transmit, events.
            Drain {
                /// Time.
                now: Instant,
            },
            $(#[$control_doc])*
            Control { $($control)* },
            $($rest)*
        }
    };
}

recorded_calls! {
    /// One recorded firmware call, owned: the host records these as it makes the
    /// calls (`world.rs`'s tap) and [`write::event`] puts them on the tape. The
    /// replay never builds one: it reads a [`CallRecord`] and the neighbours
    /// after it.
    // Owned and heap-free by design (the host pushes these), so a Control event
    // carries its neighbour list inline.
    #[allow(clippy::large_enum_variant)]
    #[derive(Clone, Debug, PartialEq)]
    pub enum TapeEvent {
        /// `Robot::control(now, sensors)`.
        Control {
            /// Time.
            now: Instant,
            /// Own pose.
            pose: Pose,
            /// Neighbour positions, in insertion order.
            neighbours: Vec<Point, MAX_NEIGHBOURS>,
        },
    }
}

impl TapeEvent {
    /// A received frame; [`TapeError::TooLong`] if it is longer than a radio frame.
    pub fn frame(now: Instant, from: RobotId, bytes: &[u8]) -> Result<Self, TapeError> {
        Ok(TapeEvent::Frame {
            now,
            from,
            bytes: Vec::from_slice(bytes).map_err(|_| TapeError::TooLong)?,
        })
    }

    /// A control step; [`TapeError::TooLong`] past [`MAX_NEIGHBOURS`] neighbours.
    pub fn control(now: Instant, pose: Pose, neighbours: impl IntoIterator<Item = Point>) -> Result<Self, TapeError> {
        let mut v = Vec::new();
        for p in neighbours {
            v.push(p).map_err(|_| TapeError::TooLong)?;
        }
        Ok(TapeEvent::Control {
            now,
            pose,
            neighbours: v,
        })
    }

    /// When the call was made.
    pub fn now(&self) -> Instant {
        match self {
            TapeEvent::BeginTick { now, .. }
            | TapeEvent::Frame { now, .. }
            | TapeEvent::Drain { now }
            | TapeEvent::Control { now, .. } => *now,
        }
    }
}

/// Loads `sensors` with `pose` and `neighbours`, in recorded order.
pub fn fill_sensors(pose: Pose, neighbours: impl IntoIterator<Item = Point>, sensors: &mut Sensors) {
    sensors.pose = pose;
    sensors.neighbours.clear();
    for p in neighbours {
        sensors.neighbours.insert(pose.position(), p);
    }
}

recorded_calls! {
    /// A recorded call as it is on the tape: a [`TapeEvent`], except that a
    /// Control call carries only its neighbour count; the `n` neighbours follow
    /// it as `Point` records ([`Events::neighbours`]). The variants are
    /// append-only, in [`TapeEvent`]'s order.
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize, MaxSize)]
    pub enum CallRecord {
        /// `Robot::control(now, sensors)`; `n` (at most [`MAX_NEIGHBOURS`])
        /// neighbour `Point`s follow.
        Control {
            /// Time.
            now: Instant,
            /// Own pose.
            pose: Pose,
            /// Number of neighbours after this record.
            n: u8,
        },
    }
}

/// The neighbours after a Control record: `Point`s of [`GOAL_LEN`] bytes,
/// each decoded when it is reached.
#[derive(Clone, Copy, Debug, Default)]
pub struct Neighbours<'a> {
    bytes: &'a [u8],
}

impl Iterator for Neighbours<'_> {
    type Item = Point;

    fn next(&mut self) -> Option<Point> {
        let (point, rest) = self.bytes.split_at_checked(GOAL_LEN)?;
        self.bytes = rest;
        // Any 8 bytes are two f32: this cannot fail.
        postcard::from_bytes(point).ok()
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let n = self.bytes.len() / GOAL_LEN;
        (n, Some(n))
    }
}

impl ExactSizeIterator for Neighbours<'_> {}

/// The end of a tape: what the host's replay of it produced.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize)]
pub struct End {
    /// Number of output records.
    pub outputs: u32,
    /// [`Digest`] of their encodings.
    pub digest: u64,
}

/// One record after the header and goals (and a Control call's neighbours).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, MaxSize)]
pub enum Entry {
    /// A recorded call.
    Call(CallRecord),
    /// The last record.
    End(End),
}

/// A decoded tape: its header and an iterator over its entries.
#[derive(Clone, Copy, Debug)]
pub struct Tape<'a> {
    /// The agent configuration.
    pub header: Header<'a>,
    /// The entries, from byte `events_at` of the tape on.
    events: &'a [u8],
    events_at: usize,
}

impl<'a> Tape<'a> {
    /// Decodes the header of `bytes`.
    pub fn parse(bytes: &'a [u8]) -> Result<Self, TapeError> {
        let (magic, rest) = bytes
            .split_at_checked(TAPE_MAGIC.len() + 1)
            .ok_or(TapeError::NotATape)?;
        if magic.get(..TAPE_MAGIC.len()) != Some(&TAPE_MAGIC[..]) || magic.last() != Some(&TAPE_VERSION) {
            return Err(TapeError::NotATape);
        }
        let mut at = magic.len();
        let (h, after_header) = take::<HeaderRecord>(rest, at)?;
        at += rest.len() - after_header.len();
        let goals_len = if h.grid.is_some() {
            0
        } else {
            GOAL_LEN * h.goals as usize
        };
        let (goals, events) = after_header
            .split_at_checked(goals_len)
            .ok_or(TapeError::Truncated { at })?;
        for (k, c) in goals.chunks_exact(GOAL_LEN).enumerate() {
            let _: Point = take(c, at + k * GOAL_LEN)?.0;
        }
        Ok(Tape {
            header: Header {
                robot: h.robot,
                schedule: h.schedule,
                params: h.params,
                platform: h.platform,
                swap: h.swap,
                boot: h.boot,
                key: h.key,
                records: h.records,
                goals,
                goal_count: h.goals,
                grid: h.grid,
            },
            events,
            events_at: at + goals_len,
        })
    }

    /// The entries, in recorded order. Iteration stops after the first error.
    pub fn events(&self) -> Events<'a> {
        Events {
            rest: self.events,
            at: self.events_at,
            failed: false,
            neighbours: Neighbours::default(),
        }
    }
}

/// Iterator over the entries of a [`Tape`]. A Control call's neighbours are
/// not part of its entry: [`Events::neighbours`] reads them.
#[derive(Clone, Debug)]
pub struct Events<'a> {
    rest: &'a [u8],
    at: usize,
    failed: bool,
    neighbours: Neighbours<'a>,
}

impl<'a> Events<'a> {
    /// The neighbours of the Control call `next` returned last (none after
    /// any other entry). Their bytes were checked to be on the tape.
    pub fn neighbours(&self) -> Neighbours<'a> {
        self.neighbours
    }

    fn entry(&mut self) -> Result<Entry, TapeError> {
        let at = self.at;
        let (entry, rest) = take::<Entry>(self.rest, at)?;
        let n = match entry {
            Entry::Call(CallRecord::Control { n, .. }) => n as usize,
            _ => 0,
        };
        if n > MAX_NEIGHBOURS {
            return Err(TapeError::Malformed { at });
        }
        let after = at + self.rest.len() - rest.len();
        let (points, rest) = rest
            .split_at_checked(n * GOAL_LEN)
            .ok_or(TapeError::Truncated { at: after })?;
        self.neighbours = Neighbours { bytes: points };
        self.at = after + points.len();
        self.rest = rest;
        Ok(entry)
    }
}

impl Iterator for Events<'_> {
    type Item = Result<Entry, TapeError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.neighbours = Neighbours::default();
        if self.failed || self.rest.is_empty() {
            return None;
        }
        let entry = self.entry();
        self.failed = entry.is_err();
        Some(entry)
    }
}

/// Writes tapes; used by the host to record one.
pub mod write {
    use super::*;

    /// The header. `goals` are the displacements d_m, or, for a grid
    /// formation, empty, with `grid` and its `count` of goals; `records` what
    /// the robot boots from.
    #[allow(clippy::too_many_arguments)]
    pub fn header(
        out: &mut impl Emit,
        robot: RobotId,
        schedule: &Schedule,
        params: &ControlParams,
        platform: &Platform,
        swap: &SwapConfig,
        key: &SwarmKey,
        boot: Instant,
        records: &BootRecords,
        goals: &[Point],
        grid: Option<(u16, GridRecord)>,
    ) -> Result<(), TapeError> {
        if grid.is_some() && !goals.is_empty() {
            return Err(TapeError::Encode);
        }
        out.emit(&TAPE_MAGIC);
        out.emit(&[TAPE_VERSION]);
        let record = HeaderRecord {
            robot,
            schedule: *schedule,
            params: *params,
            platform: *platform,
            swap: *swap,
            key: *key,
            boot,
            records: *records,
            goals: match grid {
                Some((count, _)) => count,
                None => u16::try_from(goals.len()).map_err(|_| TapeError::TooLong)?,
            },
            grid: grid.map(|(_, g)| g),
        };
        put(out, &record, &mut [0u8; HEADER_MAX])?;
        for g in goals {
            put(out, g, &mut [0u8; GOAL_LEN])?;
        }
        Ok(())
    }

    /// One recorded call; a Control call as its record and then one `Point`
    /// record per neighbour.
    pub fn event(out: &mut impl Emit, event: &TapeEvent) -> Result<(), TapeError> {
        let record = match event {
            TapeEvent::BeginTick { now, pose, leader } => CallRecord::BeginTick {
                now: *now,
                pose: *pose,
                leader: *leader,
            },
            TapeEvent::Frame { now, from, bytes } => CallRecord::Frame {
                now: *now,
                from: *from,
                bytes: bytes.clone(),
            },
            TapeEvent::Drain { now } => CallRecord::Drain { now: *now },
            TapeEvent::Control { now, pose, neighbours } => CallRecord::Control {
                now: *now,
                pose: *pose,
                n: u8::try_from(neighbours.len()).map_err(|_| TapeError::TooLong)?,
            },
        };
        put(out, &Entry::Call(record), &mut [0u8; ENTRY_MAX])?;
        if let TapeEvent::Control { neighbours, .. } = event {
            for p in neighbours {
                put(out, p, &mut [0u8; GOAL_LEN])?;
            }
        }
        Ok(())
    }

    /// The End record with the expected outputs.
    pub fn end(out: &mut impl Emit, outputs: u32, digest: u64) -> Result<(), TapeError> {
        put(out, &Entry::End(End { outputs, digest }), &mut [0u8; ENTRY_MAX])
    }
}

/// One output of the agent, as produced during a replay. The variants are
/// append-only (postcard encodes the variant index).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, MaxSize)]
pub enum OutRecord {
    /// A control step's result: eq. (41)'s wheel speeds, the fault, the
    /// freeze flag of Assumption 2.
    Control {
        /// Why the wheels were stopped, if they were.
        fault: Option<Fault>,
        /// Assumption 2.
        frozen: bool,
        /// ω_R, ω_L.
        wheels: Wheels,
    },
    /// What `handle_frame` returned: `true` when the frame was accepted
    /// (`Ok`; a beacon dropped unverified, `RxError::Unheeded`, is not).
    FrameResult {
        /// Accepted.
        accepted: bool,
    },
    /// A record handed to `DrainIo::persist`.
    Persist(Persist),
    /// A frame handed to `DrainIo::transmit`.
    Transmit {
        /// Receiver.
        to: RobotId,
        /// The sealed frame.
        frame: Vec<u8, MAX_FRAME>,
    },
    /// An event handed to `DrainIo::event`.
    Event(Event),
}

impl OutRecord {
    /// The record for a control step's output.
    pub fn from_output(out: &Output) -> OutRecord {
        OutRecord::Control {
            fault: out.fault,
            frozen: out.frozen,
            wheels: out.wheels,
        }
    }

    /// The record for a transmitted frame, cut to a radio frame if longer.
    pub fn transmit(to: RobotId, frame: &[u8]) -> OutRecord {
        let frame = frame.get(..MAX_FRAME).unwrap_or(frame);
        OutRecord::Transmit {
            to,
            frame: Vec::from_slice(frame).unwrap_or_default(),
        }
    }

    /// The encoding (at most [`OUT_RECORD_MAX`] bytes) in `buf`.
    pub fn encode<'b>(&self, buf: &'b mut [u8; OUT_RECORD_MAX]) -> Result<&'b [u8], TapeError> {
        postcard::to_slice(self, buf)
            .map(|b| &*b)
            .map_err(|_| TapeError::Encode)
    }

    /// Decodes one record that fills `bytes` exactly.
    pub fn decode(bytes: &[u8]) -> Result<Self, TapeError> {
        match take::<OutRecord>(bytes, 0)? {
            (rec, []) => Ok(rec),
            (_, rest) => Err(TapeError::Malformed {
                at: bytes.len() - rest.len(),
            }),
        }
    }
}

/// Where a replay's encoded [`OutRecord`]s go, in the order the agent
/// produced them.
pub trait Sink {
    /// One encoded record.
    fn output(&mut self, record: &[u8]);
}

/// What a replay calls back into.
pub trait Harness<const GOALS: usize>: Sink {
    /// Runs one control step. The MCU image overrides this to bracket the
    /// step with instruction-count probes.
    fn control(&mut self, robot: &mut Robot<GOALS>, now: Instant, sensors: &Sensors) -> Output {
        robot.control(now, sensors)
    }
}

/// What a replay produced.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Summary {
    /// Events replayed (End excluded).
    pub events: u32,
    /// Control steps among them.
    pub control_steps: u32,
    /// Output records produced.
    pub outputs: u32,
    /// Digest of their encodings.
    pub digest: u64,
    /// What the tape's End says the host produced.
    pub expected_outputs: u32,
    /// The digest the tape's End carries.
    pub expected_digest: u64,
}

impl Summary {
    /// True when the outputs are those the tape expects.
    pub fn matches(&self) -> bool {
        self.outputs == self.expected_outputs && self.digest == self.expected_digest
    }
}

recorded_calls! {
    /// One entry, reduced to what the replay loop needs once the sensors are
    /// loaded.
    enum Step {
        /// The sensors hold the recorded pose and neighbours.
        Control {
            /// Time.
            now: Instant,
        },
        /// The end of the tape.
        End(End),
    }
}

/// Decodes the next entry; a Control call's pose and neighbours go straight
/// into `sensors`, one neighbour at a time.
#[inline(never)]
fn next_step(events: &mut Events<'_>, sensors: &mut Sensors) -> Option<Result<Step, TapeError>> {
    let entry = events.next()?;
    Some(entry.map(|entry| match entry {
        Entry::End(end) => Step::End(end),
        Entry::Call(CallRecord::BeginTick { now, pose, leader }) => Step::BeginTick { now, pose, leader },
        Entry::Call(CallRecord::Frame { now, from, bytes }) => Step::Frame { now, from, bytes },
        Entry::Call(CallRecord::Drain { now }) => Step::Drain { now },
        Entry::Call(CallRecord::Control { now, pose, .. }) => {
            fill_sensors(pose, events.neighbours(), sensors);
            Step::Control { now }
        }
    }))
}

/// Feeds every event of `tape` to `robot`, in order, and hands each output to
/// `harness`. `sensors` is scratch space (it is large, so the caller decides
/// where it lives). The End record is required.
pub fn replay<const GOALS: usize>(
    tape: &Tape<'_>,
    robot: &mut Robot<GOALS>,
    sensors: &mut Sensors,
    harness: &mut impl Harness<GOALS>,
) -> Result<Summary, TapeError> {
    let mut out = Outputs {
        digest: Digest::new(),
        count: 0,
        error: None,
    };
    let (mut events, mut control_steps) = (0u32, 0u32);
    let mut entries = tape.events();
    while let Some(step) = next_step(&mut entries, sensors) {
        match step? {
            Step::End(end) => {
                return Ok(Summary {
                    events,
                    control_steps,
                    outputs: out.count,
                    digest: out.digest.0,
                    expected_outputs: end.outputs,
                    expected_digest: end.digest,
                });
            }
            Step::BeginTick { now, pose, leader } => robot.begin_tick(now, &pose, &leader),
            Step::Frame { now, from, bytes } => {
                let accepted = robot.handle_frame(now, from, &bytes).is_ok();
                out.record(harness, &OutRecord::FrameResult { accepted });
            }
            Step::Drain { now } => {
                let drained = robot.drain(
                    now,
                    &mut ReplayIo {
                        sink: &mut *harness,
                        out: &mut out,
                    },
                );
                if drained.bound_hit {
                    return Err(TapeError::DrainUnbounded);
                }
            }
            Step::Control { now } => {
                let o = harness.control(robot, now, sensors);
                out.record(harness, &OutRecord::from_output(&o));
                control_steps = control_steps.saturating_add(1);
            }
        }
        if let Some(e) = out.error {
            return Err(e);
        }
        events = events.saturating_add(1);
    }
    Err(TapeError::NoEnd)
}

/// The output side of a replay: the digest, the count, the first encoding error.
struct Outputs {
    digest: Digest,
    count: u32,
    error: Option<TapeError>,
}

impl Outputs {
    fn record(&mut self, sink: &mut impl Sink, rec: &OutRecord) {
        let mut buf = [0u8; OUT_RECORD_MAX];
        match rec.encode(&mut buf) {
            Ok(bytes) => {
                self.digest.emit(bytes);
                sink.output(bytes);
                self.count = self.count.saturating_add(1);
            }
            Err(e) => self.error = self.error.or(Some(e)),
        }
    }
}

/// A replay's [`DrainIo`]: every persist is durable at once (the tape records
/// a run without crashes), and every output becomes an [`OutRecord`].
struct ReplayIo<'s, S: Sink> {
    sink: &'s mut S,
    out: &'s mut Outputs,
}

impl<S: Sink> DrainIo for ReplayIo<'_, S> {
    fn persist(&mut self, record: &Persist) -> PersistOutcome {
        self.out.record(self.sink, &OutRecord::Persist(*record));
        PersistOutcome::Durable
    }

    fn transmit(&mut self, to: RobotId, frame: &[u8]) {
        self.out.record(self.sink, &OutRecord::transmit(to, frame));
    }

    fn event(&mut self, event: Event) {
        self.out.record(self.sink, &OutRecord::Event(event));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::RecordKind;
    use protocol::auth::SealerRecord;
    use protocol::record::{Committed, DurableRecord, Prepared};
    use protocol::swap::{AbortReason, Role};
    use protocol::wire::TxnId;
    use protocol::{Duration, GoalId};
    use std::vec::Vec as StdVec;

    fn hex(b: &[u8]) -> std::string::String {
        b.iter().map(|x| std::format!("{x:02x}")).collect()
    }

    fn schedule() -> Schedule {
        Schedule {
            enabled: true,
            period: Duration::from_millis(100),
            roster: 2,
            seed: 7,
            partners: Partners::Random,
            start_quiet: Duration::ZERO,
            start_hold_max: Duration::ZERO,
        }
    }

    fn header_bytes() -> StdVec<u8> {
        let mut t = StdVec::new();
        let goals = [Point { x_m: 1.0, y_m: 0.0 }, Point { x_m: -1.0, y_m: 0.0 }];
        write::header(
            &mut |b: &[u8]| t.extend_from_slice(b),
            RobotId(0),
            &schedule(),
            &ControlParams::paper(),
            &Platform::paper(false),
            &SwapConfig::DEFAULT,
            &SwarmKey::new(3, [9; 32]),
            Instant::ZERO,
            &BootRecords::fresh(GoalId(1), 0x0123_4567_89AB_CDEF),
            &goals,
            None,
        )
        .unwrap();
        t
    }

    fn tiny_tape() -> StdVec<u8> {
        let mut t = header_bytes();
        let mut out = |b: &[u8]| t.extend_from_slice(b);
        for k in 0..20u64 {
            let now = Instant::from_millis(10 * k);
            let pose = Pose {
                x_m: 0.01 * k as f32,
                y_m: 0.5,
                theta_rad: 0.1,
            };
            let leader = LeaderState::default();
            write::event(&mut out, &TapeEvent::BeginTick { now, pose, leader }).unwrap();
            write::event(&mut out, &TapeEvent::Drain { now }).unwrap();
            let ev = TapeEvent::control(now, pose, [Point { x_m: 0.5, y_m: 0.5 }]).unwrap();
            write::event(&mut out, &ev).unwrap();
        }
        t
    }

    #[derive(Default)]
    struct Collect(StdVec<StdVec<u8>>);

    impl Sink for Collect {
        fn output(&mut self, record: &[u8]) {
            self.0.push(record.to_vec());
        }
    }

    impl<const G: usize> Harness<G> for Collect {}

    #[test]
    fn test_replay_round_trips_and_outputs_decode() {
        let mut bytes = tiny_tape();
        let tape = Tape::parse(&bytes).unwrap();
        assert_eq!(tape.header.goal_count(), 2);
        assert_eq!(tape.header.goal(1), Some(Point { x_m: -1.0, y_m: 0.0 }));
        assert_eq!(tape.header.goal(2), None);
        let mut robot: Robot<4> = tape.header.boot().unwrap();
        let mut sensors = Sensors::new(Pose::default());
        // No End yet.
        assert_eq!(
            replay(&tape, &mut robot, &mut sensors, &mut Collect::default()),
            Err(TapeError::NoEnd)
        );
        let mut first = Collect::default();
        let mut robot: Robot<4> = tape.header.boot().unwrap();
        let _ = replay(&tape, &mut robot, &mut sensors, &mut first);
        let mut digest = Digest::new();
        let mut kinds = [0usize; 5];
        for r in &first.0 {
            digest.emit(r);
            let rec = OutRecord::decode(r).unwrap();
            let mut buf = [0u8; OUT_RECORD_MAX];
            assert_eq!(rec.encode(&mut buf).unwrap(), &r[..]);
            kinds[r[0] as usize] += 1;
        }
        // Control steps, and the persists of the proposal and the sealer's
        // reservation, and its Propose copies.
        assert_eq!(kinds[0], 20);
        assert!(kinds[2] >= 2 && kinds[3] >= 1, "{kinds:?}");
        write::end(
            &mut |b: &[u8]| bytes.extend_from_slice(b),
            first.0.len() as u32,
            digest.0,
        )
        .unwrap();
        let tape = Tape::parse(&bytes).unwrap();
        let mut robot: Robot<4> = tape.header.boot().unwrap();
        let s = replay(&tape, &mut robot, &mut sensors, &mut Collect::default()).unwrap();
        assert!(s.matches(), "{s:?}");
        assert_eq!((s.control_steps, s.events), (20, 60));
    }

    #[test]
    fn test_every_truncation_and_corruption_is_an_error_not_a_panic() {
        let bytes = tiny_tape();
        for cut in 0..bytes.len() {
            if let Ok(tape) = Tape::parse(&bytes[..cut]) {
                let mut robot: Robot<4> = tape.header.boot().unwrap();
                let mut sensors = Sensors::new(Pose::default());
                assert!(replay(&tape, &mut robot, &mut sensors, &mut Collect::default()).is_err());
            }
        }
        let mut rng = 0x1234_5678u32;
        for _ in 0..2000 {
            let mut b = bytes.clone();
            for _ in 0..4 {
                rng ^= rng << 13;
                rng ^= rng >> 17;
                rng ^= rng << 5;
                let i = rng as usize % b.len();
                b[i] = (rng >> 8) as u8;
            }
            if let Ok(tape) = Tape::parse(&b)
                && let Ok(mut robot) = tape.header.boot::<4>()
            {
                let mut sensors = Sensors::new(Pose::default());
                let _ = replay(&tape, &mut robot, &mut sensors, &mut Collect::default());
            }
        }
        assert_eq!(Tape::parse(b"KWTP\x09").unwrap_err(), TapeError::NotATape);
        assert_eq!(Tape::parse(b"KWT").unwrap_err(), TapeError::NotATape);
        assert_eq!(Tape::parse(b"KWTP\x0a").unwrap_err(), TapeError::Truncated { at: 5 });
        // An unknown entry variant.
        let mut b = header_bytes();
        let at = b.len();
        b.push(7);
        let tape = Tape::parse(&b).unwrap();
        assert_eq!(tape.events().next(), Some(Err(TapeError::Malformed { at })));
    }

    #[test]
    fn test_a_grid_header_carries_three_numbers_not_a_table() {
        let mut t = StdVec::new();
        let grid = GridRecord {
            columns: 100,
            spacing_m: 1.5,
        };
        write::header(
            &mut |b: &[u8]| t.extend_from_slice(b),
            RobotId(9_999),
            &Schedule {
                enabled: true,
                period: Duration::from_millis(100),
                roster: 10_000,
                seed: 7,
                partners: Partners::Random,
                start_quiet: Duration::ZERO,
                start_hold_max: Duration::ZERO,
            },
            &ControlParams::paper(),
            &Platform::paper(true),
            &SwapConfig::DEFAULT,
            &SwarmKey::new(3, [9; 32]),
            Instant::ZERO,
            &BootRecords::fresh(GoalId(9_999), 1),
            &[],
            Some((10_000, grid)),
        )
        .unwrap();
        // The tail of the header: goals 10 000 (varint 904e), grid Some 01,
        // columns 64 (100), spacing 1.5 f32 LE; nothing after it.
        assert_eq!(hex(&t[t.len() - 8..]), "904e01640000c03f");
        let tape = Tape::parse(&t).unwrap();
        assert_eq!((tape.header.goal_count(), tape.header.grid()), (10_000, Some(grid)));
        let last = tape.header.goal(9_999).unwrap();
        assert_eq!((last.x_m, last.y_m), (74.25, 74.25));
        assert_eq!(tape.header.goal(10_000), None);
        // A robot of the 64-goal MCU image boots on the last goal of it.
        let robot = tape.header.boot::<64>().unwrap();
        assert_eq!(robot.owned_goal(), GoalId(9_999));
        // Both a grid and points is refused.
        let both = write::header(
            &mut |_: &[u8]| {},
            RobotId(0),
            &tape.header.schedule,
            &ControlParams::paper(),
            &Platform::paper(true),
            &SwapConfig::DEFAULT,
            &SwarmKey::new(3, [9; 32]),
            Instant::ZERO,
            &BootRecords::fresh(GoalId(0), 1),
            &[Point { x_m: 0.0, y_m: 0.0 }],
            Some((1, grid)),
        );
        assert_eq!(both, Err(TapeError::Encode));
    }

    #[test]
    fn test_golden_header() {
        let b = header_bytes();
        assert_eq!(&b[..5], b"KWTP\x0a");
        assert_eq!(hex(&b[5..]), GOLDEN_HEADER, "{}", hex(&b[5..]));
    }

    /// robot 00; schedule: enabled 01, period a08d06 (100 000 µs), roster 02,
    /// seed 07, partners 00 (random), start_quiet 00, start_hold_max 00; control k1 k2 k3 (f32 LE), t_u 80843d, r R v_t margin, law 00 (paper);
    /// platform radius base ω_max, saturate 00; swap n 02, retransmit
    /// d08603, attempts 04, query c09a0c, seq_block 808004 (65 536); key: swarm 03, 32 × 09; boot 00;
    /// records: swap goal 01, seq_reserved 00, prepared/committed None,
    /// sealer reserved 00000000 (fixed width), entropy ef9bafcdf8acd19101
    /// (0x0123456789ABCDEF, a varint); goals 02, grid 00 (None); then the
    /// two Points (1, 0) and (-1, 0).
    const GOLDEN_HEADER: &str = concat!(
        "0001a08d060207000000",
        "0000003f0000003f0000803f",
        "c0843d",
        "9a99993e9a99993f0ad7233c0ad7233c00",
        "39b4483c508d173e6666424200",
        "02d0860304c09a0c808004",
        "03",
        "0909090909090909090909090909090909090909090909090909090909090909",
        "00",
        "01000000",
        "00000000",
        "ef9bafcdf8acd19101",
        "0200",
        "0000803f00000000",
        "000080bf00000000",
    );

    /// Every call kind, as `write::event` puts it on the tape.
    fn calls() -> [(TapeEvent, &'static str); 4] {
        let now = Instant::from_micros(300);
        let pose = Pose {
            x_m: 1.0,
            y_m: -2.0,
            theta_rad: 0.5,
        };
        let leader = LeaderState {
            x_m: 0.25,
            y_m: 0.0,
            theta_rad: 0.0,
            v_mps: 0.1,
            omega_radps: -0.5,
        };
        [
            (
                TapeEvent::BeginTick { now, pose, leader },
                "0000ac020000803f000000c00000003f0000803e0000000000000000cdcccc3d000000bf",
            ),
            (
                TapeEvent::frame(now, RobotId(300), &[0xA1, 2, 3]).unwrap(),
                "0001ac02ac0203a10203",
            ),
            (TapeEvent::Drain { now }, "0002ac02"),
            // The Control record (now, pose, n = 2), then its two Points.
            (
                TapeEvent::control(now, pose, [Point { x_m: 2.0, y_m: 1.0 }, Point { x_m: -1.0, y_m: 0.0 }]).unwrap(),
                "0003ac020000803f000000c00000003f02000000400000803f000080bf00000000",
            ),
        ]
    }

    fn events_of(b: &[u8]) -> Events<'_> {
        Events {
            rest: b,
            at: 0,
            failed: false,
            neighbours: Neighbours::default(),
        }
    }

    /// The owned event an entry and its neighbours stand for.
    fn owned(entry: Entry, neighbours: Neighbours<'_>) -> TapeEvent {
        match entry {
            Entry::Call(CallRecord::BeginTick { now, pose, leader }) => TapeEvent::BeginTick { now, pose, leader },
            Entry::Call(CallRecord::Frame { now, from, bytes }) => TapeEvent::Frame { now, from, bytes },
            Entry::Call(CallRecord::Drain { now }) => TapeEvent::Drain { now },
            Entry::Call(CallRecord::Control { now, pose, n }) => {
                assert_eq!(neighbours.len(), n as usize);
                TapeEvent::control(now, pose, neighbours).unwrap()
            }
            Entry::End(_) => panic!("not a call"),
        }
    }

    #[test]
    fn test_golden_entries_and_round_trip() {
        for (event, golden) in calls() {
            let mut b = StdVec::new();
            write::event(&mut |x: &[u8]| b.extend_from_slice(x), &event).unwrap();
            assert_eq!(hex(&b), golden, "{event:?}: {}", hex(&b));
            let mut events = events_of(&b);
            let entry = events.next().unwrap().unwrap();
            assert_eq!(owned(entry, events.neighbours()), event);
            assert_eq!(events.next(), None);
            assert_eq!(events.neighbours().len(), 0);
        }
        let mut b = StdVec::new();
        write::end(&mut |x: &[u8]| b.extend_from_slice(x), 5, 0x0102_0304_0506_0708).unwrap();
        assert_eq!(hex(&b), "0105888e98a8c0e0808101");
        let end = End {
            outputs: 5,
            digest: 0x0102_0304_0506_0708,
        };
        assert_eq!(events_of(&b).next(), Some(Ok(Entry::End(end))));
        // More neighbours than a robot holds, and neighbours cut short.
        let control = hex_bytes(calls()[3].1);
        let mut over = control[..16].to_vec();
        over.push(MAX_NEIGHBOURS as u8 + 1);
        over.extend_from_slice(&[0; GOAL_LEN * (MAX_NEIGHBOURS + 1)]);
        assert_eq!(events_of(&over).next(), Some(Err(TapeError::Malformed { at: 0 })));
        let cut = &control[..30];
        assert_eq!(events_of(cut).next(), Some(Err(TapeError::Truncated { at: 17 })));
    }

    fn hex_bytes(h: &str) -> StdVec<u8> {
        (0..h.len())
            .step_by(2)
            .map(|k| u8::from_str_radix(&h[k..k + 2], 16).unwrap())
            .collect()
    }

    fn txn() -> TxnId {
        TxnId {
            proposer: RobotId(1),
            seq: 200,
        }
    }

    /// Every out-record kind, encoded.
    fn out_records() -> [(OutRecord, &'static str); 8] {
        let record = DurableRecord {
            prepared: Some(Prepared {
                txn: txn(),
                decider: RobotId(1),
                take: GoalId(4),
                nonce: 9,
            }),
            ..DurableRecord::new(GoalId(3))
        };
        [
            (
                OutRecord::Control {
                    fault: None,
                    frozen: true,
                    wheels: Wheels {
                        right_radps: 1.5,
                        left_radps: -0.25,
                    },
                },
                "0000010000c03f000080be",
            ),
            (
                OutRecord::Control {
                    fault: Some(Fault::NonFiniteOutput),
                    frozen: false,
                    wheels: Wheels::default(),
                },
                "000103000000000000000000",
            ),
            (OutRecord::FrameResult { accepted: true }, "0101"),
            (OutRecord::Persist(Persist::Swap(record)), "020003000101c80101040900"),
            (
                OutRecord::Persist(Persist::Sealer(SealerRecord { reserved: 1 << 16 })),
                "020100000100",
            ),
            (OutRecord::transmit(RobotId(2), &[0xA1, 0xFF]), "030202a1ff"),
            (
                OutRecord::Event(Event::Committed {
                    txn: txn(),
                    peer: RobotId(1),
                    old_goal: GoalId(3),
                    new_goal: GoalId(4),
                    role: Role::Participant,
                }),
                "040001c80101030401",
            ),
            (
                OutRecord::Event(Event::Aborted {
                    txn: txn(),
                    peer: RobotId(1),
                    reason: AbortReason::DeciderAborted,
                }),
                "040101c8010106",
            ),
        ]
    }

    #[test]
    fn test_golden_out_records_and_round_trip() {
        for (rec, golden) in out_records() {
            let mut buf = [0u8; OUT_RECORD_MAX];
            let b = rec.encode(&mut buf).unwrap();
            assert_eq!(hex(b), golden, "{rec:?}: {}", hex(b));
            assert_eq!(OutRecord::decode(b), Ok(rec));
        }
        assert_eq!(
            OutRecord::decode(&[1, 1, 0]),
            Err(TapeError::Malformed { at: 2 }),
            "a record with trailing bytes"
        );
    }

    #[test]
    fn test_the_largest_records_fit_their_buffers() {
        let big = u32::MAX;
        let t = TxnId {
            proposer: RobotId(u16::MAX),
            seq: big,
        };
        let record = DurableRecord {
            goal: GoalId(u16::MAX),
            seq_reserved: big,
            prepared: Some(Prepared {
                txn: t,
                decider: RobotId(u16::MAX),
                take: GoalId(u16::MAX),
                nonce: big,
            }),
            committed: Some(Committed {
                txn: t,
                participant: RobotId(u16::MAX),
                gave: GoalId(u16::MAX),
                nonce: big,
            }),
        };
        let mut buf = [0u8; OUT_RECORD_MAX];
        let persist = OutRecord::Persist(Persist::Swap(record))
            .encode(&mut buf)
            .unwrap()
            .len();
        let frame = OutRecord::transmit(RobotId(u16::MAX), &[0xFF; MAX_FRAME])
            .encode(&mut buf)
            .unwrap()
            .len();
        assert!(persist.max(frame) <= OUT_RECORD_MAX);
        let nan = Point {
            x_m: f32::NAN,
            y_m: f32::MAX,
        };
        let control =
            TapeEvent::control(Instant::from_micros(u64::MAX), Pose::default(), [nan; MAX_NEIGHBOURS]).unwrap();
        let mut b = StdVec::new();
        write::event(&mut |x: &[u8]| b.extend_from_slice(x), &control).unwrap();
        let frame = TapeEvent::frame(Instant::from_micros(u64::MAX), RobotId(u16::MAX), &[0xFF; MAX_FRAME]).unwrap();
        write::event(&mut |x: &[u8]| b.extend_from_slice(x), &frame).unwrap();
        assert_eq!(
            TapeEvent::control(Instant::ZERO, Pose::default(), [nan; MAX_NEIGHBOURS + 1]),
            Err(TapeError::TooLong)
        );
        assert_eq!(
            TapeEvent::frame(Instant::ZERO, RobotId(0), &[0; MAX_FRAME + 1]),
            Err(TapeError::TooLong)
        );
        let mut out = StdVec::new();
        let key = SwarmKey::new(u16::MAX, [0xFF; 32]);
        let params = ControlParams::paper();
        let records = BootRecords {
            swap: record,
            sealer: SealerRecord { reserved: big },
            entropy: u64::MAX,
        };
        write::header(
            &mut |b: &[u8]| out.extend_from_slice(b),
            RobotId(u16::MAX),
            &Schedule {
                enabled: true,
                period: Duration::from_micros(u64::MAX),
                roster: u16::MAX,
                seed: big,
                partners: Partners::Gain(GainSchedule {
                    beacon_period: Duration::from_micros(u64::MAX),
                    max_age: Duration::from_micros(u64::MAX),
                    min_gain: f32::MAX,
                    beacon_period_max: Duration::from_micros(u64::MAX),
                    settled_m: f32::MAX,
                    backoff_max: Duration::from_micros(u64::MAX),
                }),
                start_quiet: Duration::from_micros(u64::MAX),
                start_hold_max: Duration::from_micros(u64::MAX),
            },
            &params,
            &Platform::paper(true),
            &SwapConfig {
                retransmit: Duration::from_micros(u64::MAX),
                query_interval: Duration::from_micros(u64::MAX),
                ..SwapConfig::DEFAULT
            },
            &key,
            Instant::from_micros(u64::MAX),
            &records,
            &[],
            Some((
                u16::MAX,
                GridRecord {
                    columns: u16::MAX,
                    spacing_m: f32::MAX,
                },
            )),
        )
        .unwrap();
        assert!(out.len() - 5 <= HEADER_MAX);
        assert_eq!(RecordKind::Swap, Persist::Swap(record).kind());
    }

    #[test]
    fn test_host_types_round_trip_through_postcard() {
        fn round_trip<T: Serialize + for<'de> Deserialize<'de> + PartialEq + core::fmt::Debug>(v: T) {
            let mut buf = [0u8; 512];
            let b = postcard::to_slice(&v, &mut buf).unwrap();
            let (back, rest) = postcard::take_from_bytes::<T>(b).unwrap();
            assert!(rest.is_empty());
            assert_eq!(back, v);
        }
        let mut ctl = crate::Controller::new(ControlParams::paper(), Platform::paper(true)).unwrap();
        let mut sensors = Sensors::new(Pose {
            x_m: 0.0,
            y_m: -1.0,
            theta_rad: 0.3,
        });
        sensors
            .neighbours
            .insert(sensors.pose.position(), Point { x_m: 0.2, y_m: -1.1 });
        let out = ctl.step(Instant::ZERO, &sensors, &crate::Reference::fixed_goal(1.0, 0.5));
        assert!(out.errors.p.norm() > 0.0 && out.repulsion_e.norm() > 0.0, "{out:?}");
        round_trip(out);
        round_trip(Output::default());
        round_trip(sensors.pose);
        round_trip(LeaderState {
            x_m: 1.0,
            y_m: 2.0,
            theta_rad: 3.0,
            v_mps: 0.1,
            omega_radps: -0.2,
        });
        for (rec, _) in out_records() {
            if let OutRecord::Event(ev) = rec {
                round_trip(ev);
            }
        }
        round_trip(ControlParams::paper());
        round_trip(Platform::paper(true));
        round_trip(schedule());
        round_trip(SwapConfig::DEFAULT);
        round_trip(Some(Fault::NonFiniteNeighbour));
    }
}
