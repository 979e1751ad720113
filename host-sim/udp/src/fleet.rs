//! The robot processes as a [`Fleet`]: the phases of `World::step` with
//! every agent in its own `robot` process (see the crate doc for the design).
//!
//! Everything the world does itself is the in-process code: sensing, the
//! flash mirror and ownership checker, the radio model, the proposition
//! checker, the metrics and the plant. Only the calls into the agents become
//! requests, batched per phase so the robots work in parallel, and their
//! answers are taken in robot-id order, which is the order in which the
//! in-process fleet makes the same calls.

use crate::codec::{Body, Reply, Round, Tag, Tick};
use crate::swarm::{Answer, Swarm};
use crate::{FailureNote, OnFailure, StartError, TransportReport, UdpConfig};
use firmware::Output;
use firmware::agent::{BootRecords, RecordKind};
use protocol::record::DurableRecord;
use protocol::{GoalId, Instant, RobotId};
use std::collections::{BTreeMap, BTreeSet};
use swarm_sim::fleet::{Fleet, FleetError, Reception, RoundView, Sink, TickView};
use swarm_sim::time::Seconds;
use swarm_sim::world::LinkStats;
use swarm_sim::{Scenario, World};

/// The datagram that carries one frame of the radio model.
#[derive(Clone, Copy, Debug)]
struct Carrier {
    to: usize,
    tag: Tag,
    /// False if the injected loss ate it at the sender's socket.
    on_air: bool,
}

/// The robot processes, and what the world knows of them from their replies.
pub struct UdpFleet {
    swarm: Swarm,
    on_failure: OnFailure,
    drop_probability: f64,
    sensing_range_m: f64,
    /// Goal each robot durably owns, as of its latest reply.
    goals: Vec<GoalId>,
    /// Wheel output of each robot's latest reply.
    outputs: Vec<Output>,
    /// Each robot's link salt, as its latest reply reported it with a frame.
    salts: Vec<u32>,
    /// Robots that did work in the last phase (only they, and robots with
    /// frames due, are asked in the next round: any other would do nothing).
    did: Vec<bool>,
    /// Robots retired after a failure.
    retired: Vec<bool>,
    /// Requests of this tick so far (0: the tick itself); names the frames
    /// the robots send in it (`codec::Tag`).
    round: u16,
    /// The datagram carrying each frame the radio model holds, by the model's
    /// send-order number, with its receiver.
    tags: BTreeMap<u64, Carrier>,
    /// Processes still to be killed by fault injection, and when.
    kills: Vec<(usize, Instant)>,
    failures: Vec<FailureNote>,
    frames_missing: u64,
    /// Frames the radio model delivered whose datagram the injected loss ate.
    frames_dropped: u64,
}

/// A world whose robots each run as a `robot` process, with frames between
/// them over UDP on 127.0.0.1. The scenario must be the one in
/// `config.scenario_path` (with its seed): every robot loads it too.
pub fn world(scenario: Scenario, config: &UdpConfig) -> Result<World, StartError> {
    World::with_fleet(scenario, |s, boots| {
        UdpFleet::start(s, config, boots).map(|f| Box::new(f) as Box<dyn Fleet>)
    })
}

impl UdpFleet {
    /// Starts one process per robot, each booting from its record in `boots`.
    pub fn start(scenario: &Scenario, config: &UdpConfig, boots: &[BootRecords]) -> Result<Self, StartError> {
        let records: Vec<DurableRecord> = boots.iter().map(|b| b.swap).collect();
        let swarm = Swarm::start(config, scenario, &records)?;
        let n = boots.len();
        let kills = config
            .kill
            .iter()
            .map(|f| (f.robot, Instant::from_micros((f.at_s * 1e6).round() as u64)))
            .collect();
        Ok(UdpFleet {
            swarm,
            on_failure: config.on_failure,
            drop_probability: config.drop_probability,
            sensing_range_m: scenario.sensing_range_m,
            goals: records.iter().map(|r| r.goal).collect(),
            outputs: vec![Output::default(); n],
            // Each robot's first salt, from its boot's entropy, until its replies report it.
            salts: boots.iter().map(|b| protocol::auth::salt_of(b.entropy, 0)).collect(),
            did: vec![false; n],
            retired: vec![false; n],
            round: 0,
            tags: BTreeMap::new(),
            kills,
            failures: Vec::new(),
            frames_missing: 0,
            frames_dropped: 0,
        })
    }

    /// Sends a batch and applies `--on-robot-failure` to the robots that failed.
    fn call(
        &mut self,
        batch: Vec<(usize, Body)>,
        t_s: f64,
        sink: &mut dyn Sink,
    ) -> Result<Vec<(usize, Reply)>, FleetError> {
        let mut replies = Vec::with_capacity(batch.len());
        let mut failed = Vec::new();
        for (i, answer) in self.swarm.call(batch) {
            match answer {
                Ok(Answer::Reply(rep)) => replies.push((i, rep)),
                Ok(Answer::Bye(_)) => failed.push((i, format!("robot {i}'s process said goodbye mid-run"))),
                Err(f) => failed.push((i, f.to_string())),
            }
        }
        for (i, what) in failed {
            match self.on_failure {
                OnFailure::Stop => {
                    return Err(FleetError(format!(
                        "{what} at t = {t_s:.2} s; stopping the run (--on-robot-failure stop)"
                    )));
                }
                OnFailure::Continue => {
                    eprintln!(
                        "warning: {what} at t = {t_s:.2} s; carrying on with robot {i} dead, motors off (--on-robot-failure continue)"
                    );
                    self.swarm.retire(i);
                    self.tags.retain(|_, c| c.to != i && c.tag.from as usize != i);
                    self.failures.push(FailureNote { robot: i, t_s, what });
                    if let Some(r) = self.retired.get_mut(i) {
                        *r = true;
                    }
                    sink.failed(i);
                }
            }
        }
        Ok(replies)
    }

    /// What robot `i` reported, taken as the in-process drain takes the
    /// agent's outputs: each record mirrored and checked, each frame handed to
    /// the radio model, each event to the checker. True if it did anything.
    fn absorb(&mut self, i: usize, rep: Reply, sink: &mut dyn Sink) -> bool {
        // The robot counts its own writes; the sink counts them from `wrote`.
        let link = LinkStats {
            swap_writes: 0,
            sealer_writes: 0,
            ..rep.link
        };
        sink.tally(&link, u64::from(rep.rejected));
        // Any durable write counts as work done, as in the in-process drain.
        let did =
            !rep.records.is_empty() || !rep.sent.is_empty() || !rep.events.is_empty() || rep.link.sealer_writes > 0;
        for _ in 0..rep.link.sealer_writes {
            sink.wrote(i, RecordKind::Sealer, None);
        }
        for rec in rep.records {
            sink.wrote(i, RecordKind::Swap, rec);
        }
        for s in rep.sent {
            // A robot's salt, as its reply reports it with each frame.
            if let Some(e) = self.salts.get_mut(i) {
                *e = s.salt;
            }
            let to = RobotId(s.to);
            for seq in sink.transmit(i, to, &s.frame, s.salt) {
                self.tags.insert(
                    seq,
                    Carrier {
                        to: to.index(),
                        tag: s.tag,
                        on_air: s.on_air,
                    },
                );
            }
        }
        for ev in rep.events {
            sink.event(i, ev);
        }
        self.frames_missing += rep.missing.len() as u64;
        if let Some(g) = self.goals.get_mut(i) {
            *g = GoalId(rep.owned_goal);
        }
        if let Some(o) = self.outputs.get_mut(i) {
            *o = rep.output;
        }
        did
    }

    /// Takes a batch's replies in robot-id order; remembers who did work.
    fn absorb_all(&mut self, replies: Vec<(usize, Reply)>, sink: &mut dyn Sink) -> bool {
        self.did.fill(false);
        for (i, rep) in replies {
            let did = self.absorb(i, rep, sink);
            if let Some(d) = self.did.get_mut(i) {
                *d = did;
            }
        }
        self.did.contains(&true)
    }

    /// Fault injection: SIGKILL the processes due to die by now.
    fn inject_kills(&mut self, now: Instant) {
        let (due, later): (Vec<_>, Vec<_>) = self.kills.iter().partition(|(_, at)| *at <= now);
        self.kills = later;
        for (i, _) in due {
            self.swarm.kill_process(i);
        }
    }

    /// The neighbour positions the world's sensing offered robot `k`, in the
    /// order it offered them (robot id order; robots that failed for good are
    /// off the floor), for the robot to build its own set with the same calls.
    fn offered(&self, view: &TickView, k: usize) -> Vec<[f32; 2]> {
        let range2 = self.sensing_range_m * self.sensing_range_m;
        let Some(a) = view.plants.get(k) else {
            return Vec::new();
        };
        view.plants
            .iter()
            .enumerate()
            // Bit for bit the distance `sense` computes ((a-b)² = (b-a)² in IEEE arithmetic).
            .filter(|&(j, b)| j != k && view.alive[j] && (a.x_m - b.x_m).powi(2) + (a.y_m - b.y_m).powi(2) <= range2)
            .map(|(j, _)| {
                let p = view.sensors[j].pose;
                [p.x_m, p.y_m]
            })
            .collect()
    }

    fn live(&self, alive: &[bool], i: usize) -> bool {
        alive.get(i).copied().unwrap_or(false) && !self.retired.get(i).copied().unwrap_or(true)
    }
}

fn secs(t: Instant) -> f64 {
    t.as_secs_f64()
}

impl Fleet for UdpFleet {
    fn begin(&mut self, view: &TickView, drain: bool, sink: &mut dyn Sink) -> Result<bool, FleetError> {
        self.inject_kills(view.now);
        self.round = 0;
        let batch = (0..view.plants.len())
            .filter(|&i| self.live(view.alive, i))
            .map(|i| {
                let tick = Tick {
                    now_us: view.now.as_micros(),
                    pose: view.sensors[i].pose,
                    leader: *view.leader,
                    neighbours: self.offered(view, i),
                    drain,
                };
                (i, Body::Tick(tick))
            })
            .collect();
        let replies = self.call(batch, secs(view.now), sink)?;
        Ok(self.absorb_all(replies, sink))
    }

    fn round(&mut self, view: &RoundView, sink: &mut dyn Sink) -> Result<bool, FleetError> {
        let RoundView {
            now,
            alive,
            deliveries,
            drain,
        } = *view;
        let n = self.goals.len();
        // Which datagram carries each delivery (every frame entered the radio
        // with its carrier in `absorb`; frames to or from a robot that died
        // were forgotten by both).
        let mut carried: Vec<(usize, Tag)> = Vec::with_capacity(deliveries.len());
        let mut deliver: Vec<Vec<Tag>> = vec![Vec::new(); n];
        for (k, d) in deliveries.iter().enumerate() {
            let Some(c) = d.seq.and_then(|seq| self.tags.remove(&seq)) else {
                continue;
            };
            if !c.on_air {
                // Lost at the sender's socket: the receiver never hears it.
                self.frames_dropped += 1;
                continue;
            }
            // The delivery's receiver: a broadcast's carrier names no one.
            if let Some(list) = deliver.get_mut(d.to.index()) {
                list.push(c.tag);
                carried.push((k, c.tag));
            }
        }
        self.round = self.round.saturating_add(1);
        let round = self.round;
        let batch: Vec<(usize, Body)> = deliver
            .into_iter()
            .enumerate()
            .filter(|(i, d)| self.live(alive, *i) && ((drain && self.did[*i]) || !d.is_empty()))
            .map(|(i, deliver)| {
                let r = Round {
                    now_us: now.as_micros(),
                    round,
                    deliver,
                    drain,
                };
                (i, Body::Round(r))
            })
            .collect();
        let replies = self.call(batch, secs(now), sink)?;
        // As in process: only frames the receiver's link accepted count, in
        // the radio's delivery order.
        let refused: BTreeSet<(usize, Tag)> = replies
            .iter()
            .flat_map(|(i, r)| r.refused.iter().map(move |t| (*i, *t)))
            .collect();
        let missing: BTreeSet<(usize, Tag)> = replies
            .iter()
            .flat_map(|(i, r)| r.missing.iter().map(move |t| (*i, *t)))
            .collect();
        for (k, tag) in carried {
            let Some(d) = deliveries.get(k) else { continue };
            let d = &d;
            let to = d.to.index();
            let reception = if missing.contains(&(to, tag)) {
                Reception::Missing
            } else if refused.contains(&(to, tag)) {
                Reception::Refused
            } else {
                Reception::Accepted
            };
            sink.received(
                d,
                reception,
                self.salts.get(to).copied().unwrap_or(protocol::auth::NO_SALT),
            );
        }
        let busy = self.absorb_all(replies, sink);
        Ok(busy)
    }

    fn control(&mut self, view: &TickView, outputs: &mut [Output]) -> Result<(), FleetError> {
        // Every reply carried the output of `control` on a copy of the agent
        // after that request (crate doc): the latest one is this tick's.
        for (i, o) in outputs.iter_mut().enumerate() {
            if view.alive.get(i).copied().unwrap_or(false)
                && let Some(out) = self.outputs.get(i)
            {
                *o = *out;
            }
        }
        Ok(())
    }

    fn owned_goal(&self, i: usize) -> GoalId {
        // Out of range only for a robot that does not exist: its goal is unknown (NaN position).
        self.goals.get(i).copied().unwrap_or(GoalId(u16::MAX))
    }

    fn link_salt(&self, i: usize) -> u32 {
        self.salts.get(i).copied().unwrap_or(protocol::auth::NO_SALT)
    }

    fn reboot(&mut self, _i: usize, _now: Instant) -> bool {
        // A robot process owns its flash; reboots are injected in-process only.
        false
    }

    fn pid(&self, i: usize) -> Option<u32> {
        self.swarm.pid(i)
    }

    fn finish(mut self: Box<Self>, _t_end_s: f64) -> Option<serde_json::Value> {
        let r = self.report();
        serde_json::to_value(r).ok()
    }
}

impl UdpFleet {
    /// Shuts the processes down and adds up what the transport did.
    fn report(&mut self) -> TransportReport {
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
