//! Replay of one robot's recorded inputs, shared by the host and the MCU image.
//!
//! A *tape* holds everything one robot's agent was given during a host-sim
//! run, in the order the calls were made: its configuration, then every
//! `begin_tick`, received frame, drain of its protocol outputs and control
//! step, each with its time. [`replay`] feeds a tape to a fresh [`Robot`] and
//! hands every output it produces (wheel speeds, records to persist, frames
//! sent, protocol events) to a [`Harness`] as one encoded [`OutRecord`], and
//! folds them into a digest. The host and the Cortex-M4F image run this same
//! code on the same tape, so their output streams can be compared byte for
//! byte.
//!
//! Nothing here allocates or panics on any input: a malformed tape is a
//! [`TapeError`], with the offset where decoding stopped.
//!
//! # Tape format (version 2, little-endian, `f32` as IEEE bits)
//!
//! ```text
//! header  "KWTP" version:u8 robot:u16
//!         schedule  enabled:u8 period_us:u64 roster:u16 seed:u32
//!         control   k1 k2 k3:f32 t_u_us:u64 r R v_t margin:f32
//!         platform  radius base omega_max:f32 saturate:u8
//!         swap      n:u8 retransmit_us:u64 attempts:u8 query_us:u64
//!         security  swarm:u16 key:[u8; 32]                 (the robot's configured key)
//!         boot      now_us:u64 record_len:u8 record:[u8]   (DurableRecord::encode)
//!                   sealer_len:u8 sealer:[u8]              (SealerRecord::encode)
//!         goals     count:u16 (x:f32 y:f32)*count          (displacements d_m, eq. 29)
//! events  tag:u8 ...
//!         1 BeginTick  now_us:u64 pose(x y θ):f32 leader(x y θ v ω):f32
//!         2 Frame      now_us:u64 from:u16 len:u8 bytes
//!         3 Drain      now_us:u64
//!         4 Control    now_us:u64 pose(x y θ):f32 n:u8 (x:f32 y:f32)*n
//!         0 End        outputs:u32 digest:u64   (what the host's replay produced)
//! ```
//!
//! A tape is test data that stands in for a robot's configuration store, so
//! it carries the (simulation's) swarm key; the firmware never holds one of
//! its own. Frames on a tape are sealed, exactly as they were on the air.

use crate::agent::{AgentError, BootRecords, Formation, PERSIST_MAX, Persist, Robot, Schedule};
use crate::controller::{Fault, Output};
use crate::link::SwarmKey;
use crate::params::{ControlParams, Platform};
use crate::types::{LeaderState, Point, Pose, Sensors};
use protocol::auth::{SEALER_RECORD_LEN, SealerRecord};
use protocol::record::{DurableRecord, RECORD_MAX};
use protocol::swap::{AbortReason, Event, Role, SwapConfig};
use protocol::wire::{MAX_FRAME, TxnId};
use protocol::{Duration, GoalId, Instant, RobotId};

/// First bytes of every tape.
pub const TAPE_MAGIC: [u8; 4] = *b"KWTP";
/// Version byte after the magic. Bump it on any incompatible change.
pub const TAPE_VERSION: u8 = 2;
/// Largest encoded [`OutRecord`]: a transmitted frame (tag, to, len, bytes)
/// or a persisted record (tag, kind, token, len, bytes), whichever is longer.
pub const OUT_RECORD_MAX: usize = if 1 + 2 + 1 + MAX_FRAME > 1 + 1 + 4 + 1 + PERSIST_MAX {
    1 + 2 + 1 + MAX_FRAME
} else {
    1 + 1 + 4 + 1 + PERSIST_MAX
};
/// Bound on each drain loop (records, frames, events) for one drain. The
/// protocol's queues are far smaller; hitting it means the agent misbehaves.
pub const DRAIN_LIMIT: usize = 64;

/// Why a tape could not be replayed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TapeError {
    /// The tape ended inside a field.
    Truncated {
        /// Byte offset where the missing field starts.
        at: usize,
    },
    /// The magic or version is wrong.
    NotATape,
    /// An event tag is unknown.
    BadTag {
        /// Byte offset of the tag.
        at: usize,
        /// The tag.
        tag: u8,
    },
    /// A length field is larger than its buffer allows.
    TooLong {
        /// Byte offset of the length.
        at: usize,
    },
    /// The boot record does not decode.
    BadRecord,
    /// The tape has no End event.
    NoEnd,
    /// The configuration is rejected by the agent.
    Agent(AgentError),
    /// A drain produced more than [`DRAIN_LIMIT`] items of one kind.
    DrainUnbounded,
}

impl core::fmt::Display for TapeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            TapeError::Truncated { at } => write!(f, "tape truncated at byte {at}"),
            TapeError::NotATape => f.write_str("not a version-2 tape"),
            TapeError::BadTag { at, tag } => write!(f, "unknown event tag {tag} at byte {at}"),
            TapeError::TooLong { at } => write!(f, "length field too large at byte {at}"),
            TapeError::BadRecord => f.write_str("boot record does not decode"),
            TapeError::NoEnd => f.write_str("tape has no End event"),
            TapeError::Agent(e) => write!(f, "agent rejects the tape's configuration: {e}"),
            TapeError::DrainUnbounded => write!(f, "a drain produced more than {DRAIN_LIMIT} items"),
        }
    }
}

/// The wrapped [`AgentError`]'s message is part of `Display`, so `source` is
/// left at `None` (a reporter would otherwise print it twice).
impl core::error::Error for TapeError {}

/// A little-endian reader over a byte slice that never panics.
#[derive(Clone, Copy, Debug)]
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], TapeError> {
        let end = self.at.checked_add(n).ok_or(TapeError::Truncated { at: self.at })?;
        let s = self
            .bytes
            .get(self.at..end)
            .ok_or(TapeError::Truncated { at: self.at })?;
        self.at = end;
        Ok(s)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], TapeError> {
        let mut out = [0u8; N];
        out.copy_from_slice(self.take(N)?);
        Ok(out)
    }

    fn u8(&mut self) -> Result<u8, TapeError> {
        Ok(u8::from_le_bytes(self.array()?))
    }

    fn u16(&mut self) -> Result<u16, TapeError> {
        Ok(u16::from_le_bytes(self.array()?))
    }

    fn u32(&mut self) -> Result<u32, TapeError> {
        Ok(u32::from_le_bytes(self.array()?))
    }

    fn u64(&mut self) -> Result<u64, TapeError> {
        Ok(u64::from_le_bytes(self.array()?))
    }

    fn f32(&mut self) -> Result<f32, TapeError> {
        Ok(f32::from_bits(self.u32()?))
    }

    fn instant(&mut self) -> Result<Instant, TapeError> {
        Ok(Instant::from_micros(self.u64()?))
    }

    fn duration(&mut self) -> Result<Duration, TapeError> {
        Ok(Duration::from_micros(self.u64()?))
    }

    fn pose(&mut self) -> Result<Pose, TapeError> {
        Ok(Pose {
            x_m: self.f32()?,
            y_m: self.f32()?,
            theta_rad: self.f32()?,
        })
    }

    fn is_empty(&self) -> bool {
        self.at >= self.bytes.len()
    }
}

/// Something that accepts bytes: a `Vec` on the host, a digest or a
/// semihosting stream on the MCU.
pub trait Emit {
    /// Appends `bytes`.
    fn emit(&mut self, bytes: &[u8]);
}

impl<F: FnMut(&[u8])> Emit for F {
    fn emit(&mut self, bytes: &[u8]) {
        self(bytes)
    }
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
    /// The durable record it booted from.
    pub record: DurableRecord,
    /// The sealer record it booted from.
    pub sealer: SealerRecord,
    /// The goal displacements, `count × (x, y)` as raw bytes.
    goals: &'a [u8],
}

impl Header<'_> {
    /// Number of goals of the formation.
    pub fn goal_count(&self) -> usize {
        self.goals.len() / 8
    }

    /// Displacement d_m of goal `m` (eq. 29).
    pub fn goal(&self, m: usize) -> Option<Point> {
        let at = m.checked_mul(8)?;
        let mut c = Cursor {
            bytes: self.goals.get(at..at.checked_add(8)?)?,
            at: 0,
        };
        Some(Point {
            x_m: c.f32().ok()?,
            y_m: c.f32().ok()?,
        })
    }

    /// The formation, if it fits `GOALS`.
    pub fn formation<const GOALS: usize>(&self) -> Result<Formation<GOALS>, TapeError> {
        // `goals` holds whole 8-byte entries (parse took count × 8 bytes).
        let points = self.goals.chunks_exact(8).map(|c| {
            let mut cur = Cursor { bytes: c, at: 0 };
            Point {
                x_m: cur.f32().unwrap_or(f32::NAN),
                y_m: cur.f32().unwrap_or(f32::NAN),
            }
        });
        Formation::from_points(points).map_err(TapeError::Agent)
    }

    /// Reboots `robot` (booted from this header) in place to the recorded
    /// boot state, without a second agent on the stack.
    pub fn reboot<const GOALS: usize>(&self, robot: &mut Robot<GOALS>) -> Result<(), TapeError> {
        let records = BootRecords {
            swap: self.record,
            sealer: self.sealer,
        };
        robot.reboot(records, self.boot).map_err(TapeError::Agent)
    }

    /// A robot booted as the recorded one was.
    pub fn boot<const GOALS: usize>(&self) -> Result<Robot<GOALS>, TapeError> {
        let records = BootRecords {
            swap: self.record,
            sealer: self.sealer,
        };
        Robot::new(
            self.robot,
            self.params,
            self.platform,
            self.formation()?,
            self.schedule,
            self.swap,
            &self.key,
            records,
            self.boot,
        )
        .map_err(TapeError::Agent)
    }
}

/// One recorded call, borrowing its bytes from the tape.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TapeEvent<'a> {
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
        /// The frame.
        bytes: &'a [u8],
    },
    /// Every `poll_persist` (each persisted at once), then every
    /// `poll_transmit`, then every `poll_event`.
    Drain {
        /// Time.
        now: Instant,
    },
    /// `Robot::control(now, sensors)`.
    Control {
        /// Time.
        now: Instant,
        /// Own pose.
        pose: Pose,
        /// Neighbour positions, `n × (x, y)` as raw bytes, in insertion order.
        neighbours: NeighbourBytes<'a>,
    },
    /// The end of the tape: what the host's replay of it produced.
    End {
        /// Number of output records.
        outputs: u32,
        /// [`Digest`] of their encodings.
        digest: u64,
    },
}

/// Recorded neighbour positions, decoded on use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NeighbourBytes<'a>(&'a [u8]);

impl NeighbourBytes<'_> {
    /// Number of positions.
    pub fn len(&self) -> usize {
        self.0.len() / 8
    }

    /// True when there is none.
    pub fn is_empty(&self) -> bool {
        self.0.len() < 8
    }

    /// The positions, in recorded order.
    pub fn iter(&self) -> impl Iterator<Item = Point> + '_ {
        self.0.chunks_exact(8).map(|c| {
            let mut cur = Cursor { bytes: c, at: 0 };
            Point {
                x_m: cur.f32().unwrap_or(f32::NAN),
                y_m: cur.f32().unwrap_or(f32::NAN),
            }
        })
    }

    /// Loads `sensors` with `pose` and these neighbours, in recorded order.
    pub fn fill(&self, pose: Pose, sensors: &mut Sensors) {
        sensors.pose = pose;
        sensors.neighbours.clear();
        for p in self.iter() {
            sensors.neighbours.insert(pose.position(), p);
        }
    }
}

/// A decoded tape: its header and an iterator over its events.
#[derive(Clone, Copy, Debug)]
pub struct Tape<'a> {
    /// The agent configuration.
    pub header: Header<'a>,
    events: Cursor<'a>,
}

impl<'a> Tape<'a> {
    /// Decodes the header of `bytes`.
    pub fn parse(bytes: &'a [u8]) -> Result<Self, TapeError> {
        let mut c = Cursor { bytes, at: 0 };
        if c.array::<4>()? != TAPE_MAGIC || c.u8()? != TAPE_VERSION {
            return Err(TapeError::NotATape);
        }
        let robot = RobotId(c.u16()?);
        let schedule = Schedule {
            enabled: c.u8()? != 0,
            period: c.duration()?,
            roster: c.u16()?,
            seed: c.u32()?,
        };
        let params = ControlParams {
            k1: c.f32()?,
            k2: c.f32()?,
            k3: c.f32()?,
            refresh_period: c.duration()?,
            collision_radius_m: c.f32()?,
            avoidance_radius_m: c.f32()?,
            min_speed_mps: c.f32()?,
            apf_inner_margin_m: c.f32()?,
        };
        let platform = Platform {
            wheel_radius_m: c.f32()?,
            wheel_base_m: c.f32()?,
            wheel_speed_max_radps: c.f32()?,
            saturate: c.u8()? != 0,
        };
        let swap = SwapConfig {
            exponent_n: c.u8()?,
            retransmit: c.duration()?,
            propose_attempts: c.u8()?,
            query_interval: c.duration()?,
        };
        let key = SwarmKey::new(c.u16()?, c.array()?);
        let boot = c.instant()?;
        let len_at = c.at;
        let record_len = c.u8()? as usize;
        if record_len > RECORD_MAX {
            return Err(TapeError::TooLong { at: len_at });
        }
        let record = DurableRecord::decode(c.take(record_len)?).map_err(|_| TapeError::BadRecord)?;
        let sealer_len = c.u8()? as usize;
        let sealer = SealerRecord::decode(c.take(sealer_len)?).map_err(|_| TapeError::BadRecord)?;
        let count = c.u16()? as usize;
        let goals = c.take(count * 8)?;
        Ok(Tape {
            header: Header {
                robot,
                schedule,
                params,
                platform,
                swap,
                key,
                boot,
                record,
                sealer,
                goals,
            },
            events: c,
        })
    }

    /// The events, in recorded order. Iteration stops after the first error.
    pub fn events(&self) -> Events<'a> {
        Events {
            cursor: self.events,
            failed: false,
        }
    }
}

/// Iterator over the events of a [`Tape`].
#[derive(Clone, Debug)]
pub struct Events<'a> {
    cursor: Cursor<'a>,
    failed: bool,
}

impl<'a> Iterator for Events<'a> {
    type Item = Result<TapeEvent<'a>, TapeError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed || self.cursor.is_empty() {
            return None;
        }
        let item = Self::decode(&mut self.cursor);
        self.failed = item.is_err();
        Some(item)
    }
}

impl<'a> Events<'a> {
    fn decode(c: &mut Cursor<'a>) -> Result<TapeEvent<'a>, TapeError> {
        let tag_at = c.at;
        match c.u8()? {
            0 => Ok(TapeEvent::End {
                outputs: c.u32()?,
                digest: c.u64()?,
            }),
            1 => Ok(TapeEvent::BeginTick {
                now: c.instant()?,
                pose: c.pose()?,
                leader: LeaderState {
                    x_m: c.f32()?,
                    y_m: c.f32()?,
                    theta_rad: c.f32()?,
                    v_mps: c.f32()?,
                    omega_radps: c.f32()?,
                },
            }),
            2 => {
                let now = c.instant()?;
                let from = RobotId(c.u16()?);
                let len_at = c.at;
                let len = c.u8()? as usize;
                if len > MAX_FRAME {
                    return Err(TapeError::TooLong { at: len_at });
                }
                Ok(TapeEvent::Frame {
                    now,
                    from,
                    bytes: c.take(len)?,
                })
            }
            3 => Ok(TapeEvent::Drain { now: c.instant()? }),
            4 => {
                let now = c.instant()?;
                let pose = c.pose()?;
                let n = c.u8()? as usize;
                Ok(TapeEvent::Control {
                    now,
                    pose,
                    neighbours: NeighbourBytes(c.take(n * 8)?),
                })
            }
            tag => Err(TapeError::BadTag { at: tag_at, tag }),
        }
    }
}

/// Writes tapes; used by the host to record one.
pub mod write {
    use super::*;

    fn f32s(out: &mut impl Emit, values: &[f32]) {
        for v in values {
            out.emit(&v.to_bits().to_le_bytes());
        }
    }

    /// The header. `goals` are the displacements d_m; `records` what the robot boots from.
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
    ) -> Result<(), TapeError> {
        out.emit(&TAPE_MAGIC);
        out.emit(&[TAPE_VERSION]);
        out.emit(&robot.0.to_le_bytes());
        out.emit(&[schedule.enabled as u8]);
        out.emit(&schedule.period.micros.to_le_bytes());
        out.emit(&schedule.roster.to_le_bytes());
        out.emit(&schedule.seed.to_le_bytes());
        f32s(out, &[params.k1, params.k2, params.k3]);
        out.emit(&params.refresh_period.micros.to_le_bytes());
        f32s(
            out,
            &[
                params.collision_radius_m,
                params.avoidance_radius_m,
                params.min_speed_mps,
                params.apf_inner_margin_m,
            ],
        );
        f32s(
            out,
            &[
                platform.wheel_radius_m,
                platform.wheel_base_m,
                platform.wheel_speed_max_radps,
            ],
        );
        out.emit(&[platform.saturate as u8, swap.exponent_n]);
        out.emit(&swap.retransmit.micros.to_le_bytes());
        out.emit(&[swap.propose_attempts]);
        out.emit(&swap.query_interval.micros.to_le_bytes());
        out.emit(&key.swarm_id().to_le_bytes());
        out.emit(key.key());
        out.emit(&boot.micros.to_le_bytes());
        let mut buf = [0u8; RECORD_MAX];
        let n = records.swap.encode(&mut buf).map_err(|_| TapeError::BadRecord)?;
        out.emit(&[n as u8]);
        out.emit(buf.get(..n).ok_or(TapeError::BadRecord)?);
        let mut buf = [0u8; SEALER_RECORD_LEN];
        let n = records.sealer.encode(&mut buf).map_err(|_| TapeError::BadRecord)?;
        out.emit(&[n as u8]);
        out.emit(buf.get(..n).ok_or(TapeError::BadRecord)?);
        let count = u16::try_from(goals.len()).map_err(|_| TapeError::TooLong { at: 0 })?;
        out.emit(&count.to_le_bytes());
        for g in goals {
            f32s(out, &[g.x_m, g.y_m]);
        }
        Ok(())
    }

    /// A `begin_tick` call.
    pub fn begin_tick(out: &mut impl Emit, now: Instant, pose: &Pose, leader: &LeaderState) {
        out.emit(&[1]);
        out.emit(&now.micros.to_le_bytes());
        f32s(
            out,
            &[
                pose.x_m,
                pose.y_m,
                pose.theta_rad,
                leader.x_m,
                leader.y_m,
                leader.theta_rad,
                leader.v_mps,
                leader.omega_radps,
            ],
        );
    }

    /// A received frame.
    pub fn frame(out: &mut impl Emit, now: Instant, from: RobotId, bytes: &[u8]) -> Result<(), TapeError> {
        if bytes.len() > MAX_FRAME {
            return Err(TapeError::TooLong { at: 0 });
        }
        out.emit(&[2]);
        out.emit(&now.micros.to_le_bytes());
        out.emit(&from.0.to_le_bytes());
        out.emit(&[bytes.len() as u8]);
        out.emit(bytes);
        Ok(())
    }

    /// A drain of the protocol's outputs.
    pub fn drain(out: &mut impl Emit, now: Instant) {
        out.emit(&[3]);
        out.emit(&now.micros.to_le_bytes());
    }

    /// A control step.
    pub fn control(out: &mut impl Emit, now: Instant, pose: &Pose, neighbours: &[Point]) -> Result<(), TapeError> {
        let n = u8::try_from(neighbours.len()).map_err(|_| TapeError::TooLong { at: 0 })?;
        out.emit(&[4]);
        out.emit(&now.micros.to_le_bytes());
        f32s(out, &[pose.x_m, pose.y_m, pose.theta_rad]);
        out.emit(&[n]);
        for p in neighbours {
            f32s(out, &[p.x_m, p.y_m]);
        }
        Ok(())
    }

    /// The End event with the expected outputs.
    pub fn end(out: &mut impl Emit, outputs: u32, digest: u64) {
        out.emit(&[0]);
        out.emit(&outputs.to_le_bytes());
        out.emit(&digest.to_le_bytes());
    }
}

/// One output of the agent, as produced during a replay.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum OutRecord<'a> {
    /// A control step's result: eq. (41)'s wheel speeds, the fault, the
    /// freeze flag of Assumption 2.
    Control {
        /// `Fault` as a code: 0 none, 1 pose, 2 neighbour, 3 reference, 4 output.
        fault: u8,
        /// Assumption 2.
        frozen: bool,
        /// ω_R, rad/s.
        right_radps: f32,
        /// ω_L, rad/s.
        left_radps: f32,
    },
    /// What `handle_frame` returned: `true` when the frame was accepted.
    FrameResult {
        /// Accepted.
        accepted: bool,
    },
    /// A record to persist, as `Persist::encode` writes it.
    Persist {
        /// 0 swap, 1 sealer.
        kind: u8,
        /// Its token.
        token: u32,
        /// The encoded record.
        bytes: &'a [u8],
    },
    /// A frame sent.
    Transmit {
        /// Receiver.
        to: RobotId,
        /// The frame.
        bytes: &'a [u8],
    },
    /// `Event::Committed`.
    Committed {
        /// The exchange.
        txn: TxnId,
        /// The other robot.
        peer: RobotId,
        /// Goal owned before.
        old_goal: GoalId,
        /// Goal owned now.
        new_goal: GoalId,
        /// 0 decider, 1 participant.
        role: u8,
    },
    /// `Event::Aborted`.
    Aborted {
        /// The exchange.
        txn: TxnId,
        /// The other robot.
        peer: RobotId,
        /// `AbortReason` as a code, 1-based in declaration order.
        reason: u8,
    },
}

fn fault_code(f: Option<Fault>) -> u8 {
    match f {
        None => 0,
        Some(Fault::NonFinitePose) => 1,
        Some(Fault::NonFiniteNeighbour) => 2,
        Some(Fault::NonFiniteReference) => 3,
        Some(Fault::NonFiniteOutput) => 4,
    }
}

fn kind_code(p: &Persist) -> u8 {
    match p {
        Persist::Swap(_) => 0,
        Persist::Sealer(_) => 1,
    }
}

fn reason_code(r: AbortReason) -> u8 {
    match r {
        AbortReason::NoGain => 1,
        AbortReason::PeerBusy => 2,
        AbortReason::NoAnswer => 3,
        AbortReason::Crossed => 4,
        AbortReason::NoLongerHelps => 5,
        AbortReason::UnknownGoal => 6,
        AbortReason::DeciderAborted => 7,
    }
}

/// A fixed buffer that an [`OutRecord`] is encoded into.
struct Buf {
    bytes: [u8; OUT_RECORD_MAX],
    len: usize,
}

impl Buf {
    /// Appends `b`, or as much of it as fits (callers stay within
    /// [`OUT_RECORD_MAX`]). Byte by byte, so there is no length check that
    /// could panic.
    fn put(&mut self, b: &[u8]) {
        for (slot, byte) in self.bytes.iter_mut().skip(self.len).zip(b) {
            *slot = *byte;
            self.len += 1;
        }
    }

    fn txn(&mut self, t: TxnId) {
        self.put(&t.proposer.0.to_le_bytes());
        self.put(&t.seq.to_le_bytes());
    }

    fn as_slice(&self) -> &[u8] {
        self.bytes.get(..self.len).unwrap_or(&[])
    }
}

impl OutRecord<'_> {
    /// The record for a control step's output.
    pub fn from_output(out: &Output) -> OutRecord<'static> {
        OutRecord::Control {
            fault: fault_code(out.fault),
            frozen: out.frozen,
            right_radps: out.wheels.right_radps,
            left_radps: out.wheels.left_radps,
        }
    }

    /// The record for a protocol event.
    pub fn from_event(ev: &Event) -> OutRecord<'static> {
        match *ev {
            Event::Committed {
                txn,
                peer,
                old_goal,
                new_goal,
                role,
            } => OutRecord::Committed {
                txn,
                peer,
                old_goal,
                new_goal,
                role: match role {
                    Role::Decider => 0,
                    Role::Participant => 1,
                },
            },
            Event::Aborted { txn, peer, reason } => OutRecord::Aborted {
                txn,
                peer,
                reason: reason_code(reason),
            },
        }
    }

    /// Hands the canonical encoding (at most [`OUT_RECORD_MAX`] bytes) to `out`.
    /// Byte slices longer than their field allows are cut to fit.
    pub fn encode(&self, out: &mut impl Emit) {
        let mut b = Buf {
            bytes: [0; OUT_RECORD_MAX],
            len: 0,
        };
        match *self {
            OutRecord::Control {
                fault,
                frozen,
                right_radps,
                left_radps,
            } => {
                b.put(&[1, fault, frozen as u8]);
                b.put(&right_radps.to_bits().to_le_bytes());
                b.put(&left_radps.to_bits().to_le_bytes());
            }
            OutRecord::FrameResult { accepted } => b.put(&[2, accepted as u8]),
            OutRecord::Persist { kind, token, bytes } => {
                let bytes = bytes.get(..PERSIST_MAX).unwrap_or(bytes);
                b.put(&[3, kind]);
                b.put(&token.to_le_bytes());
                b.put(&[bytes.len() as u8]);
                b.put(bytes);
            }
            OutRecord::Transmit { to, bytes } => {
                let bytes = bytes.get(..MAX_FRAME).unwrap_or(bytes);
                b.put(&[4]);
                b.put(&to.0.to_le_bytes());
                b.put(&[bytes.len() as u8]);
                b.put(bytes);
            }
            OutRecord::Committed {
                txn,
                peer,
                old_goal,
                new_goal,
                role,
            } => {
                b.put(&[5]);
                b.txn(txn);
                b.put(&peer.0.to_le_bytes());
                b.put(&old_goal.0.to_le_bytes());
                b.put(&new_goal.0.to_le_bytes());
                b.put(&[role]);
            }
            OutRecord::Aborted { txn, peer, reason } => {
                b.put(&[6]);
                b.txn(txn);
                b.put(&peer.0.to_le_bytes());
                b.put(&[reason]);
            }
        }
        out.emit(b.as_slice());
    }
}

impl<'a> OutRecord<'a> {
    /// Decodes one record from the front of `bytes`; returns it and the rest.
    pub fn decode(bytes: &'a [u8]) -> Result<(Self, &'a [u8]), TapeError> {
        let mut c = Cursor { bytes, at: 0 };
        let tag_at = c.at;
        let rec = match c.u8()? {
            1 => OutRecord::Control {
                fault: c.u8()?,
                frozen: c.u8()? != 0,
                right_radps: c.f32()?,
                left_radps: c.f32()?,
            },
            2 => OutRecord::FrameResult { accepted: c.u8()? != 0 },
            3 => {
                let kind = c.u8()?;
                let token = c.u32()?;
                let n = c.u8()? as usize;
                OutRecord::Persist {
                    kind,
                    token,
                    bytes: c.take(n)?,
                }
            }
            4 => {
                let to = RobotId(c.u16()?);
                let n = c.u8()? as usize;
                OutRecord::Transmit { to, bytes: c.take(n)? }
            }
            5 => OutRecord::Committed {
                txn: TxnId {
                    proposer: RobotId(c.u16()?),
                    seq: c.u32()?,
                },
                peer: RobotId(c.u16()?),
                old_goal: GoalId(c.u16()?),
                new_goal: GoalId(c.u16()?),
                role: c.u8()?,
            },
            6 => OutRecord::Aborted {
                txn: TxnId {
                    proposer: RobotId(c.u16()?),
                    seq: c.u32()?,
                },
                peer: RobotId(c.u16()?),
                reason: c.u8()?,
            },
            tag => return Err(TapeError::BadTag { at: tag_at, tag }),
        };
        Ok((rec, bytes.get(c.at..).unwrap_or(&[])))
    }
}

/// FNV-1a, 64 bit: a tiny digest of the output stream, identical on every
/// platform. Not cryptographic; it only has to notice an accidental difference.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Digest(pub u64);

impl Digest {
    /// The FNV-1a offset basis.
    pub const fn new() -> Self {
        Digest(0xcbf2_9ce4_8422_2325)
    }
}

impl Default for Digest {
    fn default() -> Self {
        Digest::new()
    }
}

impl Emit for Digest {
    fn emit(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 ^= *b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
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

/// Feeds every event of `tape` to `robot`, in order, and hands each output to
/// `harness`. `sensors` is scratch space (it is large, so the caller decides
/// where it lives). The End event is required.
pub fn replay<const GOALS: usize>(
    tape: &Tape<'_>,
    robot: &mut Robot<GOALS>,
    sensors: &mut Sensors,
    harness: &mut impl Harness<GOALS>,
) -> Result<Summary, TapeError> {
    let mut out = Outputs {
        digest: Digest::new(),
        count: 0,
    };
    let (mut events, mut control_steps) = (0u32, 0u32);
    for event in tape.events() {
        match event? {
            TapeEvent::End { outputs, digest } => {
                return Ok(Summary {
                    events,
                    control_steps,
                    outputs: out.count,
                    digest: out.digest.0,
                    expected_outputs: outputs,
                    expected_digest: digest,
                });
            }
            TapeEvent::BeginTick { now, pose, leader } => robot.begin_tick(now, &pose, &leader),
            TapeEvent::Frame { now, from, bytes } => {
                let accepted = robot.handle_frame(now, from, bytes).is_ok();
                out.record(harness, &OutRecord::FrameResult { accepted });
            }
            TapeEvent::Drain { now } => drain(robot, now, harness, &mut out)?,
            TapeEvent::Control { now, pose, neighbours } => {
                neighbours.fill(pose, sensors);
                let o = harness.control(robot, now, sensors);
                out.record(harness, &OutRecord::from_output(&o));
                control_steps = control_steps.saturating_add(1);
            }
        }
        events = events.saturating_add(1);
    }
    Err(TapeError::NoEnd)
}

/// The output side of a replay: the digest and the count.
struct Outputs {
    digest: Digest,
    count: u32,
}

impl Outputs {
    fn record(&mut self, sink: &mut impl Sink, rec: &OutRecord<'_>) {
        let digest = &mut self.digest;
        rec.encode(&mut |bytes: &[u8]| {
            digest.emit(bytes);
            sink.output(bytes);
        });
        self.count = self.count.saturating_add(1);
    }
}

/// The drain the host-sim world performs: persist every record at once, then
/// send every frame, then release every event (`World::drain`).
fn drain<const GOALS: usize>(
    robot: &mut Robot<GOALS>,
    now: Instant,
    sink: &mut impl Sink,
    out: &mut Outputs,
) -> Result<(), TapeError> {
    let mut n = 0;
    while let Some((token, record)) = robot.poll_persist() {
        let mut buf = [0u8; PERSIST_MAX];
        let len = record.encode(&mut buf).map_err(|_| TapeError::BadRecord)?;
        out.record(
            sink,
            &OutRecord::Persist {
                kind: kind_code(&record),
                token: token.token,
                bytes: buf.get(..len).unwrap_or(&[]),
            },
        );
        robot.handle_persisted(token);
        n += 1;
        if n > DRAIN_LIMIT {
            return Err(TapeError::DrainUnbounded);
        }
    }
    let mut buf = [0u8; MAX_FRAME];
    n = 0;
    while let Some((to, len)) = robot.poll_transmit(now, &mut buf) {
        out.record(
            sink,
            &OutRecord::Transmit {
                to,
                bytes: buf.get(..len).unwrap_or(&buf),
            },
        );
        n += 1;
        if n > DRAIN_LIMIT {
            return Err(TapeError::DrainUnbounded);
        }
    }
    n = 0;
    while let Some(ev) = robot.poll_event() {
        out.record(sink, &OutRecord::from_event(&ev));
        n += 1;
        if n > DRAIN_LIMIT {
            return Err(TapeError::DrainUnbounded);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::vec::Vec as StdVec;

    fn tiny_tape() -> StdVec<u8> {
        let mut t = StdVec::new();
        let mut out = |b: &[u8]| t.extend_from_slice(b);
        let goals = [Point { x_m: 1.0, y_m: 0.0 }, Point { x_m: -1.0, y_m: 0.0 }];
        let schedule = Schedule {
            enabled: true,
            period: Duration::from_millis(100),
            roster: 2,
            seed: 7,
        };
        write::header(
            &mut out,
            RobotId(0),
            &schedule,
            &ControlParams::paper(),
            &Platform::paper(false),
            &SwapConfig::DEFAULT,
            &SwarmKey::new(3, [9; 32]),
            Instant::ZERO,
            &BootRecords::fresh(GoalId(1)),
            &goals,
        )
        .unwrap();
        for k in 0..20u64 {
            let now = Instant::from_millis(10 * k);
            let pose = Pose {
                x_m: 0.01 * k as f32,
                y_m: 0.5,
                theta_rad: 0.1,
            };
            write::begin_tick(&mut out, now, &pose, &LeaderState::default());
            write::drain(&mut out, now);
            write::control(&mut out, now, &pose, &[Point { x_m: 0.5, y_m: 0.5 }]).unwrap();
        }
        t
    }

    struct Collect(StdVec<u8>);

    impl Sink for Collect {
        fn output(&mut self, record: &[u8]) {
            self.0.extend_from_slice(record);
        }
    }

    impl<const G: usize> Harness<G> for Collect {}

    #[test]
    fn test_replay_round_trips_and_outputs_decode() {
        let mut bytes = tiny_tape();
        let tape = Tape::parse(&bytes).unwrap();
        let mut robot: Robot<4> = tape.header.boot().unwrap();
        let mut sensors = Sensors::new(Pose::default());
        // No End yet.
        assert_eq!(
            replay(&tape, &mut robot, &mut sensors, &mut Collect(StdVec::new())),
            Err(TapeError::NoEnd)
        );
        let mut first = Collect(StdVec::new());
        let mut robot: Robot<4> = tape.header.boot().unwrap();
        let _ = replay(&tape, &mut robot, &mut sensors, &mut first);
        let mut digest = Digest::new();
        digest.emit(&first.0);
        let mut count = 0;
        let mut rest = first.0.as_slice();
        while !rest.is_empty() {
            let (rec, r) = OutRecord::decode(rest).unwrap();
            let mut again = StdVec::new();
            rec.encode(&mut |b: &[u8]| again.extend_from_slice(b));
            assert_eq!(&again[..], &rest[..rest.len() - r.len()]);
            rest = r;
            count += 1;
        }
        write::end(&mut |b: &[u8]| bytes.extend_from_slice(b), count, digest.0);
        let tape = Tape::parse(&bytes).unwrap();
        let mut robot: Robot<4> = tape.header.boot().unwrap();
        let s = replay(&tape, &mut robot, &mut sensors, &mut Collect(StdVec::new())).unwrap();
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
                assert!(replay(&tape, &mut robot, &mut sensors, &mut Collect(StdVec::new())).is_err());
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
                let _ = replay(&tape, &mut robot, &mut sensors, &mut Collect(StdVec::new()));
            }
        }
        assert_eq!(Tape::parse(b"KWTP\x01").unwrap_err(), TapeError::NotATape);
    }
}
