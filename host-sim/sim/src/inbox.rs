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

use crate::deliveries::Deliveries;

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
    /// (index in the round's deliveries, its source: [`Deliveries::at`]).
    entries: Vec<(u32, u32)>,
}

/// Every delivery of a round by receiver ([`Inbox::sort`]).
#[derive(Debug, Default)]
pub struct Inbox {
    parts: Vec<Part>,
}

impl Inbox {
    /// Sorts `deliveries` by receiver, for receivers `0..n` (a delivery to
    /// another is left out), each entry the delivery's index and source.
    /// A part takes whole sources (a broadcast's copies stay together).
    pub fn sort(n: usize, deliveries: &Deliveries) -> Self {
        use rayon::prelude::*;
        let count = deliveries.len().div_ceil(PART_MIN).clamp(1, MAX_PARTS);
        let per = deliveries.len().div_ceil(count).max(1);
        let bounds: Vec<usize> = (0..=count).map(|p| first_source_from(deliveries, p * per)).collect();
        let parts = bounds
            .par_windows(2)
            .map(|w| Part::sort(n, deliveries, w[0], w[1]))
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

/// The first source whose first delivery is at index `k` or later (the
/// number of sources if none is).
fn first_source_from(deliveries: &Deliveries, k: usize) -> usize {
    let (mut lo, mut hi) = (0, deliveries.source_count());
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        if deliveries.first_of(mid) < k {
            lo = mid + 1;
        } else {
            hi = mid;
        }
    }
    lo
}

impl Part {
    /// The stable counting sort of the deliveries of sources `from..to`,
    /// reading each source's receivers twice (16 bytes a copy).
    fn sort(n: usize, deliveries: &Deliveries, from: usize, to: usize) -> Self {
        let sources = || deliveries.sources(from).take(to.saturating_sub(from));
        let mut start = vec![0u32; n + 1];
        for (_, _, source) in sources() {
            for r in source.receivers() {
                if let Some(c) = start.get_mut(r.index() + 1) {
                    *c += 1;
                }
            }
        }
        for i in 0..n {
            start[i + 1] += start[i];
        }
        // One cursor per receiver: none for a robot beyond the fleet.
        let mut fill = start[..n].to_vec();
        let mut entries = vec![(0u32, 0u32); start[n] as usize];
        for (src, first, source) in sources() {
            for (j, r) in source.receivers().enumerate() {
                if let Some(f) = fill.get_mut(r.index()) {
                    if let Some(e) = entries.get_mut(*f as usize) {
                        *e = ((first + j) as u32, src as u32);
                    }
                    *f += 1;
                }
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
    use crate::fleet::Delivery;
    use crate::network::{Packet, Receivers};
    use protocol::{Instant, RobotId};

    /// Whatever the number of parts, each receiver finds its own deliveries,
    /// and only those, in the order of the round, each with its own source;
    /// deliveries to receivers beyond `n` are left out.
    #[test]
    fn test_each_receiver_finds_its_deliveries_in_order_with_their_sources() {
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut rnd = move |m: u64| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x % m
        };
        for copies in [
            0usize,
            1,
            5,
            PART_MIN - 1,
            PART_MIN,
            PART_MIN + 1,
            3 * PART_MIN + 7,
            9 * PART_MIN,
        ] {
            let n = 1 + copies % 97;
            let (mut packets, mut made) = (Vec::new(), 0);
            while made < copies {
                let len = (1 + rnd(300) as usize).min(copies - made);
                let to: Vec<(RobotId, f64)> = (0..len).map(|_| (RobotId(rnd(n as u64 + 3) as u16), 1.0)).collect();
                packets.push(Packet {
                    deliver_at: Instant::from_millis(0),
                    seq: made as u64,
                    from: RobotId(0),
                    to: if len == 1 {
                        Receivers::One(to[0].0)
                    } else {
                        Receivers::Many(to.into())
                    },
                    bytes: [1u8].into(),
                });
                made += len;
            }
            let injected: Vec<Delivery> = (0..copies % 5)
                .map(|_| Delivery {
                    seq: None,
                    from: RobotId(1),
                    to: RobotId(rnd(n as u64) as u16),
                    bytes: &[],
                    attack: None,
                })
                .collect();
            let deliveries = Deliveries::new(&packets, injected);
            let inbox = Inbox::sort(n, &deliveries);
            // One part below two parts' worth, more above, never more than MAX_PARTS.
            let parts = inbox.parts.len();
            assert!(
                parts <= MAX_PARTS && (parts > 1) == (deliveries.len() > PART_MIN),
                "{copies} in {parts}"
            );
            let all: Vec<Delivery> = deliveries.iter().collect();
            for i in 0..n + 3 {
                let want: Vec<u32> = (0..all.len())
                    .filter(|&k| i < n && all[k].to.index() == i)
                    .map(|k| k as u32)
                    .collect();
                let got: Vec<u32> = inbox.of(i).map(|e| e.0).collect();
                assert_eq!(got, want, "receiver {i} of {n}, {copies} copies");
                assert_eq!(inbox.has(i), !want.is_empty());
                for &(k, src) in inbox.of(i) {
                    let d = deliveries.at(src as usize, k as usize).expect("its source has it");
                    assert_eq!((d.seq, d.to), (all[k as usize].seq, all[k as usize].to));
                }
            }
        }
    }
}
