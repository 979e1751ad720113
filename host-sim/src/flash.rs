//! A robot's simulated flash: two record slots written alternately, each with
//! a slot sequence number, so a torn write loses at most the newest record and
//! recovery takes the newest slot that decodes (its checksum is inside the
//! record encoding, `protocol::record`).

use protocol::record::{DurableRecord, RECORD_MAX};

/// One slot: sequence number and encoded record bytes.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
struct Slot {
    seq: u32,
    bytes: Vec<u8>,
}

/// Two-slot durable storage of one robot.
#[derive(Debug, Clone, Default)]
pub struct Flash {
    slots: [Slot; 2],
    writes: u64,
}

impl Flash {
    /// Flash holding `record` as its first write.
    pub fn with(record: &DurableRecord) -> Self {
        let mut f = Flash::default();
        f.write(record);
        f
    }

    /// Writes `record` to the older slot.
    pub fn write(&mut self, record: &DurableRecord) {
        self.write_torn(record, usize::MAX);
    }

    /// Writes `record` to the older slot, but keeps only its first `keep`
    /// bytes, as when power fails mid-write.
    pub fn write_torn(&mut self, record: &DurableRecord, keep: usize) {
        let mut buf = [0u8; RECORD_MAX];
        let len = record.encode(&mut buf).unwrap_or(0);
        // Never overwrite the newest record that is valid: after a torn write
        // the torn slot is the one to reuse, whatever its sequence number.
        let (target, seq) = match self.newest_valid() {
            Some((k, seq, _)) => (1 - k, seq.wrapping_add(1)),
            None => (0, self.slots.iter().map(|s| s.seq).max().unwrap_or(0).wrapping_add(1)),
        };
        self.slots[target] = Slot {
            seq,
            bytes: buf[..len.min(keep)].to_vec(),
        };
        self.writes += 1;
    }

    /// The newest record that decodes, as a rebooting robot reads it.
    pub fn read(&self) -> Option<DurableRecord> {
        self.newest_valid().map(|(_, _, r)| r)
    }

    /// Slot index, sequence number and record of the newest valid slot.
    fn newest_valid(&self) -> Option<(usize, u32, DurableRecord)> {
        let mut best: Option<(usize, u32, DurableRecord)> = None;
        for (k, s) in self.slots.iter().enumerate() {
            if let Ok(r) = DurableRecord::decode(&s.bytes)
                && best.is_none_or(|(_, seq, _)| s.seq > seq)
            {
                best = Some((k, s.seq, r));
            }
        }
        best
    }

    /// Records written so far.
    pub fn writes(&self) -> u64 {
        self.writes
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::GoalId;

    #[test]
    fn test_newest_slot_wins() {
        let mut f = Flash::with(&DurableRecord::new(GoalId(1)));
        f.write(&DurableRecord::new(GoalId(2)));
        f.write(&DurableRecord::new(GoalId(3)));
        assert_eq!(f.read().map(|r| r.goal), Some(GoalId(3)));
    }

    #[test]
    fn test_repeated_torn_writes_never_lose_the_last_good_record() {
        let mut f = Flash::with(&DurableRecord::new(GoalId(1)));
        for k in 0..10 {
            f.write_torn(&DurableRecord::new(GoalId(9)), k);
            assert_eq!(f.read().map(|r| r.goal), Some(GoalId(1)), "after {} torn writes", k + 1);
        }
        f.write(&DurableRecord::new(GoalId(4)));
        assert_eq!(f.read().map(|r| r.goal), Some(GoalId(4)));
    }

    #[test]
    fn test_torn_write_recovers_the_previous_record() {
        let mut f = Flash::with(&DurableRecord::new(GoalId(1)));
        f.write(&DurableRecord::new(GoalId(2)));
        for keep in 0..RECORD_MAX {
            let mut g = f.clone();
            g.write_torn(&DurableRecord::new(GoalId(3)), keep);
            let got = g.read().map(|r| r.goal);
            assert!(got == Some(GoalId(2)) || got == Some(GoalId(3)), "keep {keep}: {got:?}");
        }
        // A torn write that cut the record short is never taken.
        let mut g = f.clone();
        g.write_torn(&DurableRecord::new(GoalId(3)), 2);
        assert_eq!(g.read().map(|r| r.goal), Some(GoalId(2)));
    }
}
