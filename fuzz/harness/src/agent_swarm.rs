//! Target 5: three whole robots' agents over an arbitrary radio
//! ([`agent_swarm`]).

use crate::{Bytes, link_entropy};
use firmware::agent::{
    BootRecords, DrainIo, Formation, GainSchedule, Partners, Persist, PersistOutcome, Robot, RxError, Schedule,
    SwarmKey,
};
use firmware::{ControlParams, LeaderState, Platform, Point, Pose, Sensors};
use protocol::auth::SealerRecord;
use protocol::record::DurableRecord;
use protocol::swap::{Event, SwapConfig};
use protocol::{Duration, GoalId, Instant, RobotId};
use std::collections::{HashMap, HashSet};

/// Robots in [`agent_swarm`]; goals are `0..AGENTS` as well.
const AGENTS: usize = 3;
const AGENT_KEY: SwarmKey = SwarmKey::new(0x0A6E, [0x3D; 32]);

/// Frames on the air: (sender, receiver or broadcast, sealed bytes).
type Air = Vec<(RobotId, RobotId, Vec<u8>)>;

/// Every (sender, counter, sender's salt) sealed so far, with the bytes it
/// sealed: the nonce of `protocol::auth` (the swarm is fixed).
type Nonces = HashMap<(RobotId, u32, u32), Vec<u8>>;

/// Drives three robots' [`Robot`] agents (controller, exchange, link and
/// start-up hold together, with `PEERS` link windows each) through an
/// arbitrary sequence of ticks, control steps with arbitrary sensors,
/// drains whose writes may crash, deliveries that the input drops,
/// duplicates, reorders and corrupts, forged frames, and reboots, some with
/// the link's record wiped or restored from an old image. Checks after
/// every step:
///
/// * every agent's invariants hold;
/// * the goals flash holds, resolved by the ownership rule of
///   `protocol::record`, are a permutation: no goal lost or held twice;
/// * each agent tracks the goal its own flash record holds;
/// * the link accepts no data frame twice at one receiver, reboots included
///   (beacons and notices are kept in no replay window, by design:
///   `protocol::auth`, "Each data frame at most once");
/// * no (sender, counter, sender's salt), the nonce, seals two different frames;
/// * every control step gives finite wheel speeds, zero with a fault, and
///   zero wheels and motion while the start-up hold is on; the hold never
///   comes back before a reboot, and a neighbour inside R ends it.
pub fn agent_swarm(data: &[u8]) {
    let mut input = Bytes(data);
    if input.u8().is_multiple_of(2) {
        run::<1>(input);
    } else {
        run::<4>(input);
    }
}

fn run<const PEERS: usize>(mut input: Bytes) {
    let mut swarm = Swarm::<PEERS>::boot(&mut input);
    let mut steps = 0;
    while !input.is_empty() && steps < 400 {
        steps += 1;
        let i = usize::from(input.u8()) % AGENTS;
        let crashed = swarm.step(&mut input, i);
        match input.u8() {
            // A reset; a re-flash that wiped the link's record; a board
            // restored from an old image of it (the swap record is kept:
            // a wiped one double-assigns goals, which no design recovers).
            0xFF => swarm.reboot(i, Rewind::None),
            0xFE => swarm.reboot(i, Rewind::Wiped),
            0xFD => {
                let k = input.u8();
                swarm.reboot(i, Rewind::Image(k));
            }
            _ if crashed => swarm.reboot(i, Rewind::None),
            _ => {}
        }
        swarm.check();
    }
}

/// What one robot's flash holds, and the writes the next drain will crash.
struct Flash {
    swap: DurableRecord,
    sealer: SealerRecord,
    /// Every sealer record this flash ever held, for a restore from an old image.
    sealer_history: Vec<SealerRecord>,
    /// Crash on this many more durable writes from now (`None`: never).
    crash_in: Option<u8>,
}

/// Which link record a reboot finds.
#[derive(Clone, Copy)]
enum Rewind {
    /// The one flash holds.
    None,
    /// None at all (a full chip erase at re-flashing).
    Wiped,
    /// One it held before (a board restored from an old image), chosen by the byte.
    Image(u8),
}

/// The three robots, their flash, the air, and what the checks remember.
struct Swarm<const PEERS: usize> {
    robots: Vec<Robot<4, PEERS>>,
    flash: Vec<Flash>,
    air: Air,
    /// Every (receiver, sealed data frame) a link accepted.
    accepted: HashSet<(RobotId, Vec<u8>)>,
    nonces: Nonces,
    /// The start-up hold is over for this boot of robot i.
    hold_ended: [bool; AGENTS],
    now: Instant,
    /// R, the avoidance radius (eq. 3).
    radius_m: f32,
}

impl<const PEERS: usize> Swarm<PEERS> {
    /// Three robots booted from fresh flash with the configuration the input
    /// asks for.
    fn boot(input: &mut Bytes) -> Self {
        let schedule = schedule(input);
        let config = SwapConfig {
            exponent_n: 2 + input.u8() % 3,
            retransmit: Duration::from_millis(u64::from(input.u8())),
            propose_attempts: input.u8() % 6,
            query_interval: Duration::from_millis(u64::from(input.u8()) * 2),
            seq_block: 1 + u32::from(input.u8() % 4),
        };
        let mode = input.u8();
        let params = if mode & 1 == 0 {
            ControlParams::paper()
        } else {
            ControlParams::vfo()
        };
        let platform = Platform::paper(mode & 2 == 0);
        let Ok(formation) = Formation::<4>::new(&[
            Point { x_m: 0.0, y_m: 0.0 },
            Point { x_m: 3.0, y_m: 0.0 },
            Point { x_m: 0.0, y_m: 3.0 },
        ]) else {
            panic!("three goals fit a formation of four");
        };
        let flash: Vec<Flash> = (0..AGENTS)
            .map(|i| Flash {
                // Robot i starts on goal (i + mode) mod 3: a permutation.
                swap: DurableRecord::new(GoalId(((i + usize::from(mode >> 2)) % AGENTS) as u16)),
                sealer: SealerRecord::FRESH,
                sealer_history: vec![SealerRecord::FRESH],
                crash_in: None,
            })
            .collect();
        let mut robots = Vec::new();
        for (i, f) in flash.iter().enumerate() {
            let records = BootRecords {
                swap: f.swap,
                sealer: f.sealer,
                entropy: link_entropy(),
            };
            let id = RobotId(i as u16);
            let booted = Robot::<4, PEERS>::new(
                id,
                params,
                platform,
                formation.clone(),
                schedule,
                config,
                &AGENT_KEY,
                records,
                Instant::ZERO,
            );
            match booted {
                Ok(r) => robots.push(r),
                Err(e) => panic!("robot {i} does not boot from a fresh flash: {e:?}"),
            }
        }
        Swarm {
            robots,
            flash,
            air: Vec::new(),
            accepted: HashSet::new(),
            nonces: Nonces::new(),
            hold_ended: [false; AGENTS],
            now: Instant::ZERO,
            radius_m: params.avoidance_radius_m,
        }
    }

    /// One step the input chooses, for robot `i`; true if a write crashed.
    fn step(&mut self, input: &mut Bytes, i: usize) -> bool {
        let leader = LeaderState::default();
        match input.u8() % 13 {
            0 | 1 => {
                let pose = pose(input, i);
                if let Some(r) = self.robots.get_mut(i) {
                    r.begin_tick(self.now, &pose, &leader);
                }
            }
            2 | 3 => {
                let sensors = sensors(input, i);
                self.control(i, &sensors);
            }
            4 => {
                if let Some(f) = self.flash.get_mut(i) {
                    f.crash_in = Some(input.u8() % 4);
                }
            }
            5 | 6 => return self.drain(i),
            7 | 8 => {
                let k = usize::from(input.u16());
                let how = input.u8();
                self.deliver(k, how);
            }
            9 => {
                let from = RobotId(u16::from(input.u8() % 4));
                let len = usize::from(input.u8() % 72);
                let bytes = input.take(len).to_vec();
                self.forged(i, from, &bytes);
            }
            10 => self.now += Duration::from_micros(u64::from(input.u16()) * 8),
            11 => self.round(),
            _ => self.period(),
        }
        false
    }

    /// One whole control period on a perfect radio, every robot at its
    /// start: how exchanges get to finish within the fuzzer's input length.
    fn period(&mut self) {
        let leader = LeaderState::default();
        for (j, r) in self.robots.iter_mut().enumerate() {
            r.begin_tick(self.now, &start(j), &leader);
        }
        self.round();
        for j in 0..AGENTS {
            self.control(j, &Sensors::new(start(j)));
        }
        self.now += Duration::from_millis(10);
    }

    /// Robot `i`'s control step, checked ([`agent_swarm`]).
    fn control(&mut self, i: usize, sensors: &Sensors) {
        let own = sensors.pose.position();
        let radius_m = self.radius_m;
        let near = sensors.neighbours.iter().any(|q| {
            let (dx, dy) = (q.x_m - own.x_m, q.y_m - own.y_m);
            dx * dx + dy * dy < radius_m * radius_m
        });
        let (Some(r), Some(ended)) = (self.robots.get_mut(i), self.hold_ended.get_mut(i)) else {
            return;
        };
        let out = r.control(self.now, sensors);
        let held = r.holding(self.now);
        check_output(&out, held);
        assert!(!(held && *ended), "robot {i} held again after its hold ended");
        assert!(!(held && near), "robot {i} held with a neighbour inside R: {sensors:?}");
        *ended |= !held;
    }

    /// Every robot drains (a crashed write reboots it), then every frame on
    /// the air is delivered, in order, until none is left.
    fn round(&mut self) {
        for _ in 0..8 {
            for j in 0..AGENTS {
                if self.drain(j) {
                    self.reboot(j, Rewind::None);
                }
            }
            if self.air.is_empty() {
                return;
            }
            while !self.air.is_empty() {
                self.deliver(0, 0);
            }
        }
    }

    /// Robot `i`'s drain into its flash and onto the air; true if a write
    /// crashed. Fails if a nonce seals two different frames (a wiped or
    /// restored link record that reused one).
    fn drain(&mut self, i: usize) -> bool {
        let (Some(r), Some(f)) = (self.robots.get_mut(i), self.flash.get_mut(i)) else {
            return false;
        };
        let salt = r.link_salt();
        let mut io = Io {
            flash: f,
            from: RobotId(i as u16),
            air: &mut self.air,
            sealed: Vec::new(),
        };
        let crashed = r.drain(self.now, &mut io).crashed;
        // A salt that rotated during the drain leaves its frames unattributed.
        if r.link_salt() == salt {
            for (counter, bytes) in io.sealed {
                let earlier = self
                    .nonces
                    .entry((RobotId(i as u16), counter, salt))
                    .or_insert_with(|| bytes.clone());
                assert_eq!(
                    *earlier, bytes,
                    "robot {i} sealed two frames under one nonce (counter {counter}, salt {salt:#x})"
                );
            }
        }
        crashed
    }

    /// Delivers frame `k` (modulo what is on the air) as `how` says: bit 0
    /// keeps a copy on the air (a duplicate later), bit 1 flips a byte first
    /// (then it must be refused), bit 2 drops it instead; a broadcast goes
    /// to every other robot unless bit 3 picks one.
    fn deliver(&mut self, k: usize, how: u8) {
        if self.air.is_empty() {
            return;
        }
        let k = k % self.air.len();
        let (from, to, mut bytes) = if how & 1 == 1 {
            self.air[k].clone()
        } else {
            self.air.remove(k)
        };
        if how & 4 != 0 {
            return;
        }
        let tampered = how & 2 != 0 && !bytes.is_empty();
        if tampered {
            let at = usize::from(how >> 4) % bytes.len();
            bytes[at] ^= 1 << (how % 8);
        }
        // A beacon's tag judged once, by any member, for all who hear it.
        let verdict = self.robots.first().and_then(|j| j.judge_beacon(from, &bytes));
        for r in self.robots.iter_mut() {
            let me = r.id();
            let picked = how & 8 == 0 || (how >> 4) % 3 == me.0 as u8;
            let addressed = to == me || (to == RobotId::BROADCAST && picked);
            if me == from || !addressed {
                continue;
            }
            // With the verdict, the robot ends and answers as without it.
            let mut judged = verdict.is_some().then(|| r.clone());
            let result = r.handle_frame(self.now, from, &bytes);
            if let Some(twin) = judged.as_mut() {
                assert_eq!(twin.handle_frame_judged(self.now, from, &bytes, verdict.as_ref()), result);
                assert_eq!(format!("{twin:?}"), format!("{r:?}"), "a judged beacon left robot {} otherwise", me.0);
            }
            // Refused by the link, or a beacon dropped unopened: not accepted.
            if !matches!(result, Err(RxError::Auth(_) | RxError::Unheeded)) {
                assert!(!tampered, "robot {} accepted a tampered frame from {}", me.0, from.0);
                // Each *data* frame at most once (`protocol::auth`): beacons
                // and notices are kept in no replay window, by design, as a
                // replayed one only repeats what its sender once said.
                let data = bytes.first() == Some(&protocol::auth::AUTH_VERSION);
                assert!(
                    !data || self.accepted.insert((me, bytes.clone())),
                    "robot {} accepted the same frame from {} twice",
                    me.0,
                    from.0
                );
            }
        }
    }

    /// Arbitrary bytes "from" a robot: never accepted without the key.
    fn forged(&mut self, i: usize, from: RobotId, bytes: &[u8]) {
        if let Some(r) = self.robots.get_mut(i) {
            let result = r.handle_frame(self.now, from, bytes);
            assert!(
                matches!(result, Err(RxError::Auth(_) | RxError::Unheeded)),
                "arbitrary bytes accepted by robot {i}: {result:?}"
            );
        }
    }

    /// Power loss, or a reset, of robot `i`: everything but its flash is
    /// gone, and the link's record is the one `rewind` says.
    fn reboot(&mut self, i: usize, rewind: Rewind) {
        let (Some(r), Some(f)) = (self.robots.get_mut(i), self.flash.get(i)) else {
            return;
        };
        let sealer = match rewind {
            Rewind::None => f.sealer,
            Rewind::Wiped => SealerRecord::FRESH,
            Rewind::Image(k) => {
                let old = usize::from(k) % f.sealer_history.len().max(1);
                f.sealer_history.get(old).copied().unwrap_or(SealerRecord::FRESH)
            }
        };
        let records = BootRecords {
            swap: f.swap,
            sealer,
            entropy: link_entropy(),
        };
        if let Err(e) = r.reboot(records, self.now) {
            panic!("robot {i} does not boot from its own flash: {e:?}");
        }
        if let Some(e) = self.hold_ended.get_mut(i) {
            *e = false;
        }
    }

    /// The checks after every step of [`agent_swarm`] that are not made
    /// where the step happens.
    fn check(&self) {
        for r in &self.robots {
            if let Err(e) = r.check_invariants() {
                panic!("robot {} invariant broken: {e}", r.id().0);
            }
        }
        let mut held = [0u8; AGENTS];
        for (i, f) in self.flash.iter().enumerate() {
            let owned = self.durable_owner_goal(f);
            match held.get_mut(owned.index()) {
                Some(n) => *n += 1,
                None => panic!("robot {i} durably owns goal {}, outside the formation", owned.0),
            }
            if let Some(r) = self.robots.get(i) {
                assert_eq!(
                    r.owned_goal(),
                    f.swap.goal,
                    "robot {i} tracks a goal its flash does not hold"
                );
            }
        }
        assert_eq!(held, [1; AGENTS], "the durable goals are not a permutation: {held:?}");
    }

    /// The goal `f`'s robot owns by the ownership rule of `protocol::record`.
    fn durable_owner_goal(&self, f: &Flash) -> GoalId {
        let Some(p) = f.swap.prepared else {
            return f.swap.goal;
        };
        let committed = self
            .flash
            .get(p.decider.index())
            .and_then(|d| d.swap.committed)
            .is_some_and(|c| c.txn == p.txn && c.nonce == p.nonce);
        if committed { p.take } else { f.swap.goal }
    }
}

/// One drain's side: flash writes, the frames put on the air.
struct Io<'a> {
    flash: &'a mut Flash,
    from: RobotId,
    air: &'a mut Air,
    /// This drain's frames as (counter, bytes): the sender's salt is the
    /// same for all of them unless it rotated during the drain.
    sealed: Vec<(u32, Vec<u8>)>,
}

impl DrainIo for Io<'_> {
    fn persist(&mut self, record: &Persist) -> PersistOutcome {
        // A crash "during or right after the write": the write lands (the
        // torn case is the flash store's, tested in the host); the robot
        // never learns it did.
        match *record {
            Persist::Swap(r) => self.flash.swap = r,
            Persist::Sealer(r) => {
                self.flash.sealer = r;
                self.flash.sealer_history.push(r);
            }
        }
        match &mut self.flash.crash_in {
            Some(0) => {
                self.flash.crash_in = None;
                PersistOutcome::Crashed
            }
            Some(n) => {
                *n -= 1;
                PersistOutcome::Durable
            }
            None => PersistOutcome::Durable,
        }
    }
    fn transmit(&mut self, to: RobotId, frame: &[u8]) {
        assert!(
            frame.len() <= protocol::auth::MAX_SEALED,
            "a sealed frame of {} bytes",
            frame.len()
        );
        // Every sealed kind starts [version][swarm][from][to][counter u32 LE].
        let counter = match frame.get(7..11) {
            Some(&[a, b, c, d]) => u32::from_le_bytes([a, b, c, d]),
            _ => panic!("a sealed frame shorter than its header: {frame:?}"),
        };
        self.sealed.push((counter, frame.to_vec()));
        self.air.push((self.from, to, frame.to_vec()));
    }
    fn event(&mut self, _event: Event) {}
}

/// The schedule a fuzz input asks for: any values, sensible or not (the
/// firmware must take them without panicking; the host refuses bad ones
/// before a robot sees them).
fn schedule(input: &mut Bytes) -> Schedule {
    let ms = |input: &mut Bytes, scale: u64| Duration::from_millis(u64::from(input.u8()) * scale);
    let partners = if input.u8().is_multiple_of(3) {
        Partners::Random
    } else {
        let beacon_period = ms(input, 10);
        Partners::Gain(GainSchedule {
            beacon_period,
            max_age: ms(input, 20),
            min_gain: input.f32(),
            beacon_period_max: beacon_period + ms(input, 20),
            settled_m: input.f32(),
            backoff_max: ms(input, 20),
        })
    };
    let start_quiet = ms(input, 10);
    Schedule {
        enabled: !input.u8().is_multiple_of(8),
        period: ms(input, 2),
        roster: AGENTS as u16,
        seed: input.u32(),
        partners,
        start_quiet,
        start_hold_max: start_quiet + ms(input, 20),
    }
}

/// Robot `i`'s start: 2 m apart on the x axis, facing +x.
fn start(i: usize) -> Pose {
    Pose {
        x_m: 2.0 * i as f32,
        y_m: 0.0,
        theta_rad: 0.0,
    }
}

/// Robot `i`'s pose: plausible metres near its start, sometimes any bits.
fn pose(input: &mut Bytes, i: usize) -> Pose {
    if input.u8().is_multiple_of(8) {
        Pose {
            x_m: input.f32(),
            y_m: input.f32(),
            theta_rad: input.f32(),
        }
    } else {
        let start = start(i);
        Pose {
            x_m: start.x_m + input.plausible_f32() / 8.0,
            y_m: start.y_m + input.plausible_f32() / 8.0,
            theta_rad: input.plausible_f32(),
        }
    }
}

/// Robot `i`'s sensors: its pose and up to three neighbours, some of them close.
fn sensors(input: &mut Bytes, i: usize) -> Sensors {
    let mut sensors = Sensors::new(pose(input, i));
    let own = sensors.pose.position();
    for _ in 0..input.u8() % 4 {
        let q = Point {
            x_m: own.x_m + input.plausible_f32() / 16.0,
            y_m: own.y_m + input.plausible_f32() / 16.0,
        };
        sensors.neighbours.insert(own, q);
    }
    sensors
}

/// A control step's output: finite, zero on a fault, zero while held.
fn check_output(out: &firmware::Output, held: bool) {
    let motors = [out.wheels.right_radps, out.wheels.left_radps];
    assert!(motors.iter().all(|x| x.is_finite()), "non-finite wheel command {out:?}");
    assert!(
        out.applied.v_mps.is_finite() && out.applied.omega_radps.is_finite(),
        "{out:?}"
    );
    if out.fault.is_some() || held {
        assert_eq!(
            motors,
            [0.0, 0.0],
            "wheels turn with a fault or during the hold: {out:?}"
        );
    }
    if held {
        assert_eq!((out.applied.v_mps, out.applied.omega_radps), (0.0, 0.0), "{out:?}");
    }
}
