//! Radio frames of the goal exchange (Sections 7 and 9).
//!
//! A frame is `[PROTOCOL_VERSION] [postcard(Header, Message)] [CRC-32 LE]`,
//! the checksum covering every byte before it. postcard is not
//! self-describing: variants are only ever appended, never inserted or
//! reordered, and no field is ever skipped, so the golden-byte tests below
//! fail loudly on any accidental change of the format.
//!
//! Section 9 proposes TCP for sequence numbers, acknowledgements and
//! checksums. The robots' radio is a lossy datagram link instead, so those
//! three things are carried here: the transaction id ([`TxnId`]) plays the
//! sequence number, [`Message::Vote`], [`Message::Decision`] and
//! [`Message::Ack`] are the staged acknowledgements, and the CRC is the
//! checksum.
//!
//! ```
//! use protocol::wire::{decode, encode, Header, Message, TxnId, MAX_FRAME};
//! use protocol::{GoalId, RobotId};
//! let header = Header { from: RobotId(1), to: RobotId(2) };
//! let txn = TxnId { proposer: RobotId(1), seq: 7 };
//! let msg = Message::Propose { txn, position_m: [0.5, -1.0], goal: GoalId(3) };
//! let mut buf = [0u8; MAX_FRAME];
//! let len = encode(&header, &msg, &mut buf).unwrap();
//! assert_eq!(decode(&buf[..len]), Ok((header, msg)));
//! ```

use crate::codec;
use crate::ids::{GoalId, RobotId};
use core::fmt;
use postcard::experimental::max_size::MaxSize;
use serde::{Deserialize, Serialize};

/// First byte of every frame. Bump it on any incompatible change.
pub const PROTOCOL_VERSION: u8 = 2;

/// Largest frame this crate emits or accepts, in bytes. Fits one IEEE
/// 802.15.4 payload with room to spare; checked against `MaxSize` below.
pub const MAX_FRAME: usize = 64;

/// Largest frame the current message set can produce: version, header,
/// message and checksum at their `MaxSize` bounds.
pub const MAX_FRAME_USED: usize =
    codec::VERSION_LEN + Header::POSTCARD_MAX_SIZE + Message::POSTCARD_MAX_SIZE + codec::CHECKSUM_LEN;

// The largest message must always fit the frame, and the frame one radio packet.
const _: () = assert!(MAX_FRAME_USED <= MAX_FRAME && MAX_FRAME <= 64);

/// Addressing of one frame. `from` is checked against the link-layer sender,
/// `to` against the receiver, so a misrouted frame is rejected, not applied.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize)]
pub struct Header {
    /// Sending robot.
    pub from: RobotId,
    /// Receiving robot.
    pub to: RobotId,
}

/// Identity of one goal exchange: its proposer (the coordinator and decider)
/// and the proposer's sequence number, which is persisted before first use
/// and so never repeats, not even across reboots.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, MaxSize)]
pub struct TxnId {
    /// The robot that proposed, and therefore decides, the exchange.
    pub proposer: RobotId,
    /// The proposer's sequence number for it.
    pub seq: u32,
}

/// The responder's answer to a [`Message::Propose`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, MaxSize)]
pub enum Vote {
    /// Section 7: σ (eq. 32/40) says the exchange helps, and the responder has
    /// durably prepared it; it reports its own position and goal so the
    /// proposer can evaluate σ again at the decision instant.
    Yes {
        /// Responder's position, metres, world frame.
        position_m: [f32; 2],
        /// Responder's currently owned goal.
        goal: GoalId,
        /// The nonce of this preparation (the responder's `Prepared::nonce`):
        /// a commit binds to it, not only to the transaction.
        nonce: u32,
    },
    /// Section 7: σ = 0, "the robots disconnect and continue motion to their goals".
    NoGain,
    /// Section 9: "the attempt to connect to the agent that is already involved
    /// in the goal exchange process should be rejected".
    Busy,
}

/// Body of a frame. Append new variants at the end only.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, MaxSize)]
pub enum Message {
    /// Section 7: "one of them (i-th) sends its position coordinates (x_i, y_i)
    /// and goal location to the other (j-th)". The goal travels as its id;
    /// both robots compute its location from eq. (29).
    Propose {
        /// The exchange.
        txn: TxnId,
        /// Proposer's position, metres.
        position_m: [f32; 2],
        /// Proposer's owned goal.
        goal: GoalId,
    },
    /// The responder's verdict (Section 9, second stage).
    Vote {
        /// The exchange voted on.
        txn: TxnId,
        /// The verdict.
        vote: Vote,
    },
    /// The decider's outcome (Section 9, third stage: two-phase commit).
    Decision {
        /// The exchange decided.
        txn: TxnId,
        /// `true`: the goals are exchanged (eq. 33); `false`: aborted.
        commit: bool,
        /// The preparation decided: for a commit the nonce the decider
        /// committed, for an abort the nonce it was asked about. A
        /// participant applies only a Decision with its own prepared nonce.
        nonce: u32,
    },
    /// A participant in doubt asks the decider for the outcome.
    Query {
        /// The exchange asked about.
        txn: TxnId,
        /// The participant's preparation asked about.
        nonce: u32,
    },
    /// The participant has durably applied the outcome; the decider may forget it.
    Ack {
        /// The exchange acknowledged.
        txn: TxnId,
        /// The preparation acknowledged; the decider forgets only its commit of it.
        nonce: u32,
    },
}

impl Message {
    /// The exchange every message belongs to.
    pub fn txn(&self) -> TxnId {
        match *self {
            Message::Propose { txn, .. }
            | Message::Vote { txn, .. }
            | Message::Decision { txn, .. }
            | Message::Query { txn, .. }
            | Message::Ack { txn, .. } => txn,
        }
    }
}

/// Why a frame could not be encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EncodeError {
    /// The output buffer is smaller than the encoded frame.
    BufferTooSmall,
}

/// Why received bytes are not a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DecodeError {
    /// Fewer bytes than a version byte and a checksum.
    TooShort,
    /// More bytes than [`MAX_FRAME`] (only from [`decode`]).
    TooLong,
    /// The first byte is not the expected version; it is carried.
    WrongVersion(u8),
    /// The checksum does not match the bytes.
    BadChecksum,
    /// The checksum matched but postcard could not decode the body.
    Malformed,
    /// The body decoded but bytes were left before the checksum.
    TrailingBytes,
}

impl fmt::Display for EncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EncodeError::BufferTooSmall => f.write_str("buffer too small for the encoding"),
        }
    }
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DecodeError::TooShort => f.write_str("too short"),
            DecodeError::TooLong => f.write_str("longer than the largest frame"),
            DecodeError::WrongVersion(v) => write!(f, "unknown version {v}"),
            DecodeError::BadChecksum => f.write_str("bad checksum"),
            DecodeError::Malformed => f.write_str("malformed body"),
            DecodeError::TrailingBytes => f.write_str("trailing bytes after the body"),
        }
    }
}

impl core::error::Error for EncodeError {}
impl core::error::Error for DecodeError {}

/// Encodes one frame into `buf` (use a `[u8; MAX_FRAME]`) and returns its length.
pub fn encode(header: &Header, msg: &Message, buf: &mut [u8]) -> Result<usize, EncodeError> {
    codec::seal(PROTOCOL_VERSION, &(header, msg), buf)
}

/// Decodes one frame. Never panics; every rejection is a [`DecodeError`].
pub fn decode(bytes: &[u8]) -> Result<(Header, Message), DecodeError> {
    // Bounded work per frame: nothing longer than MAX_FRAME is even checksummed.
    if bytes.len() > MAX_FRAME {
        return Err(DecodeError::TooLong);
    }
    codec::open(PROTOCOL_VERSION, bytes)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use proptest::prelude::*;

    const HEADER: Header = Header {
        from: RobotId(1),
        to: RobotId(300),
    };
    const TXN: TxnId = TxnId {
        proposer: RobotId(1),
        seq: 200,
    };

    #[test]
    fn test_errors_display_distinct_messages() {
        let decode_errors = [
            DecodeError::TooShort,
            DecodeError::TooLong,
            DecodeError::WrongVersion(9),
            DecodeError::BadChecksum,
            DecodeError::Malformed,
            DecodeError::TrailingBytes,
        ];
        let mut texts: Vec<String> = decode_errors.iter().map(ToString::to_string).collect();
        texts.push(EncodeError::BufferTooSmall.to_string());
        let distinct: std::collections::BTreeSet<&String> = texts.iter().collect();
        assert_eq!(distinct.len(), texts.len(), "{texts:?}");
        assert!(texts.iter().all(|t| !t.is_empty()));
        assert_eq!(texts[2], "unknown version 9");
    }

    fn frame(msg: Message) -> ([u8; MAX_FRAME], usize) {
        let mut buf = [0u8; MAX_FRAME];
        let len = encode(&HEADER, &msg, &mut buf).unwrap();
        (buf, len)
    }

    fn assert_golden(msg: Message, expected: &[u8]) {
        let (buf, len) = frame(msg);
        assert_eq!(&buf[..len], expected, "encoding of {msg:?} changed");
        assert_eq!(decode(expected), Ok((HEADER, msg)));
    }

    // The bytes below were checked by hand against the postcard wire spec:
    // version 0x02; header from=1 (varint 01), to=300 (varint AC 02); variant
    // index varint; TxnId proposer=1 (01), seq=200 (varint C8 01); f32 as 4
    // bytes little-endian (0.5 = 00 00 00 3F, -1.0 = 00 00 80 BF); bool 00/01;
    // nonce=131 (varint: 131 = 0x83 = 1·128 + 3, so 83 01), always the last
    // field of its variant; then CRC-32/ISO-HDLC of all preceding bytes,
    // little-endian (cross-checked with an independent implementation,
    // Python's zlib.crc32).
    const PREFIX: [u8; 4] = [0x02, 0x01, 0xAC, 0x02];
    const NONCE: u32 = 131;

    #[test]
    fn test_golden_propose() {
        let msg = Message::Propose {
            txn: TXN,
            position_m: [0.5, -1.0],
            goal: GoalId(5),
        };
        #[rustfmt::skip]
        let expected = [
            0x02, 0x01, 0xAC, 0x02, // version, header
            0x00, 0x01, 0xC8, 0x01, // Propose, txn
            0x00, 0x00, 0x00, 0x3F, 0x00, 0x00, 0x80, 0xBF, // position_m
            0x05, // goal
            0xE3, 0x51, 0x41, 0xB9, // crc
        ];
        assert_golden(msg, &expected);
    }

    #[test]
    fn test_golden_vote_yes() {
        let vote = Vote::Yes {
            position_m: [0.5, -1.0],
            goal: GoalId(130),
            nonce: NONCE,
        };
        #[rustfmt::skip]
        let expected = [
            0x02, 0x01, 0xAC, 0x02, 0x01, 0x01, 0xC8, 0x01, // .., Vote, txn
            0x00, 0x00, 0x00, 0x00, 0x3F, 0x00, 0x00, 0x80, 0xBF, 0x82, 0x01, // Yes, pos, goal
            0x83, 0x01, // nonce
            0x72, 0xBD, 0x8F, 0x3A, // crc
        ];
        assert_golden(Message::Vote { txn: TXN, vote }, &expected);
    }

    #[test]
    fn test_golden_vote_no_gain_and_busy() {
        // Votes without a payload: only the variant index (and the crc) differ.
        #[rustfmt::skip]
        let cases = [
            (Vote::NoGain, [0x02, 0x01, 0xAC, 0x02, 0x01, 0x01, 0xC8, 0x01, 0x01, 0x5D, 0xAC, 0xEA, 0xBD]),
            (Vote::Busy, [0x02, 0x01, 0xAC, 0x02, 0x01, 0x01, 0xC8, 0x01, 0x02, 0xE7, 0xFD, 0xE3, 0x24]),
        ];
        for (vote, expected) in cases {
            assert_golden(Message::Vote { txn: TXN, vote }, &expected);
        }
    }

    #[test]
    fn test_golden_decision_commit_and_abort() {
        #[rustfmt::skip]
        let cases = [
            (true, [
                0x02, 0x01, 0xAC, 0x02, 0x02, 0x01, 0xC8, 0x01, // .., Decision, txn
                0x01, 0x83, 0x01, // commit, nonce
                0x4C, 0x82, 0xED, 0xC7, // crc
            ]),
            (false, [
                0x02, 0x01, 0xAC, 0x02, 0x02, 0x01, 0xC8, 0x01, // .., Decision, txn
                0x00, 0x83, 0x01, // abort, nonce
                0x7B, 0xE8, 0x2F, 0xC6, // crc
            ]),
        ];
        for (commit, expected) in cases {
            let msg = Message::Decision {
                txn: TXN,
                commit,
                nonce: NONCE,
            };
            assert_golden(msg, &expected);
        }
    }

    #[test]
    fn test_golden_query() {
        let expected = [
            0x02, 0x01, 0xAC, 0x02, 0x03, 0x01, 0xC8, 0x01, 0x83, 0x01, 0x3C, 0x43, 0x1F, 0xF4,
        ];
        assert_golden(Message::Query { txn: TXN, nonce: NONCE }, &expected);
    }

    #[test]
    fn test_golden_ack() {
        let expected = [
            0x02, 0x01, 0xAC, 0x02, 0x04, 0x01, 0xC8, 0x01, 0x83, 0x01, 0x84, 0x73, 0x1A, 0xE9,
        ];
        assert_golden(Message::Ack { txn: TXN, nonce: NONCE }, &expected);
    }

    #[test]
    fn test_golden_prefix_is_version_then_header() {
        let (buf, _) = frame(Message::Ack { txn: TXN, nonce: NONCE });
        assert_eq!(buf[..4], PREFIX);
    }

    #[test]
    fn test_largest_message_fits_frame() {
        const { assert!(MAX_FRAME_USED <= MAX_FRAME && MAX_FRAME <= 64) };
        std::println!("largest frame: {MAX_FRAME_USED} bytes of {MAX_FRAME}");
        // The worst case actually encoded: every varint at its longest.
        let header = Header {
            from: RobotId(u16::MAX),
            to: RobotId(u16::MAX),
        };
        let txn = TxnId {
            proposer: RobotId(u16::MAX),
            seq: u32::MAX,
        };
        let position_m = [f32::MAX, f32::MIN];
        let vote = Vote::Yes {
            position_m,
            goal: GoalId(u16::MAX),
            nonce: u32::MAX,
        };
        let mut buf = [0u8; MAX_FRAME];
        let yes = encode(&header, &Message::Vote { txn, vote }, &mut buf).unwrap();
        assert_eq!(yes, MAX_FRAME_USED, "the Vote::Yes is the largest message");
        let propose = Message::Propose {
            txn,
            position_m,
            goal: GoalId(u16::MAX),
        };
        assert!(encode(&header, &propose, &mut buf).unwrap() <= yes);
    }

    #[test]
    fn test_decode_rejections() {
        let (buf, len) = frame(Message::Ack { txn: TXN, nonce: NONCE });
        assert_eq!(decode(&[]), Err(DecodeError::TooShort));
        assert_eq!(decode(&buf[..4]), Err(DecodeError::TooShort));
        assert_eq!(decode(&[0u8; MAX_FRAME + 1]), Err(DecodeError::TooLong));
        // Exactly MAX_FRAME bytes is a frame's size, checked for what it says.
        assert_ne!(decode(&[0u8; MAX_FRAME]), Err(DecodeError::TooLong));
        let mut wrong = buf;
        wrong[0] = 1;
        assert_eq!(decode(&wrong[..len]), Err(DecodeError::WrongVersion(1)));
        let mut flipped = buf;
        flipped[5] ^= 0x10;
        assert_eq!(decode(&flipped[..len]), Err(DecodeError::BadChecksum));
        // A valid checksum over a body postcard cannot read: unknown variant 9.
        assert_eq!(
            decode(&reseal(&[PROTOCOL_VERSION, 0x01, 0x02, 0x09])),
            Err(DecodeError::Malformed)
        );
        // A valid Ack body followed by one more byte.
        let mut body = buf[..len - 4].to_vec();
        body.push(0);
        assert_eq!(decode(&reseal(&body)), Err(DecodeError::TrailingBytes));
        assert_eq!(
            encode(&HEADER, &Message::Ack { txn: TXN, nonce: NONCE }, &mut [0u8; 8]),
            Err(EncodeError::BufferTooSmall)
        );
    }

    /// `covered` followed by its correct checksum.
    fn reseal(covered: &[u8]) -> Vec<u8> {
        let mut out = covered.to_vec();
        out.extend_from_slice(&codec::checksum(covered).to_le_bytes());
        out
    }

    fn arb_robot() -> impl Strategy<Value = RobotId> {
        any::<u16>().prop_map(RobotId)
    }

    fn arb_txn() -> impl Strategy<Value = TxnId> {
        (arb_robot(), any::<u32>()).prop_map(|(proposer, seq)| TxnId { proposer, seq })
    }

    fn arb_position() -> impl Strategy<Value = [f32; 2]> {
        // Any bit pattern, NaN included: the wire carries what it is given.
        [
            any::<u32>().prop_map(f32::from_bits),
            any::<u32>().prop_map(f32::from_bits),
        ]
    }

    pub(crate) fn arb_message() -> impl Strategy<Value = Message> {
        let vote = prop_oneof![
            (arb_position(), any::<u16>(), any::<u32>()).prop_map(|(position_m, g, nonce)| Vote::Yes {
                position_m,
                goal: GoalId(g),
                nonce
            }),
            Just(Vote::NoGain),
            Just(Vote::Busy),
        ];
        prop_oneof![
            (arb_txn(), arb_position(), any::<u16>()).prop_map(|(txn, position_m, g)| {
                Message::Propose {
                    txn,
                    position_m,
                    goal: GoalId(g),
                }
            }),
            (arb_txn(), vote).prop_map(|(txn, vote)| Message::Vote { txn, vote }),
            (arb_txn(), any::<bool>(), any::<u32>()).prop_map(|(txn, commit, nonce)| Message::Decision {
                txn,
                commit,
                nonce
            }),
            (arb_txn(), any::<u32>()).prop_map(|(txn, nonce)| Message::Query { txn, nonce }),
            (arb_txn(), any::<u32>()).prop_map(|(txn, nonce)| Message::Ack { txn, nonce }),
        ]
    }

    fn arb_header() -> impl Strategy<Value = Header> {
        (arb_robot(), arb_robot()).prop_map(|(from, to)| Header { from, to })
    }

    /// Bit-exact equality, so NaN payloads round-trip too.
    fn same(a: &(Header, Message), b: &(Header, Message)) -> bool {
        let mut ba = [0u8; MAX_FRAME];
        let mut bb = [0u8; MAX_FRAME];
        let la = encode(&a.0, &a.1, &mut ba).unwrap();
        let lb = encode(&b.0, &b.1, &mut bb).unwrap();
        ba[..la] == bb[..lb]
    }

    proptest! {
        #[test]
        fn prop_decode_arbitrary_bytes_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..80)) {
            let _ = decode(&bytes);
        }

        #[test]
        fn prop_decode_versioned_garbage_never_panics(body in proptest::collection::vec(any::<u8>(), 0..40)) {
            // Past the version and checksum checks, so postcard itself is exercised.
            let mut covered = vec![PROTOCOL_VERSION];
            covered.extend_from_slice(&body);
            let _ = decode(&reseal(&covered));
        }

        #[test]
        fn prop_roundtrip(header in arb_header(), msg in arb_message()) {
            let mut buf = [0u8; MAX_FRAME];
            let len = encode(&header, &msg, &mut buf).unwrap();
            prop_assert!(len <= MAX_FRAME_USED);
            let decoded = decode(&buf[..len]).unwrap();
            prop_assert!(same(&decoded, &(header, msg)));
        }

        #[test]
        fn prop_single_bit_flip_is_rejected(header in arb_header(), msg in arb_message(), bit in any::<usize>()) {
            let mut buf = [0u8; MAX_FRAME];
            let len = encode(&header, &msg, &mut buf).unwrap();
            let bit = bit % (len * 8);
            buf[bit / 8] ^= 1 << (bit % 8);
            prop_assert!(decode(&buf[..len]).is_err());
        }
    }
}
