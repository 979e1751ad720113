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
//! The firmware types (`Output`, `Event`, `Pose`, ...) travel as they are,
//! through their serde derives (the firmware's `serde` feature): one
//! serialisation path, no mirror types. Every `f32` travels as its four
//! bytes, so the world sees bit-identical outputs.

use firmware::controller::Output;
use firmware::{LeaderState, Pose};
use protocol::record::DurableRecord;
use protocol::swap::Event;
use protocol::wire::MAX_FRAME;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::fmt;

/// First byte of every datagram of this transport. Version 2: the durable
/// records are of record version 3 (no `applied` field).
pub const VERSION: u8 = 2;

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
    /// Own pose.
    pub pose: Pose,
    /// The leader.
    pub leader: LeaderState,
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
// One per request and reply, moved a few times: its size costs nothing.
#[allow(clippy::large_enum_variant)]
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
    /// Frames the protocol rejected after the link accepted them.
    pub rejected: u32,
    /// What the link made of the frames of this request, and the durable
    /// writes of each record kind it made.
    pub link: swarm_sim::world::LinkStats,
    /// Frames the world listed that never arrived within the wait (lost).
    pub missing: Vec<Tag>,
    /// Frames that arrived but the robot's link refused (so the checker
    /// does not take a vote from them, as in process).
    pub refused: Vec<Tag>,
    /// After each durable write, in order: what the flash reads back.
    pub records: Vec<Option<DurableRecord>>,
    /// Every frame `poll_transmit` produced, in order (copies of what went on the air).
    pub sent: Vec<Sent>,
    /// Every protocol event, in order.
    pub events: Vec<Event>,
    /// The wheel command for this tick if no further round reaches the robot
    /// (computed on a copy of the agent, see `udp::robot`).
    pub output: Output,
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
    /// The link salt the robot sealed it under (for the world's checkers:
    /// the salt of a data frame is never on the air).
    pub salt: u32,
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

#[cfg(test)]
mod tests {
    use super::*;
    use firmware::controller::Fault;
    use firmware::{Point, Unicycle, Wheels};
    use nalgebra::Vector2;
    use protocol::swap::{AbortReason, Role};
    use protocol::wire::TxnId;
    use protocol::{GoalId, RobotId};

    fn tag(now_us: u64, round: u16, from: u16, index: u16) -> Tag {
        Tag {
            now_us,
            round,
            from,
            index,
        }
    }

    fn round_trip<T: Serialize + DeserializeOwned + Checked + PartialEq + fmt::Debug>(msg: &T) -> Vec<u8> {
        let bytes = to_vec(msg).unwrap();
        assert_eq!(&decode::<T>(&bytes).unwrap(), msg);
        bytes
    }

    #[test]
    fn test_peer_frame_golden_bytes() {
        let msg = PeerFrame {
            tag: tag(10_000, 1, 2, 3),
            frame: vec![0xaa, 0xbb],
        };
        // version, now_us = 10 000 as a varint, round, from, index, frame length, frame.
        assert_eq!(round_trip(&msg), [2, 0x90, 0x4e, 1, 2, 3, 2, 0xaa, 0xbb]);
    }

    #[test]
    fn test_requests_golden_bytes() {
        let shutdown = Request {
            seq: 5,
            body: Body::Shutdown,
        };
        assert_eq!(round_trip(&shutdown), [2, 5, 3]);
        let round = Request {
            seq: 1,
            body: Body::Round(Round {
                now_us: 0,
                round: 2,
                deliver: vec![tag(1, 0, 3, 4)],
                drain: true,
            }),
        };
        assert_eq!(round_trip(&round), [2, 1, 2, 0, 2, 1, 1, 0, 3, 4, 1]);
        let tick = Request {
            seq: 2,
            body: Body::Tick(Tick {
                now_us: 0,
                pose: Pose {
                    x_m: 1.0,
                    y_m: 0.0,
                    theta_rad: 0.0,
                },
                leader: LeaderState::default(),
                neighbours: vec![[0.5, -0.5]],
                drain: false,
            }),
        };
        let mut want = vec![2, 2, 1, 0, 0x00, 0x00, 0x80, 0x3f];
        want.extend([0; 8 + 20]);
        want.extend([1, 0x00, 0x00, 0x00, 0x3f, 0x00, 0x00, 0x00, 0xbf, 0]);
        assert_eq!(round_trip(&tick), want);
        let start = Request {
            seq: 1,
            body: Body::Start(Start {
                ports: vec![40001, 40002],
                record: DurableRecord::new(GoalId(1)),
                drop_probability: 0.25,
                drop_seed: 7,
                frame_wait_us: 50_000,
                keep_us: 20_000,
                hang_at_us: None,
            }),
        };
        round_trip(&start);
    }

    #[test]
    fn test_to_world_golden_bytes() {
        let hello = ToWorld::Hello(Hello {
            id: 7,
            build: 1,
            scenario: 2,
        });
        assert_eq!(round_trip(&hello), [2, 0, 7, 1, 2]);
        let bye = ToWorld::Bye {
            id: 1,
            seq: 9,
            stats: RobotStats {
                peer_sent: 5,
                ..RobotStats::default()
            },
        };
        assert_eq!(round_trip(&bye), [2, 3, 1, 9, 5, 0, 0, 0, 0, 0, 0]);
        let reply = ToWorld::Reply(Reply {
            id: 1,
            seq: 2,
            owned_goal: 3,
            rejected: 0,
            link: Default::default(),
            missing: vec![],
            refused: vec![],
            records: vec![Some(DurableRecord::new(GoalId(4)))],
            sent: vec![Sent {
                to: 5,
                tag: tag(0, 0, 1, 0),
                frame: vec![9],
                on_air: true,
                salt: 0x0102_0304,
            }],
            events: vec![],
            output: zero_output(),
        });
        // id, seq, owned goal, rejected 0; the link tally (16 zero varints);
        // no missing and no refused tags; the records; the frame sent with
        // its salt (a varint); no events; the output: no fault, not frozen.
        let mut want = vec![2, 2, 1, 2, 3, 0];
        want.extend([0; 16]);
        want.extend([0, 0]);
        want.extend([
            1, 1, 4, 0, 0, 0, 1, 5, 0, 0, 1, 0, 1, 9, 1, 0x84, 0x86, 0x88, 0x08, 0, 0, 0,
        ]);
        // 27 zero f32s of the output.
        want.extend([0; 27 * 4]);
        assert_eq!(round_trip(&reply), want);
    }

    /// An output whose every field is zero (the golden bytes below).
    fn zero_output() -> Output {
        Output {
            nearest_neighbour_m: 0.0,
            scale: 0.0,
            ..Output::default()
        }
    }

    #[test]
    fn test_output_round_trips_bit_for_bit() {
        let mut o = zero_output();
        o.frozen = true;
        o.goal = Point { x_m: 0.1, y_m: -0.2 };
        o.errors.e_theta_rad = 1.5;
        o.repulsion_e = Vector2::new(0.3, -0.4);
        o.wheels = Wheels {
            right_radps: 48.6,
            left_radps: -3.25,
        };
        o.applied = Unicycle {
            v_mps: 0.7,
            omega_radps: -0.01,
        };
        o.nearest_neighbour_m = f32::INFINITY;
        // A NaN keeps its bits too.
        o.scale = f32::from_bits(0x7fc0_1234);
        for fault in [None, Some(Fault::NonFiniteNeighbour), Some(Fault::NonFiniteOutput)] {
            o.fault = fault;
            let bytes = to_vec(&o).unwrap();
            let back: Output = postcard::from_bytes(&bytes[1..]).unwrap();
            assert_eq!(to_vec(&back).unwrap(), bytes);
            assert_eq!(back.scale.to_bits(), 0x7fc0_1234);
        }
    }

    #[test]
    fn test_events_round_trip() {
        let txn = TxnId {
            proposer: RobotId(3),
            seq: 9,
        };
        let mut events = vec![];
        for role in [Role::Decider, Role::Participant] {
            events.push(Event::Committed {
                txn,
                peer: RobotId(1),
                old_goal: GoalId(2),
                new_goal: GoalId(5),
                role,
            });
        }
        for reason in AbortReason::ALL {
            events.push(Event::Aborted {
                txn,
                peer: RobotId(1),
                reason,
            });
        }
        for e in events {
            let mut buf = [0u8; 64];
            let bytes = postcard::to_slice(&e, &mut buf).unwrap();
            assert_eq!(postcard::from_bytes::<Event>(bytes).unwrap(), e);
        }
    }

    #[test]
    fn test_bad_datagrams_are_errors_not_panics() {
        assert_eq!(decode::<Request>(&[]), Err(CodecError::Empty));
        assert_eq!(decode::<Request>(&[1, 5, 3]), Err(CodecError::WrongVersion(1)));
        assert_eq!(decode::<Request>(&[2, 5]), Err(CodecError::Malformed));
        assert_eq!(decode::<Request>(&[2, 5, 3, 0]), Err(CodecError::TrailingBytes));
        assert_eq!(decode::<Request>(&[2, 5, 9]), Err(CodecError::Malformed));
        let long = PeerFrame {
            tag: tag(0, 0, 0, 0),
            frame: vec![0; MAX_FRAME + 1],
        };
        assert_eq!(decode::<PeerFrame>(&to_vec(&long).unwrap()), Err(CodecError::Malformed));
        let bad_drop = Request {
            seq: 1,
            body: Body::Start(Start {
                ports: vec![],
                record: DurableRecord::new(GoalId(0)),
                drop_probability: 2.0,
                drop_seed: 0,
                frame_wait_us: 0,
                keep_us: 0,
                hang_at_us: None,
            }),
        };
        assert_eq!(
            decode::<Request>(&to_vec(&bad_drop).unwrap()),
            Err(CodecError::Malformed)
        );
        // Every prefix of valid datagrams, and some noise: errors, never panics.
        let good = to_vec(&Request {
            seq: 1,
            body: Body::Round(Round {
                now_us: 123_456,
                round: 2,
                deliver: vec![tag(1, 2, 3, 4); 3],
                drain: true,
            }),
        })
        .unwrap();
        for k in 0..good.len() {
            assert!(decode::<Request>(&good[..k]).is_err());
            assert!(decode::<ToWorld>(&good[..k]).is_err());
            assert!(decode::<PeerFrame>(&good[..k]).is_err());
        }
        let mut x = 0x1234_5678u32;
        for len in 0..300 {
            let noise: Vec<u8> = (0..len)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 17;
                    x ^= x << 5;
                    x as u8
                })
                .collect();
            let _ = decode::<Request>(&noise);
            let _ = decode::<ToWorld>(&noise);
            let _ = decode::<PeerFrame>(&noise);
        }
    }

    #[test]
    fn test_largest_messages_fit_one_datagram() {
        // A tick of a robot with the whole formation capacity in sensing range.
        let tick = Request {
            seq: u32::MAX,
            body: Body::Tick(Tick {
                now_us: u64::MAX,
                pose: Pose {
                    x_m: f32::MAX,
                    y_m: f32::MAX,
                    theta_rad: f32::MAX,
                },
                leader: LeaderState {
                    x_m: f32::MAX,
                    y_m: f32::MAX,
                    theta_rad: f32::MAX,
                    v_mps: f32::MAX,
                    omega_radps: f32::MAX,
                },
                neighbours: vec![[f32::MAX; 2]; swarm_sim::boot::HOST_MAX_GOALS - 1],
                drain: true,
            }),
        };
        assert!(to_vec(&tick).unwrap().len() < MAX_DATAGRAM / 4);
        // A reply far larger than one drain can produce.
        let reply = ToWorld::Reply(Reply {
            id: u16::MAX,
            seq: u32::MAX,
            owned_goal: u16::MAX,
            rejected: u32::MAX,
            link: swarm_sim::world::LinkStats {
                accepted: u64::MAX,
                replayed: u64::MAX,
                sealer_writes: u64::MAX,
                ..Default::default()
            },
            missing: vec![tag(u64::MAX, u16::MAX, u16::MAX, u16::MAX); 256],
            refused: vec![tag(u64::MAX, u16::MAX, u16::MAX, u16::MAX); 256],
            records: vec![Some(DurableRecord::new(GoalId(u16::MAX))); 64],
            sent: vec![
                Sent {
                    to: u16::MAX,
                    tag: tag(u64::MAX, u16::MAX, u16::MAX, u16::MAX),
                    frame: vec![0xff; MAX_FRAME],
                    on_air: true,
                    salt: u32::MAX,
                };
                256
            ],
            events: vec![],
            output: zero_output(),
        });
        assert!(to_vec(&reply).unwrap().len() < MAX_DATAGRAM);
    }
}
