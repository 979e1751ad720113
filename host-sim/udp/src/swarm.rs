//! The world's side of the UDP transport: starts the robot processes, sends
//! them requests, collects their replies, and notices a process that died or
//! hangs. It knows nothing of ticks or checkers (that is `world::remote`).
//!
//! One socket on 127.0.0.1 talks to every robot. A batch of requests goes out
//! at once and the robots work in parallel; [`Swarm::call`] returns when every
//! robot of the batch has answered or failed, never later than the robot
//! timeout (plus one poll interval).

use super::codec::{self, Body, Request, RobotStats, Start, ToWorld};
use super::{FailureKind, RobotFailure, StartError, TransportReport, UdpConfig, build_id, scenario_fingerprint};
use protocol::record::DurableRecord;
use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use swarm_sim::Scenario;

/// How often the world looks at its pending requests while none is answered:
/// a dead process is noticed within this, and it bounds each blocking receive.
const POLL: Duration = Duration::from_millis(5);

/// Robots say hello every this often until they are started (robot side).
pub(crate) const HELLO_EVERY: Duration = Duration::from_millis(200);

/// One robot's answer.
#[derive(Debug)]
// One per request and reply, moved a few times: its size costs nothing.
#[allow(clippy::large_enum_variant)]
pub enum Answer {
    /// To Start, Tick or Round.
    Reply(codec::Reply),
    /// To Shutdown.
    Bye(RobotStats),
}

/// One robot process.
struct Proc {
    /// None once reaped.
    child: Option<Child>,
    pid: u32,
    /// Where its socket is, from its hello.
    addr: Option<SocketAddr>,
    /// Last request number used.
    seq: u32,
}

/// A request waiting for its answer.
struct Pending {
    robot: usize,
    seq: u32,
    bytes: Vec<u8>,
    first_sent: Instant,
    last_sent: Instant,
}

/// The robot processes of one run.
pub struct Swarm {
    socket: UdpSocket,
    procs: Vec<Proc>,
    buf: Vec<u8>,
    robot_timeout: Duration,
    resend_after: Duration,
    counters: TransportReport,
}

impl Swarm {
    /// Spawns one robot process per robot, waits until each has reported in
    /// with the same build and scenario, and starts each from its record.
    pub fn start(cfg: &UdpConfig, scenario: &Scenario, records: &[DurableRecord]) -> Result<Swarm, StartError> {
        let n = scenario.robots;
        cfg.validate(n).map_err(StartError::Config)?;
        if !cfg.robot_bin.is_file() {
            return Err(StartError::RobotBinary(cfg.robot_bin.clone()));
        }
        let want = SocketAddr::from(([127, 0, 0, 1], cfg.base_port));
        let socket = UdpSocket::bind(want).map_err(|source| StartError::BindWorld {
            addr: want.to_string(),
            source,
        })?;
        socket.set_read_timeout(Some(POLL)).map_err(StartError::Io)?;
        let world = socket.local_addr().map_err(StartError::Io)?;
        let startup = cfg.robot_timeout.max(Duration::from_secs(10));
        let idle_exit = (startup * 3).max(Duration::from_secs(30));
        let mut swarm = Swarm {
            socket,
            procs: Vec::with_capacity(n),
            buf: vec![0u8; codec::MAX_DATAGRAM + 1],
            robot_timeout: cfg.robot_timeout,
            resend_after: (cfg.robot_timeout / 4).max(Duration::from_millis(50)),
            counters: TransportReport {
                robot_processes: n,
                ..TransportReport::default()
            },
        };
        for i in 0..n {
            let port = if cfg.base_port == 0 {
                0
            } else {
                cfg.base_port as usize + 1 + i
            };
            let child = Command::new(&cfg.robot_bin)
                .arg("--id")
                .arg(i.to_string())
                .arg("--world")
                .arg(world.to_string())
                .arg("--port")
                .arg(port.to_string())
                .arg("--scenario")
                .arg(&cfg.scenario_path)
                .arg("--seed")
                .arg(scenario.seed.to_string())
                .arg("--idle-exit-ms")
                .arg(idle_exit.as_millis().to_string())
                // No orphans: the robot dies with this process, however it
                // ends (`--parent-pid`: PR_SET_PDEATHSIG on Linux), and exits
                // when the pipe on its stdin closes, which the kernel does
                // when this process dies (the portable backstop). The pipe's
                // write end lives in `child` until the robot is reaped.
                .arg("--parent-pid")
                .arg(std::process::id().to_string())
                .stdin(Stdio::piped())
                .stdout(Stdio::null())
                .stderr(Stdio::inherit())
                .spawn()
                .map_err(|source| StartError::Spawn { robot: i, source })?;
            // From here on, Drop reaps what was spawned if start-up fails.
            swarm.procs.push(Proc {
                pid: child.id(),
                child: Some(child),
                addr: None,
                seq: 0,
            });
        }
        swarm.await_hellos(scenario_fingerprint(scenario), startup, cfg)?;
        let ports: Vec<u16> = swarm.procs.iter().map(|p| p.addr.map_or(0, |a| a.port())).collect();
        let net = scenario.exchange.net;
        // A datagram is kept as long as the radio model may still deliver it.
        let keep_us = net.latency.as_micros() + net.jitter.as_micros() + 2 * scenario.dt.as_micros();
        let batch = (0..n)
            .map(|i| {
                let hang = cfg
                    .hang
                    .iter()
                    .filter(|f| f.robot == i)
                    .map(|f| f.at_s)
                    .reduce(f64::min);
                let start = Start {
                    ports: ports.clone(),
                    record: records[i],
                    drop_probability: cfg.drop_probability,
                    drop_seed: scenario.seed ^ 0x7564_7064_726f_7021,
                    frame_wait_us: cfg.frame_wait.as_micros() as u64,
                    keep_us,
                    hang_at_us: hang.map(|t| (t * 1e6).round() as u64),
                };
                (i, Body::Start(start))
            })
            .collect();
        for (robot, r) in swarm.call(batch) {
            match r {
                Ok(_) => {}
                Err(RobotFailure {
                    what: FailureKind::Exited(status),
                    ..
                }) => return Err(StartError::Exited { robot, status }),
                Err(_) => {
                    return Err(StartError::Silent {
                        robot,
                        waited: cfg.robot_timeout,
                    });
                }
            }
        }
        Ok(swarm)
    }

    /// Waits for every robot's hello; refuses a stale build or another scenario.
    fn await_hellos(&mut self, fingerprint: u64, startup: Duration, cfg: &UdpConfig) -> Result<(), StartError> {
        let started = Instant::now();
        loop {
            let Some(first_missing) = self.procs.iter().position(|p| p.addr.is_none()) else {
                return Ok(());
            };
            match self.socket.recv_from(&mut self.buf) {
                Ok((len, src)) => match codec::decode::<ToWorld>(&self.buf[..len]) {
                    Ok(ToWorld::Hello(h)) if (h.id as usize) < self.procs.len() => {
                        if h.build != build_id() {
                            return Err(StartError::Stale {
                                path: cfg.robot_bin.clone(),
                            });
                        }
                        if h.scenario != fingerprint {
                            return Err(StartError::ScenarioMismatch { robot: h.id as usize });
                        }
                        self.procs[h.id as usize].addr = Some(src);
                    }
                    Ok(ToWorld::StartFailed { id, message }) => {
                        return Err(StartError::Robot {
                            robot: id as usize,
                            message,
                        });
                    }
                    _ => self.counters.garbled_at_world += 1,
                },
                Err(e) if is_timeout(&e) => {}
                Err(e) => return Err(StartError::Io(e)),
            }
            for i in 0..self.procs.len() {
                if self.procs[i].addr.is_none()
                    && let Some(status) = self.exit_status(i)
                {
                    // Its last words may still be queued: a robot says why before it exits.
                    return Err(self.last_words(i).unwrap_or(StartError::Exited { robot: i, status }));
                }
            }
            if started.elapsed() > startup {
                return Err(StartError::Silent {
                    robot: first_missing,
                    waited: startup,
                });
            }
        }
    }

    /// A `StartFailed` from robot `i` still in the socket, if any.
    fn last_words(&mut self, i: usize) -> Option<StartError> {
        for _ in 0..64 {
            let (len, _) = self.socket.recv_from(&mut self.buf).ok()?;
            if let Ok(ToWorld::StartFailed { id, message }) = codec::decode::<ToWorld>(&self.buf[..len])
                && id as usize == i
            {
                return Some(StartError::Robot { robot: i, message });
            }
        }
        None
    }

    /// Sends each request of the batch and waits for every answer. A robot
    /// that exits, or stays silent for the robot timeout (its request resent
    /// meanwhile), comes back as a [`RobotFailure`]. Answers are in robot order.
    pub fn call(&mut self, batch: Vec<(usize, Body)>) -> Vec<(usize, Result<Answer, RobotFailure>)> {
        let mut out = Vec::with_capacity(batch.len());
        let mut pending = Vec::with_capacity(batch.len());
        for (robot, body) in batch {
            let Some(p) = self.procs.get_mut(robot) else {
                continue;
            };
            p.seq += 1;
            let req = Request { seq: p.seq, body };
            let fail = |what| RobotFailure {
                robot,
                pid: p.pid,
                what,
            };
            let bytes = match codec::to_vec(&req) {
                Ok(b) => b,
                Err(e) => {
                    out.push((robot, Err(fail(FailureKind::Send(e.to_string())))));
                    continue;
                }
            };
            let sent = match p.addr {
                Some(addr) => self.socket.send_to(&bytes, addr).map(|_| ()),
                None => Err(io::Error::other("it never reported its address")),
            };
            if let Err(e) = sent {
                out.push((robot, Err(fail(FailureKind::Send(e.to_string())))));
                continue;
            }
            self.counters.requests += 1;
            let now = Instant::now();
            pending.push(Pending {
                robot,
                seq: req.seq,
                bytes,
                first_sent: now,
                last_sent: now,
            });
        }
        let mut last_check = Instant::now();
        while !pending.is_empty() {
            // A robot may send its last answer (a Bye) and exit at once: its
            // death is only taken as a failure once the socket has been read
            // empty, so an answer already queued is never lost to that race.
            let mut drained = false;
            match self.socket.recv_from(&mut self.buf) {
                Ok((len, src)) => {
                    let answer = match codec::decode::<ToWorld>(&self.buf[..len]) {
                        Ok(ToWorld::Reply(r)) => Some((r.id, r.seq, Answer::Reply(r))),
                        Ok(ToWorld::Bye { id, seq, stats }) => Some((id, seq, Answer::Bye(stats))),
                        // A hello repeated before its Start arrived.
                        Ok(ToWorld::Hello(_)) => None,
                        Ok(ToWorld::StartFailed { .. }) | Err(_) => {
                            self.counters.garbled_at_world += 1;
                            None
                        }
                    };
                    if let Some((id, seq, answer)) = answer {
                        let from_robot = self.procs.get(id as usize).is_some_and(|p| p.addr == Some(src));
                        match pending.iter().position(|p| p.robot == id as usize && p.seq == seq) {
                            Some(k) if from_robot => {
                                let p = pending.swap_remove(k);
                                out.push((p.robot, Ok(answer)));
                            }
                            _ if from_robot => self.counters.stale_replies += 1,
                            _ => self.counters.garbled_at_world += 1,
                        }
                    }
                }
                Err(e) if is_timeout(&e) => drained = true,
                // Other receive errors (e.g. an ICMP error surfacing) say nothing
                // about a particular robot; the checks below still bound the wait.
                Err(_) => self.counters.garbled_at_world += 1,
            }
            if last_check.elapsed() >= POLL {
                last_check = Instant::now();
                self.check(&mut pending, &mut out, drained);
            }
        }
        out.sort_by_key(|(robot, _)| *robot);
        out
    }

    /// Fails pending requests of dead or silent robots; resends the others'.
    /// A dead robot is failed only when the socket was just read `drained`
    /// (its answer, if it sent one before exiting, would have been read).
    fn check(
        &mut self,
        pending: &mut Vec<Pending>,
        out: &mut Vec<(usize, Result<Answer, RobotFailure>)>,
        drained: bool,
    ) {
        let mut k = 0;
        while k < pending.len() {
            let robot = pending[k].robot;
            let exited = if drained { self.exit_status(robot) } else { None };
            let what = if let Some(status) = exited {
                Some(FailureKind::Exited(status))
            } else if pending[k].first_sent.elapsed() > self.robot_timeout {
                Some(FailureKind::NoReply(self.robot_timeout))
            } else {
                if pending[k].last_sent.elapsed() >= self.resend_after
                    && let Some(addr) = self.procs[robot].addr
                {
                    // Lost requests are resent; the robot answers a repeat from its cache.
                    let _ = self.socket.send_to(&pending[k].bytes, addr);
                    pending[k].last_sent = Instant::now();
                    self.counters.request_resends += 1;
                }
                None
            };
            match what {
                Some(what) => {
                    let p = pending.swap_remove(k);
                    let pid = self.procs[robot].pid;
                    out.push((p.robot, Err(RobotFailure { robot, pid, what })));
                }
                None => k += 1,
            }
        }
    }

    /// The exit status of robot `i`'s process, if it has exited.
    fn exit_status(&mut self, i: usize) -> Option<String> {
        let child = self.procs.get_mut(i)?.child.as_mut()?;
        match child.try_wait() {
            Ok(Some(status)) => Some(status.to_string()),
            Ok(None) => None,
            Err(e) => Some(format!("cannot query its status: {e}")),
        }
    }

    /// Sends SIGKILL to robot `i`'s process, as a crash from outside would
    /// (fault injection). Nothing else changes: the world notices as it would
    /// notice any death.
    pub fn kill_process(&mut self, i: usize) {
        if let Some(c) = self.procs.get_mut(i).and_then(|p| p.child.as_mut()) {
            let _ = c.kill();
        }
    }

    /// Ends robot `i`'s process for good (after a failure) and reaps it.
    pub fn retire(&mut self, i: usize) {
        if let Some(mut c) = self.procs.get_mut(i).and_then(|p| p.child.take()) {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// Asks every robot in `robots` to exit and collects its counters; then
    /// reaps every process (killing any that lingers).
    pub fn shutdown(&mut self, robots: &[usize]) -> Vec<(usize, RobotStats)> {
        let batch = robots
            .iter()
            .filter(|&&i| self.procs.get(i).is_some_and(|p| p.child.is_some()))
            .map(|&i| (i, Body::Shutdown))
            .collect();
        let stats = self
            .call(batch)
            .into_iter()
            .filter_map(|(i, a)| match a {
                Ok(Answer::Bye(s)) => Some((i, s)),
                _ => None,
            })
            .collect();
        self.reap(Duration::from_secs(1));
        stats
    }

    /// Waits up to `grace` for every process to exit, then kills the rest.
    fn reap(&mut self, grace: Duration) {
        let started = Instant::now();
        for p in &mut self.procs {
            let Some(mut c) = p.child.take() else {
                continue;
            };
            while started.elapsed() < grace && matches!(c.try_wait(), Ok(None)) {
                std::thread::sleep(Duration::from_millis(2));
            }
            if !matches!(c.try_wait(), Ok(Some(_))) {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }

    /// The counters of the world's side.
    pub fn counters(&self) -> &TransportReport {
        &self.counters
    }

    /// Process id of robot `i`.
    pub fn pid(&self, i: usize) -> Option<u32> {
        self.procs.get(i).map(|p| p.pid)
    }
}

impl Drop for Swarm {
    /// No robot process outlives its world: whatever is left is killed and reaped.
    fn drop(&mut self) {
        self.reap(Duration::ZERO);
    }
}

/// A receive that timed out (the two kinds Unix and Windows report).
pub(crate) fn is_timeout(e: &io::Error) -> bool {
    matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut)
}

/// An ICMP "port unreachable" for an earlier datagram, surfacing on a later
/// receive (Windows does this for unconnected UDP sockets; Linux does not):
/// a peer that died, not a problem of this socket.
pub(crate) fn is_peer_gone(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::ConnectionRefused | io::ErrorKind::ConnectionReset
    )
}
