//! A round's deliveries, kept as the packets they are copies of.
//!
//! In a dense swarm nearly every delivery is one of a broadcast's hundred
//! copies, which differ only in their receiver and send-order number. A list
//! of one [`Delivery`] per copy (40 bytes each, millions a simulated second
//! at 10 000 robots) would be written by one core and read back by the
//! others; instead a delivery is made when it is asked for, from its
//! packet's receiver list, and the list of the round is the packets due and
//! the attacker's injections after them.
//!
//! Each delivery has an index in the radio's order (the packets' copies in
//! turn, then the injections) and a source: its packet's index, or
//! `packets.len()` plus its injection's. A caller that walks the packets
//! ([`Deliveries::sources`]) finds both at once and later makes the delivery
//! from them ([`Deliveries::at`]) without a search.

use crate::fleet::Delivery;
use crate::network::{Packet, Receivers};
use protocol::RobotId;

/// The frames due in one round, in the radio's delivery order.
#[derive(Debug, Default)]
pub struct Deliveries<'a> {
    packets: &'a [Packet],
    /// The index of each packet's first copy, then the number of copies.
    first: Vec<usize>,
    injected: Vec<Delivery<'a>>,
}

/// Where a run of deliveries comes from ([`Deliveries::sources`]).
#[derive(Debug, Clone, Copy)]
pub enum Source<'s, 'a> {
    /// The copies of a packet, to its receivers in turn.
    Packet(&'s Packet),
    /// An injection.
    Injected(&'s Delivery<'a>),
}

impl<'a> Deliveries<'a> {
    /// The copies of `packets` in turn, then `injected`.
    pub fn new(packets: &'a [Packet], injected: Vec<Delivery<'a>>) -> Self {
        let mut first = Vec::with_capacity(packets.len() + 1);
        let mut k = 0;
        for p in packets {
            first.push(k);
            k += p.len();
        }
        first.push(k);
        Deliveries {
            packets,
            first,
            injected,
        }
    }

    /// How many deliveries there are.
    pub fn len(&self) -> usize {
        self.copies() + self.injected.len()
    }

    /// Whether there is none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The number of packet copies (the injections' indices follow them).
    fn copies(&self) -> usize {
        self.first.last().copied().unwrap_or(0)
    }

    /// The number of sources (packets, then injections).
    pub fn source_count(&self) -> usize {
        self.packets.len() + self.injected.len()
    }

    /// Delivery `k`, in the radio's order.
    pub fn get(&self, k: usize) -> Option<Delivery<'a>> {
        if k >= self.copies() {
            return self.injected.get(k - self.copies()).copied();
        }
        // The last packet whose first copy is at or before k.
        let src = self.first.partition_point(|&f| f <= k).checked_sub(1)?;
        self.at(src, k)
    }

    /// Delivery `k` of source `src` ([`Self::sources`]), or `None` if `k`
    /// is not one of its copies.
    pub fn at(&self, src: usize, k: usize) -> Option<Delivery<'a>> {
        let Some(p) = self.packets.get(src) else {
            let injected = self.injected.get(src - self.packets.len())?;
            return (k == self.copies() + src - self.packets.len()).then_some(*injected);
        };
        let j = k.checked_sub(*self.first.get(src)?)?;
        let to = match &p.to {
            Receivers::One(to) => Some(*to).filter(|_| j == 0)?,
            Receivers::Many(all) => all.get(j)?.0,
        };
        Some(copy_of(p, j, to))
    }

    /// Every delivery, in the radio's order.
    pub fn iter(&self) -> impl Iterator<Item = Delivery<'a>> + '_ {
        let packets = self.packets;
        packets
            .iter()
            .flat_map(|p| p.copies().enumerate().map(move |(j, (_, to))| copy_of(p, j, to)))
            .chain(self.injected.iter().copied())
    }

    /// The sources of the deliveries from source `src` on, each with its
    /// index (in [`Self::at`]'s numbering) and that of its first delivery.
    pub fn sources(&self, src: usize) -> impl Iterator<Item = (usize, usize, Source<'_, 'a>)> + '_ {
        let from = src.min(self.packets.len());
        let packets = (from..)
            .zip(self.packets.get(from..).unwrap_or(&[]))
            .zip(self.first.get(from..).unwrap_or(&[]))
            .map(|((s, p), &first)| (s, first, Source::Packet(p)));
        let (copies, skipped) = (self.copies(), src.saturating_sub(self.packets.len()));
        let injected = (self.packets.len()..)
            .zip(copies..)
            .zip(&self.injected)
            .skip(skipped)
            .map(|((s, first), d)| (s, first, Source::Injected(d)));
        packets.chain(injected)
    }

    /// The index of the first delivery of source `src` (the number of
    /// deliveries for `src` past the last).
    pub fn first_of(&self, src: usize) -> usize {
        // `first` ends with the number of copies: the first injection's index.
        match self.first.get(src) {
            Some(&k) => k,
            None => self.copies() + src.saturating_sub(self.packets.len()).min(self.injected.len()),
        }
    }

    /// Each packet that is a broadcast's copies to more than one receiver,
    /// with its source index.
    pub fn broadcasts(&self) -> impl Iterator<Item = (usize, &Packet)> + '_ {
        self.packets.iter().enumerate().filter(|(_, p)| p.len() > 1)
    }
}

/// Copy `j` of packet `p`, to `to`.
fn copy_of(p: &Packet, j: usize, to: RobotId) -> Delivery<'_> {
    Delivery {
        seq: Some(p.seq + j as u64),
        from: p.from,
        to,
        bytes: &p.bytes,
        attack: None,
    }
}

impl Source<'_, '_> {
    /// The receivers of this source's deliveries, in turn.
    pub fn receivers(&self) -> impl Iterator<Item = RobotId> + '_ {
        let (one, many): (Option<RobotId>, &[(RobotId, f64)]) = match *self {
            Source::Packet(p) => match &p.to {
                Receivers::One(to) => (Some(*to), &[]),
                Receivers::Many(all) => (None, all),
            },
            Source::Injected(d) => (Some(d.to), &[]),
        };
        one.into_iter().chain(many.iter().map(|&(to, _)| to))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::Instant;

    fn packets() -> Vec<Packet> {
        let many = |ids: &[u16]| Receivers::Many(ids.iter().map(|&i| (RobotId(i), 1.0)).collect());
        [
            (10, 7, many(&[4, 2, 9])),
            (13, 5, Receivers::One(RobotId(1))),
            (14, 3, many(&[0])),
            (15, 8, many(&[6, 5])),
        ]
        .into_iter()
        .map(|(seq, from, to)| Packet {
            deliver_at: Instant::from_millis(3),
            seq,
            from: RobotId(from),
            to,
            bytes: [from as u8, 1].into(),
        })
        .collect()
    }

    fn key(d: Delivery) -> (Option<u64>, RobotId, RobotId, Vec<u8>, bool) {
        (d.seq, d.from, d.to, d.bytes.to_vec(), d.attack.is_some())
    }

    /// The deliveries are the packets' copies in turn, then the injections;
    /// each is found again by its index, and by its source and index, and
    /// the sources name the same receivers and first indices.
    #[test]
    fn test_every_delivery_is_found_by_its_index_and_by_its_source() {
        let packets = packets();
        let injected = vec![Delivery {
            seq: None,
            from: RobotId(2),
            to: RobotId(3),
            bytes: &[9, 9],
            attack: Some(crate::adversary::Attack::Replay),
        }];
        let all = Deliveries::new(&packets, injected.clone());
        let want: Vec<_> = packets
            .iter()
            .flat_map(|p| {
                p.copies()
                    .map(move |(seq, to)| (Some(seq), p.from, to, p.bytes.to_vec(), false))
            })
            .chain(injected.iter().map(|&d| key(d)))
            .collect();
        assert_eq!(all.len(), 8);
        assert_eq!(all.iter().map(key).collect::<Vec<_>>(), want);
        assert_eq!(
            (0..all.len()).map(|k| all.get(k).map(key)).collect::<Vec<_>>(),
            want.iter().cloned().map(Some).collect::<Vec<_>>()
        );
        assert!(all.get(all.len()).is_none());
        let mut k = 0;
        for (src, first, source) in all.sources(0) {
            assert_eq!(first, k);
            assert_eq!(all.first_of(src), first);
            for (j, to) in source.receivers().enumerate() {
                let d = all.at(src, first + j).expect("its own copy");
                assert_eq!(key(d), want[k]);
                assert_eq!(d.to, to);
                k += 1;
            }
            assert!(all.at(src, k).is_none(), "source {src} has no copy {k}");
        }
        assert_eq!(k, all.len());
        assert_eq!(all.source_count(), 5);
        assert_eq!(all.first_of(5), all.len());
        assert_eq!(all.sources(3).map(|s| s.0).collect::<Vec<_>>(), [3, 4]);
        assert_eq!(all.broadcasts().map(|b| b.0).collect::<Vec<_>>(), [0, 3]);
        assert!(Deliveries::new(&[], Vec::new()).is_empty());
        assert!(!Deliveries::new(&[], injected).is_empty());
    }
}
