//! The robot process: one real `firmware::agent::Robot`, its own flash, and
//! one UDP socket on 127.0.0.1 for both the world's requests and peer frames.
//!
//! The process does what the world's request says, in the order the in-process
//! world would call the agent (see [`super`]):
//!
//! - `Tick`: adopt the pending control step of the last tick, `begin_tick`,
//!   then (round 0) drain: every `poll_persist` is written to flash, read back
//!   and acknowledged with `handle_persisted`; every `poll_transmit` goes to
//!   the peer's socket as a [`PeerFrame`]; every `poll_event` is reported.
//! - `Round`: `handle_frame` for every listed tag, in the listed order, then drain.
//! - after either: run `control` on a copy of the agent and report its output.
//!   The copy becomes the agent when the next tick starts; a further round in
//!   the same tick discards it (the frames it brings come before control).
//!
//! Peer datagrams are kept in a buffer keyed by tag until the world lists
//! them, so their arrival time never matters; a listed one that has not
//! arrived is waited for, up to the frame wait, and then counted as lost.

use super::codec::{
    self, Body, Hello, MAX_DATAGRAM, PeerFrame, Reply, RobotStats, Round, Sent, Start, Tag, Tick, ToWorld,
};
use super::swarm::{HELLO_EVERY, is_peer_gone, is_timeout};
use super::{build_id, scenario_fingerprint};
use firmware::Output;
use firmware::agent::{BootRecords, DrainIo, Persist, PersistOutcome};
use firmware::{Point, Pose, Sensors};
use protocol::{Instant, RobotId};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::fmt;
use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::time::{Duration, Instant as WallClock};
use swarm_sim::boot::{self, HostRobot};
use swarm_sim::flash::Flash as HostFlash;
use swarm_sim::{Scenario, ScenarioError};

/// Longest blocking receive of the main loop (bounds the idle check).
const POLL: Duration = Duration::from_millis(100);

/// Most peer datagrams kept waiting for delivery; beyond it the oldest go.
const INBOX_MAX: usize = 1 << 16;

/// Command-line arguments of the `robot` binary.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotArgs {
    /// Robot id.
    pub id: u16,
    /// The world's socket.
    pub world: SocketAddr,
    /// Own UDP port on 127.0.0.1 (0: the OS picks).
    pub port: u16,
    /// Scenario file.
    pub scenario: PathBuf,
    /// Seed override, as the world applied it.
    pub seed: Option<u64>,
    /// Exit when the world has said nothing for this long.
    pub idle_exit: Duration,
}

/// Why a robot process stopped other than by a Shutdown.
#[derive(Debug)]
pub enum RobotError {
    /// The socket cannot bind.
    Bind {
        /// The address.
        addr: SocketAddr,
        /// Why.
        source: io::Error,
    },
    /// The scenario cannot be loaded.
    Scenario(ScenarioError),
    /// The agent cannot boot from its record.
    Boot(String),
    /// The world went silent.
    WorldSilent(Duration),
    /// The world sent something out of order.
    Protocol(&'static str),
    /// An answer does not fit one datagram.
    Encode(codec::CodecError),
    /// Fault injection made this process hang; it gave up waiting to be killed.
    Hung,
    /// A socket error.
    Io(io::Error),
}

impl fmt::Display for RobotError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RobotError::Bind { addr, source } => write!(
                f,
                "cannot bind its UDP port {addr}: {source}; choose another --udp-base-port, or 0 to let the OS pick"
            ),
            RobotError::Scenario(e) => write!(f, "scenario: {e}"),
            RobotError::Boot(e) => write!(f, "cannot boot: {e}"),
            RobotError::WorldSilent(d) => write!(f, "the world said nothing for {} ms; exiting", d.as_millis()),
            RobotError::Protocol(what) => write!(f, "unexpected request: {what}"),
            RobotError::Encode(e) => write!(f, "cannot encode an answer: {e}"),
            RobotError::Hung => f.write_str("hung on purpose (fault injection) and was not killed"),
            RobotError::Io(e) => write!(f, "socket error: {e}"),
        }
    }
}

impl std::error::Error for RobotError {}

impl From<io::Error> for RobotError {
    fn from(e: io::Error) -> Self {
        RobotError::Io(e)
    }
}

/// Runs one robot until the world says Shutdown (Ok) or something fails.
pub fn run(args: &RobotArgs) -> Result<(), RobotError> {
    let addr = SocketAddr::from(([127, 0, 0, 1], args.port));
    let socket = match UdpSocket::bind(addr) {
        Ok(s) => s,
        Err(source) => return Err(said(args, RobotError::Bind { addr, source })),
    };
    let scenario = match load(args) {
        Ok(s) => s,
        Err(e) => return Err(said(args, RobotError::Scenario(e))),
    };
    socket.set_read_timeout(Some(POLL))?;
    let hello = ToWorld::Hello(Hello {
        id: args.id,
        build: build_id(),
        scenario: scenario_fingerprint(&scenario),
    });
    let hello = codec::to_vec(&hello).map_err(RobotError::Encode)?;
    let mut stats = RobotStats::default();
    let mut agent: Option<Agent> = None;
    let mut last_reply: Option<(u32, Vec<u8>)> = None;
    let mut buf = vec![0u8; MAX_DATAGRAM + 1];
    let mut last_word = WallClock::now();
    let mut hello_at: Option<WallClock> = None;
    loop {
        if agent.is_none() && hello_at.is_none_or(|t| t.elapsed() >= HELLO_EVERY) {
            socket.send_to(&hello, args.world)?;
            hello_at = Some(WallClock::now());
        }
        if last_word.elapsed() > args.idle_exit {
            return Err(RobotError::WorldSilent(args.idle_exit));
        }
        let (len, src) = match socket.recv_from(&mut buf) {
            Ok(x) => x,
            Err(e) if is_timeout(&e) || is_peer_gone(&e) => continue,
            Err(e) => return Err(e.into()),
        };
        if src != args.world {
            match agent.as_mut() {
                Some(a) => a.accept(src, &buf[..len], &mut stats),
                None => stats.garbled += 1,
            }
            continue;
        }
        last_word = WallClock::now();
        let Ok(req) = codec::decode::<codec::Request>(&buf[..len]) else {
            stats.garbled += 1;
            continue;
        };
        if let Some((seq, bytes)) = &last_reply {
            if req.seq == *seq {
                // The world did not hear the answer: the same answer again.
                socket.send_to(bytes, args.world)?;
                continue;
            }
            if req.seq < *seq {
                continue;
            }
        }
        let seq = req.seq;
        let answer = match (req.body, agent.as_mut()) {
            (Body::Start(start), None) => match Agent::boot(&scenario, args.id, args.world, &start) {
                Ok(a) => ToWorld::Reply(agent.insert(a).reply(seq)),
                Err(e) => return Err(said(args, e)),
            },
            (Body::Tick(t), Some(a)) => {
                if a.hang_at_us.is_some_and(|h| t.now_us >= h) {
                    // A hung process: alive, silent, until the world kills it.
                    std::thread::sleep(args.idle_exit);
                    return Err(RobotError::Hung);
                }
                ToWorld::Reply(a.tick(seq, t, &socket, &mut stats))
            }
            (Body::Round(r), Some(a)) => ToWorld::Reply(a.round(seq, r, &socket, &mut buf, &mut stats)),
            (Body::Shutdown, _) => {
                let bye = ToWorld::Bye {
                    id: args.id,
                    seq,
                    stats: agent.as_mut().map_or(stats, |a| a.final_stats(stats)),
                };
                socket.send_to(&codec::to_vec(&bye).map_err(RobotError::Encode)?, args.world)?;
                return Ok(());
            }
            (Body::Start(_), Some(_)) => return Err(RobotError::Protocol("a second Start")),
            (_, None) => return Err(RobotError::Protocol("a tick before Start")),
        };
        let bytes = codec::to_vec(&answer).map_err(RobotError::Encode)?;
        socket.send_to(&bytes, args.world)?;
        last_reply = Some((seq, bytes));
    }
}

/// Tells the world why this robot cannot run (best effort, from a fresh
/// socket since its own may be the problem), and passes the error on.
fn said(args: &RobotArgs, e: RobotError) -> RobotError {
    let msg = ToWorld::StartFailed {
        id: args.id,
        message: e.to_string(),
    };
    if let (Ok(s), Ok(bytes)) = (UdpSocket::bind(("127.0.0.1", 0)), codec::to_vec(&msg)) {
        let _ = s.send_to(&bytes, args.world);
    }
    e
}

fn load(args: &RobotArgs) -> Result<Scenario, ScenarioError> {
    let mut s = Scenario::load(&args.scenario)?;
    if let Some(seed) = args.seed {
        s.seed = seed;
    }
    Ok(s)
}

/// A received peer datagram waiting for the world to list it.
struct Held {
    frame: Vec<u8>,
    used: bool,
}

/// The agent and everything around it that a real robot would have.
struct Agent {
    id: u16,
    robot: HostRobot,
    /// The agent after this tick's control step, adopted at the next tick.
    after_control: Option<HostRobot>,
    flash: HostFlash,
    sensors: Sensors,
    now: Instant,
    world: SocketAddr,
    peers: Vec<SocketAddr>,
    inbox: BTreeMap<Tag, Held>,
    /// Injected loss at the socket: its draws and probability.
    drops: Option<(ChaCha8Rng, f64)>,
    frame_wait: Duration,
    keep_us: u64,
    hang_at_us: Option<u64>,
    tx: Vec<u8>,
}

/// A robot process's drain outputs: its own flash, its socket, its reply.
struct RobotIo<'a> {
    id: u16,
    /// The link salt every frame of this drain is sealed under (it changes
    /// only in handle_frame, never in a drain).
    salt: u32,
    now: Instant,
    round: u16,
    /// Position of the next frame in this drain's transmit order.
    index: u16,
    flash: &'a mut HostFlash,
    peers: &'a [SocketAddr],
    drops: &'a mut Option<(ChaCha8Rng, f64)>,
    tx: &'a mut Vec<u8>,
    socket: &'a UdpSocket,
    stats: &'a mut RobotStats,
    reply: &'a mut Reply,
}

impl DrainIo for RobotIo<'_> {
    fn persist(&mut self, record: &Persist) -> PersistOutcome {
        self.flash.write(record);
        match record {
            Persist::Swap(_) => {
                self.reply.link.swap_writes += 1;
                self.reply.records.push(self.flash.read());
            }
            Persist::Sealer(_) => self.reply.link.sealer_writes += 1,
        }
        PersistOutcome::Durable
    }

    fn transmit(&mut self, to: RobotId, frame: &[u8]) {
        let tag = Tag {
            now_us: self.now.as_micros(),
            round: self.round,
            from: self.id,
            index: self.index,
        };
        self.index = self.index.wrapping_add(1);
        let on_air = self.send(to, tag, frame);
        self.reply.sent.push(Sent {
            to: to.0,
            tag,
            frame: frame.to_vec(),
            on_air,
            salt: self.salt,
        });
    }

    fn event(&mut self, event: protocol::swap::Event) {
        self.reply.events.push(event);
    }
}

impl RobotIo<'_> {
    /// One frame onto the socket, unless the injected loss takes it: one
    /// peer datagram, or for a broadcast one to every other robot (the loss
    /// is drawn once per frame, as one transmission is lost or not). False
    /// if it was not sent.
    fn send(&mut self, to: RobotId, tag: Tag, frame: &[u8]) -> bool {
        if to != RobotId::BROADCAST && self.peers.get(to.index()).is_none() {
            // No such robot: the radio model loses it; nothing to send.
            return false;
        }
        if let Some((rng, p)) = self.drops.as_mut()
            && rng.random_bool(*p)
        {
            self.stats.peer_dropped += 1;
            return false;
        }
        if to != RobotId::BROADCAST {
            self.send_one(to, tag, frame);
            return true;
        }
        for k in 0..self.peers.len() {
            if k != self.id as usize {
                self.send_one(RobotId(k as u16), tag, frame);
            }
        }
        true
    }

    fn send_one(&mut self, to: RobotId, tag: Tag, frame: &[u8]) {
        let Some(&addr) = self.peers.get(to.index()) else {
            return;
        };
        let msg = PeerFrame {
            tag,
            frame: frame.to_vec(),
        };
        // A send error is a datagram lost at the socket; the receiver's wait covers it.
        match codec::encode(&msg, self.tx) {
            Ok(len) => match self.socket.send_to(self.tx.get(..len).unwrap_or(&[]), addr) {
                Ok(_) => self.stats.peer_sent += 1,
                Err(_) => self.stats.send_errors += 1,
            },
            Err(_) => self.stats.send_errors += 1,
        }
    }
}

impl Agent {
    /// Boots from the record the world hands out, through this robot's own flash.
    fn boot(s: &Scenario, id: u16, world: SocketAddr, start: &Start) -> Result<Agent, RobotError> {
        if start.ports.len() != s.robots || id as usize >= s.robots {
            return Err(RobotError::Boot(format!(
                "the port table lists {} robots, the scenario {} (robot {id})",
                start.ports.len(),
                s.robots
            )));
        }
        let formation = boot::formation_of(s).map_err(RobotError::Scenario)?;
        // The link's records start fresh: a robot process boots once per run.
        let entropy = boot::boot_entropy(s.seed, id as usize, 0);
        let fresh = BootRecords {
            swap: start.record,
            ..BootRecords::fresh(start.record.goal, entropy)
        };
        let mut flash = HostFlash::with(&fresh);
        let record = flash
            .boot_records(entropy)
            .ok_or_else(|| RobotError::Boot("the initial record does not encode".into()))?;
        let robot = boot::boot(s, &formation, id as usize, record, Instant::ZERO)
            .map_err(|e| RobotError::Boot(e.to_string()))?;
        let drops = (start.drop_probability > 0.0).then(|| {
            let seed = start.drop_seed ^ (u64::from(id) << 32 | u64::from(id));
            (ChaCha8Rng::seed_from_u64(seed), start.drop_probability)
        });
        Ok(Agent {
            id,
            robot,
            after_control: None,
            flash,
            sensors: Sensors::new(Pose::default()),
            now: Instant::ZERO,
            world,
            peers: start
                .ports
                .iter()
                .map(|&p| SocketAddr::from(([127, 0, 0, 1], p)))
                .collect(),
            inbox: BTreeMap::new(),
            drops,
            frame_wait: Duration::from_micros(start.frame_wait_us),
            keep_us: start.keep_us,
            hang_at_us: start.hang_at_us,
            tx: vec![0u8; MAX_DATAGRAM],
        })
    }

    /// An answer that reports nothing done yet.
    fn reply(&self, seq: u32) -> Reply {
        Reply {
            id: self.id,
            seq,
            owned_goal: self.robot.owned_goal().0,
            rejected: 0,
            link: Default::default(),
            missing: Vec::new(),
            refused: Vec::new(),
            records: Vec::new(),
            sent: Vec::new(),
            events: Vec::new(),
            output: Output::default(),
        }
    }

    /// Step 1 of a tick, then round 0.
    fn tick(&mut self, seq: u32, t: Tick, socket: &UdpSocket, stats: &mut RobotStats) -> Reply {
        if let Some(next) = self.after_control.take() {
            self.robot = next;
        }
        self.now = Instant::from_micros(t.now_us);
        self.expire(t.now_us, stats);
        let (pose, leader) = (t.pose, t.leader);
        self.robot.begin_tick(self.now, &pose, &leader);
        // The same calls the world's `sense` makes, in the same order.
        self.sensors.pose = pose;
        self.sensors.neighbours.clear();
        let own = pose.position();
        for n in &t.neighbours {
            self.sensors.neighbours.insert(own, Point { x_m: n[0], y_m: n[1] });
        }
        let mut reply = self.reply(seq);
        if t.drain {
            self.drain(0, &mut reply, socket, stats);
        }
        self.control_on_copy(&mut reply);
        reply
    }

    /// A later delivery round: frames in the listed order, then drain.
    fn round(&mut self, seq: u32, r: Round, socket: &UdpSocket, buf: &mut [u8], stats: &mut RobotStats) -> Reply {
        self.after_control = None;
        self.await_listed(&r.deliver, socket, buf, stats);
        let mut reply = self.reply(seq);
        for tag in &r.deliver {
            let Some(held) = self.inbox.get_mut(tag) else {
                reply.missing.push(*tag);
                continue;
            };
            held.used = true;
            // `from` is the link-layer sender: checked against the source address on receipt.
            let result = self.robot.handle_frame(self.now, RobotId(tag.from), &held.frame);
            reply.link.count(&result);
            match result {
                Err(firmware::agent::RxError::Frame(_) | firmware::agent::RxError::Beacon) => reply.rejected += 1,
                // Unheeded: not opened, so not accepted, as in-process.
                Err(firmware::agent::RxError::Auth(_) | firmware::agent::RxError::Unheeded) => reply.refused.push(*tag),
                Ok(()) => {}
            }
        }
        stats.frames_missing += reply.missing.len() as u64;
        if r.drain {
            self.drain(r.round, &mut reply, socket, stats);
        }
        self.control_on_copy(&mut reply);
        reply
    }

    /// The agent's one drain (`Robot::drain`): persist (write, read back,
    /// acknowledge), then send, then events, into `reply`.
    fn drain(&mut self, round: u16, reply: &mut Reply, socket: &UdpSocket, stats: &mut RobotStats) {
        let mut io = RobotIo {
            id: self.id,
            salt: self.robot.link_salt(),
            now: self.now,
            round,
            index: 0,
            flash: &mut self.flash,
            peers: &self.peers,
            drops: &mut self.drops,
            tx: &mut self.tx,
            socket,
            stats,
            reply,
        };
        self.robot.drain(self.now, &mut io);
    }

    /// The control step on a copy: its output goes to the world now; the copy
    /// is adopted at the next tick unless another round comes first.
    fn control_on_copy(&mut self, reply: &mut Reply) {
        let mut next = self.robot.clone();
        let out = next.control(self.now, &self.sensors);
        reply.output = out;
        reply.owned_goal = self.robot.owned_goal().0;
        self.after_control = Some(next);
    }

    /// Keeps a peer datagram if it decodes and comes from the robot it names.
    fn accept(&mut self, src: SocketAddr, bytes: &[u8], stats: &mut RobotStats) {
        let Ok(msg) = codec::decode::<PeerFrame>(bytes) else {
            stats.garbled += 1;
            return;
        };
        if self.peers.get(msg.tag.from as usize) != Some(&src) {
            stats.garbled += 1;
            return;
        }
        stats.peer_received += 1;
        if self.inbox.len() >= INBOX_MAX
            && let Some((_, old)) = self.inbox.pop_first()
            && !old.used
        {
            stats.expired_unused += 1;
        }
        self.inbox.entry(msg.tag).or_insert(Held {
            frame: msg.frame,
            used: false,
        });
    }

    /// Waits, at most the frame wait, until every listed datagram is here.
    fn await_listed(&mut self, listed: &[Tag], socket: &UdpSocket, buf: &mut [u8], stats: &mut RobotStats) {
        let all_here = |inbox: &BTreeMap<Tag, Held>| listed.iter().all(|t| inbox.contains_key(t));
        if all_here(&self.inbox) {
            return;
        }
        let deadline = WallClock::now() + self.frame_wait;
        while !all_here(&self.inbox) {
            let left = deadline.saturating_duration_since(WallClock::now());
            if left.is_zero() || socket.set_read_timeout(Some(left)).is_err() {
                break;
            }
            match socket.recv_from(buf) {
                // Anything from the world now is a resend of the request being served.
                Ok((len, src)) if src != self.world => self.accept(src, &buf[..len], stats),
                Ok(_) => {}
                Err(e) if is_peer_gone(&e) => {}
                Err(_) => break,
            }
        }
        let _ = socket.set_read_timeout(Some(POLL));
    }

    /// Forgets datagrams the radio model can no longer deliver.
    fn expire(&mut self, now_us: u64, stats: &mut RobotStats) {
        while let Some(entry) = self.inbox.first_entry() {
            if entry.key().now_us.saturating_add(self.keep_us) >= now_us {
                break;
            }
            if !entry.remove().used {
                stats.expired_unused += 1;
            }
        }
    }

    /// The counters at shutdown, with what is still in the inbox unused.
    fn final_stats(&self, mut stats: RobotStats) -> RobotStats {
        stats.expired_unused += self.inbox.values().filter(|h| !h.used).count() as u64;
        stats
    }
}
