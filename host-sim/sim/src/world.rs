//! The lockstep world: N firmware agents over an exact f64 plant.
//!
//! Each tick at t_k, in robot-id order:
//! 1. every robot senses the world *as it is at t_k* (own pose, as from motion
//!    capture, and the positions of robots within sensing range);
//! 2. the exchange: every robot's protocol outputs are drained and the radio
//!    delivers what is due, round after round, until nothing moves;
//! 3. every robot's firmware computes its wheel command;
//! 4. the plant integrates every robot over dt with its command held.
//!
//! Sensing for all robots happens before any robot moves, so the id order
//! cannot favour anyone. The agents run behind a [`Fleet`] (in this process,
//! or as robot processes); the world drives the same phases either way.

use crate::adversary::{Adversary, AdversaryTally, Injection};
use crate::checker::proposition::Commit;
use crate::checker::{self, Breach, Checkers, Violation};
use crate::deliveries::Deliveries;
use crate::flash::Flash;
use crate::fleet::{Delivery, Fleet, FleetError, InProcess, Reception, Rewind, RoundView, Sink, TickView};
use crate::grid::Grid;
use crate::metrics::{Figures, Metrics};
use crate::near::NearLists;
use crate::network::{Hearers, NetStats, Network};
use crate::plant::{DiffDrive, PlantState};
use crate::scenario::{Scenario, ScenarioError};
use crate::sensing::Sensing;
use firmware::agent::{BootRecords, Persist, RecordKind, RxError};
use firmware::replay::{TapeError, TapeEvent};
use firmware::{Output, Pose, Sensors, Wheels};
use protocol::auth::{MAX_SEALED, Monitor, OpenError};
use protocol::record::DurableRecord;
use protocol::swap::{Event, Role};
use protocol::wire::{self, Message, Vote};
use protocol::{GoalId, Instant, RobotId};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::io::{self, Write};
use std::ops::Range;
use std::sync::Arc;

pub use crate::boot::{HOST_MAX_GOALS, HostRobot};
use crate::time::Seconds;

/// A simulated robot's flash.
pub type HostFlash = Flash;

/// Delivery rounds within one tick before the world stops (a bound, so a
/// livelocked protocol cannot hang the simulation; counted if ever hit).
pub const MAX_ROUNDS_PER_TICK: usize = 64;

/// Up to this many robots, sensing scans every pair instead of building the
/// grid: below it the grid's build and queries cost more than the pairs they
/// skip (paper-sim1's 48 robots sit within a few cells of each other). Both
/// visit the pairs in the same order, so the run is the same either way.
const ALL_PAIRS_MAX_ROBOTS: usize = 128;

/// From this many robots the sensing search runs on every core, as the
/// control steps do ([`crate::fleet::PARALLEL_CONTROL_MIN`]).
pub const PARALLEL_SENSE_MIN: usize = crate::fleet::PARALLEL_CONTROL_MIN;

/// Robots per rayon task of the sensing search.
const PARALLEL_SENSE_CHUNK: usize = 64;

/// The skin of the sensing's neighbour lists, as a fraction of their range
/// (crate::near): a robot's list holds about (1.2)² = 1.44 times the robots
/// in range (the 3 x 3 cells held 9/π = 2.9 times), and at the paper's top
/// speed, 0.6 m/s, lasts about 50 ticks of 10 ms at a 3 m range.
const SKIN_OF_RANGE: f64 = 0.2;

/// The same for the radio's lists: 2 m at a 10 m range, so a list lasts
/// about 160 ticks at 0.6 m/s and holds 1.44 times the robots in range.
const RADIO_SKIN_OF_RANGE: f64 = 0.2;

/// Fewest broadcasters in one replay for whom `Env::prepare_broadcasts`
/// finds the receivers on every core (fewer are found as they transmit).
const PARALLEL_BROADCASTS_MIN: usize = 8;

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
    /// Nonces under which a robot sealed a second, different frame (the
    /// nonce checker, across wiped and restored flash): must be 0.
    pub nonce_reuses: u64,
    /// Robots whose link flash was wiped (the DST's fault), then rebooted.
    pub flash_wipes: u64,
    /// Robots whose link flash was restored from an old image, then rebooted.
    pub flash_restores: u64,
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
    /// The first breach of each kind the checkers saw, in order.
    pub breaches: Vec<Breach>,
    /// Every committed swap, in order.
    pub swaps: Vec<SwapRecord>,
    /// Proposals started, aborts by reason, round trips (crate::attempts).
    pub attempts: crate::attempts::Attempts,
}

/// Frames received, by what the link (`protocol::auth::Opener`, in
/// `firmware::agent::Robot`) made of them.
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
    /// Notices received: frames that told a robot a peer's salt.
    pub notices: u64,
    /// Beacons received and opened (`firmware::agent`, partners by gain).
    pub beacons: u64,
    /// Durable writes of the swap record.
    pub swap_writes: u64,
    /// Durable writes of the sealer's counter reservation (its epoch).
    pub sealer_writes: u64,
    /// Authentic, but from a sender whose counters went back (its flash was
    /// wiped or restored): the receiver rotated its session.
    pub rewound: u64,
    /// From a peer without a window while every window held a floor: the
    /// receiver rotated its session to give one up (`protocol::auth`, "A
    /// bounded table of peers"; only beyond `firmware::agent::LINK_PEERS`).
    pub table_full: u64,
    /// Beacons dropped unverified because they would have changed nothing
    /// (`firmware::agent`, "Beacons that change nothing"); not in `beacons`.
    #[serde(default)]
    pub beacons_unheeded: u64,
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
                OpenError::Rewound => &mut self.rewound,
                OpenError::TableFull => &mut self.table_full,
            },
            Err(RxError::Beacon) => &mut self.malformed,
            Err(RxError::Unheeded) => &mut self.beacons_unheeded,
        };
        *slot += 1;
    }

    /// Counts `result` of delivery `d` as [`Env`]'s `received` would if it
    /// changes nothing else there (the receiver's salt aside, which the
    /// caller checks: [`Sink::salts_heard`]), and says whether it did. So
    /// are a frame the link refused or left unheeded, and an accepted beacon
    /// or a notice not from the adversary: `accepted` only counts those.
    pub fn count_quiet(&mut self, d: &Delivery, result: &Result<(), RxError>) -> bool {
        let kind = match result {
            Err(RxError::Auth(_) | RxError::Unheeded) => None,
            Ok(()) if protocol::auth::is_beacon(d.bytes) => Some(&mut self.beacons),
            Ok(()) if protocol::auth::is_notice(d.bytes) && d.attack.is_none() => Some(&mut self.notices),
            _ => return false,
        };
        if let Some(kind) = kind {
            *kind += 1;
        }
        self.count(result);
        true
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
            (&mut self.beacons, o.beacons),
            (&mut self.swap_writes, o.swap_writes),
            (&mut self.sealer_writes, o.sealer_writes),
            (&mut self.rewound, o.rewound),
            (&mut self.table_full, o.table_full),
            (&mut self.beacons_unheeded, o.beacons_unheeded),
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
            + self.rewound
            + self.table_full
    }
}

/// The firmware calls made for one robot, in the order the world made them,
/// as the tape holds them (`firmware::replay::TapeEvent`): enough to replay
/// that robot's agent elsewhere (for example on the MCU image) and compare
/// its outputs. The first call a tape cannot hold (a frame or a neighbour
/// list too long) ends the recording, and says so.
#[derive(Debug, Clone)]
struct Tap {
    robot: usize,
    calls: Vec<TapeEvent>,
    error: Option<TapeError>,
}

impl Tap {
    fn push(&mut self, call: Result<TapeEvent, TapeError>) {
        if self.error.is_none() {
            match call {
                Ok(c) => self.calls.push(c),
                Err(e) => self.error = Some(e),
            }
        }
    }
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
    /// Where the agents run.
    fleet: Box<dyn Fleet>,
    /// Robot poses, in id order (the exact f64 plant, eq. 1).
    plants: Vec<PlantState>,
    /// The robots' differential drive, from the scenario's platform.
    drive: DiffDrive,
    /// What each robot senses this tick.
    sensors: Vec<Sensors>,
    /// Noise, latency and dropouts of the sensing, and the wheels' limit.
    sensing: Sensing,
    /// Scratch for the grid's candidates (kept to avoid an allocation a tick).
    near: Vec<usize>,
    /// The sensing grid, rebuilt every tick into the same buffers (swarms
    /// below [`PARALLEL_SENSE_MIN`]).
    sense_grid: Grid,
    /// The sensing's neighbour lists (larger swarms).
    sense_lists: NearLists,
    /// The last controller outputs, in id order.
    outputs: Vec<Output>,
    /// Robot whose inputs are being recorded, and the record.
    tap: Option<Tap>,
    /// Why the run stopped, if the fleet could not go on.
    stopped: Option<String>,
    /// Whether the run's end works out the physical limits ([`World::without_limits`]).
    limits: bool,
    step: u64,
    metrics: Metrics,
    /// Everything the fleet reports into (the [`Sink`]).
    env: Env,
}

/// The world but its agents, plant and sensors: what a fleet reports into.
struct Env {
    scenario: Scenario,
    /// False for robots that failed for good: they no longer step, send or
    /// receive, and their body is taken off the floor (no longer sensed, so
    /// not an obstacle); their flash, and the goal it owns, remain.
    alive: Vec<bool>,
    /// How many of `alive` are true.
    alive_count: usize,
    /// True positions this tick (for radio range and the checkers).
    positions: Vec<[f64; 2]>,
    /// With `exchange.range_m`: each robot's list of the robots that may be
    /// within the range (crate::near), kept up to this tick, so that a
    /// broadcast visits the robots near its sender, not the swarm (the
    /// others are out of range all the same).
    radio_lists: Option<NearLists>,
    /// Scratch for a broadcast's receivers without a range.
    radio_receivers: Vec<(RobotId, f64)>,
    /// With a range: each robot's receivers this tick, once worked out (the
    /// positions hold still within a tick), by robot id.
    radio_cache: Vec<Option<Hearers>>,
    /// The robots whose receivers are in `radio_cache`.
    radio_cached: Vec<usize>,
    /// Each robot's own pose as it sensed it this tick.
    sensed: Vec<Pose>,
    now: Instant,
    t_s: f64,
    /// Crash injection at durable writes, if enabled.
    persist_faults: Option<PersistFaults>,
    /// Reads frames on the air with the swarm key, for the checker only
    /// (no replay window; the robots use their own `Opener`).
    monitor: Monitor,
    /// The attacker on the radio, if any (in-process transport only).
    adversary: Option<Adversary>,
    /// What each robot's flash holds, decoded after every write.
    records: Vec<Option<DurableRecord>>,
    network: Network,
    /// Every link salt each robot has sealed or opened under, latest last
    /// (to read the Proposes on the air, crate::attempts).
    salts: Vec<Vec<u32>>,
    /// The last of each robot's `salts`.
    latest_salt: Vec<Option<u32>>,
    /// What the checkers found, on every core, of the frames the fleet is
    /// about to put on the air (`Sink::prepare_sends`), in that order.
    prepared: Ahead<PreparedSend>,
    /// The same for the receptions the fleet is about to report
    /// (`Sink::prepare_receptions`).
    prepared_rx: Ahead<PreparedRx>,
    /// The checkers, watching from outside.
    checkers: Checkers,
    exchange: ExchangeStats,
    /// Every durable write, for the flash wear report (`crate::wear`).
    writes: crate::wear::WriteLog,
}

/// Answers found ahead, on every core, for the calls that follow in order:
/// each is taken by the call it was found for, and any other call ends them
/// (the rest is then worked out as it comes).
#[derive(Debug)]
struct Ahead<T> {
    found: Vec<T>,
    next: usize,
}

impl<T> Default for Ahead<T> {
    fn default() -> Self {
        Ahead {
            found: Vec::new(),
            next: 0,
        }
    }
}

impl<T: Copy> Ahead<T> {
    /// From now on, `found`, in order.
    fn set(&mut self, found: Vec<T>) {
        self.found = found;
        self.next = 0;
    }

    /// The next answer, if `is_for` says it was found for this call.
    fn take(&mut self, is_for: impl FnOnce(&T) -> bool) -> Option<T> {
        let p = *self.found.get(self.next)?;
        if is_for(&p) {
            self.next += 1;
            Some(p)
        } else {
            self.set(Vec::new());
            None
        }
    }
}

/// What the checkers found of one frame ahead of its `Sink::transmit`.
#[derive(Debug, Clone, Copy)]
struct PreparedSend {
    /// The frame it was found for: sender, addressee, counter and length.
    from: usize,
    to: RobotId,
    counter: u32,
    len: usize,
    /// The nonce checker's answer ([`checker::nonce::Nonces::sealed`]), already recorded.
    nonce: Result<(), checker::nonce::Breach>,
    /// The Propose it carries ([`propose_in`]); `None`: read it at the
    /// transmit, since the replay learns the addressee's salt anew first.
    propose: Option<Option<(u16, u32)>>,
}

/// What the monitor and the nonce checker read of a data frame a robot
/// accepted ([`Env::reading`]).
#[derive(Debug, Clone, Copy)]
struct Reading {
    /// Its tag verified under the swarm key: a member sealed it.
    genuine: bool,
    /// The Yes vote it carries: (transaction, the voter's position).
    yes: Option<((u16, u32), [f32; 2])>,
    /// The transaction of the vote it carries, Yes or No.
    vote: Option<(u16, u32)>,
    /// The salt its sender sealed it under.
    sealed_under: Option<u32>,
}

/// A [`Reading`] found ahead of its `Sink::received`, for the delivery it
/// names (sender, receiver, send-order number, length).
#[derive(Debug, Clone, Copy)]
struct PreparedRx {
    from: RobotId,
    to: RobotId,
    seq: Option<u64>,
    len: usize,
    reading: Reading,
}

/// Fewest receptions in one report whose readings
/// [`Sink::prepare_receptions`] finds on every core.
const PARALLEL_RECEPTIONS_MIN: usize = 64;

/// Whether a robot's link accepted a frame it received this way.
fn accepted_by_link(reception: Reception) -> bool {
    match reception {
        // An unheeded beacon was not opened, so it was not accepted.
        Reception::Handled(result) => !matches!(result, Err(RxError::Auth(_) | RxError::Unheeded)),
        Reception::Accepted => true,
        Reception::Refused | Reception::Missing => false,
    }
}

/// Fewest senders in one replay whose frames [`Sink::prepare_sends`]
/// checks on every core (fewer are checked as they transmit).
const PARALLEL_SENDS_MIN: usize = 8;

/// The transaction of `frame` if it is a Propose (just sealed by a robot
/// whose nonce record gives `sender_salt`, for an addressee last seen at the
/// salts `to_salts`, latest last), read by the key-holding `monitor`. It was
/// sealed for the addressee's salt as its sender knew it: the latest salt
/// the addressee was seen at, else an older one, else none yet.
fn propose_in(
    monitor: &Monitor,
    sender_salt: impl FnOnce() -> Option<u32>,
    to_salts: &[u32],
    frame: &[u8],
) -> Option<(u16, u32)> {
    // Neither is a data frame, so neither is a Propose (nor has a salt
    // on record to open it with).
    if protocol::auth::is_notice(frame) || protocol::auth::is_beacon(frame) {
        return None;
    }
    let from_salt = sender_salt()?;
    let mut plain = [0u8; MAX_SEALED];
    to_salts
        .iter()
        .rev()
        .copied()
        .chain([protocol::auth::NO_SALT])
        .find_map(|to_salt| {
            match monitor
                .open(frame, from_salt, to_salt, &mut plain)
                .ok()
                .map(|(_, p)| wire::decode(p))
            {
                Some(Ok((_, Message::Propose { txn, .. }))) => Some(Some((txn.proposer.0, txn.seq))),
                Some(_) => Some(None),
                None => None,
            }
        })
        .flatten()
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
    /// What the shared channel did (None: the ideal radio).
    pub channel: Option<crate::channel::ChannelReport>,
    /// What the transport did, when it has something to say (robot processes).
    pub transport: Option<serde_json::Value>,
    /// The physical lower bound on convergence (crate::limit); None without a
    /// top speed, or if no robot could converge within the scenario's duration.
    pub lower_bound: Option<crate::limit::LowerBound>,
    /// The final assignment's Σd² over the optimal one's, at the initial
    /// positions and the goals at t = 0 (crate::limit); None above
    /// `limit::MAX_ROBOTS` robots with more goals than robots.
    pub assignment_cost_ratio: Option<f64>,
    /// Every durable write of the run.
    pub writes: crate::wear::WriteLog,
    /// Each robot's flash wear, when the flash is in this process.
    pub flash_wear: Option<Vec<crate::flash::FlashWear>>,
}

/// The transaction and position a Yes vote's plaintext carries.
pub fn yes_vote(plain: &[u8]) -> Option<((u16, u32), [f32; 2])> {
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
        None => match s.start_near_goals_m {
            Some(r) => crate::starts::near_goal_starts(s, r, &mut rng)?,
            None => crate::starts::random_starts(s, &mut rng)?,
        },
    };
    Ok((plants, crate::assign::initial_goals(s, &mut rng)))
}

/// The boot records every robot starts with, from the scenario's assignment.
pub fn initial_boots(s: &Scenario) -> Result<(Vec<PlantState>, Vec<BootRecords>), ScenarioError> {
    let (plants, goal_of) = initial_state(s)?;
    let boots = goal_of
        .iter()
        .enumerate()
        .map(|(i, &g)| BootRecords::fresh(GoalId(g as u16), crate::boot::boot_entropy(s.seed, i, 0)))
        .collect();
    Ok((plants, boots))
}

impl World {
    /// A world at t = 0 for the scenario, its agents in this process.
    pub fn new(scenario: Scenario) -> Result<Self, ScenarioError> {
        Self::with_fleet(scenario, |s, boots| {
            InProcess::boot(s, boots).map(|f| Box::new(f) as Box<dyn Fleet>)
        })
    }

    /// A world at t = 0 whose agents run in the fleet `make` starts from
    /// every robot's boot records.
    pub fn with_fleet<E: From<ScenarioError>>(
        scenario: Scenario,
        make: impl FnOnce(&Scenario, &[BootRecords]) -> Result<Box<dyn Fleet>, E>,
    ) -> Result<Self, E> {
        let (plants, boots) = initial_boots(&scenario)?;
        crate::boot::formation_of(&scenario)?;
        let n = scenario.robots;
        let records: Vec<Option<DurableRecord>> = boots.iter().map(|b| Flash::with(b).read()).collect();
        let fleet = make(&scenario, &boots)?;
        let metrics = Metrics::new(
            n,
            scenario.control.collision_radius_m as f64,
            scenario.convergence_tolerance_m,
            scenario.coarse_convergence_tolerance_m,
        );
        let env = Env {
            alive: vec![true; n],
            alive_count: n,
            positions: plants.iter().map(|p| [p.x_m, p.y_m]).collect(),
            radio_lists: None,
            radio_receivers: Vec::new(),
            radio_cache: Vec::new(),
            radio_cached: Vec::new(),
            sensed: vec![Pose::default(); n],
            now: Instant::ZERO,
            t_s: 0.0,
            persist_faults: None,
            monitor: Monitor::new(scenario.security.key.swarm_id(), scenario.security.key.key()),
            adversary: (scenario.adversary_rate_hz > 0.0).then(|| {
                Adversary::new(
                    scenario.seed,
                    scenario.adversary_rate_hz,
                    n as u16,
                    scenario.security.key.swarm_id(),
                )
            }),
            records,
            network: Network::with_robots(scenario.exchange.net, scenario.seed, scenario.robots),
            salts: Vec::new(),
            latest_salt: Vec::new(),
            prepared: Ahead::default(),
            prepared_rx: Ahead::default(),
            checkers: Checkers::new(n),
            exchange: ExchangeStats::default(),
            writes: crate::wear::WriteLog::default(),
            scenario,
        };
        Ok(World {
            drive: DiffDrive::of(&env.scenario.platform),
            fleet,
            sensors: plants.iter().map(|_| Sensors::new(Pose::default())).collect(),
            sensing: Sensing::new(env.scenario.sensing, env.scenario.seed, n),
            near: Vec::new(),
            sense_grid: Grid::default(),
            sense_lists: NearLists::default(),
            outputs: vec![Output::default(); n],
            plants,
            tap: None,
            stopped: None,
            limits: true,
            step: 0,
            metrics,
            env,
        })
    }

    /// This world without the physical limits at the end of its run
    /// (`lower_bound` and `assignment_cost_ratio` are None): for the timing
    /// commands, which time the simulation loop alone (the bound's matchings
    /// take seconds at 10 000 robots).
    pub fn without_limits(mut self) -> Self {
        self.limits = false;
        self
    }

    /// Reboots robot `i`: everything but its flash is lost. It boots from the
    /// newest valid record (a robot whose flash holds none cannot boot and
    /// keeps its old state; that cannot happen with two slots and whole
    /// writes). A fleet whose robots own their flash (processes) ignores it.
    pub fn reboot(&mut self, i: usize) {
        if self.fleet.reboot(i, self.now()) {
            self.env.exchange.reboots += 1;
        }
    }

    /// Sets robot `i`'s link flash back ([`Rewind`]: wiped, or restored from
    /// an old image) and reboots it, with a new boot's entropy. A fleet whose
    /// robots own their flash (processes) ignores it.
    pub fn rewind_flash(&mut self, i: usize, how: Rewind) {
        if self.fleet.rewind_flash(i, how, self.now()) {
            self.env.exchange.reboots += 1;
            match how {
                Rewind::Wipe => self.env.exchange.flash_wipes += 1,
                Rewind::Restore(_) => self.env.exchange.flash_restores += 1,
            }
        }
    }

    /// Marks robot `i` as failed for good (see `Env::alive`). Its body
    /// is removed from the arena: a static wreck in the formation would put
    /// its neighbours in the saddle of Proposition 1, which the paper's
    /// controller cannot leave, and the fault simulation is about the
    /// protocol's handling of the failure, not about that known limit.
    pub fn kill(&mut self, i: usize) {
        self.env.failed(i);
    }

    /// Plants a deliberately broken robot ([`crate::planted`]); false if the
    /// fleet cannot (robot processes).
    pub fn plant(&mut self, planted: crate::planted::Planted) -> bool {
        self.fleet.plant(planted, self.now())
    }

    /// Which robots are alive.
    pub fn alive(&self) -> &[bool] {
        &self.env.alive
    }

    /// Enables crash injection at durable writes.
    pub fn set_persist_faults(&mut self, faults: Option<PersistFaults>) {
        self.env.persist_faults = faults;
    }

    /// The crash injector, with its counters.
    pub fn persist_faults(&self) -> Option<&PersistFaults> {
        self.env.persist_faults.as_ref()
    }

    /// The radio, to change its knobs or cut links.
    pub fn network_mut(&mut self) -> &mut Network {
        &mut self.env.network
    }

    /// The live robot farthest from its goal at the current instant, and that
    /// distance; robots for which `skip` is true are left out.
    pub fn worst_live_error(&self, skip: &dyn Fn(usize) -> bool) -> Option<(usize, f64)> {
        let t_s = self.t_s();
        (0..self.plants.len())
            .filter(|&i| self.env.alive[i] && !skip(i))
            .map(|i| {
                let g = self.env.goal_position(self.owned_goal(i), t_s);
                let p = &self.plants[i];
                (i, ((g[0] - p.x_m).powi(2) + (g[1] - p.y_m).powi(2)).sqrt())
            })
            .max_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// Live position of goal `g` now.
    pub fn goal_position_now(&self, g: usize) -> [f64; 2] {
        self.env.goal_position(g, self.t_s())
    }

    /// Starts recording every firmware call made for robot `i`, as a tape
    /// holds it (`firmware::replay::TapeEvent`).
    pub fn tap(&mut self, i: usize) {
        self.tap = Some(Tap {
            robot: i,
            calls: Vec::new(),
            error: None,
        });
    }

    /// The calls recorded so far by [`World::tap`], or why a call could not
    /// be recorded (the recording stopped there).
    pub fn tapped(&self) -> Result<&[TapeEvent], TapeError> {
        match &self.tap {
            None => Ok(&[]),
            Some(Tap { error: Some(e), .. }) => Err(*e),
            Some(t) => Ok(&t.calls),
        }
    }

    /// Records `event` if it is a call for the tapped robot `i`.
    fn tape(&mut self, i: usize, event: impl FnOnce() -> Result<TapeEvent, TapeError>) {
        if let Some(t) = &mut self.tap
            && t.robot == i
        {
            t.push(event());
        }
    }

    /// What the attacker tried and achieved so far, if there is one.
    pub fn adversary_tally(&self) -> Option<&AdversaryTally> {
        self.env.adversary.as_ref().map(|a| &a.tally)
    }

    /// Installs (or removes) the attacker on the radio.
    pub fn set_adversary(&mut self, adversary: Option<Adversary>) {
        self.env.adversary = adversary;
    }

    /// What the exchange did so far.
    pub fn exchange_stats(&self) -> &ExchangeStats {
        &self.env.exchange
    }

    /// What the radio did so far.
    pub fn net_stats(&self) -> &NetStats {
        self.env.network.stats()
    }

    /// The agents (read only), when they run in this process.
    pub fn robots(&self) -> &[HostRobot] {
        self.fleet.agents().unwrap_or(&[])
    }

    /// The decoded content of every robot's flash.
    pub fn records(&self) -> &[Option<DurableRecord>] {
        &self.env.records
    }

    /// The scenario being run.
    pub fn scenario(&self) -> &Scenario {
        &self.env.scenario
    }

    /// Current simulated time.
    pub fn now(&self) -> Instant {
        Instant::from_micros(self.step * self.env.scenario.dt.as_micros())
    }

    fn t_s(&self) -> f64 {
        self.now().as_secs_f64()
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

    /// Goal robot `i` durably owns, as its agent believes.
    pub fn owned_goal(&self, i: usize) -> usize {
        self.fleet.owned_goal(i).index()
    }

    /// Process id of robot `i`, when the robots run as processes.
    pub fn robot_pid(&self, i: usize) -> Option<u32> {
        self.fleet.pid(i)
    }

    /// Why the run stopped, when the fleet could not go on.
    pub fn transport_stopped(&self) -> Option<&str> {
        self.stopped.as_deref()
    }

    /// Senses every pair once: pair metrics, and the neighbour sets.
    fn sense(&mut self) {
        if !self.env.scenario.sensing.senses_ideally() {
            return self.sense_modelled();
        }
        let range2 = self.env.scenario.sensing_range_m * self.env.scenario.sensing_range_m;
        for (((s, p), own), at) in self
            .sensors
            .iter_mut()
            .zip(&self.plants)
            .zip(&mut self.env.sensed)
            .zip(&mut self.env.positions)
        {
            s.pose = Pose {
                x_m: p.x_m as f32,
                y_m: p.y_m as f32,
                theta_rad: p.theta_rad as f32,
            };
            s.neighbours.clear();
            *own = s.pose;
            *at = [p.x_m, p.y_m];
        }
        let n = self.plants.len();
        // A robot that failed for good is taken off the floor: nobody senses
        // it and it takes no part in the distance checks (see `kill`).
        let alive = &self.env.alive;
        let plants = &self.plants;
        let small = n <= ALL_PAIRS_MAX_ROBOTS;
        let mut grid = std::mem::take(&mut self.sense_grid);
        if !small && n < PARALLEL_SENSE_MIN {
            grid.rebuild(
                self.cell_m(),
                (0..n)
                    .filter(|&i| alive[i])
                    .map(|i| (i, [plants[i].x_m, plants[i].y_m])),
            );
        }
        // Each pair once, from its lower id: robot i learns its higher
        // neighbours j now, and j learns i now too. Robots are visited in
        // ascending id, so every robot hears of its lower neighbours in
        // ascending order before its own turn adds the higher ones, sorted:
        // the ascending order the all-pairs scan inserted neighbours in.
        let mut higher = HigherPairs::default();
        if small {
            sense_all_pairs(&self.env.positions, alive, range2, &mut self.metrics, &mut self.sensors);
        } else if n < PARALLEL_SENSE_MIN {
            for i in (0..n).filter(|&i| alive[i]) {
                let threshold_m2 = self.metrics.pair_threshold_m2();
                higher.find(&grid, plants, i, threshold_m2, range2);
                higher.apply(i, &mut self.metrics, &mut self.sensors);
            }
        } else {
            // The search, the bulk of the work, on every core. Each robot
            // scans its own list and fills its own neighbour set, in
            // ascending id: the order the serial pass above inserts in (lower
            // neighbours on their turns, then its own higher ones, sorted),
            // so the set is the same, and no robot writes another's. Only the
            // pair metrics go through one thread, in id order, so the run does
            // not depend on the number of threads. The threshold of the tick's
            // start is never below a later one, so no pair the metrics need
            // is left out; d² is the same bits seen from either end. The
            // lists (crate::near) hold every pair within a cell, as the grid's
            // 3 x 3 cells did: the threshold is never above a cell's square
            // unless `exact_min_pair_distance` measures every pair.
            use rayon::prelude::*;
            let cell_m = self.cell_m();
            let lists = &mut self.sense_lists;
            if lists.range_m() != cell_m {
                *lists = NearLists::new(cell_m, SKIN_OF_RANGE * cell_m);
            }
            lists.refresh(&self.env.positions, alive);
            let lists = &*lists;
            let positions = &self.env.positions;
            let threshold_m2 = self.metrics.pair_threshold_m2();
            let seen = &self.env.sensed;
            let measured: Vec<Vec<(usize, usize, f64)>> = self
                .sensors
                .par_chunks_mut(PARALLEL_SENSE_CHUNK)
                .enumerate()
                .map_init(Vec::new, |near, (run, chunk)| {
                    let mut measured = Vec::new();
                    for (k, s) in chunk.iter_mut().enumerate() {
                        let i = run * PARALLEL_SENSE_CHUNK + k;
                        let (Some(a), true) = (positions.get(i), alive.get(i).copied().unwrap_or(false)) else {
                            continue;
                        };
                        near.clear();
                        for j in lists.near(i).iter().map(|&j| j as usize) {
                            let (Some(b), true) = (positions.get(j), alive.get(j).copied().unwrap_or(false)) else {
                                continue;
                            };
                            let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
                            let d2 = dx * dx + dy * dy;
                            if j > i && d2 <= threshold_m2 {
                                measured.push((i, j, d2));
                            }
                            if d2 <= range2 {
                                near.push(j);
                            }
                        }
                        let pa = s.pose.position();
                        for pb in near.iter().filter_map(|&j| seen.get(j)).map(Pose::position) {
                            s.neighbours.insert(pa, pb);
                        }
                    }
                    measured
                })
                .collect();
            for (i, j, d2) in measured.into_iter().flatten() {
                self.metrics.pair_squared(i, j, d2);
            }
        }
        self.sense_grid = grid;
        self.exact_min_pair_distance();
    }

    /// Cells of the sensing grid: at least the sensing range, so that every
    /// sensed neighbour is in the 3 × 3 cells around a robot, and at least r.
    fn cell_m(&self) -> f64 {
        let s = &self.env.scenario;
        s.sensing_range_m.max(f64::from(s.control.collision_radius_m)).max(1e-3)
    }

    /// The grid reports only (a superset of) the pairs within a cell of each
    /// other. The closest approach stays exact: while no pair has ever come that close, every
    /// pair is measured (an O(N²) tick, only early in sparse runs).
    fn exact_min_pair_distance(&mut self) {
        if self.metrics.min_pair_distance_m() <= self.cell_m() {
            return;
        }
        let n = self.plants.len();
        for i in (0..n).filter(|&i| self.env.alive[i]) {
            for j in (i + 1..n).filter(|&j| self.env.alive[j]) {
                let (a, b) = (self.plants[i], self.plants[j]);
                let d2 = (a.x_m - b.x_m).powi(2) + (a.y_m - b.y_m).powi(2);
                if d2.sqrt() > self.cell_m() {
                    self.metrics.pair_squared(i, j, d2);
                }
            }
        }
    }

    /// [`Self::sense`] through the sensing model (crate::sensing): the robots
    /// see a delayed, noisy world and sometimes nothing new; the metrics and
    /// `env.positions` still get the true state.
    fn sense_modelled(&mut self) {
        let range2 = self.env.scenario.sensing_range_m * self.env.scenario.sensing_range_m;
        let n = self.plants.len();
        for (at, p) in self.env.positions.iter_mut().zip(&self.plants) {
            *at = [p.x_m, p.y_m];
        }
        let alive = &self.env.alive;
        let plants = &self.plants;
        let cell_m = self.cell_m();
        let truth = Grid::build(
            cell_m,
            (0..n)
                .filter(|&i| alive[i])
                .map(|i| (i, [plants[i].x_m, plants[i].y_m])),
        );
        let mut near = std::mem::take(&mut self.near);
        for i in (0..n).filter(|&i| self.env.alive[i]) {
            let a = self.plants[i];
            truth.near([a.x_m, a.y_m], &mut near);
            for &j in near.iter().filter(|&&j| j > i) {
                let b = self.plants[j];
                self.metrics
                    .pair_squared(i, j, (a.x_m - b.x_m).powi(2) + (a.y_m - b.y_m).powi(2));
            }
        }
        self.exact_min_pair_distance();
        let seen = self.sensing.delayed(&self.plants);
        let alive = &self.env.alive;
        let delayed = Grid::build(
            cell_m,
            (0..n).filter(|&i| alive[i]).map(|i| (i, [seen[i].x_m, seen[i].y_m])),
        );
        let first = self.step == 0;
        for i in 0..n {
            // A lost sample leaves the robot with its previous one (never on
            // the first tick, which has none).
            if !first && self.sensing.dropped() {
                continue;
            }
            let pose = self.sensing.own_pose(&seen[i]);
            let mut s = Sensors::new(pose);
            if self.env.alive[i] {
                delayed.near([seen[i].x_m, seen[i].y_m], &mut near);
                for &j in near.iter().filter(|&&j| j != i) {
                    let (a, b) = (seen[i], seen[j]);
                    if (a.x_m - b.x_m).powi(2) + (a.y_m - b.y_m).powi(2) <= range2 {
                        let q = self.sensing.neighbour(&b);
                        s.neighbours.insert(pose.position(), q);
                    }
                }
            }
            self.env.sensed[i] = pose;
            self.sensors[i] = s;
        }
        self.near = near;
    }

    /// Largest distance from a robot to its live (unfrozen) goal at `t_s`.
    fn max_error_m(&self, t_s: f64) -> f64 {
        self.plants
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let g = self.env.goal_position(self.owned_goal(i), t_s);
                ((g[0] - p.x_m).powi(2) + (g[1] - p.y_m).powi(2)).sqrt()
            })
            .fold(0.0, f64::max)
    }

    /// One lockstep tick: sense, exchange, control, integrate. A fleet that
    /// cannot go on stops the run (see [`World::transport_stopped`]).
    pub fn step(&mut self) {
        if self.stopped.is_some() {
            return;
        }
        if let Err(e) = self.tick() {
            self.stopped = Some(e.0);
        }
    }

    fn tick(&mut self) -> Result<(), FleetError> {
        let now = self.now();
        let t_s = self.t_s();
        (self.env.now, self.env.t_s) = (now, t_s);
        self.sense();
        self.env.network.set_positions(&self.env.positions);
        self.env.refresh_radio_lists();
        let leader = self.env.scenario.leader.state_at(t_s);
        if let Some(t) = &mut self.tap
            && let Some(s) = self.sensors.get(t.robot)
        {
            t.push(Ok(TapeEvent::BeginTick {
                now,
                pose: s.pose,
                leader,
            }));
        }
        // The attacker transmits once per tick, after the first drain, what it
        // heard before this tick.
        let dt_s = self.env.scenario.dt.as_secs_f64();
        let attacks = match self.env.adversary.as_mut() {
            Some(a) if self.env.scenario.exchange.enabled => a.tick(dt_s),
            _ => Vec::new(),
        };
        let exchange = self.env.scenario.exchange.enabled;
        let alive = self.env.alive.clone();
        let view = TickView {
            now,
            sensors: &self.sensors,
            leader: &leader,
            alive: &alive,
            plants: &self.plants,
        };
        let busy = self.fleet.begin(&view, exchange, &mut self.env)?;
        if exchange {
            self.tape_drains(now);
            self.rounds(now, busy, attacks)?;
        }
        let err = self.max_error_m(t_s);
        self.metrics.errors(t_s, err);
        self.control(now, t_s, &leader)?;
        // The plant integrates the wheel speeds sent to the motors through its
        // own f64 drive (`plant::DiffDrive`), not the firmware's `applied`.
        self.advance_plants();
        self.step += 1;
        Ok(())
    }

    /// Each plant integrates its wheel speeds over one control period: on
    /// every core for a large swarm, as each plant and its wheels depend on
    /// that robot's output alone (the same bits for any number of threads).
    fn advance_plants(&mut self) {
        use rayon::prelude::*;
        let dt_s = self.env.scenario.dt.as_secs_f64();
        let drive = &self.drive;
        let (limit, wheels) = self.sensing.wheel_limit(dt_s);
        let advance = |p: &mut PlantState, o: &Output, last: Option<&mut Wheels>| {
            let reached = last.map_or(o.wheels, |w| limit.reach(w, &o.wheels));
            p.advance_wheels(drive, &reached, dt_s);
        };
        let n = self.plants.len();
        if n >= crate::fleet::PARALLEL_CONTROL_MIN && wheels.len() == n && self.outputs.len() == n {
            self.plants
                .par_iter_mut()
                .zip(&self.outputs)
                .zip(wheels)
                .with_min_len(PARALLEL_SENSE_CHUNK)
                .for_each(|((p, o), w)| advance(p, o, Some(w)));
        } else {
            for (i, (p, o)) in self.plants.iter_mut().zip(&self.outputs).enumerate() {
                advance(p, o, wheels.get_mut(i));
            }
        }
    }

    /// Delivers due frames and drains the robots, round after round, until
    /// nothing is left for this instant. With zero latency a whole exchange
    /// completes within the tick; the rounds are bounded, so a livelocked
    /// protocol cannot hang the simulation (counted if ever hit).
    fn rounds(&mut self, now: Instant, mut busy: bool, mut attacks: Vec<Injection>) -> Result<(), FleetError> {
        for round in 0..MAX_ROUNDS_PER_TICK {
            let due = self.env.network.take_due(now);
            if due.is_empty() && !busy && attacks.is_empty() {
                return Ok(());
            }
            let alive = self.env.alive.clone();
            let attacks_now = std::mem::take(&mut attacks);
            let injected: Vec<Delivery> = attacks_now
                .iter()
                .filter(|a| alive.get(a.to.index()).copied().unwrap_or(false))
                .map(|a| Delivery {
                    seq: None,
                    from: a.from,
                    to: a.to,
                    bytes: &a.bytes,
                    attack: Some(a.attack),
                })
                .collect();
            let deliveries = Deliveries::new(&due, injected);
            if self.tap.is_some() {
                for d in deliveries.iter() {
                    let (to, from, bytes) = (d.to.index(), d.from, d.bytes);
                    self.tape(to, || TapeEvent::frame(now, from, bytes));
                }
            }
            // As in-process before: the last round's deliveries are handled, not drained.
            let last = round + 1 == MAX_ROUNDS_PER_TICK;
            let view = RoundView {
                now,
                alive: &alive,
                deliveries: &deliveries,
                drain: !last,
            };
            busy = self.fleet.round(&view, &mut self.env)?;
            if last {
                self.env.exchange.round_limit_hits += 1;
            } else {
                self.tape_drains(now);
            }
        }
        Ok(())
    }

    /// Records a drain for the tapped robot, if it is alive (every live
    /// robot is drained in a round).
    fn tape_drains(&mut self, now: Instant) {
        if let Some(t) = &mut self.tap
            && self.env.alive.get(t.robot).copied().unwrap_or(false)
        {
            t.push(Ok(TapeEvent::Drain { now }));
        }
    }

    /// Every robot's wheel command, and the metrics of it.
    fn control(&mut self, now: Instant, t_s: f64, leader: &firmware::LeaderState) -> Result<(), FleetError> {
        for i in 0..self.plants.len() {
            let pose = self.sensors[i].pose;
            let neighbours = &self.sensors[i].neighbours;
            if let Some(t) = &mut self.tap
                && t.robot == i
            {
                t.push(TapeEvent::control(now, pose, neighbours.iter()));
            }
            if !self.env.alive[i] {
                // A dead robot's motors are off; it stays where it stopped.
                self.outputs[i] = Output {
                    scale: 1.0,
                    ..Output::default()
                };
            }
        }
        let alive = self.env.alive.clone();
        let view = TickView {
            now,
            sensors: &self.sensors,
            leader,
            alive: &alive,
            plants: &self.plants,
        };
        self.fleet.control(&view, &mut self.outputs)?;
        for (i, out) in self.outputs.iter().enumerate().filter(|(i, _)| alive[*i]) {
            self.metrics.control(
                i,
                t_s,
                out.frozen,
                out.wheels.max_abs_radps() as f64,
                out.fault.is_some(),
            );
        }
        Ok(())
    }

    /// Violations of the ownership invariant right now.
    pub fn check_ownership(&self) -> Vec<Violation> {
        checker::check_permutation(&self.env.records, self.env.scenario.goals.len())
    }

    /// One trace row per traced robot (every `sim.trace_robot_stride`-th)
    /// for the current outputs, at the time they were computed.
    fn write_trace(&self, t_s: f64, before: &[PlantState], out: &mut dyn Write) -> io::Result<()> {
        let stride = self.env.scenario.trace_robot_stride.max(1);
        for (i, (p, o)) in before.iter().zip(&self.outputs).enumerate().step_by(stride) {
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
        let steps = self.env.scenario.steps();
        if let Some(t) = trace.as_deref_mut() {
            writeln!(t, "{}", crate::trace::TRACE_HEADER)?;
        }
        let mut before = Vec::with_capacity(self.plants.len());
        while self.step < steps {
            let sample = self.step.is_multiple_of(self.env.scenario.trace_every_steps);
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
        self.env.close_in_doubt(self.now());
        let adversary = self.adversary_tally().cloned();
        self.env.exchange.breaches.clone_from(&self.env.checkers.breaches);
        let (lower_bound, assignment_cost_ratio) = match self.limits {
            true => (self.lower_bound(), self.assignment_cost_ratio()),
            false => (None, None),
        };
        Ok(RunResult {
            steps,
            sim_time_s: t_end,
            figures: self.metrics.figures(t_end),
            exchange: ExchangeStats {
                adversary,
                ..self.env.exchange.clone()
            },
            net: *self.env.network.stats(),
            writes: self.env.writes.clone(),
            flash_wear: self.fleet.flash_wear(),
            channel: self.env.network.channel_report(self.now()),
            transport: self.fleet.finish(t_end),
            lower_bound,
            assignment_cost_ratio,
        })
    }

    /// The robots' start positions, as `initial_state` drew them.
    fn start_positions(&self) -> Vec<[f64; 2]> {
        match initial_state(&self.env.scenario) {
            Ok((plants, _)) => plants.iter().map(|p| [p.x_m, p.y_m]).collect(),
            Err(_) => Vec::new(),
        }
    }

    /// crate::limit's lower bound for this run's starts, goals and leader.
    fn lower_bound(&self) -> Option<crate::limit::LowerBound> {
        let s = &self.env.scenario;
        let v_max = s.top_speed_mps?;
        let goals_at = |t: f64| (0..s.goals.len()).map(|g| self.env.goal_position(g, t)).collect();
        crate::limit::lower_bound(
            &self.start_positions(),
            goals_at,
            v_max,
            s.leader.v_mps,
            s.convergence_tolerance_m,
            s.duration_s,
        )
    }

    /// crate::limit's assignment cost ratio of the goals owned at the end.
    fn assignment_cost_ratio(&self) -> Option<f64> {
        let goals: Vec<[f64; 2]> = (0..self.env.scenario.goals.len())
            .map(|g| self.env.goal_position(g, 0.0))
            .collect();
        crate::limit::assignment_cost_ratio(&self.start_positions(), &goals, &self.goal_of())
    }
}

/// [`World::sense`] of a small swarm: every pair, straight into the metrics
/// and both neighbour sets (what `HigherPairs` collects and applies, without
/// the lists: a small swarm's tick is mostly this loop). A function of its
/// own, so that its code does not change with the rest of `sense`.
#[inline(never)]
fn sense_all_pairs(
    positions: &[[f64; 2]],
    alive: &[bool],
    range2: f64,
    metrics: &mut Metrics,
    sensors: &mut [Sensors],
) {
    let live = |i: usize| alive.get(i).copied().unwrap_or(false);
    for (i, a) in positions.iter().enumerate().filter(|&(i, _)| live(i)) {
        let threshold_m2 = metrics.pair_threshold_m2();
        // Either test passes only at or under the larger bound, so a pair
        // beyond it (most pairs) costs a distance and one compare, over
        // positions alone; NaN fails both, and this one.
        let bound_m2 = threshold_m2.max(range2);
        let d2 = |b: &[f64; 2]| {
            let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
            dx * dx + dy * dy
        };
        let rest = positions.get(i + 1..).unwrap_or(&[]);
        // Two pairs a step, one branch for both (`|`, not `||`).
        let pairs = rest.chunks_exact(2);
        let tail = pairs.remainder();
        for (k, two) in pairs.enumerate() {
            let [b0, b1] = two else { continue };
            let (d0, d1) = (d2(b0), d2(b1));
            if (d0 <= bound_m2) | (d1 <= bound_m2) {
                let j = i + 1 + 2 * k;
                for (j, d) in [(j, d0), (j + 1, d1)] {
                    if d <= bound_m2 {
                        pair_in_range(i, j, d, threshold_m2, range2, &live, metrics, sensors);
                    }
                }
            }
        }
        if let [b] = tail {
            let d = d2(b);
            if d <= bound_m2 {
                pair_in_range(i, i + rest.len(), d, threshold_m2, range2, &live, metrics, sensors);
            }
        }
    }
}

/// What [`sense_all_pairs`] does with a pair at `d2` within its bound.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn pair_in_range(
    i: usize,
    j: usize,
    d2: f64,
    threshold_m2: f64,
    range2: f64,
    live: &impl Fn(usize) -> bool,
    metrics: &mut Metrics,
    sensors: &mut [Sensors],
) {
    if !live(j) {
        return;
    }
    if d2 <= threshold_m2 {
        metrics.pair_squared(i, j, d2);
    }
    if d2 <= range2
        && let Some((other, lower)) = sensors.get_mut(..=j).and_then(|s| s.split_last_mut())
        && let Some(me) = lower.get_mut(i)
    {
        let (pa, pb) = (me.pose.position(), other.pose.position());
        me.neighbours.insert(pa, pb);
        other.neighbours.insert(pb, pa);
    }
}

/// One robot's pairs with the robots of higher id near it, for
/// [`World::sense`]: the ones within sensing range, ascending, and the
/// distances the metrics may need (at or under their threshold).
#[derive(Debug, Default)]
struct HigherPairs {
    /// Robots within sensing range, ascending once [`Self::find`] is done.
    sensed: Vec<usize>,
    /// (robot, squared distance) at or under the metrics' threshold.
    measured: Vec<(usize, f64)>,
}

impl HigherPairs {
    fn clear(&mut self) {
        self.sensed.clear();
        self.measured.clear();
    }

    /// Robot `j` at `b` seen from robot i at `a`.
    #[inline]
    fn visit(&mut self, a: &PlantState, j: usize, b: [f64; 2], threshold_m2: f64, range2_m2: f64) {
        let (dx, dy) = (a.x_m - b[0], a.y_m - b[1]);
        let d2 = dx * dx + dy * dy;
        if d2 <= threshold_m2 {
            self.measured.push((j, d2));
        }
        if d2 <= range2_m2 {
            self.sensed.push(j);
        }
    }

    /// Robot i's higher pairs from the grid's candidates around it.
    fn find(&mut self, grid: &Grid, plants: &[PlantState], i: usize, threshold_m2: f64, range2_m2: f64) {
        self.clear();
        let Some(a) = plants.get(i) else {
            return;
        };
        grid.for_each_near([a.x_m, a.y_m], |j, b| {
            if j > i {
                self.visit(a, j, b, threshold_m2, range2_m2);
            }
        });
        self.sensed.sort_unstable();
    }

    /// Into the metrics (exactly as if every pair were offered) and both
    /// robots' neighbour sets.
    fn apply(&self, i: usize, metrics: &mut Metrics, sensors: &mut [Sensors]) {
        for &(j, d2) in &self.measured {
            metrics.pair_squared(i, j, d2);
        }
        let Some(pa) = sensors.get(i).map(|s| s.pose.position()) else {
            return;
        };
        for &j in &self.sensed {
            let Some(pb) = sensors.get(j).map(|s| s.pose.position()) else {
                continue;
            };
            if let Some(s) = sensors.get_mut(i) {
                s.neighbours.insert(pa, pb);
            }
            if let Some(s) = sensors.get_mut(j) {
                s.neighbours.insert(pb, pa);
            }
        }
    }
}

impl Env {
    /// The radio's neighbour lists, up to this tick's positions, if the
    /// radio has a range.
    fn refresh_radio_lists(&mut self) {
        self.forget_receivers();
        let Some(range_m) = self.network.config().range_m else {
            self.radio_lists = None;
            return;
        };
        let lists = match &mut self.radio_lists {
            Some(l) if l.range_m() == range_m => l,
            other => other.insert(NearLists::new(range_m, RADIO_SKIN_OF_RANGE * range_m)),
        };
        lists.refresh(&self.positions, &self.alive);
    }

    /// Who hears robot `i`'s broadcast: every other live robot, in id order,
    /// with its distance. With a range, only the robots within it are listed
    /// (found on `i`'s radio list, and kept for the rest of the tick); the
    /// rest are counted out of range here, whether or not the frame gets on
    /// the air, so the count does not depend on the lists
    /// (the network draws nothing for a robot out of range, so the run is the
    /// same either way).
    fn broadcast(&mut self, i: usize, frame: &[u8]) {
        let from = RobotId(i as u16);
        if self.radio_lists.is_none() {
            let mut receivers = std::mem::take(&mut self.radio_receivers);
            receivers.clear();
            receivers.extend(
                (0..self.positions.len())
                    .filter(|&j| j != i && self.alive.get(j).copied().unwrap_or(false))
                    .map(|j| (RobotId(j as u16), self.distance_m(i, j))),
            );
            self.network.broadcast(self.now, from, frame, &receivers);
            self.radio_receivers = receivers;
            return;
        }
        if !self.receivers_kept(i) {
            let receivers = Hearers::from(self.receivers_in_range(i));
            self.keep_receivers(i, receivers);
        }
        let others = self.alive_count - usize::from(self.alive.get(i).copied().unwrap_or(false));
        let receivers = self
            .radio_cache
            .get(i)
            .and_then(Option::clone)
            .unwrap_or_else(|| Arc::from([]));
        self.network.out_of_range((others - receivers.len()) as u64);
        self.network.broadcast_to(self.now, from, frame, &receivers);
    }

    /// The live robots within radio range of robot `i`, in id order, with
    /// their distances; empty without a range. (Its list is in id order, and
    /// holds every robot within range: crate::near. A robot at a NaN
    /// position, which the plant never reaches from finite wheel speeds, is
    /// heard by the robots whose lists hold it.)
    fn receivers_in_range(&self, i: usize) -> Vec<(RobotId, f64)> {
        let Some(lists) = &self.radio_lists else {
            return Vec::new();
        };
        // Room for every robot on the list: most of a dense swarm's are in range.
        let mut receivers = Vec::with_capacity(lists.near(i).len());
        let range_m = self.network.config().range_m.unwrap_or(f64::INFINITY);
        let p = self.positions.get(i).copied().unwrap_or([f64::INFINITY; 2]);
        // Beyond this squared distance the root is surely beyond the range
        // (the margin dwarfs the rounding of the square and of the root), so
        // the list's robots in the skin, outside the circle, cost no root.
        // (A range too small to square in full precision takes a root every time.)
        let far_m2 = if range_m > 1e-150 {
            range_m * range_m * (1.0 + 1e-9)
        } else {
            f64::INFINITY
        };
        for j in lists.near(i).iter().map(|&j| j as usize) {
            let (Some(q), true) = (self.positions.get(j), self.alive.get(j).copied().unwrap_or(false)) else {
                continue;
            };
            // `distance_m`'s distance, to the bit.
            let d2 = (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
            if j != i && (d2 <= far_m2 || d2.is_nan()) {
                let d = d2.sqrt();
                // The network's own test: only `distance > range` is out of range.
                if d <= range_m || d.is_nan() {
                    receivers.push((RobotId(j as u16), d));
                }
            }
        }
        receivers
    }

    /// Whether robot `i`'s receivers this tick are in `radio_cache`.
    fn receivers_kept(&self, i: usize) -> bool {
        self.radio_cache.get(i).is_some_and(Option::is_some)
    }

    fn keep_receivers(&mut self, i: usize, receivers: Hearers) {
        if i >= self.radio_cache.len() {
            self.radio_cache.resize(i + 1, None);
        }
        self.radio_cache[i] = Some(receivers);
        self.radio_cached.push(i);
    }

    /// Drops the receivers kept: the positions or the live robots changed.
    fn forget_receivers(&mut self) {
        for i in self.radio_cached.drain(..) {
            if let Some(c) = self.radio_cache.get_mut(i) {
                *c = None;
            }
        }
    }

    fn distance_m(&self, i: usize, j: usize) -> f64 {
        match (self.positions.get(i), self.positions.get(j)) {
            (Some(p), Some(q)) => ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt(),
            _ => f64::INFINITY,
        }
    }

    /// Live position of goal `g` at `t_s` (eq. 29), f64.
    fn goal_position(&self, g: usize, t_s: f64) -> [f64; 2] {
        self.scenario.goal_position(g, t_s)
    }

    /// The plaintext of frame `bytes` as its receiver (at link salt
    /// `to_salt`) would open it, read by the key-holding monitor with the
    /// salt its sender sealed it under (the checker never reaches into a robot).
    fn monitor_open<'a>(&self, to_salt: u32, bytes: &[u8], out: &'a mut [u8; MAX_SEALED]) -> Option<&'a [u8]> {
        let from_salt = self.checkers.nonce.salt_of(bytes)?;
        self.monitor
            .open(bytes, from_salt, to_salt, out)
            .ok()
            .map(|(_, plain)| plain)
    }

    /// The checkers, after every durable write of robot `i`: ownership is a
    /// permutation, and in-doubt time is tracked from the durable record.
    fn after_write(&mut self, i: usize) {
        let now = self.now;
        let goals = self.scenario.goals.len();
        if let Some(b) = self.checkers.ownership.after_write(now, i, &self.records, goals) {
            self.exchange.assignment_violations += 1;
            self.checkers.note(Breach::Ownership(b));
        }
        let record = self.records.get(i).copied().flatten();
        self.checkers.in_doubt.after_write(i, record.as_ref(), now);
        self.exchange.max_in_doubt_s = self.checkers.in_doubt.max_s;
    }

    /// Final in-doubt accounting at the end of a run.
    fn close_in_doubt(&mut self, now: Instant) {
        self.checkers.in_doubt.close(now);
        self.exchange.max_in_doubt_s = self.checkers.in_doubt.max_s;
    }

    /// The link accepted frame `d` at a receiver now at link salt `salt`:
    /// the vote it may carry, and the at-most-once and attacker checkers.
    fn accepted(&mut self, d: &Delivery, salt: u32) {
        let (now, from, to, bytes) = (self.now, d.from, d.to, d.bytes);
        if protocol::auth::is_notice(bytes) {
            // A notice carries nothing for the protocol; a replayed one only
            // re-teaches a salt (protocol::auth), so it is outside the
            // at-most-once check.
            self.exchange.link.notices += 1;
            if d.attack.is_some()
                && let Some(adv) = self.adversary.as_mut()
            {
                adv.tally.notice_replays += 1;
            }
            return;
        }
        if protocol::auth::is_beacon(bytes) {
            // Likewise advisory: a replayed beacon repeats an old position
            // and goal, which costs at most a NoGain abort (firmware::agent).
            // The monitor reads data frames only, so it is not asked.
            self.exchange.link.beacons += 1;
            return;
        }
        let key = (d.from, d.to, d.seq, d.bytes.len());
        let reading = match self.prepared_rx.take(|p| (p.from, p.to, p.seq, p.len) == key) {
            Some(p) => p.reading,
            None => self.reading(salt, bytes),
        };
        let genuine = reading.genuine;
        // If it is a Yes vote, the decider has it now (whoever put it on the
        // air); it decides on the first it receives.
        if let Some((txn, position_m)) = reading.yes {
            self.checkers.proposition.vote(txn, position_m);
        }
        if let Some(txn) = reading.vote {
            self.exchange.attempts.vote_accepted(now, to, txn);
        }
        let sealed_under = reading.sealed_under;
        let first = match self
            .checkers
            .at_most_once
            .accepted(now, from, to, bytes, sealed_under, d.attack)
        {
            Ok(()) => true,
            Err(b) => {
                self.exchange.replays_accepted += 1;
                self.checkers.note(Breach::AtMostOnce(b));
                false
            }
        };
        if d.attack.is_some()
            && let Some(adv) = self.adversary.as_mut()
        {
            if first && genuine {
                adv.tally.late_deliveries += 1;
            } else {
                adv.tally.successes += 1;
            }
        }
    }

    /// What the monitor and the nonce checker read of data frame `bytes`,
    /// accepted by a robot now at link salt `salt`.
    fn reading(&self, salt: u32, bytes: &[u8]) -> Reading {
        let mut plain = [0u8; MAX_SEALED];
        let opened = self.monitor_open(salt, bytes, &mut plain);
        let vote = match opened.map(wire::decode) {
            Some(Ok((_, Message::Vote { txn, .. }))) => Some((txn.proposer.0, txn.seq)),
            _ => None,
        };
        Reading {
            genuine: opened.is_some(),
            yes: opened.and_then(yes_vote),
            vote,
            sealed_under: self.checkers.nonce.salt_of(bytes),
        }
    }

    /// Finds, on every core, the [`Reading`] of each data frame in
    /// `receptions` that its robot accepted, for `Sink::received` to take in
    /// order. Nothing a reading reads (the nonce checker's records, the
    /// monitor) changes while a round's receptions are reported.
    fn prepare_readings(&mut self, receptions: &[(&Delivery<'_>, Reception, u32)]) {
        use rayon::prelude::*;
        self.prepared_rx.set(Vec::new());
        if receptions.len() < PARALLEL_RECEPTIONS_MIN {
            return;
        }
        let env = &*self;
        let found: Vec<PreparedRx> = receptions
            .par_iter()
            .with_min_len(PARALLEL_RECEPTIONS_MIN)
            .filter(|(d, reception, _)| {
                accepted_by_link(*reception)
                    && !protocol::auth::is_notice(d.bytes)
                    && !protocol::auth::is_beacon(d.bytes)
            })
            .map(|(d, _, salt)| PreparedRx {
                from: d.from,
                to: d.to,
                seq: d.seq,
                len: d.bytes.len(),
                reading: env.reading(*salt, d.bytes),
            })
            .collect();
        self.prepared_rx.set(found);
    }

    /// Robot `i` is at link salt `salt` (kept if new).
    fn learn_salt(&mut self, i: usize, salt: u32) {
        // Nearly every call repeats the latest salt: answered from a flat
        // array, without reaching into the robot's list.
        if self.latest_salt.get(i) == Some(&Some(salt)) {
            return;
        }
        if i >= self.salts.len() {
            self.salts.resize(i + 1, Vec::new());
            self.latest_salt.resize(i + 1, None);
        }
        self.latest_salt[i] = Some(salt);
        let known = &mut self.salts[i];
        if known.last() != Some(&salt) {
            known.retain(|&s| s != salt);
            known.push(salt);
        }
    }

    /// If `frame` (just sealed for `to`) is a Propose, a proposal is under
    /// way. It was sealed for `to`'s salt as its sender knew it: the latest
    /// salt `to` was seen at, else an older one, else none yet.
    fn note_propose(&mut self, to: RobotId, frame: &[u8]) {
        let to_salts = self.salts.get(to.index()).map_or(&[][..], Vec::as_slice);
        let sender_salt = || self.checkers.nonce.salt_of(frame);
        if let Some(txn) = propose_in(&self.monitor, sender_salt, to_salts, frame) {
            self.exchange.attempts.propose_sent(self.now, txn);
        }
    }

    /// Checks, on every core, what [`Sink::transmit`] will check of each of
    /// `sends`: the nonce checker records each frame in its sender's own
    /// record (no two senders share one), and the monitor reads each
    /// frame's Propose. Left to the transmit: a frame to a robot whose salt
    /// the replay learns anew before it (its Propose is read after), and
    /// every frame of a replay in which some frame names another sender
    /// (the nonce checker then records it in that sender's record).
    fn prepare_checks(&mut self, sends: &[crate::fleet::Sends<'_>]) {
        use rayon::prelude::*;
        self.prepared.set(Vec::new());
        let names_its_sender = |s: &crate::fleet::Sends<'_>| {
            s.frames
                .iter()
                .all(|(_, f)| protocol::auth::Envelope::parse(f).is_none_or(|e| e.from.index() == s.robot))
        };
        if sends.len() < PARALLEL_SENDS_MIN || !sends.iter().all(names_its_sender) {
            return;
        }
        let robots = self.positions.len().max(sends.last().map_or(0, |s| s.robot + 1));
        let mut relearned = vec![false; robots];
        for s in sends {
            if self.latest_salt.get(s.robot) != Some(&Some(s.salt))
                && let Some(r) = relearned.get_mut(s.robot)
            {
                *r = true;
            }
        }
        let now = self.now;
        let (monitor, salts) = (&self.monitor, &self.salts);
        let (records, reuses) = self.checkers.nonce.senders(robots);
        // Each send with its sender's record: they ascend by robot.
        let mut jobs = Vec::with_capacity(sends.len());
        let mut rest = records;
        let mut base = 0;
        for s in sends {
            let Some((record, tail)) = s
                .robot
                .checked_sub(base)
                .and_then(|k| std::mem::take(&mut rest).get_mut(k..))
                .and_then(<[_]>::split_first_mut)
            else {
                return;
            };
            jobs.push((record, s));
            rest = tail;
            base = s.robot + 1;
        }
        let found: Vec<Vec<PreparedSend>> = jobs
            .into_par_iter()
            .with_min_len(2)
            .map(|(record, s)| {
                let from = RobotId(s.robot as u16);
                s.frames
                    .iter()
                    .map(|&(to, frame)| {
                        let nonce = record.sealed(now, from, s.salt, frame).unwrap_or(Ok(()));
                        let propose = (!relearned.get(to.index()).copied().unwrap_or(false)).then(|| {
                            let to_salts = salts.get(to.index()).map_or(&[][..], Vec::as_slice);
                            propose_in(monitor, || record.salt_of_own(frame), to_salts, frame)
                        });
                        PreparedSend {
                            from: s.robot,
                            to,
                            counter: protocol::auth::Envelope::parse(frame).map_or(0, |e| e.counter),
                            len: frame.len(),
                            nonce,
                            propose,
                        }
                    })
                    .collect()
            })
            .collect();
        let found: Vec<PreparedSend> = found.into_iter().flatten().collect();
        *reuses += found.iter().filter(|p| p.nonce.is_err()).count() as u64;
        self.prepared.set(found);
    }

    /// The checkers' view of a protocol event of robot `i`.
    fn on_event(&mut self, i: usize, ev: Event) {
        let t_s = self.t_s;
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
                let (Some(&true_own), Some(&true_peer), Some(own)) = (
                    self.positions.get(i),
                    self.positions.get(peer.index()),
                    self.sensed.get(i),
                ) else {
                    return;
                };
                let commit = Commit {
                    t_s,
                    decider: i,
                    peer: peer.index(),
                    txn: (txn.proposer.0, txn.seq),
                    used_own: [own.x_m as f64, own.y_m as f64],
                    true_own,
                    true_peer,
                    goal_before: self.goal_position(old_goal.index(), t_s),
                    goal_after: self.goal_position(new_goal.index(), t_s),
                };
                let found = self.checkers.proposition.committed(&commit);
                self.exchange.stale_position_increases = self.checkers.proposition.stale_increases;
                if let Some(b) = found {
                    self.exchange.proposition_violations += 1;
                    self.checkers.note(Breach::Proposition(b));
                }
            }
            Event::Aborted { txn, reason, .. } if txn.proposer.index() == i => {
                self.exchange.swap_aborts += 1;
                self.exchange.attempts.aborts.add(reason);
                self.checkers.proposition.aborted((txn.proposer.0, txn.seq));
            }
            Event::Aborted { reason, .. } => self.exchange.attempts.participant_aborts.add(reason),
            _ => {}
        }
    }
}

impl Sink for Env {
    fn write_fate(&mut self, _i: usize, record: &Persist) -> Option<usize> {
        self.persist_faults.as_mut().and_then(|f| f.draw(record))
    }

    fn may_fail_writes(&self) -> bool {
        self.persist_faults.is_some()
    }

    fn wrote(&mut self, i: usize, kind: RecordKind, record: Option<DurableRecord>) {
        self.writes.push(self.t_s, i, kind);
        match kind {
            RecordKind::Swap => {
                self.exchange.link.swap_writes += 1;
                if let Some(r) = self.records.get_mut(i) {
                    *r = record;
                }
                self.after_write(i);
            }
            RecordKind::Sealer => self.exchange.link.sealer_writes += 1,
        }
    }

    fn rebooted(&mut self, _i: usize) {
        self.exchange.reboots += 1;
    }

    fn transmit(&mut self, i: usize, to: RobotId, frame: &[u8], salt: u32) -> Range<u64> {
        let d = self.distance_m(i, to.index());
        let from = RobotId(i as u16);
        let prepared = self.prepared.take(|p| {
            (p.from, p.to, p.len) == (i, to, frame.len())
                && p.counter == protocol::auth::Envelope::parse(frame).map_or(0, |e| e.counter)
        });
        let nonce = match prepared {
            Some(p) => p.nonce,
            None => self.checkers.nonce.sealed(self.now, from, salt, frame),
        };
        if let Err(b) = nonce {
            self.exchange.nonce_reuses += 1;
            self.checkers.note(Breach::Nonce(b));
        }
        if let Some(a) = self.adversary.as_mut() {
            a.hear(from, to, frame);
        }
        self.learn_salt(i, salt);
        match prepared.and_then(|p| p.propose) {
            Some(Some(txn)) => self.exchange.attempts.propose_sent(self.now, txn),
            Some(None) => {}
            None => self.note_propose(to, frame),
        }
        let first = self.network.next_seq();
        if to == RobotId::BROADCAST {
            self.broadcast(i, frame);
        } else {
            self.network.send(self.now, from, to, frame, d);
        }
        first..self.network.next_seq()
    }

    fn event(&mut self, i: usize, event: Event) {
        self.on_event(i, event);
    }

    fn received(&mut self, d: &Delivery, reception: Reception, salt: u32) {
        if let Reception::Handled(result) = reception {
            self.exchange.link.count(&result);
            if let Err(RxError::Frame(_)) = result {
                self.exchange.frames_rejected += 1;
            }
        }
        let accepted = accepted_by_link(reception);
        self.learn_salt(d.to.index(), salt);
        if accepted {
            self.accepted(d, salt);
        }
    }

    fn tally(&mut self, link: &LinkStats, rejected: u64) {
        self.exchange.frames_rejected += rejected;
        self.exchange.link.add(link);
    }

    fn salts_heard(&self) -> Option<&[Option<u32>]> {
        Some(&self.latest_salt)
    }

    fn received_quietly(&mut self, link: &LinkStats) {
        self.exchange.link.add(link);
    }

    fn failed(&mut self, i: usize) {
        if let Some(a) = self.alive.get_mut(i) {
            self.alive_count -= usize::from(*a);
            *a = false;
            self.network.forget(RobotId(i as u16));
            self.forget_receivers();
        }
    }

    fn prepare_receptions(&mut self, receptions: &[(&Delivery<'_>, Reception, u32)]) {
        self.prepare_readings(receptions);
    }

    fn prepare_sends(&mut self, sends: &[crate::fleet::Sends<'_>]) {
        let broadcasters: Vec<usize> = sends
            .iter()
            .filter(|s| s.frames.iter().any(|(to, _)| *to == RobotId::BROADCAST))
            .map(|s| s.robot)
            .collect();
        self.prepare_broadcasts(&broadcasters);
        self.prepare_checks(sends);
    }
}

impl Env {
    /// The receivers of the robots about to broadcast, worked out on every
    /// core ahead of the serial replay that puts the frames on the air.
    fn prepare_broadcasts(&mut self, senders: &[usize]) {
        use rayon::prelude::*;
        if self.radio_lists.is_none() || senders.len() < PARALLEL_BROADCASTS_MIN {
            return;
        }
        let todo: Vec<usize> = senders.iter().copied().filter(|&i| !self.receivers_kept(i)).collect();
        let env = &*self;
        let found: Vec<(usize, Hearers)> = todo
            .par_iter()
            .map(|&i| (i, Hearers::from(env.receivers_in_range(i))))
            .collect();
        for (i, receivers) in found {
            if !self.receivers_kept(i) {
                self.keep_receivers(i, receivers);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The small swarm's scan must leave the metrics and every neighbour
    /// set as offering every live pair in turn does: (i, j) for i < j, in
    /// ascending order, each pair to the metrics and, within range, to both
    /// sets. Random swarms of 1 to 40 robots (odd and even counts, so the
    /// scan's odd pair is taken too), some dead, some on a lattice so that
    /// pairs fall exactly on the range, some on top of each other.
    #[test]
    fn test_the_all_pairs_scan_leaves_what_offering_every_pair_in_order_leaves() {
        let mut x = 0x853c_49e6_748f_ea9bu64;
        let mut rnd = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut in_range, mut on_the_range, mut collided) = (0, 0, 0);
        for case in 0..400 {
            let n = 1 + case % 40;
            let side_m = 1.0 + 9.0 * rnd();
            let lattice = case % 3 == 0;
            let positions: Vec<[f64; 2]> = (0..n)
                .map(|_| {
                    let (x, y) = (side_m * rnd(), side_m * rnd());
                    if lattice {
                        [(2.0 * x).round() / 2.0, (2.0 * y).round() / 2.0]
                    } else {
                        [x, y]
                    }
                })
                .collect();
            let alive: Vec<bool> = (0..n).map(|_| rnd() < 0.85).collect();
            let range2 = if lattice {
                (1 + case % 5) as f64
            } else {
                0.25 + 8.0 * rnd()
            };
            let mut metrics = Metrics::new(n, 0.05 + 0.5 * rnd(), 0.05, 0.5);
            if case % 4 == 1 {
                // A closest approach already on record, below most pairs.
                metrics.pair(0, 1, 0.3 * rnd());
            }
            let pose = |p: &[f64; 2]| Pose {
                x_m: p[0] as f32,
                y_m: p[1] as f32,
                theta_rad: 0.0,
            };
            let mut sensors: Vec<Sensors> = positions.iter().map(|p| Sensors::new(pose(p))).collect();
            let (mut want_metrics, mut want) = (metrics.clone(), sensors.clone());
            for i in (0..n).filter(|&i| alive[i]) {
                for j in (i + 1..n).filter(|&j| alive[j]) {
                    let (a, b) = (positions[i], positions[j]);
                    let d2 = (a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]);
                    want_metrics.pair_squared(i, j, d2);
                    if d2 <= range2 {
                        in_range += 1;
                        on_the_range += usize::from(d2 == range2);
                        let (pa, pb) = (want[i].pose.position(), want[j].pose.position());
                        want[i].neighbours.insert(pa, pb);
                        want[j].neighbours.insert(pb, pa);
                    }
                }
            }
            sense_all_pairs(&positions, &alive, range2, &mut metrics, &mut sensors);
            assert_eq!(
                format!("{metrics:?}"),
                format!("{want_metrics:?}"),
                "case {case}: metrics"
            );
            for (i, (got, want)) in sensors.iter().zip(&want).enumerate() {
                assert_eq!(
                    format!("{:?}", got.neighbours),
                    format!("{:?}", want.neighbours),
                    "case {case}: robot {i}"
                );
            }
            collided += want_metrics.figures(0.0).collisions;
        }
        // The cases reach what they are meant to.
        assert!(in_range > 5_000, "{in_range} pairs in range");
        assert!(on_the_range > 100, "{on_the_range} pairs exactly at the range");
        assert!(collided > 20, "{collided} collisions");
    }

    /// The parallel sensing of a large swarm must fill every robot's set as
    /// the all-pairs scan of a small one does: each robot within range,
    /// offered in ascending id (the set keeps the nearest, so the order of
    /// offers is part of the result), and the closest approach exact.
    #[test]
    fn test_parallel_sensing_fills_each_set_as_the_all_pairs_scan_does() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/grid-10k.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let s = crate::scale::scenario_at("grid-10k", &text, path.parent(), 600, false, 1.0).unwrap();
        let mut w = World::new(s).unwrap();
        for _ in 0..30 {
            w.step();
        }
        w.sense();
        let n = w.plants.len();
        assert!(n >= PARALLEL_SENSE_MIN, "the parallel path runs");
        let range2 = w.env.scenario.sensing_range_m * w.env.scenario.sensing_range_m;
        let d2 = |a: &PlantState, b: &PlantState| (a.x_m - b.x_m) * (a.x_m - b.x_m) + (a.y_m - b.y_m) * (a.y_m - b.y_m);
        let (mut closest, mut sensed) = (f64::INFINITY, 0);
        for i in 0..n {
            let mut want = Sensors::new(w.sensors[i].pose);
            let pa = w.sensors[i].pose.position();
            for j in (0..n).filter(|&j| j != i) {
                let d = d2(&w.plants[i], &w.plants[j]);
                closest = closest.min(d.sqrt());
                if d <= range2 {
                    want.neighbours.insert(pa, w.sensors[j].pose.position());
                }
            }
            sensed += want.neighbours.len();
            assert_eq!(
                format!("{:?}", w.sensors[i].neighbours),
                format!("{:?}", want.neighbours),
                "robot {i}"
            );
        }
        assert!(sensed > n, "robots see each other: {sensed} neighbours in all");
        assert!(w.metrics.min_pair_distance_m() <= closest + 1e-12);
    }

    /// Each plant integrates its own robot's wheel command through its own
    /// wheel limit, on the parallel path of a large swarm as on the loop of
    /// a small one: robot by robot, the plant moves as `advance_wheels` of
    /// the command slewed from that robot's last wheel speeds.
    #[test]
    fn test_each_plant_advances_by_its_own_robots_wheels_in_a_large_and_a_small_swarm() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/grid-10k.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        for robots in [40, 300] {
            let mut s = crate::scale::scenario_at("grid-10k", &text, path.parent(), robots, false, 1.0).unwrap();
            s.sensing.wheel_accel_max_radps2 = Some(200.0);
            let mut w = World::new(s).unwrap();
            let n = w.plants.len();
            assert_eq!(n >= crate::fleet::PARALLEL_CONTROL_MIN, robots == 300, "both paths run");
            for step in 0..3 {
                for (i, o) in w.outputs.iter_mut().enumerate() {
                    let k = (i * 7 + step * 3) % 11;
                    // Forward, and each robot's own: every plant moves.
                    o.wheels = firmware::Wheels {
                        right_radps: 5.0 + k as f32,
                        left_radps: 3.0 + 2.0 * k as f32,
                    };
                }
                let dt_s = w.env.scenario.dt.as_secs_f64();
                let mut sensing = w.sensing.clone();
                let want: Vec<PlantState> = (0..n)
                    .map(|i| {
                        let mut p = w.plants[i];
                        let reached = sensing.wheels(i, &w.outputs[i].wheels, dt_s);
                        p.advance_wheels(&w.drive, &reached, dt_s);
                        p
                    })
                    .collect();
                let before = w.plants.clone();
                w.advance_plants();
                for (i, (got, want)) in w.plants.iter().zip(&want).enumerate() {
                    assert_eq!(got, want, "robot {i} of {n}, step {step}");
                }
                let moved = before.iter().zip(&w.plants).filter(|(a, b)| a != b).count();
                assert_eq!(moved, n, "every plant moved");
                // The limit keeps each robot's wheel speeds for its next period.
                let (_, kept) = w.sensing.wheel_limit(dt_s);
                let (_, reference) = sensing.wheel_limit(dt_s);
                assert_eq!(kept, reference);
            }
        }
    }
}
