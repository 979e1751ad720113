//! A robot's simulated flash. Each durable record the agent keeps (the swap
//! record, and the authenticated link's sealer record) has its
//! own pair of slots, written alternately, each with a slot sequence number,
//! so a torn write loses at most that record's newest version and recovery
//! takes the newest slot that decodes (every record carries its own version
//! byte and CRC-32, `protocol::record` and `protocol::auth`).

use firmware::agent::{BootRecords, Persist};
use protocol::auth::{SEALER_RECORD_LEN, SealerRecord};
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
pub struct Flash {
    swap: Slots,
    sealer: Slots,
    /// Every sealer record this flash held whole, oldest first: the images a
    /// board can be restored from ([`Flash::restore_link`]).
    sealer_images: Vec<SealerRecord>,
}

impl Flash {
    /// Flash holding `records` as their first writes.
    pub fn with(records: &BootRecords) -> Self {
        let mut f = Flash::default();
        f.write(&Persist::Swap(records.swap));
        f.write(&Persist::Sealer(records.sealer));
        f
    }

    /// The encoding of `record`, as flash would hold it.
    pub fn bytes_of(record: &Persist) -> Vec<u8> {
        match record {
            Persist::Swap(r) => r.to_bytes(),
            Persist::Sealer(r) => r.to_bytes(),
        }
    }

    /// Writes `record` to its older slot.
    pub fn write(&mut self, record: &Persist) {
        self.write_torn(record, usize::MAX);
    }

    /// Writes `record` to its older slot, but keeps only its first `keep`
    /// bytes, as when power fails mid-write.
    pub fn write_torn(&mut self, record: &Persist, keep: usize) {
        let bytes = Self::bytes_of(record);
        if let Persist::Sealer(r) = record
            && keep >= bytes.len()
        {
            self.sealer_images.push(*r);
        }
        match record {
            Persist::Swap(_) => self
                .swap
                .write(&bytes, keep, |b| DurableRecord::from_bytes(b).is_some()),
            Persist::Sealer(_) => self
                .sealer
                .write(&bytes, keep, |b| SealerRecord::from_bytes(b).is_some()),
        }
    }

    /// The newest swap record that decodes.
    pub fn read(&self) -> Option<DurableRecord> {
        self.swap.read()
    }

    /// Everything a rebooting robot reads back, with `entropy`, the boot's
    /// fresh randomness (never from flash); `None` if a record kind has no
    /// valid slot (which two slots and whole first writes rule out).
    pub fn boot_records(&self, entropy: u64) -> Option<BootRecords> {
        Some(BootRecords {
            swap: self.swap.read()?,
            sealer: self.sealer.read()?,
            entropy,
        })
    }

    /// The link's region erased, as a full chip erase at re-flashing leaves
    /// it: the firmware then boots its sealer from [`SealerRecord::FRESH`]
    /// (modelled as that record written whole). Only the link's region: a
    /// wiped swap record would double-assign goals, which no part of this
    /// design recovers from (`protocol::auth`, "What this does not give").
    pub fn wipe_link(&mut self) {
        self.sealer = Slots::default();
        self.write(&Persist::Sealer(SealerRecord::FRESH));
    }

    /// The link's region restored from image `k` (modulo their number) of
    /// those it held, as a board restored from an old backup; the swap
    /// record is kept, as in [`wipe_link`](Self::wipe_link). Returns the
    /// record restored.
    pub fn restore_link(&mut self, k: usize) -> SealerRecord {
        let image = match self.sealer_images.len() {
            0 => SealerRecord::FRESH,
            n => self.sealer_images[k % n],
        };
        self.sealer = Slots::default();
        self.write(&Persist::Sealer(image));
        image
    }

    /// Records written so far, of every kind.
    pub fn writes(&self) -> u64 {
        self.swap.writes + self.sealer.writes
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::GoalId;

    type F = Flash;

    fn fresh(goal: u16) -> F {
        F::with(&BootRecords::fresh(GoalId(goal), 0))
    }

    fn swap(goal: u16) -> Persist {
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
    fn test_sealer_record_recovers_independently_of_the_swap_record() {
        let mut f = fresh(1);
        let first = f.boot_records(0).unwrap();
        f.write(&Persist::Sealer(SealerRecord { reserved: 1 << 16 }));
        // A torn write of the sealer record keeps the previous one, and the
        // swap record is untouched by it.
        for keep in 0..SEALER_RECORD_LEN {
            let mut g = f.clone();
            g.write_torn(&Persist::Sealer(SealerRecord { reserved: 2 << 16 }), keep);
            let b = g.boot_records(0).unwrap();
            assert_eq!(b.sealer, SealerRecord { reserved: 1 << 16 }, "keep {keep}");
            assert_eq!(b.swap, first.swap);
        }
        assert_eq!(f.writes(), 3);
    }

    #[test]
    fn test_wipe_and_restore_set_only_the_link_back() {
        let mut f = fresh(1);
        f.write(&swap(2));
        for k in 1..4 {
            f.write(&Persist::Sealer(SealerRecord { reserved: k << 16 }));
        }
        // A torn write is no image to restore from.
        f.write_torn(&Persist::Sealer(SealerRecord { reserved: 9 << 16 }), 3);
        f.wipe_link();
        let b = f.boot_records(7).unwrap();
        assert_eq!((b.sealer, b.swap.goal, b.entropy), (SealerRecord::FRESH, GoalId(2), 7));
        // Images: FRESH (first write), 1, 2, 3, then FRESH again (the wipe).
        assert_eq!(f.restore_link(2), SealerRecord { reserved: 2 << 16 });
        assert_eq!(f.boot_records(0).unwrap().sealer, SealerRecord { reserved: 2 << 16 });
        assert_eq!(f.read().map(|r| r.goal), Some(GoalId(2)));
    }
}
