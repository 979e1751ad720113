//! The lockstep world: N firmware controllers over an exact f64 plant.
//!
//! Each tick at t_k, in robot-id order:
//! 1. every robot senses the world *as it is at t_k* (own pose, as from motion
//!    capture, and the positions of robots within sensing range);
//! 2. every robot's firmware computes its wheel command;
//! 3. the plant integrates every robot over dt with its command held.
//!
//! Sensing for all robots happens before any robot moves, so the id order
//! cannot favour anyone.

use crate::adversary::{Adversary, AdversaryTally, Attack, frame_id};
use crate::checker::{self, Violation};
use crate::flash::Flash;
use crate::metrics::{Figures, Metrics};
use crate::network::{NetStats, Network};
use crate::plant::PlantState;
use crate::scenario::{Assignment, Scenario, ScenarioError};
use firmware::agent::{BootRecords, Formation, Persist, RecordKind, Robot, RxError, Schedule};
use firmware::{Output, Point, Pose, Sensors};
use protocol::auth::{MAX_SEALED, Monitor, OpenError};
use protocol::record::DurableRecord;
use protocol::swap::{Event, Role};
use protocol::wire::{self, MAX_FRAME, Message, TxnId, Vote};
use protocol::{GoalId, Instant, RobotId};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::{BTreeMap, BTreeSet};
use std::io::{self, Write};

mod remote;

/// Goal capacity of each simulated robot's formation table.
pub const HOST_MAX_GOALS: usize = 1024;

/// The agent type the host runs: the real firmware agent.
pub type HostRobot = Robot<HOST_MAX_GOALS>;

/// A simulated robot's flash.
pub type HostFlash = Flash;

/// Delivery rounds within one tick before the world stops (a bound, so a
/// livelocked protocol cannot hang the simulation; counted if ever hit).
const MAX_ROUNDS_PER_TICK: usize = 64;

impl PersistFaults {
    /// Decides the fate of one write: `Some(bytes kept)` for a crash (all
    /// bytes kept: crash after the write), `None` for a normal write.
    fn draw(&mut self, record: &Persist) -> Option<usize> {
        if self.torn_write > 0.0 && self.rng.random_bool(self.torn_write.clamp(0.0, 1.0)) {
            self.torn_writes += 1;
            let len = HostFlash::bytes_of(record).len();
            return Some(self.rng.random_range(0..len.max(1)));
        }
        if self.crash_after_write > 0.0 && self.rng.random_bool(self.crash_after_write.clamp(0.0, 1.0)) {
            self.crashes_after_write += 1;
            return Some(usize::MAX);
        }
        None
    }
}

/// One committed swap, as seen at its decider (for events.csv and viewers).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SwapRecord {
    /// Decision time.
    pub t_s: f64,
    /// The decider.
    pub robot: usize,
    /// The participant.
    pub peer: usize,
    /// The decider's goal before (the participant's after).
    pub old_goal: usize,
    /// The decider's goal after (the participant's before).
    pub new_goal: usize,
}

/// What the exchange did, seen from outside the robots.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ExchangeStats {
    /// Committed swaps (counted once, at the decider).
    pub goal_swaps: u64,
    /// Exchanges that ended without a swap (counted at the proposer).
    pub swap_aborts: u64,
    /// Ownership checks that found the durable assignment not a permutation.
    pub assignment_violations: u64,
    /// Committed swaps whose decision did not lower the squared-error sum on
    /// the positions the decision used (the decider's own position at the
    /// decision instant and the one the responder's vote carried).
    pub proposition_violations: u64,
    /// Committed swaps that raised the squared-error sum on the *true*
    /// positions at the commit instant. Under delay the vote's position is
    /// stale, so this can happen without any fault; counted, not failed.
    pub stale_position_increases: u64,
    /// Longest time any robot's flash said it was prepared (in doubt).
    pub max_in_doubt_s: f64,
    /// Frames a robot's link accepted that it had accepted before (across
    /// reboots) or that no member sealed: must be 0.
    pub replays_accepted: u64,
    /// What the attacker tried, and what got through (must be nothing).
    pub adversary: Option<AdversaryTally>,
    /// Frames the protocol rejected (malformed, misaddressed, ...) after
    /// the link accepted them.
    pub frames_rejected: u64,
    /// What the robots' authenticated links did with the frames they got,
    /// counted by the world from `handle_frame`'s results (so reboots, which
    /// reset a robot's own counters, lose nothing).
    pub link: LinkStats,
    /// Ticks that hit the delivery-round bound.
    pub round_limit_hits: u64,
    /// Robot reboots performed.
    pub reboots: u64,
    /// The first violation seen, for the report.
    pub first_violation: Option<String>,
    /// Every committed swap, in order.
    pub swaps: Vec<SwapRecord>,
}

/// Frames received, by what the link (`firmware::link`) made of them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct LinkStats {
    /// Authentic, new, and handed to the protocol.
    pub accepted: u64,
    /// Not an authenticated frame at all (plaintext, truncated, garbage).
    pub malformed: u64,
    /// Sealed for another swarm.
    pub wrong_swarm: u64,
    /// Addressed to another robot.
    pub not_for_me: u64,
    /// Header sender is not the link sender.
    pub sender_mismatch: u64,
    /// Sender is not a member.
    pub unknown_sender: u64,
    /// Forged or tampered: the tag does not verify.
    pub bad_tag: u64,
    /// Authentic but already seen (or overtaken): a replay or a duplicate.
    pub replayed: u64,
    /// The receiver had no durable epoch yet (just booted).
    pub not_ready: u64,
    /// Notices received: empty frames that told a robot a peer's new epoch.
    pub notices: u64,
    /// Durable writes of the swap record.
    pub swap_writes: u64,
    /// Durable writes of the sealer's counter reservation (its epoch).
    pub sealer_writes: u64,
}

impl LinkStats {
    /// Counts one result of `Robot::handle_frame`.
    pub fn count(&mut self, result: &Result<(), RxError>) {
        let slot = match result {
            Ok(()) | Err(RxError::Frame(_)) => &mut self.accepted,
            Err(RxError::Auth(e)) => match e {
                OpenError::Malformed | OpenError::BufferTooSmall => &mut self.malformed,
                OpenError::WrongSwarm => &mut self.wrong_swarm,
                OpenError::NotForMe => &mut self.not_for_me,
                OpenError::SenderMismatch => &mut self.sender_mismatch,
                OpenError::UnknownSender => &mut self.unknown_sender,
                OpenError::BadTag => &mut self.bad_tag,
                OpenError::Replayed => &mut self.replayed,
                OpenError::NotReady => &mut self.not_ready,
            },
        };
        *slot += 1;
    }

    /// Adds another tally (a robot process's, per request) to this one.
    pub fn add(&mut self, o: &LinkStats) {
        let pairs = [
            (&mut self.accepted, o.accepted),
            (&mut self.malformed, o.malformed),
            (&mut self.wrong_swarm, o.wrong_swarm),
            (&mut self.not_for_me, o.not_for_me),
            (&mut self.sender_mismatch, o.sender_mismatch),
            (&mut self.unknown_sender, o.unknown_sender),
            (&mut self.bad_tag, o.bad_tag),
            (&mut self.replayed, o.replayed),
            (&mut self.not_ready, o.not_ready),
            (&mut self.notices, o.notices),
            (&mut self.swap_writes, o.swap_writes),
            (&mut self.sealer_writes, o.sealer_writes),
        ];
        for (a, b) in pairs {
            *a = a.saturating_add(b);
        }
    }

    /// Frames the link refused, all reasons.
    pub fn rejected(&self) -> u64 {
        self.malformed
            + self.wrong_swarm
            + self.not_for_me
            + self.sender_mismatch
            + self.unknown_sender
            + self.bad_tag
            + self.replayed
            + self.not_ready
    }
}

/// One input to one robot's firmware, in the order the world made the calls:
/// enough to replay that robot's agent elsewhere (for example on the MCU
/// image) and compare its outputs.
#[derive(Debug, Clone, PartialEq)]
pub enum TapEvent {
    /// `Robot::begin_tick(now, pose, leader)`.
    BeginTick {
        /// Time.
        now: Instant,
        /// Own pose as sensed.
        pose: Pose,
        /// Leader state.
        leader: firmware::LeaderState,
    },
    /// `Robot::handle_frame(now, from, bytes)`.
    Frame {
        /// Time.
        now: Instant,
        /// Link-layer sender.
        from: RobotId,
        /// The frame.
        bytes: Vec<u8>,
    },
    /// Drain: every `poll_persist` (each persisted at once), then every
    /// `poll_transmit`, then every `poll_event`.
    Drain {
        /// Time.
        now: Instant,
    },
    /// `Robot::control(now, sensors)`; `neighbours` are in insertion order.
    Control {
        /// Time.
        now: Instant,
        /// Own pose.
        pose: Pose,
        /// Sensed neighbour positions.
        neighbours: Vec<Point>,
    },
}

/// Crashes injected at durable writes (the deterministic-simulation faults
/// that separate "persist" from "send").
#[derive(Debug, Clone)]
pub struct PersistFaults {
    /// Draws for the faults, from the run's seed.
    pub rng: ChaCha8Rng,
    /// Per write: power fails mid-write (a torn slot), and the robot reboots.
    pub torn_write: f64,
    /// Per write: the write completes, then the robot reboots before it
    /// learns so (nothing that depends on the record has been sent).
    pub crash_after_write: f64,
    /// Torn writes injected.
    pub torn_writes: u64,
    /// Crashes after a write injected.
    pub crashes_after_write: u64,
}

/// The simulated swarm.
pub struct World {
    /// False for robots that failed for good: they no longer step, send or
    /// receive, and their body is taken off the floor (no longer sensed, so
    /// not an obstacle); their flash, and the goal it owns, remain.
    alive: Vec<bool>,
    /// Crash injection at durable writes, if enabled.
    persist_faults: Option<PersistFaults>,
    /// Robot whose inputs are being recorded, and the record.
    tap: Option<(usize, Vec<TapEvent>)>,
    scenario: Scenario,
    plants: Vec<PlantState>,
    /// The agents, when they run in this process (empty with `remote`).
    robots: Vec<HostRobot>,
    /// The agents, when each runs in its own robot process (`--transport udp`).
    remote: Option<Box<remote::Remote>>,
    formation: Formation<HOST_MAX_GOALS>,
    flash: Vec<HostFlash>,
    /// Reads frames on the air with the swarm key, for the checker only
    /// (no replay window; the robots use their own `Opener`).
    monitor: Monitor,
    /// The attacker on the radio, if any (in-process transport only).
    adversary: Option<Adversary>,
    /// (receiver, sender, counter) of every frame a robot's link accepted,
    /// over all boots: the at-most-once checker.
    accepted_frames: BTreeSet<(u16, u16, u32)>,
    /// Each robot's epoch as seen in the counters of the frames it sent
    /// (used when the robots run as processes).
    observed_epochs: Vec<u16>,
    /// What each robot's flash holds, decoded after every write.
    records: Vec<Option<DurableRecord>>,
    /// Since when each robot's durable record has said "prepared in T".
    in_doubt_since: Vec<Option<(TxnId, Instant)>>,
    network: Network,
    /// Positions carried by Vote::Yes frames delivered, by transaction, read
    /// off the wire by the checker (not from the robots).
    votes: BTreeMap<(u16, u32), [f32; 2]>,
    sensors: Vec<Sensors>,
    outputs: Vec<Output>,
    step: u64,
    metrics: Metrics,
    exchange: ExchangeStats,
}

/// The outcome of a run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// Steps simulated.
    pub steps: u64,
    /// Simulated seconds.
    pub sim_time_s: f64,
    /// Measured figures.
    pub figures: Figures,
    /// What the exchange did.
    pub exchange: ExchangeStats,
    /// What the radio did.
    pub net: NetStats,
    /// What the UDP transport did, when the robots ran as processes.
    pub transport: Option<crate::udp::TransportReport>,
}

/// The transaction and position a Yes vote's plaintext carries.
pub(crate) fn yes_vote(plain: &[u8]) -> Option<((u16, u32), [f32; 2])> {
    match wire::decode(plain) {
        Ok((
            _,
            Message::Vote {
                txn,
                vote: Vote::Yes { position_m, .. },
            },
        )) => Some(((txn.proposer.0, txn.seq), position_m)),
        _ => None,
    }
}

/// Initial poses and assignment drawn from the seed, in this order: start
/// positions (rejection sampled), headings, then the permutation.
pub fn initial_state(s: &Scenario) -> Result<(Vec<PlantState>, Vec<usize>), ScenarioError> {
    let mut rng = ChaCha8Rng::seed_from_u64(s.seed);
    let plants = match &s.start {
        Some(v) => v
            .iter()
            .map(|p| PlantState {
                x_m: p[0],
                y_m: p[1],
                theta_rad: p[2],
            })
            .collect(),
        None => random_starts(s, &mut rng)?,
    };
    let mut goal_of: Vec<usize> = (0..s.robots).collect();
    match &s.assignment {
        Assignment::Random => goal_of.shuffle(&mut rng),
        Assignment::Identity => {}
        Assignment::Explicit(p) => goal_of.clone_from(p),
    }
    Ok((plants, goal_of))
}

fn random_starts(s: &Scenario, rng: &mut ChaCha8Rng) -> Result<Vec<PlantState>, ScenarioError> {
    let w = s.start_half_width_m;
    let sep2 = s.start_min_separation_m * s.start_min_separation_m;
    let mut pos: Vec<[f64; 2]> = Vec::with_capacity(s.robots);
    let mut attempts = 0u64;
    while pos.len() < s.robots {
        attempts += 1;
        if attempts > 1_000_000 {
            return Err(ScenarioError {
                key: "swarm.start_half_width_m".into(),
                message: format!(
                    "cannot place {} robots at least {} m apart in a square of half width {w} m (placed {} after 10⁶ draws)",
                    s.robots,
                    s.start_min_separation_m,
                    pos.len()
                ),
            });
        }
        let p = [rng.random_range(-w..w), rng.random_range(-w..w)];
        if pos
            .iter()
            .all(|q| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) >= sep2)
        {
            pos.push(p);
        }
    }
    let pi = std::f64::consts::PI;
    Ok(pos
        .into_iter()
        .map(|p| PlantState {
            x_m: p[0],
            y_m: p[1],
            theta_rad: rng.random_range(-pi..pi),
        })
        .collect())
}

/// The formation every robot of the scenario holds (eq. 29), in f32 as on the robot.
pub(crate) fn formation_of(scenario: &Scenario) -> Result<Formation<HOST_MAX_GOALS>, ScenarioError> {
    let displacements: Vec<Point> = scenario
        .goals
        .iter()
        .map(|d| Point {
            x_m: d[0] as f32,
            y_m: d[1] as f32,
        })
        .collect();
    Formation::new(&displacements).map_err(|e| ScenarioError {
        key: "swarm.robots".into(),
        message: format!("{e} (at most {HOST_MAX_GOALS})"),
    })
}

impl World {
    /// A world at t = 0 for the scenario.
    pub fn new(scenario: Scenario) -> Result<Self, ScenarioError> {
        let (plants, goal_of) = initial_state(&scenario)?;
        let n = scenario.robots;
        let bad = |message: String| ScenarioError {
            key: "swarm.robots".into(),
            message,
        };
        let formation = formation_of(&scenario)?;
        let flash: Vec<HostFlash> = goal_of
            .iter()
            .map(|&g| HostFlash::with(&BootRecords::fresh(GoalId(g as u16))))
            .collect();
        let records: Vec<Option<DurableRecord>> = flash.iter().map(HostFlash::read).collect();
        let mut robots = Vec::with_capacity(n);
        for (i, f) in flash.iter().enumerate() {
            let rec = f
                .boot_records()
                .ok_or_else(|| bad("initial record does not encode".into()))?;
            let robot = Self::boot(&scenario, &formation, i, rec, Instant::ZERO).map_err(|e| ScenarioError {
                key: String::new(),
                message: e.to_string(),
            })?;
            robots.push(robot);
        }
        let metrics = Metrics::new(
            n,
            scenario.control.collision_radius_m as f64,
            scenario.convergence_tolerance_m,
            scenario.coarse_convergence_tolerance_m,
        );
        Ok(World {
            sensors: plants.iter().map(|_| Sensors::new(Pose::default())).collect(),
            outputs: vec![Output::default(); n],
            plants,
            robots,
            remote: None,
            formation,
            flash,
            monitor: Monitor::new(scenario.security.key.swarm_id(), scenario.security.key.key()),
            adversary: (scenario.adversary_rate_hz > 0.0).then(|| {
                Adversary::new(
                    scenario.seed,
                    scenario.adversary_rate_hz,
                    n as u16,
                    scenario.security.key.swarm_id(),
                )
            }),
            accepted_frames: BTreeSet::new(),
            observed_epochs: vec![0; n],
            records,
            in_doubt_since: vec![None; n],
            network: Network::new(scenario.exchange.net, scenario.seed),
            votes: BTreeMap::new(),
            tap: None,
            alive: vec![true; n],
            persist_faults: None,
            step: 0,
            metrics,
            exchange: ExchangeStats::default(),
            scenario,
        })
    }

    pub(crate) fn boot(
        s: &Scenario,
        formation: &Formation<HOST_MAX_GOALS>,
        i: usize,
        records: BootRecords,
        now: Instant,
    ) -> Result<HostRobot, firmware::agent::AgentError> {
        let schedule = Schedule {
            enabled: s.exchange.enabled,
            period: s.exchange.period,
            roster: s.robots as u16,
            seed: (s.seed as u32) ^ ((s.seed >> 32) as u32),
        };
        Robot::new(
            RobotId(i as u16),
            s.control,
            s.platform,
            formation.clone(),
            schedule,
            s.exchange.swap,
            &s.security.key,
            records,
            now,
        )
    }

    /// Reboots robot `i`: everything but its flash is lost. It boots from the
    /// newest valid record (a robot whose flash holds none cannot boot and
    /// keeps its old state; that cannot happen with two slots and whole writes).
    pub fn reboot(&mut self, i: usize) {
        if self.remote.is_some() {
            // A robot process owns its flash; reboots are injected in-process only.
            return;
        }
        let Some(record) = self.flash.get(i).and_then(HostFlash::boot_records) else {
            return;
        };
        if let Ok(r) = Self::boot(&self.scenario, &self.formation, i, record, self.now()) {
            self.robots[i] = r;
            self.exchange.reboots += 1;
        }
    }

    /// Marks robot `i` as failed for good (see the `alive` field). Its body
    /// is removed from the arena: a static wreck in the formation would put
    /// its neighbours in the saddle of Proposition 1, which the paper's
    /// controller cannot leave, and the fault simulation is about the
    /// protocol's handling of the failure, not about that known limit.
    pub fn kill(&mut self, i: usize) {
        if let Some(a) = self.alive.get_mut(i) {
            *a = false;
            self.network.forget(RobotId(i as u16));
        }
    }

    /// Which robots are alive.
    pub fn alive(&self) -> &[bool] {
        &self.alive
    }

    /// Enables crash injection at durable writes.
    pub fn set_persist_faults(&mut self, faults: Option<PersistFaults>) {
        self.persist_faults = faults;
    }

    /// The crash injector, with its counters.
    pub fn persist_faults(&self) -> Option<&PersistFaults> {
        self.persist_faults.as_ref()
    }

    /// The radio, to change its knobs or cut links.
    pub fn network_mut(&mut self) -> &mut Network {
        &mut self.network
    }

    /// The live robot farthest from its goal at the current instant, and that
    /// distance; robots for which `skip` is true are left out.
    pub fn worst_live_error(&self, skip: &dyn Fn(usize) -> bool) -> Option<(usize, f64)> {
        let t_s = self.t_s();
        (0..self.plants.len())
            .filter(|&i| self.alive[i] && !skip(i))
            .map(|i| {
                let g = self.goal_position(self.owned_goal(i), t_s);
                let p = &self.plants[i];
                (i, ((g[0] - p.x_m).powi(2) + (g[1] - p.y_m).powi(2)).sqrt())
            })
            .max_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// Live position of goal `g` now.
    pub fn goal_position_now(&self, g: usize) -> [f64; 2] {
        self.goal_position(g, self.t_s())
    }

    /// Records the `control` call about to be made for robot `i`, if it is tapped.
    fn tap_control(&mut self, now: Instant, i: usize) {
        if let Some((k, log)) = &mut self.tap
            && *k == i
            && let Some(s) = self.sensors.get(i)
        {
            log.push(TapEvent::Control {
                now,
                pose: s.pose,
                neighbours: s.neighbours.iter().collect(),
            });
        }
    }

    /// Starts recording every firmware call made for robot `i` (see [`TapEvent`]).
    pub fn tap(&mut self, i: usize) {
        self.tap = Some((i, Vec::new()));
    }

    /// The calls recorded so far by [`World::tap`].
    pub fn tapped(&self) -> &[TapEvent] {
        self.tap.as_ref().map_or(&[], |(_, log)| log.as_slice())
    }

    /// What the attacker tried and achieved so far, if there is one.
    pub fn adversary_tally(&self) -> Option<&AdversaryTally> {
        self.adversary.as_ref().map(|a| &a.tally)
    }

    /// Installs (or removes) the attacker on the radio.
    pub fn set_adversary(&mut self, adversary: Option<Adversary>) {
        self.adversary = adversary;
    }

    /// What the exchange did so far.
    pub fn exchange_stats(&self) -> &ExchangeStats {
        &self.exchange
    }

    /// What the radio did so far.
    pub fn net_stats(&self) -> &NetStats {
        self.network.stats()
    }

    /// The agents (read only); empty when they run in robot processes.
    pub fn robots(&self) -> &[HostRobot] {
        &self.robots
    }

    /// The decoded content of every robot's flash.
    pub fn records(&self) -> &[Option<DurableRecord>] {
        &self.records
    }

    /// The scenario being run.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// Current simulated time.
    pub fn now(&self) -> Instant {
        Instant::from_micros(self.step * self.scenario.dt.micros)
    }

    fn t_s(&self) -> f64 {
        self.now().micros as f64 * 1e-6
    }

    /// Robot poses, in id order.
    pub fn plants(&self) -> &[PlantState] {
        &self.plants
    }

    /// The last controller outputs, in id order.
    pub fn outputs(&self) -> &[Output] {
        &self.outputs
    }

    /// Goal index each robot currently tracks (its durably owned goal).
    pub fn goal_of(&self) -> Vec<usize> {
        (0..self.plants.len()).map(|i| self.owned_goal(i)).collect()
    }

    /// Goal robot `i` durably owns: from its agent, or from its process's latest reply.
    fn owned_goal(&self, i: usize) -> usize {
        match &self.remote {
            Some(r) => r.owned_goal(i),
            None => self.robots[i].owned_goal().index(),
        }
    }

    /// Live position of goal `g` at `t_s` (eq. 29), f64.
    fn goal_position(&self, g: usize, t_s: f64) -> [f64; 2] {
        let (lx, ly, _) = self.scenario.leader.pose_at(t_s);
        let d = self.scenario.goals.get(g).copied().unwrap_or([f64::NAN; 2]);
        [lx + d[0], ly + d[1]]
    }

    /// Senses every pair once: pair metrics, and the neighbour sets.
    fn sense(&mut self) {
        let range2 = self.scenario.sensing_range_m * self.scenario.sensing_range_m;
        for (s, p) in self.sensors.iter_mut().zip(&self.plants) {
            s.pose = Pose {
                x_m: p.x_m as f32,
                y_m: p.y_m as f32,
                theta_rad: p.theta_rad as f32,
            };
            s.neighbours.clear();
        }
        let n = self.plants.len();
        // A robot that failed for good is taken off the floor: nobody senses
        // it and it takes no part in the distance checks (see `kill`).
        for i in (0..n).filter(|&i| self.alive[i]) {
            for j in (i + 1..n).filter(|&j| self.alive[j]) {
                let (a, b) = (self.plants[i], self.plants[j]);
                let d2 = (a.x_m - b.x_m).powi(2) + (a.y_m - b.y_m).powi(2);
                self.metrics.pair(i, j, d2.sqrt());
                if d2 <= range2 {
                    let (pa, pb) = (self.sensors[i].pose.position(), self.sensors[j].pose.position());
                    self.sensors[i].neighbours.insert(pa, pb);
                    self.sensors[j].neighbours.insert(pb, pa);
                }
            }
        }
    }

    /// Largest distance from a robot to its live (unfrozen) goal at `t_s`.
    fn max_error_m(&self, t_s: f64) -> f64 {
        self.plants
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let g = self.goal_position(self.owned_goal(i), t_s);
                ((g[0] - p.x_m).powi(2) + (g[1] - p.y_m).powi(2)).sqrt()
            })
            .fold(0.0, f64::max)
    }

    /// One lockstep tick: sense, exchange, control, integrate.
    pub fn step(&mut self) {
        if self.remote.is_some() {
            self.step_remote();
            return;
        }
        let now = self.now();
        let t_s = self.t_s();
        self.sense();
        let leader = self.scenario.leader.state_at(t_s);
        for ((r, s), _) in self
            .robots
            .iter_mut()
            .zip(&self.sensors)
            .zip(&self.alive)
            .filter(|(_, a)| **a)
        {
            r.begin_tick(now, &s.pose, &leader);
        }
        if let Some((k, log)) = &mut self.tap
            && let Some(s) = self.sensors.get(*k)
        {
            log.push(TapEvent::BeginTick {
                now,
                pose: s.pose,
                leader,
            });
        }
        if self.scenario.exchange.enabled {
            self.exchange_rounds(now, t_s);
        }
        let err = self.max_error_m(t_s);
        self.metrics.errors(t_s, err);
        for i in 0..self.plants.len() {
            self.tap_control(now, i);
            if !self.alive[i] {
                // A dead robot's motors are off; it stays where it stopped.
                self.outputs[i] = Output {
                    scale: 1.0,
                    ..Output::default()
                };
                continue;
            }
            let out = self.robots[i].control(now, &self.sensors[i]);
            self.metrics.control(
                i,
                t_s,
                out.frozen,
                out.wheels.max_abs_radps() as f64,
                out.fault.is_some(),
            );
            self.outputs[i] = out;
        }
        let dt_s = self.scenario.dt.micros as f64 * 1e-6;
        for (p, o) in self.plants.iter_mut().zip(&self.outputs) {
            p.advance(o.applied.v_mps as f64, o.applied.omega_radps as f64, dt_s);
        }
        self.step += 1;
    }

    /// Drains every robot's protocol outputs and delivers due frames, round
    /// after round, until nothing is left for this instant. With zero latency a
    /// whole exchange completes within the tick.
    fn exchange_rounds(&mut self, now: Instant, t_s: f64) {
        // The attacker transmits once per tick, after the first drain.
        let dt_s = self.scenario.dt.micros as f64 * 1e-6;
        let mut attacks = self.adversary.as_mut().map(|a| a.tick(dt_s)).unwrap_or_default();
        for round in 0..MAX_ROUNDS_PER_TICK {
            let mut busy = false;
            for i in 0..self.robots.len() {
                if self.alive[i] {
                    busy |= self.drain(i, now, t_s);
                }
            }
            let due = self.network.take_due(now);
            if due.is_empty() && !busy && attacks.is_empty() {
                return;
            }
            for p in due {
                self.deliver(now, p.from, p.to, &p.bytes, None);
            }
            for a in std::mem::take(&mut attacks) {
                if self.alive.get(a.to.index()).copied().unwrap_or(false) {
                    self.deliver(now, a.from, a.to, &a.bytes, Some(a.attack));
                }
            }
            if round + 1 == MAX_ROUNDS_PER_TICK {
                self.exchange.round_limit_hits += 1;
            }
        }
    }

    /// Robot `to`'s link epoch now: read from the agent in process, or as
    /// last seen on the air for robot processes (0: a fresh robot's).
    fn epoch_of(&self, to: RobotId) -> u16 {
        match self.robots.get(to.index()) {
            Some(r) => r.link_epoch().unwrap_or(0),
            None => self.observed_epochs.get(to.index()).copied().unwrap_or(0),
        }
    }

    /// The plaintext of frame `bytes` as robot `to` would open it, read by
    /// the key-holding monitor (the checker never reaches into a robot).
    fn monitor_open<'a>(&self, to: RobotId, bytes: &[u8], out: &'a mut [u8; MAX_SEALED]) -> Option<&'a [u8]> {
        self.monitor
            .open(bytes, self.epoch_of(to), out)
            .ok()
            .map(|(_, plain)| plain)
    }

    /// One frame into robot `to`'s receiver, from the radio (`attack` None)
    /// or from the attacker; judged by the link checker.
    fn deliver(&mut self, now: Instant, from: RobotId, to: RobotId, bytes: &[u8], attack: Option<Attack>) {
        if let Some((k, log)) = &mut self.tap
            && *k == to.index()
        {
            log.push(TapEvent::Frame {
                now,
                from,
                bytes: bytes.to_vec(),
            });
        }
        let Some(r) = self.robots.get_mut(to.index()) else {
            return;
        };
        let result = r.handle_frame(now, from, bytes);
        self.exchange.link.count(&result);
        if let Err(RxError::Frame(_)) = result {
            self.exchange.frames_rejected += 1;
        }
        if matches!(result, Err(RxError::Auth(_))) {
            return;
        }
        // The link accepted it. If it is a Yes vote, the decider has it now
        // (whoever put it on the air); it decides on the first it receives.
        let mut plain = [0u8; MAX_SEALED];
        let opened = self.monitor_open(to, bytes, &mut plain);
        // A tag that verifies under the swarm key: a member sealed it.
        let genuine = opened.is_some();
        if let Some((txn, position_m)) = opened.and_then(yes_vote) {
            self.votes.entry(txn).or_insert(position_m);
        }
        if protocol::auth::is_notice(bytes) {
            // A notice carries nothing for the protocol; a replayed one only
            // re-teaches an epoch (protocol::auth), so it is outside the
            // at-most-once check.
            self.exchange.link.notices += 1;
            if attack.is_some()
                && let Some(adv) = self.adversary.as_mut()
            {
                adv.tally.notice_replays += 1;
            }
            return;
        }
        // The link accepted it.
        let id = frame_id(to, bytes);
        let first = id.is_some_and(|id| self.accepted_frames.insert(id));
        if !first {
            self.exchange.replays_accepted += 1;
            self.note_violation(format!(
                "t = {now}: robot {} accepted a frame it had accepted before (or no authenticated frame), from {}{}",
                to.0,
                from.0,
                attack.map_or(String::new(), |a| format!(" (attacker, {a:?})"))
            ));
        }
        if attack.is_some()
            && let Some(adv) = self.adversary.as_mut()
        {
            if first && genuine {
                adv.tally.late_deliveries += 1;
            } else {
                adv.tally.successes += 1;
            }
        }
    }

    /// Persist, then send, then events, for robot `i`. True if it did anything.
    fn drain(&mut self, i: usize, now: Instant, t_s: f64) -> bool {
        if let Some((k, log)) = &mut self.tap
            && *k == i
        {
            log.push(TapEvent::Drain { now });
        }
        let mut did = false;
        while let Some((token, record)) = self.robots[i].poll_persist() {
            let crash = self.persist_faults.as_mut().and_then(|f| f.draw(&record));
            match crash {
                Some(keep) => self.flash[i].write_torn(&record, keep),
                None => self.flash[i].write(&record),
            }
            match record.kind() {
                RecordKind::Swap => {
                    self.exchange.link.swap_writes += 1;
                    self.records[i] = self.flash[i].read();
                    self.after_write(i, now);
                }
                RecordKind::Sealer => self.exchange.link.sealer_writes += 1,
            }
            if crash.is_some() {
                // Power lost before the robot learned the write finished:
                // nothing that depended on it has been sent.
                self.reboot(i);
                return true;
            }
            self.robots[i].handle_persisted(token);
            did = true;
        }
        let mut buf = [0u8; MAX_FRAME];
        while let Some((to, len)) = self.robots[i].poll_transmit(now, &mut buf) {
            let d = self.plants.get(to.index()).map_or(f64::INFINITY, |q| {
                let p = &self.plants[i];
                ((p.x_m - q.x_m).powi(2) + (p.y_m - q.y_m).powi(2)).sqrt()
            });
            let frame = &buf[..len.min(MAX_FRAME)];
            if let Some(a) = self.adversary.as_mut() {
                a.hear(RobotId(i as u16), to, frame);
            }
            self.network.send(now, RobotId(i as u16), to, frame, d);
            did = true;
        }
        while let Some(ev) = self.robots[i].poll_event() {
            self.on_event(i, ev, t_s);
            did = true;
        }
        did
    }

    /// The checker, after every durable write: ownership is a permutation,
    /// and in-doubt time is tracked from the durable record.
    fn after_write(&mut self, i: usize, now: Instant) {
        let violations = checker::check_permutation(&self.records, self.scenario.goals.len());
        if !violations.is_empty() {
            self.exchange.assignment_violations += 1;
            self.note_violation(format!(
                "t = {now}: after robot {i} wrote {:?}: {violations:?}",
                self.records[i]
            ));
        }
        let prepared = self.records[i].and_then(|r| r.prepared).map(|p| p.txn);
        let since = &mut self.in_doubt_since[i];
        match (*since, prepared) {
            (Some((t, _)), Some(p)) if t == p => {}
            (old, p) => {
                if let Some((_, start)) = old {
                    let d = (now - start).micros as f64 * 1e-6;
                    self.exchange.max_in_doubt_s = self.exchange.max_in_doubt_s.max(d);
                }
                *since = p.map(|t| (t, now));
            }
        }
    }

    fn note_violation(&mut self, what: String) {
        if self.exchange.first_violation.is_none() {
            self.exchange.first_violation = Some(what);
        }
    }

    /// Propositions 2 and 3, checked at the decider's commit: on the positions
    /// the decision used, the swap must lower the sum of squared position
    /// errors of the two robots (eq. 39). A tolerance of 1e-4 m² absorbs f32
    /// rounding. The same sum on the true positions is also computed; if it
    /// went up (possible with a stale vote), that is counted separately.
    fn on_event(&mut self, i: usize, ev: Event, t_s: f64) {
        match ev {
            Event::Committed {
                txn,
                peer,
                old_goal,
                new_goal,
                role: Role::Decider,
            } => {
                self.exchange.goal_swaps += 1;
                self.exchange.swaps.push(SwapRecord {
                    t_s,
                    robot: i,
                    peer: peer.index(),
                    old_goal: old_goal.index(),
                    new_goal: new_goal.index(),
                });
                let (Some(&pk), Some(&pl)) = (self.plants.get(i), self.plants.get(peer.index())) else {
                    return;
                };
                let (gm, gn) = (
                    self.goal_position(old_goal.index(), t_s),
                    self.goal_position(new_goal.index(), t_s),
                );
                let own = self.sensors[i].pose;
                let used_k = [own.x_m as f64, own.y_m as f64];
                let used_l = self
                    .votes
                    .remove(&(txn.proposer.0, txn.seq))
                    .map_or([f64::NAN; 2], |p| [p[0] as f64, p[1] as f64]);
                let before = checker::pair_cost(used_k, gm, used_l, gn);
                let after = checker::pair_cost(used_k, gn, used_l, gm);
                if after.is_nan() || after > before + 1e-4 {
                    self.exchange.proposition_violations += 1;
                    self.note_violation(format!(
                        "t = {t_s:.2} s: swap robot {i} <-> {peer} raised the squared-error sum it decided on from {before:.4} to {after:.4}"
                    ));
                }
                let true_before = checker::pair_cost([pk.x_m, pk.y_m], gm, [pl.x_m, pl.y_m], gn);
                let true_after = checker::pair_cost([pk.x_m, pk.y_m], gn, [pl.x_m, pl.y_m], gm);
                if true_after > true_before + 1e-4 {
                    self.exchange.stale_position_increases += 1;
                }
            }
            Event::Aborted { txn, .. } if txn.proposer.index() == i => {
                self.exchange.swap_aborts += 1;
                self.votes.remove(&(txn.proposer.0, txn.seq));
            }
            _ => {}
        }
    }

    /// Final in-doubt accounting at the end of a run.
    fn close_in_doubt(&mut self, now: Instant) {
        for (_, start) in self.in_doubt_since.iter().flatten() {
            let d = (now - *start).micros as f64 * 1e-6;
            self.exchange.max_in_doubt_s = self.exchange.max_in_doubt_s.max(d);
        }
    }

    /// Violations of the ownership invariant right now.
    pub fn check_ownership(&self) -> Vec<Violation> {
        checker::check_permutation(&self.records, self.scenario.goals.len())
    }

    /// One trace row per robot for the current outputs, at the time they were computed.
    fn write_trace(&self, t_s: f64, before: &[PlantState], out: &mut dyn Write) -> io::Result<()> {
        for (i, (p, o)) in before.iter().zip(&self.outputs).enumerate() {
            writeln!(
                out,
                "{t_s:.2},{i},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.4},{:.4},{}",
                p.x_m,
                p.y_m,
                p.theta_rad,
                o.goal.x_m,
                o.goal.y_m,
                o.applied.v_mps,
                o.applied.omega_radps,
                o.wheels.right_radps,
                o.wheels.left_radps,
                o.frozen as u8
            )?;
        }
        Ok(())
    }

    /// Runs to the end of the scenario, writing the trace if asked.
    pub fn run(self, trace: Option<&mut dyn Write>) -> io::Result<RunResult> {
        self.run_with_progress(trace, &mut |_, _| {})
    }

    /// As [`World::run`], calling `progress(step, steps)` every 100 steps.
    pub fn run_with_progress(
        mut self,
        mut trace: Option<&mut dyn Write>,
        progress: &mut dyn FnMut(u64, u64),
    ) -> io::Result<RunResult> {
        let steps = self.scenario.steps();
        if let Some(t) = trace.as_deref_mut() {
            writeln!(t, "t,id,x,y,theta,x_d,y_d,v,omega,omega_r,omega_l,freeze")?;
        }
        let mut before = Vec::with_capacity(self.plants.len());
        while self.step < steps {
            let sample = self.step.is_multiple_of(self.scenario.trace_every_steps);
            let t_s = self.t_s();
            if sample && trace.is_some() {
                before.clone_from(&self.plants);
            }
            self.step();
            if let Some(why) = self.transport_stopped() {
                return Err(io::Error::other(why.to_string()));
            }
            if self.step.is_multiple_of(100) {
                progress(self.step, steps);
            }
            if let (true, Some(t)) = (sample, trace.as_deref_mut()) {
                self.write_trace(t_s, &before, t)?;
            }
        }
        // Final observation at t_end: distances and errors, no control.
        let t_end = self.t_s();
        self.sense();
        let err = self.max_error_m(t_end);
        self.metrics.errors(t_end, err);
        self.close_in_doubt(self.now());
        Ok(RunResult {
            steps,
            sim_time_s: t_end,
            figures: self.metrics.figures(t_end),
            exchange: ExchangeStats {
                adversary: self.adversary_tally().cloned(),
                ..self.exchange.clone()
            },
            net: *self.network.stats(),
            transport: self.remote.take().map(|r| r.finish(t_end)),
        })
    }
}
