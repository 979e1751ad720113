//! Where the robot agents run: the transport interface of the world.
//!
//! The [`World`](crate::World) owns everything that is not a robot (the
//! plant, sensing, the radio model, the checkers, the metrics) and drives
//! one tick in three phases; a [`Fleet`] makes the firmware calls of each
//! phase for every live robot and reports what came out through a [`Sink`],
//! in robot-id order. The world never asks which fleet it has:
//!
//! - [`InProcess`]: the agents and their flash in this process;
//! - `swarm_udp::UdpFleet`: each agent in its own OS process, frames over UDP.
//!
//! The phases of one tick at `now` (see `World::step`):
//!
//! ```text
//! begin  begin_tick(now, pose, leader) for every live robot; with `drain`, its first drain
//! round  handle_frame for each delivery, in the radio's order; with `drain`, drain
//!        every live robot (repeated by the world until a round moves nothing).
//!        A robot that heeded no frame since a drain that did nothing would
//!        do nothing again, so the parallel path skips it (`InProcess::awake`)
//! control  control(now, sensors) for every live robot
//! ```
//!
//! A drain is [`firmware::agent::Robot::drain`], the one drain every caller
//! of the agent uses (the host, the robot process, the replay): persist (each write reported
//! through [`Sink::wrote`]), transmit ([`Sink::transmit`]), events
//! ([`Sink::event`]), in that order.
//!
//! From [`PARALLEL_CONTROL_MIN`] robots, [`InProcess`] spreads a round's
//! deliveries over every core (a frame changes only its receiver, and each
//! receiver takes its own in the radio's order), and its drains too when the
//! sink says no write can fail ([`Sink::may_fail_writes`]): each robot then
//! drains into its own flash and a list of what it did, which the sink hears
//! afterwards in robot order. The sink sees the serial loop's calls in the
//! serial loop's order, so a run is the same byte for byte
//! ([`InProcess::serial`] is the reference a test compares it with).

use crate::boot::{self, HOST_MAX_GOALS, HostRobot};
use crate::prefetch;

/// Swarms of at least this many robots run their control steps in parallel.
pub const PARALLEL_CONTROL_MIN: usize = 256;

/// Robots a thread takes at a time (a step is a few microseconds).
const PARALLEL_CONTROL_CHUNK: usize = 64;

/// Rounds with fewer deliveries than this hand them out in a loop.
const PARALLEL_DELIVERY_MIN: usize = 64;

/// Receivers (or drained robots) a thread takes at a time.
const PARALLEL_ROBOT_CHUNK: usize = 16;
use crate::deliveries::Deliveries;
use crate::flash::Flash;
use crate::inbox::Inbox;
use crate::planted::Planted;
use crate::scenario::{Scenario, ScenarioError};
use firmware::agent::{BootRecords, DrainIo, Formation, Persist, PersistOutcome, RecordKind, RxError};
use firmware::{LeaderState, Output, Pose, Sensors};
use protocol::auth::BeaconVerdict;
use protocol::record::{DurableRecord, Prepared};
use protocol::swap::Event;
use protocol::wire::TxnId;
use protocol::{GoalId, Instant, RobotId};
use std::fmt;
use std::ops::Range;

/// One frame the radio hands to a robot.
#[derive(Debug, Clone, Copy)]
pub struct Delivery<'a> {
    /// The radio's send-order number of this copy; `None` for a frame the
    /// attacker put on the air.
    pub seq: Option<u64>,
    /// Link-layer sender.
    pub from: RobotId,
    /// Receiver.
    pub to: RobotId,
    /// The sealed frame.
    pub bytes: &'a [u8],
    /// What the attacker meant by it, if it put it on the air.
    pub attack: Option<crate::adversary::Attack>,
}

/// The frames one robot's drain put on the air, in order ([`Sink::prepare_sends`]).
#[derive(Debug)]
pub struct Sends<'a> {
    /// The sender.
    pub robot: usize,
    /// Its link salt, which sealed every one of them.
    pub salt: u32,
    /// (addressee, sealed frame).
    pub frames: Vec<(RobotId, &'a [u8])>,
}

/// What became of one delivery, as far as the fleet knows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reception {
    /// The agent's own answer (in-process): the link's and the protocol's verdict.
    Handled(Result<(), RxError>),
    /// The link accepted it (a remote robot reports only that much; its link
    /// tally comes through [`Sink::tally`]).
    Accepted,
    /// The link refused it (remote).
    Refused,
    /// It never reached the agent (lost below the radio model, remote only).
    Missing,
}

/// The world's side of a phase: what a fleet reports, in the order it happened.
pub trait Sink {
    /// Before robot `i`'s write of `record`: whether power fails during
    /// (`Some(bytes kept)`) or right after (`Some(usize::MAX)`) it.
    fn write_fate(&mut self, i: usize, record: &Persist) -> Option<usize>;
    /// Whether [`Sink::write_fate`] can answer anything but `None` in this
    /// run. When it cannot, a fleet may drain its robots in parallel and
    /// report what they did afterwards, in robot order.
    fn may_fail_writes(&self) -> bool {
        true
    }
    /// Robot `i` wrote a record of `kind`; for the swap record, `record` is
    /// what its flash holds now, read back.
    fn wrote(&mut self, i: usize, kind: RecordKind, record: Option<DurableRecord>);
    /// Robot `i` rebooted (a crash at a write).
    fn rebooted(&mut self, i: usize);
    /// Robot `i` put `frame`, sealed under its link salt `salt`, on the air
    /// for `to`; the radio's send-order numbers of the copies it made.
    fn transmit(&mut self, i: usize, to: RobotId, frame: &[u8], salt: u32) -> Range<u64>;
    /// These frames are about to be put on the air, each through
    /// [`Sink::transmit`], in this order (robot by robot, ascending, each
    /// robot's in the order it sent them): a sink may get ready for them all
    /// at once, on every core, as long as each `transmit` then has the
    /// effect it would have had without.
    fn prepare_sends(&mut self, _sends: &[Sends<'_>]) {}
    /// These receptions are about to be reported, each through
    /// [`Sink::received`], in this order: likewise, a sink may get ready
    /// for them all at once, on every core.
    fn prepare_receptions(&mut self, _receptions: &[(&Delivery<'_>, Reception, u32)]) {}
    /// One protocol event of robot `i`.
    fn event(&mut self, i: usize, event: Event);
    /// One delivery, with what became of it; `salt` is the receiver's link
    /// salt right after it (what a frame it accepted was bound to).
    fn received(&mut self, d: &Delivery, reception: Reception, salt: u32);
    /// A remote robot's own count of what its link did (no writes in it).
    fn tally(&mut self, link: &crate::world::LinkStats, rejected: u64);
    /// The salt each robot was last reported at (`None`: not yet), if this
    /// sink takes quiet receptions in bulk. Then a fleet may leave out of
    /// [`Sink::received`] a reception [`LinkStats::count_quiet`] takes at a
    /// receiver whose salt is still the one here (as `received` would have
    /// seen it), and hand their counts to [`Sink::received_quietly`].
    ///
    /// [`LinkStats::count_quiet`]: crate::world::LinkStats::count_quiet
    fn salts_heard(&self) -> Option<&[Option<u32>]> {
        None
    }
    /// The counts of the receptions left out of [`Sink::received`] under
    /// [`Sink::salts_heard`].
    fn received_quietly(&mut self, _link: &crate::world::LinkStats) {}
    /// Robot `i` failed for good (its process died): the world takes it off the floor.
    fn failed(&mut self, i: usize);
}

/// What the world shows a fleet at the start of a tick.
#[derive(Debug, Clone, Copy)]
pub struct TickView<'a> {
    /// Time of the tick.
    pub now: Instant,
    /// What each robot senses now, by id.
    pub sensors: &'a [Sensors],
    /// The leader now.
    pub leader: &'a LeaderState,
    /// Which robots are alive.
    pub alive: &'a [bool],
    /// The true poses (the plant), by id.
    pub plants: &'a [crate::plant::PlantState],
}

/// What the world hands a fleet in one delivery round.
#[derive(Debug, Clone, Copy)]
pub struct RoundView<'a> {
    /// Time of the tick.
    pub now: Instant,
    /// Which robots are alive.
    pub alive: &'a [bool],
    /// The frames due, in the radio's delivery order.
    pub deliveries: &'a Deliveries<'a>,
    /// Drain the robots after the deliveries (false in the last round of a tick).
    pub drain: bool,
}

/// A fleet that can no longer go on (a robot process failed under
/// `--on-robot-failure stop`): the run stops with this message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FleetError(pub String);

impl fmt::Display for FleetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for FleetError {}

/// Where the agents run (module doc). True from `begin` and `round`: some
/// robot did work (wrote, sent, or raised an event).
pub trait Fleet {
    /// Phase 1: `begin_tick` for every live robot; with `drain`, its first drain.
    fn begin(&mut self, view: &TickView, drain: bool, sink: &mut dyn Sink) -> Result<bool, FleetError>;
    /// One delivery round (module doc).
    fn round(&mut self, round: &RoundView, sink: &mut dyn Sink) -> Result<bool, FleetError>;
    /// The wheel command of every live robot, into `outputs` (dead robots' are left alone).
    fn control(&mut self, view: &TickView, outputs: &mut [Output]) -> Result<(), FleetError>;
    /// The goal robot `i` durably owns, as its agent believes.
    fn owned_goal(&self, i: usize) -> GoalId;
    /// Robot `i`'s current link salt (`protocol::auth::NO_SALT` if unknown).
    fn link_salt(&self, i: usize) -> u32;
    /// Reboots robot `i` from its flash (everything else is lost), with the
    /// fresh entropy of a new boot. False if this fleet cannot (a robot
    /// process owns its flash).
    fn reboot(&mut self, i: usize, now: Instant) -> bool;
    /// Sets robot `i`'s link flash back ([`Rewind`]) and reboots it. False if
    /// this fleet cannot.
    fn rewind_flash(&mut self, _i: usize, _how: Rewind, _now: Instant) -> bool {
        false
    }
    /// The agents, when they run in this process.
    fn agents(&self) -> Option<&[HostRobot]> {
        None
    }
    /// Plants a deliberately broken robot (see [`Planted`]). False if this
    /// fleet cannot.
    fn plant(&mut self, _planted: Planted, _now: Instant) -> bool {
        false
    }
    /// Each robot's flash wear (writes, erases per page), when its flash
    /// is in this process.
    fn flash_wear(&self) -> Option<Vec<crate::flash::FlashWear>> {
        None
    }
    /// Process id of robot `i`, when it runs as a process.
    fn pid(&self, _i: usize) -> Option<u32> {
        None
    }
    /// Ends the run: what the transport did, if it has anything to say.
    fn finish(self: Box<Self>, _t_end_s: f64) -> Option<serde_json::Value> {
        None
    }
}

/// How a robot's link flash goes back in time (the DST's faults).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rewind {
    /// Erased, as by a full chip erase at re-flashing ([`Flash::wipe_link`]).
    Wipe,
    /// Restored from image `k` of those it held ([`Flash::restore_link`]).
    Restore(usize),
}

/// The agents in this process, each with its own simulated flash.
pub struct InProcess {
    scenario: Scenario,
    formation: Formation<HOST_MAX_GOALS>,
    robots: Vec<HostRobot>,
    flash: Vec<Flash>,
    /// Boots of each robot so far (the first is 0): each draws its entropy
    /// from the seed and this number ([`boot::boot_entropy`]).
    boots: Vec<u64>,
    /// A deliberately broken robot, for the tests of the checkers.
    planted: Option<Planted>,
    /// Every phase in a loop on this thread, whatever the swarm's size
    /// ([`InProcess::serial`]).
    serial: bool,
    /// Robots whose next drain at this instant may do work: all of them at
    /// the tick's first drain, then those that heeded a frame or did work
    /// in their drain before. A drain with no new frame after one that did
    /// nothing does nothing (the agent's outputs at `now` are a function of
    /// its state, and only frames and drains change it), and a beacon left
    /// unheeded ([`RxError::Unheeded`], most of what a dense swarm hears)
    /// leaves a drain nothing new, so the parallel path skips the rest; the
    /// serial reference drains every robot.
    awake: Vec<bool>,
}

impl InProcess {
    /// Boots every robot of `scenario` from its fresh boot records at t = 0.
    pub fn boot(scenario: &Scenario, boots: &[BootRecords]) -> Result<Self, ScenarioError> {
        let formation = boot::formation_of(scenario)?;
        let mut flash: Vec<Flash> = boots.iter().map(Flash::with).collect();
        let mut robots = Vec::with_capacity(boots.len());
        for (i, (f, b)) in flash.iter_mut().zip(boots).enumerate() {
            let rec = f.boot_records(b.entropy).ok_or_else(|| ScenarioError {
                key: "swarm.robots".into(),
                message: "initial record does not encode".into(),
            })?;
            let robot = boot::boot(scenario, &formation, i, rec, Instant::ZERO).map_err(|e| ScenarioError {
                key: String::new(),
                message: e.to_string(),
            })?;
            robots.push(robot);
        }
        Ok(InProcess {
            scenario: scenario.clone(),
            formation,
            boots: vec![0; robots.len()],
            robots,
            flash,
            planted: None,
            serial: false,
            awake: vec![true; boots.len()],
        })
    }

    /// The same fleet, but every phase runs in a loop on the calling thread:
    /// the reference the parallel phases are tested against.
    pub fn serial(self) -> Self {
        InProcess { serial: true, ..self }
    }

    /// Persist, then send, then events, for robot `i`. True if it did anything.
    fn drain(&mut self, i: usize, now: Instant, sink: &mut dyn Sink) -> bool {
        let corrupt = match self.planted {
            Some(Planted::CorruptRecord) if i == 0 => self.robots.get(1).map(HostRobot::owned_goal),
            _ => None,
        };
        let (Some(robot), Some(flash)) = (self.robots.get_mut(i), self.flash.get_mut(i)) else {
            return false;
        };
        let mut io = Io {
            i,
            // The salt changes only in handle_frame (a rotation), never in a drain.
            salt: robot.link_salt(),
            flash,
            sink,
            corrupt,
        };
        let drained = robot.drain(now, &mut io);
        if drained.crashed {
            // Power lost before the robot learned the write finished: nothing
            // that depended on it has been sent.
            if self.reboot(i, now) {
                sink.rebooted(i);
            }
        }
        // Planted: robot 0 is re-flashed (its link region wiped) after every
        // 20 frames, and its RNG repeats itself at every boot.
        if self.planted == Some(Planted::ConstantEntropy)
            && i == 0
            && self.robots.first().is_some_and(|r| r.seal_counters().sealed >= 20)
            && self.rewind_flash(0, Rewind::Wipe, now)
        {
            sink.rebooted(0);
        }
        drained.did_work
    }

    /// Hands robot `d.to` one frame (twice, with its RAM rolled back in
    /// between, under [`Planted::LinkRollback`]).
    fn deliver(&mut self, now: Instant, d: &Delivery, sink: &mut dyn Sink) {
        let i = d.to.index();
        if self.planted == Some(Planted::DeafWhenPrepared)
            && self
                .flash
                .get_mut(i)
                .and_then(Flash::read)
                .is_some_and(|r| r.prepared.is_some())
        {
            return;
        }
        let Some(r) = self.robots.get_mut(i) else {
            return;
        };
        let before = (self.planted == Some(Planted::LinkRollback) && i == 0).then(|| r.clone());
        let result = r.handle_frame(now, d.from, d.bytes);
        sink.received(d, Reception::Handled(result), r.link_salt());
        if let Some(before) = before
            && result.is_ok()
            && !protocol::auth::is_notice(d.bytes)
        {
            *r = before;
            let again = r.handle_frame(now, d.from, d.bytes);
            sink.received(d, Reception::Handled(again), r.link_salt());
        }
    }

    /// Whether this round's work may be spread over threads: a large swarm,
    /// and no planted robot (whose faults need the serial order of calls).
    fn parallel(&self) -> bool {
        !self.serial && self.planted.is_none() && self.robots.len() >= PARALLEL_CONTROL_MIN
    }

    /// Hands every delivery to its receiver. A small round is reported to
    /// `sink` as it goes (`None`); a large one is handled on every core and
    /// its [`Report`] returned for the caller to tell `sink`, in the radio's
    /// order, once the checkers' reading of it is prepared.
    fn deliver_all<'d>(
        &mut self,
        now: Instant,
        deliveries: &'d Deliveries<'d>,
        sink: &mut dyn Sink,
    ) -> Option<Report<'d>> {
        if !self.parallel() || deliveries.len() < PARALLEL_DELIVERY_MIN {
            for d in deliveries.iter() {
                if let Some(a) = self.awake.get_mut(d.to.index()) {
                    *a = true;
                }
            }
            for d in deliveries.iter() {
                self.deliver(now, &d, sink);
            }
            return None;
        }
        let heard = sink.salts_heard().map(<[Option<u32>]>::to_vec);
        let (handled, quiet) = self.handle_in_parallel(now, deliveries, heard.as_deref());
        let receptions: Vec<_> = handled
            .iter()
            .filter_map(|&(k, src, result, salt)| {
                Some((deliveries.at(src as usize, k)?, Reception::Handled(result), salt))
            })
            .collect();
        let report = Report { receptions, quiet };
        sink.prepare_receptions(&report.as_refs());
        Some(report)
    }

    /// What [`InProcess::deliver`] would report for each delivery, computed
    /// on every core: (index in `deliveries`, its source, the agent's answer, its salt
    /// after it), in the radio's order, leaving out receivers this fleet does
    /// not have. A frame changes only its receiver, and each receiver takes
    /// its own frames in the radio's order, so every robot ends as the serial
    /// loop leaves it. With `heard` (the sink's [`Sink::salts_heard`]) the
    /// quiet receptions are counted instead, each receiver following the
    /// salt the sink would hear it at through its own frames.
    fn handle_in_parallel(
        &mut self,
        now: Instant,
        deliveries: &Deliveries,
        heard: Option<&[Option<u32>]>,
    ) -> (Vec<Handled>, crate::world::LinkStats) {
        use rayon::prelude::*;
        let judged = self.judge_beacons(deliveries);
        // (delivery, its source), by receiver.
        let inbox = Inbox::sort(self.robots.len(), deliveries);
        let (mut reports, quiet) = self
            .robots
            .par_chunks_mut(PARALLEL_ROBOT_CHUNK)
            .zip(self.awake.par_chunks_mut(PARALLEL_ROBOT_CHUNK))
            .enumerate()
            .fold(
                || (Vec::new(), crate::world::LinkStats::default()),
                |(mut reports, mut quiet), (c, (robots, awake))| {
                    let first = c * PARALLEL_ROBOT_CHUNK;
                    prefetch_first(&inbox, first, robots);
                    for at in 0..robots.len() {
                        let i = first + at;
                        if !inbox.has(i) {
                            continue;
                        }
                        let (this, ahead) = robots.split_at_mut(at + 1);
                        // The next receiver's state is on its way while this one works.
                        if let Some(next) = (i + 1..).zip(ahead.iter()).find(|(j, _)| inbox.has(*j)) {
                            prefetch::regions(&next.1.frame_working_set());
                        }
                        let (Some(r), Some(awake)) = (this.last_mut(), awake.get_mut(at)) else {
                            continue;
                        };
                        let mut heard = heard.map(|h| h.get(i).copied().flatten());
                        for &(k, src) in inbox.of(i) {
                            let k = k as usize;
                            let Some(d) = deliveries.at(src as usize, k) else {
                                continue;
                            };
                            let verdict = judged.get(src as usize).and_then(Option::as_ref);
                            let result = r.handle_frame_judged(now, d.from, d.bytes, verdict);
                            let salt = r.link_salt();
                            // A beacon left unheeded changes nothing a drain would find.
                            if result != Err(RxError::Unheeded) {
                                *awake = true;
                            }
                            // Quiet receptions need the sink to keep salts; without, none is.
                            match &mut heard {
                                Some(h) if *h == Some(salt) && quiet.count_quiet(&d, &result) => {}
                                Some(h) => {
                                    *h = Some(salt);
                                    reports.push((k, src, result, salt));
                                }
                                None => reports.push((k, src, result, salt)),
                            }
                        }
                    }
                    (reports, quiet)
                },
            )
            .reduce(
                || (Vec::new(), crate::world::LinkStats::default()),
                |(mut ra, mut qa), (rb, qb)| {
                    ra.extend(rb);
                    qa.add(&qb);
                    (ra, qa)
                },
            );
        // Each delivery once: its index alone orders them.
        reports.sort_unstable_by_key(|r| r.0);
        (reports, quiet)
    }

    /// The tag of each beacon that more than one robot hears this round,
    /// checked once on every core ([`protocol::auth::BeaconVerdict`]): a
    /// broadcast's copies are one packet, its verdict at the packet's
    /// source index. Each receiver heeds a verdict only for the very bytes,
    /// sender and key it was found for.
    fn judge_beacons<'d>(&self, deliveries: &'d Deliveries<'d>) -> Vec<Option<BeaconVerdict<'d>>> {
        use rayon::prelude::*;
        let mut verdicts = vec![None; deliveries.source_count()];
        let Some(judge) = self.robots.first() else {
            return verdicts;
        };
        let broadcasts: Vec<_> = deliveries
            .broadcasts()
            .filter(|(_, p)| protocol::auth::is_beacon(&p.bytes))
            .collect();
        // A malformed beacon has no verdict: its receivers find it so themselves.
        let found: Vec<_> = broadcasts
            .par_iter()
            .with_min_len(PARALLEL_ROBOT_CHUNK)
            .map(|&(src, p)| (src, judge.judge_beacon(p.from, &p.bytes)))
            .collect();
        for (src, verdict) in found {
            if let Some(v) = verdicts.get_mut(src) {
                *v = verdict;
            }
        }
        verdicts
    }

    /// Drains every live robot, reporting to `sink` in robot order. True if
    /// any did work.
    fn drain_all(&mut self, now: Instant, alive: &[bool], sink: &mut dyn Sink) -> bool {
        self.drain_all_after(now, alive, sink, None)
    }

    /// Whether [`Self::drain_all`] drains on every core.
    fn drains_in_parallel(&self, sink: &dyn Sink) -> bool {
        self.parallel() && !sink.may_fail_writes()
    }

    /// [`Self::drain_all`], on every core, with `first(i, robot)` done to
    /// each robot just before its drain ([`Self::drains_in_parallel`]).
    fn drain_all_after(
        &mut self,
        now: Instant,
        alive: &[bool],
        sink: &mut dyn Sink,
        first: Option<&BeforeDrain<'_>>,
    ) -> bool {
        let live = |i: usize| alive.get(i).copied().unwrap_or(false);
        if !self.drains_in_parallel(sink) {
            let mut busy = false;
            for i in (0..self.robots.len()).filter(|&i| live(i)) {
                busy |= self.drain(i, now, sink);
            }
            return busy;
        }
        let drained = self.drain_on_every_core(now, alive, first);
        replay(drained, sink)
    }

    /// Drains every live robot that is awake, on every core
    /// ([`Self::drains_in_parallel`]): each robot into its own flash and a
    /// record of what it did, in robot order, leaving out those that did nothing.
    fn drain_on_every_core(
        &mut self,
        now: Instant,
        alive: &[bool],
        first: Option<&BeforeDrain<'_>>,
    ) -> Vec<(usize, Recorded<'_>)> {
        let live = |i: usize| alive.get(i).copied().unwrap_or(false);
        use rayon::prelude::*;
        // No write can fail, so no drain crashes or needs the sink's answer:
        // each robot drains into its own flash and a record of what it did,
        // which the sink then hears in the serial order.
        self.robots
            .par_iter_mut()
            .zip(self.flash.par_iter_mut())
            .zip(self.awake.par_iter_mut())
            .enumerate()
            .with_min_len(PARALLEL_ROBOT_CHUNK)
            .filter(|(i, (_, awake))| live(*i) && **awake)
            .map(|(i, ((robot, flash), awake))| {
                if let Some(first) = first {
                    first(i, robot);
                }
                let mut rec = Recorded {
                    salt: robot.link_salt(),
                    flash,
                    ops: Vec::new(),
                    did_work: false,
                };
                rec.did_work = robot.drain(now, &mut rec).did_work;
                *awake = rec.did_work;
                (i, rec)
            })
            .filter(|(_, rec)| rec.did_work)
            .collect()
    }
}

/// Tells `sink` what each robot's drain did (`drained`, in robot order),
/// as the serial loop would have: its checks prepared on every core first
/// ([`Sink::prepare_sends`]). True if any did work.
fn replay(drained: Vec<(usize, Recorded)>, sink: &mut dyn Sink) -> bool {
    let busy = !drained.is_empty();
    let sends: Vec<Sends> = drained
        .iter()
        .map(|(i, rec)| Sends {
            robot: *i,
            salt: rec.salt,
            frames: rec
                .ops
                .iter()
                .filter_map(|op| match op {
                    Op::Transmit(to, frame) => Some((*to, &frame[..])),
                    _ => None,
                })
                .collect(),
        })
        .filter(|s| !s.frames.is_empty())
        .collect();
    sink.prepare_sends(&sends);
    drop(sends);
    for (i, rec) in drained {
        for op in rec.ops {
            match op {
                Op::Wrote(kind, record) => sink.wrote(i, kind, record),
                Op::Transmit(to, frame) => {
                    sink.transmit(i, to, &frame, rec.salt);
                }
                Op::Event(event) => sink.event(i, event),
            }
        }
    }
    busy
}

/// What [`InProcess::drain_all_after`] does to robot `i` before its drain.
type BeforeDrain<'a> = dyn Fn(usize, &mut HostRobot) + Sync + 'a;

/// Asks for the state of the first receiver of a chunk (`robots`, from
/// robot `first` on) that has deliveries ([`crate::prefetch`]); each later
/// receiver's is asked for one receiver ahead.
fn prefetch_first(inbox: &Inbox, first: usize, robots: &[HostRobot]) {
    if let Some((_, r)) = (first..).zip(robots).find(|(i, _)| inbox.has(*i)) {
        prefetch::regions(&r.frame_working_set());
    }
}

/// One delivery [`InProcess::handle_in_parallel`] reports: its index and
/// source ([`Deliveries::at`]), the agent's answer and the receiver's salt after it.
type Handled = (usize, u32, Result<(), RxError>, u32);

/// What a round handled on every core tells the sink ([`InProcess::deliver_all`]):
/// each reception it must hear, in the radio's order, and the tally of the quiet ones.
struct Report<'d> {
    receptions: Vec<(Delivery<'d>, Reception, u32)>,
    quiet: crate::world::LinkStats,
}

impl Report<'_> {
    fn as_refs(&self) -> Vec<(&Delivery<'_>, Reception, u32)> {
        self.receptions.iter().map(|(d, r, salt)| (d, *r, *salt)).collect()
    }

    /// Tells `sink` every reception, in order, then the quiet tally.
    fn tell(self, sink: &mut dyn Sink) {
        for (d, reception, salt) in &self.receptions {
            sink.received(d, *reception, *salt);
        }
        sink.received_quietly(&self.quiet);
    }
}

/// The pose a robot's agent is told it has at `begin_tick`, under `planted`.
fn told_pose(planted: Option<Planted>, pose: &Pose) -> Pose {
    match planted {
        Some(Planted::MirroredPosition) => Pose {
            x_m: -pose.x_m,
            y_m: -pose.y_m,
            ..*pose
        },
        _ => *pose,
    }
}

/// The in-process drain's outputs, routed to the flash and the world.
struct Io<'a> {
    i: usize,
    /// The robot's link salt, which seals every frame of this drain.
    salt: u32,
    flash: &'a mut Flash,
    sink: &'a mut dyn Sink,
    /// Under [`Planted::CorruptRecord`]: the goal every swap record is
    /// written with instead of its own.
    corrupt: Option<GoalId>,
}

impl DrainIo for Io<'_> {
    fn persist(&mut self, record: &Persist) -> PersistOutcome {
        let planted;
        let record = match (record, self.corrupt) {
            (Persist::Swap(r), Some(goal)) => {
                planted = Persist::Swap(DurableRecord { goal, ..*r });
                &planted
            }
            _ => record,
        };
        let crash = self.sink.write_fate(self.i, record);
        match crash {
            Some(keep) => self.flash.write_torn(record, keep),
            None => self.flash.write(record),
        }
        let kind = record.kind();
        let read = match kind {
            RecordKind::Swap => self.flash.read(),
            RecordKind::Sealer => None,
        };
        self.sink.wrote(self.i, kind, read);
        match crash {
            Some(_) => PersistOutcome::Crashed,
            None => PersistOutcome::Durable,
        }
    }

    fn transmit(&mut self, to: RobotId, frame: &[u8]) {
        self.sink.transmit(self.i, to, frame, self.salt);
    }

    fn event(&mut self, event: Event) {
        self.sink.event(self.i, event);
    }
}

/// One call a drain made of its [`DrainIo`], kept for the sink.
enum Op {
    Wrote(RecordKind, Option<DurableRecord>),
    Transmit(RobotId, Vec<u8>),
    Event(Event),
}

/// A drain's outputs when no write can fail: records written to the robot's
/// own flash at once, everything the sink must hear kept in order.
struct Recorded<'a> {
    /// The robot's link salt, which seals every frame of this drain.
    salt: u32,
    flash: &'a mut Flash,
    ops: Vec<Op>,
    did_work: bool,
}

impl DrainIo for Recorded<'_> {
    fn persist(&mut self, record: &Persist) -> PersistOutcome {
        self.flash.write(record);
        let kind = record.kind();
        let read = match kind {
            RecordKind::Swap => self.flash.read(),
            RecordKind::Sealer => None,
        };
        self.ops.push(Op::Wrote(kind, read));
        PersistOutcome::Durable
    }

    fn transmit(&mut self, to: RobotId, frame: &[u8]) {
        self.ops.push(Op::Transmit(to, frame.to_vec()));
    }

    fn event(&mut self, event: Event) {
        self.ops.push(Op::Event(event));
    }
}

impl Fleet for InProcess {
    fn begin(&mut self, view: &TickView, drain: bool, sink: &mut dyn Sink) -> Result<bool, FleetError> {
        // begin_tick touches only its robot, so a large swarm's run on every core.
        let planted = self.planted;
        let begin = |i: usize, r: &mut HostRobot| {
            if let Some(s) = view.sensors.get(i)
                && view.alive.get(i).copied().unwrap_or(false)
            {
                r.begin_tick(view.now, &told_pose(planted, &s.pose), view.leader);
            }
        };
        if drain && self.drains_in_parallel(sink) {
            // Each robot is drained right after its begin_tick, while its
            // state is in the cache (a drain reads only its own robot, so
            // the order across robots changes nothing).
            self.awake.fill(true);
            return Ok(self.drain_all_after(view.now, view.alive, sink, Some(&begin)));
        }
        if self.parallel() {
            use rayon::prelude::*;
            self.robots
                .par_iter_mut()
                .enumerate()
                .with_min_len(PARALLEL_CONTROL_CHUNK)
                .for_each(|(i, r)| begin(i, r));
        } else {
            for (i, r) in self.robots.iter_mut().enumerate() {
                begin(i, r);
            }
        }
        self.awake.fill(true);
        Ok(drain && self.drain_all(view.now, view.alive, sink))
    }

    fn round(&mut self, round: &RoundView, sink: &mut dyn Sink) -> Result<bool, FleetError> {
        let RoundView {
            now,
            alive,
            deliveries,
            drain,
        } = *round;
        let report = self.deliver_all(now, deliveries, sink);
        // Every live robot is drained, as the firmware's main loop would; one
        // with nothing to do does nothing.
        match report {
            Some(report) if drain && self.drains_in_parallel(sink) => {
                // The report reaches only the sink and the drains only the
                // robots: this thread tells the one while the pool's other
                // threads run the other, and the sink hears the drains
                // afterwards, as ever.
                let mut drained = None;
                let (this, out) = (&mut *self, &mut drained);
                rayon::in_place_scope(|scope| {
                    scope.spawn(move |_| *out = Some(this.drain_on_every_core(now, alive, None)));
                    report.tell(sink);
                });
                Ok(replay(drained.unwrap_or_default(), sink))
            }
            report => {
                if let Some(report) = report {
                    report.tell(sink);
                }
                Ok(drain && self.drain_all(now, alive, sink))
            }
        }
    }

    /// Each robot's control step touches only that robot and its own
    /// output, so large swarms step on every core (rayon) and the outputs
    /// are the same for any number of threads; small ones step in a loop,
    /// where handing work to threads would cost more than it saves.
    fn control(&mut self, view: &TickView, outputs: &mut [Output]) -> Result<(), FleetError> {
        let planted = self.planted;
        let step = |i: usize, r: &mut HostRobot, o: &mut Output| {
            let Some(s) = view
                .sensors
                .get(i)
                .filter(|_| view.alive.get(i).copied().unwrap_or(false))
            else {
                return;
            };
            *o = match planted {
                Some(Planted::Blind) => r.control(view.now, &Sensors::new(s.pose)),
                Some(Planted::StuckWheels) if i == 0 => {
                    r.control(view.now, s);
                    Output {
                        scale: 1.0,
                        ..Output::default()
                    }
                }
                _ => r.control(view.now, s),
            };
        };
        if !self.serial && self.robots.len() >= PARALLEL_CONTROL_MIN {
            use rayon::prelude::*;
            self.robots
                .par_iter_mut()
                .zip(outputs.par_iter_mut())
                .enumerate()
                .with_min_len(PARALLEL_CONTROL_CHUNK)
                .for_each(|(i, (r, o))| step(i, r, o));
        } else {
            for (i, (r, o)) in self.robots.iter_mut().zip(outputs.iter_mut()).enumerate() {
                step(i, r, o);
            }
        }
        Ok(())
    }

    fn owned_goal(&self, i: usize) -> GoalId {
        self.robots.get(i).map_or(GoalId(u16::MAX), |r| r.owned_goal())
    }

    fn link_salt(&self, i: usize) -> u32 {
        self.robots.get(i).map_or(protocol::auth::NO_SALT, HostRobot::link_salt)
    }

    fn reboot(&mut self, i: usize, now: Instant) -> bool {
        let Some(boots) = self.boots.get_mut(i) else {
            return false;
        };
        *boots += 1;
        if let Some(a) = self.awake.get_mut(i) {
            *a = true;
        }
        let boot_no = match self.planted {
            // A robot whose RNG gives the same bits at every boot.
            Some(Planted::ConstantEntropy) if i == 0 => 0,
            _ => *boots,
        };
        let entropy = boot::boot_entropy(self.scenario.seed, i, boot_no);
        let Some(record) = self.flash.get_mut(i).and_then(|f| f.boot_records(entropy)) else {
            return false;
        };
        match boot::boot(&self.scenario, &self.formation, i, record, now) {
            Ok(r) => {
                self.robots[i] = r;
                true
            }
            Err(_) => false,
        }
    }

    fn rewind_flash(&mut self, i: usize, how: Rewind, now: Instant) -> bool {
        let Some(flash) = self.flash.get_mut(i) else {
            return false;
        };
        match how {
            Rewind::Wipe => flash.wipe_link(),
            Rewind::Restore(k) => {
                flash.restore_link(k);
            }
        }
        self.reboot(i, now)
    }

    fn agents(&self) -> Option<&[HostRobot]> {
        Some(&self.robots)
    }

    fn flash_wear(&self) -> Option<Vec<crate::flash::FlashWear>> {
        Some(self.flash.iter().map(Flash::wear).collect())
    }

    fn plant(&mut self, planted: Planted, now: Instant) -> bool {
        self.planted = Some(planted);
        if !matches!(planted, Planted::WrongGoal | Planted::ImpossibleRecord) {
            return true;
        }
        // Robot 0 reboots from its records as they are, but for the change
        // planted below; its flash is unchanged.
        let (Some(mut records), Some(goal_of_1)) = (
            self.flash
                .first_mut()
                .and_then(|f| f.boot_records(boot::boot_entropy(self.scenario.seed, 0, 0))),
            self.robots.get(1).map(HostRobot::owned_goal),
        ) else {
            return false;
        };
        if planted == Planted::WrongGoal {
            // It believes it owns robot 1's goal.
            records.swap.goal = goal_of_1;
        } else {
            // Prepared in an exchange that it decides itself, under a nonce
            // it has reserved: only the rule that a participant's decider is
            // another robot is broken.
            let me = RobotId(0);
            records.swap.seq_reserved = records.swap.seq_reserved.max(1);
            records.swap.prepared = Some(Prepared {
                txn: TxnId { proposer: me, seq: 0 },
                decider: me,
                take: records.swap.goal,
                nonce: 0,
            });
        }
        match boot::boot(&self.scenario, &self.formation, 0, records, now) {
            Ok(r) => self.robots[0] = r,
            Err(_) => return false,
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::auth::{BEACON_LEN, BEACON_VERSION, Opener};

    /// The verdicts are real ones: a beacon-shaped frame is judged (here
    /// not authentic, its tag made up), anything else is not.
    #[test]
    fn test_a_beacon_shaped_frame_is_judged_and_nothing_else() {
        let mut frame = [0u8; BEACON_LEN];
        frame[0] = BEACON_VERSION;
        let judge = Opener::<2>::new(0, RobotId(9), &[7; 32], 16);
        assert!(judge.judge_beacon(RobotId(0), &frame).is_some_and(|v| !v.authentic()));
        assert!(judge.judge_beacon(RobotId(0), &frame[..BEACON_LEN - 1]).is_none());
        frame[0] = protocol::auth::AUTH_VERSION;
        assert!(judge.judge_beacon(RobotId(0), &frame).is_none());
    }
}
