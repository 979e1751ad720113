//! Authenticated frames: Section 9's exchange must stay atomic and isolated
//! when the radio is shared with someone who does not follow the protocol.
//!
//! The CRC of [`crate::wire`] catches noise, not intent: anyone with a radio
//! can forge a `Decision { commit: true }` and hand a robot a goal another
//! robot owns, or replay a real one. This module wraps every plaintext frame
//! of [`crate::wire`] in an AEAD envelope, so [`crate::swap::Swap`] is
//! unchanged and only ever sees frames a swarm member sent, each once, in the
//! order it was sent:
//!
//! ```text
//! [AUTH_VERSION] [swarm u16] [from u16] [to u16] [counter u32]   header, all LE (associated data)
//! [ChaCha20 of the plaintext wire frame]                           ≤ wire::MAX_FRAME_USED bytes
//! [Poly1305 tag, 16 bytes]
//! ```
//!
//! ChaCha20-Poly1305 (RFC 8439) under a per-swarm 32-byte key from the
//! robot's configuration (never compiled into the firmware). The header is
//! authenticated but not encrypted, so a receiver drops frames of another
//! swarm or for another robot without any cryptography.
//!
//! # Nonces never repeat
//!
//! The 96-bit nonce is `swarm ‖ from ‖ counter ‖ 0u32`, so it is unique for
//! as long as no sender ever uses a counter twice, not even across reboots
//! (a repeated ChaCha20-Poly1305 nonce leaks the XOR of two plaintexts and
//! lets the Poly1305 key be recovered). [`Sealer`] makes that structural, as
//! `Swap` does for its records: it uses only counters below a *reservation*
//! that the host has reported durable, hands out the next reservation
//! ([`Sealer::poll_persist`]) half a block before the current one runs out,
//! and boots from the persisted reservation, abandoning whatever of the
//! block was left. A reboot therefore costs at most [`SEAL_BLOCK`] counters
//! and never reuses one; one flash write covers [`SEAL_BLOCK`] frames.
//!
//! # Replays never succeed
//!
//! [`Opener`] keeps, per known peer, the lowest counter it may still accept
//! (`floor`, one above the highest accepted) and accepts a frame only if its
//! counter is at least `floor`: each frame at most once, and a sender's
//! frames only in the order they were sent (a frame overtaken by a later one
//! is dropped, and `Swap` retransmits). `Swap` no longer *needs* that order
//! for safety: the model checker (tests/model.rs) once found that over a
//! radio that duplicates and reorders without bound a participant that
//! reboots prepares a finished exchange again from a late Propose and applies
//! its late commit again; outcomes are now bound to the preparation's nonce,
//! and the checker finds no counterexample over either radio. Per-sender
//! order remains a second line of defence, and the authentication itself is
//! what stops forged frames.
//!
//! Across a reboot of the receiver the floor must not fall. Persisting it on
//! every frame would cost a flash write per frame, so instead the opener
//! persists a *mark* per peer: it accepts only counters below the durable
//! mark, raises the mark lazily by [`OPEN_MARGIN`] when the floor comes
//! within half of it, and boots with floor = mark. No accepted counter is
//! ever at or above the durable mark, so none is accepted again after a
//! reboot. The bounded liveness cost: after a reboot, a peer's next
//! frames are rejected until its counter passes the old mark, at most
//! [`OPEN_MARGIN`] frames of that peer's traffic (to anyone); and a frame at
//! or above the durable mark (a peer that skipped ahead, e.g. after its own
//! reboots) is rejected once ([`OpenError::NeedPersist`]) while the mark is
//! raised past it, so the peer's next retransmission is accepted. The
//! floor and the mark are raised only by frames whose tag verified, so no
//! outsider can move them.
//!
//! # What the key does not give
//!
//! The key is the swarm's, not the robot's: it proves membership. A member
//! that is itself compromised can impersonate any other member; per-robot
//! keys (or signatures) would be needed against that. Frames are also
//! encrypted, which costs nothing extra with this AEAD.
//!
//! # Call order
//!
//! Boot both halves from the records last read back from flash
//! ([`SealerRecord::FRESH`] and [`OpenerRecord::new`] on first boot). Then,
//! after every call: drain `poll_persist` of both, write, and report with
//! `handle_persisted`; before draining `Swap::poll_transmit`, check
//! [`Sealer::is_ready`] (a frame whose `seal` returns `NeedPersist` is lost,
//! and `Swap` retransmits it); pass every received frame through
//! [`Opener::open`] and only its plaintext to `Swap::handle`.
//!
//! ```
//! use protocol::auth::{Opener, OpenerRecord, Sealer, SealerRecord, MAX_SEALED};
//! use protocol::RobotId;
//! // A test key. Real keys come from each robot's configuration.
//! let key = [7u8; 32];
//! let mut sealer = Sealer::new(9, RobotId(1), &key, SealerRecord::FRESH);
//! let (token, record) = sealer.poll_persist().unwrap();
//! // ... write `record` to flash, then:
//! sealer.handle_persisted(token);
//! let mut frame = [0u8; MAX_SEALED];
//! let len = sealer.seal(RobotId(2), b"plaintext wire frame", &mut frame).unwrap();
//!
//! let mut opener: Opener<4> = Opener::new(9, RobotId(2), &key, OpenerRecord::new([RobotId(1)]).unwrap());
//! let (token, _record) = opener.poll_persist().unwrap();
//! opener.handle_persisted(token);
//! let mut out = [0u8; MAX_SEALED];
//! assert_eq!(opener.open(RobotId(1), &frame[..len], &mut out).unwrap(), b"plaintext wire frame");
//! // The same frame again is a replay.
//! assert!(opener.open(RobotId(1), &frame[..len], &mut out).is_err());
//! ```

use crate::codec;
use crate::ids::RobotId;
use crate::wire;
use chacha20poly1305::aead::AeadInPlace;
use chacha20poly1305::{ChaCha20Poly1305, Key, KeyInit, Nonce, Tag};
use core::fmt;

/// First byte of an authenticated frame; differs from
/// [`wire::PROTOCOL_VERSION`], so the two kinds cannot be mistaken.
pub const AUTH_VERSION: u8 = 0xA1;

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

// Authenticated frames still fit the radio's 64-byte frame.
const _: () = assert!(MAX_SEALED <= wire::MAX_FRAME);

/// Counters reserved by one write of the sealer's record.
pub const SEAL_BLOCK: u32 = 64;

/// How far above a peer's floor the opener's durable mark is raised.
pub const OPEN_MARGIN: u32 = 8;

/// First byte of an encoded [`SealerRecord`].
pub const SEALER_RECORD_VERSION: u8 = 1;

/// Bytes of an encoded [`SealerRecord`].
pub const SEALER_RECORD_LEN: usize = codec::VERSION_LEN + 4 + codec::CHECKSUM_LEN;

/// First byte of an encoded [`OpenerRecord`].
pub const OPENER_RECORD_VERSION: u8 = 1;

/// Bytes of one peer in an encoded [`OpenerRecord`]: id, mark.
const PEER_MARK_LEN: usize = 2 + 4;

// ----- durable records -----

/// What the sealer keeps in flash: the end of its counter reservation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SealerRecord {
    /// Every counter below this may have been used; a boot starts here.
    pub reserved: u32,
}

impl SealerRecord {
    /// A robot that never sealed a frame.
    pub const FRESH: SealerRecord = SealerRecord { reserved: 0 };

    /// `[SEALER_RECORD_VERSION] [reserved u32 LE] [CRC-32 LE]` into `buf`
    /// (use a `[u8; SEALER_RECORD_LEN]`); returns the length.
    pub fn encode(&self, buf: &mut [u8]) -> Result<usize, wire::EncodeError> {
        let out = buf
            .get_mut(..SEALER_RECORD_LEN)
            .ok_or(wire::EncodeError::BufferTooSmall)?;
        let mut w = Writer::new(out);
        w.put(&[SEALER_RECORD_VERSION]);
        w.put(&self.reserved.to_le_bytes());
        w.finish_with_checksum()
    }

    /// Decodes a record written by [`SealerRecord::encode`]. Never panics.
    pub fn decode(bytes: &[u8]) -> Result<Self, wire::DecodeError> {
        let mut r = Reader::checked(SEALER_RECORD_VERSION, bytes, SEALER_RECORD_LEN)?;
        let reserved = r.u32()?;
        r.end()?;
        Ok(SealerRecord { reserved })
    }
}

/// One peer's durable mark: the opener never accepts a counter at or above
/// it, and a boot sets the peer's floor to it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PeerMark {
    /// The peer.
    pub id: RobotId,
    /// Exclusive upper bound of the counters accepted before the next write.
    pub mark: u32,
}

/// What the opener keeps in flash: the peers it knows, and their marks. At
/// most `PEERS` of them (a capacity; the roster itself comes from
/// configuration at boot).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OpenerRecord<const PEERS: usize> {
    /// The swarm's other members, from configuration; never changes.
    pub peers: heapless::Vec<PeerMark, PEERS>,
}

/// More peers than an [`OpenerRecord`]'s capacity.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TooManyPeers;

impl fmt::Display for TooManyPeers {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("more peers than the opener's capacity")
    }
}

impl core::error::Error for TooManyPeers {}

impl<const PEERS: usize> OpenerRecord<PEERS> {
    /// Largest encoding (a full roster): version, peer count, peers, CRC.
    pub const LEN: usize = codec::VERSION_LEN + 2 + PEERS * PEER_MARK_LEN + codec::CHECKSUM_LEN;

    /// The record of a robot that never opened a frame, knowing `peers`.
    pub fn new(peers: impl IntoIterator<Item = RobotId>) -> Result<Self, TooManyPeers> {
        let mut v = heapless::Vec::new();
        for id in peers {
            v.push(PeerMark { id, mark: 0 }).map_err(|_| TooManyPeers)?;
        }
        Ok(OpenerRecord { peers: v })
    }

    /// Bytes of this record's encoding (at most [`Self::LEN`]).
    pub fn encoded_len(&self) -> usize {
        Self::len_for(self.peers.len())
    }

    fn len_for(count: usize) -> usize {
        codec::VERSION_LEN + 2 + count * PEER_MARK_LEN + codec::CHECKSUM_LEN
    }

    /// `[OPENER_RECORD_VERSION] [count u16 LE] [(id u16, mark u32) LE ...] [CRC-32 LE]`
    /// into `buf` (use a `[u8; Self::LEN]`); returns the length.
    pub fn encode(&self, buf: &mut [u8]) -> Result<usize, wire::EncodeError> {
        let out = buf
            .get_mut(..self.encoded_len())
            .ok_or(wire::EncodeError::BufferTooSmall)?;
        let mut w = Writer::new(out);
        self.emit(&mut |bytes| w.put(bytes))?;
        if w.at == w.buf.len() {
            Ok(w.at)
        } else {
            Err(wire::EncodeError::BufferTooSmall)
        }
    }

    /// Hands the bytes of [`encode`](Self::encode) to `out` piece by piece,
    /// checksum last, without a buffer of [`Self::LEN`] bytes (a const
    /// generic length cannot size an array in generic code).
    pub fn emit(&self, out: &mut impl FnMut(&[u8])) -> Result<(), wire::EncodeError> {
        let count = u16::try_from(self.peers.len()).map_err(|_| wire::EncodeError::BufferTooSmall)?;
        let mut crc = codec::checksum_digest();
        let mut put = |bytes: &[u8]| {
            crc.update(bytes);
            out(bytes);
        };
        put(&[OPENER_RECORD_VERSION]);
        put(&count.to_le_bytes());
        for peer in &self.peers {
            put(&peer.id.0.to_le_bytes());
            put(&peer.mark.to_le_bytes());
        }
        out(&crc.finalize().to_le_bytes());
        Ok(())
    }

    /// Decodes a record written by [`OpenerRecord::encode`] of at most
    /// `PEERS` peers. Never panics.
    pub fn decode(bytes: &[u8]) -> Result<Self, wire::DecodeError> {
        let count_bytes = bytes.get(1..3).ok_or(wire::DecodeError::TooShort)?;
        let count = usize::from(u16::from_le_bytes([count_bytes[0], count_bytes[1]]));
        if count > PEERS {
            return Err(wire::DecodeError::Malformed);
        }
        let mut r = Reader::checked(OPENER_RECORD_VERSION, bytes, Self::len_for(count))?;
        if usize::from(r.u16()?) != count {
            return Err(wire::DecodeError::Malformed);
        }
        let mut peers = heapless::Vec::new();
        for _ in 0..count {
            let id = RobotId(r.u16()?);
            let mark = r.u32()?;
            peers
                .push(PeerMark { id, mark })
                .map_err(|_| wire::DecodeError::Malformed)?;
        }
        r.end()?;
        Ok(OpenerRecord { peers })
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
/// [`AuthCounters`]; a rejection changes nothing else.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OpenError {
    /// Shorter than an empty envelope, longer than [`MAX_SEALED`], or not [`AUTH_VERSION`].
    Malformed,
    /// Sealed for another swarm.
    WrongSwarm,
    /// Addressed to another robot.
    NotForMe,
    /// The header's sender is not the link-layer sender.
    SenderMismatch,
    /// The sender is not a known member.
    UnknownSender,
    /// The tag does not verify: forged, or tampered with in flight. (The two
    /// cannot be told apart without the key; that is the point of the tag.)
    BadTag,
    /// Authentic, but its counter is below the sender's floor: a replay, a
    /// duplicate, or a frame overtaken by a later one.
    Replayed,
    /// Authentic and new, but at or above the durable mark: persist the
    /// record from [`Opener::poll_persist`]; the sender's retransmission
    /// will then be accepted.
    NeedPersist,
    /// `out` is shorter than the plaintext.
    BufferTooSmall,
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
            OpenError::BadTag => "forged or tampered frame",
            OpenError::Replayed => "replayed or overtaken frame",
            OpenError::NeedPersist => "counter above the durable mark: persist the opener record",
            OpenError::BufferTooSmall => "output buffer too small",
        })
    }
}

impl core::error::Error for SealError {}
impl core::error::Error for OpenError {}

/// Diagnostics of an [`Opener`], one counter per outcome. Every counter saturates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct AuthCounters {
    /// Frames accepted.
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
    /// [`OpenError::BadTag`]: forged or tampered.
    pub bad_tag: u32,
    /// [`OpenError::Replayed`].
    pub replayed: u32,
    /// [`OpenError::NeedPersist`].
    pub need_persist: u32,
    /// [`OpenError::BufferTooSmall`].
    pub buffer_too_small: u32,
    /// `handle_persisted` tokens that were not the latest record's.
    pub stale_persist_tokens: u32,
}

/// Diagnostics of a [`Sealer`]. Every counter saturates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SealCounters {
    /// Frames sealed.
    pub sealed: u32,
    /// `seal` calls refused with [`SealError::NeedPersist`].
    pub need_persist: u32,
    /// `handle_persisted` tokens that were not the latest record's.
    pub stale_persist_tokens: u32,
}

// ----- sealer -----

/// The sending half: seals plaintext frames under per-sender counters that
/// never repeat (see the module documentation for why and how).
///
/// * **Getters:** [`is_ready`](Self::is_ready), [`available`](Self::available),
///   [`record`](Self::record), [`counters`](Self::counters).
/// * **Input:** [`handle_persisted`](Self::handle_persisted).
/// * **Command:** [`seal`](Self::seal).
/// * **Output:** [`poll_persist`](Self::poll_persist).
#[derive(Clone)]
pub struct Sealer {
    swarm: u16,
    me: RobotId,
    cipher: ChaCha20Poly1305,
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
    /// time). Every counter below `record.reserved` may have been used before
    /// the reboot, so none is usable until a new reservation is durable: the
    /// first `poll_persist` hands one out at once.
    pub fn new(swarm: u16, me: RobotId, key: &[u8; 32], record: SealerRecord) -> Self {
        let start = record.reserved;
        Sealer {
            swarm,
            me,
            cipher: ChaCha20Poly1305::new(&Key::from(*key)),
            next: start,
            durable: start,
            wanted: start.saturating_add(SEAL_BLOCK),
            version: 1,
            handed_out: 0,
            counters: SealCounters::default(),
        }
    }

    /// A counter is durable: [`seal`](Self::seal) will succeed (buffers permitting).
    pub fn is_ready(&self) -> bool {
        self.next < self.durable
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

    /// Seals `plaintext` (a [`wire`] frame) for `to` into `out` (use a
    /// `[u8; MAX_SEALED]`); returns the frame's length. Uses one counter,
    /// only on success.
    pub fn seal(&mut self, to: RobotId, plaintext: &[u8], out: &mut [u8]) -> Result<usize, SealError> {
        if plaintext.len() > MAX_PLAINTEXT {
            return Err(SealError::TooLong);
        }
        let len = OVERHEAD + plaintext.len();
        let frame = out.get_mut(..len).ok_or(SealError::BufferTooSmall)?;
        if !self.is_ready() {
            if self.durable == u32::MAX {
                return Err(SealError::Exhausted);
            }
            bump(&mut self.counters.need_persist);
            self.reserve_more();
            return Err(SealError::NeedPersist);
        }
        let counter = self.next;
        let header = Header {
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
        let tag = self
            .cipher
            .encrypt_in_place_detached(&nonce(self.swarm, self.me, counter), &header, body)
            .map_err(|_| SealError::TooLong)?;
        tag_slot.copy_from_slice(tag.as_slice());
        // The counter is spent only now that the frame exists.
        self.next = counter.saturating_add(1);
        bump(&mut self.counters.sealed);
        if self.available() < SEAL_BLOCK / 2 {
            // Lazily ahead: the next block is durable before this one ends.
            self.reserve_more();
        }
        Ok(len)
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
        // One block beyond what is durable; asked once until it is.
        if self.wanted == self.durable {
            self.wanted = self.durable.saturating_add(SEAL_BLOCK);
            self.version = self.version.wrapping_add(1);
        }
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
            .field("counters", &self.counters)
            .finish()
    }
}

// ----- opener -----

/// One peer's acceptance state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Window {
    id: RobotId,
    /// The lowest counter still acceptable: one above the highest accepted,
    /// or the durable mark at boot.
    floor: u32,
    /// Counters at or above this are not accepted: the durable mark.
    durable: u32,
    /// The mark last asked for (`>= durable`).
    wanted: u32,
}

/// The receiving half: accepts only authentic frames of this swarm, for this
/// robot, from a known member, each once and in its sender's order, across
/// reboots (see the module documentation).
///
/// * **Getters:** [`record`](Self::record), [`floor`](Self::floor), [`counters`](Self::counters).
/// * **Input:** [`open`](Self::open), [`handle_persisted`](Self::handle_persisted).
/// * **Output:** [`poll_persist`](Self::poll_persist).
#[derive(Clone)]
pub struct Opener<const PEERS: usize> {
    swarm: u16,
    me: RobotId,
    cipher: ChaCha20Poly1305,
    windows: heapless::Vec<Window, PEERS>,
    /// Bumped on every change of a `wanted` mark.
    version: u32,
    /// Latest version handed out by `poll_persist`.
    handed_out: u32,
    counters: AuthCounters,
}

impl<const PEERS: usize> Opener<PEERS> {
    /// Boots from the durable `record`: each peer's floor is its mark, so no
    /// frame accepted before the reboot is accepted again. Marks one margin
    /// higher are handed out by the first `poll_persist`.
    pub fn new(swarm: u16, me: RobotId, key: &[u8; 32], record: OpenerRecord<PEERS>) -> Self {
        Opener {
            swarm,
            me,
            cipher: ChaCha20Poly1305::new(&Key::from(*key)),
            windows: record
                .peers
                .iter()
                .map(|p| Window {
                    id: p.id,
                    floor: p.mark,
                    durable: p.mark,
                    wanted: p.mark.saturating_add(OPEN_MARGIN),
                })
                .collect(),
            version: 1,
            handed_out: 0,
            counters: AuthCounters::default(),
        }
    }

    /// The latest record: durable, or about to be handed out.
    pub fn record(&self) -> OpenerRecord<PEERS> {
        OpenerRecord {
            peers: self
                .windows
                .iter()
                .map(|w| PeerMark {
                    id: w.id,
                    mark: w.wanted,
                })
                .collect(),
        }
    }

    /// The lowest counter of `peer` that may still be accepted; `None` for an unknown peer.
    pub fn floor(&self, peer: RobotId) -> Option<u32> {
        self.windows.iter().find(|w| w.id == peer).map(|w| w.floor)
    }

    /// Diagnostics.
    pub fn counters(&self) -> &AuthCounters {
        &self.counters
    }

    /// The host reports that the record handed out with `token` is durable.
    /// An older token is counted and ignored.
    pub fn handle_persisted(&mut self, token: u32) {
        if token == self.version && token == self.handed_out {
            for w in self.windows.iter_mut() {
                w.durable = w.wanted;
            }
        } else {
            bump(&mut self.counters.stale_persist_tokens);
        }
    }

    /// The marks to persist, if they changed since the last call, with the
    /// token for [`handle_persisted`](Self::handle_persisted).
    pub fn poll_persist(&mut self) -> Option<(u32, OpenerRecord<PEERS>)> {
        if self.handed_out == self.version {
            return None;
        }
        self.handed_out = self.version;
        Some((self.version, self.record()))
    }

    /// Checks and decrypts one received frame; `from` is the link-layer
    /// sender. Returns the plaintext wire frame, written into `out`, for
    /// `Swap::handle`. Checks run cheapest first, and the window moves only
    /// after the tag verified; any rejection changes nothing but its counter
    /// (and, for `NeedPersist`, the mark asked for).
    pub fn open<'a>(&mut self, from: RobotId, frame: &[u8], out: &'a mut [u8]) -> Result<&'a [u8], OpenError> {
        let result = self.check(from, frame, out);
        let counter = match &result {
            Ok(_) => &mut self.counters.accepted,
            Err(e) => match e {
                OpenError::Malformed => &mut self.counters.malformed,
                OpenError::WrongSwarm => &mut self.counters.wrong_swarm,
                OpenError::NotForMe => &mut self.counters.not_for_me,
                OpenError::SenderMismatch => &mut self.counters.sender_mismatch,
                OpenError::UnknownSender => &mut self.counters.unknown_sender,
                OpenError::BadTag => &mut self.counters.bad_tag,
                OpenError::Replayed => &mut self.counters.replayed,
                OpenError::NeedPersist => &mut self.counters.need_persist,
                OpenError::BufferTooSmall => &mut self.counters.buffer_too_small,
            },
        };
        bump(counter);
        let len = result?;
        out.get(..len).ok_or(OpenError::BufferTooSmall)
    }

    fn check(&mut self, from: RobotId, frame: &[u8], out: &mut [u8]) -> Result<usize, OpenError> {
        if frame.len() < OVERHEAD || frame.len() > MAX_SEALED {
            return Err(OpenError::Malformed);
        }
        let (header_bytes, rest) = frame.split_at_checked(HEADER_LEN).ok_or(OpenError::Malformed)?;
        let header = Header::parse(header_bytes).ok_or(OpenError::Malformed)?;
        if header.swarm != self.swarm {
            return Err(OpenError::WrongSwarm);
        }
        if header.to != self.me {
            return Err(OpenError::NotForMe);
        }
        if header.from != from || from == self.me {
            return Err(OpenError::SenderMismatch);
        }
        let index = self
            .windows
            .iter()
            .position(|w| w.id == from)
            .ok_or(OpenError::UnknownSender)?;
        let body_len = rest.len().saturating_sub(TAG_LEN);
        let (body, tag_bytes) = rest.split_at_checked(body_len).ok_or(OpenError::Malformed)?;
        let plain = out.get_mut(..body_len).ok_or(OpenError::BufferTooSmall)?;
        plain.copy_from_slice(body);
        let tag_array: [u8; TAG_LEN] = tag_bytes.try_into().map_err(|_| OpenError::Malformed)?;
        let verified = self.cipher.decrypt_in_place_detached(
            &nonce(self.swarm, from, header.counter),
            header_bytes,
            plain,
            &Tag::from(tag_array),
        );
        if verified.is_err() {
            plain.fill(0);
            return Err(OpenError::BadTag);
        }
        let window = self.windows.get_mut(index).ok_or(OpenError::UnknownSender)?;
        if header.counter < window.floor {
            plain.fill(0);
            return Err(OpenError::Replayed);
        }
        if header.counter >= window.durable {
            plain.fill(0);
            // Authentic and new, so it is safe to reserve past it.
            let wanted = header.counter.saturating_add(OPEN_MARGIN);
            if wanted > window.wanted {
                window.wanted = wanted;
                self.version = self.version.wrapping_add(1);
            }
            return Err(OpenError::NeedPersist);
        }
        // Accepted: never again, nor anything sent before it.
        window.floor = header.counter.saturating_add(1);
        if window.wanted.saturating_sub(window.floor) < OPEN_MARGIN / 2 {
            window.wanted = window.floor.saturating_add(OPEN_MARGIN);
            self.version = self.version.wrapping_add(1);
        }
        Ok(body_len)
    }
}

impl<const PEERS: usize> fmt::Debug for Opener<PEERS> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // The key is never printed.
        f.debug_struct("Opener")
            .field("swarm", &self.swarm)
            .field("me", &self.me)
            .field("windows", &self.windows)
            .field("version", &self.version)
            .field("handed_out", &self.handed_out)
            .field("counters", &self.counters)
            .finish()
    }
}

// ----- monitor -----

/// The clear header of an authenticated frame: anyone on the radio can read
/// it (it is authenticated, not encrypted).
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
}

impl Envelope {
    /// The header of `frame`, if it has the shape of an authenticated frame.
    pub fn parse(frame: &[u8]) -> Option<Envelope> {
        if frame.len() < OVERHEAD || frame.len() > MAX_SEALED {
            return None;
        }
        let h = Header::parse(frame.get(..HEADER_LEN)?)?;
        Some(Envelope {
            swarm: h.swarm,
            from: h.from,
            to: h.to,
            counter: h.counter,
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

    /// The header and plaintext of an authentic frame of this swarm.
    pub fn open<'a>(&self, frame: &[u8], out: &'a mut [u8]) -> Result<(Envelope, &'a [u8]), OpenError> {
        let env = Envelope::parse(frame).ok_or(OpenError::Malformed)?;
        if env.swarm != self.swarm {
            return Err(OpenError::WrongSwarm);
        }
        let (header_bytes, rest) = frame.split_at_checked(HEADER_LEN).ok_or(OpenError::Malformed)?;
        let body_len = rest.len().saturating_sub(TAG_LEN);
        let (body, tag_bytes) = rest.split_at_checked(body_len).ok_or(OpenError::Malformed)?;
        let plain = out.get_mut(..body_len).ok_or(OpenError::BufferTooSmall)?;
        plain.copy_from_slice(body);
        let tag_array: [u8; TAG_LEN] = tag_bytes.try_into().map_err(|_| OpenError::Malformed)?;
        self.cipher
            .decrypt_in_place_detached(
                &nonce(env.swarm, env.from, env.counter),
                header_bytes,
                plain,
                &Tag::from(tag_array),
            )
            .map_err(|_| OpenError::BadTag)?;
        Ok((env, plain))
    }
}

impl fmt::Debug for Monitor {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Monitor").field("swarm", &self.swarm).finish()
    }
}

// ----- envelope -----

/// The authenticated header of a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Header {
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
        [AUTH_VERSION, s0, s1, f0, f1, t0, t1, c0, c1, c2, c3]
    }

    fn parse(bytes: &[u8]) -> Option<Header> {
        let [version, s0, s1, f0, f1, t0, t1, c0, c1, c2, c3]: [u8; HEADER_LEN] = bytes.try_into().ok()?;
        (version == AUTH_VERSION).then_some(Header {
            swarm: u16::from_le_bytes([s0, s1]),
            from: RobotId(u16::from_le_bytes([f0, f1])),
            to: RobotId(u16::from_le_bytes([t0, t1])),
            counter: u32::from_le_bytes([c0, c1, c2, c3]),
        })
    }
}

/// `swarm ‖ from ‖ counter ‖ 0u32`, little-endian: unique per key while no
/// sender repeats a counter. The swarm id keeps nonces apart even if two
/// swarms were (wrongly) given the same key.
fn nonce(swarm: u16, from: RobotId, counter: u32) -> Nonce {
    let [s0, s1] = swarm.to_le_bytes();
    let [f0, f1] = from.0.to_le_bytes();
    let [c0, c1, c2, c3] = counter.to_le_bytes();
    Nonce::from([s0, s1, f0, f1, c0, c1, c2, c3, 0, 0, 0, 0])
}

/// Writes fixed fields into a buffer whose length the caller checked.
struct Writer<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl<'a> Writer<'a> {
    fn new(buf: &'a mut [u8]) -> Self {
        Writer { buf, at: 0 }
    }

    fn put(&mut self, bytes: &[u8]) {
        if let Some(slot) = self.buf.get_mut(self.at..self.at + bytes.len()) {
            slot.copy_from_slice(bytes);
            self.at += bytes.len();
        }
    }

    fn finish_with_checksum(mut self) -> Result<usize, wire::EncodeError> {
        let covered = self.buf.get(..self.at).ok_or(wire::EncodeError::BufferTooSmall)?;
        let crc = codec::checksum(covered).to_le_bytes();
        let end = self.at + codec::CHECKSUM_LEN;
        self.put(&crc);
        if self.at == end && end == self.buf.len() {
            Ok(end)
        } else {
            Err(wire::EncodeError::BufferTooSmall)
        }
    }
}

/// Reads fixed fields of a record whose version, length and checksum were checked.
struct Reader<'a> {
    rest: &'a [u8],
}

impl<'a> Reader<'a> {
    fn checked(version: u8, bytes: &'a [u8], len: usize) -> Result<Self, wire::DecodeError> {
        if bytes.len() < len {
            return Err(wire::DecodeError::TooShort);
        }
        if bytes.len() > len {
            return Err(wire::DecodeError::TooLong);
        }
        let crc_at = len.saturating_sub(codec::CHECKSUM_LEN);
        let (covered, crc) = bytes.split_at_checked(crc_at).ok_or(wire::DecodeError::TooShort)?;
        let (&found, body) = covered.split_first().ok_or(wire::DecodeError::TooShort)?;
        if found != version {
            return Err(wire::DecodeError::WrongVersion(found));
        }
        let expected = u32::from_le_bytes(crc.try_into().map_err(|_| wire::DecodeError::TooShort)?);
        if codec::checksum(covered) != expected {
            return Err(wire::DecodeError::BadChecksum);
        }
        Ok(Reader { rest: body })
    }

    fn take<const N: usize>(&mut self) -> Result<[u8; N], wire::DecodeError> {
        let (head, rest) = self.rest.split_at_checked(N).ok_or(wire::DecodeError::Malformed)?;
        self.rest = rest;
        head.try_into().map_err(|_| wire::DecodeError::Malformed)
    }

    fn u16(&mut self) -> Result<u16, wire::DecodeError> {
        self.take().map(u16::from_le_bytes)
    }

    fn u32(&mut self) -> Result<u32, wire::DecodeError> {
        self.take().map(u32::from_le_bytes)
    }

    fn end(self) -> Result<(), wire::DecodeError> {
        if self.rest.is_empty() {
            Ok(())
        } else {
            Err(wire::DecodeError::TrailingBytes)
        }
    }
}

fn bump(counter: &mut u32) {
    *counter = counter.saturating_add(1);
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
        let (token, record) = s.poll_persist()?;
        s.handle_persisted(token);
        Some(record)
    }

    fn persist_opener<const P: usize>(o: &mut Opener<P>) -> Option<OpenerRecord<P>> {
        let (token, record) = o.poll_persist()?;
        o.handle_persisted(token);
        Some(record)
    }

    /// A's sealer, its first reservation durable.
    fn sealer_ready() -> Sealer {
        let mut s = Sealer::new(SWARM, A, &KEY, SealerRecord::FRESH);
        assert_eq!(persist_sealer(&mut s), Some(SealerRecord { reserved: SEAL_BLOCK }));
        s
    }

    /// B's opener knowing A and C, its first marks durable.
    fn opener_ready() -> Opener<2> {
        let mut o = Opener::new(SWARM, B, &KEY, OpenerRecord::new([A, C]).unwrap());
        persist_opener(&mut o).unwrap();
        o
    }

    fn seal(s: &mut Sealer, to: RobotId) -> Vec<u8> {
        let mut buf = [0u8; MAX_SEALED];
        let len = s.seal(to, &PLAIN, &mut buf).unwrap();
        buf[..len].to_vec()
    }

    fn open<const P: usize>(o: &mut Opener<P>, from: RobotId, frame: &[u8]) -> Result<Vec<u8>, OpenError> {
        let mut out = [0u8; MAX_SEALED];
        o.open(from, frame, &mut out).map(<[u8]>::to_vec)
    }

    /// Everything of an opener but its counters.
    fn state<const P: usize>(o: &Opener<P>) -> (heapless::Vec<Window, P>, u32, u32) {
        (o.windows.clone(), o.version, o.handed_out)
    }

    // The expected bytes were computed independently with Python's
    // `cryptography` package (ChaCha20Poly1305, RFC 8439): header as
    // associated data, nonce = swarm ‖ from ‖ counter ‖ 0u32, little-endian.
    #[rustfmt::skip]
    const GOLDEN_COUNTER_0: [u8; 39] = [
        0xA1, 0x17, 0x5A, 0x01, 0x00, 0x02, 0x00, 0x00, 0x00, 0x00, 0x00, // header
        0x44, 0xC1, 0x41, 0xB9, 0x07, 0xC9, 0x3F, 0xA7, 0x52, 0x98, 0x68, 0x94, // ciphertext
        0x5D, 0xA9, 0x94, 0x59, 0x61, 0x5B, 0xF8, 0xD0, 0x8D, 0x6E, 0x36, 0x81, // tag
        0xE3, 0x7A, 0x02, 0xCB,
    ];
    #[rustfmt::skip]
    const GOLDEN_COUNTER_64: [u8; 39] = [
        0xA1, 0x17, 0x5A, 0x01, 0x00, 0x02, 0x00, 0x40, 0x00, 0x00, 0x00,
        0xBD, 0x5C, 0x92, 0x22, 0xA6, 0x11, 0x7A, 0x08, 0x1D, 0x19, 0x33, 0xEE,
        0xB9, 0x18, 0x61, 0xF5, 0x8A, 0x86, 0x0C, 0xE2, 0x4F, 0xE2, 0xE0, 0x28,
        0xF0, 0x2E, 0xEE, 0x81,
    ];

    #[test]
    fn test_golden_first_frame_and_first_after_reboot() {
        let mut a = sealer_ready();
        assert_eq!(seal(&mut a, B), GOLDEN_COUNTER_0);
        // Reboot from the durable record: the rest of the block is abandoned.
        let mut a = Sealer::new(SWARM, A, &KEY, a.record());
        persist_sealer(&mut a).unwrap();
        assert_eq!(seal(&mut a, B), GOLDEN_COUNTER_64);
        let mut b = opener_ready();
        assert_eq!(open(&mut b, A, &GOLDEN_COUNTER_0), Ok(PLAIN.to_vec()));
    }

    #[test]
    fn test_largest_frame_fits_the_radio() {
        std::println!("largest authenticated frame: {MAX_SEALED} bytes of {}", wire::MAX_FRAME);
        const { assert!(MAX_SEALED <= 64) };
        let mut a = sealer_ready();
        let mut buf = [0u8; MAX_SEALED];
        assert_eq!(a.seal(B, &[0x55; MAX_PLAINTEXT], &mut buf), Ok(MAX_SEALED));
        assert_eq!(a.seal(B, &[0x55; MAX_PLAINTEXT + 1], &mut buf), Err(SealError::TooLong));
        assert_eq!(a.seal(B, &PLAIN, &mut buf[..20]), Err(SealError::BufferTooSmall));
        assert_eq!(a.counters().sealed, 1, "a refused seal uses no counter");
    }

    // ----- sealer -----

    #[test]
    fn test_sealer_fresh_needs_persist_before_first_frame() {
        let mut a = Sealer::new(SWARM, A, &KEY, SealerRecord::FRESH);
        let mut buf = [0u8; MAX_SEALED];
        assert!(!a.is_ready());
        assert_eq!(a.seal(B, &PLAIN, &mut buf), Err(SealError::NeedPersist));
        let (token, record) = a.poll_persist().unwrap();
        assert_eq!(record.reserved, SEAL_BLOCK);
        assert_eq!(a.poll_persist(), None, "handed out once");
        assert_eq!(
            a.seal(B, &PLAIN, &mut buf),
            Err(SealError::NeedPersist),
            "handed out is not durable"
        );
        a.handle_persisted(token.wrapping_add(1));
        assert_eq!(a.counters().stale_persist_tokens, 1);
        assert!(!a.is_ready(), "a wrong token is not durable");
        a.handle_persisted(token);
        assert_eq!(a.available(), SEAL_BLOCK);
        assert!(a.seal(B, &PLAIN, &mut buf).is_ok());
        assert_eq!(a.counters().need_persist, 2);
    }

    #[test]
    fn test_sealer_reserves_ahead_and_never_blocks_a_prompt_host() {
        let mut a = sealer_ready();
        for i in 0..10 * SEAL_BLOCK {
            assert!(a.is_ready(), "blocked at frame {i}");
            seal(&mut a, B);
            persist_sealer(&mut a);
        }
        assert_eq!(a.counters().need_persist, 0);
        // One write per block.
        assert_eq!(a.record().reserved, 11 * SEAL_BLOCK);
    }

    #[test]
    fn test_sealer_stops_at_the_end_of_its_reservation() {
        let mut a = sealer_ready();
        for _ in 0..SEAL_BLOCK {
            seal(&mut a, B);
        }
        let mut buf = [0u8; MAX_SEALED];
        assert_eq!(a.seal(B, &PLAIN, &mut buf), Err(SealError::NeedPersist));
        persist_sealer(&mut a).unwrap();
        assert!(a.seal(B, &PLAIN, &mut buf).is_ok());
    }

    #[test]
    fn test_sealer_exhausted_key() {
        let mut a = Sealer::new(SWARM, A, &KEY, SealerRecord { reserved: u32::MAX });
        persist_sealer(&mut a);
        let mut buf = [0u8; MAX_SEALED];
        assert_eq!(a.seal(B, &PLAIN, &mut buf), Err(SealError::Exhausted));
    }

    /// Counters never repeat, whatever interleaving of seals, writes that
    /// complete or not, and reboots from what flash holds.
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
        let mut a = Sealer::new(SWARM, A, &KEY, flash);
        let mut pending: Option<(u32, SealerRecord)> = None;
        let mut used = std::collections::HashSet::new();
        let mut buf = [0u8; MAX_SEALED];
        for _ in 0..50_000 {
            match next() {
                0..=59 => {
                    if let Ok(len) = a.seal(B, &PLAIN, &mut buf) {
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
                    a = Sealer::new(SWARM, A, &KEY, flash);
                    pending = None;
                }
            }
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
        let mut other_swarm = Sealer::new(SWARM + 1, A, &KEY, SealerRecord::FRESH);
        persist_sealer(&mut other_swarm);
        let mut to_c = sealer_ready();
        let mut stranger = Sealer::new(SWARM, RobotId(9), &KEY, SealerRecord::FRESH);
        persist_sealer(&mut stranger);
        let mut wrong_key = Sealer::new(SWARM, A, &[0xEE; 32], SealerRecord::FRESH);
        persist_sealer(&mut wrong_key);
        let mut flipped_body = good.clone();
        flipped_body[HEADER_LEN + 2] ^= 0x01;
        let mut flipped_tag = good.clone();
        *flipped_tag.last_mut().unwrap() ^= 0x80;
        let mut flipped_counter = good.clone();
        flipped_counter[8] ^= 0x01;
        let mut bad_version = good.clone();
        bad_version[0] = wire::PROTOCOL_VERSION;
        type Pick = fn(&AuthCounters) -> u32;
        let cases: Vec<(RobotId, Vec<u8>, OpenError, Pick)> = vec![
            (A, good[..OVERHEAD - 1].to_vec(), OpenError::Malformed, |c| c.malformed),
            (A, vec![0xA1; MAX_SEALED + 1], OpenError::Malformed, |c| c.malformed),
            (A, bad_version, OpenError::Malformed, |c| c.malformed),
            (A, seal(&mut other_swarm, B), OpenError::WrongSwarm, |c| c.wrong_swarm),
            (A, seal(&mut to_c, C), OpenError::NotForMe, |c| c.not_for_me),
            (C, good.clone(), OpenError::SenderMismatch, |c| c.sender_mismatch),
            (RobotId(9), seal(&mut stranger, B), OpenError::UnknownSender, |c| {
                c.unknown_sender
            }),
            (A, seal(&mut wrong_key, B), OpenError::BadTag, |c| c.bad_tag),
            (A, flipped_body, OpenError::BadTag, |c| c.bad_tag),
            (A, flipped_tag, OpenError::BadTag, |c| c.bad_tag),
            (A, flipped_counter, OpenError::BadTag, |c| c.bad_tag),
        ];
        for (from, frame, error, pick) in cases {
            let before = state(&b);
            let count = pick(b.counters());
            assert_eq!(open(&mut b, from, &frame), Err(error), "{error:?}");
            assert_eq!(pick(b.counters()), count + 1, "{error:?} counted");
            assert_eq!(state(&b), before, "{error:?} changed state");
        }
        let mut small = [0u8; 4];
        let before = state(&b);
        assert_eq!(b.open(A, &good, &mut small), Err(OpenError::BufferTooSmall));
        assert_eq!((b.counters().buffer_too_small, state(&b)), (1, before));
        assert_eq!(b.counters().accepted, 0);
        // After all that, the genuine frame is still accepted.
        assert_eq!(open(&mut b, A, &good), Ok(PLAIN.to_vec()));
    }

    #[test]
    fn test_opener_above_the_durable_mark_waits_for_persist() {
        let mut a = Sealer::new(SWARM, A, &KEY, SealerRecord { reserved: 1000 });
        persist_sealer(&mut a);
        let mut b = opener_ready();
        let frame = seal(&mut a, B);
        assert_eq!(open(&mut b, A, &frame), Err(OpenError::NeedPersist));
        assert_eq!(b.floor(A), Some(0), "nothing accepted");
        let record = persist_opener(&mut b).unwrap();
        assert_eq!(record.peers[0].mark, 1000 + OPEN_MARGIN);
        // The sender's retransmission (a new counter) now passes.
        assert_eq!(open(&mut b, A, &seal(&mut a, B)), Ok(PLAIN.to_vec()));
        assert_eq!(b.counters().need_persist, 1);
    }

    #[test]
    fn test_opener_reboot_never_accepts_a_replay() {
        let mut a = sealer_ready();
        let mut b = opener_ready();
        let mut flash = b.record();
        let mut sent = Vec::new();
        for _ in 0..3 * OPEN_MARGIN {
            let frame = seal(&mut a, B);
            persist_sealer(&mut a);
            if open(&mut b, A, &frame).is_ok() {
                sent.push(frame);
            }
            if let Some(record) = persist_opener(&mut b) {
                flash = record;
            }
        }
        assert_eq!(sent.len() as u32, 3 * OPEN_MARGIN, "a prompt host loses nothing");
        // Reboot from flash only: no accepted frame passes again.
        let mut b = Opener::new(SWARM, B, &KEY, flash);
        persist_opener(&mut b);
        for frame in &sent {
            assert_eq!(open(&mut b, A, frame), Err(OpenError::Replayed));
        }
        // The liveness cost: fresh frames below the old mark are refused too,
        // at most OPEN_MARGIN of them, then traffic resumes.
        let mut refused = 0;
        while open(&mut b, A, &seal(&mut a, B)).is_err() {
            persist_sealer(&mut a);
            refused += 1;
            assert!(refused <= OPEN_MARGIN, "more than the margin refused");
        }
        std::println!("fresh frames refused after a reboot: {refused} (bound {OPEN_MARGIN})");
    }

    #[test]
    fn test_monitor_reads_authentic_frames_only() {
        let mut a = sealer_ready();
        let frame = seal(&mut a, B);
        let m = Monitor::new(SWARM, &KEY);
        let mut out = [0u8; MAX_SEALED];
        let (env, plain) = m.open(&frame, &mut out).unwrap();
        assert_eq!((env.from, env.to, env.counter, plain), (A, B, 0, &PLAIN[..]));
        assert_eq!(Envelope::parse(&frame), Some(env));
        let mut t = frame.clone();
        t[HEADER_LEN] ^= 1;
        assert_eq!(m.open(&t, &mut out).map(|_| ()), Err(OpenError::BadTag));
        assert_eq!(
            Monitor::new(SWARM ^ 1, &KEY).open(&frame, &mut out).map(|_| ()),
            Err(OpenError::WrongSwarm)
        );
        assert_eq!(
            Monitor::new(SWARM, &[0; 32]).open(&frame, &mut out).map(|_| ()),
            Err(OpenError::BadTag)
        );
        assert_eq!(Envelope::parse(&PLAIN), None);
    }

    // ----- records -----

    #[test]
    fn test_records_roundtrip_golden_and_torn() {
        let mut buf = [0u8; SEALER_RECORD_LEN];
        let record = SealerRecord { reserved: 0x0102_0304 };
        assert_eq!(record.encode(&mut buf), Ok(SEALER_RECORD_LEN));
        // version, reserved LE, CRC-32/ISO-HDLC LE (zlib.crc32 of the first five bytes).
        assert_eq!(buf[..5], [0x01, 0x04, 0x03, 0x02, 0x01]);
        assert_eq!(buf[5..], codec::checksum(&buf[..5]).to_le_bytes());
        assert_eq!(SealerRecord::decode(&buf), Ok(record));
        let opener = OpenerRecord::<2> {
            peers: heapless::Vec::from_slice(&[PeerMark { id: A, mark: 7 }, PeerMark { id: C, mark: u32::MAX }])
                .unwrap(),
        };
        let mut obuf = [0u8; OpenerRecord::<2>::LEN];
        assert_eq!(opener.encode(&mut obuf), Ok(OpenerRecord::<2>::LEN));
        assert_eq!(OpenerRecord::<2>::decode(&obuf), Ok(opener.clone()));
        // A larger capacity reads the same roster; a smaller one refuses it by name.
        assert_eq!(
            OpenerRecord::<3>::decode(&obuf).map(|r| r.peers.to_vec()),
            Ok(opener.peers.to_vec())
        );
        assert_eq!(OpenerRecord::<1>::decode(&obuf), Err(wire::DecodeError::Malformed));
        assert_eq!(OpenerRecord::<1>::new([A, C]), Err(TooManyPeers));
        for cut in 0..obuf.len() {
            assert!(OpenerRecord::<2>::decode(&obuf[..cut]).is_err());
        }
        for cut in 0..buf.len() {
            assert!(SealerRecord::decode(&buf[..cut]).is_err());
        }
        assert_eq!(record.encode(&mut [0u8; 3]), Err(wire::EncodeError::BufferTooSmall));
    }

    proptest! {
        #[test]
        fn prop_open_arbitrary_bytes_never_panics_nor_accepts(
            bytes in proptest::collection::vec(any::<u8>(), 0..80),
            from in 0u16..5,
        ) {
            let mut b = opener_ready();
            let before = state(&b);
            prop_assert!(open(&mut b, RobotId(from), &bytes).is_err());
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
            let _ = OpenerRecord::<3>::decode(&bytes);
        }
    }
}
