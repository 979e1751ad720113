//! The simulated radio: postcard frames as bytes, delivered in lockstep.
//!
//! Every frame sent at t is either dropped (loss, out of range) or scheduled
//! for delivery at t + latency (+ a uniform jitter, which also reorders), and
//! may be duplicated. Latency 0 means "within the same control tick": the
//! world then runs delivery rounds inside the tick until nothing is in flight,
//! so an exchange can complete between two control steps, as in the paper's
//! simulations (Section 10: "no communication delay").
//!
//! The network draws from its own seeded stream, so adding a fault knob does
//! not change the robots' initial state.

use crate::channel::{Admit, Channel, ChannelConfig, ChannelReport};
use protocol::{Duration, Instant, RobotId};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// Knobs of the simulated radio.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetConfig {
    /// One-way latency.
    pub latency: Duration,
    /// Extra uniform delay in [0, jitter]; frames can overtake each other.
    pub jitter: Duration,
    /// Probability that a frame is lost.
    pub loss: f64,
    /// Probability that a delivered frame arrives twice.
    pub duplicate: f64,
    /// Robots farther apart than this cannot talk (None: no limit).
    pub range_m: Option<f64>,
    /// A shared channel of finite capacity (crate::channel); None: the
    /// paper's ideal radio, every frame on the air at once.
    pub channel: Option<ChannelConfig>,
}

impl NetConfig {
    /// No loss, no delay, no range limit: the paper's assumption.
    pub const IDEAL: NetConfig = NetConfig {
        latency: Duration::ZERO,
        jitter: Duration::ZERO,
        loss: 0.0,
        duplicate: 0.0,
        range_m: None,
        channel: None,
    };
}

/// One frame in flight: to one receiver, or (a broadcast over links that
/// neither lose, duplicate nor delay a copy on its own) to many at once.
#[derive(Debug, Clone, PartialEq)]
pub struct Packet {
    /// When it arrives.
    pub deliver_at: Instant,
    /// Tie-break: order of sending, so delivery order is deterministic. The
    /// copies of a packet to many have the numbers from here on, one each.
    pub seq: u64,
    /// Sender.
    pub from: RobotId,
    /// Receiver(s).
    pub to: Receivers,
    /// The encoded frame, shared by every copy of it in flight (a
    /// broadcast is one allocation, not one per receiver).
    pub bytes: Arc<[u8]>,
}

/// A broadcast's receivers, (id, distance at sending), as its sender keeps
/// them and a [`Packet`] to many shares them.
pub type Hearers = Arc<[(RobotId, f64)]>;

/// Who a [`Packet`] goes to.
#[derive(Debug, Clone, PartialEq)]
pub enum Receivers {
    /// One robot.
    One(RobotId),
    /// Each of these (id, distance at sending), in this order: a broadcast
    /// whose copies would all have fared alike, kept as one entry instead of
    /// one per receiver (a dense swarm's broadcast has a hundred).
    Many(Hearers),
}

impl Packet {
    /// Every copy, as (send-order number, receiver), in send order.
    pub fn copies(&self) -> Copies<'_> {
        Copies {
            to: &self.to,
            seq: self.seq,
            k: 0,
        }
    }

    /// How many copies this is.
    pub(crate) fn len(&self) -> usize {
        match &self.to {
            Receivers::One(_) => 1,
            Receivers::Many(all) => all.len(),
        }
    }
}

/// The copies of a [`Packet`] ([`Packet::copies`]). A packet to one robot
/// is most packets, so its one copy is a match, not an iterator chain.
#[derive(Debug, Clone)]
pub struct Copies<'a> {
    to: &'a Receivers,
    seq: u64,
    k: usize,
}

impl Iterator for Copies<'_> {
    type Item = (u64, RobotId);

    fn next(&mut self) -> Option<(u64, RobotId)> {
        let to = match self.to {
            Receivers::One(to) => Some(*to).filter(|_| self.k == 0)?,
            Receivers::Many(all) => all.get(self.k)?.0,
        };
        let copy = (self.seq + self.k as u64, to);
        self.k += 1;
        Some(copy)
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = match self.to {
            Receivers::One(_) => 1,
            Receivers::Many(all) => all.len(),
        }
        .saturating_sub(self.k);
        (left, Some(left))
    }
}

impl ExactSizeIterator for Copies<'_> {}

/// Counters of what the radio did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct NetStats {
    /// Frames handed to the radio.
    pub frames_sent: u64,
    /// Bytes handed to the radio.
    pub bytes_sent: u64,
    /// Frames delivered (duplicates count twice).
    pub frames_delivered: u64,
    /// Frames lost to the loss probability.
    pub frames_lost: u64,
    /// Frames dropped because the robots were out of range.
    pub frames_out_of_range: u64,
    /// Frames dropped by a partition.
    pub frames_partitioned: u64,
    /// Extra copies delivered.
    pub frames_duplicated: u64,
    /// Of `frames_sent`, broadcast frames (beacons): each counts once sent,
    /// and its fate (delivered, lost, out of range) once per receiver.
    pub broadcasts: u64,
    /// Frames never transmitted: their sender's channel queue was full
    /// (crate::channel; 0 without a channel).
    pub frames_lost_to_capacity: u64,
}

/// The simulated radio network.
pub struct Network {
    config: NetConfig,
    /// Directed links cut by a partition: (from, to).
    blocked: std::collections::BTreeSet<(u16, u16)>,
    rng: ChaCha8Rng,
    in_flight: Vec<Packet>,
    /// Copies in `in_flight` (a packet to many counts once per receiver).
    copies_in_flight: usize,
    next_seq: u64,
    stats: NetStats,
    /// The shared medium, if the scenario has one (made once, at `new`).
    channel: Option<Channel>,
}

impl Network {
    /// A network whose random draws come from `seed`.
    pub fn new(config: NetConfig, seed: u64) -> Self {
        Self::with_robots(config, seed, 0)
    }

    /// As [`Network::new`], for `robots` robots (the channel's queues).
    pub fn with_robots(config: NetConfig, seed: u64, robots: usize) -> Self {
        // A stream distinct from the world's draws (which use `seed` directly).
        let rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6e65_7477_6f72_6b21);
        Network {
            // The channel draws nothing: the stream above is the same with it.
            channel: config.channel.map(|c| Channel::new(c, robots, config.range_m)),
            config,
            blocked: Default::default(),
            rng,
            in_flight: Vec::new(),
            copies_in_flight: 0,
            next_seq: 0,
            stats: NetStats::default(),
        }
    }

    /// The knobs in force.
    pub fn config(&self) -> &NetConfig {
        &self.config
    }

    /// Replaces the knobs (e.g. when faults heal); the channel made at `new`
    /// stays as it is.
    pub fn set_config(&mut self, config: NetConfig) {
        self.config = config;
    }

    /// Counters so far.
    pub fn stats(&self) -> &NetStats {
        &self.stats
    }

    /// The send-order number the next frame handed to the radio will get
    /// (frames a send keeps get the numbers from here on, one per copy).
    pub fn next_seq(&self) -> u64 {
        self.next_seq
    }

    /// Where the robots are now: who shares a medium with whom, with a range.
    pub fn set_positions(&mut self, positions: &[[f64; 2]]) {
        if let Some(c) = self.channel.as_mut() {
            c.set_positions(positions);
        }
    }

    /// The channel's figures up to `end` (None: the ideal radio).
    pub fn channel_report(&self, end: Instant) -> Option<ChannelReport> {
        self.channel.as_ref().map(|c| c.report(end))
    }

    /// Frames not yet delivered (each copy of a broadcast counts).
    pub fn in_flight(&self) -> usize {
        self.copies_in_flight
    }

    /// Hands a frame to the radio at `now`; `distance_m` is the distance between
    /// sender and receiver at that instant.
    pub fn send(&mut self, now: Instant, from: RobotId, to: RobotId, bytes: &[u8], distance_m: f64) {
        self.stats.frames_sent += 1;
        self.stats.bytes_sent += bytes.len() as u64;
        if let Some(on_air) = self.admit(now, from, bytes.len()) {
            self.copy_to(on_air, from, to, &Arc::from(bytes), distance_m);
        }
    }

    /// Hands a broadcast frame to the radio at `now`: one frame on the air
    /// (it takes the medium once), heard by each of `receivers` (id, distance
    /// at `now`) in range, each copy lost, duplicated and delayed on its own
    /// draws, in the order given.
    pub fn broadcast(&mut self, now: Instant, from: RobotId, bytes: &[u8], receivers: &[(RobotId, f64)]) {
        self.stats.frames_sent += 1;
        self.stats.bytes_sent += bytes.len() as u64;
        self.stats.broadcasts += 1;
        if let Some(on_air) = self.admit(now, from, bytes.len()) {
            let bytes: Arc<[u8]> = Arc::from(bytes);
            for &(to, distance_m) in receivers {
                self.copy_to(on_air, from, to, &bytes, distance_m);
            }
        }
    }

    /// [`Self::broadcast`] to receivers the caller keeps: when no copy can
    /// fare otherwise than the rest (no loss, duplication, jitter or
    /// partition, every receiver in range), the frame stays in flight as one
    /// packet to all of them, sharing `receivers`. That draws nothing and
    /// numbers the copies in order, so it is the per-copy broadcast exactly.
    pub fn broadcast_to(&mut self, now: Instant, from: RobotId, bytes: &[u8], receivers: &Hearers) {
        if !self.copies_alike(receivers) {
            return self.broadcast(now, from, bytes, receivers);
        }
        self.stats.frames_sent += 1;
        self.stats.bytes_sent += bytes.len() as u64;
        self.stats.broadcasts += 1;
        // The frame takes the medium whether or not anyone hears it.
        if let Some(on_air) = self.admit(now, from, bytes.len())
            && !receivers.is_empty()
        {
            self.in_flight.push(Packet {
                deliver_at: on_air + self.config.latency,
                seq: self.next_seq,
                from,
                to: Receivers::Many(Arc::clone(receivers)),
                bytes: Arc::from(bytes),
            });
            self.next_seq += receivers.len() as u64;
            self.copies_in_flight += receivers.len();
        }
    }

    /// True if [`Self::copy_to`] would take the same path, with no draw, for
    /// every one of `receivers`: one copy each, due at the same instant.
    fn copies_alike(&self, receivers: &[(RobotId, f64)]) -> bool {
        // copy_to's own test: a NaN probability draws nothing.
        let draws = |p: f64| p > 0.0;
        let c = &self.config;
        !draws(c.loss)
            && !draws(c.duplicate)
            && c.jitter.as_micros() == 0
            && self.blocked.is_empty()
            && receivers.iter().all(|&(_, d)| !c.range_m.is_some_and(|r| d > r))
    }

    /// The medium first, once per frame: when it goes on the air (or `None`:
    /// lost to capacity) whoever hears it; range, partitions and loss happen
    /// at the receivers.
    fn admit(&mut self, now: Instant, from: RobotId, len: usize) -> Option<Instant> {
        match self.channel.as_mut().map(|c| c.admit(now, from, len)) {
            Some(Admit::Lost) => {
                self.stats.frames_lost_to_capacity += 1;
                None
            }
            Some(Admit::Sent { at }) => Some(at),
            None => Some(now),
        }
    }

    /// One receiver's copy of a frame on the air from `on_air`: range,
    /// partition, loss, duplication, delay.
    fn copy_to(&mut self, on_air: Instant, from: RobotId, to: RobotId, bytes: &Arc<[u8]>, distance_m: f64) {
        if self.config.range_m.is_some_and(|r| distance_m > r) {
            self.stats.frames_out_of_range += 1;
            return;
        }
        if !self.blocked.is_empty() && self.blocked.contains(&(from.0, to.0)) {
            self.stats.frames_partitioned += 1;
            return;
        }
        if self.config.loss > 0.0 && self.rng.random_bool(self.config.loss.clamp(0.0, 1.0)) {
            self.stats.frames_lost += 1;
            return;
        }
        let copies = if self.config.duplicate > 0.0 && self.rng.random_bool(self.config.duplicate.clamp(0.0, 1.0)) {
            self.stats.frames_duplicated += 1;
            2
        } else {
            1
        };
        for _ in 0..copies {
            let jitter = if self.config.jitter.as_micros() > 0 {
                self.rng.random_range(0..=self.config.jitter.as_micros())
            } else {
                0
            };
            let deliver_at = on_air + self.config.latency + Duration::from_micros(jitter);
            self.in_flight.push(Packet {
                deliver_at,
                seq: self.next_seq,
                from,
                to: Receivers::One(to),
                bytes: Arc::clone(bytes),
            });
            self.next_seq += 1;
            self.copies_in_flight += 1;
        }
    }

    /// Removes and returns every frame due by `now`, in (delivery time, send
    /// order) order. A packet to many holds consecutive numbers and one
    /// delivery time, so its copies take their places in that order together.
    pub fn take_due(&mut self, now: Instant) -> Vec<Packet> {
        // Taken in send order, which is mostly delivery order already: the
        // (stable, run-aware) sort then has little left to do.
        let mut due: Vec<Packet> = self.in_flight.extract_if(.., |p| p.deliver_at <= now).collect();
        due.sort_by_key(|p| (p.deliver_at, p.seq));
        let copies: usize = due.iter().map(Packet::len).sum();
        self.copies_in_flight -= copies;
        self.stats.frames_delivered += copies as u64;
        due
    }

    /// Cuts (true) or heals (false) the directed link from → to.
    pub fn set_blocked(&mut self, from: RobotId, to: RobotId, blocked: bool) {
        if blocked {
            self.blocked.insert((from.0, to.0));
        } else {
            self.blocked.remove(&(from.0, to.0));
        }
    }

    /// Heals every partition.
    pub fn heal_partitions(&mut self) {
        self.blocked.clear();
    }

    /// Counts `copies` a broadcast's sender did not even list, because its
    /// caller knew them to be out of range (the world's radio lists).
    pub fn out_of_range(&mut self, copies: u64) {
        self.stats.frames_out_of_range += copies;
    }

    /// Drops every frame addressed to or sent by `robot` that is still in
    /// flight (used when a robot dies for good).
    pub fn forget(&mut self, robot: RobotId) {
        let mut kept = Vec::with_capacity(self.in_flight.len());
        for p in std::mem::take(&mut self.in_flight) {
            if p.from == robot {
                continue;
            }
            match &p.to {
                Receivers::One(to) if *to == robot => {}
                Receivers::One(_) => kept.push(p),
                // Into single copies, keeping their numbers, without robot's.
                Receivers::Many(all) if all.iter().any(|&(to, _)| to == robot) => {
                    kept.extend(p.copies().filter(|&(_, to)| to != robot).map(|(seq, to)| Packet {
                        seq,
                        to: Receivers::One(to),
                        ..p.clone()
                    }))
                }
                Receivers::Many(_) => kept.push(p),
            }
        }
        self.in_flight = kept;
        self.copies_in_flight = self.in_flight.iter().map(Packet::len).sum();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_ideal_delivers_everything_now_in_order() {
        let mut n = Network::new(NetConfig::IDEAL, 1);
        let t = Instant::from_millis(10);
        n.send(t, RobotId(0), RobotId(1), &[1], 100.0);
        n.send(t, RobotId(1), RobotId(0), &[2], 100.0);
        let due = n.take_due(t);
        assert_eq!(due.iter().map(|p| p.bytes[0]).collect::<Vec<_>>(), [1, 2]);
        assert_eq!(n.in_flight(), 0);
    }

    #[test]
    fn test_latency_range_loss_duplication() {
        let cfg = NetConfig {
            latency: Duration::from_millis(50),
            jitter: Duration::ZERO,
            loss: 0.0,
            duplicate: 0.0,
            range_m: Some(5.0),
            channel: None,
        };
        let mut n = Network::new(cfg, 1);
        let t = Instant::ZERO;
        n.send(t, RobotId(0), RobotId(1), &[1], 4.0);
        n.send(t, RobotId(0), RobotId(2), &[2], 6.0);
        assert!(n.take_due(Instant::from_millis(49)).is_empty());
        assert_eq!(n.take_due(Instant::from_millis(50)).len(), 1);
        assert_eq!(n.stats().frames_out_of_range, 1);

        let mut lossy = Network::new(
            NetConfig {
                loss: 0.3,
                duplicate: 0.5,
                ..NetConfig::IDEAL
            },
            7,
        );
        for _ in 0..10_000 {
            lossy.send(t, RobotId(0), RobotId(1), &[0; 10], 1.0);
        }
        let s = *lossy.stats();
        assert!((2_700..3_300).contains(&s.frames_lost), "{s:?}");
        assert!((3_200..3_800).contains(&s.frames_duplicated), "{s:?}");
        assert_eq!(
            lossy.take_due(t).len() as u64,
            10_000 - s.frames_lost + s.frames_duplicated
        );
    }

    /// Every copy of a packet to many, as (time, number, sender, receiver, frame).
    fn copies(due: &[Packet]) -> Vec<(Instant, u64, RobotId, RobotId, Vec<u8>)> {
        due.iter()
            .flat_map(|p| {
                p.copies()
                    .map(move |(seq, to)| (p.deliver_at, seq, p.from, to, p.bytes.to_vec()))
            })
            .collect()
    }

    /// A broadcast kept as one packet must reach the robots a per-copy one
    /// reaches, with the same numbers, times and counters, among unicasts
    /// and under latency; with loss it must still draw per copy.
    #[test]
    fn test_a_broadcast_kept_as_one_packet_is_the_per_copy_broadcast() {
        let receivers: Arc<[(RobotId, f64)]> = (2..40).map(|k| (RobotId(k), f64::from(k) / 8.0)).collect();
        let configs = [
            NetConfig::IDEAL,
            NetConfig {
                latency: Duration::from_millis(30),
                range_m: Some(5.0),
                ..NetConfig::IDEAL
            },
            NetConfig {
                loss: 0.4,
                duplicate: 0.2,
                ..NetConfig::IDEAL
            },
            NetConfig {
                range_m: Some(3.0),
                ..NetConfig::IDEAL
            },
            // A slow shared medium: the broadcasts queue, and some are lost to capacity.
            NetConfig {
                channel: Some(ChannelConfig {
                    bit_rate_bps: 20_000,
                    queue_frames: 2,
                    ..ChannelConfig::IEEE_802_15_4
                }),
                ..NetConfig::IDEAL
            },
        ];
        let nobody: Hearers = Arc::from([]);
        for (k, cfg) in configs.into_iter().enumerate() {
            let run = |kept: bool| {
                let mut n = Network::new(cfg, 9);
                let mut seen = Vec::new();
                for step in 0..4u64 {
                    let t = Instant::from_millis(10 * step);
                    n.send(t, RobotId(1), RobotId(0), &[7, step as u8], 1.0);
                    // A broadcast nobody hears still takes the medium.
                    for (to, frame) in [(&receivers, [9, step as u8]), (&nobody, [6, step as u8])] {
                        if kept {
                            n.broadcast_to(t, RobotId(0), &frame, to);
                        } else {
                            n.broadcast(t, RobotId(0), &frame, to);
                        }
                    }
                    n.send(t, RobotId(0), RobotId(3), &[8, step as u8], 1.0);
                    let in_flight = n.in_flight();
                    let due = n.take_due(Instant::from_millis(10 * step + 15));
                    seen.push((in_flight, copies(&due), n.in_flight()));
                }
                (
                    seen,
                    *n.stats(),
                    n.next_seq(),
                    n.channel_report(Instant::from_millis(100)),
                )
            };
            let (kept, per_copy) = (run(true), run(false));
            assert_eq!(kept, per_copy, "config {k}");
            if cfg.channel.is_some() {
                assert!(kept.1.frames_lost_to_capacity > 0, "the medium fills: {:?}", kept.1);
            }
            assert!(
                kept.0.iter().map(|s| s.1.len()).sum::<usize>() > 40,
                "config {k}: copies arrive"
            );
        }
        // Kept whole under the ideal link; per copy under loss or a receiver out of range.
        let mut n = Network::new(configs[0], 9);
        n.broadcast_to(Instant::ZERO, RobotId(0), &[1], &receivers);
        assert_eq!((n.in_flight.len(), n.in_flight()), (1, receivers.len()));
        for cfg in [configs[2], configs[3]] {
            let mut n = Network::new(cfg, 9);
            n.broadcast_to(Instant::ZERO, RobotId(0), &[1], &receivers);
            assert!(n.in_flight.iter().all(|p| p.len() == 1), "{cfg:?}");
        }
    }

    /// A robot forgotten drops out of the packets to many it was among,
    /// the other copies keep their numbers.
    #[test]
    fn test_forgetting_a_robot_takes_it_out_of_a_broadcast_in_flight() {
        let receivers: Arc<[(RobotId, f64)]> = (1..6).map(|k| (RobotId(k), 1.0)).collect();
        let mut n = Network::new(
            NetConfig {
                latency: Duration::from_millis(5),
                ..NetConfig::IDEAL
            },
            1,
        );
        n.broadcast_to(Instant::ZERO, RobotId(0), &[1], &receivers);
        n.broadcast_to(Instant::ZERO, RobotId(3), &[2], &[(RobotId(1), 1.0)].into());
        n.send(Instant::ZERO, RobotId(4), RobotId(3), &[3], 1.0);
        n.forget(RobotId(3));
        assert_eq!(n.in_flight(), 4);
        let due = n.take_due(Instant::from_millis(5));
        let got: Vec<(u64, u16, u8)> = copies(&due).into_iter().map(|c| (c.1, c.3.0, c.4[0])).collect();
        assert_eq!(got, [(0, 1, 1), (1, 2, 1), (3, 4, 1), (4, 5, 1)]);
        assert_eq!((n.in_flight(), n.stats().frames_delivered), (0, 4));
    }

    #[test]
    fn test_same_seed_same_fate() {
        let run = |seed| {
            let mut n = Network::new(
                NetConfig {
                    loss: 0.5,
                    jitter: Duration::from_millis(30),
                    ..NetConfig::IDEAL
                },
                seed,
            );
            for k in 0..100u8 {
                n.send(Instant::ZERO, RobotId(0), RobotId(1), &[k], 1.0);
            }
            n.take_due(Instant::from_millis(100))
                .into_iter()
                .map(|p| p.bytes[0])
                .collect::<Vec<_>>()
        };
        assert_eq!(run(3), run(3));
        assert_ne!(run(3), run(4));
    }
}
