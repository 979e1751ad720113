//! Two robots running the real `Swap` over a simulated radio link, in virtual
//! time, in the manner of quinn-proto's `Pair` and TigerBeetle's simulator:
//!
//! * one seed drives everything, the fault rates of the run included, and a
//!   failure prints the one command that reproduces it;
//! * a **safety phase** with loss up to 50 %, duplication, reordering by
//!   random delay, slow flash writes and random reboots (a reboot rebuilds the
//!   robot from its last *persisted* record and drops everything else);
//! * a **liveness phase** where the faults heal and every exchange must
//!   resolve within a bounded time;
//! * after every step the checker, which lives here and not in the protocol,
//!   resolves ownership from the two *persisted* records alone and asserts it
//!   is a permutation of the two goals;
//! * after every call into a robot, `Swap::check_invariants` must hold.
//!
//! Run one seed: `PAIR_SEED=123 cargo test -p protocol --test pair -- --nocapture`.
//! Run more seeds: `PAIR_SEEDS=5000 cargo test -p protocol --release --test pair`.

mod common;

use common::Rng;
use protocol::record::DurableRecord;
use protocol::swap::{AbortReason, Event, GoalPositions, Role, Swap, SwapConfig, View};
use protocol::wire::MAX_FRAME;
use protocol::{Duration, GoalId, Instant, RobotId};
use std::fmt::Write as _;

const GOALS: [[f32; 2]; 2] = [[0.0, 0.0], [4.0, 0.0]];
const G0: GoalId = GoalId(0);
const G1: GoalId = GoalId(1);
const IDS: [RobotId; 2] = [RobotId(1), RobotId(2)];

const CONFIG: SwapConfig = SwapConfig {
    exponent_n: 2,
    retransmit: Duration::from_millis(50),
    propose_attempts: 4,
    query_interval: Duration::from_millis(200),
    // Small, so the pair harness crosses many block boundaries and reboots
    // skip parts of blocks.
    seq_block: 3,
};

/// Virtual time of the safety phase.
const SAFETY_MS: u64 = 6_000;
/// Bound on the liveness phase: every exchange must have resolved by then.
const LIVENESS_MS: u64 = 30_000;
/// Longest hold-back of a late frame.
const LATE_MS: u64 = 3_000;
/// Longest virtual step, so random actions keep happening between wake-ups.
const MAX_STEP_MS: u64 = 20;

/// Fault rates of one run, all drawn from its seed.
#[derive(Clone, Copy, Debug)]
struct Faults {
    loss: f64,
    duplicate: f64,
    max_delay_ms: u64,
    /// Chance that a copy is held back up to `LATE_MS`: stale frames arriving
    /// long after their exchange ended.
    late: f64,
    /// Per robot and step.
    reboot: f64,
    /// Chance that a drained record reaches flash only at a later step.
    slow_persist: f64,
    /// Per idle robot and step.
    propose: f64,
    /// Chance per robot and step of jumping to a random place, so σ changes.
    jump: f64,
}

impl Faults {
    fn draw(rng: &mut Rng) -> Self {
        Faults {
            loss: rng.unit() * 0.5,
            duplicate: rng.unit() * 0.3,
            max_delay_ms: rng.range(1, 400),
            late: rng.unit() * 0.05,
            reboot: rng.unit() * 0.05,
            slow_persist: rng.unit() * 0.3,
            propose: 0.05 + rng.unit() * 0.3,
            jump: 0.05,
        }
    }

    const HEALED: Faults = Faults {
        loss: 0.0,
        duplicate: 0.0,
        max_delay_ms: 5,
        late: 0.0,
        reboot: 0.0,
        slow_persist: 0.0,
        propose: 0.0,
        jump: 0.0,
    };
}

struct Node {
    id: RobotId,
    swap: Swap,
    /// What flash holds: the only thing a reboot keeps.
    flash: DurableRecord,
    /// Drained from `poll_persist` but not yet written.
    unpersisted: Option<(u32, DurableRecord)>,
    position_m: [f32; 2],
}

struct Packet {
    at: Instant,
    from: RobotId,
    to: RobotId,
    bytes: Vec<u8>,
}

#[derive(Clone, Debug, Default, PartialEq)]
struct Stats {
    steps: u64,
    frames_sent: u64,
    frames_lost: u64,
    frames_duplicated: u64,
    reboots: u64,
    commits_decided: u64,
    commits_applied: u64,
    aborts: u64,
    crossed: u64,
    max_liveness_ms: u64,
}

struct Pair {
    seed: u64,
    now: Instant,
    nodes: [Node; 2],
    wire: Vec<Packet>,
    rng: Rng,
    faults: Faults,
    stats: Stats,
}

impl Pair {
    fn new(seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let faults = Faults::draw(&mut rng);
        // R1 starts on G1 and R2 on G0, placed so that swapping helps at once.
        let records = [DurableRecord::new(G1), DurableRecord::new(G0)];
        let positions = [[-0.5, 0.2], [4.5, -0.2]];
        let nodes = [0, 1].map(|i| Node {
            id: IDS[i],
            swap: Swap::new(IDS[i], CONFIG, records[i], Instant::ZERO),
            flash: records[i],
            unpersisted: None,
            position_m: positions[i],
        });
        Pair {
            seed,
            now: Instant::ZERO,
            nodes,
            wire: Vec::new(),
            rng,
            faults,
            stats: Stats::default(),
        }
    }

    fn describe(&self) -> String {
        let mut out = String::new();
        let _ = write!(
            out,
            "seed {} at {} with {:?}\nreproduce: PAIR_SEED={} cargo test -p protocol --test pair -- --nocapture",
            self.seed, self.now, self.faults, self.seed
        );
        for node in &self.nodes {
            let _ = write!(
                out,
                "\n{}: flash {:?} latest {:?}",
                node.id,
                node.flash,
                node.swap.record()
            );
        }
        out
    }

    /// Delivers what is due, fires timers, acts at random, drains every
    /// output, then checks the invariant; advances time to the next wake-up.
    fn step(&mut self) {
        self.stats.steps += 1;
        self.advance_time();
        self.deliver_due();
        for i in 0..2 {
            self.nodes[i].swap.handle_timeout(self.now);
            invariants(&self.nodes[i], self.seed, "handle_timeout");
        }
        for i in 0..2 {
            self.act(i);
        }
        for i in 0..2 {
            self.drain(i);
        }
        self.check_ownership();
    }

    fn advance_time(&mut self) {
        let wakeups = self.wire.iter().map(|p| p.at);
        let timeouts = self.nodes.iter().filter_map(|n| n.swap.poll_timeout());
        let earliest = wakeups.chain(timeouts).min();
        let floor = self.now + Duration::from_millis(1);
        let ceiling = self.now + Duration::from_millis(MAX_STEP_MS);
        self.now = earliest.unwrap_or(ceiling).clamp(floor, ceiling);
    }

    fn deliver_due(&mut self) {
        let (now, seed) = (self.now, self.seed);
        let (mut due, later): (Vec<Packet>, Vec<Packet>) = self.wire.drain(..).partition(|p| p.at <= now);
        self.wire = later;
        due.sort_by_key(|p| p.at);
        for packet in due {
            let node = self.node_mut(packet.to);
            let view = View {
                position_m: node.position_m,
                goals: &GOALS as &dyn GoalPositions,
            };
            let before = node.flash;
            // Frames are well-formed here; a rejection would be a bug.
            let result = node.swap.handle(now, packet.from, &packet.bytes, &view);
            assert!(result.is_ok(), "{result:?}");
            invariants(node, seed, "handle");
            assert_eq!(node.flash, before, "handle never writes flash itself");
        }
    }

    /// Random robot motion, proposals and reboots.
    fn act(&mut self, i: usize) {
        let faults = self.faults;
        let now = self.now;
        let peer = IDS[1 - i];
        let seed = self.seed;
        let rng = &mut self.rng;
        let node = &mut self.nodes[i];
        // Motion: a random walk with occasional jumps, so σ keeps changing.
        if rng.chance(faults.jump) {
            node.position_m = [rng.between(-2.0, 6.0), rng.between(-3.0, 3.0)];
        } else {
            node.position_m[0] += rng.between(-0.05, 0.05);
            node.position_m[1] += rng.between(-0.05, 0.05);
        }
        if node.swap.is_idle() && rng.chance(faults.propose) {
            let view = View {
                position_m: node.position_m,
                goals: &GOALS,
            };
            // Refusals are fine (e.g. in doubt); the robot tries again later.
            let _ = node.swap.propose(now, peer, &view);
            invariants(node, seed, "propose");
        }
        if rng.chance(faults.reboot) {
            // Power loss: all volatile state and the unwritten record are gone.
            node.swap = Swap::new(node.id, CONFIG, node.flash, now);
            node.unpersisted = None;
            self.stats.reboots += 1;
            invariants(node, seed, "reboot");
        }
    }

    fn drain(&mut self, i: usize) {
        let now = self.now;
        let slow = self.faults.slow_persist;
        let seed = self.seed;
        let node = &mut self.nodes[i];
        // Records reach flash only when drained from poll_persist; maybe later.
        if let Some(handed_out) = node.swap.poll_persist() {
            node.unpersisted = Some(handed_out);
            invariants(node, seed, "poll_persist");
        }
        if let Some((token, record)) = node.unpersisted
            && !self.rng.chance(slow)
        {
            node.flash = record;
            node.unpersisted = None;
            node.swap.handle_persisted(token);
            invariants(node, seed, "handle_persisted");
        }
        let mut buf = [0u8; MAX_FRAME];
        let mut out = Vec::new();
        while let Some((to, len)) = node.swap.poll_transmit(now, &mut buf) {
            out.push((to, buf[..len].to_vec()));
            assert!(out.len() < 32, "poll_transmit must run dry");
            invariants(node, seed, "poll_transmit");
        }
        while let Some(event) = node.swap.poll_event() {
            match event {
                Event::Committed {
                    role: Role::Decider, ..
                } => self.stats.commits_decided += 1,
                Event::Committed {
                    role: Role::Participant,
                    ..
                } => self.stats.commits_applied += 1,
                Event::Aborted { reason, .. } => {
                    self.stats.aborts += 1;
                    if reason == AbortReason::Crossed {
                        self.stats.crossed += 1;
                    }
                }
            }
        }
        invariants(node, seed, "poll_event");
        let from = node.id;
        for (to, bytes) in out {
            self.send(from, to, bytes);
        }
    }

    /// The simulated link: loss, duplication, and reordering by random delay.
    fn send(&mut self, from: RobotId, to: RobotId, bytes: Vec<u8>) {
        self.stats.frames_sent += 1;
        if self.rng.chance(self.faults.loss) {
            self.stats.frames_lost += 1;
            return;
        }
        let copies = if self.rng.chance(self.faults.duplicate) { 2 } else { 1 };
        self.stats.frames_duplicated += copies - 1;
        for _ in 0..copies {
            let max_delay_ms = if self.rng.chance(self.faults.late) {
                LATE_MS
            } else {
                self.faults.max_delay_ms
            };
            let delay = Duration::from_millis(self.rng.range(1, max_delay_ms));
            let at = self.now + delay;
            self.wire.push(Packet {
                at,
                from,
                to,
                bytes: bytes.clone(),
            });
        }
    }

    fn node_mut(&mut self, id: RobotId) -> &mut Node {
        let index = IDS.iter().position(|&i| i == id).expect("known robot");
        &mut self.nodes[index]
    }

    /// The checker: ownership from the persisted records alone.
    fn check_ownership(&self) {
        let [a, b] = &self.nodes;
        let owned = [resolve(&a.flash, &b.flash), resolve(&b.flash, &a.flash)];
        assert!(
            is_permutation(owned),
            "ownership {owned:?} is not a permutation\n{}",
            self.describe()
        );
        for node in &self.nodes {
            // What the controller tracks is exactly what flash says.
            assert_eq!(node.swap.owned_goal(), node.flash.goal, "{}", self.describe());
        }
    }

    fn quiescent(&self) -> bool {
        self.wire.is_empty() && self.nodes.iter().all(|n| n.unpersisted.is_none() && n.swap.is_idle())
    }

    fn run(seed: u64) -> Stats {
        let mut pair = Pair::new(seed);
        while pair.now < Instant::from_millis(SAFETY_MS) {
            pair.step();
        }
        // Liveness: faults heal, nobody proposes, everything must settle.
        pair.faults = Faults::HEALED;
        let healed_at = pair.now;
        let deadline = healed_at + Duration::from_millis(LIVENESS_MS);
        while !pair.quiescent() {
            assert!(pair.now < deadline, "did not settle\n{}", pair.describe());
            pair.step();
        }
        pair.stats.max_liveness_ms = (pair.now - healed_at).as_micros() / 1000;
        // Once settled, flash says the same as the state machines, and nobody
        // is left in doubt or holding a commit.
        for node in &pair.nodes {
            assert_eq!(node.swap.record(), &node.flash);
            assert_eq!(node.swap.in_doubt(), None);
            assert!(node.flash.prepared.is_none() && node.flash.committed.is_none());
        }
        pair.stats
    }
}

/// The state machine's own invariants (`Swap::check_invariants`), after
/// every call the host makes; a broken one fails the seed where it broke.
fn invariants(node: &Node, seed: u64, after: &str) {
    if let Err(e) = node.swap.check_invariants() {
        panic!(
            "{} after {after}: invariant broken: {e}\n{:?}\nreproduce: PAIR_SEED={seed} cargo test -p protocol --test pair -- --nocapture",
            node.id, node.swap
        );
    }
}

/// The ownership rule of `protocol::record`, implemented separately here:
/// a robot owns `goal`, except that a prepared robot owns `take` if its
/// decider's record holds the commit of that exchange and of that preparation (nonce).
fn resolve(own: &DurableRecord, decider: &DurableRecord) -> GoalId {
    match own.prepared {
        Some(p) if decider.committed.is_some_and(|c| c.txn == p.txn && c.nonce == p.nonce) => p.take,
        _ => own.goal,
    }
}

fn is_permutation(owned: [GoalId; 2]) -> bool {
    owned == [G0, G1] || owned == [G1, G0]
}

/// Whether the two robots with these records, each resolved against the
/// other's, own the two goals between them.
fn resolved_is_permutation(a: &DurableRecord, b: &DurableRecord) -> bool {
    is_permutation([resolve(a, b), resolve(b, a)])
}

#[test]
fn pair_many_seeds_keep_ownership_a_permutation_and_settle() {
    let mut total = Stats::default();
    for seed in common::seeds("PAIR", 2000) {
        let stats = Pair::run(seed);
        if std::env::var("PAIR_SEED").is_ok() {
            println!("seed {seed}: {stats:?}");
        }
        total.steps += stats.steps;
        total.frames_sent += stats.frames_sent;
        total.frames_lost += stats.frames_lost;
        total.frames_duplicated += stats.frames_duplicated;
        total.reboots += stats.reboots;
        total.commits_decided += stats.commits_decided;
        total.commits_applied += stats.commits_applied;
        total.aborts += stats.aborts;
        total.crossed += stats.crossed;
        total.max_liveness_ms = total.max_liveness_ms.max(stats.max_liveness_ms);
    }
    println!("all seeds: {total:?}");
    if std::env::var("PAIR_SEED").is_err() {
        // The run must actually exercise what it claims to test.
        assert!(total.commits_decided > 100, "too few commits: {total:?}");
        assert!(total.commits_applied > 100, "too few applied: {total:?}");
        assert!(total.reboots > 100, "too few reboots: {total:?}");
        assert!(total.frames_lost > 1000 && total.frames_duplicated > 1000, "{total:?}");
        assert!(total.crossed > 0, "no crossed proposals: {total:?}");
    }
}

#[test]
fn pair_is_deterministic_per_seed() {
    assert_eq!(Pair::run(42), Pair::run(42));
}

#[test]
fn pair_fault_free_exchange_commits() {
    let mut pair = Pair::new(7);
    pair.faults = Faults {
        propose: 0.0,
        ..Faults::HEALED
    };
    let view = View {
        position_m: pair.nodes[0].position_m,
        goals: &GOALS,
    };
    let now = pair.now;
    pair.nodes[0].swap.propose(now, IDS[1], &view).unwrap();
    for _ in 0..200 {
        pair.step();
    }
    assert!(pair.quiescent());
    assert_eq!([pair.nodes[0].flash.goal, pair.nodes[1].flash.goal], [G0, G1]);
    assert_eq!((pair.stats.commits_decided, pair.stats.commits_applied), (1, 1));
}

/// The checker must be able to fail: ownership states that are not a
/// permutation are reported as such.
#[test]
fn checker_rejects_broken_ownership() {
    let txn = protocol::wire::TxnId {
        proposer: IDS[0],
        seq: 0,
    };
    let decider = DurableRecord {
        goal: G0,
        committed: Some(protocol::record::Committed {
            txn,
            participant: IDS[1],
            gave: G1,
            nonce: 0,
        }),
        ..DurableRecord::new(G0)
    };
    // Participant that forgot it was prepared: both own G0.
    let forgot = DurableRecord::new(G0);
    assert!(!resolved_is_permutation(&decider, &forgot));
    // Participant prepared in the committed exchange: it owns G1, a permutation.
    let prepared = DurableRecord {
        prepared: Some(protocol::record::Prepared {
            txn,
            decider: IDS[0],
            take: G1,
            nonce: 0,
        }),
        ..DurableRecord::new(G0)
    };
    assert!(resolved_is_permutation(&decider, &prepared));
    // The same participant before the decider commits: it keeps G0, the decider G1.
    let undecided = DurableRecord {
        committed: None,
        goal: G1,
        ..decider
    };
    assert!(resolved_is_permutation(&undecided, &prepared));
    let both_g1 = DurableRecord {
        goal: G1,
        ..DurableRecord::new(G1)
    };
    assert!(!resolved_is_permutation(&both_g1, &both_g1));
}
