//! Authenticated frames: Section 9's exchange must stay atomic and isolated
//! when the radio is shared with someone who does not follow the protocol,
//! and when a robot's flash is wiped or restored from an old image.
//!
//! The CRC of [`crate::wire`] catches noise, not intent: anyone with a radio
//! can forge a `Decision { commit: true }` and hand a robot a goal another
//! robot owns, or replay a real one. This module wraps every plaintext frame
//! of [`crate::wire`] in an AEAD envelope, so [`crate::swap::Swap`] is
//! unchanged and only ever sees frames a swarm member sent, each once, in the
//! order it was sent:
//!
//! ```text
//! data frame:
//! [AUTH_VERSION] [swarm u16] [from u16] [to u16] [counter u32]   header, all LE
//! [ChaCha20 of the plaintext wire frame]                           ≤ wire::MAX_FRAME_USED bytes
//! [Poly1305 tag, 16 bytes]
//! nonce:           swarm ‖ from ‖ counter ‖ sender's salt u32      (the salt is never sent here)
//! associated data: header ‖ receiver's salt u32                    (known to both ends, never sent)
//!
//! notice:
//! [NOTICE_VERSION] [swarm u16] [from u16] [to u16] [counter u32]
//! [sender's salt u32] [receiver's salt as the sender knows it u32]  in clear, authenticated
//! [Poly1305 tag, 16 bytes]                                          (empty ciphertext)
//! nonce:           swarm ‖ from ‖ counter ‖ sender's salt
//! associated data: the 19 bytes before the tag
//!
//! beacon (to every robot in range, `to` = RobotId::BROADCAST):
//! [BEACON_VERSION] [swarm u16] [from u16] [0xFFFF u16] [counter u32]
//! [sender's salt u32] [body, 10 bytes]                              in clear, authenticated
//! [Poly1305 tag, 16 bytes]                                          (empty ciphertext)
//! nonce:           swarm ‖ from ‖ counter ‖ sender's salt
//! associated data: the 25 bytes before the tag
//! ```
//!
//! A beacon ([`Sealer::seal_beacon`], [`Opener::open_beacon`]) tells whoever
//! hears it something advisory (the agent: its position and goal, to rank
//! partners): it is authentic, but no receiver's window tracks it, so a
//! replayed one is accepted again. It never reaches `Swap`. Since it is
//! bound to no receiver, its tag's truth is the same for every member: a host
//! that hands one beacon to many openers may check the tag once
//! ([`Opener::judge_beacon`]) and pass the [`BeaconVerdict`] along
//! ([`Opener::open_beacon_judged`]); each opener heeds it only for the very
//! bytes, sender, key and swarm it was found for.
//!
//! ChaCha20-Poly1305 (RFC 8439) under a per-swarm 32-byte key from the
//! robot's configuration (never compiled into the firmware). The header is
//! authenticated but not encrypted, so a receiver drops frames of another
//! swarm or for another robot without any cryptography. A data frame is as
//! long as before the salts were added (64 bytes at most, the radio's frame):
//! the salts travel only in notices, and each end remembers its peers'.
//!
//! # A salt per boot: what a wiped or restored flash cannot undo
//!
//! Every counter (`epoch ‖ sequence`, 16 bits each) is persisted before use
//! ([`Sealer::poll_persist`]), so while flash only moves forward no counter
//! is ever used twice. But flash does not always move forward: a full chip
//! erase at re-flashing, a board replaced under the same identity, or an
//! image restored from a backup sets the sealer back to an old record, and
//! it would use its counters again under the same long-lived key (a repeated
//! ChaCha20-Poly1305 nonce leaks the XOR of two plaintexts and the Poly1305
//! key). And a receiver that lost its state must not accept a frame recorded
//! before the loss. Both rest on one value the flash cannot hold: the
//! robot's **salt**, 32 bits drawn afresh at every boot from the hardware
//! RNG (the host draws it from the run's seed), never 0 ([`NO_SALT`]):
//!
//! * **The sender's salt is in the nonce.** A sealer set back to an old
//!   record uses old counters under a new salt, hence new nonces. Two boots
//!   give the same nonce only if their 32-bit salts are equal *and* their
//!   counters overlap: at most `n²/2³³` over `n` boots that lost their
//!   flash (about 1 % at 10 000 wipes under one key; rotate the swarm key
//!   long before that, or move to XChaCha20-Poly1305's 192-bit nonce).
//! * **The receiver's salt is in the associated data.** A frame verifies only
//!   for the salt its receiver had when it was sealed, so nothing sealed for
//!   a robot before any reboot (wiped or not) verifies after it. A receiver
//!   writes nothing about replays to flash, and needs none.
//! * **Notices teach the salts.** A receiver that cannot verify a data frame
//!   (unknown sender salt, or bound to an old salt of its own) owes its
//!   sender a *notice* ([`Opener::take_notice`], at most one per
//!   [`NOTICE_INTERVAL`] per peer): its own salt, and the salt it believes
//!   the peer has. The peer learns the first, and answers with a notice of
//!   its own when the second is wrong. A notice is authentic (sealed under
//!   the key, with a counter of its sender) but deliberately not bound to
//!   its receiver's salt: it is what binds the two ends in the first place.
//!   A replayed old notice teaches a stale salt; the next data frame then
//!   fails, and one more round of notices repairs it. It carries nothing for
//!   `Swap` and is never accepted as a data frame (its own version byte).
//!   So a reboot costs each peer one or two round trips.
//!
//! # Each data frame at most once
//!
//! [`Opener`] keeps, per peer, the lowest counter it may still accept
//! (`floor`, in RAM only): a data frame is accepted only if its tag verifies
//! (under the peer's salt as last learned, and this robot's current salt)
//! and its counter is at least `floor`, which then moves above it. Within
//! one salt of the receiver, accepted counters from a peer only rise, so no
//! frame is accepted twice; across the receiver's salts none verifies twice.
//! A frame overtaken by a later one is dropped, and `Swap` retransmits.
//!
//! A peer whose flash went back shows up with counters below the floor its
//! earlier boot left, under a salt the floor was not set with
//! ([`OpenError::Rewound`]). Lowering that floor would let the earlier
//! boot's frames in again, so the receiver instead starts a new session of
//! its own: [`Sealer::rotate`] draws its next salt (a bijection of the boot's
//! entropy and a rotation count, so distinct within the boot) and
//! [`Opener::rotated`] empties every floor. Every frame sealed for the old
//! salt is then dead, and its peers learn the new one from notices. A
//! replayed frame can force at most one rotation: the rotation kills it.
//!
//! # A bounded table of peers
//!
//! The roster is a number (the ids below it are members), not a table:
//! [`Opener`] holds a window for at most `PEERS` peers at a time, given out
//! as frames arrive and kept sorted by id. A swarm of 10 000 robots then
//! costs a robot `PEERS` windows of 26 bytes (a 24-byte window and its
//! peer's 2-byte id, kept apart for the lookup), not 10 000. A new peer takes a
//! free window, or else the least recently used window whose floor is empty
//! (no frame of the current session accepted from it): forgetting that one
//! forgets a learned salt, which one more round of notices repairs, and no
//! accepted counter, so nothing can be accepted twice. A window with a floor
//! is never simply forgotten: the peer's next replay would find no floor.
//! When every window has one, the new peer's frame is refused
//! ([`OpenError::TableFull`]) and the caller rotates, as for
//! [`OpenError::Rewound`]: every frame sealed for the old salt is dead, so
//! every floor may start again, and every window becomes free to give up.
//! The at-most-once argument above is unchanged; a rotation costs each
//! active peer a round of notices. A beacon takes only a free window, so
//! beacons of robots merely in range never push out a partner. A frame
//! that forces a rotation need not be authentic (its window is needed to
//! verify it), so a radio adversary can force rotations, as it could jam;
//! it can never make a frame count twice.
//!
//! `Swap` does not *need* per-sender order for safety: the model checker
//! (tests/model.rs) once found that over a radio that duplicates and
//! reorders without bound a participant that reboots prepares a finished
//! exchange again from a late Propose and applies its late commit again;
//! outcomes are now bound to the preparation's nonce, and the checker finds
//! no counterexample over either radio. Per-sender order remains a second
//! line of defence, and the authentication itself is what stops forged
//! frames.
//!
//! # What this does not give
//!
//! * The key is the swarm's, not the robot's: it proves membership. A member
//!   that is itself compromised can impersonate any other member; per-robot
//!   keys (or signatures) would be needed against that.
//! * The salt is only as good as the RNG: a robot whose RNG repeats after a
//!   wipe reuses nonces (the simulator's planted `ConstantSalt` shows the
//!   checker catching it). Salts need to be distinct, not secret.
//! * Only the link survives a wipe. The goal exchange's own record
//!   ([`crate::record`]) holds the goal the robot owns; a wiped or restored
//!   swap record double-assigns goals, and recovering it needs a protocol of
//!   its own (asking the peers), which is not here.
//! * A receiver that rotates costs every peer a round of notices, like a
//!   reboot; an attacker replaying recorded frames can cause at most one
//!   rotation per frame sealed for the receiver's current salt.
//!
//! # Call order
//!
//! Boot the sealer from the record last read back from flash
//! ([`SealerRecord::FRESH`] on first boot) and the boot's entropy, the opener
//! from the roster. Then, after every call: drain the sealer's
//! `poll_persist`, write, and report with `handle_persisted`; before draining
//! `Swap::poll_transmit`, check [`Sealer::is_ready`] (a frame whose `seal`
//! returns `NeedPersist` is lost, and `Swap` retransmits it); seal each frame
//! for [`Opener::peer_salt`] of its receiver; seal [`Opener::take_notice`]'s
//! notices with [`Sealer::seal_notice`]; pass every received frame through
//! [`Opener::open`] with [`Sealer::session`], and only a non-empty plaintext
//! to `Swap::handle`; on [`OpenError::Rewound`] or [`OpenError::TableFull`],
//! rotate both halves.
//!
//! ```
//! use protocol::auth::{Opener, Sealer, SealerRecord, MAX_SEALED, NOTICE_LEN, NO_SALT};
//! use protocol::{Instant, RobotId};
//! // A test key. Real keys come from each robot's configuration, entropy from its RNG.
//! let key = [7u8; 32];
//! let mut a = Sealer::new(9, RobotId(1), &key, SealerRecord::FRESH, 0x1111);
//! let mut b = Sealer::new(9, RobotId(2), &key, SealerRecord::FRESH, 0x2222);
//! for s in [&mut a, &mut b] {
//!     let (token, _record) = s.poll_persist().unwrap();
//!     // ... write the record to flash, then:
//!     s.handle_persisted(token);
//! }
//! let mut opener_a: Opener<4> = Opener::new(9, RobotId(1), &key, 3);
//! let mut opener_b: Opener<4> = Opener::new(9, RobotId(2), &key, 3);
//! let (mut frame, mut out) = ([0u8; MAX_SEALED], [0u8; MAX_SEALED]);
//! // Robot 1 knows nothing of robot 2 yet: its first frame cannot verify...
//! let len = a.seal(RobotId(2), NO_SALT, b"plaintext wire frame", &mut frame).unwrap();
//! assert!(opener_b.open(RobotId(1), &frame[..len], b.session(), &mut out).is_err());
//! // ... so robot 2 owes it a notice, and robot 1 answers with its own.
//! assert_eq!(opener_b.take_notice(Instant::ZERO), Some(RobotId(1)));
//! let n = b.seal_notice(RobotId(1), opener_b.peer_salt(RobotId(1)), &mut frame).unwrap();
//! assert_eq!(n, NOTICE_LEN);
//! assert_eq!(opener_a.open(RobotId(2), &frame[..n], a.session(), &mut out).unwrap(), b"");
//! assert_eq!(opener_a.take_notice(Instant::ZERO), Some(RobotId(2)));
//! let n = a.seal_notice(RobotId(2), opener_a.peer_salt(RobotId(2)), &mut frame).unwrap();
//! assert_eq!(opener_b.open(RobotId(1), &frame[..n], b.session(), &mut out).unwrap(), b"");
//! // Now both know both salts: the retransmission is accepted, once.
//! let len = a.seal(RobotId(2), opener_a.peer_salt(RobotId(2)), b"plaintext wire frame", &mut frame).unwrap();
//! assert_eq!(opener_b.open(RobotId(1), &frame[..len], b.session(), &mut out).unwrap(), b"plaintext wire frame");
//! assert!(opener_b.open(RobotId(1), &frame[..len], b.session(), &mut out).is_err());
//! ```

use crate::codec;
use crate::ids::RobotId;
use crate::invariant::InvariantError;
use crate::time::{Duration, Instant};
use crate::wire;
use chacha20poly1305::aead::AeadInPlace;
use chacha20poly1305::{ChaCha20Poly1305, Key, KeyInit, Nonce, Tag};
use core::fmt;
use postcard::experimental::max_size::MaxSize;
use serde::{Deserialize, Serialize};

/// First byte of an authenticated data frame; differs from
/// [`wire::PROTOCOL_VERSION`], so the two kinds cannot be mistaken.
pub const AUTH_VERSION: u8 = 0xA1;

/// First byte of a notice (see the module documentation).
pub const NOTICE_VERSION: u8 = 0xA2;

/// Bytes of the authenticated header: version, swarm, from, to, counter.
pub const HEADER_LEN: usize = 1 + 2 + 2 + 2 + 4;

/// Bytes of the Poly1305 tag.
pub const TAG_LEN: usize = 16;

/// Bytes an envelope adds to a plaintext frame.
pub const OVERHEAD: usize = HEADER_LEN + TAG_LEN;

/// Largest plaintext sealed: the largest plaintext wire frame.
pub const MAX_PLAINTEXT: usize = wire::MAX_FRAME_USED;

/// Largest authenticated frame.
pub const MAX_SEALED: usize = OVERHEAD + MAX_PLAINTEXT;

/// First byte of a beacon (see the module documentation).
pub const BEACON_VERSION: u8 = 0xA3;

/// Bytes a beacon carries for its user after the sender's salt (the agent
/// puts its position and goal there).
pub const BEACON_BODY_LEN: usize = 10;

/// Bytes of a beacon: header, the sender's salt, body, tag.
pub const BEACON_LEN: usize = HEADER_LEN + 4 + BEACON_BODY_LEN + TAG_LEN;

/// Bytes a notice carries in clear after its header: the sender's salt and
/// the receiver's salt as the sender knows it.
pub const NOTICE_BODY_LEN: usize = 4 + 4;

/// Bytes of a notice.
pub const NOTICE_LEN: usize = HEADER_LEN + NOTICE_BODY_LEN + TAG_LEN;

// Authenticated frames still fit the radio's 64-byte frame.
const _: () = assert!(MAX_SEALED <= wire::MAX_FRAME && NOTICE_LEN <= MAX_SEALED && BEACON_LEN <= MAX_SEALED);

/// The salt no robot ever has: what a robot seals with for a peer whose salt
/// it has not learned (such a frame never verifies, and earns a notice).
pub const NO_SALT: u32 = 0;

/// Bits of a counter that number the frames within one epoch.
pub const SEQUENCE_BITS: u32 = 16;

/// Counters of one epoch, reserved by one write of the sealer's record.
pub const EPOCH_LEN: u32 = 1 << SEQUENCE_BITS;

/// The last epoch, never sealed with (kept free since the notices of the
/// first link design were bound to it; its counters stay unused).
pub const NOTICE_EPOCH: u16 = u16::MAX;

/// Shortest time between two notices to the same peer.
pub const NOTICE_INTERVAL: Duration = Duration::from_millis(50);

const _: () = assert!(core::mem::size_of::<Window>() == 24);

/// First byte of an encoded [`SealerRecord`].
pub const SEALER_RECORD_VERSION: u8 = 1;

/// Bytes of an encoded [`SealerRecord`]: version, body at its `MaxSize`, CRC.
/// The body is one fixed-width integer, so every record is exactly this long.
pub const SEALER_RECORD_LEN: usize = codec::VERSION_LEN + SealerRecord::POSTCARD_MAX_SIZE + codec::CHECKSUM_LEN;

/// The epoch of a counter.
pub const fn epoch_of(counter: u32) -> u16 {
    (counter >> SEQUENCE_BITS) as u16
}

/// Salt number `rotation` of a boot whose RNG gave `entropy`: murmur3's
/// 32-bit finaliser (a bijection) of the folded entropy plus the rotation
/// count, so the salts of one boot are distinct (for 2³² rotations), and
/// those of two boots equal with probability 2⁻³². Never [`NO_SALT`]: the
/// one rotation that would give it is skipped (the caller's count moves on).
pub const fn salt_of(entropy: u64, rotation: u32) -> u32 {
    let folded = (entropy ^ (entropy >> 32)) as u32;
    let mut h = folded.wrapping_add(rotation);
    h ^= h >> 16;
    h = h.wrapping_mul(0x85eb_ca6b);
    h ^= h >> 13;
    h = h.wrapping_mul(0xc2b2_ae35);
    h ^= h >> 16;
    h
}

// ----- durable records -----

/// What the sealer keeps in flash: the end of its counter reservation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SealerRecord {
    /// Every counter below this may have been used; a boot starts at the
    /// first epoch at or above it. Fixed-width (postcard's `fixint::le`), not
    /// a varint, so every record has the same length and a torn write is
    /// always shorter than a whole one.
    #[serde(with = "postcard::fixint::le")]
    pub reserved: u32,
}

/// The body is one `u32` as `fixint::le`: four bytes, not the varint's five
/// that `#[derive(MaxSize)]` would count (it does not see the serde attribute).
impl MaxSize for SealerRecord {
    const POSTCARD_MAX_SIZE: usize = core::mem::size_of::<u32>();
}

impl SealerRecord {
    /// A robot that never sealed a frame.
    pub const FRESH: SealerRecord = SealerRecord { reserved: 0 };

    /// `[SEALER_RECORD_VERSION] [postcard: reserved u32 LE] [CRC-32 LE]`
    /// (`protocol::codec`) into `buf` (use a `[u8; SEALER_RECORD_LEN]`);
    /// returns the length, always [`SEALER_RECORD_LEN`].
    pub fn encode(&self, buf: &mut [u8]) -> Result<usize, wire::EncodeError> {
        codec::seal(SEALER_RECORD_VERSION, self, buf)
    }

    /// Decodes a record written by [`SealerRecord::encode`]. Never panics.
    pub fn decode(bytes: &[u8]) -> Result<Self, wire::DecodeError> {
        codec::open(SEALER_RECORD_VERSION, bytes)
    }
}

// ----- errors and counters -----

/// Why [`Sealer::seal`] produced no frame. The counter is consumed only on success.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SealError {
    /// No durable counter is left: persist the record from
    /// [`Sealer::poll_persist`] and report it first.
    NeedPersist,
    /// Every counter of this key is used: the swarm needs a new key.
    Exhausted,
    /// The plaintext is longer than [`MAX_PLAINTEXT`].
    TooLong,
    /// `out` is shorter than the sealed frame.
    BufferTooSmall,
}

/// Why [`Opener::open`] rejected a frame. Each has its own counter in
/// [`AuthCounters`]; a rejection changes nothing else (but a notice due).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OpenError {
    /// Shorter than an empty envelope, longer than [`MAX_SEALED`], not
    /// [`AUTH_VERSION`] or [`NOTICE_VERSION`], or a notice not [`NOTICE_LEN`] long.
    Malformed,
    /// Sealed for another swarm.
    WrongSwarm,
    /// Addressed to another robot.
    NotForMe,
    /// The header's sender is not the link-layer sender.
    SenderMismatch,
    /// The sender is not a known member.
    UnknownSender,
    /// This robot has no durable counter yet (its sealer's first record is
    /// not persisted), so it could not answer: data frames wait for it.
    NotReady,
    /// The tag does not verify: forged, tampered with in flight, sealed for
    /// an earlier salt of this robot, or under a salt of the sender this
    /// robot has not learned. (They cannot be told apart without the key;
    /// that is the point of the tag.) A notice is due to the named sender.
    BadTag,
    /// Authentic, but its counter is below the sender's floor: a replay, a
    /// duplicate, or a frame overtaken by a later one.
    Replayed,
    /// `out` is shorter than the plaintext.
    BufferTooSmall,
    /// Authentic, below the sender's floor, and under a salt of the sender
    /// other than the one the floor was set under: the sender's counters went
    /// back (its flash was wiped or restored), or this is a frame of an
    /// earlier boot of it. The caller must rotate ([`Sealer::rotate`],
    /// [`Opener::rotated`]) for the sender to be heard again.
    Rewound,
    /// A member without a window, and every window holds a floor: the table
    /// is full of peers heard from in this session. The caller must rotate
    /// ([`Sealer::rotate`], [`Opener::rotated`]), which empties every floor,
    /// for a window to be given up (see "A bounded table of peers").
    TableFull,
}

impl fmt::Display for SealError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            SealError::NeedPersist => "no durable counter: persist the sealer record first",
            SealError::Exhausted => "counters of this key exhausted",
            SealError::TooLong => "plaintext longer than the largest frame",
            SealError::BufferTooSmall => "output buffer too small",
        })
    }
}

impl fmt::Display for OpenError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            OpenError::Malformed => "not an authenticated frame",
            OpenError::WrongSwarm => "frame of another swarm",
            OpenError::NotForMe => "frame for another robot",
            OpenError::SenderMismatch => "header sender is not the link sender",
            OpenError::UnknownSender => "sender is not a member",
            OpenError::NotReady => "no durable counter yet: persist the sealer record first",
            OpenError::BadTag => "forged, tampered or stale-salt frame",
            OpenError::Replayed => "replayed or overtaken frame",
            OpenError::BufferTooSmall => "output buffer too small",
            OpenError::Rewound => "sender's counters went back: rotate the session",
            OpenError::TableFull => "no window free for a new peer: rotate the session",
        })
    }
}

impl core::error::Error for SealError {}
impl core::error::Error for OpenError {}

/// Diagnostics of an [`Opener`], one counter per outcome. Every counter saturates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct AuthCounters {
    /// Frames accepted (notices included).
    pub accepted: u32,
    /// [`OpenError::Malformed`].
    pub malformed: u32,
    /// [`OpenError::WrongSwarm`].
    pub wrong_swarm: u32,
    /// [`OpenError::NotForMe`].
    pub not_for_me: u32,
    /// [`OpenError::SenderMismatch`].
    pub sender_mismatch: u32,
    /// [`OpenError::UnknownSender`].
    pub unknown_sender: u32,
    /// [`OpenError::NotReady`].
    pub not_ready: u32,
    /// [`OpenError::BadTag`]: forged, tampered, or a stale salt.
    pub bad_tag: u32,
    /// [`OpenError::Replayed`].
    pub replayed: u32,
    /// [`OpenError::BufferTooSmall`].
    pub buffer_too_small: u32,
    /// Notices handed out by [`Opener::take_notice`].
    pub notices_sent: u32,
    /// [`OpenError::Rewound`].
    pub rewound: u32,
    /// [`OpenError::TableFull`].
    pub table_full: u32,
    /// Windows given up for a new peer (their floor was empty).
    pub evicted: u32,
}

/// Diagnostics of a [`Sealer`]. Every counter saturates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SealCounters {
    /// Frames sealed (notices included).
    pub sealed: u32,
    /// `seal` calls refused with [`SealError::NeedPersist`].
    pub need_persist: u32,
    /// `handle_persisted` tokens that were not the latest record's.
    pub stale_persist_tokens: u32,
    /// Sessions rotated ([`Sealer::rotate`]) since boot.
    pub rotations: u32,
}

// ----- sealer -----

/// The sending half: seals plaintext frames under per-sender counters that
/// never repeat while flash moves forward, and under a per-boot salt so that
/// they do not repeat when it does not (see the module documentation).
///
/// * **Getters:** [`is_ready`](Self::is_ready), [`epoch`](Self::epoch),
///   [`salt`](Self::salt), [`session`](Self::session),
///   [`available`](Self::available), [`record`](Self::record), [`counters`](Self::counters).
/// * **Input:** [`handle_persisted`](Self::handle_persisted).
/// * **Commands:** [`seal`](Self::seal), [`seal_notice`](Self::seal_notice),
///   [`rotate`](Self::rotate).
/// * **Output:** [`poll_persist`](Self::poll_persist).
#[derive(Clone)]
pub struct Sealer {
    swarm: u16,
    me: RobotId,
    cipher: ChaCha20Poly1305,
    /// The boot's randomness, from which every salt of the boot is drawn.
    entropy: u64,
    /// Salts drawn since boot (the index of the current one, [`salt_of`]).
    rotation: u32,
    /// This boot's current salt: in every nonce, and what frames for this
    /// robot are bound to. Never [`NO_SALT`].
    salt: u32,
    /// The next counter to use.
    next: u32,
    /// Counters below this are covered by a durable reservation.
    durable: u32,
    /// The reservation last asked for (`>= durable`).
    wanted: u32,
    /// Bumped on every change of `wanted`.
    version: u32,
    /// Latest version handed out by `poll_persist`.
    handed_out: u32,
    counters: SealCounters,
}

impl Sealer {
    /// Boots from the durable `record` ([`SealerRecord::FRESH`] the first
    /// time) and `entropy`, fresh randomness of this boot (the MCU's RNG;
    /// never a value stored in flash, which may be old). Every counter below
    /// `record.reserved` may have been used before the reboot, so the boot
    /// starts the first whole epoch at or above it, and none is usable until
    /// that epoch is durable: the first `poll_persist` hands it out at once.
    pub fn new(swarm: u16, me: RobotId, key: &[u8; 32], record: SealerRecord, entropy: u64) -> Self {
        let mut s = Sealer {
            swarm,
            me,
            cipher: ChaCha20Poly1305::new(&Key::from(*key)),
            entropy,
            rotation: 0,
            salt: NO_SALT,
            next: 0,
            durable: 0,
            wanted: 0,
            version: 1,
            handed_out: 0,
            counters: SealCounters::default(),
        };
        s.restart(record, entropy);
        s
    }

    /// Boots again from `record` and this boot's `entropy`, as
    /// [`new`](Self::new) would, keeping the key: for a robot that reboots
    /// in place rather than being built anew.
    pub fn restart(&mut self, record: SealerRecord, entropy: u64) {
        let start = align_up(record.reserved);
        self.entropy = entropy;
        self.rotation = 0;
        self.salt = salt_of(entropy, 0);
        self.skip_no_salt();
        self.next = start;
        self.durable = start;
        self.wanted = start.saturating_add(EPOCH_LEN);
        self.version = 1;
        self.handed_out = 0;
        self.counters = SealCounters::default();
    }

    /// Starts a new session of this boot: the next salt ([`salt_of`]), so
    /// that no frame sealed for this robot so far verifies any more
    /// ([`OpenError::Rewound`] says when). Counters go on: the nonces of the
    /// boot stay distinct whatever the salt.
    pub fn rotate(&mut self) {
        self.rotation = self.rotation.wrapping_add(1);
        self.salt = salt_of(self.entropy, self.rotation);
        self.skip_no_salt();
        bump(&mut self.counters.rotations);
    }

    fn skip_no_salt(&mut self) {
        // salt_of is a bijection: at most one rotation of the boot gives NO_SALT.
        if self.salt == NO_SALT {
            self.rotation = self.rotation.wrapping_add(1);
            self.salt = salt_of(self.entropy, self.rotation);
        }
    }

    /// A counter is durable: [`seal`](Self::seal) will succeed (buffers permitting).
    pub fn is_ready(&self) -> bool {
        self.next < self.durable
    }

    /// This robot's epoch (that of its next counter), once it is durable.
    pub fn epoch(&self) -> Option<u16> {
        self.is_ready().then_some(epoch_of(self.next))
    }

    /// This robot's current salt (never [`NO_SALT`]).
    pub fn salt(&self) -> u32 {
        self.salt
    }

    /// The salt its [`Opener`] must authenticate frames with, once the
    /// sealer can answer ([`is_ready`](Self::is_ready)).
    pub fn session(&self) -> Option<u32> {
        self.is_ready().then_some(self.salt)
    }

    /// How many frames can be sealed before the next write must be durable.
    pub fn available(&self) -> u32 {
        self.durable.saturating_sub(self.next)
    }

    /// The latest record: durable, or about to be handed out.
    pub fn record(&self) -> SealerRecord {
        SealerRecord { reserved: self.wanted }
    }

    /// Diagnostics.
    pub fn counters(&self) -> &SealCounters {
        &self.counters
    }

    /// The host reports that the record handed out with `token` is durable.
    /// An older token is counted and ignored.
    pub fn handle_persisted(&mut self, token: u32) {
        if token == self.version && token == self.handed_out {
            self.durable = self.wanted;
        } else {
            bump(&mut self.counters.stale_persist_tokens);
        }
    }

    /// Seals `plaintext` (a [`wire`] frame) for `to`, whose salt is
    /// `to_salt` as far as this robot knows ([`Opener::peer_salt`]), into
    /// `out` (use a `[u8; MAX_SEALED]`); returns the frame's length. Uses
    /// one counter, only on success.
    // One copy of the cipher in the image, not one per caller.
    #[inline(never)]
    pub fn seal(&mut self, to: RobotId, to_salt: u32, plaintext: &[u8], out: &mut [u8]) -> Result<usize, SealError> {
        if plaintext.len() > MAX_PLAINTEXT {
            return Err(SealError::TooLong);
        }
        let len = OVERHEAD + plaintext.len();
        let frame = out.get_mut(..len).ok_or(SealError::BufferTooSmall)?;
        let counter = self.take_counter()?;
        let header = Header {
            version: AUTH_VERSION,
            swarm: self.swarm,
            from: self.me,
            to,
            counter,
        }
        .to_bytes();
        let (head, rest) = frame.split_at_mut(HEADER_LEN);
        head.copy_from_slice(&header);
        let (body, tag_slot) = rest.split_at_mut(plaintext.len());
        body.copy_from_slice(plaintext);
        let ad = associated(&header, to_salt);
        let tag = self
            .cipher
            .encrypt_in_place_detached(&nonce(self.swarm, self.me, counter, self.salt), &ad, body)
            .map_err(|_| SealError::TooLong)?;
        tag_slot.copy_from_slice(tag.as_slice());
        self.spend(counter);
        Ok(len)
    }

    /// Seals a notice for `to` into `out` (at least [`NOTICE_LEN`] bytes):
    /// this robot's salt, and `to_salt`, `to`'s salt as far as this robot
    /// knows. Returns [`NOTICE_LEN`]. Uses one counter, only on success.
    #[inline(never)]
    pub fn seal_notice(&mut self, to: RobotId, to_salt: u32, out: &mut [u8]) -> Result<usize, SealError> {
        let frame = out.get_mut(..NOTICE_LEN).ok_or(SealError::BufferTooSmall)?;
        let counter = self.take_counter()?;
        let header = Header {
            version: NOTICE_VERSION,
            swarm: self.swarm,
            from: self.me,
            to,
            counter,
        }
        .to_bytes();
        let (clear, tag_slot) = frame.split_at_mut(HEADER_LEN + NOTICE_BODY_LEN);
        let (head, salts) = clear.split_at_mut(HEADER_LEN);
        head.copy_from_slice(&header);
        let (mine, theirs) = salts.split_at_mut(4);
        mine.copy_from_slice(&self.salt.to_le_bytes());
        theirs.copy_from_slice(&to_salt.to_le_bytes());
        let tag = self
            .cipher
            .encrypt_in_place_detached(&nonce(self.swarm, self.me, counter, self.salt), clear, &mut [])
            .map_err(|_| SealError::TooLong)?;
        tag_slot.copy_from_slice(tag.as_slice());
        self.spend(counter);
        Ok(NOTICE_LEN)
    }

    /// Seals a beacon for every robot in range ([`RobotId::BROADCAST`]) into
    /// `out` (at least [`BEACON_LEN`] bytes): this robot's salt and `body`
    /// in clear, authenticated. Returns [`BEACON_LEN`]. Uses one counter,
    /// only on success, so its nonce is as unique as a data frame's.
    #[inline(never)]
    pub fn seal_beacon(&mut self, body: &[u8; BEACON_BODY_LEN], out: &mut [u8]) -> Result<usize, SealError> {
        let frame = out.get_mut(..BEACON_LEN).ok_or(SealError::BufferTooSmall)?;
        let counter = self.take_counter()?;
        let header = Header {
            version: BEACON_VERSION,
            swarm: self.swarm,
            from: self.me,
            to: RobotId::BROADCAST,
            counter,
        }
        .to_bytes();
        let (clear, tag_slot) = frame.split_at_mut(BEACON_LEN - TAG_LEN);
        let (head, rest) = clear.split_at_mut(HEADER_LEN);
        head.copy_from_slice(&header);
        let (salt, payload) = rest.split_at_mut(4);
        salt.copy_from_slice(&self.salt.to_le_bytes());
        payload.copy_from_slice(body);
        let tag = self
            .cipher
            .encrypt_in_place_detached(&nonce(self.swarm, self.me, counter, self.salt), clear, &mut [])
            .map_err(|_| SealError::TooLong)?;
        tag_slot.copy_from_slice(tag.as_slice());
        self.spend(counter);
        Ok(BEACON_LEN)
    }

    /// The counter to seal with, if one is durable; asks for more otherwise.
    fn take_counter(&mut self) -> Result<u32, SealError> {
        if epoch_of(self.next) == NOTICE_EPOCH {
            // The last epoch is never used.
            return Err(SealError::Exhausted);
        }
        if !self.is_ready() {
            if self.durable == u32::MAX {
                return Err(SealError::Exhausted);
            }
            bump(&mut self.counters.need_persist);
            self.reserve_more();
            return Err(SealError::NeedPersist);
        }
        Ok(self.next)
    }

    /// `counter` sealed a frame: it is spent only now that the frame exists.
    fn spend(&mut self, counter: u32) {
        self.next = counter.saturating_add(1);
        bump(&mut self.counters.sealed);
        if self.available() < EPOCH_LEN / 2 {
            // Lazily ahead: the next epoch is durable before this one ends.
            self.reserve_more();
        }
    }

    /// Checks the invariants every reachable state obeys (see
    /// [`InvariantError`]): for tests, simulators and fuzzers to call after
    /// every step. Returns the first broken one; never panics.
    pub fn check_invariants(&self) -> Result<(), InvariantError> {
        // The salt is the boot's current one, and never the one no robot has.
        if self.salt == NO_SALT || self.salt != salt_of(self.entropy, self.rotation) {
            return Err(InvariantError::SealerSalt);
        }
        // Only counters of a durable reservation are used, and the host is
        // asked for at most what it was asked for.
        if self.next > self.durable || self.durable > self.wanted {
            return Err(InvariantError::SealerOrder);
        }
        // One epoch ahead at a time (`reserve_more`).
        if self.wanted != self.durable && self.wanted != self.durable.saturating_add(EPOCH_LEN) {
            return Err(InvariantError::SealerReservation);
        }
        // Whole epochs only, so an epoch names one boot's counters (`wanted`
        // then is one too, by the rule above).
        if !is_epoch_boundary(self.durable) {
            return Err(InvariantError::SealerAlignment);
        }
        // The next epoch is asked for only once fewer than half an epoch is
        // left (the first boot holds one whole epoch), so a reboot abandons
        // less than an epoch and a half.
        if self.durable.saturating_sub(self.next) >= EPOCH_LEN + EPOCH_LEN / 2 {
            return Err(InvariantError::SealerSurplus);
        }
        // A new record is asked for only once the last one is durable.
        if self.version.wrapping_sub(self.handed_out) > 1 {
            return Err(InvariantError::SealerPersistOrder);
        }
        Ok(())
    }

    /// The reservation to persist, if it changed since the last call, with
    /// the token for [`handle_persisted`](Self::handle_persisted).
    pub fn poll_persist(&mut self) -> Option<(u32, SealerRecord)> {
        if self.handed_out == self.version {
            return None;
        }
        self.handed_out = self.version;
        Some((self.version, self.record()))
    }

    fn reserve_more(&mut self) {
        // One epoch beyond what is durable; asked once until it is.
        if self.wanted == self.durable {
            self.wanted = self.durable.saturating_add(EPOCH_LEN);
            self.version = self.version.wrapping_add(1);
        }
    }
}

/// The first counter of an epoch, or `u32::MAX`, where reservations saturate.
fn is_epoch_boundary(counter: u32) -> bool {
    counter.is_multiple_of(EPOCH_LEN) || counter == u32::MAX
}

/// The first counter of the first epoch at or above `counter`.
fn align_up(counter: u32) -> u32 {
    let mask = EPOCH_LEN - 1;
    if counter & mask == 0 {
        counter
    } else {
        (counter | mask).saturating_add(1)
    }
}

impl fmt::Debug for Sealer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // The key is never printed.
        f.debug_struct("Sealer")
            .field("swarm", &self.swarm)
            .field("me", &self.me)
            .field("next", &self.next)
            .field("durable", &self.durable)
            .field("wanted", &self.wanted)
            .field("version", &self.version)
            .field("handed_out", &self.handed_out)
            .field("salt", &self.salt)
            .field("rotation", &self.rotation)
            .field("counters", &self.counters)
            .finish()
    }
}

// ----- opener -----

/// One peer's acceptance state, in RAM only.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Window {
    /// The lowest counter still acceptable: one above the highest accepted.
    floor: u32,
    /// The peer's salt as last learned from its notices ([`NO_SALT`] until
    /// then): its data frames verify under it, and ours for it are bound to it.
    peer_salt: u32,
    /// The peer's salt that the last accepted frame verified under
    /// ([`NO_SALT`] while `floor` is 0): a frame below the floor under
    /// another salt is [`OpenError::Rewound`], not a replay.
    floor_salt: u32,
    /// When the last notice to this peer was handed out, ms, wrapping.
    notice_at_ms: u32,
    /// The opener's use clock when this window was last admitted or moved:
    /// the least recently used empty window is the one given up.
    used: u32,
    /// The peer may not know our salt: a notice is due.
    notice_due: bool,
    /// A notice was ever handed out for this peer.
    noticed: bool,
}

impl Window {
    fn empty() -> Window {
        Window {
            floor: 0,
            peer_salt: NO_SALT,
            floor_salt: NO_SALT,
            notice_at_ms: 0,
            used: 0,
            notice_due: false,
            noticed: false,
        }
    }
}

/// The receiving half: accepts only authentic frames of this swarm, for this
/// robot's current salt, from a known member, each once and in its sender's
/// order, and learns its peers' salts from their notices (see the module
/// documentation). It holds a window for at most `PEERS` peers at a time,
/// however large the roster (see "A bounded table of peers").
///
/// * **Getters:** [`floor`](Self::floor), [`peer_salt`](Self::peer_salt), [`counters`](Self::counters).
/// * **Inputs:** [`open`](Self::open), [`rotated`](Self::rotated).
/// * **Output:** [`take_notice`](Self::take_notice).
#[derive(Clone)]
pub struct Opener<const PEERS: usize> {
    swarm: u16,
    me: RobotId,
    cipher: ChaCha20Poly1305,
    /// The peers that hold a window, sorted, at most once each, never `me`:
    /// `windows[i]` is `ids[i]`'s. Apart from the windows, so that the
    /// binary search every received frame makes reads 2 bytes a step, not a
    /// 24-byte window (512 B for 256 peers, not 6 KiB).
    ids: heapless::Vec<RobotId, PEERS>,
    windows: heapless::Vec<Window, PEERS>,
    /// `salted[i]`: `windows[i]` holds its peer's salt (`peer_salt` is not
    /// [`NO_SALT`]). What [`Self::peek_beacon`] asks of most beacons a robot
    /// of a dense swarm hears, kept apart so that the answer is in 1 byte of
    /// 256, not in a 24-byte window of 6 KiB: on a host running thousands
    /// of robots these 256 bytes each stay in its cache, the windows do not.
    salted: heapless::Vec<bool, PEERS>,
    /// Members are the ids below this, but `me`.
    roster: u16,
    /// Ticks once per admission or accepted frame (wrapping): the windows' `used`.
    clock: u32,
    /// False only when no window has a notice due, so that `take_notice`,
    /// called before every transmit, need not scan the table.
    maybe_due: bool,
    counters: AuthCounters,
    /// Names this opener's key and swarm in a [`BeaconVerdict`] ([`key_id`]),
    /// once one is asked for: a robot that is never handed a verdict (on
    /// its own radio, every robot) never works it out.
    key_id: Option<[u8; TAG_LEN]>,
}

/// Whether a beacon's tag verifies, found once for every opener that holds
/// the same key and swarm. A beacon is bound to no receiver: its tag's truth
/// depends on the key, the swarm, the sender and its bytes alone, so the
/// hundreds of robots that hear one broadcast would each find the same
/// answer. A host that hands one frame to many openers (a simulator) judges
/// it once ([`Opener::judge_beacon`]) and passes the verdict to each
/// ([`Opener::open_beacon_judged`]). An opener heeds a verdict only for the
/// very bytes, sender, key and swarm it was found for, and checks the tag
/// itself otherwise, so a verdict can at most save the work, never change
/// what is accepted.
#[derive(Clone, Copy, Debug)]
pub struct BeaconVerdict<'f> {
    frame: &'f [u8],
    from: RobotId,
    key_id: [u8; TAG_LEN],
    authentic: bool,
}

impl BeaconVerdict<'_> {
    /// Whether the tag verified.
    pub fn authentic(&self) -> bool {
        self.authentic
    }

    /// Whether this verdict was found for `frame` from `from` under the key
    /// and swarm `key_id` names.
    fn applies(&self, from: RobotId, frame: &[u8], key_id: &[u8; TAG_LEN]) -> bool {
        self.from == from && self.key_id == *key_id && self.frame == frame
    }
}

/// A name for `cipher`'s key and `swarm`: the tag of an empty frame under a
/// nonce no sealer uses (no member is [`RobotId::BROADCAST`], and no salt is
/// [`NO_SALT`]), so it tells nothing of any real frame's keystream.
fn key_id(cipher: &ChaCha20Poly1305, swarm: u16) -> [u8; TAG_LEN] {
    cipher
        .encrypt_in_place_detached(&nonce(swarm, RobotId::BROADCAST, 0, NO_SALT), &[], &mut [])
        .map(Into::into)
        .unwrap_or([0; TAG_LEN])
}

impl<const PEERS: usize> Opener<PEERS> {
    /// An opener for robot `me` of a swarm whose members are the ids below
    /// `roster` (from configuration; [`RobotId::BROADCAST`] never is one).
    /// It starts with no window after every boot: the receiver's new salt,
    /// not a stored floor, keeps old frames out.
    pub fn new(swarm: u16, me: RobotId, key: &[u8; 32], roster: u16) -> Self {
        Opener {
            swarm,
            me,
            key_id: None,
            cipher: ChaCha20Poly1305::new(&Key::from(*key)),
            ids: heapless::Vec::new(),
            windows: heapless::Vec::new(),
            salted: heapless::Vec::new(),
            roster,
            clock: 0,
            maybe_due: false,
            counters: AuthCounters::default(),
        }
    }

    /// Forgets every window, as a reboot does (the roster stays): for a
    /// robot that reboots in place rather than being built anew.
    pub fn reset(&mut self) {
        self.ids.clear();
        self.windows.clear();
        self.salted.clear();
        self.clock = 0;
        self.maybe_due = false;
        self.counters = AuthCounters::default();
    }

    /// The peers that hold a window now (ascending ids): diagnostics.
    pub fn peers(&self) -> impl Iterator<Item = RobotId> + '_ {
        self.ids.iter().copied()
    }

    /// Where `peer`'s window is (`Ok`), or would go (`Err`).
    fn find(&self, peer: RobotId) -> Result<usize, usize> {
        self.ids.binary_search(&peer)
    }

    /// Where the memory lies that every received frame reads first, as
    /// (address, bytes): the peer table searched for its sender, the salt
    /// flags a beacon reads, and the small fields beside them. Nothing is
    /// read through the addresses here. A host that hands frames to
    /// thousands of openers in turn, more than its caches hold, can fetch
    /// the next one's ahead of its turn (`firmware::agent::Robot::frame_working_set`).
    pub fn lookup_tables(&self) -> [(*const u8, usize); 3] {
        [region(&self.ids), region(&self.salted), region(&self.roster)]
    }

    /// The index of `from`'s window; a member without one is given one.
    /// A free slot is taken first, else (unless `free_only`) the least
    /// recently used window whose floor is empty: forgetting it forgets no
    /// accepted frame, only a learned salt (one more round of notices). A
    /// window with a floor is given up only through a rotation
    /// ([`OpenError::TableFull`]).
    fn admit(&mut self, from: RobotId, free_only: bool) -> Result<usize, OpenError> {
        if from.0 >= self.roster || from == self.me {
            return Err(OpenError::UnknownSender);
        }
        self.clock = self.clock.wrapping_add(1);
        let mut at = match self.find(from) {
            Ok(i) => return Ok(i),
            Err(at) => at,
        };
        if self.windows.is_full() {
            if free_only {
                return Err(OpenError::TableFull);
            }
            #[cfg(not(feature = "mutant-evict-floor"))]
            let victim = self
                .windows
                .iter()
                .enumerate()
                .filter(|(_, w)| w.floor == 0)
                .min_by_key(|(_, w)| w.used)
                .map(|(i, _)| i)
                .ok_or(OpenError::TableFull)?;
            // Mutant for the model checker (tests/link_model.rs), never on by
            // default: the least recently used window is given up even when
            // it holds a floor, and TableFull is never returned, so the
            // peer's next replay finds no floor.
            #[cfg(feature = "mutant-evict-floor")]
            let victim = self
                .windows
                .iter()
                .enumerate()
                .min_by_key(|(_, w)| w.used)
                .map(|(i, _)| i)
                .ok_or(OpenError::TableFull)?;
            self.ids.remove(victim);
            self.windows.remove(victim);
            self.salted.remove(victim);
            bump(&mut self.counters.evicted);
            if victim < at {
                at -= 1;
            }
        }
        let mut w = Window::empty();
        w.used = self.clock;
        // All have room or none: they are only ever changed together.
        self.windows.insert(at, w).map_err(|_| OpenError::TableFull)?;
        if self.ids.insert(at, from).is_err() {
            self.windows.remove(at);
            return Err(OpenError::TableFull);
        }
        if self.salted.insert(at, false).is_err() {
            self.windows.remove(at);
            self.ids.remove(at);
            return Err(OpenError::TableFull);
        }
        Ok(at)
    }

    /// Window `index` holds `salt` as its peer's: `peer_salt` and `salted`
    /// are only ever set together.
    fn learn_salt(&mut self, index: usize, salt: u32) {
        if let (Some(w), Some(known)) = (self.windows.get_mut(index), self.salted.get_mut(index)) {
            w.peer_salt = salt;
            *known = salt != NO_SALT;
        }
    }

    /// Marks window `index` as just used.
    fn touch(&mut self, index: usize) {
        if let Some(w) = self.windows.get_mut(index) {
            w.used = self.clock;
        }
    }

    /// The sealer rotated to a new salt ([`Sealer::rotate`]): no frame sealed
    /// for the old one verifies any more, so every floor starts again. The
    /// peers' salts stay known; each peer learns ours from a notice when its
    /// next frame, bound to the old salt, is refused.
    pub fn rotated(&mut self) {
        for w in self.windows.iter_mut() {
            w.floor = 0;
            w.floor_salt = NO_SALT;
        }
    }

    /// Checks the invariants every reachable state obeys (see
    /// [`InvariantError`]): for tests, simulators and fuzzers to call after
    /// every step. Returns the first broken one; never panics.
    pub fn check_invariants(&self) -> Result<(), InvariantError> {
        if self.ids.len() != self.windows.len() {
            return Err(InvariantError::DuplicateWindow);
        }
        // The flags the beacon peek reads say what the windows hold.
        if self.salted.len() != self.windows.len()
            || self
                .salted
                .iter()
                .zip(&self.windows)
                .any(|(&known, w)| known != (w.peer_salt != NO_SALT))
        {
            return Err(InvariantError::SaltFlag);
        }
        for (i, (id, w)) in self.ids.iter().zip(&self.windows).enumerate() {
            // A floor is set by an accepted frame, which verified under a
            // learned salt; `rotated` clears both.
            if (w.floor == 0) != (w.floor_salt == NO_SALT) {
                return Err(InvariantError::WindowSalt);
            }
            // A notice due that `take_notice` would skip is never sent.
            if (!w.noticed && w.notice_at_ms != 0) || (w.notice_due && !self.maybe_due) {
                return Err(InvariantError::NoticeClock);
            }
            // Sorted by id (the lookup is a binary search), so no peer has two;
            // this robot's frames are never accepted; only members have one.
            let next = self.ids.get(i.saturating_add(1));
            if *id == self.me || id.0 >= self.roster || next.is_some_and(|o| o <= id) {
                return Err(InvariantError::DuplicateWindow);
            }
        }
        Ok(())
    }

    /// The lowest counter of `peer` that may still be accepted; `None` for an unknown peer.
    pub fn floor(&self, peer: RobotId) -> Option<u32> {
        self.window(peer).map(|w| w.floor)
    }

    /// `peer`'s salt as far as this robot knows ([`NO_SALT`] until it hears
    /// a notice from it): what to seal frames for `peer` with.
    pub fn peer_salt(&self, peer: RobotId) -> u32 {
        self.window(peer).map_or(NO_SALT, |w| w.peer_salt)
    }

    /// Diagnostics.
    pub fn counters(&self) -> &AuthCounters {
        &self.counters
    }

    fn window(&self, peer: RobotId) -> Option<&Window> {
        let i = self.find(peer).ok()?;
        self.windows.get(i)
    }

    /// A peer that should be sent a notice now ([`Sealer::seal_notice`], so
    /// it learns this robot's salt): one whose data frame was refused as
    /// [`OpenError::BadTag`], or whose notice showed it does not know our
    /// salt, and that got no notice in the last [`NOTICE_INTERVAL`].
    /// Bounded, so forged frames cannot make this robot flood the radio.
    pub fn take_notice(&mut self, now: Instant) -> Option<RobotId> {
        if !self.maybe_due {
            return None;
        }
        let now_ms = (now.as_micros() / 1000) as u32;
        let interval_ms = (NOTICE_INTERVAL.as_micros() / 1000) as u32;
        let found = self
            .ids
            .iter()
            .zip(self.windows.iter_mut())
            .find(|(_, w)| w.notice_due && (!w.noticed || now_ms.wrapping_sub(w.notice_at_ms) >= interval_ms));
        let Some((&id, w)) = found else {
            self.maybe_due = self.windows.iter().any(|w| w.notice_due);
            return None;
        };
        w.notice_due = false;
        w.noticed = true;
        w.notice_at_ms = now_ms;
        bump(&mut self.counters.notices_sent);
        Some(id)
    }

    /// Checks and decrypts one received frame; `from` is the link-layer
    /// sender, `my_salt` this robot's session ([`Sealer::session`]).
    /// Returns the plaintext, written into `out`: a wire frame for
    /// `Swap::handle`, or empty for a notice. Checks run cheapest first, and
    /// the window moves only after the tag verified; any rejection changes
    /// nothing but its counter (and, for `BadTag`, a notice due).
    pub fn open<'a>(
        &mut self,
        from: RobotId,
        frame: &[u8],
        my_salt: Option<u32>,
        out: &'a mut [u8],
    ) -> Result<&'a [u8], OpenError> {
        let result = if frame.first() == Some(&NOTICE_VERSION) {
            self.check_notice(from, frame, my_salt)
        } else {
            self.check(from, frame, my_salt, out)
        };
        let counter = match &result {
            Ok(_) => &mut self.counters.accepted,
            Err(e) => match e {
                OpenError::Malformed => &mut self.counters.malformed,
                OpenError::WrongSwarm => &mut self.counters.wrong_swarm,
                OpenError::NotForMe => &mut self.counters.not_for_me,
                OpenError::SenderMismatch => &mut self.counters.sender_mismatch,
                OpenError::UnknownSender => &mut self.counters.unknown_sender,
                OpenError::NotReady => &mut self.counters.not_ready,
                OpenError::BadTag => &mut self.counters.bad_tag,
                OpenError::Replayed => &mut self.counters.replayed,
                OpenError::BufferTooSmall => &mut self.counters.buffer_too_small,
                OpenError::Rewound => &mut self.counters.rewound,
                OpenError::TableFull => &mut self.counters.table_full,
            },
        };
        bump(counter);
        let len = result?;
        out.get(..len).ok_or(OpenError::BufferTooSmall)
    }

    /// Checks one received beacon ([`is_beacon`]) from link-layer sender
    /// `from` and returns its body. A beacon is authentic (only a member can
    /// seal one) but not bound to its receivers and kept in no replay window:
    /// a replayed one only repeats what its sender once said, which the
    /// agent uses to rank partners and never to decide (the decision
    /// evaluates σ afresh, Section 9), so the worst it does is one exchange
    /// proposed for no gain. It teaches the sender's salt to a receiver that
    /// has none for it yet, which saves the first round of notices; a salt
    /// already learned is left to notices, so a replayed old beacon cannot
    /// unsettle a working link.
    pub fn open_beacon(&mut self, from: RobotId, frame: &[u8]) -> Result<[u8; BEACON_BODY_LEN], OpenError> {
        self.open_beacon_judged(from, frame, None)
    }

    /// [`Self::open_beacon`], taking the tag's verdict from `verdict` if it
    /// was found for this very frame, sender, key and swarm, and checking
    /// the tag itself otherwise. It leaves the opener, and answers, as
    /// `open_beacon` would.
    pub fn open_beacon_judged(
        &mut self,
        from: RobotId,
        frame: &[u8],
        verdict: Option<&BeaconVerdict<'_>>,
    ) -> Result<[u8; BEACON_BODY_LEN], OpenError> {
        let result = self.check_beacon(from, frame, verdict);
        let counter = match &result {
            Ok(_) => &mut self.counters.accepted,
            Err(OpenError::WrongSwarm) => &mut self.counters.wrong_swarm,
            Err(OpenError::NotForMe) => &mut self.counters.not_for_me,
            Err(OpenError::SenderMismatch) => &mut self.counters.sender_mismatch,
            Err(OpenError::UnknownSender) => &mut self.counters.unknown_sender,
            Err(OpenError::BadTag) => &mut self.counters.bad_tag,
            Err(_) => &mut self.counters.malformed,
        };
        bump(counter);
        result
    }

    /// The body of `frame`, **unverified**, if it is a well-formed beacon
    /// from `from` whose opening would change nothing here but a counter:
    /// this opener already holds a salt for `from`, or holds no window for
    /// it and has none free ([`Self::open_beacon`] takes only a free window
    /// and keeps the first salt it learns). `None`: only opening tells.
    ///
    /// Nothing in the body is authentic. A caller may use it only to find
    /// that the beacon would change nothing of its own either, and then drop
    /// it unopened (`firmware::agent`, "Beacons that change nothing"); a
    /// forged beacon can then at most be dropped, never heeded.
    pub fn peek_beacon(&self, from: RobotId, frame: &[u8]) -> Option<[u8; BEACON_BODY_LEN]> {
        if frame.len() != BEACON_LEN {
            return None;
        }
        self.addressed(from, frame, BEACON_VERSION).ok()?;
        let body: [u8; BEACON_BODY_LEN] = frame.get(HEADER_LEN + 4..BEACON_LEN - TAG_LEN)?.try_into().ok()?;
        let settled = match self.find(from) {
            Ok(i) => self.salted.get(i).copied().unwrap_or(false),
            Err(_) => self.windows.is_full(),
        };
        settled.then_some(body)
    }

    /// Verifies the tag of a frame sent in clear (a notice or a beacon):
    /// `clear` is everything before the tag, all of it associated data.
    fn verify_clear(
        &self,
        from: RobotId,
        counter: u32,
        sender_salt: u32,
        clear: &[u8],
        tag_bytes: &[u8],
    ) -> Result<(), OpenError> {
        let tag_array: [u8; TAG_LEN] = tag_bytes.try_into().map_err(|_| OpenError::Malformed)?;
        self.cipher
            .decrypt_in_place_detached(
                &nonce(self.swarm, from, counter, sender_salt),
                clear,
                &mut [],
                &Tag::from(tag_array),
            )
            .map_err(|_| OpenError::BadTag)
    }

    /// [`key_id`] of this opener's key and swarm, worked out once.
    fn key_id(&mut self) -> &[u8; TAG_LEN] {
        self.key_id.get_or_insert_with(|| key_id(&self.cipher, self.swarm))
    }

    /// The tag's verdict on `frame`, a beacon from `from`, for every opener
    /// that holds this one's key and swarm ([`BeaconVerdict`]). It checks
    /// the tag only, not who the frame is for or whether `from` is a member
    /// (each opener checks those itself). `None` if `frame` is no well-formed
    /// beacon, which each opener finds without any cryptography.
    pub fn judge_beacon<'f>(&self, from: RobotId, frame: &'f [u8]) -> Option<BeaconVerdict<'f>> {
        let header = frame
            .get(..HEADER_LEN)
            .and_then(Header::parse)
            .filter(|h| h.version == BEACON_VERSION)?;
        let (sender_salt, clear, tag_bytes, _) = split_beacon(frame).ok()?;
        Some(BeaconVerdict {
            frame,
            from,
            // A judge that took a verdict itself has worked its key's name out once.
            key_id: self.key_id.unwrap_or_else(|| key_id(&self.cipher, self.swarm)),
            authentic: self
                .verify_clear(from, header.counter, sender_salt, clear, tag_bytes)
                .is_ok(),
        })
    }

    #[inline(never)]
    fn check_beacon(
        &mut self,
        from: RobotId,
        frame: &[u8],
        verdict: Option<&BeaconVerdict<'_>>,
    ) -> Result<[u8; BEACON_BODY_LEN], OpenError> {
        if frame.len() != BEACON_LEN {
            return Err(OpenError::Malformed);
        }
        let header = self.addressed(from, frame, BEACON_VERSION)?;
        let (sender_salt, clear, tag_bytes, body) = split_beacon(frame)?;
        let heeded = verdict.filter(|v| v.applies(from, frame, self.key_id()));
        match heeded {
            Some(v) if v.authentic => {}
            Some(_) => return Err(OpenError::BadTag),
            None => self.verify_clear(from, header.counter, sender_salt, clear, tag_bytes)?,
        }
        // A beacon takes only a free window: every robot in range beacons,
        // and it must not push out a peer this robot is talking to.
        match self.admit(from, true) {
            Ok(index) => {
                if self.salted.get(index) == Some(&false) {
                    self.learn_salt(index, sender_salt);
                }
            }
            Err(OpenError::TableFull) => {}
            Err(e) => return Err(e),
        }
        Ok(body)
    }

    /// The header checks every frame passes, and membership; returns the header.
    fn addressed(&self, from: RobotId, frame: &[u8], version: u8) -> Result<Header, OpenError> {
        let header_bytes = frame.get(..HEADER_LEN).ok_or(OpenError::Malformed)?;
        let header = Header::parse(header_bytes).ok_or(OpenError::Malformed)?;
        if header.version != version {
            return Err(OpenError::Malformed);
        }
        if header.swarm != self.swarm {
            return Err(OpenError::WrongSwarm);
        }
        // Only a beacon may be for everyone.
        if header.to != self.me && !(version == BEACON_VERSION && header.to == RobotId::BROADCAST) {
            return Err(OpenError::NotForMe);
        }
        if header.from != from || from == self.me {
            return Err(OpenError::SenderMismatch);
        }
        if from.0 >= self.roster {
            return Err(OpenError::UnknownSender);
        }
        Ok(header)
    }

    // One copy of the cipher in the image, not one per caller.
    #[inline(never)]
    fn check(&mut self, from: RobotId, frame: &[u8], my_salt: Option<u32>, out: &mut [u8]) -> Result<usize, OpenError> {
        if frame.len() < OVERHEAD || frame.len() > MAX_SEALED {
            return Err(OpenError::Malformed);
        }
        let header = self.addressed(from, frame, AUTH_VERSION)?;
        let my_salt = my_salt.ok_or(OpenError::NotReady)?;
        // Before the tag: the peer's salt, and the notice a refusal owes,
        // are kept in the window. Only an empty window can be pushed out.
        let index = self.admit(from, false)?;
        let window = self.windows.get_mut(index).ok_or(OpenError::UnknownSender)?;
        let peer_salt = window.peer_salt;
        let verified = decrypt(
            &self.cipher,
            self.swarm,
            from,
            header.counter,
            peer_salt,
            frame,
            my_salt,
            out,
        );
        let body_len = match verified {
            Ok(len) => len,
            Err(OpenError::BadTag) => {
                // Perhaps sealed for a salt of ours the sender still believes
                // in, or under a salt of its own we have not learned.
                window.notice_due = true;
                self.maybe_due = true;
                return Err(OpenError::BadTag);
            }
            Err(e) => return Err(e),
        };
        if header.counter < window.floor {
            if let Some(plain) = out.get_mut(..body_len) {
                plain.fill(0);
            }
            // Under the salt the floor was set with, counters only rise: this
            // is a replay. Under another, the sender went back in time.
            return Err(if window.floor_salt == peer_salt {
                OpenError::Replayed
            } else {
                OpenError::Rewound
            });
        }
        // Accepted: never again, nor anything sent before it.
        window.floor = header.counter.saturating_add(1);
        window.floor_salt = peer_salt;
        window.notice_due = false;
        self.touch(index);
        Ok(body_len)
    }

    #[inline(never)]
    fn check_notice(&mut self, from: RobotId, frame: &[u8], my_salt: Option<u32>) -> Result<usize, OpenError> {
        if frame.len() != NOTICE_LEN {
            return Err(OpenError::Malformed);
        }
        let header = self.addressed(from, frame, NOTICE_VERSION)?;
        let (clear, tag_bytes) = frame
            .split_at_checked(HEADER_LEN + NOTICE_BODY_LEN)
            .ok_or(OpenError::Malformed)?;
        let [s0, s1, s2, s3, b0, b1, b2, b3]: [u8; NOTICE_BODY_LEN] = clear
            .get(HEADER_LEN..)
            .and_then(|b| b.try_into().ok())
            .ok_or(OpenError::Malformed)?;
        let sender_salt = u32::from_le_bytes([s0, s1, s2, s3]);
        let believed = u32::from_le_bytes([b0, b1, b2, b3]);
        // No notice in answer to a forged one.
        self.verify_clear(from, header.counter, sender_salt, clear, tag_bytes)?;
        let index = self.admit(from, false)?;
        self.touch(index);
        // Always learn: a stale salt (a replayed notice) costs one failed
        // frame and one more round of notices, never an acceptance.
        self.learn_salt(index, sender_salt);
        let window = self.windows.get_mut(index).ok_or(OpenError::UnknownSender)?;
        // The peer does not know our session: tell it. If it does, a notice
        // due from an earlier refused frame is not needed any more.
        window.notice_due = my_salt != Some(believed);
        self.maybe_due |= my_salt != Some(believed);
        Ok(0)
    }
}

impl<const PEERS: usize> fmt::Debug for Opener<PEERS> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // The key is never printed.
        f.debug_struct("Opener")
            .field("swarm", &self.swarm)
            .field("me", &self.me)
            .field("windows", &Windows(&self.ids, &self.windows))
            .field("counters", &self.counters)
            .finish()
    }
}

/// The opener's windows for its Debug, each with its peer's id among its
/// fields, as one record (the link model reads this form).
struct Windows<'a>(&'a [RobotId], &'a [Window]);

impl fmt::Debug for Windows<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list()
            .entries(self.0.iter().zip(self.1).map(|(id, w)| WindowOf(*id, w)))
            .finish()
    }
}

struct WindowOf<'a>(RobotId, &'a Window);

impl fmt::Debug for WindowOf<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let WindowOf(id, w) = self;
        f.debug_struct("Window")
            .field("floor", &w.floor)
            .field("peer_salt", &w.peer_salt)
            .field("floor_salt", &w.floor_salt)
            .field("notice_at_ms", &w.notice_at_ms)
            .field("used", &w.used)
            .field("id", id)
            .field("notice_due", &w.notice_due)
            .field("noticed", &w.noticed)
            .finish()
    }
}

// ----- monitor -----

/// The clear header of an authenticated frame or notice: anyone on the radio
/// can read it (it is authenticated, not encrypted).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Envelope {
    /// Swarm id.
    pub swarm: u16,
    /// Sender named in the header.
    pub from: RobotId,
    /// Receiver named in the header.
    pub to: RobotId,
    /// The sender's counter.
    pub counter: u32,
    /// A notice ([`NOTICE_VERSION`]) rather than a data frame.
    pub notice: bool,
    /// A beacon ([`BEACON_VERSION`]) rather than a data frame.
    pub beacon: bool,
}

impl Envelope {
    /// The header of `frame`, if it has the shape of an authenticated frame
    /// or of a notice.
    pub fn parse(frame: &[u8]) -> Option<Envelope> {
        let h = Header::parse(frame.get(..HEADER_LEN)?)?;
        let notice = h.version == NOTICE_VERSION;
        let beacon = h.version == BEACON_VERSION;
        let fits = match h.version {
            NOTICE_VERSION => frame.len() == NOTICE_LEN,
            BEACON_VERSION => frame.len() == BEACON_LEN,
            _ => (OVERHEAD..=MAX_SEALED).contains(&frame.len()),
        };
        fits.then_some(Envelope {
            swarm: h.swarm,
            from: h.from,
            to: h.to,
            counter: h.counter,
            notice,
            beacon,
        })
    }
}

/// Verifies and decrypts frames without any replay window: for an observer
/// that holds the key and judges what is on the air (the simulator's
/// checker, tests). It accepts the same frame any number of times, so a
/// robot must use [`Opener`] instead.
#[derive(Clone)]
pub struct Monitor {
    swarm: u16,
    cipher: ChaCha20Poly1305,
}

impl Monitor {
    /// A monitor for `swarm` under `key`.
    pub fn new(swarm: u16, key: &[u8; 32]) -> Self {
        Monitor {
            swarm,
            cipher: ChaCha20Poly1305::new(&Key::from(*key)),
        }
    }

    /// The header and plaintext of an authentic data frame of this swarm,
    /// sealed under sender salt `from_salt` for receiver salt `to_salt`.
    pub fn open<'a>(
        &self,
        frame: &[u8],
        from_salt: u32,
        to_salt: u32,
        out: &'a mut [u8],
    ) -> Result<(Envelope, &'a [u8]), OpenError> {
        let env = Envelope::parse(frame).ok_or(OpenError::Malformed)?;
        if env.notice || env.beacon {
            return Err(OpenError::Malformed);
        }
        if env.swarm != self.swarm {
            return Err(OpenError::WrongSwarm);
        }
        let len = decrypt(
            &self.cipher,
            env.swarm,
            env.from,
            env.counter,
            from_salt,
            frame,
            to_salt,
            out,
        )?;
        let plain = out.get(..len).ok_or(OpenError::BufferTooSmall)?;
        Ok((env, plain))
    }
}

impl fmt::Debug for Monitor {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Monitor").field("swarm", &self.swarm).finish()
    }
}

/// True if `frame` has the shape of a notice (its version byte and length).
pub fn is_notice(frame: &[u8]) -> bool {
    frame.len() == NOTICE_LEN && frame.first() == Some(&NOTICE_VERSION)
}

/// True if `frame` has the shape of a beacon (its version byte and length).
pub fn is_beacon(frame: &[u8]) -> bool {
    frame.len() == BEACON_LEN && frame.first() == Some(&BEACON_VERSION)
}

/// Verifies and decrypts `frame` (a data frame of `swarm`'s `from` with
/// `counter`, sealed under sender salt `from_salt` for receiver salt
/// `to_salt`) into `out`; returns the plaintext's length. Nothing of a frame
/// whose tag fails is left in `out`.
#[allow(clippy::too_many_arguments)]
fn decrypt(
    cipher: &ChaCha20Poly1305,
    swarm: u16,
    from: RobotId,
    counter: u32,
    from_salt: u32,
    frame: &[u8],
    to_salt: u32,
    out: &mut [u8],
) -> Result<usize, OpenError> {
    let (header_bytes, rest) = frame.split_at_checked(HEADER_LEN).ok_or(OpenError::Malformed)?;
    let body_len = rest.len().checked_sub(TAG_LEN).ok_or(OpenError::Malformed)?;
    let (body, tag_bytes) = rest.split_at_checked(body_len).ok_or(OpenError::Malformed)?;
    let plain = out.get_mut(..body_len).ok_or(OpenError::BufferTooSmall)?;
    plain.copy_from_slice(body);
    let tag_array: [u8; TAG_LEN] = tag_bytes.try_into().map_err(|_| OpenError::Malformed)?;
    let ad = associated_from(header_bytes, to_salt);
    if cipher
        .decrypt_in_place_detached(
            &nonce(swarm, from, counter, from_salt),
            &ad,
            plain,
            &Tag::from(tag_array),
        )
        .is_err()
    {
        plain.fill(0);
        return Err(OpenError::BadTag);
    }
    Ok(body_len)
}

/// Bytes of a data frame's associated data: the header and the receiver's salt.
const AD_LEN: usize = HEADER_LEN + 4;

/// The associated data of a data frame with this header, for receiver salt `to_salt`.
fn associated(header: &[u8; HEADER_LEN], to_salt: u32) -> [u8; AD_LEN] {
    let mut ad = [0u8; AD_LEN];
    let (head, salt) = ad.split_at_mut(HEADER_LEN);
    head.copy_from_slice(header);
    salt.copy_from_slice(&to_salt.to_le_bytes());
    ad
}

/// [`associated`] from header bytes already checked to be [`HEADER_LEN`] long.
fn associated_from(header: &[u8], to_salt: u32) -> [u8; AD_LEN] {
    let mut h = [0u8; HEADER_LEN];
    for (slot, b) in h.iter_mut().zip(header) {
        *slot = *b;
    }
    associated(&h, to_salt)
}

// ----- envelope -----

/// The authenticated header of a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Header {
    version: u8,
    swarm: u16,
    from: RobotId,
    to: RobotId,
    counter: u32,
}

impl Header {
    fn to_bytes(self) -> [u8; HEADER_LEN] {
        let [s0, s1] = self.swarm.to_le_bytes();
        let [f0, f1] = self.from.0.to_le_bytes();
        let [t0, t1] = self.to.0.to_le_bytes();
        let [c0, c1, c2, c3] = self.counter.to_le_bytes();
        [self.version, s0, s1, f0, f1, t0, t1, c0, c1, c2, c3]
    }

    /// A header of any kind ([`AUTH_VERSION`], [`NOTICE_VERSION`] or [`BEACON_VERSION`]).
    fn parse(bytes: &[u8]) -> Option<Header> {
        let [version, s0, s1, f0, f1, t0, t1, c0, c1, c2, c3]: [u8; HEADER_LEN] = bytes.try_into().ok()?;
        matches!(version, AUTH_VERSION | NOTICE_VERSION | BEACON_VERSION).then_some(Header {
            version,
            swarm: u16::from_le_bytes([s0, s1]),
            from: RobotId(u16::from_le_bytes([f0, f1])),
            to: RobotId(u16::from_le_bytes([t0, t1])),
            counter: u32::from_le_bytes([c0, c1, c2, c3]),
        })
    }
}

/// A beacon's parts after its header: the sender's salt, everything
/// before the tag (all of it associated data), the tag and the body.
#[allow(clippy::type_complexity)]
fn split_beacon(frame: &[u8]) -> Result<(u32, &[u8], &[u8], [u8; BEACON_BODY_LEN]), OpenError> {
    if frame.len() != BEACON_LEN {
        return Err(OpenError::Malformed);
    }
    let (clear, tag_bytes) = frame
        .split_at_checked(BEACON_LEN - TAG_LEN)
        .ok_or(OpenError::Malformed)?;
    let rest = clear.get(HEADER_LEN..).ok_or(OpenError::Malformed)?;
    let (salt_bytes, body_bytes) = rest.split_at_checked(4).ok_or(OpenError::Malformed)?;
    let sender_salt = u32::from_le_bytes(salt_bytes.try_into().map_err(|_| OpenError::Malformed)?);
    let body: [u8; BEACON_BODY_LEN] = body_bytes.try_into().map_err(|_| OpenError::Malformed)?;
    Ok((sender_salt, clear, tag_bytes, body))
}

/// `swarm ‖ from ‖ counter ‖ sender's salt`, little-endian: unique per key
/// while no sender repeats a counter within a salt (module documentation).
/// The swarm id keeps nonces apart even if two swarms were (wrongly) given
/// the same key.
fn nonce(swarm: u16, from: RobotId, counter: u32, salt: u32) -> Nonce {
    let [s0, s1] = swarm.to_le_bytes();
    let [f0, f1] = from.0.to_le_bytes();
    let [c0, c1, c2, c3] = counter.to_le_bytes();
    let [a0, a1, a2, a3] = salt.to_le_bytes();
    Nonce::from([s0, s1, f0, f1, c0, c1, c2, c3, a0, a1, a2, a3])
}

fn bump(counter: &mut u32) {
    *counter = counter.saturating_add(1);
}

/// The address and size of `field`, for a host's prefetch
/// ([`Opener::lookup_tables`], `firmware::agent::Robot::frame_working_set`).
pub fn region<T>(field: &T) -> (*const u8, usize) {
    ((field as *const T).cast(), core::mem::size_of::<T>())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A test key; real keys come from configuration.
    const KEY: [u8; 32] = {
        let mut key = [0u8; 32];
        let mut i = 0;
        while i < 32 {
            key[i] = i as u8;
            i += 1;
        }
        key
    };
    const SWARM: u16 = 0x5A17;
    const A: RobotId = RobotId(1);
    const B: RobotId = RobotId(2);
    const C: RobotId = RobotId(3);
    /// A plaintext wire frame (the Ack of wire's golden tests).
    const PLAIN: [u8; 12] = [0x01, 0x01, 0xAC, 0x02, 0x04, 0x01, 0xC8, 0x01, 0x06, 0xC6, 0x65, 0xE1];

    fn persist_sealer(s: &mut Sealer) -> Option<SealerRecord> {
        assert_eq!(s.check_invariants(), Ok(()), "{s:?}");
        let (token, record) = s.poll_persist()?;
        assert_eq!(s.check_invariants(), Ok(()), "{s:?}");
        s.handle_persisted(token);
        assert_eq!(s.check_invariants(), Ok(()), "{s:?}");
        Some(record)
    }

    /// `me`'s sealer booted from `record`, its epoch durable.
    fn sealer_from(me: RobotId, record: SealerRecord) -> Sealer {
        let mut s = Sealer::new(SWARM, me, &KEY, record, ent(me, record));
        persist_sealer(&mut s).unwrap();
        s
    }

    /// The entropy of `me`'s boot from `record` in these tests: a
    /// different salt for every (robot, record).
    const fn ent(me: RobotId, record: SealerRecord) -> u64 {
        ((me.0 as u64) << 40) | record.reserved as u64
    }

    /// The salt of `me` booted fresh.
    const fn salt(me: RobotId) -> u32 {
        salt_of(ent(me, SealerRecord::FRESH), 0)
    }

    /// B's salt: what the tests' frames for B are bound to.
    const B_SALT: u32 = salt(B);

    /// A's sealer, fresh, its first epoch durable.
    fn sealer_ready() -> Sealer {
        let mut s = Sealer::new(SWARM, A, &KEY, SealerRecord::FRESH, ent(A, SealerRecord::FRESH));
        assert_eq!(persist_sealer(&mut s), Some(SealerRecord { reserved: EPOCH_LEN }));
        s
    }

    /// B's opener knowing A and C, and their fresh salts (as if it had
    /// their notices).
    fn opener_ready() -> Opener<2> {
        let mut o = Opener::new(SWARM, B, &KEY, 4);
        learn(&mut o, A, salt(A));
        learn(&mut o, C, salt(C));
        o
    }

    /// `o` learns `peer`'s salt, as from a notice (giving it a window).
    fn learn<const P: usize>(o: &mut Opener<P>, peer: RobotId, salt: u32) {
        let i = o.admit(peer, false).unwrap();
        o.learn_salt(i, salt);
    }

    /// The lookup tables a host prefetches are the opener's own peer table
    /// and salt flags (the arrays, not copies), each whole, apart.
    #[test]
    fn test_the_lookup_tables_are_the_openers_ids_and_salt_flags() {
        let o = Opener::<16>::new(SWARM, B, &KEY, 4);
        let base = &o as *const Opener<16> as usize;
        let end = base + core::mem::size_of::<Opener<16>>();
        let [ids, salted, small] = o.lookup_tables();
        let inside = |(p, bytes): (*const u8, usize)| bytes > 0 && p as usize >= base && p as usize + bytes <= end;
        assert!(inside(ids) && inside(salted) && inside(small));
        let holds = |(p, bytes): (*const u8, usize), at: usize| (p as usize..p as usize + bytes).contains(&at);
        assert!(holds(ids, o.ids.as_ptr() as usize) && holds(ids, o.ids.as_ptr() as usize + 2 * 16 - 1));
        assert!(holds(salted, o.salted.as_ptr() as usize) && holds(salted, o.salted.as_ptr() as usize + 15));
        assert!(holds(small, &o.roster as *const u16 as usize));
        assert!(ids.0 as usize + ids.1 <= salted.0 as usize || salted.0 as usize + salted.1 <= ids.0 as usize);
    }

    #[test]
    fn test_a_beacon_is_authentic_for_everyone_and_nothing_else() {
        let mut a = sealer_ready();
        let body = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10];
        let mut frame = [0u8; MAX_SEALED];
        assert_eq!(a.seal_beacon(&body, &mut frame), Ok(BEACON_LEN));
        let beacon = frame[..BEACON_LEN].to_vec();
        assert!(is_beacon(&beacon) && !is_notice(&beacon));
        let env = Envelope::parse(&beacon).unwrap();
        assert!(env.beacon && !env.notice);
        assert_eq!((env.from, env.to, env.counter), (A, RobotId::BROADCAST, 0));
        // It took a counter: the next frame has the next one.
        let next = seal_for(&mut a, B, B_SALT);
        assert_eq!(Envelope::parse(&next).unwrap().counter, 1);
        // Any robot of the swarm opens it, even one that never heard A, and
        // learns A's salt from it.
        let mut fresh = Opener::<2>::new(SWARM, B, &KEY, 4);
        assert_eq!(fresh.peer_salt(A), NO_SALT);
        assert_eq!(fresh.open_beacon(A, &beacon), Ok(body));
        assert_eq!(fresh.peer_salt(A), a.salt());
        // A salt already known is left alone.
        let mut b = opener_ready();
        learn(&mut b, A, 77);
        assert_eq!(b.open_beacon(A, &beacon), Ok(body));
        assert_eq!(b.peer_salt(A), 77);
        // Every byte is covered by the tag.
        for i in 0..BEACON_LEN {
            let mut bad = beacon.clone();
            bad[i] ^= 0x40;
            assert!(b.open_beacon(A, &bad).is_err(), "byte {i} flipped was accepted");
        }
        assert_eq!(b.open_beacon(C, &beacon), Err(OpenError::SenderMismatch));
        assert_eq!(b.open_beacon(A, &beacon[..BEACON_LEN - 1]), Err(OpenError::Malformed));
        let mut other = Opener::<2>::new(SWARM ^ 1, B, &KEY, 4);
        assert_eq!(other.open_beacon(A, &beacon), Err(OpenError::WrongSwarm));
        // Not a data frame, and no data frame or notice is a beacon.
        let mut out = [0u8; MAX_SEALED];
        assert_eq!(b.open(A, &beacon, Some(B_SALT), &mut out), Err(OpenError::Malformed));
        assert_eq!(b.open_beacon(A, &next), Err(OpenError::Malformed));
        assert_eq!(
            Monitor::new(SWARM, &KEY)
                .open(&beacon, a.salt(), B_SALT, &mut out)
                .map(|_| ()),
            Err(OpenError::Malformed)
        );
        // Data frames and notices are never for everyone.
        let mut to_all = seal_for(&mut a, RobotId::BROADCAST, B_SALT);
        assert_eq!(b.open(A, &to_all, Some(B_SALT), &mut out), Err(OpenError::NotForMe));
        to_all.clear();
    }

    /// A beacon opened with a verdict found once (`judge_beacon`) leaves the
    /// opener, its counters and its answer as the opener's own check does:
    /// for the genuine beacon and every one-byte change to it, a short one,
    /// a data frame, a beacon of another key and one from another sender,
    /// judged by an opener of the same key, of another key and of another
    /// swarm, at a receiver that knows the sender's salt and one that does not.
    #[test]
    fn test_a_judged_beacon_opens_as_one_its_receiver_checks() {
        let mut a = sealer_ready();
        let beacon = beacon_of(&mut a, &[7; BEACON_BODY_LEN]);
        let mut frames = vec![beacon.clone(), beacon[..BEACON_LEN - 1].to_vec(), seal(&mut a, B)];
        frames.extend((0..BEACON_LEN).map(|i| {
            let mut bad = beacon.clone();
            bad[i] ^= 0x08;
            bad
        }));
        let mut other_key = KEY;
        other_key[0] ^= 1;
        let mut stranger = Sealer::new(SWARM, A, &other_key, SealerRecord::FRESH, 5);
        persist_sealer(&mut stranger);
        frames.push(beacon_of(&mut stranger, &[7; BEACON_BODY_LEN]));
        let judges = [
            Opener::<2>::new(SWARM, C, &KEY, 4),
            Opener::<2>::new(SWARM, C, &other_key, 4),
            Opener::<2>::new(SWARM ^ 1, C, &KEY, 4),
        ];
        let (mut heeded, mut judged) = (0, 0);
        for frame in &frames {
            for from in [A, C] {
                for judge in &judges {
                    let verdict = judge.judge_beacon(A, frame);
                    judged += usize::from(verdict.is_some());
                    for knows_salt in [false, true] {
                        let mut own = Opener::<2>::new(SWARM, B, &KEY, 4);
                        if knows_salt {
                            learn(&mut own, A, 77);
                        }
                        let mut told = own.clone();
                        let checked = own.open_beacon(from, frame);
                        assert_eq!(told.open_beacon_judged(from, frame, verdict.as_ref()), checked);
                        assert_eq!(told.counters(), own.counters());
                        assert_eq!(told.peer_salt(A), own.peer_salt(A));
                        assert_eq!(told.peers().count(), own.peers().count());
                        let told_key = *told.key_id();
                        heeded += usize::from(verdict.is_some_and(|v| v.applies(from, frame, &told_key)));
                    }
                }
            }
        }
        // Every beacon-shaped frame (not the short one, the data frame, or
        // the one whose version byte changed) was judged by each judge; the
        // verdicts of the same key and swarm, for the sender, were heeded.
        assert_eq!(judged, 2 * 3 * (frames.len() - 3));
        assert_eq!(heeded, 2 * (frames.len() - 3));
        let genuine = judges[0].judge_beacon(A, &beacon).unwrap();
        assert!(genuine.authentic());
        assert!(!judges[1].judge_beacon(A, &beacon).unwrap().authentic());
    }

    /// A verdict is heeded for the frame, sender, key and swarm it was found
    /// for, and for nothing else: a verdict that (falsely) calls the genuine
    /// beacon forged is believed only there.
    #[test]
    fn test_a_verdict_is_heeded_only_for_its_own_frame_sender_key_and_swarm() {
        let mut a = sealer_ready();
        let beacon = beacon_of(&mut a, &[3; BEACON_BODY_LEN]);
        let later = beacon_of(&mut a, &[3; BEACON_BODY_LEN]);
        let judge = Opener::<2>::new(SWARM, C, &KEY, 4);
        let mut b = Opener::<2>::new(SWARM, B, &KEY, 4);
        let false_verdict = BeaconVerdict {
            authentic: false,
            ..judge.judge_beacon(A, &beacon).unwrap()
        };
        assert_eq!(
            b.open_beacon_judged(A, &beacon, Some(&false_verdict)),
            Err(OpenError::BadTag)
        );
        // Another frame of the same sender, with the same bytes but one.
        assert_eq!(
            b.open_beacon_judged(A, &later, Some(&false_verdict)).map(|_| ()),
            Ok(())
        );
        // Another sender: the receiver's own check finds the mismatch.
        let from_c = BeaconVerdict {
            from: C,
            ..false_verdict
        };
        assert_eq!(b.open_beacon_judged(A, &beacon, Some(&from_c)).map(|_| ()), Ok(()));
        // Another key, and another swarm.
        let mut other_key = KEY;
        other_key[31] ^= 0x80;
        for judge in [
            Opener::<2>::new(SWARM, C, &other_key, 4),
            Opener::<2>::new(SWARM ^ 2, C, &KEY, 4),
        ] {
            let v = BeaconVerdict {
                authentic: false,
                ..judge.judge_beacon(A, &beacon).unwrap()
            };
            assert_eq!(b.open_beacon_judged(A, &beacon, Some(&v)).map(|_| ()), Ok(()));
        }
        assert_eq!(b.counters().bad_tag, 1);
    }

    /// A judge that has heeded a verdict itself (so keeps its key's name)
    /// judges as a fresh one does: its verdicts name the same key and swarm,
    /// and are heeded by another robot of the swarm.
    #[test]
    fn test_a_judge_that_keeps_its_keys_name_judges_as_a_fresh_one() {
        let mut a = sealer_ready();
        let beacon = beacon_of(&mut a, &[3; BEACON_BODY_LEN]);
        let fresh = Opener::<2>::new(SWARM, C, &KEY, 4);
        let mut judge = Opener::<2>::new(SWARM, C, &KEY, 4);
        let v = fresh.judge_beacon(A, &beacon).unwrap();
        assert!(judge.open_beacon_judged(A, &beacon, Some(&v)).is_ok());
        assert!(judge.key_id.is_some(), "the judge kept its key's name");
        let kept = judge.judge_beacon(A, &beacon).unwrap();
        assert_eq!(kept.key_id, v.key_id);
        let mut b = Opener::<2>::new(SWARM, B, &KEY, 4);
        let forged = BeaconVerdict {
            authentic: false,
            ..kept
        };
        assert_eq!(b.open_beacon_judged(A, &beacon, Some(&forged)), Err(OpenError::BadTag));
    }

    /// A frame from `s` to `to`, sealed for B's salt.
    fn seal(s: &mut Sealer, to: RobotId) -> Vec<u8> {
        seal_for(s, to, B_SALT)
    }

    fn seal_for(s: &mut Sealer, to: RobotId, salt: u32) -> Vec<u8> {
        let mut buf = [0u8; MAX_SEALED];
        let len = s.seal(to, salt, &PLAIN, &mut buf).unwrap();
        assert_eq!(s.check_invariants(), Ok(()), "{s:?}");
        buf[..len].to_vec()
    }

    fn notice_for(s: &mut Sealer, to: RobotId, salt: u32) -> Vec<u8> {
        let mut buf = [0u8; MAX_SEALED];
        let len = s.seal_notice(to, salt, &mut buf).unwrap();
        assert_eq!(s.check_invariants(), Ok(()), "{s:?}");
        buf[..len].to_vec()
    }

    /// Opens at B's salt.
    fn open<const P: usize>(o: &mut Opener<P>, from: RobotId, frame: &[u8]) -> Result<Vec<u8>, OpenError> {
        open_at(o, from, frame, Some(B_SALT))
    }

    fn open_at<const P: usize>(
        o: &mut Opener<P>,
        from: RobotId,
        frame: &[u8],
        salt: Option<u32>,
    ) -> Result<Vec<u8>, OpenError> {
        let mut out = [0u8; MAX_SEALED];
        let result = o.open(from, frame, salt, &mut out).map(<[u8]>::to_vec);
        assert_eq!(o.check_invariants(), Ok(()), "{o:?}");
        result
    }

    /// What decides acceptance: each peer's floor and salts.
    fn state<const P: usize>(o: &Opener<P>) -> std::vec::Vec<(RobotId, u32, u32, u32)> {
        o.ids
            .iter()
            .zip(&o.windows)
            .map(|(&id, w)| (id, w.floor, w.peer_salt, w.floor_salt))
            .collect()
    }

    #[rustfmt::skip]
    const GOLDEN_DATA_A_TO_B_COUNTER_0: [u8; 39] = [
        0xA1, 0x17, 0x5A, 0x01, 0x00, 0x02, 0x00, 0x00, 0x00, 0x00, 0x00, // header
        0xD2, 0x3C, 0x76, 0xFD, 0x88, 0x95, 0xCB, 0x1A, 0xE8, 0xDD, 0xD9, 0xD4, // ciphertext
        0xB8, 0x1C, 0x19, 0x4F, 0xC7, 0x33, 0x13, 0x5D, 0x44, 0xAF, 0x78, 0x32, // tag
        0x1E, 0x66, 0x8F, 0x7D,
    ];
    #[rustfmt::skip]
    const GOLDEN_NOTICE_A_TO_B_COUNTER_1: [u8; 35] = [
        0xA2, 0x17, 0x5A, 0x01, 0x00, 0x02, 0x00, 0x01, 0x00, 0x00, 0x00, // header
        0x5F, 0x31, 0x70, 0x45, // A's salt
        0x66, 0xF1, 0x38, 0x19, // B's salt, as A knows it
        0xED, 0x70, 0x2B, 0xA6, 0x18, 0x8F, 0x71, 0xB9, 0x31, 0x9A, 0x64, 0xBF, // tag
        0xAC, 0xAF, 0xE4, 0xF9,
    ];

    #[test]
    fn test_golden_data_frame_and_notice() {
        assert_eq!((salt(A), B_SALT), (0x4570_315F, 0x1938_F166));
        let mut a = sealer_ready();
        assert_eq!(a.epoch(), Some(0));
        assert_eq!(seal(&mut a, B), GOLDEN_DATA_A_TO_B_COUNTER_0);
        assert_eq!(notice_for(&mut a, B, B_SALT), GOLDEN_NOTICE_A_TO_B_COUNTER_1);
        let mut b: Opener<2> = Opener::new(SWARM, B, &KEY, 4);
        // Before B knows A's salt, A's data frame cannot verify.
        assert_eq!(open(&mut b, A, &GOLDEN_DATA_A_TO_B_COUNTER_0), Err(OpenError::BadTag));
        assert_eq!(open(&mut b, A, &GOLDEN_NOTICE_A_TO_B_COUNTER_1), Ok(vec![]));
        assert_eq!(b.peer_salt(A), salt(A), "learned from the notice");
        assert_eq!(
            b.take_notice(Instant::ZERO),
            None,
            "A knows B's salt: nothing to tell it"
        );
        assert_eq!(open(&mut b, A, &GOLDEN_DATA_A_TO_B_COUNTER_0), Ok(PLAIN.to_vec()));
    }

    /// The finding `link_sequence-crash-1d024bbd`: a frame sealed in another
    /// life of the link (another execution, as a wiped flash makes it) under
    /// the same key verified, because nothing in it was fresh. Now the same
    /// counters under a new boot's entropy are different frames, and the old
    /// frame does not verify at a receiver of another boot.
    #[test]
    fn test_wiped_sender_and_receiver_share_nothing_with_their_earlier_lives() {
        let mut a1 = Sealer::new(SWARM, A, &KEY, SealerRecord::FRESH, 0xAAAA);
        persist_sealer(&mut a1);
        let b1_salt = salt_of(0xBBBB, 0);
        let old = seal_for(&mut a1, B, b1_salt);
        // Both flashes are wiped: the same records, new entropy.
        let mut a2 = Sealer::new(SWARM, A, &KEY, SealerRecord::FRESH, 0xAAAB);
        persist_sealer(&mut a2);
        let b2_salt = salt_of(0xBBBC, 0);
        assert_ne!(a1.salt(), a2.salt());
        let new = seal_for(&mut a2, B, b1_salt);
        assert_eq!(new[..HEADER_LEN], old[..HEADER_LEN], "the same counter again...");
        assert_ne!(new[HEADER_LEN..], old[HEADER_LEN..], "...under another nonce");
        // B's second life, knowing A's second salt: the old frame is refused
        // whichever salt of A it is tried under.
        let mut b2: Opener<2> = Opener::new(SWARM, B, &KEY, 4);
        for peer_salt in [a2.salt(), a1.salt()] {
            learn(&mut b2, A, peer_salt);
            assert_eq!(open_at(&mut b2, A, &old, Some(b2_salt)), Err(OpenError::BadTag));
        }
    }

    #[test]
    fn test_largest_frame_fits_the_radio() {
        std::println!("largest authenticated frame: {MAX_SEALED} bytes of {}", wire::MAX_FRAME);
        const { assert!(MAX_SEALED <= 64 && NOTICE_LEN <= MAX_SEALED) };
        let mut a = sealer_ready();
        let mut buf = [0u8; MAX_SEALED];
        assert_eq!(a.seal(B, B_SALT, &[0x55; MAX_PLAINTEXT], &mut buf), Ok(MAX_SEALED));
        assert_eq!(
            a.seal(B, B_SALT, &[0x55; MAX_PLAINTEXT + 1], &mut buf),
            Err(SealError::TooLong)
        );
        assert_eq!(
            a.seal(B, B_SALT, &PLAIN, &mut buf[..20]),
            Err(SealError::BufferTooSmall)
        );
        assert_eq!(a.seal_notice(B, B_SALT, &mut buf), Ok(NOTICE_LEN), "a notice");
        assert_eq!(
            a.seal_notice(B, B_SALT, &mut buf[..NOTICE_LEN - 1]),
            Err(SealError::BufferTooSmall)
        );
        assert_eq!(a.counters().sealed, 2, "a refused seal uses no counter");
    }

    // ----- sealer -----

    #[test]
    fn test_sealer_fresh_needs_persist_before_first_frame() {
        let mut a = Sealer::new(SWARM, A, &KEY, SealerRecord::FRESH, 1);
        let mut buf = [0u8; MAX_SEALED];
        assert!(!a.is_ready());
        assert_eq!(a.epoch(), None);
        assert_eq!(a.seal(B, B_SALT, &PLAIN, &mut buf), Err(SealError::NeedPersist));
        let (token, record) = a.poll_persist().unwrap();
        assert_eq!(record.reserved, EPOCH_LEN);
        assert_eq!(a.poll_persist(), None, "handed out once");
        assert_eq!(
            a.seal(B, B_SALT, &PLAIN, &mut buf),
            Err(SealError::NeedPersist),
            "handed out is not durable"
        );
        a.handle_persisted(token.wrapping_add(1));
        assert_eq!(a.counters().stale_persist_tokens, 1);
        assert!(!a.is_ready(), "a wrong token is not durable");
        a.handle_persisted(token);
        assert_eq!(a.available(), EPOCH_LEN);
        assert!(a.seal(B, B_SALT, &PLAIN, &mut buf).is_ok());
        assert_eq!(a.counters().need_persist, 2);
    }

    #[test]
    fn test_sealer_reserves_ahead_and_never_blocks_a_prompt_host() {
        let mut a = sealer_ready();
        let mut writes = 1;
        let mut buf = [0u8; MAX_SEALED];
        for epoch in 0..3 {
            // Sealing only advances `next` while more than half an epoch is
            // left, so the frames between the points that matter are skipped
            // (3 × 65 536 seals take half a minute in a debug build): 32
            // frames around the point where the next epoch is asked for, and
            // 32 across the end of this one.
            for from in [EPOCH_LEN / 2 - 16, EPOCH_LEN - 16] {
                assert!(a.next <= epoch * EPOCH_LEN + from);
                a.next = epoch * EPOCH_LEN + from;
                for i in 0..32 {
                    assert!(a.is_ready(), "blocked at frame {} of epoch {epoch}", from + i);
                    a.seal(B, B_SALT, &[], &mut buf).unwrap();
                    writes += persist_sealer(&mut a).is_some() as u32;
                }
            }
        }
        assert_eq!(a.counters().need_persist, 0);
        // One write per epoch.
        assert_eq!((a.record().reserved, writes), (4 * EPOCH_LEN, 4));
        assert_eq!(a.epoch(), Some(3));
    }

    #[test]
    fn test_sealer_boot_starts_a_new_epoch_whatever_the_record() {
        for (reserved, epoch) in [
            (0, 0),
            (1, 1),
            (EPOCH_LEN, 1),
            (EPOCH_LEN + 1, 2),
            (5 * EPOCH_LEN - 1, 5),
        ] {
            let a = sealer_from(A, SealerRecord { reserved });
            assert_eq!(a.epoch(), Some(epoch), "reserved {reserved}");
        }
    }

    #[test]
    fn test_sealer_exhausted_key() {
        let mut a = Sealer::new(SWARM, A, &KEY, SealerRecord { reserved: u32::MAX }, 1);
        persist_sealer(&mut a);
        let mut buf = [0u8; MAX_SEALED];
        assert_eq!(a.seal(B, B_SALT, &PLAIN, &mut buf), Err(SealError::Exhausted));
    }

    #[test]
    fn test_sealer_reboots_never_reuse_a_nonce() {
        let mut rng = 0x1234_5678_9ABC_DEF1u64;
        let mut next = move || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            rng % 100
        };
        let mut flash = SealerRecord::FRESH;
        let mut boots = 0;
        let mut a = Sealer::new(SWARM, A, &KEY, flash, boots);
        let mut pending: Option<(u32, SealerRecord)> = None;
        let mut used = std::collections::HashSet::new();
        let mut buf = [0u8; MAX_SEALED];
        for _ in 0..50_000 {
            match next() {
                0..=59 => {
                    if let Ok(len) = a.seal(B, B_SALT, &PLAIN, &mut buf) {
                        let counter = u32::from_le_bytes(buf[7..11].try_into().unwrap());
                        assert!(used.insert(counter), "counter {counter} reused");
                        assert!(counter < flash.reserved, "used beyond the durable reservation");
                        assert_eq!(len, OVERHEAD + PLAIN.len());
                    }
                }
                60..=79 => pending = a.poll_persist().or(pending),
                80..=96 => {
                    if let Some((token, record)) = pending.take() {
                        flash = record;
                        a.handle_persisted(token);
                    }
                }
                _ => {
                    boots += 1;
                    a = Sealer::new(SWARM, A, &KEY, flash, boots);
                    pending = None;
                }
            }
            assert_eq!(a.check_invariants(), Ok(()), "{a:?}");
        }
        assert!(used.len() > 5_000, "{} frames", used.len());
    }

    // ----- opener -----

    #[test]
    fn test_opener_accepts_in_order_once() {
        let mut a = sealer_ready();
        let mut b = opener_ready();
        let f0 = seal(&mut a, B);
        let f1 = seal(&mut a, B);
        let f2 = seal(&mut a, B);
        assert_eq!(open(&mut b, A, &f0), Ok(PLAIN.to_vec()));
        assert_eq!(open(&mut b, A, &f2), Ok(PLAIN.to_vec()));
        // f1 was overtaken by f2: dropped, as are replays of both.
        for f in [&f1, &f0, &f2] {
            let before = state(&b);
            assert_eq!(open(&mut b, A, f), Err(OpenError::Replayed));
            assert_eq!(state(&b), before);
        }
        assert_eq!((b.counters().accepted, b.counters().replayed), (2, 3));
        assert_eq!(b.floor(A), Some(3));
    }

    #[test]
    fn test_opener_each_rejection_has_its_counter_and_changes_nothing() {
        let mut a = sealer_ready();
        let mut b = opener_ready();
        let good = seal(&mut a, B);
        let mut other_swarm = Sealer::new(SWARM + 1, A, &KEY, SealerRecord::FRESH, 1);
        persist_sealer(&mut other_swarm);
        let mut to_c = sealer_ready();
        let mut stranger = Sealer::new(SWARM, RobotId(9), &KEY, SealerRecord::FRESH, 1);
        persist_sealer(&mut stranger);
        let mut wrong_key = Sealer::new(SWARM, A, &[0xEE; 32], SealerRecord::FRESH, 1);
        persist_sealer(&mut wrong_key);
        let mut flipped_body = good.clone();
        flipped_body[HEADER_LEN + 2] ^= 0x01;
        let mut flipped_tag = good.clone();
        *flipped_tag.last_mut().unwrap() ^= 0x80;
        let mut flipped_counter = good.clone();
        flipped_counter[8] ^= 0x01;
        let mut bad_version = good.clone();
        bad_version[0] = wire::PROTOCOL_VERSION;
        let other_epoch = seal_for(&mut a, B, 1);
        type Pick = fn(&AuthCounters) -> u32;
        type Case = (RobotId, Vec<u8>, Option<u32>, OpenError, Pick);
        let cases: Vec<Case> = vec![
            (
                A,
                good[..OVERHEAD - 1].to_vec(),
                Some(B_SALT),
                OpenError::Malformed,
                |c| c.malformed,
            ),
            (A, vec![0xA1; MAX_SEALED + 1], Some(B_SALT), OpenError::Malformed, |c| {
                c.malformed
            }),
            (A, bad_version, Some(B_SALT), OpenError::Malformed, |c| c.malformed),
            (A, PLAIN.to_vec(), Some(B_SALT), OpenError::Malformed, |c| c.malformed),
            (A, seal(&mut other_swarm, B), Some(B_SALT), OpenError::WrongSwarm, |c| {
                c.wrong_swarm
            }),
            (A, seal(&mut to_c, C), Some(B_SALT), OpenError::NotForMe, |c| {
                c.not_for_me
            }),
            (C, good.clone(), Some(B_SALT), OpenError::SenderMismatch, |c| {
                c.sender_mismatch
            }),
            (
                RobotId(9),
                seal(&mut stranger, B),
                Some(0),
                OpenError::UnknownSender,
                |c| c.unknown_sender,
            ),
            (A, good.clone(), None, OpenError::NotReady, |c| c.not_ready),
            (A, seal(&mut wrong_key, B), Some(B_SALT), OpenError::BadTag, |c| {
                c.bad_tag
            }),
            (A, flipped_body, Some(B_SALT), OpenError::BadTag, |c| c.bad_tag),
            (A, flipped_tag, Some(B_SALT), OpenError::BadTag, |c| c.bad_tag),
            (A, flipped_counter, Some(B_SALT), OpenError::BadTag, |c| c.bad_tag),
            (A, other_epoch, Some(B_SALT), OpenError::BadTag, |c| c.bad_tag),
        ];
        for (from, frame, epoch, error, pick) in cases {
            let before = state(&b);
            let count = pick(b.counters());
            assert_eq!(open_at(&mut b, from, &frame, epoch), Err(error), "{error:?}");
            assert_eq!(pick(b.counters()), count + 1, "{error:?} counted");
            assert_eq!(state(&b), before, "{error:?} changed state");
        }
        let mut small = [0u8; 4];
        let before = state(&b);
        assert_eq!(
            b.open(A, &good, Some(B_SALT), &mut small),
            Err(OpenError::BufferTooSmall)
        );
        assert_eq!((b.counters().buffer_too_small, state(&b)), (1, before));
        assert_eq!(b.counters().accepted, 0);
        // After all that, the genuine frame is still accepted.
        assert_eq!(open(&mut b, A, &good), Ok(PLAIN.to_vec()));
    }

    #[test]
    fn test_receiver_reboot_refuses_every_old_frame_and_costs_one_round_trip() {
        let mut a = sealer_ready();
        let mut b_sealer = sealer_from(B, SealerRecord::FRESH);
        let mut b = opener_ready();
        let mut a_opener: Opener<2> = Opener::new(SWARM, A, &KEY, 4);
        learn(&mut a_opener, B, b_sealer.salt());
        let mut sent = Vec::new();
        for _ in 0..100 {
            let f = seal_for(&mut a, B, a_opener.peer_salt(B));
            assert_eq!(open_at(&mut b, A, &f, b_sealer.session()), Ok(PLAIN.to_vec()));
            sent.push(f);
        }
        // B reboots: its floors and the salts it learned are gone, its salt is new.
        b_sealer = sealer_from(B, b_sealer.record());
        let mut b: Opener<2> = Opener::new(SWARM, B, &KEY, 4);
        assert_ne!(b_sealer.salt(), B_SALT);
        for f in &sent {
            learn(&mut b, A, a.salt());
            assert_eq!(
                open_at(&mut b, A, f, b_sealer.session()),
                Err(OpenError::BadTag),
                "a replay got in"
            );
        }
        learn(&mut b, A, NO_SALT);
        let _ = b.take_notice(Instant::ZERO);
        // A still seals for B's old salt: refused, and a notice is due to A, once.
        let stale = seal_for(&mut a, B, a_opener.peer_salt(B));
        assert_eq!(open_at(&mut b, A, &stale, b_sealer.session()), Err(OpenError::BadTag));
        assert_eq!(b.take_notice(Instant::from_micros(1_000_000)), Some(A));
        assert_eq!(b.take_notice(Instant::from_micros(1_000_000)), None);
        let notice = notice_for(&mut b_sealer, A, b.peer_salt(A));
        assert_eq!(open_at(&mut a_opener, B, &notice, a.session()), Ok(vec![]));
        assert_eq!(a_opener.peer_salt(B), b_sealer.salt());
        // B did not know A's salt: A answers, and B learns it.
        assert_eq!(a_opener.take_notice(Instant::from_micros(1_000_000)), Some(B));
        let answer = notice_for(&mut a, B, a_opener.peer_salt(B));
        assert_eq!(open_at(&mut b, A, &answer, b_sealer.session()), Ok(vec![]));
        assert_eq!(
            b.take_notice(Instant::from_micros(2_000_000)),
            None,
            "both ends know both salts"
        );
        // A's retransmission, sealed for the salt it learned, is accepted.
        let fresh = seal_for(&mut a, B, a_opener.peer_salt(B));
        assert_eq!(open_at(&mut b, A, &fresh, b_sealer.session()), Ok(PLAIN.to_vec()));
    }

    #[test]
    fn test_notices_arrive_when_both_ends_believe_old_salts() {
        // A and B each believe an old salt of the other.
        let mut a = sealer_from(
            A,
            SealerRecord {
                reserved: 2 * EPOCH_LEN,
            },
        );
        let mut b = sealer_from(
            B,
            SealerRecord {
                reserved: 3 * EPOCH_LEN,
            },
        );
        let mut a_open: Opener<2> = Opener::new(SWARM, A, &KEY, 4);
        let mut b_open = opener_ready();
        learn(&mut a_open, B, B_SALT);
        let f = seal_for(&mut a, B, a_open.peer_salt(B));
        assert_eq!(open_at(&mut b_open, A, &f, b.session()), Err(OpenError::BadTag));
        let to = b_open.take_notice(Instant::ZERO).unwrap();
        let notice = notice_for(&mut b, to, b_open.peer_salt(to));
        // Naming a salt of A that is not A's, yet A opens it, and answers.
        assert_eq!(open_at(&mut a_open, B, &notice, a.session()), Ok(vec![]));
        assert_eq!(a_open.peer_salt(B), b.salt());
        assert_eq!(a_open.take_notice(Instant::ZERO), Some(B));
        let answer = notice_for(&mut a, B, a_open.peer_salt(B));
        assert_eq!(open_at(&mut b_open, A, &answer, b.session()), Ok(vec![]));
        assert_eq!(b_open.peer_salt(A), a.salt(), "and B learned A's");
        let f = seal_for(&mut a, B, a_open.peer_salt(B));
        assert_eq!(open_at(&mut b_open, A, &f, b.session()), Ok(PLAIN.to_vec()));
        // A replayed notice is accepted (it is not bound to its receiver)
        // and changes nothing here: it names what A knows already.
        assert_eq!(open_at(&mut a_open, B, &notice, a.session()), Ok(vec![]));
        assert_eq!(a_open.peer_salt(B), b.salt());
    }

    #[test]
    fn test_rewound_sender_is_refused_then_heard_after_a_rotation() {
        // A is heard by B, then A's flash is wiped: its counters start again.
        let mut a = sealer_ready();
        let mut b_sealer = sealer_from(B, SealerRecord::FRESH);
        let mut b = opener_ready();
        let mut old = Vec::new();
        for _ in 0..5 {
            let f = seal(&mut a, B);
            assert_eq!(open(&mut b, A, &f), Ok(PLAIN.to_vec()));
            old.push(f);
        }
        let mut a2 = Sealer::new(SWARM, A, &KEY, SealerRecord::FRESH, 0x5EED);
        persist_sealer(&mut a2);
        learn(&mut b, A, a2.salt());
        let f = seal(&mut a2, B);
        assert_eq!(open(&mut b, A, &f), Err(OpenError::Rewound));
        assert_eq!(b.counters().rewound, 1);
        // B rotates: a new salt, every floor empty, the peers' salts kept.
        b_sealer.rotate();
        b.rotated();
        assert_ne!(b_sealer.salt(), B_SALT);
        assert_eq!(b_sealer.counters().rotations, 1);
        assert_eq!(b.floor(A), Some(0));
        assert_eq!(b_sealer.check_invariants(), Ok(()));
        // Nothing sealed for the old salt gets in, neither life's.
        learn(&mut b, A, a.salt());
        for f in &old {
            assert_eq!(open_at(&mut b, A, f, b_sealer.session()), Err(OpenError::BadTag));
        }
        learn(&mut b, A, a2.salt());
        assert_eq!(open_at(&mut b, A, &f, b_sealer.session()), Err(OpenError::BadTag));
        // A's new life, told the new salt, is heard from its first counters on.
        let f = seal_for(&mut a2, B, b_sealer.salt());
        assert_eq!(open_at(&mut b, A, &f, b_sealer.session()), Ok(PLAIN.to_vec()));
        assert_eq!(
            open_at(&mut b, A, &f, b_sealer.session()),
            Err(OpenError::Replayed),
            "and once only"
        );
    }

    #[test]
    fn test_rotations_of_one_boot_never_repeat_a_salt() {
        let mut a = sealer_ready();
        let mut seen = std::collections::BTreeSet::new();
        assert!(seen.insert(a.salt()));
        for _ in 0..10_000 {
            a.rotate();
            assert_ne!(a.salt(), NO_SALT);
            assert!(seen.insert(a.salt()), "salt {} again", a.salt());
            assert_eq!(a.check_invariants(), Ok(()));
        }
    }

    #[test]
    fn test_salt_never_none_even_where_the_bijection_gives_it() {
        // fmix32 maps 0 to 0: a boot whose folded entropy is 0 skips it.
        let s = Sealer::new(SWARM, A, &KEY, SealerRecord::FRESH, 0);
        assert_eq!(salt_of(0, 0), NO_SALT);
        assert_eq!(s.salt(), salt_of(0, 1));
        assert_eq!(s.check_invariants(), Ok(()));
    }

    #[test]
    fn test_the_last_epoch_is_never_sealed_with() {
        let mut a = sealer_from(
            A,
            SealerRecord {
                reserved: (NOTICE_EPOCH as u32) << 16,
            },
        );
        let mut buf = [0u8; MAX_SEALED];
        assert_eq!(a.seal(B, B_SALT, &PLAIN, &mut buf), Err(SealError::Exhausted));
    }

    #[test]
    fn test_notices_are_rate_limited_per_peer() {
        let mut b = opener_ready();
        let mut forged = [0xA1u8; 40];
        forged[1..3].copy_from_slice(&SWARM.to_le_bytes());
        forged[3..5].copy_from_slice(&A.0.to_le_bytes());
        forged[5..7].copy_from_slice(&B.0.to_le_bytes());
        let mut notices = 0;
        for k in 0..100u64 {
            // An attacker's frames in A's name, 1000 a second.
            assert_eq!(open(&mut b, A, &forged), Err(OpenError::BadTag));
            notices += b.take_notice(Instant::from_micros(k * 1_000)).is_some() as u32;
        }
        // 100 ms of forgeries, one notice per NOTICE_INTERVAL.
        assert_eq!(notices, (100_000 / NOTICE_INTERVAL.as_micros()) as u32);
        assert_eq!(b.take_notice(Instant::from_micros(10_000_000)), Some(A));
        assert_eq!(
            b.take_notice(Instant::from_micros(20_000_000)),
            None,
            "no frame refused since"
        );
    }

    #[test]
    fn test_monitor_reads_authentic_frames_only() {
        let mut a = sealer_ready();
        let frame = seal(&mut a, B);
        let m = Monitor::new(SWARM, &KEY);
        let mut out = [0u8; MAX_SEALED];
        let (env, plain) = m.open(&frame, salt(A), B_SALT, &mut out).unwrap();
        assert_eq!((env.from, env.to, env.counter, plain), (A, B, 0, &PLAIN[..]));
        assert_eq!(Envelope::parse(&frame), Some(env));
        let mut t = frame.clone();
        t[HEADER_LEN] ^= 1;
        assert_eq!(
            m.open(&t, salt(A), B_SALT, &mut out).map(|_| ()),
            Err(OpenError::BadTag)
        );
        assert_eq!(m.open(&frame, salt(A), 1, &mut out).map(|_| ()), Err(OpenError::BadTag));
        assert_eq!(m.open(&frame, 1, B_SALT, &mut out).map(|_| ()), Err(OpenError::BadTag));
        assert_eq!(
            Monitor::new(SWARM ^ 1, &KEY)
                .open(&frame, salt(A), B_SALT, &mut out)
                .map(|_| ()),
            Err(OpenError::WrongSwarm)
        );
        assert_eq!(
            Monitor::new(SWARM, &[0; 32])
                .open(&frame, salt(A), B_SALT, &mut out)
                .map(|_| ()),
            Err(OpenError::BadTag)
        );
        let notice = notice_for(&mut a, B, B_SALT);
        assert_eq!(
            m.open(&notice, salt(A), B_SALT, &mut out).map(|_| ()),
            Err(OpenError::Malformed)
        );
        assert_eq!(Envelope::parse(&PLAIN), None);
    }

    // ----- records -----

    #[test]
    fn test_record_roundtrip_golden_and_torn() {
        let mut buf = [0u8; SEALER_RECORD_LEN];
        let record = SealerRecord { reserved: 0x0102_0304 };
        assert_eq!(record.encode(&mut buf), Ok(SEALER_RECORD_LEN));
        // version, reserved LE, CRC-32/ISO-HDLC LE (zlib.crc32 of the first five bytes).
        assert_eq!(buf[..5], [0x01, 0x04, 0x03, 0x02, 0x01]);
        assert_eq!(buf[5..], codec::checksum(&buf[..5]).to_le_bytes());
        assert_eq!(SealerRecord::decode(&buf), Ok(record));
        for cut in 0..buf.len() {
            assert!(SealerRecord::decode(&buf[..cut]).is_err());
        }
        assert_eq!(record.encode(&mut [0u8; 3]), Err(wire::EncodeError::BufferTooSmall));
        // Fixed width: the extremes are as long as any record, and the constant is exact.
        for reserved in [0, u32::MAX] {
            assert_eq!(SealerRecord { reserved }.encode(&mut buf), Ok(SEALER_RECORD_LEN));
        }
        assert_eq!(SEALER_RECORD_LEN, 9);
        // A record followed by a stray byte is refused, not truncated.
        let mut long = [0u8; SEALER_RECORD_LEN + 1];
        long[..SEALER_RECORD_LEN].copy_from_slice(&buf);
        assert!(SealerRecord::decode(&long).is_err());
    }

    #[test]
    fn test_opener_gives_up_only_windows_without_a_floor() {
        // B holds one window; its roster is 0..4.
        let mut b: Opener<1> = Opener::new(SWARM, B, &KEY, 4);
        let (mut a, mut c) = (sealer_ready(), sealer_from(C, SealerRecord::FRESH));
        learn(&mut b, A, a.salt());
        // A's window has no floor yet: C's notice may take it.
        open(&mut b, C, &notice_for(&mut c, B, B_SALT)).unwrap();
        assert_eq!(
            (b.peers().collect::<std::vec::Vec<_>>(), b.counters().evicted),
            (vec![C], 1)
        );
        assert_eq!(b.peer_salt(A), NO_SALT, "A's salt is forgotten, and is learned again");
        open(&mut b, A, &notice_for(&mut a, B, B_SALT)).unwrap();
        let first = seal(&mut a, B);
        open(&mut b, A, &first).unwrap();
        // Now A's window holds a floor: C is refused until B rotates.
        let from_c = seal_for(&mut c, B, B_SALT);
        assert_eq!(open(&mut b, C, &from_c), Err(OpenError::TableFull));
        assert_eq!(
            open(&mut b, C, &notice_for(&mut c, B, B_SALT)),
            Err(OpenError::TableFull)
        );
        assert_eq!((b.counters().table_full, b.counters().evicted), (2, 2));
        assert_eq!(b.peers().collect::<std::vec::Vec<_>>(), vec![A], "the floor is kept");
        assert_eq!(open(&mut b, A, &first), Err(OpenError::Replayed));
        // A rotation kills every frame sealed for B's old salt, so the floor may go.
        let new_salt = B_SALT ^ 0x5555;
        b.rotated();
        assert_eq!(
            open_at(&mut b, C, &from_c, Some(new_salt)),
            Err(OpenError::BadTag),
            "sealed for the old salt"
        );
        assert_eq!(b.peers().collect::<std::vec::Vec<_>>(), vec![C]);
        // A's accepted frame never verifies again, window or not.
        assert_eq!(open_at(&mut b, A, &first, Some(new_salt)), Err(OpenError::BadTag));
        // Non-members never get a window.
        assert_eq!(b.admit(RobotId(4), false), Err(OpenError::UnknownSender));
        assert_eq!(b.admit(B, false), Err(OpenError::UnknownSender));
    }

    #[test]
    fn test_the_window_given_up_is_the_least_recently_used() {
        let mut b: Opener<2> = Opener::new(SWARM, B, &KEY, 5);
        let (mut a, mut d) = (sealer_ready(), sealer_from(RobotId(4), SealerRecord::FRESH));
        learn(&mut b, A, a.salt());
        learn(&mut b, C, salt(C));
        // A's notice makes A's window the most recently used: C's goes.
        open(&mut b, A, &notice_for(&mut a, B, B_SALT)).unwrap();
        open(&mut b, RobotId(4), &notice_for(&mut d, B, B_SALT)).unwrap();
        assert_eq!(b.peers().collect::<std::vec::Vec<_>>(), vec![A, RobotId(4)]);
    }

    /// A beacon of `body`, sealed by `s`.
    fn beacon_of(s: &mut Sealer, body: &[u8; BEACON_BODY_LEN]) -> std::vec::Vec<u8> {
        let mut buf = [0u8; MAX_SEALED];
        assert_eq!(s.seal_beacon(body, &mut buf), Ok(BEACON_LEN));
        buf[..BEACON_LEN].to_vec()
    }

    #[test]
    fn test_beacon_takes_only_a_free_window() {
        let mut b: Opener<1> = Opener::new(SWARM, B, &KEY, 4);
        let (mut a, mut c) = (sealer_ready(), sealer_from(C, SealerRecord::FRESH));
        let body = [3u8; BEACON_BODY_LEN];
        let beacon = |s: &mut Sealer| beacon_of(s, &body);
        assert_eq!(b.open_beacon(A, &beacon(&mut a)), Ok(body));
        assert_eq!(b.peer_salt(A), a.salt());
        // The table is full: C's beacon is still heard, but takes no window.
        assert_eq!(b.open_beacon(C, &beacon(&mut c)), Ok(body));
        assert_eq!(
            (b.peers().collect::<std::vec::Vec<_>>(), b.counters().evicted),
            (vec![A], 0)
        );
        assert_eq!(b.check_invariants(), Ok(()));
    }

    #[test]
    fn test_peek_beacon_only_where_opening_would_change_nothing_here() {
        let mut b: Opener<2> = Opener::new(SWARM, B, &KEY, 4);
        let (mut a, mut c) = (sealer_ready(), sealer_from(C, SealerRecord::FRESH));
        let body = [3u8; BEACON_BODY_LEN];
        let beacon = |s: &mut Sealer| beacon_of(s, &body);
        let from_a = beacon(&mut a);
        // No window for A and one free: opening would take it and learn A's salt.
        assert_eq!(b.peek_beacon(A, &from_a), None);
        // A window that knows no salt yet: opening would learn it.
        b.admit(A, false).unwrap();
        assert_eq!(b.peer_salt(A), NO_SALT);
        assert_eq!(b.peek_beacon(A, &from_a), None);
        assert_eq!(b.open_beacon(A, &from_a), Ok(body));
        // A's salt known: nothing left to learn, and the body is read unverified.
        assert_eq!(b.peek_beacon(A, &from_a), Some(body));
        let mut forged = from_a.clone();
        forged[BEACON_LEN - 1] ^= 1;
        assert_eq!(b.peek_beacon(A, &forged), Some(body));
        // C: no window, one free; then the table full, so none to take.
        let from_c = beacon(&mut c);
        assert_eq!(b.peek_beacon(C, &from_c), None);
        learn(&mut b, RobotId(0), 5);
        assert_eq!(b.peek_beacon(C, &from_c), Some(body));
        // What the header checks refuse is left to opening, which names it.
        assert_eq!(b.peek_beacon(C, &from_a), None, "sender mismatch");
        assert_eq!(b.peek_beacon(A, &from_a[..BEACON_LEN - 1]), None, "short");
        let mut other_swarm: Opener<2> = Opener::new(SWARM + 1, B, &KEY, 4);
        learn(&mut other_swarm, A, a.salt());
        assert_eq!(other_swarm.peek_beacon(A, &from_a), None, "wrong swarm");
        assert_eq!(b.check_invariants(), Ok(()));
    }

    #[test]
    fn test_errors_display_distinct_messages() {
        let seal_errors = [
            SealError::NeedPersist,
            SealError::Exhausted,
            SealError::TooLong,
            SealError::BufferTooSmall,
        ];
        let open_errors = [
            OpenError::Malformed,
            OpenError::WrongSwarm,
            OpenError::NotForMe,
            OpenError::SenderMismatch,
            OpenError::UnknownSender,
            OpenError::NotReady,
            OpenError::BadTag,
            OpenError::Replayed,
            OpenError::BufferTooSmall,
            OpenError::Rewound,
            OpenError::TableFull,
        ];
        // Distinct within each type (both have "output buffer too small").
        let seal: Vec<String> = seal_errors.iter().map(ToString::to_string).collect();
        let open: Vec<String> = open_errors.iter().map(ToString::to_string).collect();
        for texts in [&seal, &open] {
            let distinct: std::collections::BTreeSet<&String> = texts.iter().collect();
            assert_eq!(distinct.len(), texts.len(), "{texts:?}");
            assert!(texts.iter().all(|t| !t.is_empty()));
        }
    }

    #[test]
    fn test_sealer_restart_is_a_boot_from_the_record() {
        let mut a = sealer_ready();
        seal(&mut a, B);
        let record = a.record();
        a.restart(record, ent(A, record));
        assert_eq!(a.check_invariants(), Ok(()));
        assert!(!a.is_ready(), "nothing of the new epoch is durable yet");
        assert_eq!(a.counters(), &SealCounters::default());
        assert_eq!(
            persist_sealer(&mut a),
            Some(SealerRecord {
                reserved: 2 * EPOCH_LEN
            })
        );
        let mut fresh = sealer_from(A, record);
        assert_eq!(a.epoch(), Some(1));
        assert_eq!(seal(&mut a, B), seal(&mut fresh, B), "the same first counter");
    }

    #[test]
    fn test_sealer_token_not_the_latest_handed_out_is_stale() {
        let mut a = sealer_ready();
        // Half an epoch sealed (skipped, see the reserve-ahead test): the
        // next seal asks for the next epoch, as record version 2.
        a.next = EPOCH_LEN / 2;
        seal(&mut a, B);
        assert_eq!(
            a.record(),
            SealerRecord {
                reserved: 2 * EPOCH_LEN
            }
        );
        // Version 2 reported before it was handed out, then version 1 again.
        a.handle_persisted(2);
        a.handle_persisted(1);
        assert_eq!(a.counters().stale_persist_tokens, 2);
        assert_eq!(a.available(), EPOCH_LEN / 2 - 1, "nothing new is durable");
        assert_eq!(a.check_invariants(), Ok(()));
        assert_eq!(
            persist_sealer(&mut a),
            Some(SealerRecord {
                reserved: 2 * EPOCH_LEN
            })
        );
        assert_eq!(a.available(), EPOCH_LEN + EPOCH_LEN / 2 - 1);
    }

    #[test]
    fn test_debug_shows_the_state_never_the_key() {
        let key_bytes = format!("{:?}", KEY);
        let sealer = format!("{:?}", sealer_ready());
        assert!(
            sealer.starts_with("Sealer {") && sealer.contains("durable: 65536"),
            "{sealer}"
        );
        let opener = format!("{:?}", opener_ready());
        assert!(
            opener.starts_with("Opener {") && opener.contains("windows: ["),
            "{opener}"
        );
        // Each window with its peer's id among its fields (the link model reads them).
        assert_eq!(opener.matches("Window { floor: 0, peer_salt: ").count(), 2, "{opener}");
        for peer in [A, C] {
            let window = format!("id: {peer:?}, notice_due: false, noticed: false }}");
            assert!(opener.contains(&window), "{window} in {opener}");
        }
        let monitor = format!("{:?}", Monitor::new(SWARM, &KEY));
        assert_eq!(monitor, "Monitor { swarm: 23063 }");
        for text in [sealer, opener, monitor] {
            assert!(!text.contains(&key_bytes[1..key_bytes.len() - 1]), "{text}");
        }
    }

    #[test]
    fn test_opener_accepts_the_largest_frame_and_nothing_longer() {
        let mut a = sealer_ready();
        let mut b = opener_ready();
        let mut buf = [0u8; MAX_SEALED + 1];
        let plain = [0x55; MAX_PLAINTEXT];
        assert_eq!(a.seal(B, B_SALT, &plain, &mut buf), Ok(MAX_SEALED));
        assert_eq!(open(&mut b, A, &buf[..MAX_SEALED]), Ok(plain.to_vec()));
        assert_eq!(open(&mut b, A, &buf), Err(OpenError::Malformed), "one byte more");
    }

    #[test]
    fn test_envelope_and_notice_are_told_by_version_and_length() {
        let mut a = sealer_ready();
        let mut buf = [0u8; MAX_SEALED + 1];
        let n = a.seal(B, B_SALT, &[], &mut buf).unwrap();
        assert!(!is_notice(&buf[..n]), "an empty data frame is no notice");
        let env = Envelope::parse(&buf[..n]);
        let expected = Envelope {
            swarm: SWARM,
            from: A,
            to: B,
            counter: 0,
            notice: false,
            beacon: false,
        };
        assert_eq!(env, Some(expected), "the shortest envelope");
        assert_eq!(Envelope::parse(&buf[..n - 1]), None, "shorter than an empty envelope");
        let m = a.seal(B, B_SALT, &[0x55; MAX_PLAINTEXT], &mut buf).unwrap();
        assert!(!is_notice(&buf[..m]));
        assert_eq!(Envelope::parse(&buf[..m]).map(|e| e.counter), Some(1), "the longest");
        assert_eq!(Envelope::parse(&buf[..m + 1]), None, "longer than the largest frame");
        let k = a.seal_notice(B, B_SALT, &mut buf).unwrap();
        assert!(is_notice(&buf[..k]));
        assert_eq!(
            Envelope::parse(&buf[..k]).map(|e| (e.counter, e.notice)),
            Some((2, true))
        );
        assert_eq!(Envelope::parse(&buf[..k - 1]), None, "a notice has one length");
        assert!(!is_notice(&buf[..k - 1]));
        let mut b = opener_ready();
        assert_eq!(open(&mut b, A, &buf[..k + 1]), Err(OpenError::Malformed));
    }

    /// A frame in A's name to B that no key sealed.
    fn forged_from_a() -> [u8; 40] {
        let mut forged = [0xA1u8; 40];
        forged[1..3].copy_from_slice(&SWARM.to_le_bytes());
        forged[3..5].copy_from_slice(&A.0.to_le_bytes());
        forged[5..7].copy_from_slice(&B.0.to_le_bytes());
        forged
    }

    #[test]
    fn test_opener_reset_forgets_every_window() {
        let mut a = sealer_from(
            A,
            SealerRecord {
                reserved: 2 * EPOCH_LEN,
            },
        );
        let mut b = opener_ready();
        learn(&mut b, A, a.salt());
        open(&mut b, A, &seal(&mut a, B)).unwrap();
        assert_eq!(open(&mut b, A, &forged_from_a()), Err(OpenError::BadTag));
        assert_eq!(b.take_notice(Instant::from_micros(7_000)), Some(A));
        assert_eq!(open(&mut b, A, &forged_from_a()), Err(OpenError::BadTag));
        b.reset();
        assert_eq!(b.check_invariants(), Ok(()));
        assert_eq!(state(&b), [], "no window survives a reset");
        assert_eq!(b.counters(), &AuthCounters::default());
        assert_eq!(
            b.take_notice(Instant::from_micros(8_000)),
            None,
            "no notice due after a reset"
        );
    }

    #[test]
    fn test_forged_notice_teaches_nothing_and_earns_no_notice() {
        let mut a = sealer_ready();
        let mut b = opener_ready();
        let mut forged = notice_for(&mut a, B, 0x1234);
        forged[HEADER_LEN] ^= 1; // another salt of A
        let before = state(&b);
        assert_eq!(open(&mut b, A, &forged), Err(OpenError::BadTag));
        assert_eq!(state(&b), before);
        assert_eq!(b.take_notice(Instant::ZERO), None);
    }

    // ----- invariants: each one can break, and says which -----

    #[test]
    fn test_sealer_invariants_hold_through_boot_persist_and_reboot() {
        let mut a = Sealer::new(SWARM, A, &KEY, SealerRecord { reserved: 5 }, 1);
        assert_eq!(a.check_invariants(), Ok(()), "booted, nothing durable");
        persist_sealer(&mut a).unwrap();
        a.restart(SealerRecord { reserved: u32::MAX - 3 }, 2);
        assert_eq!(a.check_invariants(), Ok(()), "booted into the saturated end");
        persist_sealer(&mut a);
    }

    #[test]
    fn test_sealer_next_beyond_durable_breaks_order() {
        let mut a = sealer_ready();
        a.next = a.durable + 1;
        assert_eq!(a.check_invariants(), Err(InvariantError::SealerOrder));
    }

    #[test]
    fn test_sealer_durable_beyond_wanted_breaks_order() {
        let mut a = sealer_ready();
        a.wanted = 0;
        assert_eq!(a.check_invariants(), Err(InvariantError::SealerOrder));
    }

    #[test]
    fn test_sealer_reservation_two_epochs_ahead_is_refused() {
        let mut a = sealer_ready();
        a.wanted = a.durable + 2 * EPOCH_LEN;
        assert_eq!(a.check_invariants(), Err(InvariantError::SealerReservation));
        // One ahead is the pending request of `reserve_more`.
        a.wanted = a.durable + EPOCH_LEN;
        assert_eq!(a.check_invariants(), Ok(()));
    }

    #[test]
    fn test_sealer_unaligned_reservation_is_refused() {
        let mut a = sealer_ready();
        a.durable += 1;
        a.wanted = a.durable;
        assert_eq!(a.check_invariants(), Err(InvariantError::SealerAlignment));
        let mut a = sealer_ready();
        a.wanted = a.durable + 1;
        assert_eq!(a.check_invariants(), Err(InvariantError::SealerReservation));
        // Unaligned below the saturated end, one epoch short of it.
        let mut a = sealer_ready();
        a.durable = u32::MAX - 7;
        a.wanted = u32::MAX;
        a.next = a.durable;
        assert_eq!(a.check_invariants(), Err(InvariantError::SealerAlignment));
    }

    #[test]
    fn test_sealer_surplus_of_an_epoch_and_a_half_is_refused() {
        let mut a = sealer_ready();
        a.durable = 2 * EPOCH_LEN;
        a.wanted = a.durable;
        a.next = a.durable - (EPOCH_LEN + EPOCH_LEN / 2);
        assert_eq!(a.check_invariants(), Err(InvariantError::SealerSurplus));
        // The most a prompt host ever leaves unused (see `seal`).
        a.next += 1;
        assert_eq!(a.check_invariants(), Ok(()));
    }

    #[test]
    fn test_sealer_two_records_pending_breaks_persist_order() {
        let mut a = sealer_ready();
        a.version += 2;
        assert_eq!(a.check_invariants(), Err(InvariantError::SealerPersistOrder));
        a.version -= 1;
        assert_eq!(a.check_invariants(), Ok(()), "one record pending");
    }

    #[test]
    fn test_opener_invariants_hold_after_accepting_and_notices() {
        let mut a = sealer_from(
            A,
            SealerRecord {
                reserved: 3 * EPOCH_LEN,
            },
        );
        let mut b = opener_ready();
        open(&mut b, A, &notice_for(&mut a, B, 7)).unwrap();
        assert_eq!(b.peer_salt(A), a.salt());
        open(&mut b, A, &seal(&mut a, B)).unwrap();
        assert_eq!(open(&mut b, C, &seal(&mut a, B)), Err(OpenError::SenderMismatch));
        b.take_notice(Instant::from_micros(7_000));
        assert_eq!(b.check_invariants(), Ok(()));
    }

    #[test]
    fn test_opener_window_floor_without_its_salt_is_refused() {
        let mut b = opener_ready();
        b.windows[0].floor_salt = 1;
        assert_eq!(
            b.check_invariants(),
            Err(InvariantError::WindowSalt),
            "nothing accepted yet"
        );
        b.windows[0].floor = 1;
        assert_eq!(b.check_invariants(), Ok(()), "counter 0 was accepted under salt 1");
        b.windows[0].floor_salt = NO_SALT;
        assert_eq!(b.check_invariants(), Err(InvariantError::WindowSalt));
    }

    #[test]
    fn test_sealer_salt_not_the_boots_is_refused() {
        let mut a = sealer_ready();
        a.salt ^= 1;
        assert_eq!(a.check_invariants(), Err(InvariantError::SealerSalt));
        a.salt = NO_SALT;
        assert_eq!(a.check_invariants(), Err(InvariantError::SealerSalt));
    }

    #[test]
    fn test_opener_notice_time_without_a_notice_is_refused() {
        let mut b = opener_ready();
        b.windows[1].notice_at_ms = 3;
        assert_eq!(b.check_invariants(), Err(InvariantError::NoticeClock));
        b.windows[1].noticed = true;
        assert_eq!(b.check_invariants(), Ok(()));
        // A notice due that take_notice would skip.
        b.windows[0].notice_due = true;
        assert_eq!(b.check_invariants(), Err(InvariantError::NoticeClock));
        b.maybe_due = true;
        assert_eq!(b.check_invariants(), Ok(()));
        assert_eq!(b.take_notice(Instant::from_micros(1_000_000)), Some(A));
        assert_eq!(
            (b.take_notice(Instant::from_micros(2_000_000)), b.maybe_due),
            (None, false),
            "no scan once none is due"
        );
    }

    #[test]
    fn test_a_salt_flag_that_disagrees_with_its_window_is_an_invariant_breach() {
        let mut o = opener_ready();
        assert_eq!(o.check_invariants(), Ok(()));
        assert_eq!(o.salted.as_slice(), [true, true]);
        o.salted[1] = false;
        assert_eq!(o.check_invariants(), Err(InvariantError::SaltFlag));
        let mut fresh: Opener<2> = Opener::new(SWARM, B, &KEY, 4);
        fresh.admit(A, false).unwrap();
        assert_eq!(fresh.check_invariants(), Ok(()), "a window without a salt");
        fresh.salted[0] = true;
        assert_eq!(fresh.check_invariants(), Err(InvariantError::SaltFlag));
        fresh.salted.pop();
        assert_eq!(
            fresh.check_invariants(),
            Err(InvariantError::SaltFlag),
            "a window without a flag"
        );
    }

    #[test]
    fn test_opener_duplicate_unsorted_foreign_or_own_window_is_refused() {
        let twice = |ids: [RobotId; 2]| {
            let mut o: Opener<2> = Opener::new(SWARM, B, &KEY, 4);
            for id in ids {
                o.ids.push(id).unwrap();
                o.windows.push(Window::empty()).unwrap();
                o.salted.push(false).unwrap();
            }
            o.check_invariants()
        };
        assert_eq!(twice([A, C]), Ok(()));
        assert_eq!(twice([A, A]), Err(InvariantError::DuplicateWindow));
        let mut lone: Opener<2> = Opener::new(SWARM, B, &KEY, 4);
        lone.ids.push(A).unwrap();
        assert_eq!(
            lone.check_invariants(),
            Err(InvariantError::DuplicateWindow),
            "an id without its window"
        );
        assert_eq!(twice([C, A]), Err(InvariantError::DuplicateWindow), "unsorted");
        assert_eq!(twice([A, B]), Err(InvariantError::DuplicateWindow), "its own");
        assert_eq!(
            twice([A, RobotId(4)]),
            Err(InvariantError::DuplicateWindow),
            "not a member"
        );
    }

    #[test]
    fn test_salts_of_entropies_one_bit_apart_differ() {
        // The fold (XOR of the halves) and fmix32 are bijections, so two
        // boots whose RNGs differ in one bit never share a salt. The bases set
        // bits in both halves of the entropy and in both 16-bit halves of
        // the fold, where an OR in place of an XOR would lose the flipped bit.
        for base in [
            0u64,
            u64::MAX,
            0x0000_0000_FFFF_0000,
            0xFFFF_FFFF_0000_0000,
            0x0123_4567_89AB_CDEF,
        ] {
            for bit in 0..64 {
                assert_ne!(
                    salt_of(base, 0),
                    salt_of(base ^ (1 << bit), 0),
                    "entropy {base:#x}, bit {bit}"
                );
            }
        }
    }

    #[test]
    fn test_opener_frame_shorter_than_an_empty_envelope_is_malformed_and_takes_no_window() {
        let mut a = sealer_ready();
        let mut b: Opener<2> = Opener::new(SWARM, B, &KEY, 4);
        let mut buf = [0u8; MAX_SEALED];
        let n = a.seal(B, B_SALT, &[], &mut buf).unwrap();
        assert_eq!(n, OVERHEAD);
        // Its header is whole and names a member: it is refused on its
        // length, before a window is given (which may push out a peer's).
        assert_eq!(open(&mut b, A, &buf[..n - 1]), Err(OpenError::Malformed));
        assert_eq!(b.peers().count(), 0);
        // The empty envelope itself is a data frame (an empty plaintext).
        learn(&mut b, A, a.salt());
        assert_eq!(open(&mut b, A, &buf[..n]), Ok(vec![]));
        assert_eq!(b.floor(A), Some(1));
    }

    #[test]
    fn test_beacon_is_told_by_version_and_length() {
        let mut a = sealer_ready();
        let mut buf = [0u8; MAX_SEALED];
        let n = a.seal_beacon(&[7; BEACON_BODY_LEN], &mut buf).unwrap();
        let beacon = buf[..n].to_vec();
        assert!(is_beacon(&beacon));
        assert_eq!(Envelope::parse(&beacon).map(|e| e.beacon), Some(true));
        // A beacon has one length: a byte short or long is none, although a
        // data frame may be that long.
        let mut long = beacon.clone();
        long.push(0);
        for other in [&beacon[..n - 1], &long[..]] {
            assert!(!is_beacon(other), "{} bytes", other.len());
            assert_eq!(Envelope::parse(other), None, "{} bytes", other.len());
        }
        // A data frame exactly as long as a beacon is not one.
        let m = a.seal(B, B_SALT, &[0x55; BEACON_LEN - OVERHEAD], &mut buf).unwrap();
        assert_eq!(m, BEACON_LEN);
        assert!(!is_beacon(&buf[..m]));
        assert_eq!(Envelope::parse(&buf[..m]).map(|e| e.beacon), Some(false));
    }

    proptest! {
        #[test]
        fn prop_open_arbitrary_bytes_never_panics_nor_accepts(
            bytes in proptest::collection::vec(any::<u8>(), 0..80),
            from in 0u16..5,
            salt in proptest::option::of(prop_oneof![Just(B_SALT), any::<u32>()]),
        ) {
            let mut b = opener_ready();
            let before = state(&b);
            prop_assert!(open_at(&mut b, RobotId(from), &bytes, salt).is_err());
            prop_assert_eq!(state(&b), before);
        }

        #[test]
        fn prop_any_bit_flip_is_rejected(bit in any::<usize>()) {
            let mut a = sealer_ready();
            let mut b = opener_ready();
            let mut frame = seal(&mut a, B);
            let bit = bit % (frame.len() * 8);
            frame[bit / 8] ^= 1 << (bit % 8);
            prop_assert!(open(&mut b, A, &frame).is_err());
        }

        #[test]
        fn prop_record_decode_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..40)) {
            let _ = SealerRecord::decode(&bytes);
        }
    }
}
