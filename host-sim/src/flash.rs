//! A robot's simulated flash. Each durable record the agent keeps (the swap
//! record, and the authenticated link's sealer and opener records) has its
//! own pair of slots, written alternately, each with a slot sequence number,
//! so a torn write loses at most that record's newest version and recovery
//! takes the newest slot that decodes (every record carries its own version
//! byte and CRC-32, `protocol::record` and `protocol::auth`).

use firmware::agent::{BootRecords, Persist};
use firmware::link::LinkRecords;
use protocol::auth::{OpenerRecord, SEALER_RECORD_LEN, SealerRecord};
use protocol::record::{DurableRecord, RECORD_MAX};

/// A record that can live in a [`Slots`] pair.
pub trait FlashRecord: Sized {
    /// The bytes flash holds.
    fn to_bytes(&self) -> Vec<u8>;
    /// The record, if `bytes` are a whole valid encoding.
    fn from_bytes(bytes: &[u8]) -> Option<Self>;
}

impl FlashRecord for DurableRecord {
    fn to_bytes(&self) -> Vec<u8> {
        let mut buf = [0u8; RECORD_MAX];
        let len = self.encode(&mut buf).unwrap_or(0);
        buf[..len].to_vec()
    }

    fn from_bytes(bytes: &[u8]) -> Option<Self> {
        DurableRecord::decode(bytes).ok()
    }
}

impl FlashRecord for SealerRecord {
    fn to_bytes(&self) -> Vec<u8> {
        let mut buf = [0u8; SEALER_RECORD_LEN];
        let len = self.encode(&mut buf).unwrap_or(0);
        buf[..len].to_vec()
    }

    fn from_bytes(bytes: &[u8]) -> Option<Self> {
        SealerRecord::decode(bytes).ok()
    }
}

impl<const P: usize> FlashRecord for OpenerRecord<P> {
    fn to_bytes(&self) -> Vec<u8> {
        let mut v = Vec::with_capacity(self.encoded_len());
        let _ = self.emit(&mut |b| v.extend_from_slice(b));
        v
    }

    fn from_bytes(bytes: &[u8]) -> Option<Self> {
        OpenerRecord::decode(bytes).ok()
    }
}

/// One slot: sequence number and encoded record bytes.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
struct Slot {
    seq: u32,
    bytes: Vec<u8>,
}

/// Two slots of one record kind.
#[derive(Debug, Clone, Default)]
pub struct Slots {
    slots: [Slot; 2],
    writes: u64,
}

impl Slots {
    /// Writes `bytes` to the slot that does not hold the newest valid
    /// record, keeping only the first `keep` of them (`usize::MAX`: all), as
    /// when power fails mid-write. `valid` says whether slot bytes decode.
    fn write(&mut self, bytes: &[u8], keep: usize, valid: impl Fn(&[u8]) -> bool) {
        // Never overwrite the newest record that is valid: after a torn write
        // the torn slot is the one to reuse, whatever its sequence number.
        let (target, seq) = match self.newest_valid(&valid) {
            Some((k, seq)) => (1 - k, seq.wrapping_add(1)),
            None => (0, self.slots.iter().map(|s| s.seq).max().unwrap_or(0).wrapping_add(1)),
        };
        self.slots[target] = Slot {
            seq,
            bytes: bytes[..bytes.len().min(keep)].to_vec(),
        };
        self.writes += 1;
    }

    /// Index and sequence number of the newest slot whose bytes are valid.
    fn newest_valid(&self, valid: &impl Fn(&[u8]) -> bool) -> Option<(usize, u32)> {
        let mut best: Option<(usize, u32)> = None;
        for (k, s) in self.slots.iter().enumerate() {
            if valid(&s.bytes) && best.is_none_or(|(_, seq)| s.seq > seq) {
                best = Some((k, s.seq));
            }
        }
        best
    }

    /// The newest record that decodes, as a rebooting robot reads it.
    fn read<R: FlashRecord>(&self) -> Option<R> {
        let valid = |b: &[u8]| R::from_bytes(b).is_some();
        let (k, _) = self.newest_valid(&valid)?;
        R::from_bytes(&self.slots[k].bytes)
    }
}

/// The durable storage of one robot: a slot pair per record kind.
#[derive(Debug, Clone, Default)]
pub struct Flash<const GOALS: usize> {
    swap: Slots,
    sealer: Slots,
    opener: Slots,
}

impl<const GOALS: usize> Flash<GOALS> {
    /// Flash holding `records` as their first writes.
    pub fn with(records: &BootRecords<GOALS>) -> Self {
        let mut f = Flash {
            swap: Slots::default(),
            sealer: Slots::default(),
            opener: Slots::default(),
        };
        f.write(&Persist::Swap(records.swap));
        f.write(&Persist::Sealer(records.link.sealer));
        f.write(&Persist::Opener(records.link.opener.clone()));
        f
    }

    /// The encoding of `record`, as flash would hold it.
    pub fn bytes_of(record: &Persist<GOALS>) -> Vec<u8> {
        match record {
            Persist::Swap(r) => r.to_bytes(),
            Persist::Sealer(r) => r.to_bytes(),
            Persist::Opener(r) => r.to_bytes(),
        }
    }

    /// Writes `record` to its older slot.
    pub fn write(&mut self, record: &Persist<GOALS>) {
        self.write_torn(record, usize::MAX);
    }

    /// Writes `record` to its older slot, but keeps only its first `keep`
    /// bytes, as when power fails mid-write.
    pub fn write_torn(&mut self, record: &Persist<GOALS>, keep: usize) {
        let bytes = Self::bytes_of(record);
        match record {
            Persist::Swap(_) => self
                .swap
                .write(&bytes, keep, |b| DurableRecord::from_bytes(b).is_some()),
            Persist::Sealer(_) => self
                .sealer
                .write(&bytes, keep, |b| SealerRecord::from_bytes(b).is_some()),
            Persist::Opener(_) => self
                .opener
                .write(&bytes, keep, |b| OpenerRecord::<GOALS>::from_bytes(b).is_some()),
        }
    }

    /// The newest swap record that decodes.
    pub fn read(&self) -> Option<DurableRecord> {
        self.swap.read()
    }

    /// Everything a rebooting robot reads back; `None` if any record kind
    /// has no valid slot (which two slots and whole first writes rule out).
    pub fn boot_records(&self) -> Option<BootRecords<GOALS>> {
        Some(BootRecords {
            swap: self.swap.read()?,
            link: LinkRecords {
                sealer: self.sealer.read()?,
                opener: self.opener.read()?,
            },
        })
    }

    /// Records written so far, of every kind.
    pub fn writes(&self) -> u64 {
        self.swap.writes + self.sealer.writes + self.opener.writes
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::{GoalId, RobotId};

    type F = Flash<8>;

    fn fresh(goal: u16) -> F {
        F::with(&BootRecords::fresh(RobotId(0), GoalId(goal), 4).unwrap())
    }

    fn swap(goal: u16) -> Persist<8> {
        Persist::Swap(DurableRecord::new(GoalId(goal)))
    }

    #[test]
    fn test_newest_slot_wins() {
        let mut f = fresh(1);
        f.write(&swap(2));
        f.write(&swap(3));
        assert_eq!(f.read().map(|r| r.goal), Some(GoalId(3)));
    }

    #[test]
    fn test_repeated_torn_writes_never_lose_the_last_good_record() {
        let mut f = fresh(1);
        for k in 0..10 {
            f.write_torn(&swap(9), k);
            assert_eq!(f.read().map(|r| r.goal), Some(GoalId(1)), "after {} torn writes", k + 1);
        }
        f.write(&swap(4));
        assert_eq!(f.read().map(|r| r.goal), Some(GoalId(4)));
    }

    #[test]
    fn test_torn_write_recovers_the_previous_record() {
        let mut f = fresh(1);
        f.write(&swap(2));
        for keep in 0..RECORD_MAX {
            let mut g = f.clone();
            g.write_torn(&swap(3), keep);
            let got = g.read().map(|r| r.goal);
            assert!(got == Some(GoalId(2)) || got == Some(GoalId(3)), "keep {keep}: {got:?}");
        }
        // A torn write that cut the record short is never taken.
        let mut g = f.clone();
        g.write_torn(&swap(3), 2);
        assert_eq!(g.read().map(|r| r.goal), Some(GoalId(2)));
    }

    #[test]
    fn test_link_records_recover_independently_of_the_swap_record() {
        let mut f = fresh(1);
        let first = f.boot_records().unwrap();
        f.write(&Persist::Sealer(SealerRecord { reserved: 64 }));
        let mut marks = first.link.opener.clone();
        marks.peers[0].mark = 128;
        f.write(&Persist::Opener(marks.clone()));
        // A torn write of each link record keeps the previous one, and the
        // swap record is untouched by either.
        let opener_len = F::bytes_of(&Persist::Opener(marks.clone())).len();
        for keep in 0..opener_len {
            let mut g = f.clone();
            g.write_torn(
                &Persist::Sealer(SealerRecord { reserved: 128 }),
                keep.min(SEALER_RECORD_LEN - 1),
            );
            let mut m2 = marks.clone();
            m2.peers[1].mark = 64;
            g.write_torn(&Persist::Opener(m2), keep);
            let b = g.boot_records().unwrap();
            assert_eq!(b.link.sealer, SealerRecord { reserved: 64 }, "keep {keep}");
            assert_eq!(b.link.opener, marks, "keep {keep}");
            assert_eq!(b.swap, first.swap);
        }
        assert_eq!(f.writes(), 5);
    }
}
