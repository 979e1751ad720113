//! Exhaustive model checking of the real [`Swap`] with stateright, in the
//! manner of stateright's two-phase-commit example: every robot is an actor
//! that runs the very state machine the firmware runs, with power failures
//! and durable storage, over a lossy radio.
//!
//! # The adapter
//!
//! The actor is a host, and does exactly what `Swap`'s call order asks, with
//! each step the host takes that a power loss could interrupt as its own
//! model action:
//!
//! * **Deliver** a frame (`Swap::handle`), **Tick** (advance the robot's clock
//!   to `poll_timeout` and `handle_timeout`), **Propose** to a peer (the
//!   command, while idle and under a budget of transaction ids);
//! * after each: drain `poll_persist` into a *pending* write, drain
//!   `poll_transmit` (nothing leaves while a write is pending) and `poll_event`;
//! * **Flash**: the pending write reaches storage (`Out::save`) and is
//!   acknowledged (`handle_persisted`); frames may arrive meanwhile;
//! * **Radio**: the frames released by that acknowledgement are sent. While
//!   they wait, the robot takes no other input, as on a host that sends right
//!   after the flash write returns; a power loss may still land in between;
//! * **Reboot**: power loss and boot in one step. The durable store is the
//!   encoded record of the last acknowledged write and nothing else; the
//!   robot boots with `Swap::new(me, config, decoded record, 0)` (a clock at
//!   zero, as an MCU's). A robot that stays down for a while is the same as
//!   one that reboots at once and then takes no step for a while, so a
//!   separate "down" state (stateright's own crashes) would only add states.
//!
//! # Time
//!
//! The network has no clock: any frame may be delivered at any later step,
//! which covers every delay. Time only orders a robot's own timers, so each
//! robot has a clock of its own that a Tick moves to its next deadline; a
//! bound on the clock per boot (`ModelCfg::clock_max_ms`) keeps the state
//! space finite (a bounded number of retransmissions and queries per boot).
//!
//! # Radio
//!
//! * [`Radio::Authenticated`]: what `protocol::auth` gives: a receiver takes a
//!   sender's frames only in the order sent, each at most once, across
//!   reboots; any frame may be lost (stateright's ordered, lossy network).
//! * [`Radio::Plaintext`]: frames are duplicated and reordered without bound
//!   (stateright's unordered duplicating network). Before outcomes were bound
//!   to a preparation's nonce, the real `Swap` gave one goal to two robots
//!   here after one reboot (a late Propose prepared a finished exchange
//!   again, and a late commit Decision was applied again);
//!   `model_plaintext_radio_with_reboot` now checks that it holds.
//!
//! # Geometry
//!
//! σ (eq. 32) needs positions. A robot stands at the point opposite its
//! durably owned goal on a circle of goals, so every exchange helps (σ = 1
//! for every pair, in both directions): the checker may swap any pair back
//! and forth, which is the most exchanges, and so the most chances for two
//! of them to interfere. Aborts still happen: busy peers, crossed proposals,
//! lost answers, reboots.
//!
//! # Properties
//!
//! * always: ownership from the durable records alone is a permutation (the
//!   rule of `protocol::record`, implemented here separately);
//! * always: a running robot's `owned_goal` is its durable goal;
//! * always: every robot's `Swap::check_invariants` holds;
//! * sometimes: an exchange commits (a durable goal changed);
//! * sometimes: an exchange aborts (an `Event::Aborted`).
//!
//! Mutants (cargo features of `protocol`, see its Cargo.toml) must each be
//! caught: `cargo test -p protocol --release --features mutant-... --test model`.

use protocol::record::DurableRecord;
use protocol::record::RECORD_MAX;
use protocol::swap::{Event, GoalPositions, Swap, SwapConfig, View};
use protocol::wire::{self, MAX_FRAME};
use protocol::{GoalId, Instant, RobotId};
use stateright::actor::{Actor, ActorModel, ActorModelState, Id, LossyNetwork, Network, Out, model_timeout};
use stateright::{Checker, Expectation, HasDiscoveries, Model};
use std::borrow::Cow;
use std::fmt;
use std::hash::{Hash, Hasher};
use std::time::Instant as WallClock;

/// Timers of one retransmission or query interval apart; small numbers keep
/// the clock's range, and so the state space, small.
// The timers follow measured round trips (`protocol::rtt`), never below
// `rtt::MIN_RTO` (10 ms): the intervals and the clock bound are that floor, so
// that a boot still fires its retransmission and query timers (a 1 ms clock
// bound under a 10 ms floor would silently explore no timeout at all).
const CONFIG: SwapConfig = SwapConfig {
    exponent_n: 2,
    retransmit: protocol::rtt::MIN_RTO,
    // The network duplicates every frame, which already delivers any number
    // of copies of a Propose; one copy, then give up at the next deadline.
    propose_attempts: 1,
    query_interval: protocol::rtt::MIN_RTO,
    // Two numbers per reservation: within the seq budget a robot both
    // proposes under a durable reservation (no write) and reserves anew, and
    // a reboot skips what is left of a block.
    seq_block: 2,
};

/// One model configuration.
#[derive(Clone, Copy, Debug)]
struct ModelCfg {
    robots: usize,
    /// Proposals robot i+1 may make (counted by the model, across reboots;
    /// `seq_reserved` also covers preparations, as their nonces).
    seq_budget: [u32; 3],
    /// The radio between robots.
    radio: Radio,
    /// Crashes over the whole run (each followed by a recovery, or not).
    crashes: u8,
    /// A Tick never moves a robot's clock past this, per boot.
    clock_max_ms: u64,
    /// Sending the frames a write released is a step of its own, so a crash
    /// can land between the acknowledgement and the send.
    radio_step: bool,
}

/// What the link between two robots does to frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Radio {
    /// The authenticated link of `protocol::auth`: a receiver accepts a
    /// sender's frames only in the order they were sent, each at most once,
    /// across reboots of either end; any frame may be lost. stateright's
    /// ordered network with loss.
    Authenticated,
    /// The plaintext link: frames are duplicated, delayed without bound and
    /// reordered. stateright's unordered duplicating network.
    Plaintext,
}

/// A radio name that is neither `authenticated` nor `plaintext`.
#[derive(Debug)]
struct UnknownRadio(String);

impl std::fmt::Display for UnknownRadio {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "unknown radio {}", self.0)
    }
}

impl std::error::Error for UnknownRadio {}

impl std::str::FromStr for Radio {
    type Err = UnknownRadio;
    fn from_str(s: &str) -> Result<Self, UnknownRadio> {
        match s {
            "authenticated" => Ok(Radio::Authenticated),
            "plaintext" => Ok(Radio::Plaintext),
            _ => Err(UnknownRadio(s.to_string())),
        }
    }
}

fn robot_id(id: Id) -> RobotId {
    RobotId(usize::from(id) as u16 + 1)
}

fn actor_id(robot: RobotId) -> Id {
    Id::from(usize::from(robot.0) - 1)
}

/// Goals on the unit circle, goal i at angle 2πi/n.
#[derive(Clone, Copy, Debug)]
struct Circle {
    n: usize,
}

impl Circle {
    fn at(&self, goal: GoalId) -> Option<[f32; 2]> {
        let i = goal.index();
        (i < self.n).then(|| {
            let a = std::f32::consts::TAU * i as f32 / self.n as f32;
            [a.cos(), a.sin()]
        })
    }

    /// Where the robot owning `goal` stands: the opposite point, so that any
    /// exchange helps.
    fn stand(&self, goal: GoalId) -> [f32; 2] {
        let [x, y] = self.at(goal).unwrap_or([0.0, 0.0]);
        [-x, -y]
    }
}

impl GoalPositions for Circle {
    fn goal_position_m(&self, goal: GoalId) -> Option<[f32; 2]> {
        self.at(goal)
    }
}

/// A frame on the model's network. Debug decodes it, for readable traces.
#[derive(Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
struct Frame(Vec<u8>);

impl fmt::Debug for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match wire::decode(&self.0) {
            Ok((_, msg)) => write!(f, "{msg:?}"),
            Err(e) => write!(f, "undecodable {e:?}"),
        }
    }
}

/// The durable store: the encoded record of the last acknowledged write, and
/// the model's own count of boots (bookkeeping of the checker, never seen by
/// `Swap`).
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
struct Flash {
    record: Vec<u8>,
    boots: u8,
}

impl Flash {
    fn new(record: &DurableRecord, boots: u8) -> Self {
        let mut buf = [0u8; RECORD_MAX];
        let len = record.encode(&mut buf).expect("a record always fits RECORD_MAX");
        Flash {
            record: buf[..len].to_vec(),
            boots,
        }
    }

    fn record(&self) -> DurableRecord {
        DurableRecord::decode(&self.record).expect("storage holds only whole records")
    }
}

/// Volatile state of one robot's host.
#[derive(Clone)]
struct Host {
    swap: Swap,
    now: Instant,
    /// Handed out by `poll_persist`, not yet in flash.
    pending: Option<(u32, DurableRecord)>,
    /// Flash acknowledged a write; its frames wait for the Radio step.
    radio_due: bool,
    /// The host's copy of the last acknowledged write, the same record as
    /// the robot's `Flash` (checked as a property): what a reboot keeps.
    durable: DurableRecord,
    boots: u8,
    saw_abort: bool,
    /// Proposals made this run (model bookkeeping, never seen by `Swap`), and
    /// those whose id a durable reservation covers: a reboot keeps only the latter,
    /// as an unpersisted proposal's id is used again.
    proposals: u32,
    durable_proposals: u32,
    /// 64-bit digest of [`Host::fingerprint`], refreshed at the end of every
    /// step (stateright itself tells states apart by 64-bit fingerprints).
    digest: u64,
}

impl Host {
    /// `Swap` has no `Hash`; its Debug output is complete (derived), and
    /// deterministic. The diagnostic counters are left out: `Swap` only ever
    /// increments them and never reads them, so two states that differ only
    /// there behave alike, and keeping them would make every duplicate
    /// delivery a new state.
    fn fingerprint(&self) -> String {
        // (The digest itself is left out: it is what is being computed.)
        let mut swap = format!("{:?}", self.swap);
        if let Some(at) = swap.find(", counters: Counters {") {
            let end = swap[at..].find('}').map_or(swap.len(), |e| at + e + 1);
            swap.replace_range(at..end, "");
        }
        format!(
            "{swap} now={:?} pending={:?} radio={} durable={:?} boots={} aborted={} proposals={}/{}",
            self.now,
            self.pending,
            self.radio_due,
            self.durable,
            self.boots,
            self.saw_abort,
            self.proposals,
            self.durable_proposals
        )
    }
}

impl PartialEq for Host {
    fn eq(&self, other: &Self) -> bool {
        self.digest == other.digest
    }
}

impl Hash for Host {
    fn hash<H: Hasher>(&self, state: &mut H) {
        self.digest.hash(state);
    }
}

impl fmt::Debug for Host {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.fingerprint())
    }
}

#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
enum Step {
    /// The pending write reaches flash.
    Flash,
    /// Frames released by the last write leave.
    Radio,
    /// The clock moves to the next deadline.
    Tick,
    /// Propose an exchange to this robot.
    Propose(RobotId),
    /// Power loss and boot, in one step: everything but flash is lost, and
    /// the robot boots from its last acknowledged write.
    Reboot,
}

#[derive(Clone)]
struct Robot {
    me: RobotId,
    goal: GoalId,
    peers: Vec<RobotId>,
    circle: Circle,
    cfg: ModelCfg,
}

impl Robot {
    fn with_view<R>(&self, swap: &Swap, f: impl FnOnce(&View) -> R) -> R {
        let view = View {
            position_m: self.circle.stand(swap.owned_goal()),
            goals: &self.circle,
        };
        f(&view)
    }

    /// The host's loop after every input: persist, then send, then events,
    /// then re-arm what may happen next.
    fn settle(&self, host: &mut Host, o: &mut Out<Self>) {
        if let Some(handed_out) = host.swap.poll_persist() {
            // A newer record supersedes one not yet written (coalescing).
            host.pending = Some(handed_out);
        }
        if !host.radio_due {
            self.transmit(host, o);
        }
        while let Some(event) = host.swap.poll_event() {
            match event {
                Event::Committed { .. } => {}
                Event::Aborted { .. } => host.saw_abort = true,
            }
        }
        self.arm(host, o);
        let mut hasher = std::hash::DefaultHasher::new();
        host.fingerprint().hash(&mut hasher);
        host.digest = hasher.finish();
    }

    /// Boots from `record` alone: a fresh `Swap`, a clock at zero.
    fn boot(&self, record: DurableRecord, boots: u8, proposals: u32, o: &mut Out<Self>) -> Host {
        o.save(Flash::new(&record, boots));
        let swap = Swap::new(self.me, CONFIG, record, Instant::ZERO);
        // Proposals count against the budget; a robot whose transaction
        // counter went back (the `mutant-volatile-seq`) gets them back, as
        // its own ids would let it. A no-op for the real `Swap`, whose durable
        // `seq_reserved` covers every durable proposal (and preparation).
        let proposals = proposals.min(swap.record().seq_reserved);
        let mut host = Host {
            swap,
            now: Instant::ZERO,
            pending: None,
            radio_due: false,
            durable: record,
            boots,
            saw_abort: false,
            proposals,
            durable_proposals: proposals,
            digest: 0,
        };
        self.settle(&mut host, o);
        host
    }

    fn transmit(&self, host: &mut Host, o: &mut Out<Self>) {
        let mut buf = [0u8; MAX_FRAME];
        let mut sent = 0;
        while let Some((to, len)) = host.swap.poll_transmit(host.now, &mut buf) {
            o.send(actor_id(to), Frame(buf[..len].to_vec()));
            sent += 1;
            assert!(sent < 16, "poll_transmit must run dry");
        }
    }

    fn arm(&self, host: &Host, o: &mut Out<Self>) {
        let mut set = |step: Step, on: bool| {
            if on {
                o.set_timer(step, model_timeout());
            } else {
                o.cancel_timer(step);
            }
        };
        // Within the crash budget (`model`'s boundary), power may fail at any step.
        set(Step::Reboot, usize::from(host.boots) < usize::from(self.cfg.crashes));
        set(Step::Flash, host.pending.is_some());
        set(Step::Radio, host.radio_due);
        let free = !host.radio_due;
        let deadline = host.swap.poll_timeout();
        let clock_max = Instant::from_millis(self.cfg.clock_max_ms);
        set(Step::Tick, free && deadline.is_some_and(|at| at <= clock_max));
        let budget = self
            .cfg
            .seq_budget
            .get(usize::from(self.me.0) - 1)
            .copied()
            .unwrap_or(0);
        let may_propose = free && host.swap.is_idle() && host.proposals < budget;
        for &peer in &self.peers {
            set(Step::Propose(peer), may_propose);
        }
    }
}

impl Actor for Robot {
    type Msg = Frame;
    type State = Host;
    type Timer = Step;
    type Random = ();
    type Storage = Flash;

    fn on_start(&self, _id: Id, storage: &Option<Flash>, o: &mut Out<Self>) -> Host {
        // stateright's own crashes are not used (see `Step::Reboot`), so this
        // is the first boot; a storage from elsewhere would be booted from.
        let (record, boots) = match storage {
            Some(flash) => (flash.record(), flash.boots.saturating_add(1)),
            None => (DurableRecord::new(self.goal), 0),
        };
        self.boot(record, boots, 0, o)
    }

    fn on_msg(&self, _id: Id, state: &mut Cow<Host>, src: Id, msg: Frame, o: &mut Out<Self>) {
        if state.radio_due {
            // The host is busy sending; the frame stays in the network.
            return;
        }
        let host = state.to_mut();
        let now = host.now;
        let result = self.with_view(&host.swap.clone(), |view| {
            host.swap.handle(now, robot_id(src), &msg.0, view)
        });
        // Only members send here, and only well-formed frames.
        assert!(result.is_ok(), "{result:?} for {msg:?}");
        self.settle(host, o);
    }

    fn on_timeout(&self, _id: Id, state: &mut Cow<Host>, timer: &Step, o: &mut Out<Self>) {
        let host = state.to_mut();
        match *timer {
            Step::Flash => {
                let Some((token, record)) = host.pending.take() else {
                    return;
                };
                o.save(Flash::new(&record, host.boots));
                host.durable = record;
                host.durable_proposals = host.proposals;
                host.swap.handle_persisted(token);
                // Without a Radio step the frames leave in this step, right
                // after the acknowledgement.
                host.radio_due = self.cfg.radio_step;
            }
            Step::Radio => {
                host.radio_due = false;
            }
            Step::Tick => {
                if let Some(at) = host.swap.poll_timeout() {
                    host.now = host.now.max(at);
                }
                host.swap.handle_timeout(host.now);
            }
            Step::Reboot => {
                // A write handed out but not acknowledged is lost with the rest.
                let (durable, boots) = (host.durable, host.boots.saturating_add(1));
                *host = self.boot(durable, boots, host.durable_proposals, o);
                return;
            }
            Step::Propose(peer) => {
                let now = host.now;
                // A refusal (busy, awaiting an ack) is a valid outcome too.
                let result = self.with_view(&host.swap.clone(), |view| host.swap.propose(now, peer, view));
                if let Ok(txn) = result {
                    host.proposals += 1;
                    // Under a reservation already durable, the id is as
                    // good as persisted: no write is due for it.
                    if txn.seq < host.durable.seq_reserved {
                        host.durable_proposals = host.proposals;
                    }
                }
            }
        }
        self.settle(host, o);
    }
}

type State = ActorModelState<Robot>;

/// The durable record of every robot; storage is always written at boot.
fn records(state: &State) -> Vec<DurableRecord> {
    state
        .actor_storages
        .iter()
        .map(|s| s.as_ref().expect("saved at boot").record())
        .collect()
}

/// The ownership rule of `protocol::record`, implemented separately: a robot
/// owns `goal`, except that a prepared robot owns `take` when its decider's
/// record holds the commit of that exchange *and* of that preparation (nonce).
fn owners(records: &[DurableRecord]) -> Vec<GoalId> {
    records
        .iter()
        .map(|own| match own.prepared {
            Some(p) => {
                let decider = records.get(usize::from(p.decider.0).wrapping_sub(1));
                if decider.is_some_and(|d| d.committed.is_some_and(|c| c.txn == p.txn && c.nonce == p.nonce)) {
                    p.take
                } else {
                    own.goal
                }
            }
            None => own.goal,
        })
        .collect()
}

fn is_permutation(owned: &[GoalId]) -> bool {
    let mut sorted = owned.to_vec();
    sorted.sort();
    sorted.iter().enumerate().all(|(i, g)| g.index() == i)
}

const OWNERSHIP: &str = "ownership from durable records is a permutation";
const TRACKS_DURABLE: &str = "a running robot tracks its durable goal";
const INVARIANTS: &str = "every robot keeps its state machine's invariants";
const COMMITS: &str = "an exchange commits";
const ABORTS: &str = "an exchange aborts";

fn model(cfg: ModelCfg) -> ActorModel<Robot, ModelCfg> {
    let circle = Circle { n: cfg.robots };
    let robots = (0..cfg.robots).map(|i| {
        let me = robot_id(Id::from(i));
        Robot {
            me,
            // Robot i starts on goal n-1-i: for two robots, 1 on G1 and 2 on G0.
            goal: GoalId((cfg.robots - 1 - i) as u16),
            peers: (0..cfg.robots)
                .filter(|&j| j != i)
                .map(|j| robot_id(Id::from(j)))
                .collect(),
            circle,
            cfg,
        }
    });
    let (network, lossy) = match cfg.radio {
        Radio::Authenticated => (Network::new_ordered([]), LossyNetwork::Yes),
        // Loss is a delay without end, which the unordered network has already.
        Radio::Plaintext => (Network::new_unordered_duplicating([]), LossyNetwork::No),
    };
    ActorModel::new(cfg, ())
        .actors(robots)
        .init_network(network)
        .lossy_network(lossy)
        .property(Expectation::Always, OWNERSHIP, |_, state| {
            is_permutation(&owners(&records(state)))
        })
        .property(Expectation::Always, TRACKS_DURABLE, |_, state| {
            let records = records(state);
            state
                .actor_states
                .iter()
                .zip(&records)
                .all(|(host, record)| host.swap.owned_goal() == record.goal && host.durable == *record)
        })
        .property(Expectation::Always, INVARIANTS, |_, state| {
            state
                .actor_states
                .iter()
                .all(|host| host.swap.check_invariants().is_ok())
        })
        .property(Expectation::Sometimes, COMMITS, |model, state| {
            records(state)
                .iter()
                .zip(&model.actors)
                .any(|(record, robot)| record.goal != robot.goal)
        })
        .property(Expectation::Sometimes, ABORTS, |_, state| {
            state.actor_states.iter().any(|host| host.saw_abort)
        })
        .within_boundary(|cfg, state| {
            // At most `crashes` reboots in all.
            let boots: usize = state.actor_states.iter().map(|h| usize::from(h.boots)).sum();
            boots <= usize::from(cfg.crashes)
        })
}

/// Runs the checker to completion (or to the first failure when `stop_at_failure`).
fn check(cfg: ModelCfg, stop_at_failure: bool) -> impl Checker<ActorModel<Robot, ModelCfg>> {
    let started = WallClock::now();
    let finish = if stop_at_failure {
        HasDiscoveries::AnyFailures
    } else {
        HasDiscoveries::All
    };
    // A safety net, not a bound of the search: a run that reaches it fails.
    let cap = env_or("MODEL_STATE_CAP", 20_000_000);
    let checker = model(cfg)
        .checker()
        .threads(2)
        .finish_when(finish)
        .target_state_count(cap)
        .spawn_bfs()
        .join();
    println!(
        "{cfg:?}: {} states ({} unique), max depth {}, {:.1} s",
        checker.state_count(),
        checker.unique_state_count(),
        checker.max_depth(),
        started.elapsed().as_secs_f64()
    );
    assert!(
        checker.state_count() < cap,
        "state cap {cap} reached: the search did not finish"
    );
    checker
}

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

#[cfg_attr(
    any(
        feature = "mutant-no-persist-prepared",
        feature = "mutant-volatile-seq",
        feature = "mutant-decision-ignores-txn"
    ),
    allow(dead_code)
)]
/// The configuration from the environment, for exploring other bounds:
/// MODEL_ROBOTS, MODEL_SEQ (e.g. `2,1,0`), MODEL_RADIO (`authenticated` or
/// `plaintext`), MODEL_CRASHES, MODEL_CLOCK_MS, MODEL_RADIO_STEP.
fn cfg_from_env(default: ModelCfg) -> ModelCfg {
    ModelCfg {
        robots: env_or("MODEL_ROBOTS", default.robots),
        seq_budget: std::env::var("MODEL_SEQ")
            .ok()
            .map(|v| {
                let mut budget = [0; 3];
                for (slot, n) in budget.iter_mut().zip(v.split(',')) {
                    *slot = n.parse().expect("MODEL_SEQ is like 2,1,0");
                }
                budget
            })
            .unwrap_or(default.seq_budget),
        radio: env_or("MODEL_RADIO", default.radio),
        crashes: env_or("MODEL_CRASHES", default.crashes),
        clock_max_ms: env_or("MODEL_CLOCK_MS", default.clock_max_ms),
        radio_step: env_or("MODEL_RADIO_STEP", default.radio_step),
    }
}

/// Prints a counterexample: each action, then the durable records it left.
fn print_path(name: &str, path: stateright::Path<State, <ActorModel<Robot, ModelCfg> as Model>::Action>) {
    println!("counterexample to \"{name}\":");
    for (state, action) in path.into_vec() {
        let flash: Vec<String> = records(&state)
            .iter()
            .map(|r| {
                format!(
                    "{{goal {} seq {} p {:?} c {:?}}}",
                    r.goal.0, r.seq_reserved, r.prepared, r.committed
                )
            })
            .collect();
        println!("    flash {}", flash.join(" "));
        let broken: Vec<String> = state
            .actor_states
            .iter()
            .filter_map(|host| {
                host.swap
                    .check_invariants()
                    .err()
                    .map(|e| format!("{}: {e}", host.swap.me()))
            })
            .collect();
        if !broken.is_empty() {
            println!("    broken {}", broken.join("; "));
        }
        if let Some(action) = action {
            println!("  {action:?}");
        }
    }
}

/// The configurations checked, each to completion. Bounds were chosen so the
/// whole set runs in well under a minute on two cores.
const CONFIGS: [(&str, ModelCfg); 6] = [
    ("2 robots, each proposes once, 1 crash", cfg(2, [1, 1, 0], 1)),
    ("2 robots, each proposes twice, no crash", cfg(2, [2, 2, 0], 0)),
    ("2 robots, one proposer, 2 crashes", cfg(2, [1, 0, 0], 2)),
    ("3 robots, two proposers, no crash", cfg(3, [1, 1, 0], 0)),
    ("3 robots, one proposer, 1 crash", cfg(3, [1, 0, 0], 1)),
    // Two exchanges in a row, to the same robot or to each of the others.
    ("3 robots, one proposer twice, 1 crash", cfg(3, [2, 0, 0], 1)),
];

const fn cfg(robots: usize, seq_budget: [u32; 3], crashes: u8) -> ModelCfg {
    ModelCfg {
        robots,
        seq_budget,
        radio: Radio::Authenticated,
        crashes,
        clock_max_ms: protocol::rtt::MIN_RTO.as_micros() / 1000,
        radio_step: true,
    }
}

#[cfg(not(any(
    feature = "mutant-no-persist-prepared",
    feature = "mutant-volatile-seq",
    feature = "mutant-decision-ignores-txn"
)))]
mod correct {
    use super::*;

    /// Checks `cfg`: prints the counterexample to each property that has
    /// one, then asserts that every property holds.
    fn assert_all_hold(cfg: ModelCfg) {
        let checker = check(cfg, false);
        for property in [OWNERSHIP, TRACKS_DURABLE, INVARIANTS] {
            if let Some(path) = checker.discovery(property) {
                print_path(property, path);
            }
        }
        checker.assert_properties();
    }

    /// The real `Swap` over the authenticated radio: every property holds in
    /// every configuration, and both outcomes are reachable.
    #[test]
    fn model_authenticated_radio_all_configurations() {
        for (name, cfg) in CONFIGS {
            println!("{name}:");
            assert_all_hold(cfg);
        }
    }

    /// Over a radio that duplicates and reorders without bound (plaintext
    /// frames, no per-sender order), with a participant reboot. This once
    /// had a 35-step counterexample: a late copy of a finished exchange's
    /// Propose was prepared again after the reboot lost the volatile guard,
    /// and a late copy of its commit Decision applied again, so both robots
    /// owned one goal. Outcomes now bind to the preparation's nonce, and
    /// every property holds.
    #[test]
    fn model_plaintext_radio_with_reboot() {
        let cfg = ModelCfg {
            radio: Radio::Plaintext,
            clock_max_ms: 0,
            radio_step: false,
            ..cfg(2, [1, 1, 0], 1)
        };
        assert_all_hold(cfg);
    }

    /// Explores the configuration given by MODEL_* variables (see `cfg_from_env`).
    #[test]
    #[ignore = "for exploring other bounds by hand"]
    fn model_from_env() {
        check(cfg_from_env(CONFIGS[0].1), false).assert_properties();
    }
}

/// Whichever mutant is enabled, some configuration must produce a
/// counterexample to an always-property.
#[cfg(any(
    feature = "mutant-no-persist-prepared",
    feature = "mutant-volatile-seq",
    feature = "mutant-decision-ignores-txn"
))]
#[test]
fn model_catches_mutant() {
    for (name, cfg) in CONFIGS {
        println!("{name}:");
        let checker = check(cfg, true);
        for property in [OWNERSHIP, TRACKS_DURABLE, INVARIANTS] {
            if let Some(path) = checker.discovery(property) {
                println!("MUTANT CAUGHT by \"{property}\" in \"{name}\"");
                print_path(property, path);
                return;
            }
        }
    }
    panic!("no configuration caught the mutant");
}
