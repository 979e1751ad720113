//! Deterministic simulation testing of the goal exchange, after FoundationDB
//! and TigerBeetle's VOPR: one seed draws the whole run, *including its fault
//! rates*; a safety phase with faults, then a liveness phase in which they
//! heal (dead robots stay dead); checkers outside the robots; one command to
//! reproduce any failure.
//!
//! Per seed, drawn in this order from the seed:
//! - loss 0–30 %, duplication 0–50 %, one-way delay uniform in [0, 2·mean]
//!   with mean 0–300 ms (so frames reorder);
//! - link partitions, one- or two-way, around random groups of robots, that
//!   open at a random rate and heal after 0.5–10 s;
//! - reboots (all state but flash lost) at a random per-robot rate;
//! - flash that goes back in time, each at its own random per-robot rate: the
//!   link's region wiped (a full chip erase at re-flashing) or restored from
//!   an image it once held, then a reboot. Each boot draws new entropy (the
//!   MCU's RNG; here from the seed). The nonce checker fails the seed if any
//!   (key, nonce) seals two different frames, the at-most-once checker if a
//!   link accepts a frame twice. (The swap record is left alone: a wiped one
//!   double-assigns goals, which this design does not recover from; see
//!   `protocol::auth`.)
//! - crashes at durable writes: torn writes (power lost mid-write: the slot
//!   holds a prefix) and crashes just after a write, before the robot learns it
//!   finished (so "persist" and "send" are separated);
//! - 0–2 permanent robot failures during the safety phase. A failed robot is
//!   taken off the floor (see `World::kill`); its flash and goal remain;
//! - the start-up hold (`firmware::agent::Schedule::start_quiet`), on for
//!   half the seeds with a quiet time of 1–3 s ([`hold_plan`]), so a robot
//!   rebooted in the fault phase stands still in a moving swarm until its
//!   goal is quiet or a neighbour comes inside R;
//! - an attacker on the radio without the key ([`crate::adversary`]), making
//!   0–50 attempts a second for the whole run, healed phase included: it
//!   replays, tampers with, spoofs and forges frames, and sends plaintext and
//!   foreign-key frames. Every attempt a robot's link accepted that was not a
//!   first delivery of a genuine frame is a success, and a failure of the
//!   seed, as is any frame a robot's link accepted twice.
//!
//! Phases: faults during the first half of `duration_s`, then healed (dead
//! robots stay dead). In the healed phase every exchange in doubt whose decider
//! is alive must resolve within [`IN_DOUBT_BOUND_S`], no two live robots may
//! track the same goal in its last fifth, and the live robots must come within
//! 0.5 m of their goals, by the end of the run or at most [`LIVENESS_EXTRA_S`]
//! later (the run goes on, healed, until they do).
//!
//! The base scenario is `paper-sim3`, the paper's platform with saturated
//! wheels: without the limit, robots reach 10 m/s and a discrete-time step can
//! carry a pair through the steep APF wall (seen once in 200 seeds), which is
//! not what this test is about.
//!
//! # A partner that died for good while we were in doubt
//!
//! Two-party commit cannot settle this alone: the participant cannot tell
//! "the decider committed, then died" from "it never decided". Our design
//! takes the blocking but safe choice: the participant keeps the goal it last
//! owned durably, keeps tracking it, keeps asking the dead decider every
//! `query_interval` (a bounded rate), and turns away every other proposal, so
//! it takes no further part in exchanges. Ownership stays a permutation; no
//! two live robots ever track the same goal (the decider that may own the
//! other goal is dead). A witness or fencing epoch would let it rejoin, at the
//! cost of a third party in every exchange; not done here.

use crate::adversary::{Adversary, AdversaryTally};
use crate::checker::Breach;
use crate::fleet::Rewind;
use crate::planted::Planted;
use crate::scenario::Scenario;
use crate::sensing::SensingModel;
use crate::time::Seconds;
use crate::world::{PersistFaults, RunResult, World};
use firmware::digest::Digest;
use protocol::{Duration, RobotId};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The bound we state for the liveness phase: an exchange in doubt whose
/// decider is alive resolves within this time after the faults heal (a
/// query at most every `protocol::rtt::MAX_QUERY` = 0.5 s, one of them
/// perhaps lost to a salt the decider changed, its notice, one round trip).
pub const IN_DOUBT_BOUND_S: f64 = 2.0;

/// The progress we promise while faults last (issue 11, item 6): the seeds
/// whose loss is at most [`PROGRESS_MAX_LOSS`] and whose mean one-way delay
/// is at most [`PROGRESS_MAX_DELAY_S`] (every seed the plan draws), pooled
/// by band of mean delay ([`DELAY_BANDS_S`]), commit at least this many
/// exchanges per robot-minute of the fault phase (robots counted while
/// alive): one commit per 50 robot-minutes.
///
/// Pooled, not per seed, because no per-seed bound above 0 holds: at
/// 367bca9 (swap timers from measured round trips), 40 seeds of paper-sim3 committed 0 exchanges in the 48
/// robot-minutes of faults of seeds 13 and 36, and fast-sim3 likewise
/// (against about 110 in the same 60 s on the ideal radio). The slowest
/// band measured 0.07 (paper-sim3) and 0.06 (fast-sim3) commits per
/// robot-minute (150–300 ms), so 0.02 leaves a margin of 3
/// (docs/verification.md).
pub const PROGRESS_MIN_COMMITS_PER_ROBOT_MINUTE: f64 = 0.02;

/// A band is held to the progress bound only with at least this many seeds
/// (one seed's rate says little: see above).
pub const PROGRESS_MIN_SEEDS: u64 = 5;

/// Seeds lossier than this are not held to the progress bound.
pub const PROGRESS_MAX_LOSS: f64 = 0.3;

/// Seeds with a longer mean one-way delay are not held to the progress bound.
pub const PROGRESS_MAX_DELAY_S: f64 = 0.3;

/// The delay bands of the progress table: upper edges of mean one-way delay, s.
pub const DELAY_BANDS_S: [f64; 3] = [0.05, 0.15, 0.3];

/// The band of a mean one-way delay (0..=3; 3 is above 300 ms).
pub fn delay_band(delay_mean_s: f64) -> usize {
    DELAY_BANDS_S
        .iter()
        .position(|&edge| delay_mean_s < edge)
        .unwrap_or(DELAY_BANDS_S.len())
}

/// The labels of the bands.
pub const DELAY_BAND_LABELS: [&str; 4] = ["< 50 ms", "50-150 ms", "150-300 ms", "> 300 ms"];

/// Whether a seed of this plan is held to the progress bound.
pub fn held_to_progress(plan: &FaultPlan) -> bool {
    plan.loss <= PROGRESS_MAX_LOSS && plan.delay_mean_s <= PROGRESS_MAX_DELAY_S
}

/// The progress verdict of one band of seeds: None if it kept committing
/// (or has too few seeds to say).
pub fn progress_failure(label: &str, band: &ProgressBand) -> Option<String> {
    if band.seeds < PROGRESS_MIN_SEEDS || band.robot_minutes <= 0.0 {
        return None;
    }
    let rate = band.commits as f64 / band.robot_minutes;
    (rate < PROGRESS_MIN_COMMITS_PER_ROBOT_MINUTE).then(|| {
        format!(
            "mean delay {label}: {} exchanges committed in {:.1} robot-minutes of faults over {} seeds ({rate:.3} per robot-minute, bound {PROGRESS_MIN_COMMITS_PER_ROBOT_MINUTE}); slowest seed {} at {:.3}",
            band.commits,
            band.robot_minutes,
            band.seeds,
            band.min_seed.map_or("-".into(), |s| s.to_string()),
            band.min_rate.unwrap_or(0.0)
        )
    })
}

/// How long past `duration_s` the healed liveness phase may go on before the
/// live robots must be within 0.5 m of their goals.
pub const LIVENESS_EXTRA_S: f64 = 120.0;

/// Fault rates of one seed, drawn from the seed.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FaultPlan {
    /// Frame loss probability.
    pub loss: f64,
    /// Frame duplication probability.
    pub duplicate: f64,
    /// Mean one-way delay, s.
    pub delay_mean_s: f64,
    /// Partitions opened per second.
    pub partition_rate_hz: f64,
    /// Reboots per robot per second.
    pub reboot_rate_hz: f64,
    /// Torn-write probability per durable write.
    pub torn_write: f64,
    /// Crash-after-write probability per durable write.
    pub crash_after_write: f64,
    /// Robots that fail for good, with the time they fail.
    pub deaths: Vec<(usize, f64)>,
    /// Attacker attempts per second.
    pub attack_rate_hz: f64,
    /// What the robots sense and how their wheels respond (crate::sensing);
    /// the whole run, not healed.
    pub sensing: SensingModel,
    /// Link-flash wipes per robot per second.
    pub wipe_rate_hz: f64,
    /// Link-flash restores from an old image per robot per second.
    pub restore_rate_hz: f64,
    /// The start-up hold's quiet time, s ([`hold_plan`]; 0: no hold).
    pub start_quiet_s: f64,
}

/// Faults injected in one run, by kind.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct FaultCounts {
    /// Frames lost.
    pub lost: u64,
    /// Frames duplicated.
    pub duplicated: u64,
    /// Frames delayed (sent while delay was on).
    pub delayed: u64,
    /// Frames dropped by partitions.
    pub partitioned: u64,
    /// Partitions opened.
    pub partitions: u64,
    /// Reboots (including those at crashed writes).
    pub reboots: u64,
    /// Torn writes.
    pub torn_writes: u64,
    /// Crashes after a write.
    pub crashes_after_write: u64,
    /// Permanent failures.
    pub permanent_failures: u64,
    /// Link flash wiped, then rebooted.
    pub flash_wipes: u64,
    /// Link flash restored from an old image, then rebooted.
    pub flash_restores: u64,
}

impl FaultCounts {
    fn add(&mut self, o: &FaultCounts) {
        self.lost += o.lost;
        self.duplicated += o.duplicated;
        self.delayed += o.delayed;
        self.partitioned += o.partitioned;
        self.partitions += o.partitions;
        self.reboots += o.reboots;
        self.torn_writes += o.torn_writes;
        self.crashes_after_write += o.crashes_after_write;
        self.permanent_failures += o.permanent_failures;
        self.flash_wipes += o.flash_wipes;
        self.flash_restores += o.flash_restores;
    }
}

/// What went wrong in a seed. Each kind has its own exit code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
pub enum Failure {
    /// Durable ownership was not a permutation.
    Assignment,
    /// A committed swap raised the squared-error sum it decided on.
    Proposition,
    /// Two robots came within r.
    Collision,
    /// A robot sealed two different frames under one (key, nonce). Ordered
    /// before [`Failure::LinkBreach`] and the liveness failures (the exit
    /// code is that of the first failure in this order): a repeated salt is
    /// a cause, and the frames then accepted twice (a receiver whose salt
    /// repeats) its consequence, as are exchanges left in doubt when the
    /// receivers refuse that robot's later frames as replays (seeds 1, 2, 4
    /// and 6 of `--plant constant-entropy` on paper-sim3 report both).
    NonceReuse,
    /// A robot's link accepted a frame twice, or an attacker's frame.
    LinkBreach,
    /// An exchange in doubt (decider alive) outlived the stated bound after healing.
    InDoubt,
    /// Two live robots tracked the same goal after the liveness phase settled.
    SharedGoal,
    /// Live robots did not converge.
    Convergence,
    /// A robot's protocol state broke one of its own invariants
    /// (`Robot::check_invariants`, checked after every tick).
    Invariant,
    /// Too few exchanges committed while the faults lasted, over a band of
    /// seeds ([`PROGRESS_MIN_COMMITS_PER_ROBOT_MINUTE`], [`DstTotals::progress_failures`]).
    /// Last: a seed that broke safety reports that first.
    Progress,
}

impl Failure {
    /// The kind of failure a checker's breach is.
    pub fn of(b: &Breach) -> Failure {
        match b {
            Breach::Ownership(_) => Failure::Assignment,
            Breach::Proposition(_) => Failure::Proposition,
            Breach::AtMostOnce(_) => Failure::LinkBreach,
            Breach::Nonce(_) => Failure::NonceReuse,
        }
    }

    /// Process exit code for this kind of failure.
    pub fn exit_code(self) -> u8 {
        match self {
            Failure::Assignment => 10,
            Failure::Proposition => 11,
            Failure::Collision => 12,
            Failure::InDoubt => 13,
            Failure::SharedGoal => 14,
            Failure::Convergence => 15,
            Failure::LinkBreach => 16,
            Failure::Invariant => 17,
            Failure::NonceReuse => 18,
            Failure::Progress => 19,
        }
    }
}

/// The outcome of one seed.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SeedReport {
    /// The seed.
    pub seed: u64,
    /// Its fault plan.
    pub plan: FaultPlan,
    /// Faults injected.
    pub faults: FaultCounts,
    /// Failures found (empty: the seed passed).
    pub failures: Vec<(Failure, String)>,
    /// Longest time in doubt during the whole run.
    pub max_in_doubt_s: f64,
    /// Longest time in doubt, counted from the heal, of exchanges whose decider is alive.
    pub max_in_doubt_after_heal_s: f64,
    /// Robots left in doubt because their decider died for good.
    pub blocked_by_dead_decider: usize,
    /// Committed swaps.
    pub goal_swaps: u64,
    /// Swaps that raised the squared-error sum on the *true* positions (stale votes).
    pub stale_position_increases: u64,
    /// Largest distance of a live robot to its goal at the end.
    pub final_max_error_m: f64,
    /// Live robots left out of the convergence check (see `run_seed`).
    pub excluded_from_convergence: usize,
    /// Hash of the whole trajectory (every pose of every robot at every step).
    pub trace_hash: u64,
    /// Length of the healed phase until the live robots were within 0.5 m.
    pub liveness_s: f64,
    /// Simulated seconds.
    pub sim_time_s: f64,
    /// What the attacker tried, and what got through.
    pub adversary: AdversaryTally,
    /// Frames a robot's link accepted twice (or that no member sealed).
    pub replays_accepted: u64,
    /// Nonces that sealed two different frames.
    pub nonce_reuses: u64,
    /// Exchanges committed while the faults lasted (before the heal).
    pub commits_during_faults: u64,
    /// Robot-minutes of the fault phase, each robot counted while alive.
    pub robot_minutes_during_faults: f64,
    /// Proposals started over the whole run (crate::attempts).
    pub exchange_attempts: u64,
    /// Aborts at the proposer over the whole run, by reason.
    pub aborts_by_reason: crate::attempts::AbortCounts,
}

impl SeedReport {
    /// Committed exchanges per robot-minute of the fault phase.
    pub fn commits_per_robot_minute(&self) -> f64 {
        if self.robot_minutes_during_faults > 0.0 {
            self.commits_during_faults as f64 / self.robot_minutes_during_faults
        } else {
            0.0
        }
    }
}

/// Draws the fault plan of a seed.
pub fn plan(seed: u64, robots: usize, duration_s: f64) -> FaultPlan {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6473_745f_706c_616e);
    let loss = rng.random_range(0.0..0.3);
    let duplicate = rng.random_range(0.0..0.5);
    let delay_mean_s = rng.random_range(0.0..0.3);
    let partition_rate_hz = rng.random_range(0.0..0.3);
    let reboot_rate_hz = rng.random_range(0.0..0.01);
    let torn_write = rng.random_range(0.0..0.02);
    let crash_after_write = rng.random_range(0.0..0.02);
    let dead = if robots > 2 {
        [0, 0, 1, 2][rng.random_range(0..4)]
    } else {
        0
    };
    let mut deaths = Vec::new();
    while deaths.len() < dead {
        let r = rng.random_range(0..robots);
        if deaths.iter().all(|(d, _)| *d != r) {
            deaths.push((r, rng.random_range(0.0..duration_s * 0.5)));
        }
    }
    // Its own stream, so that the other draws did not move when it came.
    let attack_rate_hz = ChaCha8Rng::seed_from_u64(seed ^ 0x6473_745f_6174_6b21).random_range(0.0..50.0);
    let sensing = sensing_plan(seed);
    // Likewise: flash that goes back in time came later still.
    let mut rewinds = ChaCha8Rng::seed_from_u64(seed ^ 0x6473_745f_7769_7065);
    let wipe_rate_hz = rewinds.random_range(0.0..0.005);
    let restore_rate_hz = rewinds.random_range(0.0..0.005);
    let start_quiet_s = hold_plan(seed);
    FaultPlan {
        sensing,
        loss,
        duplicate,
        delay_mean_s,
        partition_rate_hz,
        reboot_rate_hz,
        torn_write,
        crash_after_write,
        deaths,
        attack_rate_hz,
        wipe_rate_hz,
        restore_rate_hz,
        start_quiet_s,
    }
}

/// The start-up hold of one seed (`firmware::agent::Schedule::start_quiet`),
/// from its own stream: half the seeds hold, with a quiet time of 1–3 s and
/// at most 4 × that after each boot, so that reboots in the fault phase
/// stop robots in the middle of a moving swarm, and neighbours inside R
/// release them. A base scenario that states its own hold keeps it.
pub fn hold_plan(seed: u64) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6473_745f_686f_6c64);
    if rng.random_bool(0.5) {
        return 0.0;
    }
    rng.random_range(1.0..3.0)
}

/// The sensing of one seed, from its own stream: half the seeds sense
/// ideally; the others draw up to twice the motion-capture setting of
/// `scenarios/mocap-fast-sim3.toml` (σ ≤ 2 mm and 1°, latency ≤ 30 ms,
/// ≤ 2 % lost samples) and wheels of 100–300 rad/s². Wheels slower than the
/// stated 100 rad/s² are left out on purpose: at 60 rad/s² seed 15 of the
/// paper-sim3 DST collided (3 pairs, closest 0.22 m) under eq. (16), whose
/// no-collision argument assumes the wheels follow the command; the VFO law
/// did not on the same seed.
pub fn sensing_plan(seed: u64) -> SensingModel {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6473_745f_7365_6e73);
    if rng.random_bool(0.5) {
        return SensingModel::default();
    }
    SensingModel {
        pose_noise_m: rng.random_range(0.0..0.002),
        heading_noise_rad: rng.random_range(0.0..0.0175),
        neighbour_noise_m: rng.random_range(0.0..0.002),
        latency_steps: rng.random_range(0..=3),
        dropout: rng.random_range(0.0..0.02),
        wheel_accel_max_radps2: Some(rng.random_range(100.0..300.0)),
    }
}

/// An open partition: the links it cut, and when it heals.
struct Partition {
    links: Vec<(RobotId, RobotId)>,
    heal_at_s: f64,
}

/// Runs one seed: `duration_s` of simulation, faults in the first half.
pub fn run_seed(base: &Scenario, seed: u64, duration_s: f64) -> SeedReport {
    run_seed_planted(base, seed, duration_s, None)
}

/// As [`run_seed`], with a deliberately broken robot ([`Planted`]) in the
/// swarm, to show that the checker it must trip fails the seed.
pub fn run_seed_planted(base: &Scenario, seed: u64, duration_s: f64, planted: Option<Planted>) -> SeedReport {
    let mut s = base.clone();
    s.seed = seed;
    s.duration_s = duration_s;
    let n = s.robots;
    let plan = plan(seed, n, duration_s);
    let heal_s = 0.5 * duration_s;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6473_745f_7275_6e21);
    let mut net = s.exchange.net;
    net.loss = plan.loss;
    net.duplicate = plan.duplicate;
    net.jitter = Duration::from_secs_f32((2.0 * plan.delay_mean_s) as f32).unwrap_or(Duration::ZERO);
    s.exchange.net = net;
    if s.sensing == SensingModel::default() {
        s.sensing = plan.sensing;
    }
    if s.exchange.start_quiet == Duration::ZERO && plan.start_quiet_s > 0.0 {
        let quiet = Duration::from_secs_f32(plan.start_quiet_s as f32).unwrap_or(Duration::ZERO);
        s.exchange.start_quiet = quiet;
        s.exchange.start_hold_max = Duration::from_micros(4 * quiet.as_micros());
    }
    let mut failures: Vec<(Failure, String)> = Vec::new();
    let mut world = match World::new(s.clone()) {
        Ok(w) => w,
        Err(e) => {
            failures.push((Failure::Convergence, format!("scenario: {e}")));
            return empty_report(seed, plan, failures);
        }
    };
    if let Some(p) = planted
        && !world.plant(p)
    {
        failures.push((Failure::Convergence, format!("cannot plant {p}")));
        return empty_report(seed, plan, failures);
    }
    world.set_adversary(Some(Adversary::new(
        seed,
        plan.attack_rate_hz,
        n as u16,
        s.security.key.swarm_id(),
    )));
    world.set_persist_faults(Some(PersistFaults {
        rng: ChaCha8Rng::seed_from_u64(seed ^ 0x6473_745f_6673_796e),
        torn_write: plan.torn_write,
        crash_after_write: plan.crash_after_write,
        torn_writes: 0,
        crashes_after_write: 0,
    }));
    let dt_s = s.dt.as_secs_f64();
    let steps = s.steps();
    let mut faults = FaultCounts::default();
    let mut partitions: Vec<Partition> = Vec::new();
    // One digest on both sides (`firmware::digest`), stable across toolchains,
    // unlike std's DefaultHasher, so a printed trace hash stays comparable.
    let mut hasher = Digest::new();
    let mut healed = false;
    let mut sent_before_heal = 0u64;
    let mut in_doubt_at_heal: Vec<bool> = vec![false; n];
    let mut max_after_heal = 0.0f64;
    let mut doubt_start: Vec<Option<f64>> = vec![None; n];
    let settle_from_s = heal_s + 0.8 * (duration_s - heal_s);
    for k in 0..steps {
        let t = k as f64 * dt_s;
        if !healed && t >= heal_s {
            healed = true;
            let mut ideal = s.exchange.net;
            ideal.loss = 0.0;
            ideal.duplicate = 0.0;
            ideal.jitter = Duration::ZERO;
            world.network_mut().set_config(ideal);
            world.network_mut().heal_partitions();
            partitions.clear();
            if let Some(f) = world.persist_faults() {
                faults.torn_writes = f.torn_writes;
                faults.crashes_after_write = f.crashes_after_write;
            }
            world.set_persist_faults(None);
            sent_before_heal = world.net_stats().frames_sent;
            for (i, d) in in_doubt_at_heal.iter_mut().enumerate() {
                *d = world.records()[i].is_some_and(|r| r.prepared.is_some());
            }
        }
        if !healed {
            inject(&mut world, &plan, &mut rng, &mut partitions, &mut faults, t, dt_s, n);
        }
        world.step();
        hash_step(&world, &mut hasher);
        check_invariants(&world, t, &mut failures);
        if healed {
            track_doubt(&world, t, heal_s, &mut doubt_start, &mut max_after_heal);
            if t >= settle_from_s
                && !failures.iter().any(|(f, _)| *f == Failure::SharedGoal)
                && let Some(msg) = shared_goal(&world)
            {
                failures.push((Failure::SharedGoal, format!("t = {t:.2} s: {msg}")));
            }
        }
    }
    // The liveness phase may run past `duration_s`: the controller's own
    // convergence (without exchange, up to about two minutes on the saturated
    // platform) is not what is tested, so the live robots get up to
    // LIVENESS_EXTRA_S more of healed operation to come within 0.5 m.
    let mut k = steps;
    let extra_steps = (LIVENESS_EXTRA_S / dt_s).round() as u64;
    while k < steps + extra_steps {
        if k.is_multiple_of(100) {
            let blocked_now = blocked_by_dead(&world);
            let e = world
                .worst_live_error(&|i| blocked_now.contains(&i))
                .map_or(0.0, |(_, e)| e);
            if e <= 0.5 {
                break;
            }
        }
        let t = k as f64 * dt_s;
        world.step();
        hash_step(&world, &mut hasher);
        check_invariants(&world, t, &mut failures);
        track_doubt(&world, t, heal_s, &mut doubt_start, &mut max_after_heal);
        k += 1;
    }
    let liveness_s = k as f64 * dt_s - heal_s;
    let blocked = blocked_by_dead(&world);
    let dead_positions: Vec<[f64; 2]> = (0..n)
        .filter(|&i| !world.alive()[i])
        .map(|i| [world.plants()[i].x_m, world.plants()[i].y_m])
        .collect();
    let blocked_ids: Vec<usize> = blocked.clone();
    // Left out of the convergence check, and counted: a live robot blocked by
    // a dead decider tracks a goal it may no longer own (module doc).
    let skip = |i: usize| blocked_ids.contains(&i);
    let excluded = (0..n).filter(|&i| world.alive()[i] && skip(i)).count();
    let worst = world.worst_live_error(&skip);
    let final_err = worst.map_or(0.0, |(_, e)| e);
    let worst_desc = worst.map(|(i, e)| {
        let p = world.plants()[i];
        let g = world.goal_position_now(world.owned_goal(i));
        let frozen = world.outputs().get(i).is_some_and(|o| o.frozen);
        format!(
            "robot {i} is still {e:.2} m from its goal {LIVENESS_EXTRA_S} s after the run's end (bound 0.5 m): at ({:.2}, {:.2}), goal ({:.2}, {:.2}), frozen {frozen}, dead robots (off the floor) were at {dead_positions:?}",
            p.x_m, p.y_m, g[0], g[1]
        )
    });
    let x = world.exchange_stats().clone();
    faults.reboots = x.reboots;
    faults.flash_wipes = x.flash_wipes;
    faults.flash_restores = x.flash_restores;
    let result: RunResult = match world.run(None) {
        Ok(r) => r,
        Err(e) => {
            failures.push((Failure::Convergence, format!("run: {e}")));
            return empty_report(seed, plan, failures);
        }
    };
    faults.lost = result.net.frames_lost;
    faults.duplicated = result.net.frames_duplicated;
    faults.partitioned = result.net.frames_partitioned;
    faults.delayed = if plan.delay_mean_s > 0.0 { sent_before_heal } else { 0 };
    faults.permanent_failures = plan.deaths.len() as u64;
    // The checkers' breaches, typed (the first of each kind).
    let breach = |kind: Failure| {
        result
            .exchange
            .breaches
            .iter()
            .find(|b| Failure::of(b) == kind)
            .map(ToString::to_string)
            .unwrap_or_default()
    };
    if x.assignment_violations > 0 {
        failures.push((Failure::Assignment, breach(Failure::Assignment)));
    }
    if x.proposition_violations > 0 {
        failures.push((Failure::Proposition, breach(Failure::Proposition)));
    }
    if result.figures.collisions > 0 {
        failures.push((
            Failure::Collision,
            format!(
                "{} pairs within r (closest {:.3} m)",
                result.figures.collisions, result.figures.min_pair_distance_m
            ),
        ));
    }
    if max_after_heal > IN_DOUBT_BOUND_S {
        failures.push((
            Failure::InDoubt,
            format!("in doubt {max_after_heal:.2} s after the heal (bound {IN_DOUBT_BOUND_S} s)"),
        ));
    }
    if final_err > 0.5 {
        failures.push((Failure::Convergence, worst_desc.unwrap_or_default()));
    }
    let adversary = result.exchange.adversary.clone().unwrap_or_default();
    if result.exchange.replays_accepted > 0 || adversary.successes > 0 {
        failures.push((
            Failure::LinkBreach,
            format!(
                "{} frames accepted twice or unsealed, {} attacker successes: {}",
                result.exchange.replays_accepted,
                adversary.successes,
                breach(Failure::LinkBreach)
            ),
        ));
    }
    if x.nonce_reuses > 0 {
        failures.push((
            Failure::NonceReuse,
            format!(
                "{} nonces sealed two frames: {}",
                x.nonce_reuses,
                breach(Failure::NonceReuse)
            ),
        ));
    }
    // Progress while the faults lasted: commits before the heal, over the
    // robot-minutes of the fault phase (a robot that died counts until it died).
    let commits_during_faults = result.exchange.swaps.iter().filter(|w| w.t_s < heal_s).count() as u64;
    let robot_minutes_during_faults = (0..n)
        .map(|i| {
            plan.deaths
                .iter()
                .find(|(r, _)| *r == i)
                .map_or(heal_s, |(_, at)| at.min(heal_s))
        })
        .sum::<f64>()
        / 60.0;
    failures.sort_by_key(|(f, _)| *f);
    SeedReport {
        commits_during_faults,
        robot_minutes_during_faults,
        exchange_attempts: result.exchange.attempts.started,
        aborts_by_reason: result.exchange.attempts.aborts,
        seed,
        plan,
        faults,
        failures,
        max_in_doubt_s: x.max_in_doubt_s.max(result.exchange.max_in_doubt_s),
        max_in_doubt_after_heal_s: max_after_heal,
        blocked_by_dead_decider: blocked.len(),
        goal_swaps: result.exchange.goal_swaps,
        stale_position_increases: result.exchange.stale_position_increases,
        final_max_error_m: final_err,
        excluded_from_convergence: excluded,
        trace_hash: hasher.0,
        liveness_s,
        sim_time_s: result.sim_time_s,
        adversary,
        replays_accepted: result.exchange.replays_accepted,
        nonce_reuses: x.nonce_reuses,
    }
}

fn empty_report(seed: u64, plan: FaultPlan, failures: Vec<(Failure, String)>) -> SeedReport {
    SeedReport {
        seed,
        plan,
        faults: FaultCounts::default(),
        failures,
        max_in_doubt_s: 0.0,
        max_in_doubt_after_heal_s: 0.0,
        blocked_by_dead_decider: 0,
        goal_swaps: 0,
        stale_position_increases: 0,
        final_max_error_m: f64::NAN,
        excluded_from_convergence: 0,
        trace_hash: 0,
        liveness_s: 0.0,
        sim_time_s: 0.0,
        adversary: AdversaryTally::default(),
        replays_accepted: 0,
        nonce_reuses: 0,
        commits_during_faults: 0,
        robot_minutes_during_faults: 0.0,
        exchange_attempts: 0,
        aborts_by_reason: Default::default(),
    }
}

/// Faults of one tick of the safety phase.
#[allow(clippy::too_many_arguments)]
fn inject(
    world: &mut World,
    plan: &FaultPlan,
    rng: &mut ChaCha8Rng,
    partitions: &mut Vec<Partition>,
    faults: &mut FaultCounts,
    t: f64,
    dt_s: f64,
    n: usize,
) {
    for &(r, at) in &plan.deaths {
        if at <= t && world.alive()[r] {
            world.kill(r);
        }
    }
    partitions.retain(|p| {
        if p.heal_at_s > t {
            return true;
        }
        for &(a, b) in &p.links {
            world.network_mut().set_blocked(a, b, false);
        }
        false
    });
    if rng.random_bool((plan.partition_rate_hz * dt_s).clamp(0.0, 1.0)) {
        let size = rng.random_range(1..=(n / 2).max(1));
        let mut group = vec![false; n];
        for _ in 0..size {
            group[rng.random_range(0..n)] = true;
        }
        let one_way = rng.random_bool(0.5);
        let mut links = Vec::new();
        for a in 0..n {
            for b in 0..n {
                if group[a] && !group[b] {
                    links.push((RobotId(a as u16), RobotId(b as u16)));
                    if !one_way {
                        links.push((RobotId(b as u16), RobotId(a as u16)));
                    }
                }
            }
        }
        for &(a, b) in &links {
            world.network_mut().set_blocked(a, b, true);
        }
        partitions.push(Partition {
            links,
            heal_at_s: t + rng.random_range(0.5..10.0),
        });
        faults.partitions += 1;
    }
    let p_reboot = (plan.reboot_rate_hz * dt_s * n as f64).clamp(0.0, 1.0);
    if rng.random_bool(p_reboot) {
        let r = rng.random_range(0..n);
        if world.alive()[r] {
            world.reboot(r);
        }
    }
    for (rate_hz, wipe) in [(plan.wipe_rate_hz, true), (plan.restore_rate_hz, false)] {
        if rng.random_bool((rate_hz * dt_s * n as f64).clamp(0.0, 1.0)) {
            let r = rng.random_range(0..n);
            let how = if wipe {
                Rewind::Wipe
            } else {
                Rewind::Restore(rng.random_range(0..usize::MAX))
            };
            if world.alive()[r] {
                world.rewind_flash(r, how);
            }
        }
    }
}

/// Every live robot's protocol invariants (`Robot::check_invariants`), in
/// both directions, after a tick; the first broken one fails the seed.
fn check_invariants(world: &World, t: f64, failures: &mut Vec<(Failure, String)>) {
    if failures.iter().any(|(f, _)| *f == Failure::Invariant) {
        return;
    }
    let broken = world
        .robots()
        .iter()
        .enumerate()
        .filter(|(i, _)| world.alive().get(*i).copied().unwrap_or(false))
        .find_map(|(i, r)| r.check_invariants().err().map(|e| (i, e)));
    if let Some((i, e)) = broken {
        failures.push((Failure::Invariant, format!("t = {t:.2} s: robot {i}: {e}")));
    }
}

fn hash_step(world: &World, h: &mut Digest) {
    for p in world.plants() {
        for v in [p.x_m, p.y_m, p.theta_rad] {
            *h = h.update(&v.to_bits().to_le_bytes());
        }
    }
}

/// In-doubt episodes after the heal, for robots whose decider is alive,
/// timed from the later of their start and the heal.
fn track_doubt(world: &World, t: f64, heal_s: f64, start: &mut [Option<f64>], max: &mut f64) {
    for (i, rec) in world.records().iter().enumerate() {
        let doubt = rec
            .and_then(|r| r.prepared)
            .filter(|p| world.alive().get(p.decider.index()).copied().unwrap_or(false));
        let live = world.alive()[i];
        match (start[i], doubt.is_some() && live) {
            (None, true) => start[i] = Some(t.max(heal_s)),
            (Some(s0), true) => *max = max.max(t - s0),
            (Some(s0), false) => {
                *max = max.max(t - s0);
                start[i] = None;
            }
            (None, false) => {}
        }
    }
}

/// Two live robots tracking the same goal.
fn shared_goal(world: &World) -> Option<String> {
    let mut holder = std::collections::BTreeMap::new();
    for i in (0..world.alive().len()).filter(|&i| world.alive()[i]) {
        let g = world.owned_goal(i);
        if let Some(j) = holder.insert(g, i) {
            return Some(format!("robots {j} and {i} both track goal {g}"));
        }
    }
    None
}

/// Live robots prepared in an exchange whose decider is dead.
fn blocked_by_dead(world: &World) -> Vec<usize> {
    world
        .records()
        .iter()
        .enumerate()
        .filter(|(i, r)| {
            world.alive()[*i]
                && r.and_then(|r| r.prepared)
                    .is_some_and(|p| !world.alive().get(p.decider.index()).copied().unwrap_or(true))
        })
        .map(|(i, _)| i)
        .collect()
}

/// Totals over many seeds.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct DstTotals {
    /// Seeds run.
    pub seeds: u64,
    /// Simulated seconds over all seeds.
    pub sim_time_s: f64,
    /// Faults injected, by kind.
    pub faults: FaultCounts,
    /// Seeds that failed.
    pub failed_seeds: Vec<u64>,
    /// Failures by kind.
    pub failures: Vec<(Failure, u64)>,
    /// Longest in doubt over all seeds.
    pub max_in_doubt_s: f64,
    /// Longest in doubt after the heal (decider alive).
    pub max_in_doubt_after_heal_s: f64,
    /// Longest healed phase needed to converge.
    pub max_liveness_s: f64,
    /// Robots left blocked by a dead decider.
    pub blocked_by_dead_decider: u64,
    /// Committed swaps.
    pub goal_swaps: u64,
    /// Live robots left out of the convergence check (blocked by a dead decider).
    pub excluded_from_convergence: u64,
    /// Swaps that raised the true squared-error sum (stale votes; not failures).
    pub stale_position_increases: u64,
    /// The attacker, over all seeds.
    pub adversary: AdversaryTally,
    /// Frames accepted twice, over all seeds (must be 0).
    pub replays_accepted: u64,
    /// Nonces that sealed two frames, over all seeds (must be 0).
    pub nonce_reuses: u64,
    /// Seeds that ran with the start-up hold ([`hold_plan`]).
    pub held_seeds: usize,
    /// Progress while faults lasted, by band of mean delay ([`DELAY_BANDS_S`]).
    pub progress: [ProgressBand; 4],
}

/// Commits during the fault phase of the seeds in one band of mean delay.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct ProgressBand {
    /// Seeds in the band.
    pub seeds: u64,
    /// Exchanges committed while faults lasted.
    pub commits: u64,
    /// Robot-minutes of faults.
    pub robot_minutes: f64,
    /// The slowest seed's commits per robot-minute (None: no seed).
    pub min_rate: Option<f64>,
    /// That seed.
    pub min_seed: Option<u64>,
}

impl DstTotals {
    /// Adds one seed.
    pub fn add(&mut self, r: &SeedReport) {
        self.seeds += 1;
        self.sim_time_s += r.sim_time_s;
        self.faults.add(&r.faults);
        if !r.failures.is_empty() {
            self.failed_seeds.push(r.seed);
        }
        for (f, _) in &r.failures {
            match self.failures.iter_mut().find(|(k, _)| k == f) {
                Some((_, c)) => *c += 1,
                None => self.failures.push((*f, 1)),
            }
        }
        self.max_in_doubt_s = self.max_in_doubt_s.max(r.max_in_doubt_s);
        self.max_liveness_s = self.max_liveness_s.max(r.liveness_s);
        self.max_in_doubt_after_heal_s = self.max_in_doubt_after_heal_s.max(r.max_in_doubt_after_heal_s);
        self.blocked_by_dead_decider += r.blocked_by_dead_decider as u64;
        self.goal_swaps += r.goal_swaps;
        self.excluded_from_convergence += r.excluded_from_convergence as u64;
        self.stale_position_increases += r.stale_position_increases;
        self.adversary.add(&r.adversary);
        self.replays_accepted += r.replays_accepted;
        self.nonce_reuses += r.nonce_reuses;
        self.held_seeds += usize::from(r.plan.start_quiet_s > 0.0);
        if r.robot_minutes_during_faults > 0.0 && held_to_progress(&r.plan) {
            let b = &mut self.progress[delay_band(r.plan.delay_mean_s)];
            b.seeds += 1;
            b.commits += r.commits_during_faults;
            b.robot_minutes += r.robot_minutes_during_faults;
            let rate = r.commits_per_robot_minute();
            if b.min_rate.is_none_or(|m| rate < m) {
                (b.min_rate, b.min_seed) = (Some(rate), Some(r.seed));
            }
        }
    }

    /// The bands that committed too little while the faults lasted.
    pub fn progress_failures(&self) -> Vec<String> {
        DELAY_BAND_LABELS
            .iter()
            .zip(&self.progress)
            .filter_map(|(label, b)| progress_failure(label, b))
            .collect()
    }

    /// Committed exchanges per robot-minute of faults, by band of mean delay.
    pub fn progress_table(&self) -> String {
        let mut out = format!(
            "progress while faults last (commits per robot-minute of faults; bound {PROGRESS_MIN_COMMITS_PER_ROBOT_MINUTE} per band of at least {PROGRESS_MIN_SEEDS} seeds):\n  mean delay   seeds  commits  robot-min  rate   slowest seed\n"
        );
        for (label, b) in DELAY_BAND_LABELS.iter().zip(&self.progress) {
            let rate = if b.robot_minutes > 0.0 {
                format!("{:.2}", b.commits as f64 / b.robot_minutes)
            } else {
                "-".into()
            };
            let slowest = match (b.min_rate, b.min_seed) {
                (Some(r), Some(s)) => format!("{r:.2} (seed {s})"),
                _ => "-".into(),
            };
            out += &format!(
                "  {label:<11}  {:>5}  {:>7}  {:>9.1}  {rate:>5}  {slowest}\n",
                b.seeds, b.commits, b.robot_minutes
            );
        }
        out
    }

    /// The one-line summary printed last.
    pub fn line(&self) -> String {
        let f = &self.faults;
        let violations: u64 = self.failures.iter().map(|(_, c)| c).sum();
        format!(
            "dst: {} seeds, {:.0} s simulated; faults: lost {}, duplicated {}, delayed {}, partitions {} ({} frames cut), reboots {}, link flash wiped {} and restored {}, torn writes {}, crashes after write {}, permanent failures {}; violations: {} in {} seeds; max in doubt {:.2} s ({:.2} s after heal, bound {} s), {} blocked by a dead decider, {} live robots left out of the convergence check, longest healed phase to converge {:.1} s; {} swaps, {} raised the true error sum; adversary: {} attempts, {} successes, {} late deliveries of lost frames, {} frames accepted twice, {} nonces reused; start-up hold in {} seeds",
            self.seeds,
            self.sim_time_s,
            f.lost,
            f.duplicated,
            f.delayed,
            f.partitions,
            f.partitioned,
            f.reboots,
            f.flash_wipes,
            f.flash_restores,
            f.torn_writes,
            f.crashes_after_write,
            f.permanent_failures,
            violations,
            self.failed_seeds.len(),
            self.max_in_doubt_s,
            self.max_in_doubt_after_heal_s,
            IN_DOUBT_BOUND_S,
            self.blocked_by_dead_decider,
            self.excluded_from_convergence,
            self.max_liveness_s,
            self.goal_swaps,
            self.stale_position_increases,
            self.adversary.total(),
            self.adversary.successes,
            self.adversary.late_deliveries,
            self.replays_accepted,
            self.nonce_reuses,
            self.held_seeds
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_delay_bands_edges() {
        assert_eq!(
            [0.0, 0.049, 0.05, 0.149, 0.15, 0.299, 0.3, 0.31].map(delay_band),
            [0, 0, 1, 1, 2, 2, 3, 3]
        );
    }

    #[test]
    fn test_progress_fires_on_a_band_that_commits_nothing() {
        let stalled = ProgressBand {
            seeds: PROGRESS_MIN_SEEDS,
            commits: 0,
            robot_minutes: 240.0,
            min_rate: Some(0.0),
            min_seed: Some(4),
        };
        let msg = progress_failure("50-150 ms", &stalled).unwrap();
        assert!(
            msg.contains("0 exchanges committed in 240.0 robot-minutes") && msg.contains("seed 4"),
            "{msg}"
        );
        // One commit per 50 robot-minutes is the bound: 5 in 240 passes, 4 does not.
        let five = ProgressBand { commits: 5, ..stalled };
        assert_eq!(progress_failure("x", &five), None);
        assert!(progress_failure("x", &ProgressBand { commits: 4, ..stalled }).is_some());
        // Too few seeds to say.
        let few = ProgressBand {
            seeds: PROGRESS_MIN_SEEDS - 1,
            ..stalled
        };
        assert_eq!(progress_failure("x", &few), None);
    }
}
