//! The tick of [`World::step`] with every agent in its own robot process
//! (`--transport udp`, see [`crate::udp`] for the design).
//!
//! Everything the world does itself is the in-process code: `sense`, the
//! flash mirror and ownership checker (`after_write`), the radio model
//! (`network`), the proposition checker (`on_event`), the metrics and the
//! plant. Only the calls into the agents become requests, batched per phase so
//! the robots work in parallel, and their answers are taken in robot-id order,
//! which is the order in which the in-process world makes the same calls.

use super::{MAX_ROUNDS_PER_TICK, TapEvent, World};
use crate::scenario::Scenario;
use crate::udp::codec::{self, Body, Reply, Round, Tag, Tick};
use crate::udp::swarm::{Answer, Swarm};
use crate::udp::{FailureNote, OnFailure, StartError, TransportReport, UdpConfig};
use firmware::Output;
use protocol::record::DurableRecord;
use protocol::{Instant, RobotId};
use std::collections::{BTreeMap, BTreeSet};

/// A vote position read off the wire, by transaction (as `World::votes`).
type VoteSeen = Option<((u16, u32), [f32; 2])>;

/// The datagram that carries one frame of the radio model.
#[derive(Clone, Copy, Debug)]
struct Carrier {
    to: usize,
    tag: Tag,
    /// False if the injected loss ate it at the sender's socket.
    on_air: bool,
}

/// The robot processes, and what the world knows of them from their replies.
pub(in crate::world) struct Remote {
    swarm: Swarm,
    on_failure: OnFailure,
    drop_probability: f64,
    /// Goal each robot durably owns, as of its latest reply.
    goals: Vec<usize>,
    /// Wheel output of each robot's latest reply.
    outputs: Vec<Output>,
    /// The datagram carrying each frame the radio model holds, by the model's
    /// send-order number, with its receiver.
    tags: BTreeMap<u64, Carrier>,
    /// Processes still to be killed by fault injection, and when.
    kills: Vec<(usize, Instant)>,
    failures: Vec<FailureNote>,
    frames_missing: u64,
    /// Frames the radio model delivered whose datagram the injected loss ate.
    frames_dropped: u64,
    /// Why the run stopped, if a robot failure stopped it.
    stopped: Option<String>,
}

impl Remote {
    pub(in crate::world) fn owned_goal(&self, i: usize) -> usize {
        // Out of range only for a robot that does not exist: its goal is unknown (NaN position).
        self.goals.get(i).copied().unwrap_or(usize::MAX)
    }

    /// Shuts the processes down and adds up what the transport did.
    pub(in crate::world) fn finish(mut self: Box<Self>, _t_end_s: f64) -> TransportReport {
        let n = self.goals.len();
        let all: Vec<usize> = (0..n).collect();
        let stats = self.swarm.shutdown(&all);
        let mut r = self.swarm.counters().clone();
        let mut have = vec![false; n];
        for (i, s) in &stats {
            have[*i] = true;
            r.peer_sent += s.peer_sent;
            r.peer_dropped += s.peer_dropped;
            r.peer_send_errors += s.send_errors;
            r.peer_received += s.peer_received;
            r.garbled_at_robots += s.garbled;
            r.expired_unused += s.expired_unused;
        }
        r.frames_missing = self.frames_missing;
        r.frames_dropped = self.frames_dropped;
        r.robots_without_stats = (0..n).filter(|&i| !have[i]).collect();
        r.failures = std::mem::take(&mut self.failures);
        r.comparable_to_inproc = self.drop_probability == 0.0
            && r.frames_missing == 0
            && r.peer_send_errors == 0
            && r.failures.is_empty()
            && r.robots_without_stats.is_empty();
        r
    }
}

impl World {
    /// A world whose robots each run as a `robot` process, with frames
    /// between them over UDP on 127.0.0.1. The scenario must be the one in
    /// `config.scenario_path` (with its seed): every robot loads it too.
    pub fn with_udp(scenario: Scenario, config: &UdpConfig) -> Result<Self, StartError> {
        let mut w = World::new(scenario)?;
        let records = w
            .records
            .iter()
            .map(|r| r.ok_or_else(|| StartError::Config("an initial record does not encode".into())))
            .collect::<Result<Vec<DurableRecord>, _>>()?;
        let swarm = Swarm::start(config, &w.scenario, &records)?;
        let n = w.plants.len();
        let goals = w.robots.iter().map(|r| r.owned_goal().index()).collect();
        let kills = config
            .kill
            .iter()
            .map(|f| (f.robot, Instant::from_micros((f.at_s * 1e6).round() as u64)))
            .collect();
        // The agents live in the processes from now on.
        w.robots.clear();
        w.remote = Some(Box::new(Remote {
            swarm,
            on_failure: config.on_failure,
            drop_probability: config.drop_probability,
            goals,
            outputs: vec![Output::default(); n],
            tags: BTreeMap::new(),
            kills,
            failures: Vec::new(),
            frames_missing: 0,
            frames_dropped: 0,
            stopped: None,
        }));
        Ok(w)
    }

    /// Why the run stopped, when a robot process failed under `--on-robot-failure stop`.
    pub fn transport_stopped(&self) -> Option<&str> {
        self.remote.as_ref().and_then(|r| r.stopped.as_deref())
    }

    /// Process id of robot `i`, when the robots run as processes.
    pub fn robot_pid(&self, i: usize) -> Option<u32> {
        self.remote.as_ref().and_then(|r| r.swarm.pid(i))
    }

    pub(super) fn step_remote(&mut self) {
        if self.transport_stopped().is_some() {
            return;
        }
        if let Err(why) = self.tick_remote()
            && let Some(r) = self.remote.as_deref_mut()
        {
            r.stopped = Some(why);
        }
    }

    /// One lockstep tick, as `step`: sense, exchange, control, integrate.
    fn tick_remote(&mut self) -> Result<(), String> {
        let now = self.now();
        let t_s = self.t_s();
        self.sense();
        let leader = self.scenario.leader.state_at(t_s);
        self.inject_kills(now);
        if let Some((k, log)) = &mut self.tap
            && let Some(s) = self.sensors.get(*k)
        {
            log.push(TapEvent::BeginTick {
                now,
                pose: s.pose,
                leader,
            });
        }
        let exchange = self.scenario.exchange.enabled;
        let n = self.plants.len();
        let batch = (0..n)
            .filter(|&i| self.alive[i])
            .map(|i| {
                let tick = Tick {
                    now_us: now.micros,
                    pose: codec::pose_to_wire(&self.sensors[i].pose),
                    leader: codec::leader_to_wire(&leader),
                    neighbours: self.offered(i),
                    drain: exchange,
                };
                (i, Body::Tick(tick))
            })
            .collect();
        let replies = self.call(batch, t_s)?;
        if exchange {
            self.rounds(now, t_s, replies)?;
        } else {
            for (i, rep) in replies {
                self.absorb(i, rep, now, t_s);
            }
        }
        let err = self.max_error_m(t_s);
        self.metrics.errors(t_s, err);
        for i in 0..n {
            self.tap_control(now, i);
            if !self.alive[i] {
                // A dead robot's motors are off; it stays where it stopped.
                self.outputs[i] = Output {
                    scale: 1.0,
                    ..Output::default()
                };
                continue;
            }
            let Some(out) = self.remote.as_ref().and_then(|r| r.outputs.get(i).copied()) else {
                continue;
            };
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
        Ok(())
    }

    /// Delivery rounds, as `exchange_rounds`. Round 0's drains came with the
    /// Tick; later rounds go to robots that receive frames or did something in
    /// the round before (any other drain would find nothing to do).
    fn rounds(&mut self, now: Instant, t_s: f64, first: Vec<(usize, Reply)>) -> Result<(), String> {
        let n = self.plants.len();
        let mut replies = first;
        // The previous round's deliveries, in the radio's order.
        let mut due: Vec<(usize, Tag, VoteSeen)> = Vec::new();
        let mut did = vec![false; n];
        for round in 0..MAX_ROUNDS_PER_TICK {
            if round > 0 {
                let batch = self.round_batch(now, round, &due, &did, true);
                replies = self.call(batch, t_s)?;
                self.record_votes(&mut due, &replies);
            }
            if let Some((k, log)) = &mut self.tap
                && self.alive.get(*k).copied().unwrap_or(false)
            {
                log.push(TapEvent::Drain { now });
            }
            did.fill(false);
            for (i, rep) in replies.drain(..) {
                did[i] = self.absorb(i, rep, now, t_s);
            }
            let packets = self.network.take_due(now);
            if packets.is_empty() && !did.contains(&true) {
                return Ok(());
            }
            for p in packets {
                // Every frame entered the radio with its carrier (`absorb`); frames to
                // or from a robot that died were forgotten by both.
                let Some(c) = self.remote.as_deref_mut().and_then(|r| r.tags.remove(&p.seq)) else {
                    continue;
                };
                if !c.on_air {
                    // Lost at the sender's socket: the receiver never hears it.
                    if let Some(r) = self.remote.as_deref_mut() {
                        r.frames_dropped += 1;
                    }
                    continue;
                }
                let mut plain = [0u8; protocol::auth::MAX_SEALED];
                let vote = self.monitor_open(p.to, &p.bytes, &mut plain).and_then(super::yes_vote);
                if let Some((k, log)) = &mut self.tap
                    && *k == p.to.index()
                {
                    log.push(TapEvent::Frame {
                        now,
                        from: p.from,
                        bytes: p.bytes.clone(),
                    });
                }
                due.push((c.to, c.tag, vote));
            }
            if round + 1 == MAX_ROUNDS_PER_TICK {
                self.exchange.round_limit_hits += 1;
                // As in-process: the last deliveries are handled, not drained.
                let batch = self.round_batch(now, round + 1, &due, &vec![false; n], false);
                let replies = self.call(batch, t_s)?;
                self.record_votes(&mut due, &replies);
                for (i, rep) in replies {
                    self.absorb(i, rep, now, t_s);
                }
            }
        }
        Ok(())
    }

    /// One `Round` request per live robot that has frames due or did something.
    fn round_batch(
        &self,
        now: Instant,
        round: usize,
        due: &[(usize, Tag, VoteSeen)],
        did: &[bool],
        drain: bool,
    ) -> Vec<(usize, Body)> {
        let n = self.plants.len();
        let mut deliver: Vec<Vec<Tag>> = vec![Vec::new(); n];
        for (to, tag, _) in due {
            if let Some(d) = deliver.get_mut(*to) {
                d.push(*tag);
            }
        }
        deliver
            .into_iter()
            .enumerate()
            .filter(|(i, d)| self.alive[*i] && (did[*i] || !d.is_empty()))
            .map(|(i, deliver)| {
                let r = Round {
                    now_us: now.micros,
                    round: round as u16,
                    deliver,
                    drain,
                };
                (i, Body::Round(r))
            })
            .collect()
    }

    /// The checker's record of vote positions, in delivery order as in-process
    /// (the decider decides on the first Yes it receives, so the first one
    /// counts), but only for votes that reached their receiver.
    fn record_votes(&mut self, due: &mut Vec<(usize, Tag, VoteSeen)>, replies: &[(usize, Reply)]) {
        // As in process: only votes the decider's link accepted count.
        let missing: BTreeSet<(usize, Tag)> = replies
            .iter()
            .flat_map(|(i, r)| r.missing.iter().chain(&r.refused).map(move |t| (*i, *t)))
            .collect();
        for (to, tag, vote) in due.drain(..) {
            if let Some((key, position_m)) = vote
                && !missing.contains(&(to, tag))
            {
                self.votes.entry(key).or_insert(position_m);
            }
        }
    }

    /// What robot `i` reported, taken as the in-process `drain` takes the
    /// agent's outputs: each record mirrored and checked, each frame handed to
    /// the radio model, each event to the checker. True if it did anything.
    fn absorb(&mut self, i: usize, rep: Reply, now: Instant, t_s: f64) -> bool {
        self.exchange.frames_rejected += u64::from(rep.rejected);
        self.exchange.link.add(&rep.link);
        // Any durable write counts as work done, as in the in-process drain.
        let link_writes = rep.link.sealer_writes;
        let did = !rep.records.is_empty() || !rep.sent.is_empty() || !rep.events.is_empty() || link_writes > 0;
        for rec in rep.records {
            self.records[i] = rec;
            self.after_write(i, now);
        }
        for s in rep.sent {
            // A robot's epoch, as a peer learns it: from its counters.
            if let (Some(env), Some(e)) = (
                protocol::auth::Envelope::parse(&s.frame),
                self.observed_epochs.get_mut(i),
            ) {
                *e = protocol::auth::epoch_of(env.counter);
            }
            let to = RobotId(s.to);
            let d = self.plants.get(to.index()).map_or(f64::INFINITY, |q| {
                let p = &self.plants[i];
                ((p.x_m - q.x_m).powi(2) + (p.y_m - q.y_m).powi(2)).sqrt()
            });
            let first = self.network.next_seq();
            self.network.send(now, RobotId(i as u16), to, &s.frame, d);
            let end = self.network.next_seq();
            if let Some(r) = self.remote.as_deref_mut() {
                for seq in first..end {
                    r.tags.insert(
                        seq,
                        Carrier {
                            to: to.index(),
                            tag: s.tag,
                            on_air: s.on_air,
                        },
                    );
                }
            }
        }
        for ev in rep.events {
            self.on_event(i, ev.into(), t_s);
        }
        if let Some(r) = self.remote.as_deref_mut() {
            r.frames_missing += rep.missing.len() as u64;
            if let Some(g) = r.goals.get_mut(i) {
                *g = rep.owned_goal as usize;
            }
            if let Some(o) = r.outputs.get_mut(i) {
                *o = (&rep.output).into();
            }
        }
        did
    }

    /// Sends a batch and applies `--on-robot-failure` to the robots that failed.
    fn call(&mut self, batch: Vec<(usize, Body)>, t_s: f64) -> Result<Vec<(usize, Reply)>, String> {
        let Some(r) = self.remote.as_deref_mut() else {
            return Err("no robot processes".into());
        };
        let mut replies = Vec::with_capacity(batch.len());
        let mut failed = Vec::new();
        for (i, answer) in r.swarm.call(batch) {
            match answer {
                Ok(Answer::Reply(rep)) => replies.push((i, rep)),
                Ok(Answer::Bye(_)) => failed.push((i, format!("robot {i}'s process said goodbye mid-run"))),
                Err(f) => failed.push((i, f.to_string())),
            }
        }
        let mut dead = Vec::new();
        for (i, what) in failed {
            match r.on_failure {
                OnFailure::Stop => {
                    return Err(format!(
                        "{what} at t = {t_s:.2} s; stopping the run (--on-robot-failure stop)"
                    ));
                }
                OnFailure::Continue => {
                    eprintln!(
                        "warning: {what} at t = {t_s:.2} s; carrying on with robot {i} dead, motors off (--on-robot-failure continue)"
                    );
                    r.swarm.retire(i);
                    r.tags.retain(|_, c| c.to != i && c.tag.from as usize != i);
                    r.failures.push(FailureNote { robot: i, t_s, what });
                    dead.push(i);
                }
            }
        }
        for i in dead {
            self.kill(i);
        }
        Ok(replies)
    }

    /// Fault injection: SIGKILL the processes due to die by now.
    fn inject_kills(&mut self, now: Instant) {
        if let Some(r) = self.remote.as_deref_mut() {
            let (due, later): (Vec<_>, Vec<_>) = r.kills.iter().partition(|(_, at)| *at <= now);
            r.kills = later;
            for (i, _) in due {
                r.swarm.kill_process(i);
            }
        }
    }

    /// The neighbour positions `sense` offered robot `k`, in the order it
    /// offered them (robot id order; robots that failed for good are off the
    /// floor), for the robot to offer its own set.
    fn offered(&self, k: usize) -> Vec<[f32; 2]> {
        let range2 = self.scenario.sensing_range_m * self.scenario.sensing_range_m;
        let a = self.plants[k];
        self.plants
            .iter()
            .enumerate()
            // Bit for bit the distance `sense` computes ((a-b)² = (b-a)² in IEEE arithmetic).
            .filter(|&(j, b)| j != k && self.alive[j] && (a.x_m - b.x_m).powi(2) + (a.y_m - b.y_m).powi(2) <= range2)
            .map(|(j, _)| {
                let p = self.sensors[j].pose;
                [p.x_m, p.y_m]
            })
            .collect()
    }
}
