//! Exhaustive model checking of the link layer (`protocol::auth`): one
//! receiver's real [`Opener`] with a table of `PEERS` windows (1 and 2),
//! one to three senders with real [`Sealer`]s, and a radio adversary that
//! delivers any frame ever sent, to its addressee, any number of times, in
//! any order, or never. What is checked is the claim of the module
//! documentation's "A bounded table of peers": a window is given up only
//! when no frame of the current session was accepted from it, and a full
//! table makes the receiver rotate its salt, so no frame counts twice.
//!
//! # Why stateright
//!
//! The swap model (tests/model.rs) already uses stateright 0.31; its BFS
//! checker gives two threads, always/sometimes properties and, above all, a
//! replayed path to every counterexample, which a hand-written BFS would
//! have to rebuild. Actors are not used: the network here is not a set of
//! messages in flight but the set of every frame ever sent (delivery does
//! not consume a frame), which is one field of a plain [`Model`].
//!
//! # The robots, as the firmware drives them
//!
//! Every robot (the receiver, robot 0, and the senders, robots 1..=N) holds
//! a real `Sealer` and a real `Opener<PEERS>` and does what
//! `firmware::agent::Robot` does (`handle_frame`, `poll_transmit`, `seal`):
//!
//! * a received beacon goes to `open_beacon`, anything else to `open` with
//!   the sealer's `session()`; on `Rewound` or `TableFull` the robot rotates
//!   both halves at once (`Sealer::rotate`, `Opener::rotated`);
//! * a data frame is sealed for `Opener::peer_salt` of its receiver, a notice
//!   for the peer `take_notice` names with `seal_notice`;
//! * a sender's flash may be wiped (`Sealer::restart` from
//!   `SealerRecord::FRESH` with a new boot's entropy, `Opener::reset`), so
//!   its counters go back under a new salt: the receiver's `Rewound` path.
//!
//! The sealers' first epoch is made durable at boot (`poll_persist`,
//! `handle_persisted`) and no run of the model spends half an epoch, so no
//! seal ever waits for flash; persistence is the swap model's subject.
//!
//! # Actions
//!
//! * `Seal(s)`: sender `s` seals its next message for the receiver. Every
//!   message has its own plaintext (`[b'm', s, i]`) and is sealed once, so a
//!   plaintext accepted twice is a frame accepted twice. A retransmission by
//!   `Swap` is a new message here (it has a new counter on the air too).
//! * `Beacon(s)`: sender `s` seals its next beacon (its own body).
//! * `Notice(r)`: robot `r` hands out a notice (`take_notice`) and seals it.
//! * `Wipe(s)`: sender `s` loses its flash and reboots.
//! * `Deliver(i)`: frame `i` of the network (in the order of its bytes)
//!   reaches its addressee: frames of the senders and forgeries reach the
//!   receiver, the receiver's notices the sender they name.
//!
//! Each of these is bounded by a budget per robot (`LinkCfg`), which keeps
//! the state space finite: forged frames can be delivered without end, and
//! each makes a notice due, so unbudgeted notices would grow the counters
//! (and the network) without bound.
//!
//! # The adversary
//!
//! Besides delivering real frames without any order, it holds one forged
//! data frame per member (sealed under another key), including a member that
//! never speaks (robot N+1). A frame whose tag fails still takes a window
//! before its tag is checked (the window holds the salt to check it with),
//! so forgeries push out empty windows and fill the table: they drive
//! eviction and `TableFull` rotations without any real peer. Every other
//! tampering of a data frame (counter, body, tag) meets the same checks in
//! the same order and ends the same way (`BadTag` after `admit`), so one
//! forgery per member stands for all of them; a tampered notice or beacon
//! fails its tag before `admit` and changes nothing but a counter, and so
//! does a frame under a link-layer sender other than its header's
//! (`SenderMismatch`) or addressed to another robot (`NotForMe`): the model
//! leaves those out, and does not deliver beacons to senders (whose tables
//! only ever hold the receiver, with no floor, since the receiver sends no
//! data).
//!
//! # States: Hash and Eq on a canonical encoding
//!
//! `Sealer` and `Opener` hold a cipher and implement neither `Hash` nor
//! `Eq`, and `Opener`'s window table is private. A state is hashed and
//! compared by its canonical encoding (`State::canon`, computed once per
//! state), built from their `Debug` output, which prints every field but
//! the key:
//!
//! * a `Sealer` by its whole `Debug` string, plus the robot's boot count:
//!   the boot's entropy (not printed) is a function of the robot and the
//!   boot count in this model, and it is what the next salts are drawn from;
//! * an `Opener` by its windows (every field of each window but two), not
//!   its diagnostic counters (`AuthCounters`, which count every delivery and
//!   so grow without bound, and which nothing reads back):
//!   - `used`, the use clock, is replaced by its rank among the windows: it
//!     is only ever compared between windows (`min_by_key`) and every new
//!     value is the opener's `clock`, above all of them, so only the order
//!     counts (the clock, u32, cannot wrap within any run here);
//!   - `notice_at_ms` is left out: each robot's clock moves on by
//!     `NOTICE_INTERVAL` at every `Notice`, so the interval has always passed
//!     and the field is never what decides. A notice the interval would
//!     withhold is the same as a `Notice` action not taken yet, which the
//!     model explores anyway. The one thing not explored is the interval
//!     changing which due peer goes first: the receiver's notices always go
//!     in the table's order;
//!   - `maybe_due` (not printed) is left out: the opener's invariant keeps
//!     it true whenever a window has a notice due, and when none has,
//!     `take_notice` returns `None` either way (it only clears the flag);
//!     `clock` is covered by the ranks above.
//!
//!   The windows are parsed from `Debug` and checked against the public
//!   getters (`peers`, `floor`, `peer_salt`) on every state, and the parse
//!   insists on the field names it expects, so a change of the `Debug`
//!   output fails the test instead of merging states that differ.
//! * the network by the bytes of its frames, and the plaintexts accepted so
//!   far with the flags the properties read.
//!
//! Salts: each boot's entropy folds to a multiple of 2²⁴, so the salts
//! `salt_of` draws (a bijection of the folded entropy plus the rotation)
//! never repeat across the boots and rotations of one run, as random 64-bit
//! entropy makes overwhelmingly likely on a robot.
//!
//! # Properties
//!
//! * always: no plaintext is accepted twice by the receiver (at most once);
//! * always: every frame the receiver accepts (data, notice or beacon) was
//!   sealed by the sender it names, for this receiver (or broadcast), and
//!   its plaintext or body is what that sender sealed (authenticity);
//! * always: no two frames sealed under the swarm key share a nonce
//!   (sender, counter, the sender's salt);
//! * always: `Sealer::check_invariants` and `Opener::check_invariants` of
//!   every robot;
//! * always: the table never wedges: from this state, over a radio that
//!   from now on only carries one sender's fresh frames and the notices
//!   between it and the receiver, a fresh message of that sender is
//!   accepted within `PROBE_ROUNDS` rounds of notices, for every sender;
//! * sometimes: a message is accepted, a window is given up, the receiver
//!   rotates on `TableFull`, and (with a wipe) on `Rewound`. These read the
//!   diagnostic counters, which the encoding leaves out: a state found with
//!   them set is really reachable, but is not a proof that no other path
//!   exists.
//!
//! The planted bug `mutant-evict-floor` (a cargo feature of `protocol`:
//! the least recently used window is given up even when it holds a floor)
//! must be caught: `cargo test -p protocol --release --features
//! mutant-evict-floor --test link_model` (`protocol/check-extra.sh`).
//!
//! Bigger bounds: `link_model_from_env` (ignored), knobs `LINK_PEERS`,
//! `LINK_SENDERS`, `LINK_MESSAGES`, `LINK_BEACONS`, `LINK_NOTICES_RX`,
//! `LINK_NOTICES_TX`, `LINK_WIPES`, `LINK_FORGED`.

use protocol::auth::{
    BEACON_BODY_LEN, MAX_SEALED, NOTICE_INTERVAL, OpenError, Opener, Sealer, SealerRecord, is_beacon,
};
use protocol::{Instant, RobotId};
use stateright::{Checker, HasDiscoveries, Model, Property};
use std::collections::BTreeSet;
use std::fmt::{self, Write as _};
use std::hash::{Hash, Hasher};
use std::sync::Arc;
use std::time::Instant as WallClock;

const SWARM: u16 = 9;
const KEY: [u8; 32] = [7; 32];
/// The adversary's key: frames under it are forgeries.
const FORGER_KEY: [u8; 32] = [8; 32];
/// The receiver.
const RX: RobotId = RobotId(0);
/// Rounds of the no-wedge probe: a frame, the receiver's notices, the
/// sender's notices. Three are needed at worst (a refusal as `TableFull`,
/// then `BadTag` and notices both ways, then the acceptance); one spare.
/// With 2 the property fails in the first configuration, so it is not vacuous.
const PROBE_ROUNDS: usize = 4;

/// Bounds of one model.
#[derive(Clone, Copy, Debug)]
struct LinkCfg {
    /// Senders, robots 1..=senders. Robot senders+1 is a member that only
    /// the forger uses.
    senders: u8,
    /// Data messages each sender seals, across its boots.
    messages: u8,
    /// Beacons each sender seals, across its boots.
    beacons: u8,
    /// Notices the receiver seals.
    notices_rx: u8,
    /// Notices each sender seals.
    notices_tx: u8,
    /// Flash wipes, over all senders.
    wipes: u8,
    /// Whose names the forger's frames carry (on the air from the start).
    forged: Forged,
}

/// The members the forger has a frame of.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Forged {
    None,
    /// Only the member that never speaks (robot N+1).
    Silent,
    /// Every member but the receiver.
    All,
}

impl std::str::FromStr for Forged {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "none" => Ok(Forged::None),
            "silent" => Ok(Forged::Silent),
            "all" => Ok(Forged::All),
            _ => Err(format!("LINK_FORGED {s}: none, silent or all")),
        }
    }
}

impl LinkCfg {
    fn roster(&self) -> u16 {
        u16::from(self.senders) + 2
    }
}

/// The boot's entropy: folds (`salt_of`) to a multiple of 2²⁴ of its own,
/// so that no two salts of a run are equal (see the module documentation).
fn entropy(robot: RobotId, boot: u8) -> u64 {
    (u64::from(robot.0) * 16 + u64::from(boot) + 1) << 24
}

/// One robot: its link halves and how much of its budget it spent.
#[derive(Clone)]
struct Robot<const PEERS: usize> {
    id: RobotId,
    sealer: Sealer,
    opener: Opener<PEERS>,
    /// Boots so far, the first included: the entropy of the current one.
    boots: u8,
    /// The notice clock (not in the encoding, see the module documentation).
    now_ms: u64,
    messages: u8,
    beacons: u8,
    notices: u8,
    /// This robot's part of the state's encoding, kept up to date by
    /// `recanon` after every step that touches the robot.
    canon: String,
}

/// What a robot made of a received frame.
#[derive(Clone, Debug, PartialEq, Eq)]
enum Heard {
    /// A data frame's plaintext.
    Data(Vec<u8>),
    /// A notice (the empty plaintext).
    Notice,
    /// A beacon's body.
    Beacon([u8; BEACON_BODY_LEN]),
    /// Refused; `rotated` if the robot rotated because of it.
    Refused { error: OpenError, rotated: bool },
}

impl<const PEERS: usize> Robot<PEERS> {
    fn boot(id: RobotId, roster: u16) -> Self {
        let mut r = Robot {
            id,
            sealer: Sealer::new(SWARM, id, &KEY, SealerRecord::FRESH, entropy(id, 0)),
            opener: Opener::new(SWARM, id, &KEY, roster),
            boots: 1,
            now_ms: 0,
            messages: 0,
            beacons: 0,
            notices: 0,
            canon: String::new(),
        };
        r.persist();
        r.recanon();
        r
    }

    /// The first epoch reaches flash at once (see the module documentation).
    fn persist(&mut self) {
        while let Some((token, _record)) = self.sealer.poll_persist() {
            self.sealer.handle_persisted(token);
        }
        assert!(self.sealer.is_ready(), "a booted sealer has a durable epoch");
    }

    /// Flash wiped, then a reboot: counters from zero, a new boot's salt.
    fn wipe(&mut self) {
        self.sealer.restart(SealerRecord::FRESH, entropy(self.id, self.boots));
        self.boots += 1;
        self.opener.reset();
        self.persist();
    }

    /// `firmware::agent::Robot::handle_frame`'s link half.
    fn handle(&mut self, from: RobotId, frame: &[u8]) -> Heard {
        if is_beacon(frame) {
            return match self.opener.open_beacon(from, frame) {
                Ok(body) => Heard::Beacon(body),
                Err(error) => Heard::Refused { error, rotated: false },
            };
        }
        let mut plain = [0u8; MAX_SEALED];
        let opened = self.opener.open(from, frame, self.sealer.session(), &mut plain);
        let rotated = matches!(opened, Err(OpenError::Rewound | OpenError::TableFull));
        if rotated {
            self.sealer.rotate();
            self.opener.rotated();
        }
        match opened {
            Ok([]) => Heard::Notice,
            Ok(p) => Heard::Data(p.to_vec()),
            Err(error) => Heard::Refused { error, rotated },
        }
    }

    /// `poll_transmit`'s notice: the next one due, sealed, with its addressee.
    fn notice(&mut self) -> Option<(RobotId, Vec<u8>)> {
        self.now_ms += NOTICE_INTERVAL.as_micros() / 1000;
        let peer = self.opener.take_notice(Instant::from_micros(self.now_ms * 1000))?;
        let mut buf = [0u8; MAX_SEALED];
        let len = self
            .sealer
            .seal_notice(peer, self.opener.peer_salt(peer), &mut buf)
            .expect("a durable counter");
        Some((peer, buf[..len].to_vec()))
    }

    /// `seal`: for `to`'s salt as last heard from it.
    fn seal(&mut self, to: RobotId, plaintext: &[u8]) -> (u32, Vec<u8>) {
        let mut buf = [0u8; MAX_SEALED];
        let salt = self.sealer.salt();
        let len = self
            .sealer
            .seal(to, self.opener.peer_salt(to), plaintext, &mut buf)
            .expect("a durable counter");
        (salt, buf[..len].to_vec())
    }

    fn check_invariants(&self) -> Result<(), String> {
        self.sealer
            .check_invariants()
            .map_err(|e| format!("robot {} sealer: {e:?}", self.id.0))?;
        self.opener
            .check_invariants()
            .map_err(|e| format!("robot {} opener: {e:?}", self.id.0))
    }

    fn recanon(&mut self) {
        let mut out = String::new();
        write!(
            out,
            "[{} boots {} m {} b {} n {} {:?} ",
            self.id.0, self.boots, self.messages, self.beacons, self.notices, self.sealer
        )
        .expect("a String");
        opener_canon(&self.opener, &mut out);
        out.push(']');
        self.canon = out;
    }
}

/// The fields of a window in `Opener`'s `Debug` output, in order.
const WINDOW_FIELDS: [&str; 8] = [
    "floor",
    "peer_salt",
    "floor_salt",
    "notice_at_ms",
    "used",
    "id",
    "notice_due",
    "noticed",
];

/// An opener's windows, from its `Debug` output: every field but
/// `notice_at_ms`, and `used` as a rank (see the module documentation).
/// Panics if the output is not what it expects, or disagrees with the getters.
fn opener_canon<const PEERS: usize>(opener: &Opener<PEERS>, out: &mut String) {
    let debug = format!("{opener:?}");
    let list = debug
        .split_once("windows: [")
        .and_then(|(_, rest)| rest.split_once("], counters: "))
        .map(|(list, _)| list)
        .unwrap_or_else(|| panic!("unexpected Opener Debug: {debug}"));
    let mut windows: Vec<Vec<&str>> = Vec::new();
    for item in list.split("Window { ").skip(1) {
        let body = item.trim_end_matches(", ").trim_end_matches(" }");
        let values: Vec<&str> = body
            .split(", ")
            .zip(WINDOW_FIELDS)
            .map(|(pair, name)| {
                let (key, value) = pair
                    .split_once(": ")
                    .unwrap_or_else(|| panic!("unexpected window field {pair} in {debug}"));
                assert_eq!(key, name, "window fields changed: {debug}");
                value
            })
            .collect();
        assert_eq!(values.len(), WINDOW_FIELDS.len(), "window fields changed: {debug}");
        windows.push(values);
    }
    let peers: Vec<RobotId> = opener.peers().collect();
    assert_eq!(peers.len(), windows.len(), "windows not all parsed: {debug}");
    let used: Vec<u32> = windows.iter().map(|w| w[4].parse().expect("used")).collect();
    for (w, peer) in windows.iter().zip(&peers) {
        assert_eq!(w[5], format!("{peer:?}"), "{debug}");
        assert_eq!(w[0], opener.floor(*peer).expect("a window").to_string(), "{debug}");
        assert_eq!(w[1], opener.peer_salt(*peer).to_string(), "{debug}");
        let rank = used.iter().filter(|&&u| u < w[4].parse::<u32>().expect("used")).count();
        // Everything but notice_at_ms (w[3]) and used (w[4]), which is a rank.
        write!(out, "({} {} {} {} {} {} r{rank})", w[5], w[0], w[1], w[2], w[6], w[7]).expect("a String");
    }
}

/// What a frame on the air is, as the model sealed it.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
enum Kind {
    Data {
        from: RobotId,
        to: RobotId,
        plaintext: Vec<u8>,
    },
    Notice {
        from: RobotId,
        to: RobotId,
    },
    Beacon {
        from: RobotId,
        body: [u8; BEACON_BODY_LEN],
    },
    /// Sealed by the forger, under another key, naming `from`.
    Forged {
        from: RobotId,
    },
}

/// A frame ever sent: its bytes and what it is. Ordered by its bytes.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
struct Frame {
    bytes: Vec<u8>,
    kind: Kind,
    /// (sender, counter, sender's salt) under the swarm key; `None` for forgeries.
    nonce: Option<(RobotId, u32, u32)>,
}

impl Frame {
    fn from(&self) -> RobotId {
        match &self.kind {
            Kind::Data { from, .. } | Kind::Notice { from, .. } | Kind::Beacon { from, .. } | Kind::Forged { from } => {
                *from
            }
        }
    }

    /// Who the adversary hands it to.
    fn addressee(&self) -> RobotId {
        match &self.kind {
            Kind::Notice { to, .. } | Kind::Data { to, .. } => *to,
            Kind::Beacon { .. } | Kind::Forged { .. } => RX,
        }
    }
}

/// The counter in an authenticated header (bytes 7..11, LE).
fn counter_of(bytes: &[u8]) -> u32 {
    u32::from_le_bytes(bytes[7..11].try_into().expect("a header"))
}

#[derive(Clone)]
struct State<const PEERS: usize> {
    /// Robot 0 receives; robots 1..=N send.
    robots: Vec<Robot<PEERS>>,
    /// Shared between states until one adds a frame.
    network: Arc<BTreeSet<Frame>>,
    /// Plaintexts the receiver accepted.
    accepted: BTreeSet<Vec<u8>>,
    /// A plaintext was accepted a second time.
    twice: bool,
    /// The receiver accepted a frame that its named sender did not seal for
    /// it, or a plaintext or body other than the one sealed.
    inauthentic: bool,
}

impl<const PEERS: usize> State<PEERS> {
    fn add(&mut self, frame: Frame) {
        Arc::make_mut(&mut self.network).insert(frame);
    }

    /// The encoding (see the module documentation), for traces.
    fn canon(&self) -> String {
        let robots: Vec<&str> = self.robots.iter().map(|r| r.canon.as_str()).collect();
        format!(
            "{} accepted {:?}{}{}",
            robots.join(" "),
            self.accepted,
            if self.twice { " TWICE" } else { "" },
            if self.inauthentic { " INAUTHENTIC" } else { "" }
        )
    }
}

impl<const PEERS: usize> Hash for State<PEERS> {
    fn hash<H: Hasher>(&self, h: &mut H) {
        for r in &self.robots {
            r.canon.hash(h);
        }
        self.accepted.hash(h);
        (self.twice, self.inauthentic).hash(h);
        for f in self.network.iter() {
            f.bytes.hash(h);
        }
    }
}

impl<const PEERS: usize> PartialEq for State<PEERS> {
    fn eq(&self, other: &Self) -> bool {
        self.robots
            .iter()
            .map(|r| &r.canon)
            .eq(other.robots.iter().map(|r| &r.canon))
            && self.accepted == other.accepted
            && (self.twice, self.inauthentic) == (other.twice, other.inauthentic)
            && self
                .network
                .iter()
                .map(|f| &f.bytes)
                .eq(other.network.iter().map(|f| &f.bytes))
    }
}

impl<const PEERS: usize> fmt::Debug for State<PEERS> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("State")
            .field("canon", &self.canon())
            .field("frames", &self.network.len())
            .finish()
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Action {
    Seal(u8),
    Beacon(u8),
    Notice(u8),
    Wipe(u8),
    Deliver(usize),
}

struct LinkModel<const PEERS: usize> {
    cfg: LinkCfg,
}

impl<const PEERS: usize> Model for LinkModel<PEERS> {
    type State = State<PEERS>;
    type Action = Action;

    fn init_states(&self) -> Vec<State<PEERS>> {
        let roster = self.cfg.roster();
        let robots = (0..=self.cfg.senders)
            .map(|i| Robot::boot(RobotId(u16::from(i)), roster))
            .collect();
        let mut s = State {
            robots,
            network: Arc::new(BTreeSet::new()),
            accepted: BTreeSet::new(),
            twice: false,
            inauthentic: false,
        };
        let forged_from = match self.cfg.forged {
            Forged::None => 0..0,
            Forged::Silent => roster - 1..roster,
            Forged::All => 1..roster,
        };
        {
            for id in forged_from {
                let from = RobotId(id);
                let mut forger = Sealer::new(SWARM, from, &FORGER_KEY, SealerRecord::FRESH, 0xF0F0);
                if let Some((token, _)) = forger.poll_persist() {
                    forger.handle_persisted(token);
                }
                let mut buf = [0u8; MAX_SEALED];
                let len = forger.seal(RX, 0, b"forged", &mut buf).expect("a durable counter");
                s.add(Frame {
                    bytes: buf[..len].to_vec(),
                    kind: Kind::Forged { from },
                    nonce: None,
                });
            }
        }
        vec![s]
    }

    fn actions(&self, state: &State<PEERS>, actions: &mut Vec<Action>) {
        let wiped: u8 = state.robots.iter().map(|r| r.boots - 1).sum();
        for (i, r) in state.robots.iter().enumerate() {
            let i = i as u8;
            if i == 0 {
                if r.notices < self.cfg.notices_rx {
                    actions.push(Action::Notice(0));
                }
                continue;
            }
            if r.messages < self.cfg.messages {
                actions.push(Action::Seal(i));
            }
            if r.beacons < self.cfg.beacons {
                actions.push(Action::Beacon(i));
            }
            if r.notices < self.cfg.notices_tx {
                actions.push(Action::Notice(i));
            }
            if wiped < self.cfg.wipes {
                actions.push(Action::Wipe(i));
            }
        }
        actions.extend((0..state.network.len()).map(Action::Deliver));
    }

    fn next_state(&self, last: &State<PEERS>, action: Action) -> Option<State<PEERS>> {
        let mut s = last.clone();
        let touched = match action {
            Action::Seal(i) | Action::Beacon(i) | Action::Notice(i) | Action::Wipe(i) => usize::from(i),
            Action::Deliver(k) => usize::from(last.network.iter().nth(k)?.addressee().0),
        };
        match action {
            Action::Seal(i) => {
                let r = &mut s.robots[usize::from(i)];
                let plaintext = vec![b'm', i, r.messages];
                r.messages += 1;
                let (salt, bytes) = r.seal(RX, &plaintext);
                let nonce = Some((r.id, counter_of(&bytes), salt));
                let from = r.id;
                s.add(Frame {
                    bytes,
                    kind: Kind::Data {
                        from,
                        to: RX,
                        plaintext,
                    },
                    nonce,
                });
            }
            Action::Beacon(i) => {
                let r = &mut s.robots[usize::from(i)];
                let mut body = [0u8; BEACON_BODY_LEN];
                body[..3].copy_from_slice(&[b'b', i, r.beacons]);
                r.beacons += 1;
                let mut buf = [0u8; MAX_SEALED];
                let salt = r.sealer.salt();
                let len = r.sealer.seal_beacon(&body, &mut buf).expect("a durable counter");
                let bytes = buf[..len].to_vec();
                let nonce = Some((r.id, counter_of(&bytes), salt));
                let from = r.id;
                s.add(Frame {
                    bytes,
                    kind: Kind::Beacon { from, body },
                    nonce,
                });
            }
            Action::Notice(i) => {
                let r = &mut s.robots[usize::from(i)];
                let salt = r.sealer.salt();
                let (to, bytes) = r.notice()?;
                r.notices += 1;
                let nonce = Some((r.id, counter_of(&bytes), salt));
                let from = r.id;
                s.add(Frame {
                    bytes,
                    kind: Kind::Notice { from, to },
                    nonce,
                });
            }
            Action::Wipe(i) => s.robots[usize::from(i)].wipe(),
            Action::Deliver(k) => {
                let frame = last.network.iter().nth(k)?.clone();
                let to = frame.addressee();
                let from = frame.from();
                let robot = s.robots.get_mut(usize::from(to.0))?;
                let heard = robot.handle(from, &frame.bytes);
                if to == RX {
                    judge(&mut s, &frame, &heard);
                }
            }
        }
        s.robots.get_mut(touched)?.recanon();
        Some(s)
    }

    fn properties(&self) -> Vec<Property<Self>> {
        let mut properties = vec![
            Property::always(AT_MOST_ONCE, |_, s: &State<PEERS>| !s.twice),
            Property::always(AUTHENTIC, |_, s: &State<PEERS>| !s.inauthentic),
            Property::always(NONCES, |_, s: &State<PEERS>| nonces_unique(s)),
            Property::always(INVARIANTS, |_, s: &State<PEERS>| {
                s.robots.iter().all(|r| r.check_invariants().is_ok())
            }),
            Property::always(NO_WEDGE, |_, s: &State<PEERS>| (1..s.robots.len()).all(|i| probe(s, i))),
            Property::sometimes("a message is accepted", |_, s: &State<PEERS>| !s.accepted.is_empty()),
            Property::sometimes("a window is given up", |_, s: &State<PEERS>| {
                s.robots[0].opener.counters().evicted > 0
            }),
            Property::sometimes("TableFull rotates the receiver", |_, s: &State<PEERS>| {
                s.robots[0].opener.counters().table_full > 0
            }),
        ];
        if self.cfg.wipes > 0 {
            properties.push(Property::sometimes(
                "Rewound rotates the receiver",
                |_, s: &State<PEERS>| s.robots[0].opener.counters().rewound > 0,
            ));
        }
        properties
    }
}

const AT_MOST_ONCE: &str = "at most once";
const AUTHENTIC: &str = "authentic";
const NONCES: &str = "nonces unique";
const INVARIANTS: &str = "invariants";
const NO_WEDGE: &str = "the table never wedges";
const ALWAYS: [&str; 5] = [AT_MOST_ONCE, AUTHENTIC, NONCES, INVARIANTS, NO_WEDGE];

/// Records what the receiver accepted, and whether it may have.
fn judge<const PEERS: usize>(s: &mut State<PEERS>, frame: &Frame, heard: &Heard) {
    let from = frame.from();
    let authentic = match (heard, &frame.kind) {
        (Heard::Refused { .. }, _) => return,
        (Heard::Data(p), Kind::Data { from: f, to, plaintext }) => *f == from && *to == RX && p == plaintext,
        (Heard::Notice, Kind::Notice { from: f, to }) => *f == from && *to == RX,
        (Heard::Beacon(b), Kind::Beacon { from: f, body }) => *f == from && b == body,
        _ => false,
    };
    if !authentic {
        s.inauthentic = true;
    }
    if let Heard::Data(p) = heard
        && !s.accepted.insert(p.clone())
    {
        s.twice = true;
    }
}

fn nonces_unique<const PEERS: usize>(s: &State<PEERS>) -> bool {
    let nonces: Vec<_> = s.network.iter().filter_map(|f| f.nonce).collect();
    let distinct: BTreeSet<_> = nonces.iter().collect();
    distinct.len() == nonces.len()
}

/// From `s`, over a radio that only carries sender `i`'s fresh frames and
/// the notices between it and the receiver: is a fresh message of `i`
/// accepted within `PROBE_ROUNDS` rounds? Budgets do not apply.
fn probe<const PEERS: usize>(s: &State<PEERS>, i: usize) -> bool {
    let mut rx = s.robots[0].clone();
    let mut tx = s.robots[i].clone();
    let fresh = [b'p', i as u8];
    for _ in 0..PROBE_ROUNDS {
        let (_, frame) = tx.seal(RX, &fresh);
        if rx.handle(tx.id, &frame) == Heard::Data(fresh.to_vec()) {
            return true;
        }
        while let Some((to, notice)) = rx.notice() {
            if to == tx.id {
                tx.handle(RX, &notice);
            }
        }
        while let Some((to, notice)) = tx.notice() {
            if to == RX {
                rx.handle(tx.id, &notice);
            }
        }
    }
    false
}

/// Runs the checker over `cfg` to completion (or the first failure).
fn check<const PEERS: usize>(cfg: LinkCfg, stop_at_failure: bool) -> impl Checker<LinkModel<PEERS>> {
    let started = WallClock::now();
    let cap = env_or("LINK_STATE_CAP", 5_000_000);
    let checker = LinkModel::<PEERS> { cfg }
        .checker()
        .threads(env_or("LINK_THREADS", 2))
        .finish_when(if stop_at_failure {
            HasDiscoveries::AnyFailures
        } else {
            HasDiscoveries::All
        })
        .target_state_count(cap)
        .spawn_bfs()
        .join();
    println!(
        "PEERS = {PEERS}, {cfg:?}: {} states ({} unique), max depth {}, {:.1} s",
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

/// The path to a counterexample, one action and the state before it a line.
fn trace<const PEERS: usize>(path: stateright::Path<State<PEERS>, Action>) -> String {
    let mut out = String::new();
    for (state, action) in path.into_vec() {
        let Some(action) = action else {
            writeln!(out, "  final: {}", state.canon()).expect("a String");
            for r in &state.robots {
                if let Err(e) = r.check_invariants() {
                    writeln!(out, "  broken: {e}").expect("a String");
                }
            }
            continue;
        };
        writeln!(out, "      before: {}", state.canon()).expect("a String");
        let what = match action {
            Action::Deliver(k) => match state.network.iter().nth(k) {
                Some(f) => format!("deliver {:?} (counter {})", f.kind, counter_of(&f.bytes)),
                None => "deliver ?".to_string(),
            },
            other => format!("{other:?}"),
        };
        writeln!(out, "  {what}").expect("a String");
    }
    out
}

/// Bounds of the configurations checked by default, each to completion:
/// (PEERS, name, bounds). Chosen so that all of them run in about 20 s on
/// two cores, and each reaches every sometimes-property (a window given up
/// and a `TableFull` rotation, and `Rewound` with a wipe).
const CONFIGS: [(usize, &str, LinkCfg); 7] = [
    (1, "2 senders, 2 messages each", cfg(2, 2, 0, 2, 1, 0, Forged::Silent)),
    (
        1,
        "1 sender, a wipe, forgeries of every member",
        cfg(1, 2, 0, 2, 2, 1, Forged::All),
    ),
    (1, "2 senders, a beacon each", cfg(2, 2, 1, 1, 1, 0, Forged::Silent)),
    (
        1,
        "2 senders, forgeries of every member",
        cfg(2, 2, 0, 1, 1, 0, Forged::All),
    ),
    (1, "3 senders", cfg(3, 2, 0, 1, 1, 0, Forged::Silent)),
    (1, "2 senders, 3 messages each", cfg(2, 3, 0, 1, 1, 0, Forged::Silent)),
    (2, "2 senders, 2 messages each", cfg(2, 2, 0, 2, 1, 0, Forged::Silent)),
];

/// `LinkCfg` in the order of its fields.
const fn cfg(
    senders: u8,
    messages: u8,
    beacons: u8,
    notices_rx: u8,
    notices_tx: u8,
    wipes: u8,
    forged: Forged,
) -> LinkCfg {
    LinkCfg {
        senders,
        messages,
        beacons,
        notices_rx,
        notices_tx,
        wipes,
        forged,
    }
}

/// Checks `cfg` with a table of `peers` windows.
fn run(peers: usize, cfg: LinkCfg, stop_at_failure: bool) -> Option<(&'static str, String)> {
    match peers {
        1 => discovery(&check::<1>(cfg, stop_at_failure)),
        2 => discovery(&check::<2>(cfg, stop_at_failure)),
        3 => discovery(&check::<3>(cfg, stop_at_failure)),
        p => panic!("PEERS {p}: 1, 2 or 3"),
    }
}

/// The first always-property with a counterexample, and its trace; and
/// (panicking) any sometimes-property not reached.
fn discovery<const PEERS: usize>(checker: &impl Checker<LinkModel<PEERS>>) -> Option<(&'static str, String)> {
    for name in ALWAYS {
        if let Some(path) = checker.discovery(name) {
            return Some((name, trace(path)));
        }
    }
    checker.assert_properties();
    None
}

#[cfg(not(feature = "mutant-evict-floor"))]
mod correct {
    use super::*;

    /// Every property holds in every configuration.
    #[test]
    fn link_model_all_configurations() {
        for (peers, name, cfg) in CONFIGS {
            println!("{name}:");
            if let Some((property, trace)) = run(peers, cfg, false) {
                panic!("counterexample to \"{property}\" in \"{name}\":\n{trace}");
            }
        }
    }

    /// Explores the bounds given by LINK_* variables (module documentation).
    #[test]
    #[ignore = "for exploring other bounds by hand"]
    fn link_model_from_env() {
        let d = CONFIGS[0].2;
        let c = LinkCfg {
            senders: env_or("LINK_SENDERS", d.senders),
            messages: env_or("LINK_MESSAGES", d.messages),
            beacons: env_or("LINK_BEACONS", d.beacons),
            notices_rx: env_or("LINK_NOTICES_RX", d.notices_rx),
            notices_tx: env_or("LINK_NOTICES_TX", d.notices_tx),
            wipes: env_or("LINK_WIPES", d.wipes),
            forged: env_or("LINK_FORGED", d.forged),
        };
        if let Some((property, trace)) = run(env_or("LINK_PEERS", 1), c, false) {
            panic!("counterexample to \"{property}\":\n{trace}");
        }
    }
}

/// The planted bug must produce a counterexample to an always-property in
/// some configuration.
#[cfg(feature = "mutant-evict-floor")]
#[test]
fn link_model_catches_mutant() {
    for (peers, name, cfg) in CONFIGS {
        println!("{name}:");
        if let Some((property, trace)) = run(peers, cfg, true) {
            println!("MUTANT CAUGHT by \"{property}\" in \"{name}\" (PEERS = {peers}):\n{trace}");
            return;
        }
    }
    panic!("no configuration caught mutant-evict-floor");
}
