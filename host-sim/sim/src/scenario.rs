//! Scenario files: TOML, every key checked.
//!
//! An unknown key is an error, and so is a value out of range; both name the
//! key (`control.avoidance_radius_m`, ...). Goals that break Assumption 1 are
//! accepted with a warning, since the paper's analysis then no longer holds but
//! the run is still meaningful.
//!
//! Every key has a default: the paper's Section 4 settings with the leader,
//! v_t and start area chosen in `scenarios/paper-sim1.toml`.

use crate::sensing::SensingModel;
use crate::time::Seconds;
use firmware::agent::{GainSchedule, Partners, SwarmKey};
use firmware::vfo::VfoGains;
use firmware::{ControlParams, Law, Platform};
use protocol::Duration;
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;
use std::fmt;
use std::path::{Path, PathBuf};

use crate::leader::Leader;

/// A scenario file that cannot be used, with the key at fault.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioError {
    /// Dotted key, e.g. `control.k1`; empty for a file-level problem.
    pub key: String,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.key.is_empty() {
            write!(f, "{}", self.message)
        } else {
            write!(f, "`{}`: {}", self.key, self.message)
        }
    }
}

impl std::error::Error for ScenarioError {}

fn err(key: &str, message: impl Into<String>) -> ScenarioError {
    ScenarioError {
        key: key.to_string(),
        message: message.into(),
    }
}

/// How goals are assigned to robots at t = 0: the paper's permutation P(0).
#[derive(Debug, Clone, PartialEq)]
pub enum AssignmentSpec {
    /// `"random"` (drawn from the seed) or `"identity"` (robot i gets goal i).
    Named(String),
    /// Explicit: entry i is the goal of robot i. Must be a permutation.
    Explicit(Vec<i64>),
}

/// By hand rather than `untagged`, so that a bad value is told what is
/// expected in the file's terms, not in the name of this type.
impl<'de> Deserialize<'de> for AssignmentSpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        const EXPECTED: &str = "\"random\", \"identity\", \"local\" or a list of goal indices (whole numbers)";
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = AssignmentSpec;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(EXPECTED)
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Self::Value, E> {
                Ok(AssignmentSpec::Named(v.to_string()))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
                let mut out = Vec::new();
                while let Some(v) = seq.next_element::<toml::Value>()? {
                    match v {
                        toml::Value::Integer(g) => out.push(g),
                        other => {
                            return Err(serde::de::Error::custom(format!(
                                "swarm.assignment must be {EXPECTED}; entry {} is a {}",
                                out.len(),
                                other.type_str()
                            )));
                        }
                    }
                }
                Ok(AssignmentSpec::Explicit(out))
            }
        }
        d.deserialize_any(V)
    }
}

/// `[swarm]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SwarmSection {
    /// Number of robots N.
    pub robots: i64,
    /// Seed of every random draw of the run.
    pub seed: u64,
    /// Goals on a circle of this radius around the leader (eq. 2), unless
    /// `goals` is given or `formation = "grid"`.
    pub formation_radius_m: f64,
    /// `"ring"` (the paper's circle, eq. 2; a goal table on every robot, at
    /// most [`crate::boot::HOST_MAX_GOALS`] goals) or `"grid"` (rows of
    /// `formation_columns`, `formation_spacing_m` apart, centred on the
    /// leader; three numbers on every robot, any swarm size).
    pub formation: String,
    /// Distance between neighbouring goals of a grid, m (default 1.5).
    pub formation_spacing_m: f64,
    /// Columns of a grid (default ⌈√N⌉, a square).
    pub formation_columns: Option<i64>,
    /// Explicit goal displacements [[d_x, d_y], ...], one per robot.
    pub goals: Option<Vec<[f64; 2]>>,
    /// Robots start uniformly in [−w, w]², this w.
    pub start_half_width_m: f64,
    /// No two robots start closer than this (rejection sampling). Default: R.
    pub start_min_separation_m: Option<f64>,
    /// Explicit start poses [[x, y, θ], ...], one per robot.
    pub start: Option<Vec<[f64; 3]>>,
    /// Robots start near the formation rather than in the start square:
    /// robot i uniformly within this distance of goal i's position at
    /// t = 0, `start_min_separation_m` from the others
    /// (`start_half_width_m` is then unused).
    pub start_near_goals_m: Option<f64>,
    /// Initial goal assignment P(0): `"random"` (a permutation of all the
    /// goals), `"identity"`, `"local"` (goals permuted within square blocks
    /// of side `assignment_block_m`) or a list of goal indices.
    pub assignment: AssignmentSpec,
    /// The block side of `assignment = "local"`, m.
    pub assignment_block_m: Option<f64>,
    /// Robots farther than this are not sensed (must be ≥ R).
    pub sensing_range_m: f64,
}

/// `[leader]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LeaderSection {
    /// x_l(0).
    pub x_m: f64,
    /// y_l(0).
    pub y_m: f64,
    /// θ_l(0).
    pub theta_rad: f64,
    /// v_l.
    pub v_mps: f64,
    /// ω_l.
    pub omega_radps: f64,
}

/// `[control]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlSection {
    /// k1 of eq. (16).
    pub k1: f64,
    /// k2 of eq. (16).
    pub k2: f64,
    /// k3 of eq. (16).
    pub k3: f64,
    /// t_u of Assumption 2, seconds.
    pub t_u_s: f64,
    /// r of eq. (3).
    pub collision_radius_m: f64,
    /// R of eq. (3).
    pub avoidance_radius_m: f64,
    /// v_t of Assumption 3.
    pub min_speed_mps: f64,
    /// APF gradient held below r + this (see firmware::apf).
    pub apf_inner_margin_m: f64,
    /// The tracking law: `"paper"` (eq. 16, the default) or `"vfo"`
    /// (firmware::vfo).
    pub law: LawName,
    /// `[control.vfo]`: the VFO law's gains; only read with `law = "vfo"`.
    pub vfo: Option<VfoSection>,
}

/// `control.law`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum LawName {
    /// Eq. (16) with Assumption 3.
    #[default]
    Paper,
    /// Vector-field orientation, (V1)–(V5) of firmware::vfo.
    Vfo,
}

/// `[control.vfo]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VfoSection {
    /// k_p of (V1), 1/s.
    pub k_p: f64,
    /// k_a of (V4), 1/s.
    pub k_a: f64,
    /// v_cap of (V2), m/s.
    pub speed_cap_mps: f64,
    /// h_gate of (V4), m/s.
    pub heading_gate_mps: f64,
}

impl Default for VfoSection {
    fn default() -> Self {
        let g = firmware::vfo::VfoGains::default_gains();
        VfoSection {
            k_p: g.k_p as f64,
            k_a: g.k_a as f64,
            speed_cap_mps: g.speed_cap_mps as f64,
            heading_gate_mps: g.heading_gate_mps as f64,
        }
    }
}

/// `[platform]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlatformSection {
    /// Apply the wheel scaling of eqs. (41)–(43).
    pub saturate: bool,
    /// Wheel radius (half the paper's 0.0245 m diameter).
    pub wheel_radius_m: f64,
    /// Wheel base.
    pub wheel_base_m: f64,
    /// ω_max.
    pub wheel_speed_max_radps: f64,
    /// The top speed for the lower bound when the wheels do not saturate
    /// (`saturate = false`); with saturation it is ρ·ω_max.
    pub v_max_mps: Option<f64>,
    /// The plant's largest wheel acceleration, rad/s² (none: instant).
    pub wheel_accel_max_radps2: Option<f64>,
}

/// `[sim]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimSection {
    /// Simulated time.
    pub duration_s: f64,
    /// Control period.
    pub dt_s: f64,
    /// Trace sample period (a multiple of dt_s).
    pub trace_period_s: f64,
    /// Trace every this many robots: ids 0, k, 2k, … (1: every robot).
    pub trace_robot_stride: i64,
    /// Position error under which a robot counts as converged.
    pub convergence_tolerance_m: f64,
    /// The same for `coarse_convergence_time_s`.
    pub coarse_convergence_tolerance_m: f64,
}

/// `[exchange]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExchangeSection {
    /// Distributed goal exchange (Sections 5–9).
    pub enabled: bool,
    /// Each idle robot proposes one exchange per period.
    pub period_s: f64,
    /// Exponent n of criterion (40); 2 is eq. (32).
    pub exponent_n: i64,
    /// Propose (and unacknowledged Decision) retransmission interval.
    pub retransmit_s: f64,
    /// Propose copies before giving up.
    pub propose_attempts: i64,
    /// Interval between Queries of a robot in doubt.
    pub query_interval_s: f64,
    /// One-way radio latency (0: within the control tick, as in the paper).
    pub latency_s: f64,
    /// Extra uniform delay in [0, jitter_s]; reorders frames.
    pub jitter_s: f64,
    /// Frame loss probability.
    pub loss: f64,
    /// Frame duplication probability.
    pub duplicate: f64,
    /// Radio range; robots farther apart cannot exchange. Absent: unlimited,
    /// but for a swarm of more than [`LARGE_SWARM`] robots, which gets
    /// [`LARGE_SWARM_RANGE_M`] (and a warning in the summary saying so).
    pub range_m: Option<f64>,
    /// Whom a robot proposes to: "gain" (the best candidate heard in
    /// beacons, by eq. 40; `firmware::agent`) or "random" (uniformly drawn
    /// from the roster, the first design).
    pub partners: String,
    /// "gain": seconds between two beacons of a robot.
    pub beacon_period_s: f64,
    /// "gain": a candidate heard longer ago than this is not asked.
    pub beacon_max_age_s: f64,
    /// "gain": propose only for an estimated drop of criterion (40) above
    /// this, in mⁿ (m² for n = 2).
    pub min_gain: f64,
    /// "gain": the longest time between two beacons of a robot settled at
    /// its goal (the interval doubles up to it; `firmware::agent::GainSchedule`).
    /// Absent: `beacon_period_s`, a fixed rate.
    pub beacon_period_max_s: Option<f64>,
    /// "gain": how near its goal point a robot is settled, in m.
    pub beacon_settled_m: f64,
    /// "gain": the longest backoff after contention (peer busy, no answer,
    /// crossed), in s; 0: none.
    pub backoff_max_s: f64,
    /// The start-up hold (`firmware::agent::Schedule::start_quiet`): after
    /// boot a robot stands still until it has committed no exchange for
    /// this long, in s; 0: none (the paper's exchange while driving).
    pub start_quiet_s: f64,
    /// The start-up hold ends this long after boot at the latest, in s.
    /// Absent: 10 × `start_quiet_s`.
    pub start_hold_max_s: Option<f64>,
    /// `[exchange.channel]`: a shared channel of finite capacity
    /// (crate::channel). Absent: the paper's ideal radio.
    pub channel: Option<ChannelSection>,
}

/// `[exchange.channel]`: the shared medium (crate::channel states the model).
/// Every default is IEEE 802.15.4 at 2.4 GHz.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ChannelSection {
    /// Bits per second on the air.
    pub bit_rate_bps: i64,
    /// PHY and MAC bytes around every frame (802.15.4: 4 preamble + 1 SFD
    /// + 1 PHR + 9 MAC header + 2 FCS = 17).
    pub overhead_bytes: i64,
    /// The medium stays busy this long after every frame (802.15.4 LIFS:
    /// 640 µs).
    pub ifs_s: f64,
    /// Frames a robot may hold waiting for the medium; the next is lost.
    pub queue_frames: i64,
}

impl Default for ChannelSection {
    fn default() -> Self {
        let c = crate::channel::ChannelConfig::IEEE_802_15_4;
        ChannelSection {
            bit_rate_bps: i64::from(c.bit_rate_bps),
            overhead_bytes: i64::from(c.overhead_bytes),
            ifs_s: c.ifs.as_secs_f64(),
            queue_frames: i64::from(c.queue_frames),
        }
    }
}

impl Default for ExchangeSection {
    fn default() -> Self {
        ExchangeSection {
            enabled: false,
            period_s: 0.1,
            exponent_n: 2,
            retransmit_s: 0.05,
            propose_attempts: 4,
            query_interval_s: 0.2,
            latency_s: 0.0,
            jitter_s: 0.0,
            loss: 0.0,
            duplicate: 0.0,
            range_m: None,
            partners: "gain".into(),
            beacon_period_s: GainSchedule::DEFAULT.beacon_period.as_secs_f64(),
            beacon_max_age_s: GainSchedule::DEFAULT.max_age.as_secs_f64(),
            min_gain: GainSchedule::DEFAULT.min_gain as f64,
            beacon_period_max_s: None,
            beacon_settled_m: GainSchedule::DEFAULT.settled_m as f64,
            backoff_max_s: GainSchedule::DEFAULT.backoff_max.as_secs_f64(),
            start_quiet_s: 0.0,
            start_hold_max_s: None,
            channel: None,
        }
    }
}

/// The validated `[exchange]` section.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exchange {
    /// On or off.
    pub enabled: bool,
    /// Attempt period.
    pub period: Duration,
    /// Protocol tuning.
    pub swap: protocol::swap::SwapConfig,
    /// The radio.
    pub net: crate::network::NetConfig,
    /// Whom robots propose to.
    pub partners: Partners,
    /// The start-up hold (`firmware::agent::Schedule::start_quiet`); zero: none.
    pub start_quiet: Duration,
    /// Its longest duration.
    pub start_hold_max: Duration,
}

/// `[security]`: the swarm's identity and key (Section 9 assumes encrypted
/// links; `firmware::agent` makes them so, under `firmware::agent::SwarmKey`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SecuritySection {
    /// Swarm id carried in every frame header, 0–65535.
    pub swarm_id: i64,
    /// File holding the 256-bit key as 64 hex digits; relative paths are
    /// taken from the scenario file's folder.
    pub key_file: Option<String>,
    /// The key inline, as 64 hex digits (for throwaway scenarios; a key in a
    /// file can be kept out of version control).
    pub key_hex: Option<String>,
}

impl Default for SecuritySection {
    fn default() -> Self {
        SecuritySection {
            swarm_id: 1,
            key_file: None,
            key_hex: None,
        }
    }
}

/// `[adversary]`: an attacker on the radio without the key (`host_sim::adversary`).
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct AdversarySection {
    /// Attempts per second across the swarm; 0: no attacker.
    pub rate_hz: f64,
}

/// Where a scenario's key came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum KeySource {
    /// `security.key_file`, as resolved.
    File(PathBuf),
    /// `security.key_hex`.
    Inline,
    /// Neither was given: derived from the seed, for simulation only, so a
    /// scenario without a key still runs with every frame authenticated.
    DerivedFromSeed,
}

/// The validated `[security]` section.
#[derive(Debug, Clone, PartialEq)]
pub struct Security {
    /// Swarm id and key (its `Debug` does not print the key).
    pub key: SwarmKey,
    /// Where the key came from.
    pub source: KeySource,
}

/// The file as written.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ScenarioFile {
    /// `[swarm]`.
    pub swarm: SwarmSection,
    /// `[leader]`.
    pub leader: LeaderSection,
    /// `[control]`.
    pub control: ControlSection,
    /// `[platform]`.
    pub platform: PlatformSection,
    /// `[sim]`.
    pub sim: SimSection,
    /// `[exchange]`.
    pub exchange: ExchangeSection,
    /// `[security]`.
    pub security: SecuritySection,
    /// `[adversary]`.
    pub adversary: AdversarySection,
    /// `[sensing]`.
    pub sensing: SensingSection,
}

/// `[sensing]`: what a real robot senses (crate::sensing). Every default is
/// the paper's ideal.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SensingSection {
    /// σ of the own x and y, metres.
    pub pose_noise_m: f64,
    /// σ of the own heading, radians.
    pub heading_noise_rad: f64,
    /// σ of each neighbour coordinate, metres.
    pub neighbour_noise_m: f64,
    /// Sensing latency, seconds (rounded to whole control periods).
    pub latency_s: f64,
    /// Probability that a robot's sample is lost in a control period.
    pub dropout: f64,
}

impl Default for SwarmSection {
    fn default() -> Self {
        SwarmSection {
            robots: 48,
            seed: 1,
            formation_radius_m: 10.0,
            formation: "ring".into(),
            formation_spacing_m: 1.5,
            formation_columns: None,
            goals: None,
            start_half_width_m: 10.0,
            start_min_separation_m: None,
            start: None,
            start_near_goals_m: None,
            assignment: AssignmentSpec::Named("random".into()),
            assignment_block_m: None,
            sensing_range_m: 3.0,
        }
    }
}

impl Default for LeaderSection {
    fn default() -> Self {
        LeaderSection {
            x_m: 0.0,
            y_m: 0.0,
            theta_rad: 0.0,
            v_mps: 0.1,
            omega_radps: 0.01,
        }
    }
}

impl Default for ControlSection {
    fn default() -> Self {
        let p = ControlParams::paper();
        ControlSection {
            k1: p.k1 as f64,
            k2: p.k2 as f64,
            k3: p.k3 as f64,
            t_u_s: 1.0,
            collision_radius_m: p.collision_radius_m as f64,
            avoidance_radius_m: p.avoidance_radius_m as f64,
            min_speed_mps: p.min_speed_mps as f64,
            apf_inner_margin_m: p.apf_inner_margin_m as f64,
            law: LawName::Paper,
            vfo: None,
        }
    }
}

impl Default for PlatformSection {
    fn default() -> Self {
        let p = Platform::paper(false);
        PlatformSection {
            saturate: false,
            wheel_radius_m: p.wheel_radius_m as f64,
            wheel_base_m: p.wheel_base_m as f64,
            wheel_speed_max_radps: p.wheel_speed_max_radps as f64,
            v_max_mps: None,
            wheel_accel_max_radps2: None,
        }
    }
}

impl Default for SimSection {
    fn default() -> Self {
        SimSection {
            duration_s: 200.0,
            dt_s: 0.01,
            trace_period_s: 0.1,
            trace_robot_stride: 1,
            convergence_tolerance_m: 0.05,
            coarse_convergence_tolerance_m: 0.5,
        }
    }
}

/// How the initial assignment is chosen, after validation.
#[derive(Debug, Clone, PartialEq)]
pub enum Assignment {
    /// Drawn from the seed.
    Random,
    /// Robot i gets goal i.
    Identity,
    /// Robot i gets goal `p[i]`.
    Explicit(Vec<usize>),
    /// Robot i gets a goal drawn from the seed among those in goal i's
    /// block: the goals are bucketed by the square of side `block_m` their
    /// position at t = 0 lies in, and permuted within each. With robots
    /// started near their own index's goal (`start_near_goals_m`), every
    /// robot's first goal is within a block's diagonal of where it starts,
    /// at any swarm size: a disorder that stays local, where `Random`'s
    /// grows with the formation's width.
    Local {
        /// The side of a block, m.
        block_m: f64,
    },
}

/// A validated scenario, ready to run.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Name, from the file stem.
    pub name: String,
    /// Number of robots.
    pub robots: usize,
    /// Seed.
    pub seed: u64,
    /// Goal displacements d_m, one per goal (eq. 29).
    pub goals: Vec<[f64; 2]>,
    /// The goals are a grid (`swarm.formation = "grid"`): every robot holds
    /// these numbers, not a table, and `goals` are the firmware's own
    /// displacements of it.
    pub grid: Option<GridShape>,
    /// Explicit start poses, or random.
    pub start: Option<Vec<[f64; 3]>>,
    /// Random starts near the goals instead of in the square: robot i
    /// within this distance of goal i at t = 0.
    pub start_near_goals_m: Option<f64>,
    /// Half width of the random start square.
    pub start_half_width_m: f64,
    /// Minimum start separation for random starts.
    pub start_min_separation_m: f64,
    /// P(0).
    pub assignment: Assignment,
    /// Sensing range.
    pub sensing_range_m: f64,
    /// The virtual leader.
    pub leader: Leader,
    /// Controller parameters (f32, as on the robot).
    pub control: ControlParams,
    /// Platform.
    pub platform: Platform,
    /// The top speed the lower bound assumes: ρ·ω_max with saturation,
    /// `platform.v_max_mps` without, else none (crate::limit).
    pub top_speed_mps: Option<f64>,
    /// Sensing noise, latency, dropouts and the wheel limit (crate::sensing).
    pub sensing: SensingModel,
    /// Simulated time.
    pub duration_s: f64,
    /// Control period, integer microseconds (exact lockstep).
    pub dt: Duration,
    /// Trace every this many control steps.
    pub trace_every_steps: u64,
    /// Trace robots 0, k, 2k, … for this k ≥ 1 (`sim.trace_robot_stride`).
    pub trace_robot_stride: usize,
    /// Fine convergence tolerance.
    pub convergence_tolerance_m: f64,
    /// Coarse convergence tolerance.
    pub coarse_convergence_tolerance_m: f64,
    /// Goal exchange and radio settings.
    pub exchange: Exchange,
    /// The swarm key every robot is configured with.
    pub security: Security,
    /// Attacker attempts per second (0: none; in-process transport only).
    pub adversary_rate_hz: f64,
    /// Warnings found while validating (e.g. Assumption 1).
    pub warnings: Vec<String>,
}

impl Scenario {
    /// Where goal `g` is at `t_s` (eq. 29: the leader's position plus the
    /// goal's displacement), f64; NaN for a goal outside the formation.
    pub fn goal_position(&self, g: usize, t_s: f64) -> [f64; 2] {
        let (lx, ly, _) = self.leader.pose_at(t_s);
        let d = self.goals.get(g).copied().unwrap_or([f64::NAN; 2]);
        [lx + d[0], ly + d[1]]
    }

    /// Where goal `g` is at t = 0 ([`Self::goal_position`]).
    pub fn goal_at_start(&self, g: usize) -> [f64; 2] {
        self.goal_position(g, 0.0)
    }

    /// Reads and validates a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text =
            std::fs::read_to_string(path).map_err(|e| err("", format!("cannot read {}: {e}", path.display())))?;
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "scenario".into());
        Self::parse_in(&name, &text, path.parent())
    }

    /// Parses and validates scenario text; a relative `security.key_file`
    /// is taken from the working directory.
    pub fn parse(name: &str, text: &str) -> Result<Self, ScenarioError> {
        Self::parse_in(name, text, None)
    }

    /// Parses and validates scenario text whose relative paths are taken
    /// from `dir`.
    pub fn parse_in(name: &str, text: &str, dir: Option<&Path>) -> Result<Self, ScenarioError> {
        // An empty file is more likely a mistake than a wish for every
        // default; an explicit `[swarm]` alone asks for the defaults.
        if toml::from_str::<toml::Table>(text).is_ok_and(|t| t.is_empty()) {
            return Err(err(
                "",
                format!("{name}: the scenario file is empty; write `[swarm]` alone in it to run every default"),
            ));
        }
        let file: ScenarioFile =
            toml::from_str(text).map_err(|e| err("", format!("{name}: {}", e.to_string().trim_end())))?;
        Self::from_file_in(name, file, dir)
    }

    /// Validates a parsed file (relative paths from the working directory).
    pub fn from_file(name: &str, f: ScenarioFile) -> Result<Self, ScenarioError> {
        Self::from_file_in(name, f, None)
    }

    /// Validates a parsed file whose relative paths are taken from `dir`.
    pub fn from_file_in(name: &str, f: ScenarioFile, dir: Option<&Path>) -> Result<Self, ScenarioError> {
        let control = control_params(&f.control)?;
        let platform = platform(&f.platform)?;
        let top_speed_mps = top_speed(&f.platform, &platform)?;
        let sensing = sensing(&f.sensing, &f.platform, &f.sim)?;
        let robots = robots(&f.swarm)?;
        let grid = grid_shape(&f.swarm, robots)?;
        let goals = match &grid {
            Some(g) => g.goals()?,
            None => goals(&f.swarm, robots)?,
        };
        let start = start(&f.swarm, robots)?;
        if let Some(v) = &start {
            overlapping_start(v, f.control.collision_radius_m)?;
        }
        let (dt, trace_every_steps) = timing(&f.sim)?;
        let s = &f.swarm;
        finite_positive("swarm.start_half_width_m", s.start_half_width_m)?;
        let sep = s.start_min_separation_m.unwrap_or(f.control.avoidance_radius_m);
        if !sep.is_finite() || sep < 0.0 {
            return Err(err("swarm.start_min_separation_m", "must be a finite number ≥ 0"));
        }
        finite_positive("swarm.sensing_range_m", s.sensing_range_m)?;
        if s.sensing_range_m < f.control.avoidance_radius_m {
            return Err(err(
                "swarm.sensing_range_m",
                "must be at least control.avoidance_radius_m (Section 3: sensors reach at least R)",
            ));
        }
        let l = &f.leader;
        for (k, v) in [
            ("leader.x_m", l.x_m),
            ("leader.y_m", l.y_m),
            ("leader.theta_rad", l.theta_rad),
            ("leader.v_mps", l.v_mps),
            ("leader.omega_radps", l.omega_radps),
        ] {
            finite(k, v)?;
        }
        finite_positive("sim.convergence_tolerance_m", f.sim.convergence_tolerance_m)?;
        finite_positive(
            "sim.coarse_convergence_tolerance_m",
            f.sim.coarse_convergence_tolerance_m,
        )?;
        // A grid's closest goals are its spacing apart, checked in grid_shape.
        let mut warnings = match &grid {
            Some(_) => Vec::new(),
            None => assumption1_warnings(&goals, f.control.avoidance_radius_m),
        };
        if let Some(g) = &grid
            && f64::from(g.spacing_m) <= f.control.avoidance_radius_m
        {
            warnings.push(format!(
                "Assumption 1 does not hold: swarm.formation_spacing_m = {} m is not above R = {} m; neighbouring robots will stay in each other's avoidance region",
                g.spacing_m, f.control.avoidance_radius_m
            ));
        }
        if start.is_none() && sep < f.control.collision_radius_m {
            warnings.push(format!(
                "swarm.start_min_separation_m = {sep} m is below control.collision_radius_m = {} m: robots may start overlapping",
                f.control.collision_radius_m
            ));
        }
        Ok(Scenario {
            name: name.to_string(),
            robots,
            seed: s.seed,
            assignment: assignment(&s.assignment, s.assignment_block_m, robots)?,
            goals,
            grid,
            start_near_goals_m: near_goals(s, start.is_some())?,
            start,
            start_half_width_m: s.start_half_width_m,
            start_min_separation_m: sep,
            sensing_range_m: s.sensing_range_m,
            leader: Leader {
                x_m: l.x_m,
                y_m: l.y_m,
                theta_rad: l.theta_rad,
                v_mps: l.v_mps,
                omega_radps: l.omega_radps,
            },
            control,
            platform,
            top_speed_mps,
            sensing,
            duration_s: f.sim.duration_s,
            dt,
            trace_every_steps,
            trace_robot_stride: robot_stride(f.sim.trace_robot_stride)?,
            convergence_tolerance_m: f.sim.convergence_tolerance_m,
            coarse_convergence_tolerance_m: f.sim.coarse_convergence_tolerance_m,
            exchange: {
                let mut x = exchange(&f.exchange)?;
                if x.net.range_m.is_none()
                    && let Some((range_m, warning)) = default_range(robots)
                {
                    x.net.range_m = Some(range_m);
                    warnings.push(warning);
                }
                x
            },
            security: security(&f.security, s.seed, dir)?,
            adversary_rate_hz: {
                let r = f.adversary.rate_hz;
                if !r.is_finite() || !(0.0..=10_000.0).contains(&r) {
                    return Err(err(
                        "adversary.rate_hz",
                        format!("must be a number from 0 to 10000, got {r}"),
                    ));
                }
                r
            },
            warnings,
        })
    }

    /// Number of control steps in the run.
    pub fn steps(&self) -> u64 {
        (self.duration_s * 1e6 / self.dt.as_micros() as f64).round() as u64
    }
}

fn finite(key: &str, v: f64) -> Result<(), ScenarioError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(err(key, "must be a finite number"))
    }
}

/// `sim.trace_robot_stride`: a whole number from 1 to 65 535 (a stride past
/// the swarm's size traces robot 0 alone).
fn robot_stride(k: i64) -> Result<usize, ScenarioError> {
    match usize::try_from(k) {
        Ok(k @ 1..=65_535) => Ok(k),
        _ => Err(err(
            "sim.trace_robot_stride",
            format!("must be a whole number from 1 to 65535, got {k}"),
        )),
    }
}

fn finite_positive(key: &str, v: f64) -> Result<(), ScenarioError> {
    finite(key, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(err(key, format!("must be positive, got {v}")))
    }
}

fn f32_of(key: &str, v: f64) -> Result<f32, ScenarioError> {
    let x = v as f32;
    if v.is_finite() && !x.is_finite() {
        Err(err(key, "is too large for f32"))
    } else {
        Ok(x)
    }
}

fn control_params(c: &ControlSection) -> Result<ControlParams, ScenarioError> {
    for (k, v) in [
        ("control.k1", c.k1),
        ("control.k2", c.k2),
        ("control.k3", c.k3),
        ("control.t_u_s", c.t_u_s),
    ] {
        finite_positive(k, v)?;
    }
    let refresh_period =
        Duration::from_secs_f32(c.t_u_s as f32).ok_or_else(|| err("control.t_u_s", "is out of range"))?;
    let p = ControlParams {
        k1: f32_of("control.k1", c.k1)?,
        k2: f32_of("control.k2", c.k2)?,
        k3: f32_of("control.k3", c.k3)?,
        refresh_period,
        collision_radius_m: f32_of("control.collision_radius_m", c.collision_radius_m)?,
        avoidance_radius_m: f32_of("control.avoidance_radius_m", c.avoidance_radius_m)?,
        min_speed_mps: f32_of("control.min_speed_mps", c.min_speed_mps)?,
        apf_inner_margin_m: f32_of("control.apf_inner_margin_m", c.apf_inner_margin_m)?,
        law: law(c)?,
    };
    p.validate().map_err(|e| {
        let key = match e.param {
            "refresh_period" => "control.t_u_s".to_string(),
            other => format!("control.{other}"),
        };
        err(&key, e.reason)
    })?;
    Ok(p)
}

fn law(c: &ControlSection) -> Result<Law, ScenarioError> {
    match (c.law, &c.vfo) {
        (LawName::Paper, None) => Ok(Law::Paper),
        (LawName::Paper, Some(_)) => Err(err(
            "control.vfo",
            "is given but control.law is \"paper\"; set control.law = \"vfo\" or remove [control.vfo]",
        )),
        (LawName::Vfo, v) => {
            let v = v.clone().unwrap_or_default();
            Ok(Law::Vfo(VfoGains {
                k_p: f32_of("control.vfo.k_p", v.k_p)?,
                k_a: f32_of("control.vfo.k_a", v.k_a)?,
                speed_cap_mps: f32_of("control.vfo.speed_cap_mps", v.speed_cap_mps)?,
                heading_gate_mps: f32_of("control.vfo.heading_gate_mps", v.heading_gate_mps)?,
            }))
        }
    }
}

fn sensing(s: &SensingSection, p: &PlatformSection, sim: &SimSection) -> Result<SensingModel, ScenarioError> {
    for (key, v) in [
        ("sensing.pose_noise_m", s.pose_noise_m),
        ("sensing.heading_noise_rad", s.heading_noise_rad),
        ("sensing.neighbour_noise_m", s.neighbour_noise_m),
        ("sensing.latency_s", s.latency_s),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(err(key, format!("must be a finite number >= 0, got {v}")));
        }
    }
    if !(0.0..1.0).contains(&s.dropout) {
        return Err(err("sensing.dropout", format!("must be in [0, 1), got {}", s.dropout)));
    }
    let latency_steps = (s.latency_s / sim.dt_s).round();
    if latency_steps > 10_000.0 {
        return Err(err(
            "sensing.latency_s",
            format!("is {} control periods; at most 10000", latency_steps),
        ));
    }
    if let Some(a) = p.wheel_accel_max_radps2 {
        finite_positive("platform.wheel_accel_max_radps2", a)?;
    }
    Ok(SensingModel {
        pose_noise_m: s.pose_noise_m,
        heading_noise_rad: s.heading_noise_rad,
        neighbour_noise_m: s.neighbour_noise_m,
        latency_steps: latency_steps as u32,
        dropout: s.dropout,
        wheel_accel_max_radps2: p.wheel_accel_max_radps2,
    })
}

fn top_speed(p: &PlatformSection, plat: &Platform) -> Result<Option<f64>, ScenarioError> {
    match (plat.saturate, p.v_max_mps) {
        (true, None) => Ok(Some(plat.top_speed_mps() as f64)),
        (true, Some(_)) => Err(err(
            "platform.v_max_mps",
            "is only for saturate = false: with saturation the top speed is wheel_radius_m * wheel_speed_max_radps",
        )),
        (false, Some(v)) => {
            finite_positive("platform.v_max_mps", v)?;
            Ok(Some(v))
        }
        (false, None) => Ok(None),
    }
}

fn platform(p: &PlatformSection) -> Result<Platform, ScenarioError> {
    let plat = Platform {
        wheel_radius_m: f32_of("platform.wheel_radius_m", p.wheel_radius_m)?,
        wheel_base_m: f32_of("platform.wheel_base_m", p.wheel_base_m)?,
        wheel_speed_max_radps: f32_of("platform.wheel_speed_max_radps", p.wheel_speed_max_radps)?,
        saturate: p.saturate,
    };
    plat.validate()
        .map_err(|e| err(&format!("platform.{}", e.param), e.reason))?;
    Ok(plat)
}

/// Largest swarm: robot ids are u16 on the radio, and u16::MAX is the
/// broadcast address (`protocol::RobotId::BROADCAST`).
pub const MAX_ROBOTS: usize = u16::MAX as usize;

fn robots(s: &SwarmSection) -> Result<usize, ScenarioError> {
    if s.robots < 1 {
        return Err(err("swarm.robots", format!("must be at least 1, got {}", s.robots)));
    }
    if s.robots > MAX_ROBOTS as i64 {
        return Err(err(
            "swarm.robots",
            format!(
                "must be at most {MAX_ROBOTS} (robot ids are 16-bit on the radio), got {}",
                s.robots
            ),
        ));
    }
    // A goal table (a ring, or explicit goals) is held by every robot.
    let table = crate::boot::HOST_MAX_GOALS;
    if s.formation != "grid" && s.robots > table as i64 {
        return Err(err(
            "swarm.robots",
            format!(
                "is {}, but a ring or an explicit goal list is a table of at most {table} goals on every robot: use swarm.formation = \"grid\" for a larger swarm",
                s.robots
            ),
        ));
    }
    Ok(s.robots as usize)
}

/// A grid formation (`swarm.formation = "grid"`), as every robot holds it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridShape {
    /// Goals.
    pub count: u16,
    /// Goals per row.
    pub columns: u16,
    /// Between neighbouring goals, m (f32 as on the robot).
    pub spacing_m: f32,
}

impl GridShape {
    /// The formation every robot holds.
    pub fn formation<const GOALS: usize>(&self) -> Result<firmware::agent::Formation<GOALS>, ScenarioError> {
        firmware::agent::Formation::grid(self.count, self.columns, self.spacing_m).map_err(|e| {
            err(
                "swarm.formation_spacing_m",
                format!(
                    "{e} (a grid of {} goals, {} columns, {} m apart)",
                    self.count, self.columns, self.spacing_m
                ),
            )
        })
    }

    /// The goals' displacements, exactly the firmware's.
    fn goals(&self) -> Result<Vec<[f64; 2]>, ScenarioError> {
        let f = self.formation::<1>()?;
        Ok((0..self.count)
            .filter_map(|m| f.displacement(protocol::GoalId(m)))
            .map(|p| [f64::from(p.x_m), f64::from(p.y_m)])
            .collect())
    }
}

fn grid_shape(s: &SwarmSection, n: usize) -> Result<Option<GridShape>, ScenarioError> {
    match s.formation.as_str() {
        "ring" => {
            if s.formation_columns.is_some() {
                return Err(err(
                    "swarm.formation_columns",
                    "applies only to swarm.formation = \"grid\"",
                ));
            }
            return Ok(None);
        }
        "grid" => {}
        other => {
            return Err(err(
                "swarm.formation",
                format!("must be \"ring\" or \"grid\", got {other:?}"),
            ));
        }
    }
    if s.goals.is_some() {
        return Err(err("swarm.goals", "cannot be given with swarm.formation = \"grid\""));
    }
    finite_positive("swarm.formation_spacing_m", s.formation_spacing_m)?;
    let columns = match s.formation_columns {
        None => (n as f64).sqrt().ceil() as i64,
        Some(c) if (1..=n as i64).contains(&c) => c,
        Some(c) => {
            return Err(err(
                "swarm.formation_columns",
                format!("must be from 1 to swarm.robots = {n}, got {c}"),
            ));
        }
    };
    let g = GridShape {
        count: n as u16,
        columns: columns as u16,
        spacing_m: s.formation_spacing_m as f32,
    };
    g.formation::<1>()?;
    Ok(Some(g))
}

fn goals(s: &SwarmSection, n: usize) -> Result<Vec<[f64; 2]>, ScenarioError> {
    if let Some(g) = &s.goals {
        if g.len() != n {
            return Err(err(
                "swarm.goals",
                format!("has {} entries but swarm.robots is {n}", g.len()),
            ));
        }
        if g.iter().flatten().any(|v| !v.is_finite()) {
            return Err(err("swarm.goals", "entries must be finite numbers"));
        }
        if g.iter().flatten().any(|v| v.abs() > COORDINATE_MAX_M) {
            return Err(err(
                "swarm.goals",
                format!("entries must be within ±{COORDINATE_MAX_M} m (positions are f32 on the robot)"),
            ));
        }
        return Ok(g.clone());
    }
    finite_positive("swarm.formation_radius_m", s.formation_radius_m)?;
    let r = s.formation_radius_m;
    if r > COORDINATE_MAX_M {
        return Err(err(
            "swarm.formation_radius_m",
            format!("must be at most {COORDINATE_MAX_M} m (positions are f32 on the robot), got {r}"),
        ));
    }
    Ok((0..n)
        .map(|i| {
            let a = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
            [r * a.cos(), r * a.sin()]
        })
        .collect())
}

/// Largest coordinate a goal displacement may have: the robot holds positions
/// in f32, whose step at 10 km is about 1 mm.
const COORDINATE_MAX_M: f64 = 10_000.0;

/// Explicit start poses closer than the collision radius r: two robots that
/// overlap at t = 0 (where eq. (3) has no gradient) are refused.
fn overlapping_start(start: &[[f64; 3]], r: f64) -> Result<(), ScenarioError> {
    for i in 0..start.len() {
        for j in i + 1..start.len() {
            let d = (start[i][0] - start[j][0]).hypot(start[i][1] - start[j][1]);
            if d < r {
                return Err(err(
                    "swarm.start",
                    format!(
                        "robots {i} and {j} start {d:.3} m apart, closer than control.collision_radius_m = {r} m: they overlap at t = 0"
                    ),
                ));
            }
        }
    }
    Ok(())
}

fn start(s: &SwarmSection, n: usize) -> Result<Option<Vec<[f64; 3]>>, ScenarioError> {
    match &s.start {
        None => Ok(None),
        Some(v) if v.len() != n => Err(err(
            "swarm.start",
            format!("has {} entries but swarm.robots is {n}", v.len()),
        )),
        Some(v) if v.iter().flatten().any(|x| !x.is_finite()) => {
            Err(err("swarm.start", "entries must be finite numbers"))
        }
        Some(v) => Ok(Some(v.clone())),
    }
}

/// `swarm.start_near_goals_m`, checked: a finite distance ≥ 0, and not
/// beside explicit start poses.
fn near_goals(s: &SwarmSection, explicit_start: bool) -> Result<Option<f64>, ScenarioError> {
    const KEY: &str = "swarm.start_near_goals_m";
    match s.start_near_goals_m {
        None => Ok(None),
        Some(_) if explicit_start => Err(err(KEY, "cannot be given with swarm.start (explicit start poses)")),
        Some(r) if !(r.is_finite() && r >= 0.0) => Err(err(KEY, format!("must be a finite number ≥ 0, got {r}"))),
        Some(r) => Ok(Some(r)),
    }
}

fn assignment(a: &AssignmentSpec, block_m: Option<f64>, n: usize) -> Result<Assignment, ScenarioError> {
    const BLOCK: &str = "swarm.assignment_block_m";
    let local = matches!(a, AssignmentSpec::Named(s) if s == "local");
    match (local, block_m) {
        (true, Some(b)) if b.is_finite() && b > 0.0 => return Ok(Assignment::Local { block_m: b }),
        (true, Some(b)) => return Err(err(BLOCK, format!("must be a finite number > 0, got {b}"))),
        (true, None) => return Err(err(BLOCK, "must be given with swarm.assignment = \"local\"")),
        (false, Some(_)) => return Err(err(BLOCK, "applies only to swarm.assignment = \"local\"")),
        (false, None) => {}
    }
    match a {
        AssignmentSpec::Named(s) if s == "random" => Ok(Assignment::Random),
        AssignmentSpec::Named(s) if s == "identity" => Ok(Assignment::Identity),
        AssignmentSpec::Named(s) => Err(err(
            "swarm.assignment",
            format!("must be \"random\", \"identity\", \"local\" or a list of goal indices, got \"{s}\""),
        )),
        AssignmentSpec::Explicit(p) => {
            if p.len() != n {
                return Err(err(
                    "swarm.assignment",
                    format!("has {} entries but swarm.robots is {n}", p.len()),
                ));
            }
            let mut seen = vec![false; n];
            for &g in p {
                let ok = g >= 0 && (g as u64) < n as u64;
                let idx = g as usize;
                if !ok || seen[idx] {
                    return Err(err(
                        "swarm.assignment",
                        format!("is not a permutation of 0..{n}: goal {g} is out of range or repeated"),
                    ));
                }
                seen[idx] = true;
            }
            Ok(Assignment::Explicit(p.iter().map(|&g| g as usize).collect()))
        }
    }
}

fn duration_of(key: &str, secs: f64, allow_zero: bool) -> Result<Duration, ScenarioError> {
    finite(key, secs)?;
    if secs < 0.0 || (!allow_zero && secs == 0.0) {
        return Err(err(
            key,
            if allow_zero {
                "must not be negative"
            } else {
                "must be positive"
            },
        ));
    }
    Duration::from_secs_f32(secs as f32).ok_or_else(|| err(key, "is out of range"))
}

/// `max` (key, value as written, parsed) unless it is below `min` (key,
/// value as written, parsed): an upper bound that must not undercut its base.
fn at_least(max: (&str, f64, Duration), min: (&str, f64, Duration)) -> Result<Duration, ScenarioError> {
    let ((key, secs, bound), (min_key, min_secs, base)) = (max, min);
    if bound.as_micros() < base.as_micros() {
        return Err(err(key, format!("must be at least {min_key} ({min_secs}), got {secs}")));
    }
    Ok(bound)
}

fn probability(key: &str, p: f64) -> Result<f64, ScenarioError> {
    if p.is_finite() && (0.0..=1.0).contains(&p) {
        Ok(p)
    } else {
        Err(err(key, format!("must be in [0, 1], got {p}")))
    }
}

fn security(sec: &SecuritySection, seed: u64, dir: Option<&Path>) -> Result<Security, ScenarioError> {
    let swarm_id = u16::try_from(sec.swarm_id).map_err(|_| {
        err(
            "security.swarm_id",
            format!("must be an integer from 0 to 65535, got {}", sec.swarm_id),
        )
    })?;
    let (key, source) = match (&sec.key_file, &sec.key_hex) {
        (Some(_), Some(_)) => {
            return Err(err(
                "security.key_hex",
                "give either security.key_file or security.key_hex, not both",
            ));
        }
        (Some(file), None) => {
            let path = match dir {
                Some(d) if Path::new(file).is_relative() => d.join(file),
                _ => PathBuf::from(file),
            };
            let text = std::fs::read_to_string(&path)
                .map_err(|e| err("security.key_file", format!("cannot read {}: {e}", path.display())))?;
            let key =
                parse_key(text.trim()).map_err(|m| err("security.key_file", format!("{}: {m}", path.display())))?;
            (key, KeySource::File(path))
        }
        (None, Some(hex)) => (
            parse_key(hex.trim()).map_err(|m| err("security.key_hex", m.to_string()))?,
            KeySource::Inline,
        ),
        (None, None) => (derived_key(seed), KeySource::DerivedFromSeed),
    };
    Ok(Security {
        key: SwarmKey::new(swarm_id, key),
        source,
    })
}

/// Why a text is not a swarm key ([`parse_key`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum KeyError {
    /// Not 64 characters; how many there are.
    Length(usize),
    /// A character that is not a hex digit, and its 1-based position.
    NotHex {
        /// The character.
        c: char,
        /// Its position, from 1.
        position: usize,
    },
    /// All 256 bits zero.
    AllZeros,
}

impl fmt::Display for KeyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            KeyError::Length(n) => write!(f, "expected 64 hex digits (a 256-bit key), found {n} characters"),
            KeyError::NotHex { c, position } => write!(f, "character {c:?} at position {position} is not a hex digit"),
            KeyError::AllZeros => f.write_str("a key of all zeros is not a key"),
        }
    }
}

impl std::error::Error for KeyError {}

/// 64 hex digits into a 256-bit key; the error says what is wrong.
pub fn parse_key(hex: &str) -> Result<[u8; 32], KeyError> {
    let digits: Vec<char> = hex.chars().collect();
    if digits.len() != 64 {
        return Err(KeyError::Length(digits.len()));
    }
    let mut key = [0u8; 32];
    for (i, pair) in digits.chunks(2).enumerate() {
        let mut byte = 0u8;
        for (j, &c) in pair.iter().enumerate() {
            let v = c.to_digit(16).ok_or(KeyError::NotHex {
                c,
                position: 2 * i + j + 1,
            })?;
            byte = (byte << 4) | v as u8;
        }
        key[i] = byte;
    }
    if key == [0u8; 32] {
        return Err(KeyError::AllZeros);
    }
    Ok(key)
}

/// The key of a scenario that names none: drawn from the seed, so runs stay
/// reproducible. For simulation only: anyone who knows the seed knows it.
fn derived_key(seed: u64) -> [u8; 32] {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6b65_795f_6b65_795f);
    let mut key = [0u8; 32];
    rng.fill_bytes(&mut key);
    key
}

/// Above this many robots an unset `exchange.range_m` is not unlimited.
pub const LARGE_SWARM: usize = 1024;

/// The radio range a large swarm gets when the scenario gives none, m: a
/// low-power radio's, and what keeps a broadcast's cost bounded by its
/// neighbourhood rather than the swarm.
pub const LARGE_SWARM_RANGE_M: f64 = 10.0;

/// The range a swarm of `robots` gets when `exchange.range_m` is not given,
/// with the warning that says so.
fn default_range(robots: usize) -> Option<(f64, String)> {
    (robots > LARGE_SWARM).then(|| {
        (
            LARGE_SWARM_RANGE_M,
            format!(
                "exchange.range_m is not given: a swarm of {robots} robots (more than {LARGE_SWARM}) gets a radio range of {LARGE_SWARM_RANGE_M} m, not an unlimited one"
            ),
        )
    })
}

fn exchange(e: &ExchangeSection) -> Result<Exchange, ScenarioError> {
    if !(1..=8).contains(&e.exponent_n) {
        return Err(err(
            "exchange.exponent_n",
            format!("must be an integer from 1 to 8, got {}", e.exponent_n),
        ));
    }
    if !(1..=100).contains(&e.propose_attempts) {
        return Err(err(
            "exchange.propose_attempts",
            format!("must be from 1 to 100, got {}", e.propose_attempts),
        ));
    }
    if let Some(r) = e.range_m {
        finite_positive("exchange.range_m", r)?;
    }
    let partners = match e.partners.as_str() {
        "random" => Partners::Random,
        "gain" => {
            if !(e.min_gain.is_finite() && e.min_gain >= 0.0 && e.min_gain <= f32::MAX as f64) {
                return Err(err(
                    "exchange.min_gain",
                    format!("must be a finite number of at least 0, got {}", e.min_gain),
                ));
            }
            let beacon_period = duration_of("exchange.beacon_period_s", e.beacon_period_s, false)?;
            let beacon_period_max = match e.beacon_period_max_s {
                None => beacon_period,
                Some(s) => at_least(
                    (
                        "exchange.beacon_period_max_s",
                        s,
                        duration_of("exchange.beacon_period_max_s", s, false)?,
                    ),
                    ("beacon_period_s", e.beacon_period_s, beacon_period),
                )?,
            };
            if !(e.beacon_settled_m.is_finite() && (0.0..=f32::MAX as f64).contains(&e.beacon_settled_m)) {
                return Err(err(
                    "exchange.beacon_settled_m",
                    format!("must be a finite number of at least 0, got {}", e.beacon_settled_m),
                ));
            }
            Partners::Gain(GainSchedule {
                beacon_period,
                max_age: duration_of("exchange.beacon_max_age_s", e.beacon_max_age_s, false)?,
                min_gain: e.min_gain as f32,
                beacon_period_max,
                settled_m: e.beacon_settled_m as f32,
                backoff_max: duration_of("exchange.backoff_max_s", e.backoff_max_s, true)?,
            })
        }
        other => {
            return Err(err(
                "exchange.partners",
                format!("must be \"gain\" or \"random\", got {other:?}"),
            ));
        }
    };
    let start_quiet = duration_of("exchange.start_quiet_s", e.start_quiet_s, true)?;
    let start_hold_max = match e.start_hold_max_s {
        None => duration_of("exchange.start_quiet_s", e.start_quiet_s * 10.0, true)?,
        Some(s) => at_least(
            (
                "exchange.start_hold_max_s",
                s,
                duration_of("exchange.start_hold_max_s", s, true)?,
            ),
            ("start_quiet_s", e.start_quiet_s, start_quiet),
        )?,
    };
    Ok(Exchange {
        partners,
        start_quiet,
        start_hold_max,
        enabled: e.enabled,
        period: duration_of("exchange.period_s", e.period_s, false)?,
        swap: protocol::swap::SwapConfig {
            exponent_n: e.exponent_n as u8,
            retransmit: duration_of("exchange.retransmit_s", e.retransmit_s, false)?,
            propose_attempts: e.propose_attempts as u8,
            query_interval: duration_of("exchange.query_interval_s", e.query_interval_s, false)?,
            seq_block: protocol::swap::SwapConfig::DEFAULT.seq_block,
        },
        net: crate::network::NetConfig {
            latency: duration_of("exchange.latency_s", e.latency_s, true)?,
            jitter: duration_of("exchange.jitter_s", e.jitter_s, true)?,
            loss: probability("exchange.loss", e.loss)?,
            duplicate: probability("exchange.duplicate", e.duplicate)?,
            range_m: e.range_m,
            channel: e.channel.as_ref().map(channel).transpose()?,
        },
    })
}

fn channel(c: &ChannelSection) -> Result<crate::channel::ChannelConfig, ScenarioError> {
    let whole = |key: &str, v: i64, lo: i64, hi: i64| {
        if (lo..=hi).contains(&v) {
            Ok(v)
        } else {
            Err(err(key, format!("must be an integer from {lo} to {hi}, got {v}")))
        }
    };
    let bit_rate = whole("exchange.channel.bit_rate_bps", c.bit_rate_bps, 1_000, 1_000_000_000)?;
    let overhead = whole("exchange.channel.overhead_bytes", c.overhead_bytes, 0, 1_000)?;
    let queue = whole("exchange.channel.queue_frames", c.queue_frames, 1, 1_024)?;
    finite("exchange.channel.ifs_s", c.ifs_s)?;
    if !(0.0..=1.0).contains(&c.ifs_s) {
        return Err(err(
            "exchange.channel.ifs_s",
            format!("must be from 0 to 1 s, got {}", c.ifs_s),
        ));
    }
    Ok(crate::channel::ChannelConfig {
        bit_rate_bps: bit_rate as u32,
        overhead_bytes: overhead as u32,
        ifs: Duration::from_micros((c.ifs_s * 1e6).round() as u64),
        queue_frames: queue as u16,
    })
}

fn timing(s: &SimSection) -> Result<(Duration, u64), ScenarioError> {
    finite_positive("sim.duration_s", s.duration_s)?;
    finite_positive("sim.dt_s", s.dt_s)?;
    finite_positive("sim.trace_period_s", s.trace_period_s)?;
    let dt_us = (s.dt_s * 1e6).round();
    if dt_us < 1.0 || (dt_us - s.dt_s * 1e6).abs() > 1e-3 {
        return Err(err("sim.dt_s", "must be a whole number of microseconds, at least 1 µs"));
    }
    if s.dt_s > s.duration_s {
        return Err(err("sim.dt_s", "must not exceed sim.duration_s"));
    }
    if s.duration_s / s.dt_s > 1e9 {
        return Err(err("sim.duration_s", "needs more than 10⁹ steps"));
    }
    let every = s.trace_period_s / s.dt_s;
    if every < 0.999 || (every - every.round()).abs() > 1e-6 {
        return Err(err("sim.trace_period_s", "must be a whole multiple of sim.dt_s"));
    }
    Ok((Duration::from_micros(dt_us as u64), every.round() as u64))
}

fn assumption1_warnings(goals: &[[f64; 2]], big_r: f64) -> Vec<String> {
    let mut out = Vec::new();
    let mut closest: Option<(usize, usize, f64)> = None;
    let mut count = 0usize;
    for i in 0..goals.len() {
        for j in i + 1..goals.len() {
            let d = ((goals[i][0] - goals[j][0]).powi(2) + (goals[i][1] - goals[j][1]).powi(2)).sqrt();
            if d <= big_r {
                count += 1;
                if closest.is_none_or(|(_, _, c)| d < c) {
                    closest = Some((i, j, d));
                }
            }
        }
    }
    if let Some((i, j, d)) = closest {
        out.push(format!(
            "Assumption 1 does not hold: {count} goal pair(s) are within R = {big_r} m of each other (closest: goals {i} and {j}, {d:.3} m); robots there will stay in each other's avoidance region"
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Scenario, ScenarioError> {
        Scenario::parse("t", text)
    }

    /// Parsing `text` fails with a message that names `what`.
    fn assert_error_names(text: &str, what: &str) {
        let e = parse(text).unwrap_err();
        assert!(e.to_string().contains(what), "{e}");
    }

    #[test]
    fn test_defaults_are_the_paper() {
        let s = parse("[swarm]\n").unwrap();
        assert_eq!(s.robots, 48);
        assert_eq!(s.control, ControlParams::paper());
        assert_eq!(s.dt, Duration::from_millis(10));
        assert_eq!(s.steps(), 20_000);
        assert!(s.warnings.is_empty());
        // Neighbouring goals on the 10 m circle are 1.31 m apart.
        let g = &s.goals;
        let d = ((g[0][0] - g[1][0]).powi(2) + (g[0][1] - g[1][1]).powi(2)).sqrt();
        assert!((d - 1.308).abs() < 1e-3, "{d}");
    }

    #[test]
    fn test_channel_is_off_by_default_and_802_15_4_when_asked() {
        assert_eq!(
            parse("[exchange]\nenabled = true\n").unwrap().exchange.net.channel,
            None
        );
        let s = parse("[exchange.channel]\nbit_rate_bps = 250000\n").unwrap();
        assert_eq!(
            s.exchange.net.channel,
            Some(crate::channel::ChannelConfig::IEEE_802_15_4)
        );
        assert_error_names("[exchange.channel]\nbitrate = 1\n", "bitrate");
    }

    #[test]
    fn test_unknown_key_is_named() {
        assert_error_names("[control]\nk4 = 1.0\n", "k4");
        assert_error_names("[swram]\nrobots = 3\n", "swram");
    }

    #[test]
    fn test_out_of_range_values_are_named() {
        let cases = [
            ("[control]\navoidance_radius_m = 0.3\n", "control.avoidance_radius_m"),
            ("[control]\navoidance_radius_m = 0.2\n", "control.avoidance_radius_m"),
            ("[control]\nk1 = 0.0\n", "control.k1"),
            ("[control]\nk2 = -0.5\n", "control.k2"),
            ("[control]\nk3 = nan\n", "control.k3"),
            ("[control]\nt_u_s = 0.0\n", "control.t_u_s"),
            ("[swarm]\nrobots = 0\n", "swarm.robots"),
            ("[swarm]\nrobots = 3\nassignment = [0, 0, 1]\n", "swarm.assignment"),
            ("[swarm]\nrobots = 3\nassignment = [0, 1, 3]\n", "swarm.assignment"),
            ("[swarm]\nrobots = 3\nassignment = [0, 1]\n", "swarm.assignment"),
            ("[swarm]\nassignment = \"best\"\n", "swarm.assignment"),
            ("[swarm]\nassignment = \"local\"\n", "swarm.assignment_block_m"),
            (
                "[swarm]\nassignment = \"local\"\nassignment_block_m = 0.0\n",
                "swarm.assignment_block_m",
            ),
            (
                "[swarm]\nassignment = \"local\"\nassignment_block_m = nan\n",
                "swarm.assignment_block_m",
            ),
            ("[swarm]\nassignment_block_m = 6.0\n", "swarm.assignment_block_m"),
            ("[swarm]\nstart_near_goals_m = -0.5\n", "swarm.start_near_goals_m"),
            ("[swarm]\nstart_near_goals_m = inf\n", "swarm.start_near_goals_m"),
            (
                "[swarm]\nrobots = 1\nstart = [[0.0, 0.0, 0.0]]\nstart_near_goals_m = 0.5\n",
                "swarm.start_near_goals_m",
            ),
            ("[swarm]\nsensing_range_m = 1.0\n", "swarm.sensing_range_m"),
            ("[swarm]\nrobots = 2\ngoals = [[0.0, 0.0]]\n", "swarm.goals"),
            ("[sim]\ndt_s = 0.0\n", "sim.dt_s"),
            ("[sim]\ntrace_period_s = 0.015\n", "sim.trace_period_s"),
            ("[sim]\ntrace_robot_stride = 0\n", "sim.trace_robot_stride"),
            ("[sim]\ntrace_robot_stride = -3\n", "sim.trace_robot_stride"),
            ("[sim]\ntrace_robot_stride = 65536\n", "sim.trace_robot_stride"),
            ("[sim]\nduration_s = -1.0\n", "sim.duration_s"),
            ("[platform]\nwheel_radius_m = 0.0\n", "platform.wheel_radius_m"),
            ("[leader]\nv_mps = inf\n", "leader.v_mps"),
            ("[exchange]\nexponent_n = 0\n", "exchange.exponent_n"),
            ("[exchange]\nloss = 1.5\n", "exchange.loss"),
            ("[exchange]\nduplicate = -0.1\n", "exchange.duplicate"),
            ("[exchange]\nperiod_s = 0.0\n", "exchange.period_s"),
            ("[exchange]\nlatency_s = -1.0\n", "exchange.latency_s"),
            ("[exchange]\nrange_m = 0.0\n", "exchange.range_m"),
            ("[exchange]\npropose_attempts = 0\n", "exchange.propose_attempts"),
            ("[exchange]\npartners = \"best\"\n", "exchange.partners"),
            ("[exchange]\nbeacon_period_s = 0.0\n", "exchange.beacon_period_s"),
            ("[exchange]\nbeacon_max_age_s = -1.0\n", "exchange.beacon_max_age_s"),
            ("[exchange]\nmin_gain = nan\n", "exchange.min_gain"),
            ("[exchange]\nmin_gain = -0.5\n", "exchange.min_gain"),
            (
                "[exchange]\nbeacon_period_s = 2.0\nbeacon_period_max_s = 1.0\n",
                "exchange.beacon_period_max_s",
            ),
            ("[exchange]\nbeacon_settled_m = -1.0\n", "exchange.beacon_settled_m"),
            ("[exchange]\nbackoff_max_s = -0.1\n", "exchange.backoff_max_s"),
            ("[exchange]\nstart_quiet_s = -1.0\n", "exchange.start_quiet_s"),
            ("[exchange]\nstart_quiet_s = nan\n", "exchange.start_quiet_s"),
            (
                "[exchange]\nstart_quiet_s = 2.0\nstart_hold_max_s = 1.0\n",
                "exchange.start_hold_max_s",
            ),
            ("[exchange]\nstart_hold_max_s = -1.0\n", "exchange.start_hold_max_s"),
            (
                "[exchange.channel]\nbit_rate_bps = 0\n",
                "exchange.channel.bit_rate_bps",
            ),
            (
                "[exchange.channel]\noverhead_bytes = -1\n",
                "exchange.channel.overhead_bytes",
            ),
            (
                "[exchange.channel]\nqueue_frames = 0\n",
                "exchange.channel.queue_frames",
            ),
            ("[exchange.channel]\nifs_s = -0.001\n", "exchange.channel.ifs_s"),
            ("[exchange.channel]\nifs_s = nan\n", "exchange.channel.ifs_s"),
        ];
        for (text, key) in cases {
            let e = parse(text).unwrap_err();
            assert_eq!(e.key, key, "{text}: {e}");
            assert!(e.to_string().contains(key));
        }
    }

    const HEX: &str = "000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f";

    #[test]
    fn test_security_key_inline_file_and_derived() {
        let s = parse(&format!("[security]\nswarm_id = 7\nkey_hex = \"{HEX}\"\n")).unwrap();
        assert_eq!(s.security.source, KeySource::Inline);
        assert_eq!(s.security.key.swarm_id(), 7);
        assert_eq!(s.security.key.key()[31], 0x1f);
        let dir = std::env::temp_dir().join(format!("kw-key-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("swarm.key"), format!("{HEX}\n")).unwrap();
        let s = Scenario::parse_in("t", "[security]\nkey_file = \"swarm.key\"\n", Some(&dir)).unwrap();
        assert_eq!(s.security.source, KeySource::File(dir.join("swarm.key")));
        assert_eq!(s.security.key.key()[1], 0x01);
        // No key given: one derived from the seed, equal for equal seeds.
        let (a, b, c) = (
            parse("[swarm]\n").unwrap(),
            parse("[swarm]\n").unwrap(),
            parse("[swarm]\nseed = 2\n").unwrap(),
        );
        assert_eq!(a.security.source, KeySource::DerivedFromSeed);
        assert_eq!(a.security.key, b.security.key);
        assert_ne!(a.security.key, c.security.key);
        // The key is never printed.
        assert!(!format!("{:?}", parse(&format!("[security]\nkey_hex = \"{HEX}\"\n")).unwrap()).contains("1a, 1b"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn test_security_errors_name_the_key_and_the_problem() {
        let bad_char = format!("{}g", &HEX[..63]);
        let cases = [
            (
                "[security]\nswarm_id = 70000\n".to_string(),
                "security.swarm_id",
                "0 to 65535",
            ),
            (
                "[security]\nswarm_id = -1\n".to_string(),
                "security.swarm_id",
                "0 to 65535",
            ),
            (
                "[security]\nkey_hex = \"abcd\"\n".to_string(),
                "security.key_hex",
                "found 4 characters",
            ),
            (
                format!("[security]\nkey_hex = \"{bad_char}\"\n"),
                "security.key_hex",
                "position 64",
            ),
            (
                format!("[security]\nkey_hex = \"{}\"\n", "0".repeat(64)),
                "security.key_hex",
                "all zeros",
            ),
            (
                format!("[security]\nkey_hex = \"{HEX}\"\nkey_file = \"k\"\n"),
                "security.key_hex",
                "not both",
            ),
            (
                "[security]\nkey_file = \"/nonexistent/swarm.key\"\n".to_string(),
                "security.key_file",
                "cannot read",
            ),
            (
                "[adversary]\nrate_hz = -1.0\n".to_string(),
                "adversary.rate_hz",
                "0 to 10000",
            ),
        ];
        for (text, key, what) in cases {
            let e = parse(&text).unwrap_err();
            assert_eq!(e.key, key, "{text}: {e}");
            assert!(e.to_string().contains(what), "{text}: {e}");
        }
        assert_error_names("[security]\nkey = \"x\"\n", "key");
    }

    #[test]
    fn test_wrong_type_names_the_key() {
        assert_error_names("[platform]\nsaturate = 3\n", "saturate");
    }

    #[test]
    fn test_assumption1_violation_warns() {
        let s = parse("[swarm]\nrobots = 3\ngoals = [[0.0, 0.0], [1.0, 0.0], [5.0, 0.0]]\n").unwrap();
        assert_eq!(s.warnings.len(), 1);
        assert!(s.warnings[0].contains("Assumption 1"));
    }

    #[test]
    fn test_empty_file_is_an_error_and_a_bare_section_runs_the_defaults() {
        for text in ["", "\n  \n", "# only a comment\n"] {
            let e = parse(text).unwrap_err().to_string();
            assert!(e.contains("is empty") && e.contains("`[swarm]`"), "{text:?}: {e}");
        }
        assert_eq!(parse("[sim]\n").unwrap().robots, 48);
    }

    #[test]
    fn test_limits_name_the_right_key_and_no_internal_type() {
        let e = parse("[swarm]\nformation_radius_m = 1e39\n").unwrap_err();
        assert_eq!(e.key, "swarm.formation_radius_m", "{e}");
        let e = parse("[swarm]\nrobots = 2\ngoals = [[0.0, 0.0], [2e4, 0.0]]\n").unwrap_err();
        assert_eq!(e.key, "swarm.goals", "{e}");
        let e = parse("[swarm]\nrobots = 3\nassignment = [0.0, 1.0, 2.0]\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("assignment") && e.contains("goal indices") && !e.contains("AssignmentSpec"),
            "{e}"
        );
        let e = parse("[swarm]\nassignment = 3\n").unwrap_err().to_string();
        assert!(e.contains("goal indices") && !e.contains("AssignmentSpec"), "{e}");
        // The stated robot limit is the real one: the largest swarm builds.
        let max = crate::boot::HOST_MAX_GOALS;
        let e = parse(&format!("[swarm]\nrobots = {}\n", max + 1)).unwrap_err();
        assert_eq!(e.key, "swarm.robots");
        assert!(e.to_string().contains(&format!("at most {max}")), "{e}");
        let s = parse(&format!("[swarm]\nrobots = {max}\nformation_radius_m = 200.0\nstart_half_width_m = 100.0\n[sim]\nduration_s = 0.01\n")).unwrap();
        crate::World::new(s).unwrap();
        // A grid is three numbers on every robot: up to the radio's 65 535.
        let grid = |n: usize| {
            format!(
                "[swarm]\nrobots = {n}\nformation = \"grid\"\nstart_half_width_m = 400.0\nstart_min_separation_m = 0.5\n"
            )
        };
        let s = parse(&grid(MAX_ROBOTS)).unwrap();
        assert_eq!((s.goals.len(), s.grid.map(|g| g.columns)), (MAX_ROBOTS, Some(256)));
        let e = parse(&grid(MAX_ROBOTS + 1)).unwrap_err();
        assert_eq!(e.key, "swarm.robots");
        assert!(e.to_string().contains("at most 65535"), "{e}");
    }

    #[test]
    fn test_a_large_swarm_without_a_radio_range_gets_one_and_is_told() {
        let grid = |n: usize, range: &str| {
            parse(&format!("[swarm]\nrobots = {n}\nformation = \"grid\"\nstart_half_width_m = 40.0\nstart_min_separation_m = 0.6\n[exchange]\n{range}\n")).unwrap()
        };
        let big = grid(LARGE_SWARM + 1, "");
        assert_eq!(big.exchange.net.range_m, Some(LARGE_SWARM_RANGE_M));
        assert!(
            big.warnings.iter().any(|w| w.contains("exchange.range_m is not given")),
            "{:?}",
            big.warnings
        );
        let given = grid(LARGE_SWARM + 1, "range_m = 25.0");
        assert_eq!(given.exchange.net.range_m, Some(25.0));
        assert!(!given.warnings.iter().any(|w| w.contains("exchange.range_m")));
        let small = grid(LARGE_SWARM, "");
        assert_eq!(small.exchange.net.range_m, None, "unlimited, as the paper's radio");
    }

    #[test]
    fn test_grid_formation_is_the_firmwares_and_its_keys_are_checked() {
        let s = parse("[swarm]\nrobots = 5\nformation = \"grid\"\nformation_columns = 2\nformation_spacing_m = 2.0\n")
            .unwrap();
        assert_eq!(
            s.goals,
            [[-1.0, -2.0], [1.0, -2.0], [-1.0, 0.0], [1.0, 0.0], [-1.0, 2.0]]
        );
        assert!(s.warnings.is_empty(), "{:?}", s.warnings);
        let close = parse("[swarm]\nrobots = 4\nformation = \"grid\"\nformation_spacing_m = 1.0\n").unwrap();
        assert!(
            close.warnings.iter().any(|w| w.contains("Assumption 1")),
            "{:?}",
            close.warnings
        );
        for (text, key) in [
            ("formation = \"square\"", "swarm.formation"),
            ("formation = \"grid\"\nformation_columns = 0", "swarm.formation_columns"),
            ("formation = \"grid\"\nformation_columns = 9", "swarm.formation_columns"),
            ("formation_columns = 2", "swarm.formation_columns"),
            (
                "formation = \"grid\"\nformation_spacing_m = -1.0",
                "swarm.formation_spacing_m",
            ),
            (
                "formation = \"grid\"\nformation_spacing_m = 1e9",
                "swarm.formation_spacing_m",
            ),
            (
                "formation = \"grid\"\ngoals = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]",
                "swarm.goals",
            ),
        ] {
            let e = parse(&format!("[swarm]\nrobots = 4\n{text}\n")).unwrap_err();
            assert_eq!(e.key, key, "{text}: {e}");
        }
        // A ring past the goal table names the way out.
        assert_error_names("[swarm]\nrobots = 2000\n", "formation = \"grid\"");
    }

    #[test]
    fn test_overlapping_start_poses_are_refused() {
        let e =
            parse("[swarm]\nrobots = 3\nstart = [[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [0.0, 0.0, 1.0]]\n").unwrap_err();
        assert_eq!(e.key, "swarm.start");
        assert!(e.to_string().contains("robots 0 and 2 start 0.000 m apart"), "{e}");
        parse("[swarm]\nrobots = 2\nstart = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]\n").unwrap();
        let s = parse("[swarm]\nrobots = 2\nstart_min_separation_m = 0.0\n").unwrap();
        assert!(
            s.warnings.iter().any(|w| w.contains("may start overlapping")),
            "{:?}",
            s.warnings
        );
    }

    #[test]
    fn test_explicit_assignment_accepted() {
        let s = parse("[swarm]\nrobots = 3\nassignment = [2, 0, 1]\n").unwrap();
        assert_eq!(s.assignment, Assignment::Explicit(vec![2, 0, 1]));
    }

    #[test]
    fn test_local_assignment_and_near_goal_starts_accepted() {
        let s = parse("[swarm]\nassignment = \"local\"\nassignment_block_m = 7.5\nstart_near_goals_m = 0.0\n").unwrap();
        assert_eq!(s.assignment, Assignment::Local { block_m: 7.5 });
        assert_eq!(s.start_near_goals_m, Some(0.0));
        assert_eq!(parse("[swarm]\n").unwrap().start_near_goals_m, None);
        let e = parse("[swarm]\nassignment = \"nearby\"\n").unwrap_err().to_string();
        assert!(e.contains("\"local\""), "{e}");
    }
}
