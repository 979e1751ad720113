//! `host-sim run --transport udp`: every robot agent in its own OS process,
//! frames between robots over real UDP sockets on loopback.
//!
//! This is the shape of a deployment on Linux robots over Wi-Fi: each robot
//! runs the `robot` binary (`src/bin/robot.rs`, the code in [`robot`]), which
//! holds the real `firmware::agent::Robot`, built by the same `swarm_sim::boot::boot` as
//! in-process, and its own two-slot flash. The world process keeps what is not
//! a robot: the plant, the leader, sensing ("motion capture"), the checkers,
//! the metrics, and the lockstep.
//!
//! ```text
//!  world process (plant, leader, sensing, checkers, radio model, lockstep)
//!     │ Tick {pose, neighbours, leader} / Round {deliver these tags}    ▲ Reply {records written,
//!     ▼ (codec::Request, one UDP datagram per robot)                   │  frames sent, events, wheels}
//!  robot 0 ───── PeerFrame (postcard firmware frame + Tag) ─────▶ robot 1 ...   (UDP, peer to peer)
//! ```
//!
//! # Exactly the in-process run
//!
//! With loopback as the only network, a seed gives byte-identical trace.csv,
//! events.csv and summary.json (but its wall time) with either transport; a
//! test checks it. That needs every firmware call in the same order with the
//! same arguments. The world drives the same phases as `swarm_sim::World::step`:
//!
//! 1. `Tick` to every live robot: `begin_tick`, then delivery round 0's drain
//!    (persist, each followed by a flash read-back; transmit; events).
//! 2. The world processes the replies in robot-id order exactly as the
//!    in-process drain does: mirror the flash record and run the ownership
//!    checker after every write, hand every frame copy to the same seeded radio
//!    model (`network::Network`: range, loss, latency, partitions, duplicates
//!    of the scenario), pass events to the proposition checker. So the radio
//!    model still decides *whether and when* a frame arrives; UDP carries it.
//! 3. `Round r` to each robot that has frames due or did something last round:
//!    `handle_frame` for the listed tags in the radio's delivery order, then
//!    drain. A robot whose drain did nothing and that receives nothing would do
//!    nothing again, so it is not asked. Repeat until a round moves nothing.
//! 4. Wheels: every reply carries the output of `control(now, sensors)` run on
//!    a *copy* of the agent after that request. The world uses each robot's
//!    latest one; the robot adopts the copy when the next tick starts. That is
//!    the same call sequence as "control after the last round", without a
//!    fourth round trip per tick.
//!
//! A peer datagram is named by its [`codec::Tag`] (tick, round, sender, index
//! in the sender's `poll_transmit` order). The receiver keeps datagrams until
//! the world lists their tags, so the moment a datagram happens to arrive
//! never changes what the firmware sees.
//!
//! # Loss, and what is not exact
//!
//! `--udp-drop P` drops each outgoing peer datagram at the sender's socket with
//! a seeded probability (one ChaCha8 stream per robot, from the run's seed, so
//! a dropped run is reproducible too). The firmware is not told: the receiver
//! simply never hands that frame to `handle_frame`, and the protocol recovers
//! by its timer-driven retransmissions. The socket wrapper does tell the
//! lockstep (`codec::Sent::on_air`), so the receiver is not made to wait for a
//! datagram that will never come. A first version let the receiver discover
//! the loss by waiting; on this 2-core machine under load every such wait cost
//! about 10 ms of timer slack, 50 s of wall time for a 120 s, 8-robot run.
//!
//! A datagram lost for any other reason (the kernel, a full buffer) is still
//! caught: a listed tag that has not arrived is waited for up to
//! `--udp-frame-wait-ms`, then the robot goes on without it, as a radio that
//! never heard the frame would. A run with a drop or such a loss is no longer
//! comparable to in-process ([`TransportReport::comparable_to_inproc`]), but
//! its checkers are: the world records a vote position for the proposition
//! checker only if the decider really received that vote.
//!
//! # Failures
//!
//! The world waits at most `--robot-timeout-ms` for any reply (resending the
//! request in between, since a robot answers a repeated request with its
//! cached reply) and notices at once a robot process that exited. Then, per
//! `--on-robot-failure`, it stops with an error naming the robot, or carries
//! on with that robot dead (motors off, like `World::kill`). No robot
//! outlives its world: each is started with `--parent-pid` (the `robot`
//! binary then sets `PR_SET_PDEATHSIG` on Linux) and exits when its stdin, a
//! pipe the world holds, closes; failing both, when the world has been silent
//! for a while.

pub mod codec;
pub mod fleet;
pub mod robot;
pub mod swarm;

use serde::Serialize;
use std::fmt;
use std::io;
use std::path::PathBuf;
use std::time::Duration;
use swarm_sim::{Scenario, ScenarioError};

/// Hash of the sources this binary was built from (see `host-sim/build.rs`):
/// host-sim refuses a `robot` binary built from other sources.
pub fn build_id() -> u64 {
    u64::from_str_radix(env!("HOST_SIM_BUILD_ID"), 16).unwrap_or(0)
}

/// Hash of everything a scenario says, as loaded: world and robots must agree.
pub fn scenario_fingerprint(s: &Scenario) -> u64 {
    firmware::digest::Digest::of(format!("{s:?}").as_bytes())
}

/// What the world does when a robot process dies or stops answering.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum OnFailure {
    /// Stop the run with an error naming the robot.
    Stop,
    /// Carry on with that robot dead: motors off, no longer asked anything.
    Continue,
}

/// A fault injected into the robot processes, for tests of failure handling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProcessFault {
    /// The robot.
    pub robot: usize,
    /// From the first tick at or after this simulated time.
    pub at_s: f64,
}

/// A `ROBOT@SECONDS` value that does not parse; holds the text as given.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BadProcessFault(pub String);

impl fmt::Display for BadProcessFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "`{}`: expected ROBOT@SECONDS, e.g. 3@5.0", self.0)
    }
}

impl std::error::Error for BadProcessFault {}

impl std::str::FromStr for ProcessFault {
    type Err = BadProcessFault;

    /// `ID@T`, e.g. `3@5.0`: robot 3 at t = 5 s.
    fn from_str(s: &str) -> Result<Self, BadProcessFault> {
        let bad = || BadProcessFault(s.to_string());
        let (r, t) = s.split_once('@').ok_or_else(bad)?;
        let robot = r.trim().parse().map_err(|_| bad())?;
        let at_s: f64 = t.trim().parse().map_err(|_| bad())?;
        if !at_s.is_finite() || at_s < 0.0 {
            return Err(bad());
        }
        Ok(ProcessFault { robot, at_s })
    }
}

/// How to run the robots as processes.
#[derive(Clone, Debug, PartialEq)]
pub struct UdpConfig {
    /// The `robot` binary.
    pub robot_bin: PathBuf,
    /// The scenario file each robot loads (with `seed` below).
    pub scenario_path: PathBuf,
    /// 0: the OS picks every port. Otherwise the world binds this port and
    /// robot i binds `base_port + 1 + i`.
    pub base_port: u16,
    /// Longest wait for any one reply.
    pub robot_timeout: Duration,
    /// What a failed robot process does to the run.
    pub on_failure: OnFailure,
    /// Probability of dropping each outgoing peer datagram at the socket.
    pub drop_probability: f64,
    /// Longest wait for a listed peer datagram before it counts as lost.
    pub frame_wait: Duration,
    /// Robot processes to kill (SIGKILL, from outside) at a given time.
    pub kill: Vec<ProcessFault>,
    /// Robot processes that stop answering (but stay alive) at a given time.
    pub hang: Vec<ProcessFault>,
}

impl UdpConfig {
    /// Defaults for a scenario file and robot binary.
    pub fn new(robot_bin: PathBuf, scenario_path: PathBuf) -> Self {
        UdpConfig {
            robot_bin,
            scenario_path,
            base_port: 0,
            robot_timeout: Duration::from_millis(2000),
            on_failure: OnFailure::Stop,
            drop_probability: 0.0,
            frame_wait: Duration::from_millis(50),
            kill: Vec::new(),
            hang: Vec::new(),
        }
    }

    /// Every knob in range, and every robot named exists.
    pub fn validate(&self, robots: usize) -> Result<(), ConfigError> {
        if !(0.0..=1.0).contains(&self.drop_probability) {
            return Err(ConfigError::DropProbability(self.drop_probability));
        }
        if self.robot_timeout.is_zero() {
            return Err(ConfigError::ZeroTimeout);
        }
        if self.base_port != 0 && u32::from(self.base_port) + robots as u32 > 65_535 {
            return Err(ConfigError::PortRange {
                base_port: self.base_port,
                robots,
            });
        }
        for f in self.kill.iter().chain(&self.hang) {
            if f.robot >= robots {
                return Err(ConfigError::UnknownRobot { robot: f.robot, robots });
            }
        }
        Ok(())
    }
}

/// A [`UdpConfig`] knob out of range ([`UdpConfig::validate`]).
#[derive(Clone, Debug, PartialEq)]
pub enum ConfigError {
    /// `--udp-drop` outside [0, 1].
    DropProbability(f64),
    /// `--robot-timeout-ms 0`.
    ZeroTimeout,
    /// `--udp-base-port` too high for one port per robot after it.
    PortRange {
        /// The base port.
        base_port: u16,
        /// Robots in the swarm.
        robots: usize,
    },
    /// A `--udp-kill` or `--udp-hang` fault names a robot the swarm does not have.
    UnknownRobot {
        /// The robot named.
        robot: usize,
        /// Robots in the swarm.
        robots: usize,
    },
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            ConfigError::DropProbability(p) => write!(f, "--udp-drop {p} must be in [0, 1]"),
            ConfigError::ZeroTimeout => f.write_str("--robot-timeout-ms must be at least 1"),
            ConfigError::PortRange { base_port, robots } => write!(
                f,
                "--udp-base-port {base_port} leaves no room for {robots} robots (ports {base_port}..={} must be at most 65535)",
                u32::from(base_port) + robots as u32
            ),
            ConfigError::UnknownRobot { robot, robots } => {
                write!(f, "fault names robot {robot}, but the swarm has {robots} robots")
            }
        }
    }
}

impl std::error::Error for ConfigError {}

/// Why the robot processes could not be started.
#[derive(Debug)]
pub enum StartError {
    /// The scenario is unusable (before any process starts).
    Scenario(ScenarioError),
    /// A knob is out of range.
    Config(ConfigError),
    /// No robot binary at the path.
    RobotBinary(PathBuf),
    /// The world's socket cannot bind.
    BindWorld {
        /// The address.
        addr: String,
        /// Why.
        source: io::Error,
    },
    /// A robot process cannot be spawned.
    Spawn {
        /// The robot.
        robot: usize,
        /// Why.
        source: io::Error,
    },
    /// A robot process said why it cannot run (its port is taken, ...).
    Robot {
        /// The robot.
        robot: usize,
        /// Its words.
        message: String,
    },
    /// A robot process exited during start-up.
    Exited {
        /// The robot.
        robot: usize,
        /// Its exit status.
        status: String,
    },
    /// A robot process did not say hello in time.
    Silent {
        /// The robot.
        robot: usize,
        /// How long the world waited.
        waited: Duration,
    },
    /// The robot binary was built from other sources than this host-sim.
    Stale {
        /// The binary.
        path: PathBuf,
    },
    /// A robot loaded a different scenario from the one the world runs.
    ScenarioMismatch {
        /// The robot.
        robot: usize,
    },
    /// A socket error.
    Io(io::Error),
}

impl fmt::Display for StartError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StartError::Scenario(e) => write!(f, "{e}"),
            StartError::Config(e) => write!(f, "{e}"),
            StartError::RobotBinary(p) => write!(
                f,
                "no robot binary at {}: build it with `cargo build --release -p host-sim --bins`, or pass --robot-bin",
                p.display()
            ),
            StartError::BindWorld { addr, source } => write!(
                f,
                "cannot bind the world's UDP socket {addr}: {source}; choose another --udp-base-port, or 0 to let the OS pick"
            ),
            StartError::Spawn { robot, source } => write!(f, "cannot start robot {robot}'s process: {source}"),
            StartError::Robot { robot, message } => write!(f, "robot {robot} could not start: {message}"),
            StartError::Exited { robot, status } => {
                write!(f, "robot {robot}'s process exited during start-up ({status})")
            }
            StartError::Silent { robot, waited } => write!(
                f,
                "robot {robot}'s process did not report in within {} ms",
                waited.as_millis()
            ),
            StartError::Stale { path } => write!(
                f,
                "the robot binary {} was built from other sources than this host-sim; rebuild both with `cargo build --release -p host-sim --bins`",
                path.display()
            ),
            StartError::ScenarioMismatch { robot } => write!(
                f,
                "robot {robot} loaded a different scenario from the one the world runs (a scenario override not passed on to the robots?)"
            ),
            StartError::Io(e) => write!(f, "UDP socket error: {e}"),
        }
    }
}

impl std::error::Error for StartError {}

impl From<ScenarioError> for StartError {
    fn from(e: ScenarioError) -> Self {
        StartError::Scenario(e)
    }
}

/// A robot process that failed during the run.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotFailure {
    /// The robot.
    pub robot: usize,
    /// Its process id.
    pub pid: u32,
    /// What happened.
    pub what: FailureKind,
}

/// How a robot process failed.
#[derive(Clone, Debug, PartialEq)]
pub enum FailureKind {
    /// The process exited; its status.
    Exited(String),
    /// No reply within the timeout.
    NoReply(Duration),
    /// The request could not even be sent.
    Send(String),
}

impl fmt::Display for RobotFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (robot, pid) = (self.robot, self.pid);
        match &self.what {
            FailureKind::Exited(status) => write!(f, "robot {robot}'s process (pid {pid}) died ({status})"),
            FailureKind::NoReply(waited) => write!(
                f,
                "robot {robot}'s process (pid {pid}) did not answer within {} ms (--robot-timeout-ms)",
                waited.as_millis()
            ),
            FailureKind::Send(e) => write!(f, "cannot send to robot {robot}'s process (pid {pid}): {e}"),
        }
    }
}

/// One robot failure the run carried on after.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct FailureNote {
    /// The robot.
    pub robot: usize,
    /// Simulated time of the tick in which it was noticed.
    pub t_s: f64,
    /// What happened.
    pub what: String,
}

/// What the UDP transport did in one run (`transport.json`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct TransportReport {
    /// Robot processes started.
    pub robot_processes: usize,
    /// Control requests sent (first copies).
    pub requests: u64,
    /// Control requests sent again after a silence.
    pub request_resends: u64,
    /// Replies that answered nothing pending (late copies after a resend).
    pub stale_replies: u64,
    /// Datagrams at the world's socket that did not decode or came from an unknown address.
    pub garbled_at_world: u64,
    /// Peer datagrams the robots handed to their sockets.
    pub peer_sent: u64,
    /// Peer datagrams dropped at the sockets by `--udp-drop`.
    pub peer_dropped: u64,
    /// Peer datagrams a socket refused to send.
    pub peer_send_errors: u64,
    /// Peer datagrams received.
    pub peer_received: u64,
    /// Datagrams at robot sockets that did not decode or came from an unknown address.
    pub garbled_at_robots: u64,
    /// Frames the radio model delivered whose datagram the injected loss ate
    /// (the receiver's firmware never sees them).
    pub frames_dropped: u64,
    /// Frames the radio model delivered whose datagram never reached the
    /// receiver for any other reason (waited out for `--udp-frame-wait-ms`).
    pub frames_missing: u64,
    /// Received peer datagrams that expired unused (the radio model dropped the frame).
    pub expired_unused: u64,
    /// Robots that failed, and when.
    pub failures: Vec<FailureNote>,
    /// Robots whose counters are missing from the totals (they failed).
    pub robots_without_stats: Vec<usize>,
    /// No drop injected, nothing lost, no failure: the run must equal `--transport inproc`.
    pub comparable_to_inproc: bool,
}
