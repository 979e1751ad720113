//! Three robots running the real `Swap` behind `protocol::auth` over a lossy,
//! duplicating, reordering radio, with reboots, and an adversary who has the
//! radio but not the key. Seeded, in the manner of `pair.rs`.
//!
//! The adversary hears every frame and, at every step, may:
//! * **random**: inject random bytes under a member's link address;
//! * **tamper**: flip bits of a real frame it heard;
//! * **replay**: send again a real frame it heard, old ones included (frames
//!   of a member from before that member's, or the receiver's, reboots);
//! * **spoof**: rewrite the sender of a real frame (header and link address);
//! * **forge**: build an envelope around a plaintext `Decision { commit }` of
//!   a transaction it saw, with a counter far ahead and a made-up tag;
//! * **plaintext**: send a bare wire frame (a commit) with a valid CRC;
//! * **foreign**: seal frames properly, but under its own key and swarm id.
//!
//! Required: no frame of the adversary is ever accepted, except a replay of a
//! real frame the radio had lost, which is not a success (it delivers what a
//! member sent, once, in order); no receiver ever accepts one (sender,
//! counter) twice, across reboots; ownership from the durable records stays a
//! permutation at every step.
//!
//! `ADV_SEED=7 cargo test -p protocol --release --test adversary -- --nocapture`
//! reproduces one run; `ADV_SEEDS=N` runs seeds 1..=N (default 1000).

mod common;

use common::Rng;
use protocol::auth::{AuthCounters, HEADER_LEN, MAX_SEALED, OVERHEAD, Opener, Sealer, SealerRecord};
use protocol::record::DurableRecord;
use protocol::swap::{Event, GoalPositions, Swap, SwapConfig, View};
use protocol::wire::{self, Header, MAX_FRAME, Message};
use protocol::{Duration, GoalId, Instant, RobotId};
use std::collections::{BTreeMap, HashSet};

const SWARM: u16 = 0x0B0B;
/// The swarm's test key. Real keys come from configuration.
const KEY: [u8; 32] = [0x3C; 32];
const IDS: [RobotId; 3] = [RobotId(1), RobotId(2), RobotId(3)];
const CONFIG: SwapConfig = SwapConfig {
    exponent_n: 2,
    retransmit: Duration::from_millis(50),
    propose_attempts: 4,
    query_interval: Duration::from_millis(200),
    seq_block: 1 << 16,
};
/// Windows per robot, fewer than its peers.
const WINDOWS: usize = 1;
const RUN_MS: u64 = 8_000;
const STEP_MS: u64 = 5;

/// Goals on a circle; a robot stands opposite its goal, so swaps always help
/// and the adversary always has exchanges to interfere with.
struct Circle;

impl Circle {
    fn at(goal: GoalId) -> Option<[f32; 2]> {
        (goal.index() < 3).then(|| {
            let a = std::f32::consts::TAU * goal.index() as f32 / 3.0;
            [a.cos(), a.sin()]
        })
    }
}

impl GoalPositions for Circle {
    fn goal_position_m(&self, goal: GoalId) -> Option<[f32; 2]> {
        Circle::at(goal)
    }
}

struct Flash {
    swap: DurableRecord,
    sealer: SealerRecord,
}

struct Node {
    id: RobotId,
    swap: Swap,
    sealer: Sealer,
    /// One window for two peers: every change of partner gives up a
    /// window, through a rotation when it holds a floor (auth's "A bounded
    /// table of peers"), under the same adversary.
    opener: Opener<WINDOWS>,
    flash: Flash,
}

impl Node {
    /// Boots from `flash` with `entropy`, the boot's fresh randomness.
    fn boot(id: RobotId, flash: Flash, now: Instant, entropy: u64) -> Self {
        Node {
            id,
            swap: Swap::new(id, CONFIG, flash.swap, now),
            sealer: Sealer::new(SWARM, id, &KEY, flash.sealer, entropy),
            // Replay windows live in RAM: a reboot's new salt keeps old frames out.
            opener: Opener::new(SWARM, id, &KEY, 4),
            flash,
        }
    }

    fn view(&self) -> View<'static> {
        let [x, y] = Circle::at(self.swap.owned_goal()).unwrap_or([0.0, 0.0]);
        View {
            position_m: [-x, -y],
            goals: &Circle,
        }
    }
}

struct Packet {
    at: Instant,
    link_from: RobotId,
    to: RobotId,
    bytes: Vec<u8>,
    /// Sent by the adversary (of this kind).
    attack: Option<Attack>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Attack {
    Random,
    Tamper,
    Replay,
    Spoof,
    Forge,
    Plaintext,
    Foreign,
}

#[derive(Default, Debug)]
struct Tally {
    attempts: BTreeMap<Attack, u64>,
    /// Adversary frames accepted that were neither a lost real frame nor new.
    successes: u64,
    /// Replays of real frames the radio had lost, accepted once (not a success).
    late_deliveries: u64,
    genuine_accepted: u64,
    notices_accepted: u64,
    /// Frames refused for want of a window (each followed by a rotation).
    table_full: u64,
    commits: u64,
    reboots: u64,
    rejections: AuthCounters,
}

struct World {
    seed: u64,
    rng: Rng,
    now: Instant,
    nodes: Vec<Node>,
    air: Vec<Packet>,
    /// Every real frame ever sent, as the adversary heard it: (link from, to, bytes).
    heard: Vec<(RobotId, RobotId, Vec<u8>)>,
    /// Every frame a member sealed.
    genuine: HashSet<Vec<u8>>,
    /// Per receiver: (sender, counter) accepted, over all boots.
    accepted: Vec<HashSet<(RobotId, u32)>>,
    foreign: Sealer,
    tally: Tally,
}

impl World {
    fn new(seed: u64) -> Self {
        let nodes = (0..3)
            .map(|i| {
                let flash = Flash {
                    swap: DurableRecord::new(GoalId(i as u16)),
                    sealer: SealerRecord::FRESH,
                };
                Node::boot(IDS[i], flash, Instant::ZERO, seed ^ (i as u64) << 48)
            })
            .collect();
        // The adversary's own key and swarm: it can seal, just not as us.
        let mut foreign = Sealer::new(SWARM ^ 1, IDS[0], &[0xAD; 32], SealerRecord::FRESH, 0xAD);
        if let Some((token, _)) = foreign.poll_persist() {
            foreign.handle_persisted(token);
        }
        World {
            seed,
            rng: Rng::new(seed),
            now: Instant::ZERO,
            nodes,
            air: Vec::new(),
            heard: Vec::new(),
            genuine: HashSet::new(),
            accepted: vec![HashSet::new(); 3],
            foreign,
            tally: Tally::default(),
        }
    }

    fn step(&mut self) {
        self.now += Duration::from_millis(STEP_MS);
        self.deliver();
        for i in 0..3 {
            let now = self.now;
            self.nodes[i].swap.handle_timeout(now);
            if self.nodes[i].swap.is_idle() && self.rng.chance(0.05) {
                let peer = IDS[(i + 1 + self.rng.below(2) as usize) % 3];
                let view = self.nodes[i].view();
                let _ = self.nodes[i].swap.propose(now, peer, &view);
            }
            if self.rng.chance(0.003) {
                self.reboot(i);
            }
            self.drain(i);
        }
        self.attack();
        self.check_ownership();
    }

    fn reboot(&mut self, i: usize) {
        let node = &self.nodes[i];
        let flash = Flash {
            swap: node.flash.swap,
            sealer: node.flash.sealer,
        };
        self.tally.reboots += 1;
        let entropy = self.seed ^ (i as u64) << 48 ^ self.tally.reboots.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        self.nodes[i] = Node::boot(node.id, flash, self.now, entropy);
    }

    /// Persist (sometimes late), then seal and send what `Swap` releases.
    fn drain(&mut self, i: usize) {
        let now = self.now;
        let slow = self.rng.chance(0.2);
        let node = &mut self.nodes[i];
        if !slow {
            if let Some((token, record)) = node.swap.poll_persist() {
                node.flash.swap = record;
                node.swap.handle_persisted(token);
            }
            if let Some((token, record)) = node.sealer.poll_persist() {
                node.flash.sealer = record;
                node.sealer.handle_persisted(token);
            }
        }
        let mut plain = [0u8; MAX_FRAME];
        let mut sealed = [0u8; MAX_SEALED];
        let mut out = Vec::new();
        while node.sealer.is_ready() {
            let Some(peer) = node.opener.take_notice(now) else {
                break;
            };
            // A notice: the peer's frame was refused; it learns our salt.
            if let Ok(n) = node.sealer.seal_notice(peer, node.opener.peer_salt(peer), &mut sealed) {
                out.push((peer, sealed[..n].to_vec()));
            }
        }
        while node.sealer.is_ready() {
            let Some((to, len)) = node.swap.poll_transmit(now, &mut plain) else {
                break;
            };
            // A frame the sealer refuses is lost; Swap retransmits.
            if let Ok(n) = node
                .sealer
                .seal(to, node.opener.peer_salt(to), &plain[..len], &mut sealed)
            {
                out.push((to, sealed[..n].to_vec()));
            }
        }
        while let Some(event) = node.swap.poll_event() {
            if matches!(event, Event::Committed { .. }) {
                self.tally.commits += 1;
            }
        }
        let from = node.id;
        for (to, bytes) in out {
            self.genuine.insert(bytes.clone());
            self.heard.push((from, to, bytes.clone()));
            if self.rng.chance(0.2) {
                continue; // lost
            }
            let copies = if self.rng.chance(0.1) { 2 } else { 1 };
            for _ in 0..copies {
                let at = self.now + Duration::from_millis(1 + self.rng.below(60));
                self.air.push(Packet {
                    at,
                    link_from: from,
                    to,
                    bytes: bytes.clone(),
                    attack: None,
                });
            }
        }
    }

    fn deliver(&mut self) {
        let now = self.now;
        let (mut due, later): (Vec<Packet>, Vec<Packet>) = self.air.drain(..).partition(|p| p.at <= now);
        self.air = later;
        due.sort_by_key(|p| p.at);
        for packet in due {
            let Some(i) = IDS.iter().position(|&id| id == packet.to) else {
                continue;
            };
            let mut out = [0u8; MAX_SEALED];
            let session = self.nodes[i].sealer.session();
            let result = self.nodes[i]
                .opener
                .open(packet.link_from, &packet.bytes, session, &mut out);
            self.tally.table_full += u64::from(result == Err(protocol::auth::OpenError::TableFull));
            if matches!(
                result,
                Err(protocol::auth::OpenError::Rewound | protocol::auth::OpenError::TableFull)
            ) {
                // The sender's counters went back, or a new peer needs a
                // window held by a floor: a new session (auth's module doc).
                self.nodes[i].sealer.rotate();
                self.nodes[i].opener.rotated();
            }
            let Ok(plain) = result else {
                // Rejected; the reason is counted by the opener.
                continue;
            };
            let plain = plain.to_vec();
            let is_genuine = self.genuine.contains(&packet.bytes);
            assert!(is_genuine, "seed {}: accepted bytes no member sealed", self.seed);
            if plain.is_empty() {
                // A notice: it carries nothing for Swap, and a replayed one
                // only makes the receiver learn a salt again
                // (auth's module doc), so it is outside the at-most-once rule.
                self.tally.notices_accepted += 1;
                continue;
            }
            let counter = u32::from_le_bytes(packet.bytes[HEADER_LEN - 4..HEADER_LEN].try_into().unwrap());
            let first = self.accepted[i].insert((packet.link_from, counter));
            assert!(
                first,
                "seed {}: robot {} accepted ({}, {counter}) twice",
                self.seed, packet.to.0, packet.link_from.0
            );
            match packet.attack {
                None => self.tally.genuine_accepted += 1,
                // A real frame, accepted for the first time: the radio had
                // lost it, and the adversary delivered it late, once, in order.
                Some(_) if is_genuine => self.tally.late_deliveries += 1,
                Some(kind) => {
                    self.tally.successes += 1;
                    panic!("seed {}: {kind:?} frame accepted by robot {}", self.seed, packet.to.0);
                }
            }
            let view = self.nodes[i].view();
            let handled = self.nodes[i].swap.handle(now, packet.link_from, &plain, &view);
            assert!(handled.is_ok(), "seed {}: {handled:?}", self.seed);
        }
    }

    fn attack(&mut self) {
        if !self.rng.chance(0.5) || self.heard.is_empty() {
            return;
        }
        let kinds = [
            Attack::Random,
            Attack::Tamper,
            Attack::Replay,
            Attack::Spoof,
            Attack::Forge,
            Attack::Plaintext,
            Attack::Foreign,
        ];
        let kind = kinds[self.rng.below(kinds.len() as u64) as usize];
        let (from, to, real) = self.heard[self.rng.below(self.heard.len() as u64) as usize].clone();
        let member = IDS[self.rng.below(3) as usize];
        let (link_from, to, bytes) = match kind {
            Attack::Random => {
                let len = self.rng.below(MAX_FRAME as u64 + 1) as usize;
                let mut bytes: Vec<u8> = (0..len).map(|_| self.rng.next_u64() as u8).collect();
                if let Some(first) = bytes.first_mut()
                    && self.rng.chance(0.5)
                {
                    *first = protocol::auth::AUTH_VERSION;
                }
                (member, IDS[self.rng.below(3) as usize], bytes)
            }
            Attack::Tamper => {
                let mut bytes = real.clone();
                while bytes == real {
                    for _ in 0..1 + self.rng.below(3) {
                        let bit = self.rng.below(bytes.len() as u64 * 8) as usize;
                        bytes[bit / 8] ^= 1 << (bit % 8);
                    }
                }
                (from, to, bytes)
            }
            Attack::Replay => (from, to, real),
            Attack::Spoof => {
                let mut bytes = real;
                // Another member, or a robot outside the swarm.
                let spoofed = if self.rng.chance(0.3) {
                    RobotId(9)
                } else {
                    IDS.iter().copied().find(|&id| id != from && id != to).unwrap_or(member)
                };
                bytes[3..5].copy_from_slice(&spoofed.0.to_le_bytes());
                (spoofed, to, bytes)
            }
            Attack::Forge => {
                // A commit of some exchange it heard about, dressed as an envelope.
                let txn = protocol::wire::TxnId {
                    proposer: from,
                    seq: self.rng.below(4) as u32,
                };
                // Nonces are small (a robot's sequence counter); reuse seq for one.
                let msg = Message::Decision {
                    txn,
                    commit: true,
                    nonce: txn.seq,
                };
                let mut plain = [0u8; MAX_FRAME];
                let n = wire::encode(&Header { from, to }, &msg, &mut plain).unwrap();
                let mut bytes = real[..HEADER_LEN].to_vec();
                let counter =
                    u32::from_le_bytes(bytes[7..11].try_into().unwrap()).wrapping_add(1 + self.rng.below(1000) as u32);
                bytes[7..11].copy_from_slice(&counter.to_le_bytes());
                bytes.extend_from_slice(&plain[..n]);
                bytes.extend((0..16).map(|_| self.rng.next_u64() as u8));
                assert!(bytes.len() >= OVERHEAD);
                (from, to, bytes)
            }
            Attack::Plaintext => {
                let txn = protocol::wire::TxnId { proposer: from, seq: 0 };
                let mut plain = [0u8; MAX_FRAME];
                let msg = Message::Decision {
                    txn,
                    commit: true,
                    nonce: 0,
                };
                let n = wire::encode(&Header { from, to }, &msg, &mut plain).unwrap();
                (from, to, plain[..n].to_vec())
            }
            Attack::Foreign => {
                let mut sealed = [0u8; MAX_SEALED];
                if let Some((token, _)) = self.foreign.poll_persist() {
                    self.foreign.handle_persisted(token);
                }
                let n = self
                    .foreign
                    .seal(to, 0, &real[HEADER_LEN..real.len() - 16], &mut sealed)
                    .unwrap_or(0);
                (from, to, sealed[..n].to_vec())
            }
        };
        *self.tally.attempts.entry(kind).or_default() += 1;
        let at = self.now + Duration::from_millis(1 + self.rng.below(30));
        self.air.push(Packet {
            at,
            link_from,
            to,
            bytes,
            attack: Some(kind),
        });
    }

    /// Ownership from the durable records alone, as in pair.rs.
    fn check_ownership(&self) {
        let records: Vec<&DurableRecord> = self.nodes.iter().map(|n| &n.flash.swap).collect();
        let mut owned: Vec<u16> = records
            .iter()
            .map(|own| match own.prepared {
                Some(p) => {
                    let decider = records.get(usize::from(p.decider.0).wrapping_sub(1));
                    if decider.is_some_and(|d| d.committed.is_some_and(|c| c.txn == p.txn)) {
                        p.take.0
                    } else {
                        own.goal.0
                    }
                }
                None => own.goal.0,
            })
            .collect();
        owned.sort();
        assert_eq!(owned, [0, 1, 2], "seed {}: ownership {records:?}", self.seed);
    }

    fn run(seed: u64) -> Tally {
        let mut world = World::new(seed);
        while world.now < Instant::from_millis(RUN_MS) {
            world.step();
        }
        let mut tally = world.tally;
        for node in &world.nodes {
            add_counters(&mut tally.rejections, node.opener.counters());
        }
        tally
    }
}

/// Adds one opener's outcome counters to a total.
fn add_counters(r: &mut AuthCounters, c: &AuthCounters) {
    r.accepted += c.accepted;
    r.malformed += c.malformed;
    r.wrong_swarm += c.wrong_swarm;
    r.not_for_me += c.not_for_me;
    r.sender_mismatch += c.sender_mismatch;
    r.unknown_sender += c.unknown_sender;
    r.not_ready += c.not_ready;
    r.bad_tag += c.bad_tag;
    r.replayed += c.replayed;
    r.buffer_too_small += c.buffer_too_small;
    r.notices_sent += c.notices_sent;
}

#[test]
fn adversary_without_the_key_never_succeeds() {
    let mut total = Tally::default();
    for seed in common::seeds("ADV", 1000) {
        let t = World::run(seed);
        for (kind, n) in t.attempts {
            *total.attempts.entry(kind).or_default() += n;
        }
        total.successes += t.successes;
        total.late_deliveries += t.late_deliveries;
        total.genuine_accepted += t.genuine_accepted;
        total.notices_accepted += t.notices_accepted;
        total.table_full += t.table_full;
        total.commits += t.commits;
        total.reboots += t.reboots;
        add_counters(&mut total.rejections, &t.rejections);
    }
    let attempts: u64 = total.attempts.values().sum();
    println!("adversary attempts by kind: {:?} (total {attempts})", total.attempts);
    println!(
        "successes: {}; lost real frames it delivered late (once, in order): {}",
        total.successes, total.late_deliveries
    );
    println!(
        "genuine frames accepted: {}, notices accepted: {}, commits: {}, reboots: {}, refused for want of a window (then rotated): {}",
        total.genuine_accepted, total.notices_accepted, total.commits, total.reboots, total.table_full
    );
    println!(
        "receiver outcomes (each robot's last boot only): {:?}",
        total.rejections
    );
    assert_eq!(total.successes, 0);
    if std::env::var("ADV_SEED").is_err() {
        assert!(total.commits > 50, "too few commits: {}", total.commits);
        assert!(total.reboots > 20, "too few reboots: {}", total.reboots);
        assert!(total.table_full > 50, "windows were rarely full: {}", total.table_full);
        for (kind, n) in &total.attempts {
            assert!(*n > 100, "{kind:?}: only {n} attempts");
        }
    }
}
