//! What each fuzz target checks. Every function takes the fuzzer's bytes and
//! panics on a violated property; libFuzzer (`fuzz/fuzz_targets`) calls them
//! on nightly, and `tests/corpus.rs` replays the committed corpus and crash
//! inputs through them on stable.

use firmware::{ControlParams, Controller, LeaderState, Platform, Point, Pose, Reference, Sensors};
use protocol::auth::{MAX_SEALED, Opener, SealerRecord};
use protocol::record::{DurableRecord, RECORD_MAX};
use protocol::swap::{Event, GoalPositions, Swap, SwapConfig, View};
use protocol::wire::{self, Header, MAX_FRAME, Message, TxnId, Vote};
use protocol::{Duration, GoalId, Instant, RobotId};

/// Reads fuzz bytes as a stream of small values; zeros once exhausted.
struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
    fn u8(&mut self) -> u8 {
        match self.0.split_first() {
            Some((&b, rest)) => {
                self.0 = rest;
                b
            }
            None => 0,
        }
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes([self.u8(), self.u8()])
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes([self.u8(), self.u8(), self.u8(), self.u8()])
    }
    /// Any bit pattern: NaN, infinities and subnormals included.
    fn f32_bits(&mut self) -> f32 {
        f32::from_bits(self.u32())
    }
    /// Mostly plausible numbers, sometimes any bit pattern.
    fn f32(&mut self) -> f32 {
        match self.u8() % 8 {
            0 => self.f32_bits(),
            1 => [0.0, -0.0, f32::MAX, f32::MIN, f32::EPSILON, 1e30, -1e-30][usize::from(self.u8() % 7)],
            _ => f32::from(self.u16() as i16) / 1000.0,
        }
    }
    /// Metres and speeds a robot can meet (±32 m in mm steps), and signed zeros.
    fn plausible_f32(&mut self) -> f32 {
        match self.u8() % 16 {
            0 => 0.0,
            1 => -0.0,
            _ => f32::from(self.u16() as i16) / 1000.0,
        }
    }
    fn take(&mut self, n: usize) -> &[u8] {
        let n = n.min(self.0.len());
        let (head, rest) = self.0.split_at(n);
        self.0 = rest;
        head
    }
}

// ----- target 1: decode every message type and record -----

/// Decodes `data` as a wire frame, a durable record, and the two records of
/// `protocol::auth`. Whatever decodes must re-encode, and encode → decode →
/// encode must give the same bytes (bit-exact, NaN payloads included).
pub fn decode_roundtrip(data: &[u8]) {
    decode_all(data);
    // Random bytes almost never carry a valid CRC, so the fuzzer would never
    // get past it: also try the bytes as a body, with version and CRC added.
    for version in [wire::PROTOCOL_VERSION, protocol::record::RECORD_VERSION] {
        let mut sealed = Vec::with_capacity(data.len() + 5);
        sealed.push(version);
        sealed.extend_from_slice(data);
        let crc = crc32(&sealed);
        sealed.extend_from_slice(&crc.to_le_bytes());
        decode_all(&sealed);
    }
}

/// CRC-32/ISO-HDLC (zlib's), written out here so the harness checks the
/// crate's checksum against an independent one.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

fn decode_all(data: &[u8]) {
    if let Ok((header, msg)) = wire::decode(data) {
        let mut first = [0u8; MAX_FRAME];
        let n = wire::encode(&header, &msg, &mut first).expect("a decoded frame re-encodes");
        let (h2, m2) = wire::decode(&first[..n]).expect("an encoded frame decodes");
        let mut second = [0u8; MAX_FRAME];
        let n2 = wire::encode(&h2, &m2, &mut second).expect("re-encodes");
        assert_eq!(first[..n], second[..n2], "frame encoding is not stable");
        assert!(n <= wire::MAX_FRAME_USED);
    }
    if let Ok(record) = DurableRecord::decode(data) {
        let mut first = [0u8; RECORD_MAX];
        let n = record.encode(&mut first).expect("a decoded record re-encodes");
        let again = DurableRecord::decode(&first[..n]).expect("an encoded record decodes");
        assert_eq!(again, record);
        let mut second = [0u8; RECORD_MAX];
        let n2 = again.encode(&mut second).expect("re-encodes");
        assert_eq!(first[..n], second[..n2], "record encoding is not stable");
    }
    if let Ok(record) = SealerRecord::decode(data) {
        let mut buf = [0u8; protocol::auth::SEALER_RECORD_LEN];
        let n = record.encode(&mut buf).expect("re-encodes");
        assert_eq!(&buf[..n], data, "fixed layout: decode then encode is the identity");
    }
    // No bytes without the key open as an authenticated frame. One window
    // for three peers: frames from several of them give windows up.
    let mut opener: Opener<1> = Opener::new(0x5A17, RobotId(2), &[0x42; 32], 4);
    let mut out = [0u8; MAX_SEALED];
    let from = RobotId(u16::from(data.first().copied().unwrap_or(0) % 4));
    assert!(
        opener.open(from, data, Some(0), &mut out).is_err(),
        "unauthenticated bytes accepted"
    );
    // The same bytes as a sequence of frames from several senders.
    for chunk in data.chunks(48) {
        let from = RobotId(u16::from(chunk.first().copied().unwrap_or(0) % 4));
        let result = opener.open(from, chunk, Some(0), &mut out);
        assert!(result.is_err(), "unauthenticated bytes accepted");
        if result == Err(protocol::auth::OpenError::TableFull) {
            opener.rotated();
        }
        assert_eq!(opener.check_invariants(), Ok(()));
    }
}

// ----- target 2: one robot's Swap under arbitrary inputs -----

const ME: RobotId = RobotId(2);
const GOALS: [[f32; 2]; 4] = [[0.0, 0.0], [4.0, 0.0], [0.0, 4.0], [4.0, 4.0]];

/// Feeds one robot's `Swap` an arbitrary sequence of frames (arbitrary bytes,
/// and well-formed frames of every kind built from the fuzz bytes, so deep
/// states are reached), timeouts, proposals, persists (the latest record, an
/// old token, or none) and reboots from flash. Checks after every step:
///
/// * no frame and no event leaves while a handed-out record is not durable;
/// * every record handed out encodes and decodes to itself;
/// * `owned_goal` is always the goal flash holds: it changes only when a
///   record that changes it is durable;
/// * every frame sent decodes, comes from this robot, and fits the frame.
pub fn swap_sequence(data: &[u8]) {
    let mut input = Bytes(data);
    let config = SwapConfig {
        exponent_n: 2 + input.u8() % 3,
        retransmit: Duration::from_millis(u64::from(input.u8() % 100)),
        propose_attempts: input.u8() % 5,
        query_interval: Duration::from_millis(u64::from(input.u8() % 200)),
        // Fixed (no input byte, so the corpus keeps its meaning); small, so
        // runs cross block boundaries.
        seq_block: 3,
    };
    let mut flash = DurableRecord::new(GoalId(u16::from(input.u8() % 4)));
    let mut now = Instant::ZERO;
    let mut swap = Swap::new(ME, config, flash, now);
    let mut pending: Option<(u32, DurableRecord)> = None;
    let mut old_token = 0u32;
    let mut position_m = [input.f32(), input.f32()];
    let mut steps = 0;
    while !input.is_empty() && steps < 500 {
        steps += 1;
        let view = View {
            position_m,
            goals: &GOALS as &dyn GoalPositions,
        };
        match input.u8() % 10 {
            0 => {
                let from = RobotId(u16::from(input.u8() % 4));
                let len = usize::from(input.u8() % 70);
                let bytes = input.take(len).to_vec();
                let _ = swap.handle(now, from, &bytes, &view);
            }
            1..=3 => {
                let (from, bytes) = structured_frame(&mut input);
                let _ = swap.handle(now, from, &bytes, &view);
            }
            4 => {
                now += Duration::from_millis(u64::from(input.u8()));
                swap.handle_timeout(now);
            }
            5 => {
                let peer = RobotId(u16::from(input.u8() % 4));
                let _ = swap.propose(now, peer, &view);
            }
            6 | 7 => {
                if let Some((token, record)) = pending.take() {
                    flash = record;
                    swap.handle_persisted(token);
                    old_token = token;
                }
            }
            8 => swap.handle_persisted(old_token.wrapping_sub(u32::from(input.u8() % 3))),
            _ => match input.u8() % 3 {
                0 => {
                    // Power loss: the unwritten record and all else is gone.
                    swap = Swap::new(ME, config, flash, now);
                    pending = None;
                    // Tokens restart at every boot.
                    old_token = 0;
                }
                1 => position_m = [input.f32(), input.f32()],
                _ => now += Duration::from_micros(u64::from(input.u32())),
            },
        }
        invariants(&swap, "a step");
        drain(&mut swap, now, &mut pending);
        // What the controller tracks is what flash holds, at every step.
        assert_eq!(swap.owned_goal(), flash.goal, "owned goal is not the durable goal");
    }
}

/// `Swap::check_invariants`: a broken one is a failure, named with the state.
fn invariants(swap: &Swap, after: &str) {
    if let Err(e) = swap.check_invariants() {
        panic!("invariant broken after {after}: {e}\n{swap:?}");
    }
}

fn drain(swap: &mut Swap, now: Instant, pending: &mut Option<(u32, DurableRecord)>) {
    if let Some((token, record)) = swap.poll_persist() {
        invariants(swap, "poll_persist");
        let mut buf = [0u8; RECORD_MAX];
        let n = record.encode(&mut buf).expect("every record fits RECORD_MAX");
        assert_eq!(
            DurableRecord::decode(&buf[..n]),
            Ok(record),
            "record does not round-trip"
        );
        *pending = Some((token, record));
    }
    let mut buf = [0u8; MAX_FRAME];
    let mut sent = 0;
    while let Some((to, len)) = swap.poll_transmit(now, &mut buf) {
        assert!(pending.is_none(), "a frame left before its record was durable");
        let (header, _) = wire::decode(&buf[..len]).expect("sent frames decode");
        assert_eq!(header, Header { from: ME, to });
        sent += 1;
        assert!(sent < 64, "poll_transmit must run dry");
        invariants(swap, "poll_transmit");
    }
    while let Some(event) = swap.poll_event() {
        assert!(pending.is_none(), "an event left before its record was durable");
        if let Event::Committed { old_goal, new_goal, .. } = event {
            assert_ne!(old_goal, new_goal);
        }
    }
    invariants(swap, "poll_event");
}

/// A well-formed frame for `ME` built from fuzz bytes.
fn structured_frame(input: &mut Bytes) -> (RobotId, Vec<u8>) {
    let from = RobotId(1 + u16::from(input.u8() % 3));
    let to = if input.u8().is_multiple_of(16) {
        RobotId(input.u16())
    } else {
        ME
    };
    let proposer = match input.u8() % 4 {
        0 => ME,
        1 => RobotId(input.u16()),
        _ => from,
    };
    let txn = TxnId {
        proposer,
        seq: u32::from(input.u8() % 4),
    };
    let goal = GoalId(u16::from(input.u8() % 5));
    let position_m = [input.f32(), input.f32()];
    // The preparation nonce reuses the sequence byte rather than reading one
    // more, so the committed corpus keeps its meaning; ME's own nonces are
    // small too (its sequence counter), so matching ones are reached.
    let nonce = txn.seq;
    let msg = match input.u8() % 7 {
        0 => Message::Propose { txn, position_m, goal },
        1 => Message::Vote {
            txn,
            vote: Vote::Yes {
                position_m,
                goal,
                nonce,
            },
        },
        2 => Message::Vote {
            txn,
            vote: if input.u8().is_multiple_of(2) {
                Vote::NoGain
            } else {
                Vote::Busy
            },
        },
        3 => Message::Decision {
            txn,
            commit: true,
            nonce,
        },
        4 => Message::Decision {
            txn,
            commit: false,
            nonce,
        },
        5 => Message::Query { txn, nonce },
        _ => Message::Ack { txn, nonce },
    };
    let mut buf = [0u8; MAX_FRAME];
    let n = wire::encode(&Header { from, to }, &msg, &mut buf).expect("every message fits");
    (from, buf[..n].to_vec())
}

// ----- target 3: the controller under arbitrary sensor inputs -----

/// Feeds `Controller::step` arbitrary poses, neighbours, leader references
/// and time steps, with saturation on or off, under either tracking law. The
/// first byte chooses between plausible inputs (metres and speeds a robot can
/// meet, plus zeros and signed zeros) and arbitrary ones (any bit pattern,
/// 1e37 m, f32::MAX) with its bit 0, saturation with bit 1 and the law with
/// bit 2 (eq. 16, or the VFO law of `firmware::vfo`).
///
/// Always: no panic; the wheel speeds sent to the motors and the scale are
/// finite; a fault stops the wheels; with saturation on, |ω_R|, |ω_L| ≤
/// ω_max·(1 + 1e-6) (eqs. 41–43) and the applied motion is finite.
/// For plausible inputs, every term of the output is finite.
///
/// The applied motion is finite for every input: an overflow there is
/// reported as `Fault::NonFiniteOutput` (an earlier finding of this target,
/// pinned by `applied_overflow_without_saturation_is_a_fault`).
pub fn controller_step(data: &[u8]) {
    let mut input = Bytes(data);
    let mode = input.u8();
    let plausible = mode.is_multiple_of(2);
    let platform = Platform::paper(mode % 4 < 2);
    let params = if mode & 4 == 0 {
        ControlParams::paper()
    } else {
        ControlParams::vfo()
    };
    let Ok(mut controller) = Controller::new(params, platform) else {
        panic!("the shipped parameters are valid");
    };
    let omega_max = platform.wheel_speed_max_radps * (1.0 + 1e-6);
    let mut now = Instant::ZERO;
    let mut steps = 0;
    while !input.is_empty() && steps < 200 {
        steps += 1;
        now += Duration::from_micros(u64::from(input.u16()) * 16);
        let mut num = || if plausible { input.plausible_f32() } else { input.f32() };
        let pose = Pose {
            x_m: num(),
            y_m: num(),
            theta_rad: num(),
        };
        let count = num().to_bits() % 8;
        let mut sensors = Sensors::new(pose);
        for k in 0..count {
            let (dx, dy) = (num(), num());
            let neighbour = if k % 2 == 0 {
                // Near the robot, where the APF acts.
                Point {
                    x_m: pose.x_m + dx / 8.0,
                    y_m: pose.y_m + dy / 8.0,
                }
            } else {
                Point { x_m: dx, y_m: dy }
            };
            sensors.neighbours.insert(pose.position(), neighbour);
        }
        let reference = Reference {
            leader: LeaderState {
                x_m: num(),
                y_m: num(),
                theta_rad: num(),
                v_mps: num(),
                omega_radps: num(),
            },
            displacement: Point { x_m: num(), y_m: num() },
        };
        if num().to_bits().is_multiple_of(32) {
            controller.reset();
        }
        let out = controller.step(now, &sensors, &reference);
        let motors = [out.wheels.right_radps, out.wheels.left_radps, out.scale];
        assert!(motors.iter().all(|x| x.is_finite()), "non-finite wheel command {out:?}");
        if out.fault.is_some() {
            assert_eq!((out.wheels.right_radps, out.wheels.left_radps), (0.0, 0.0));
        }
        assert!(
            out.applied.v_mps.is_finite() && out.applied.omega_radps.is_finite(),
            "{out:?}"
        );
        if platform.saturate {
            assert!(
                out.wheels.max_abs_radps() <= omega_max,
                "wheel speed {} above the limit: {out:?}",
                out.wheels.max_abs_radps()
            );
        }
        if plausible {
            let terms = [
                out.command.v_mps,
                out.command.omega_radps,
                out.applied.v_mps,
                out.applied.omega_radps,
                out.terms.total.v_mps,
                out.terms.total.omega_radps,
                out.correction.x,
                out.correction.y,
                out.errors.e_theta_rad,
                out.wheels_unscaled.right_radps,
                out.wheels_unscaled.left_radps,
            ];
            assert!(
                terms.iter().all(|x| x.is_finite()),
                "non-finite term for plausible input {out:?}"
            );
            assert!(!out.nearest_neighbour_m.is_nan());
        }
    }
}

// ----- target 4: the authenticated link under an arbitrary radio -----

/// One end of a link: its sealer, its opener, and what its flash holds.
struct LinkEnd {
    me: RobotId,
    sealer: protocol::auth::Sealer,
    opener: Opener<1>,
    flash: SealerRecord,
    /// A record handed out but not yet reported durable.
    pending: Option<(u32, SealerRecord)>,
}

const LINK_SWARM: u16 = 0x0B0B;
const LINK_KEY: [u8; 32] = [0x5C; 32];

/// Boots of the link in this process, over every execution: each boot's
/// entropy is drawn from it, so that no two boots anywhere in a fuzzing run
/// share a salt's source, as two boots of a robot do not share what its RNG
/// gives. (libFuzzer carries bytes from one execution into the next; a frame
/// of another execution then stands for a frame recorded before a wipe,
/// under the same constant key: the finding `link_sequence-crash-1d024bbd`.)
/// The salts themselves are 32 bits: two boots share one with probability
/// 2⁻³², the bound `protocol::auth` states.
static LINK_BOOTS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// The next boot's entropy: splitmix64 of the process's boot count.
fn link_entropy() -> u64 {
    let n = LINK_BOOTS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let mut z = n.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl LinkEnd {
    fn boot(me: RobotId, peer: RobotId, flash: SealerRecord) -> Self {
        LinkEnd {
            me,
            sealer: protocol::auth::Sealer::new(LINK_SWARM, me, &LINK_KEY, flash, link_entropy()),
            opener: Opener::new(LINK_SWARM, me, &LINK_KEY, me.0.max(peer.0) + 1),
            flash,
            pending: None,
        }
    }

    /// Opens `bytes` from `from` as the agent does: a sender whose counters
    /// went back, or a peer with no window free, makes this end rotate its session.
    fn open<'a>(
        &mut self,
        from: RobotId,
        bytes: &[u8],
        out: &'a mut [u8; MAX_SEALED],
    ) -> Result<&'a [u8], protocol::auth::OpenError> {
        let result = self.opener.open(from, bytes, self.sealer.session(), out);
        if matches!(
            result,
            Err(protocol::auth::OpenError::Rewound | protocol::auth::OpenError::TableFull)
        ) {
            self.sealer.rotate();
            self.opener.rotated();
        }
        result
    }
}

/// Two robots' links (`protocol::auth`) over a radio the fuzz bytes drive:
/// seals, notices, deliveries of any frame ever sent (so duplicates, replays
/// and reordering), bit flips, truncations, persists that come late or never,
/// reboots that keep only the last durable sealer record, flash wiped, and
/// flash restored from any image it ever held. Every boot draws fresh
/// entropy ([`link_entropy`]). Checks after every step:
///
/// * no (sender, salt, counter), that is no nonce under the key, seals two
///   frames, across reboots, wipes and restores; and no counter is used that
///   the durable record of the boot does not cover;
/// * a data frame the link accepts is byte for byte one a member sealed in
///   this execution, with the plaintext it was sealed with, for the salt its
///   receiver has now; a notice accepted from arbitrary bytes (notices are not
///   bound to their receiver, by design) is well formed and only teaches a
///   salt;
/// * no data frame is accepted twice by one receiver, across its reboots and
///   wipes;
/// * both ends' `Sealer::check_invariants` and `Opener::check_invariants` hold.
pub fn link_sequence(data: &[u8]) {
    use std::collections::{BTreeMap, BTreeSet};
    let ids = [RobotId(1), RobotId(2)];
    let mut ends = [
        LinkEnd::boot(ids[0], ids[1], SealerRecord::FRESH),
        LinkEnd::boot(ids[1], ids[0], SealerRecord::FRESH),
    ];
    // Every frame sent: (sender index, bytes, plaintext, receiver salt it was sealed for).
    let mut air: Vec<(usize, Vec<u8>, Vec<u8>, u32)> = Vec::new();
    // Every nonce used: (salt, counter) per sender.
    let mut used: [BTreeSet<(u32, u32)>; 2] = [BTreeSet::new(), BTreeSet::new()];
    // Every data frame accepted, per receiver, over all its lives.
    let mut accepted: [BTreeSet<Vec<u8>>; 2] = [BTreeSet::new(), BTreeSet::new()];
    // Every image each flash held, for restores.
    let mut images: [Vec<SealerRecord>; 2] = [vec![SealerRecord::FRESH], vec![SealerRecord::FRESH]];
    let mut sealed: BTreeMap<Vec<u8>, Vec<u8>> = BTreeMap::new();
    let mut b = Bytes(data);
    let mut now = Instant::ZERO;
    let mut steps = 0;
    while !b.is_empty() && steps < 4096 {
        steps += 1;
        now += Duration::from_millis(u64::from(b.u8()));
        let i = usize::from(b.u8() & 1);
        let other = 1 - i;
        match b.u8() % 8 {
            0 | 1 => {
                // Seal a plaintext for the peer's salt as known.
                let len = usize::from(b.u8()) % (protocol::auth::MAX_PLAINTEXT + 1);
                let plain: Vec<u8> = (0..len).map(|k| k as u8 ^ b.u8()).collect();
                let to_salt = ends[i].opener.peer_salt(ids[other]);
                let mut out = [0u8; MAX_SEALED];
                if let Ok(n) = ends[i].sealer.seal(ids[other], to_salt, &plain, &mut out) {
                    let env = protocol::auth::Envelope::parse(&out[..n]).expect("a sealed frame parses");
                    let nonce = (ends[i].sealer.salt(), env.counter);
                    assert!(used[i].insert(nonce), "nonce {nonce:?} used twice");
                    assert!(
                        env.counter < ends[i].flash.reserved,
                        "counter beyond the durable reservation"
                    );
                    sealed.insert(out[..n].to_vec(), plain.clone());
                    air.push((i, out[..n].to_vec(), plain, to_salt));
                }
            }
            2 | 3 => {
                // Deliver any frame ever sent, perhaps damaged.
                if air.is_empty() {
                    continue;
                }
                let k = usize::from(b.u16()) % air.len();
                let (from, mut bytes, _, _) = air[k].clone();
                match b.u8() % 4 {
                    0 => {
                        let bit = usize::from(b.u16()) % (bytes.len() * 8);
                        bytes[bit / 8] ^= 1 << (bit % 8);
                    }
                    1 => bytes.truncate(usize::from(b.u8()) % bytes.len()),
                    _ => {}
                }
                let to = 1 - from;
                let session = ends[to].sealer.session();
                let mut out = [0u8; MAX_SEALED];
                if let Ok(plain) = ends[to].open(ids[from], &bytes, &mut out) {
                    let original = sealed.get(&bytes).expect("accepted bytes no member sealed");
                    assert_eq!(plain, &original[..], "plaintext changed in flight");
                    if !protocol::auth::is_notice(&bytes) {
                        assert!(accepted[to].insert(bytes.clone()), "a data frame accepted twice");
                        let sealed_for = air.iter().find(|(_, f, _, _)| *f == bytes).map(|a| a.3);
                        assert_eq!(sealed_for, session, "accepted a frame sealed for another salt");
                    }
                }
            }
            4 => {
                // The host writes the next record (the write may be lost to a reboot).
                if let Some(p) = ends[i].sealer.poll_persist() {
                    ends[i].pending = Some(p);
                }
                if b.u8() % 2 == 0
                    && let Some((token, record)) = ends[i].pending.take()
                {
                    ends[i].flash = record;
                    images[i].push(record);
                    ends[i].sealer.handle_persisted(token);
                }
            }
            5 => {
                if let Some(peer) = ends[i].opener.take_notice(now) {
                    let mut out = [0u8; MAX_SEALED];
                    let to_salt = ends[i].opener.peer_salt(peer);
                    if let Ok(n) = ends[i].sealer.seal_notice(peer, to_salt, &mut out) {
                        let env = protocol::auth::Envelope::parse(&out[..n]).expect("a notice parses");
                        let nonce = (ends[i].sealer.salt(), env.counter);
                        assert!(used[i].insert(nonce), "nonce {nonce:?} used twice");
                        sealed.insert(out[..n].to_vec(), Vec::new());
                        air.push((i, out[..n].to_vec(), Vec::new(), to_salt));
                    }
                }
            }
            6 => {
                // Reboot: the durable record survives, or the flash was
                // wiped, or restored from an image it once held.
                let flash = match b.u8() % 4 {
                    0 => SealerRecord::FRESH,
                    1 => images[i][usize::from(b.u16()) % images[i].len()],
                    _ => ends[i].flash,
                };
                ends[i] = LinkEnd::boot(ids[i], ids[other], flash);
            }
            _ => {
                // Arbitrary bytes from the radio.
                let len = usize::from(b.u8()) % 80;
                let bytes = b.take(len).to_vec();
                let mut out = [0u8; MAX_SEALED];
                if let Ok(plain) = ends[i].open(ids[other], &bytes, &mut out) {
                    if protocol::auth::is_notice(&bytes) {
                        assert!(plain.is_empty(), "a notice with a plaintext");
                    } else {
                        assert!(sealed.contains_key(&bytes), "arbitrary bytes accepted");
                        assert!(accepted[i].insert(bytes.clone()), "a data frame accepted twice");
                    }
                }
            }
        }
        for end in &ends {
            let checked = end.sealer.check_invariants().and(end.opener.check_invariants());
            if let Err(e) = checked {
                panic!(
                    "{}: invariant broken at step {steps}: {e}\n{:?}\n{:?}",
                    end.me, end.sealer, end.opener
                );
            }
        }
    }
}

// ----- target 5: three robots' agents over an arbitrary radio -----

mod agent_swarm;
pub use agent_swarm::agent_swarm;
