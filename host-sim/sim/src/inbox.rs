//! A round's deliveries sorted by receiver, on every core.
//!
//! A large swarm's round hands tens of thousands of copies to thousands of
//! receivers, each of which must take its own in the radio's order. One
//! stable counting sort of all of them is a serial pass that one core makes
//! while the others wait. Here the deliveries are cut into a few contiguous
//! parts, each sorted on its own core; a receiver's deliveries are then its
//! entries in part 0, then in part 1, and so on, which is the radio's order
//! again, as the parts follow one another. The order does not depend on how
//! many parts there are, so the run does not depend on the thread count.

use crate::fleet::Delivery;

/// Deliveries a part holds at least (a smaller round is one part: sorting
/// it is quicker than handing it to another core).
const PART_MIN: usize = 8192;

/// At most this many parts (each costs a receiver's turn one more slice).
pub const MAX_PARTS: usize = 4;

/// One part's counting sort: its entries by receiver, each receiver's in
/// the radio's order.
#[derive(Debug, Default)]
struct Part {
    /// Receiver `i`'s entries are `entries[start[i]..start[i + 1]]`.
    start: Vec<u32>,
    /// (index in the round's deliveries, its tag).
    entries: Vec<(u32, u32)>,
}

/// Every delivery of a round by receiver ([`Inbox::sort`]).
#[derive(Debug, Default)]
pub struct Inbox {
    parts: Vec<Part>,
}

impl Inbox {
    /// Sorts `deliveries` by receiver, for receivers `0..n` (a delivery to
    /// another is left out), each entry the delivery's index and its tag:
    /// `tags(first)` yields the tags of the deliveries from index `first`
    /// on, one for each in turn.
    pub fn sort<I, F>(n: usize, deliveries: &[Delivery], tags: F) -> Self
    where
        F: Fn(usize) -> I + Sync,
        I: Iterator<Item = u32>,
    {
        use rayon::prelude::*;
        let count = deliveries.len().div_ceil(PART_MIN).clamp(1, MAX_PARTS);
        let per = deliveries.len().div_ceil(count).max(1);
        let parts = deliveries
            .par_chunks(per)
            .enumerate()
            .map(|(p, part)| Part::sort(n, p * per, part, tags(p * per)))
            .collect();
        Self { parts }
    }

    /// Receiver `i`'s entries, in the radio's order.
    pub fn of(&self, i: usize) -> impl Iterator<Item = &(u32, u32)> + '_ {
        self.parts.iter().flat_map(move |p| p.of(i))
    }

    /// Whether receiver `i` has any delivery.
    pub fn has(&self, i: usize) -> bool {
        self.parts.iter().any(|p| !p.of(i).is_empty())
    }
}

impl Part {
    /// The stable counting sort of `part`, which starts at index `first` of
    /// the round's deliveries, with their `tags`. Each delivery is read
    /// once (48 bytes; its receiver, 4).
    fn sort(n: usize, first: usize, part: &[Delivery], tags: impl Iterator<Item = u32>) -> Self {
        let mut start = vec![0u32; n + 1];
        let mut to = Vec::with_capacity(part.len());
        for d in part {
            let i = d.to.index();
            to.push(i as u32);
            if let Some(c) = start.get_mut(i + 1) {
                *c += 1;
            }
        }
        for i in 0..n {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut entries = vec![(0u32, 0u32); start[n] as usize];
        for ((k, &i), tag) in to.iter().enumerate().zip(tags) {
            if let Some(f) = fill.get_mut(i as usize).filter(|_| (i as usize) < n) {
                if let Some(e) = entries.get_mut(*f as usize) {
                    *e = ((first + k) as u32, tag);
                }
                *f += 1;
            }
        }
        Self { start, entries }
    }

    fn of(&self, i: usize) -> &[(u32, u32)] {
        match (self.start.get(i), self.start.get(i + 1)) {
            (Some(&a), Some(&b)) => self.entries.get(a as usize..b as usize).unwrap_or(&[]),
            _ => &[],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::RobotId;

    fn delivery(to: u16) -> Delivery<'static> {
        Delivery {
            seq: None,
            from: RobotId(0),
            to: RobotId(to),
            bytes: &[],
            attack: None,
        }
    }

    /// Whatever the number of parts, each receiver finds its own deliveries,
    /// and only those, in the order of the round, each with its own tag;
    /// deliveries to receivers beyond `n` are left out.
    #[test]
    fn test_each_receiver_finds_its_deliveries_in_order_with_their_tags() {
        let mut x = 0x2545_f491_4f6c_dd1du64;
        for len in [
            0usize,
            1,
            5,
            PART_MIN - 1,
            PART_MIN,
            PART_MIN + 1,
            3 * PART_MIN + 7,
            9 * PART_MIN,
        ] {
            let n = 1 + len % 97;
            let to: Vec<u16> = (0..len)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    (x % (n as u64 + 3)) as u16
                })
                .collect();
            let deliveries: Vec<Delivery> = to.iter().map(|&t| delivery(t)).collect();
            let tag = |k: usize| (k as u32).wrapping_mul(2_654_435_761);
            let inbox = Inbox::sort(n, &deliveries, |first| (first..).map(tag));
            // One part below two parts' worth, more above, never more than MAX_PARTS.
            let parts = inbox.parts.len();
            assert!(
                parts <= MAX_PARTS && (parts > 1) == (len > PART_MIN),
                "{len} in {parts}"
            );
            for i in 0..n + 3 {
                let want: Vec<(u32, u32)> = (0..len)
                    .filter(|&k| i < n && usize::from(to[k]) == i)
                    .map(|k| (k as u32, tag(k)))
                    .collect();
                let got: Vec<(u32, u32)> = inbox.of(i).copied().collect();
                assert_eq!(got, want, "receiver {i} of {n}, {len} deliveries");
                assert_eq!(inbox.has(i), !want.is_empty());
            }
        }
    }
}
