//! The record each robot keeps in flash: what it owns, and where it stands in
//! the exchanges whose outcome must survive a reboot (Section 9: the exchange
//! "must be atomic, consistent, isolated and durable").
//!
//! # Ownership rule
//!
//! Goal ownership is a function of the durable records alone, so a checker
//! outside the robots can test it at every step (the host's checker
//! implements it separately):
//!
//! * a robot owns [`DurableRecord::goal`], except that
//! * a robot with `prepared = Some(p)` owns `p.take` if its decider's record
//!   has `committed.txn == p.txn && committed.nonce == p.nonce`, and `goal`
//!   otherwise.
//!
//! The nonce binds an outcome to one *preparation*, not just to the
//! transaction: a participant takes a fresh nonce from its own sequence
//! counter (strictly increasing across reboots: every value it hands out is
//! below the durable `seq_reserved`, and a boot resumes at `seq_reserved`)
//! every time it prepares,
//! the decider records the nonce of the Vote::Yes it commits, and only a
//! Decision carrying that nonce resolves that preparation. A delayed copy of
//! an old Propose may prepare an exchange again (after a reboot lost the
//! volatile guards), but that preparation has a nonce the decider never
//! committed, so neither the rule above nor a delayed copy of the old commit
//! Decision can resolve it to the goal the decider holds.
//!
//! The decider's write of `committed` is the single commit point of an
//! exchange: it switches the decider's goal and, through the rule above, the
//! participant's at the same instant, so the assignment stays a permutation
//! (the permutation matrix P of eq. 30, changed by eq. 33 in one step).
//!
//! # Encoding and torn writes
//!
//! [`DurableRecord::encode`] writes `[RECORD_VERSION] [postcard] [CRC-32 LE]`
//! into at most [`RECORD_MAX`] bytes, so a torn or corrupted write is detected
//! on [`DurableRecord::decode`]. To survive a write torn by power loss the
//! host keeps two slots and writes them alternately, each slot holding a slot
//! sequence number of its own (monotonic across reboots, unlike the persist
//! token of `Swap::poll_persist`, which restarts at every boot) next to the
//! encoded record, whose CRC already detects a torn write; on boot it decodes
//! both and takes the valid one with the higher sequence number. The record
//! itself needs no change for that.

use crate::codec;
use crate::ids::{GoalId, RobotId};
use crate::wire::{DecodeError, EncodeError, TxnId};
use postcard::experimental::max_size::MaxSize;
use serde::{Deserialize, Serialize};

/// First byte of an encoded record. Bump it on any incompatible change.
/// Version 3 dropped version 2's `applied` field (see
/// [`DurableRecord::decode`], which still reads version 2).
pub const RECORD_VERSION: u8 = 3;

/// The version of records that carried a participant's `applied` commit.
const RECORD_VERSION_APPLIED: u8 = 2;

/// Bytes needed to encode any record: version, body at its `MaxSize`, CRC.
pub const RECORD_MAX: usize = codec::VERSION_LEN + DurableRecord::POSTCARD_MAX_SIZE + codec::CHECKSUM_LEN;

/// What one robot keeps in flash. All fields are public: the host's invariant
/// checker reads them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize)]
pub struct DurableRecord {
    /// The goal this robot durably owns (its column of P, eq. 30).
    pub goal: GoalId,
    /// End of the block of sequence numbers reserved so far: every
    /// transaction seq and preparation nonce this robot ever used (one
    /// counter serves both) is below it. `Swap` counts in RAM from here after
    /// a boot and writes a new reservation (`SwapConfig::seq_block` further)
    /// only when the counter reaches it, so a Propose costs a flash write
    /// once per block rather than each time (as the link's sealer reserves
    /// its epochs, `crate::auth::SealerRecord`). The reservation is durable
    /// *before* a Propose with a seq under it (or a Vote::Yes with a nonce
    /// under it) is sent, so neither a transaction id nor a nonce is ever
    /// reused, not even across reboots. (Until encoding version 2 this was
    /// the next seq itself; that is a reservation of zero numbers ahead, so
    /// old records read the same way.)
    pub seq_reserved: u32,
    /// Participant: voted yes and in doubt until the decider's outcome arrives.
    pub prepared: Option<Prepared>,
    /// Decider: commit decided (the single commit point), kept until the
    /// participant's Ack.
    pub committed: Option<Committed>,
}

/// A participant's prepared exchange.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize)]
pub struct Prepared {
    /// The exchange.
    pub txn: TxnId,
    /// Who decides it (equal to `txn.proposer`).
    pub decider: RobotId,
    /// If the decider commits `txn`, this robot's goal becomes `take` (eq. 35);
    /// until the outcome is known, `goal` stays.
    pub take: GoalId,
    /// This preparation's nonce: this robot's sequence counter when it
    /// prepared (under a reservation durable with this record). Only an outcome carrying it
    /// resolves this preparation.
    pub nonce: u32,
}

/// A decider's committed exchange.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize)]
pub struct Committed {
    /// The exchange.
    pub txn: TxnId,
    /// The other robot of the exchange.
    pub participant: RobotId,
    /// The goal given to the participant; the decider's `goal` already holds
    /// the participant's former goal.
    pub gave: GoalId,
    /// The nonce of the participant's preparation that was committed (from
    /// its Vote::Yes).
    pub nonce: u32,
}

impl DurableRecord {
    /// A fresh robot owning `goal`, in no exchange.
    pub const fn new(goal: GoalId) -> Self {
        DurableRecord {
            goal,
            seq_reserved: 0,
            prepared: None,
            committed: None,
        }
    }

    /// Encodes the record into `buf` (use a `[u8; RECORD_MAX]`); returns the length.
    pub fn encode(&self, buf: &mut [u8]) -> Result<usize, EncodeError> {
        codec::seal(RECORD_VERSION, self, buf)
    }

    /// Decodes a record written by [`DurableRecord::encode`], or by a
    /// firmware of record version 2. Never panics.
    ///
    /// A version 2 record may hold an `applied` commit: the participant's
    /// guard, kept until it learned that its decider had forgotten the
    /// commit. It is dropped here. That is safe, because the guard was never
    /// part of the ownership rule. The participant now acknowledges a commit
    /// Decision that matches no preparation (`Swap`'s `on_decision` says why
    /// that is true).
    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        if bytes.len() > RECORD_VERSION_APPLIED_MAX {
            return Err(DecodeError::TooLong);
        }
        if bytes.first() == Some(&RECORD_VERSION_APPLIED) {
            let old: RecordWithApplied = codec::open(RECORD_VERSION_APPLIED, bytes)?;
            return Ok(old.record());
        }
        if bytes.len() > RECORD_MAX {
            return Err(DecodeError::TooLong);
        }
        codec::open(RECORD_VERSION, bytes)
    }
}

/// Bytes of the longest version 2 record.
const RECORD_VERSION_APPLIED_MAX: usize =
    codec::VERSION_LEN + RecordWithApplied::POSTCARD_MAX_SIZE + codec::CHECKSUM_LEN;

/// The layout of record version 2, for reading records that firmware wrote.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize)]
struct RecordWithApplied {
    goal: GoalId,
    seq_reserved: u32,
    prepared: Option<Prepared>,
    committed: Option<Committed>,
    /// The exchange and nonce of the last commit applied as participant.
    applied: Option<(TxnId, u32)>,
}

impl RecordWithApplied {
    /// The record without its `applied` guard.
    fn record(self) -> DurableRecord {
        DurableRecord {
            goal: self.goal,
            seq_reserved: self.seq_reserved,
            prepared: self.prepared,
            committed: self.committed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn full_record() -> DurableRecord {
        let txn = TxnId {
            proposer: RobotId(u16::MAX),
            seq: u32::MAX,
        };
        DurableRecord {
            goal: GoalId(u16::MAX),
            seq_reserved: u32::MAX,
            prepared: Some(Prepared {
                txn,
                decider: RobotId(u16::MAX),
                take: GoalId(u16::MAX),
                nonce: u32::MAX,
            }),
            committed: Some(Committed {
                txn,
                participant: RobotId(u16::MAX),
                gave: GoalId(u16::MAX),
                nonce: u32::MAX,
            }),
        }
    }

    #[test]
    fn test_record_roundtrip_at_max_size() {
        let record = full_record();
        let mut buf = [0u8; RECORD_MAX];
        let len = record.encode(&mut buf).unwrap();
        assert_eq!(len, RECORD_MAX);
        assert_eq!(DurableRecord::decode(&buf[..len]), Ok(record));
    }

    #[test]
    fn test_record_golden_fresh() {
        let mut buf = [0u8; RECORD_MAX];
        let len = DurableRecord::new(GoalId(3)).encode(&mut buf).unwrap();
        // version 3, goal 3, seq_reserved 0, two None tags, CRC-32 LE.
        assert_eq!(buf[..len], [0x03, 0x03, 0x00, 0x00, 0x00, 0x23, 0x22, 0x37, 0x93]);
    }

    #[test]
    fn test_record_version_2_reads_without_its_applied_guard() {
        // The golden fresh record of version 2 (goal 3, three None tags).
        let fresh = [0x02, 0x03, 0x00, 0x00, 0x00, 0x00, 0x78, 0x7A, 0xAA, 0xBB];
        assert_eq!(DurableRecord::decode(&fresh), Ok(DurableRecord::new(GoalId(3))));
        // A full version 2 record: every field but `applied` survives.
        let full = full_record();
        let old = RecordWithApplied {
            goal: full.goal,
            seq_reserved: full.seq_reserved,
            prepared: full.prepared,
            committed: full.committed,
            applied: Some((
                TxnId {
                    proposer: RobotId(u16::MAX),
                    seq: u32::MAX,
                },
                u32::MAX,
            )),
        };
        let mut buf = [0u8; RECORD_VERSION_APPLIED_MAX];
        let len = codec::seal(RECORD_VERSION_APPLIED, &old, &mut buf).unwrap();
        assert_eq!(len, RECORD_VERSION_APPLIED_MAX);
        assert_eq!(DurableRecord::decode(&buf[..len]), Ok(full));
        for cut in 0..len {
            assert!(DurableRecord::decode(&buf[..cut]).is_err(), "torn at {cut}");
        }
    }

    #[test]
    fn test_record_decode_rejects_torn_write() {
        let mut buf = [0u8; RECORD_MAX];
        let len = full_record().encode(&mut buf).unwrap();
        for cut in 0..len {
            assert!(DurableRecord::decode(&buf[..cut]).is_err(), "torn at {cut}");
        }
        assert_eq!(
            DurableRecord::decode(&[0xFF; RECORD_MAX + 1]),
            Err(DecodeError::TooLong)
        );
    }

    proptest! {
        #[test]
        fn prop_record_decode_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..80)) {
            let _ = DurableRecord::decode(&bytes);
        }

        #[test]
        fn prop_record_bit_flip_rejected(bit in any::<usize>()) {
            let mut buf = [0u8; RECORD_MAX];
            let len = full_record().encode(&mut buf).unwrap();
            let bit = bit % (len * 8);
            buf[bit / 8] ^= 1 << (bit % 8);
            prop_assert!(DurableRecord::decode(&buf[..len]).is_err());
        }
    }
}
