//! The host side of the MCU image (`firmware/mcu`): records the tapes the
//! image replays, replays them on the host, and compares the target's output
//! streams with the host's.
//!
//! Each tape ([`TAPES`]) is one robot of a shipped scenario over its first
//! seconds, recorded with `World::tap`: [`PAPER_SIM2`] drives eq. (16),
//! [`FAST_SIM3`] the VFO law (`firmware::vfo`) with the wheels scaled by
//! eqs. (41)-(43). Recording also checks that replaying the tape on the host
//! reproduces, bit for bit, the wheel speeds the robot produced inside the
//! simulation, so a tape cannot silently describe a different robot.

use crate::shipped;
use firmware::agent::Robot;
use firmware::replay::{self, CallRecord, Digest, Emit, Entry, Harness, OutRecord, Sink, Tape, TapeError};
use firmware::{Pose, Sensors, Wheels};
use protocol::RobotId;
use std::collections::BTreeMap;
use std::fmt;
use std::num::ParseIntError;
use std::path::PathBuf;
use swarm_sim::{ScenarioError, World};

/// Goal capacity of the MCU image's agent (`Robot<MCU_GOALS>`).
pub const MCU_GOALS: usize = 64;

/// What one tape records: which robot of which shipped scenario, for how long.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TapeSpec {
    /// The scenario (`scenarios/<scenario>.toml`); also the tape's name: its
    /// file is `firmware/mcu/tape/<scenario>.tape` and the image announces its
    /// replay with an `R tape=<scenario>` line.
    pub scenario: &'static str,
    /// The robot whose inputs are recorded.
    pub robot: usize,
    /// Seconds recorded from the start.
    pub seconds: f64,
}

/// Robot 5 of paper-sim2 over 4 s: eq. (16), goal exchange, the APF.
pub const PAPER_SIM2: TapeSpec = TapeSpec {
    scenario: "paper-sim2",
    robot: 5,
    seconds: 4.0,
};

/// Robot 28 of fast-sim3 over 4 s: the VFO law, goal exchange with partners
/// chosen from beacons, the APF, and wheels scaled to 48.6 rad/s (eqs.
/// 41-43), which lowers the field's cap. Robot 28 has neighbours within R for
/// part of its 400 steps (`tape_facts` prints how many) and receives a few
/// hundred frames, most of them beacons. (The robot is picked so: as the
/// exchange changes, so do the paths. Robots 24, 45 and 23, picked before,
/// now meet no one in these 4 s; 23 stopped when participants became free
/// for the next exchange as soon as they apply a commit, record version 3.)
pub const FAST_SIM3: TapeSpec = TapeSpec {
    scenario: "fast-sim3",
    robot: 28,
    seconds: 4.0,
};

/// Robot 5000 of grid-10k over 0.5 s: a swarm of 10 000 robots on a grid
/// formation (three numbers on the robot, not a table) with a 10 m radio,
/// on the same 64-goal image: what the robot holds does not grow with the
/// swarm (`firmware::agent::Formation::grid`, the link's 64 windows). Half
/// a second, because recording it runs all 10 000 robots on the host.
pub const GRID_10K: TapeSpec = TapeSpec {
    scenario: "grid-10k",
    robot: 5_000,
    seconds: 0.5,
};

/// Every tape the image replays, in the order it replays them.
pub const TAPES: [TapeSpec; 3] = [PAPER_SIM2, FAST_SIM3, GRID_10K];

impl TapeSpec {
    /// Where the committed tape lives.
    pub fn path(&self) -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../firmware/mcu/tape")
            .join(format!("{}.tape", self.scenario))
    }
}

/// A sink that keeps every encoded output record.
#[derive(Default)]
struct Collect {
    records: Vec<Vec<u8>>,
}

impl Sink for Collect {
    fn output(&mut self, record: &[u8]) {
        self.records.push(record.to_vec());
    }
}

impl<const G: usize> Harness<G> for Collect {}

/// Replays `tape` on the host with the MCU's goal capacity; returns every
/// encoded output record and the summary.
pub fn host_replay(tape: &[u8]) -> Result<(Vec<Vec<u8>>, replay::Summary), TapeError> {
    let tape = Tape::parse(tape)?;
    let mut robot: Robot<MCU_GOALS> = tape.header.boot()?;
    let mut sensors = Sensors::new(Pose::default());
    let mut sink = Collect::default();
    let summary = replay::replay(&tape, &mut robot, &mut sensors, &mut sink)?;
    Ok((sink.records, summary))
}

/// Why a tape cannot be recorded ([`record_tape`]).
#[derive(Debug, Clone, PartialEq)]
pub enum RecordError {
    /// The scenario does not make a world.
    Scenario(ScenarioError),
    /// The robot to tap has no boot record.
    NoBootRecord,
    /// The tape cannot be written or replayed.
    Tape(TapeError),
    /// Replaying the tape on the host does not give the simulated robot's
    /// wheel speeds.
    WheelsDiffer {
        /// Control steps of the replay.
        replayed: usize,
        /// Control steps of the simulation.
        simulated: usize,
    },
}

impl fmt::Display for RecordError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RecordError::Scenario(e) => write!(f, "{e}"),
            RecordError::NoBootRecord => f.write_str("robot has no boot record"),
            RecordError::Tape(e) => write!(f, "{e}"),
            RecordError::WheelsDiffer { replayed, simulated } => write!(
                f,
                "replaying the tape does not reproduce the simulated robot's wheel speeds ({replayed} vs {simulated} steps)"
            ),
        }
    }
}

impl std::error::Error for RecordError {}

impl From<TapeError> for RecordError {
    fn from(e: TapeError) -> Self {
        RecordError::Tape(e)
    }
}

/// Records a tape: runs the scenario for `spec.seconds` with robot
/// `spec.robot` tapped, encodes what it was given, replays that on the host
/// and appends the End event with the host's output count and digest.
pub fn record_tape(spec: &TapeSpec) -> Result<Vec<u8>, RecordError> {
    let s = shipped(spec.scenario);
    let mut w = World::new(s.clone()).map_err(RecordError::Scenario)?;
    let i = spec.robot;
    let record = w.records().get(i).copied().flatten().ok_or(RecordError::NoBootRecord)?;
    // As `World::new` boots every robot: its swap record and fresh link records.
    let records = firmware::agent::BootRecords {
        swap: record,
        ..firmware::agent::BootRecords::fresh(record.goal, swarm_sim::boot::boot_entropy(s.seed, i, 0))
    };
    w.tap(i);
    let steps = (spec.seconds * 1e6 / s.dt.as_micros() as f64).round() as u64;
    let mut world_wheels: Vec<Wheels> = Vec::new();
    for _ in 0..steps {
        w.step();
        world_wheels.push(w.outputs()[i].wheels);
    }
    // As `swarm_sim::boot` builds every robot.
    let schedule = swarm_sim::boot::schedule_of(&s);
    // A grid is its three numbers on the tape, as on the robot.
    let (goals, grid) = match s.grid {
        Some(g) => (
            Vec::new(),
            Some((
                g.count,
                replay::GridRecord {
                    columns: g.columns,
                    spacing_m: g.spacing_m,
                },
            )),
        ),
        None => (swarm_sim::boot::displacements(&s), None),
    };
    let mut tape = Vec::new();
    let mut out = |b: &[u8]| tape.extend_from_slice(b);
    replay::write::header(
        &mut out,
        RobotId(i as u16),
        &schedule,
        &s.control,
        &s.platform,
        &s.exchange.swap,
        &s.security.key,
        protocol::Instant::ZERO,
        &records,
        &goals,
        grid,
    )?;
    for ev in w.tapped()? {
        replay::write::event(&mut out, ev)?;
    }
    // Provisional End so the tape parses; replaced below.
    let body_len = tape.len();
    replay::write::end(&mut |b: &[u8]| tape.extend_from_slice(b), 0, 0)?;
    let (records, summary) = host_replay(&tape)?;
    let replay_wheels: Vec<Wheels> = records
        .iter()
        .filter_map(|r| match OutRecord::decode(r) {
            Ok(OutRecord::Control { wheels, .. }) => Some(wheels),
            _ => None,
        })
        .collect();
    let same = replay_wheels.len() == world_wheels.len()
        && replay_wheels.iter().zip(&world_wheels).all(|(a, b)| {
            a.right_radps.to_bits() == b.right_radps.to_bits() && a.left_radps.to_bits() == b.left_radps.to_bits()
        });
    if !same {
        return Err(RecordError::WheelsDiffer {
            replayed: replay_wheels.len(),
            simulated: world_wheels.len(),
        });
    }
    tape.truncate(body_len);
    replay::write::end(
        &mut |b: &[u8]| tape.extend_from_slice(b),
        summary.outputs,
        summary.digest,
    )?;
    Ok(tape)
}

/// Facts about a tape, for the report.
#[derive(Debug, Clone, Default)]
pub struct TapeFacts {
    /// Bytes.
    pub bytes: usize,
    /// Events, End excluded.
    pub events: usize,
    /// Control steps.
    pub control_steps: usize,
    /// Frames received.
    pub frames_in: usize,
    /// Largest number of neighbours inside the avoidance radius in one step.
    pub max_in_region: usize,
    /// Mean number of neighbours inside the avoidance radius per step.
    pub mean_in_region: f64,
    /// Simulated seconds covered.
    pub seconds: f64,
}

/// Counts what a tape contains.
pub fn tape_facts(bytes: &[u8]) -> Result<TapeFacts, TapeError> {
    let tape = Tape::parse(bytes)?;
    let big_r = tape.header.params.avoidance_radius_m;
    let mut f = TapeFacts {
        bytes: bytes.len(),
        ..TapeFacts::default()
    };
    let (mut in_region_sum, mut last_us) = (0usize, 0u64);
    let mut events = tape.events();
    while let Some(ev) = events.next() {
        match ev? {
            Entry::Call(CallRecord::Control { now, pose, .. }) => {
                f.control_steps += 1;
                let k = events
                    .neighbours()
                    .filter(|p| (p.x_m - pose.x_m).hypot(p.y_m - pose.y_m) < big_r)
                    .count();
                f.max_in_region = f.max_in_region.max(k);
                in_region_sum += k;
                last_us = now.as_micros();
            }
            Entry::Call(CallRecord::Frame { .. }) => f.frames_in += 1,
            Entry::End(_) => break,
            _ => {}
        }
        f.events += 1;
    }
    f.mean_in_region = in_region_sum as f64 / f.control_steps.max(1) as f64;
    f.seconds = last_us as f64 * 1e-6;
    Ok(f)
}

/// A QEMU log line that [`parse_target_log`] refuses.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogError {
    /// 1-based line number.
    pub line: usize,
    /// What is wrong with it.
    pub fault: LogFault,
}

/// What is wrong with a line of a QEMU log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LogFault {
    /// An `R` line names no tape.
    NoTapeName,
    /// A tape's `R` line comes a second time.
    ReplayedTwice(String),
    /// An `O` line before any `R` line.
    RecordBeforeTape,
    /// An `O` line with an odd number of hex digits.
    OddHexLength,
    /// An `O` line with a pair that is not hex.
    NotHex(ParseIntError),
}

impl fmt::Display for LogError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "line {}: ", self.line)?;
        match &self.fault {
            LogFault::NoTapeName => f.write_str("an R line without tape="),
            LogFault::ReplayedTwice(name) => write!(f, "tape {name} replayed twice"),
            LogFault::RecordBeforeTape => f.write_str("an output record before any R line"),
            LogFault::OddHexLength => f.write_str("odd hex length"),
            LogFault::NotHex(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for LogError {}

/// The output records in a QEMU log, by tape: a line `R tape=NAME …` opens
/// the replay of tape NAME, and every `O <hex>` line after it, up to the next
/// `R` line, is one of its records. An `O` line before any `R` line, or a tape
/// replayed twice, is an error.
pub fn parse_target_log(log: &str) -> Result<BTreeMap<String, Vec<Vec<u8>>>, LogError> {
    let mut tapes: BTreeMap<String, Vec<Vec<u8>>> = BTreeMap::new();
    let mut current: Option<String> = None;
    for (n, line) in log.lines().enumerate() {
        let at = |fault| LogError { line: n + 1, fault };
        if let Some(rest) = line.strip_prefix("R ") {
            let name = rest
                .split_whitespace()
                .find_map(|f| f.strip_prefix("tape="))
                .ok_or_else(|| at(LogFault::NoTapeName))?;
            if tapes.insert(name.to_string(), Vec::new()).is_some() {
                return Err(at(LogFault::ReplayedTwice(name.to_string())));
            }
            current = Some(name.to_string());
            continue;
        }
        let Some(hex) = line.strip_prefix("O ") else {
            continue;
        };
        let records = current
            .as_ref()
            .and_then(|name| tapes.get_mut(name))
            .ok_or_else(|| at(LogFault::RecordBeforeTape))?;
        let hex = hex.trim();
        if hex.len() % 2 != 0 {
            return Err(at(LogFault::OddHexLength));
        }
        let bytes: Result<Vec<u8>, _> = (0..hex.len())
            .step_by(2)
            .map(|k| u8::from_str_radix(&hex[k..k + 2], 16))
            .collect();
        records.push(bytes.map_err(|e| at(LogFault::NotHex(e)))?);
    }
    Ok(tapes)
}

/// How the target's output stream compares with the host's.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Comparison {
    /// Records on the host.
    pub host_records: usize,
    /// Records from the target.
    pub target_records: usize,
    /// Control records compared.
    pub control_steps: usize,
    /// Records whose bytes differ.
    pub differing_records: usize,
    /// Largest |ω_target − ω_host| over both wheels and all steps, rad/s.
    pub max_abs_diff_radps: f64,
    /// Largest difference in units in the last place.
    pub max_ulps: u32,
    /// Non-control records (frames, persists, events, frame results) that differ.
    pub differing_protocol_records: usize,
    /// The first difference, described.
    pub first_difference: Option<String>,
}

impl Comparison {
    /// True when both streams are byte-identical.
    pub fn identical(&self) -> bool {
        self.host_records == self.target_records && self.differing_records == 0
    }
}

fn ulps(a: f32, b: f32) -> u32 {
    // Map the sign-magnitude bit pattern onto a monotone integer line.
    let key = |x: f32| {
        let i = x.to_bits() as i32;
        if i < 0 { i32::MIN - i } else { i }
    };
    (key(a) as i64 - key(b) as i64).unsigned_abs().min(u32::MAX as u64) as u32
}

/// Compares two output streams record by record.
pub fn compare(host: &[Vec<u8>], target: &[Vec<u8>]) -> Comparison {
    let mut c = Comparison {
        host_records: host.len(),
        target_records: target.len(),
        ..Comparison::default()
    };
    for (k, (h, t)) in host.iter().zip(target).enumerate() {
        let parsed = (OutRecord::decode(h), OutRecord::decode(t));
        if let (Ok(OutRecord::Control { wheels: hw, .. }), Ok(OutRecord::Control { wheels: tw, .. })) = &parsed {
            c.control_steps += 1;
            for (a, b) in [(hw.right_radps, tw.right_radps), (hw.left_radps, tw.left_radps)] {
                c.max_abs_diff_radps = c.max_abs_diff_radps.max((a as f64 - b as f64).abs());
                c.max_ulps = c.max_ulps.max(ulps(a, b));
            }
        } else if h != t {
            c.differing_protocol_records += 1;
        }
        if h != t {
            c.differing_records += 1;
            if c.first_difference.is_none() {
                c.first_difference = Some(format!("record {k}: host {:?} target {:?}", parsed.0, parsed.1));
            }
        }
    }
    if c.host_records != c.target_records && c.first_difference.is_none() {
        c.first_difference = Some(format!(
            "host produced {} records, target {}",
            c.host_records, c.target_records
        ));
    }
    c
}

/// The digest of a stream of encoded records, as the image computes it
/// (`firmware::digest`).
pub fn digest(records: &[Vec<u8>]) -> u64 {
    let mut d = Digest::new();
    for r in records {
        d.emit(r);
    }
    d.0
}
