//! A shared radio channel: a bit rate, an on-air size per frame, and a medium
//! the robots within range of each other share (issue 11, item 3).
//!
//! The ideal radio of the paper (Section 10: "no communication delay") has
//! infinite capacity; a real 2.4 GHz IEEE 802.15.4 radio carries 250 kbit/s
//! shared by every robot that hears it. This module says when a frame handed
//! to the radio is on the air, or that it never will be.
//!
//! # The model (stated, because every number depends on it)
//!
//! * **On-air size.** A frame of `n` bytes (the sealed frame, `protocol::auth`)
//!   occupies `overhead_bytes + n` bytes on the air. The default overhead is
//!   IEEE 802.15.4's: 4 B preamble + 1 B SFD + 1 B PHR (the PHY) + 9 B MAC
//!   header (frame control 2, sequence 1, PAN id 2, short destination 2,
//!   short source 2) + 2 B FCS = **17 B**. At `bit_rate_bps` that is
//!   `8 · (17 + n) / bit_rate` seconds.
//! * **Inter-frame space.** After every frame the medium stays busy for
//!   `ifs`, by default the 802.15.4 long inter-frame space (LIFS, 40 symbols
//!   at 62.5 ksymbol/s = 640 µs). MAC acknowledgements are **not** modelled:
//!   the swap protocol retransmits on its own, so the MAC is taken to send
//!   every frame unacknowledged, as a broadcast would be.
//! * **The medium.** With `range_m = None` one medium is shared by all. With a
//!   range, a robot hears (and defers to) every transmission whose sender
//!   was within `range_m` of it when that transmission was admitted.
//! * **Access: an idealised CSMA.** A sender transmits when the medium it
//!   hears is free: at the latest end (frame + IFS) of every transmission it
//!   hears that was admitted before, its own included. There are no
//!   collisions and no random backoff (so the channel draws nothing and a
//!   run's random stream is the same with or without it): a perfect carrier
//!   sense, which is the most the medium can carry. Hidden terminals (two
//!   senders out of each other's range, heard by a third) overlap without
//!   harm.
//! * **Capacity.** A frame that cannot go on the air at once waits in its
//!   sender's FIFO of `queue_frames` (K) frames. A frame that finds K of its
//!   sender's frames already waiting is **lost to capacity** (counted; the
//!   protocol's retransmissions are the recovery, as on a real radio whose
//!   driver queue is full).
//!
//! A frame takes the medium once whatever its destination (a broadcast too):
//! [`Channel::admit`] is called once per frame handed to the radio, before
//! range, partition and loss, which happen at receivers.
//!
//! # Utilisation
//!
//! The medium is *busy* while a frame or its IFS is on it. The utilisation
//! of a 1 s window `[k s, (k+1) s)` is the busy time heard in it over the
//! window's length, at the robot that hears the most (with one medium, at
//! every robot). Busy time past the end of the run is not counted.

use crate::time::Seconds;
use protocol::{Duration, Instant, RobotId};
use std::collections::VecDeque;

/// IEEE 802.15.4 PHY and MAC bytes around every frame: 4 B preamble, 1 B
/// SFD, 1 B PHR, 9 B MAC header, 2 B FCS.
pub const IEEE_802_15_4_OVERHEAD_BYTES: u32 = 4 + 1 + 1 + 9 + 2;

/// IEEE 802.15.4's 2.4 GHz O-QPSK bit rate.
pub const IEEE_802_15_4_BIT_RATE_BPS: u32 = 250_000;

/// IEEE 802.15.4's long inter-frame space: 40 symbols of 16 µs.
pub const IEEE_802_15_4_LIFS: Duration = Duration::from_micros(640);

/// Frames a sender may hold waiting for the medium, by default.
pub const DEFAULT_QUEUE_FRAMES: u16 = 8;

/// The length of a utilisation window.
pub const WINDOW: Duration = Duration::from_micros(1_000_000);

/// Knobs of the shared channel (`[exchange.channel]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelConfig {
    /// Bits per second on the air.
    pub bit_rate_bps: u32,
    /// PHY and MAC bytes added to every frame on the air.
    pub overhead_bytes: u32,
    /// The medium stays busy this long after each frame.
    pub ifs: Duration,
    /// K: frames a sender may hold waiting; the next is lost to capacity.
    pub queue_frames: u16,
}

impl ChannelConfig {
    /// IEEE 802.15.4 at 2.4 GHz, without ACKs, K = 8.
    pub const IEEE_802_15_4: ChannelConfig = ChannelConfig {
        bit_rate_bps: IEEE_802_15_4_BIT_RATE_BPS,
        overhead_bytes: IEEE_802_15_4_OVERHEAD_BYTES,
        ifs: IEEE_802_15_4_LIFS,
        queue_frames: DEFAULT_QUEUE_FRAMES,
    };

    /// How long a frame of `frame_bytes` is on the air (rounded up to the µs).
    pub fn airtime(&self, frame_bytes: usize) -> Duration {
        let bits = 8 * (u64::from(self.overhead_bytes) + frame_bytes as u64);
        let rate = u64::from(self.bit_rate_bps.max(1));
        Duration::from_micros((bits * 1_000_000).div_ceil(rate))
    }
}

/// What became of a frame handed to the channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Admit {
    /// On the air until `at` (its last bit); receivers have it from then.
    Sent {
        /// When the frame has been wholly transmitted.
        at: Instant,
    },
    /// Its sender's queue was full: never transmitted.
    Lost,
}

/// What the channel did, for `summary.json`.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ChannelReport {
    /// Mean over the run's 1 s windows of the utilisation.
    pub mean_utilisation: f64,
    /// Largest utilisation of a 1 s window.
    pub peak_utilisation: f64,
    /// Frames lost because their sender's queue was full.
    pub frames_lost_to_capacity: u64,
    /// Frames that had to wait for the medium.
    pub frames_queued: u64,
    /// Longest wait for the medium, seconds.
    pub max_wait_s: f64,
}

/// One admitted transmission a later sender may have to defer to.
#[derive(Debug, Clone, Copy)]
struct OnAir {
    sender: u16,
    /// The sender's position when it was admitted (range decisions only).
    position_m: [f64; 2],
    /// End of the frame and its IFS.
    busy_until: Instant,
}

/// The shared medium (see the module doc for the model).
#[derive(Debug, Clone)]
pub struct Channel {
    config: ChannelConfig,
    range_m: Option<f64>,
    /// Robots' true positions this tick (only read with a range).
    positions: Vec<[f64; 2]>,
    /// Admitted transmissions not yet over.
    on_air: Vec<OnAir>,
    /// Per sender: the start times of its frames still waiting.
    waiting: Vec<VecDeque<Instant>>,
    /// Busy µs per (1 s window, hearing slot); one slot without a range,
    /// one per robot with one.
    busy_us: Vec<Vec<u64>>,
    lost: u64,
    queued: u64,
    max_wait: Duration,
}

impl Channel {
    /// A channel for `robots` robots; `range_m` as the radio's (None: one medium).
    pub fn new(config: ChannelConfig, robots: usize, range_m: Option<f64>) -> Self {
        Channel {
            config,
            range_m,
            positions: vec![[0.0; 2]; robots],
            on_air: Vec::new(),
            waiting: vec![VecDeque::new(); robots],
            busy_us: Vec::new(),
            lost: 0,
            queued: 0,
            max_wait: Duration::ZERO,
        }
    }

    /// The knobs.
    pub fn config(&self) -> &ChannelConfig {
        &self.config
    }

    /// Where the robots are now (who hears whom, with a range).
    pub fn set_positions(&mut self, positions: &[[f64; 2]]) {
        if self.range_m.is_some() {
            self.positions.clear();
            self.positions.extend_from_slice(positions);
        }
    }

    /// Hands one frame of `frame_bytes` from `from` to the medium at `now`
    /// (`now` never decreases between calls). Once per frame, whatever its
    /// destination.
    pub fn admit(&mut self, now: Instant, from: RobotId, frame_bytes: usize) -> Admit {
        let i = from.index();
        if i >= self.waiting.len() {
            self.waiting.resize(i + 1, VecDeque::new());
        }
        self.on_air.retain(|t| t.busy_until > now);
        let position_m = self.positions.get(i).copied().unwrap_or([0.0; 2]);
        let hears =
            |t: &OnAir| t.sender == from.0 || self.range_m.is_none_or(|r| distance_m(t.position_m, position_m) <= r);
        let start = self
            .on_air
            .iter()
            .filter(|t| hears(t))
            .map(|t| t.busy_until)
            .fold(now, Instant::max);
        let queue = &mut self.waiting[i];
        while queue.front().is_some_and(|s| *s <= now) {
            queue.pop_front();
        }
        if start > now {
            // It must wait: it needs a place in its sender's FIFO.
            if queue.len() >= usize::from(self.config.queue_frames) {
                self.lost += 1;
                return Admit::Lost;
            }
            queue.push_back(start);
            self.queued += 1;
            self.max_wait = self.max_wait.max(start - now);
        }
        let end = start + self.config.airtime(frame_bytes);
        let busy_until = end + self.config.ifs;
        self.on_air.push(OnAir {
            sender: from.0,
            position_m,
            busy_until,
        });
        self.account(from, position_m, start, busy_until);
        Admit::Sent { at: end }
    }

    /// Adds the busy interval [start, until) to every slot that hears it.
    fn account(&mut self, from: RobotId, position_m: [f64; 2], start: Instant, until: Instant) {
        let slots = match self.range_m {
            None => 1,
            Some(_) => self.positions.len().max(from.index() + 1),
        };
        let hearers: Vec<usize> = match self.range_m {
            None => vec![0],
            Some(r) => (0..slots)
                .filter(|&k| {
                    k == from.index() || self.positions.get(k).is_some_and(|p| distance_m(*p, position_m) <= r)
                })
                .collect(),
        };
        let w_us = WINDOW.as_micros();
        let mut t = start.as_micros();
        while t < until.as_micros() {
            let w = (t / w_us) as usize;
            let edge = (w as u64 + 1) * w_us;
            let piece = until.as_micros().min(edge) - t;
            if self.busy_us.len() <= w {
                self.busy_us.resize(w + 1, Vec::new());
            }
            let row = &mut self.busy_us[w];
            if row.len() < slots {
                row.resize(slots, 0);
            }
            for &k in &hearers {
                row[k] += piece;
            }
            t += piece;
        }
    }

    /// The utilisation of every 1 s window from 0 to `end` (the last one
    /// shorter if `end` is not a whole second).
    pub fn utilisation(&self, end: Instant) -> Vec<f64> {
        let w_us = WINDOW.as_micros();
        let windows = end.as_micros().div_ceil(w_us) as usize;
        (0..windows)
            .map(|w| {
                let len = end.as_micros().min((w as u64 + 1) * w_us) - w as u64 * w_us;
                let busiest = self
                    .busy_us
                    .get(w)
                    .and_then(|row| row.iter().max().copied())
                    .unwrap_or(0);
                busiest as f64 / len as f64
            })
            .collect()
    }

    /// Frames lost to capacity so far.
    pub fn lost(&self) -> u64 {
        self.lost
    }

    /// The figures of the run up to `end`.
    pub fn report(&self, end: Instant) -> ChannelReport {
        let u = self.utilisation(end);
        ChannelReport {
            mean_utilisation: if u.is_empty() {
                0.0
            } else {
                u.iter().sum::<f64>() / u.len() as f64
            },
            peak_utilisation: u.iter().copied().fold(0.0, f64::max),
            frames_lost_to_capacity: self.lost,
            frames_queued: self.queued,
            max_wait_s: self.max_wait.as_secs_f64(),
        }
    }
}

fn distance_m(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 1 Mbit/s, no overhead, no IFS: a frame of n bytes is 8n µs on the air.
    const PLAIN: ChannelConfig = ChannelConfig {
        bit_rate_bps: 1_000_000,
        overhead_bytes: 0,
        ifs: Duration::ZERO,
        queue_frames: 2,
    };

    fn us(t: u64) -> Instant {
        Instant::from_micros(t)
    }

    #[test]
    fn test_airtime_of_802_15_4() {
        // A 64 B sealed frame: (17 + 64) B · 8 / 250 kbit/s = 2592 µs.
        assert_eq!(ChannelConfig::IEEE_802_15_4.airtime(64), Duration::from_micros(2592));
        assert_eq!(PLAIN.airtime(10), Duration::from_micros(80));
    }

    #[test]
    fn test_idle_sender_loses_nothing_and_waits_not() {
        let mut c = Channel::new(ChannelConfig::IEEE_802_15_4, 2, None);
        for k in 0..100u64 {
            // One 64 B frame every 10 ms: about a third of the medium.
            let now = Instant::from_millis(10 * k);
            assert_eq!(
                c.admit(now, RobotId((k % 2) as u16), 64),
                Admit::Sent {
                    at: now + Duration::from_micros(2592)
                }
            );
        }
        let r = c.report(Instant::from_millis(1000));
        assert_eq!((r.frames_lost_to_capacity, r.frames_queued), (0, 0));
        // 100 · (2592 + 640) µs in 1 s.
        assert!((r.mean_utilisation - 0.3232).abs() < 1e-9, "{r:?}");
    }

    #[test]
    fn test_saturated_sender_loses_frames_to_capacity() {
        let mut c = Channel::new(PLAIN, 2, None);
        let now = us(0);
        // The first goes at once, the next two wait (K = 2), the rest are lost.
        let fates: Vec<Admit> = (0..5).map(|_| c.admit(now, RobotId(0), 10)).collect();
        assert_eq!(
            fates,
            [
                Admit::Sent { at: us(80) },
                Admit::Sent { at: us(160) },
                Admit::Sent { at: us(240) },
                Admit::Lost,
                Admit::Lost
            ]
        );
        // Another sender on the same medium waits behind them, in its own queue.
        assert_eq!(c.admit(now, RobotId(1), 10), Admit::Sent { at: us(320) });
        // Once the first of robot 0's waiting frames is on the air, a place frees.
        assert_eq!(c.admit(us(80), RobotId(0), 10), Admit::Sent { at: us(400) });
        let r = c.report(us(1_000_000));
        assert_eq!((r.frames_lost_to_capacity, r.frames_queued), (2, 4));
        assert!((r.max_wait_s - 240e-6).abs() < 1e-12, "{r:?}");
    }

    #[test]
    fn test_utilisation_windows_by_hand() {
        let mut c = Channel::new(PLAIN, 1, None);
        // 125 B = 1000 µs on the air, starting 500 µs before the 1 s edge:
        // half in window 0, half in window 1.
        c.admit(us(999_500), RobotId(0), 125);
        // 250 000 µs in window 2.
        c.admit(us(2_000_000), RobotId(0), 31_250);
        let u = c.utilisation(us(2_500_000));
        assert_eq!(u.len(), 3);
        assert!((u[0] - 500e-6).abs() < 1e-12, "{u:?}");
        assert!((u[1] - 500e-6).abs() < 1e-12, "{u:?}");
        // The last window is 0.5 s long and busy 0.25 s of it.
        assert!((u[2] - 0.5).abs() < 1e-12, "{u:?}");
        let r = c.report(us(2_500_000));
        assert!((r.peak_utilisation - 0.5).abs() < 1e-12);
        assert!((r.mean_utilisation - (0.5 + 1e-3) / 3.0).abs() < 1e-12);
    }

    #[test]
    fn test_range_gives_each_neighbourhood_its_own_medium() {
        let mut c = Channel::new(PLAIN, 3, Some(5.0));
        c.set_positions(&[[0.0, 0.0], [100.0, 0.0], [3.0, 0.0]]);
        // 0 and 1 do not hear each other: both transmit at once.
        assert_eq!(c.admit(us(0), RobotId(0), 10), Admit::Sent { at: us(80) });
        assert_eq!(c.admit(us(0), RobotId(1), 10), Admit::Sent { at: us(80) });
        // 2 hears 0, so it defers to it.
        assert_eq!(c.admit(us(0), RobotId(2), 10), Admit::Sent { at: us(160) });
        // Robot 2 heard 160 µs; robot 1 80 µs.
        let u = c.utilisation(us(1_000_000));
        assert!((u[0] - 160e-6).abs() < 1e-12, "{u:?}");
    }
}
