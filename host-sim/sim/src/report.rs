//! `summary.json` and the summary a person reads.

use crate::attempts::{AbortCounts, RttPercentiles};
use crate::channel::ChannelReport;
use crate::scenario::KeySource;
use crate::scenario::Scenario;
use crate::world::{LinkStats, RunResult};
use serde::Serialize;

/// The keys of `summary.json`. Names are fixed: other tooling reads them.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct Summary {
    /// Scenario name (file stem).
    pub scenario: String,
    /// N.
    pub robots: usize,
    /// Seed of the run.
    pub seed: u64,
    /// Simulated seconds.
    pub sim_time_s: f64,
    /// Control steps.
    pub steps: u64,
    /// Wall time of the simulation loop (the only field that differs between
    /// two runs of the same seed).
    pub wall_time_s: f64,
    /// Every robot ended within `convergence_tolerance_m` and stayed there.
    pub converged: bool,
    /// Earliest t after which every robot's position error stays below the
    /// tolerance (0.05 m) until the end; null if never.
    pub convergence_time_s: Option<f64>,
    /// The physical limit: no controller can converge before this
    /// (crate::limit: the bottleneck assignment at the top speed, the
    /// leader's motion counted); null without a top speed, or if even the
    /// scenario's duration is too short for it.
    pub lower_bound_s: Option<f64>,
    /// The bottleneck distance to the goals at `lower_bound_s`, metres.
    pub lower_bound_distance_m: Option<f64>,
    /// `convergence_time_s` / `lower_bound_s`.
    pub convergence_over_lower_bound: Option<f64>,
    /// The final assignment's Σd² over the optimal assignment's, at the
    /// initial positions and the goals at t = 0 (1: optimal).
    pub assignment_cost_ratio: Option<f64>,
    /// The same at 0.5 m, about what can be read off the paper's plots.
    pub coarse_convergence_time_s: Option<f64>,
    /// When the last freeze (Assumption 2) ended; the end of the run if some
    /// robot is still frozen; null if no robot ever froze.
    pub last_freeze_end_s: Option<f64>,
    /// Robots frozen at the end.
    pub robots_frozen_at_end: usize,
    /// Mean fraction of control steps a robot spent frozen.
    pub frozen_fraction: f64,
    /// Smallest distance between two robots at any step.
    pub min_pair_distance_m: f64,
    /// Robot pairs that ever came within r.
    pub collisions: usize,
    /// Committed goal swaps.
    pub goal_swaps: u64,
    /// Exchanges that ended without a swap.
    pub swap_aborts: u64,
    /// Proposals started: transactions whose first Propose went on the air
    /// (crate::attempts).
    #[serde(default)]
    pub exchange_attempts: u64,
    /// `swap_aborts` by `protocol::swap::AbortReason`, at the proposer (they
    /// sum to `swap_aborts`).
    #[serde(default)]
    pub aborts_by_reason: AbortCounts,
    /// Aborts at the participant, by reason (mostly `decider_aborted`).
    #[serde(default)]
    pub participant_aborts_by_reason: AbortCounts,
    /// Propose → Vote round trips of Proposes sent once (Karn's rule, the
    /// samples of the robots' RFC 6298 estimator), measured from the air;
    /// null if none.
    #[serde(default)]
    pub rtt: Option<RttPercentiles>,
    /// The shared channel (crate::channel): utilisation over 1 s windows and
    /// frames lost to capacity; null with the ideal radio.
    #[serde(default)]
    pub channel: Option<ChannelReport>,
    /// Frames handed to the radio.
    pub frames_sent: u64,
    /// Bytes handed to the radio.
    pub bytes_sent: u64,
    /// Of `frames_sent`, broadcast frames (beacons of partners by gain),
    /// each counted once however many robots heard it.
    pub broadcasts_sent: u64,
    /// Durable writes after which ownership was not a permutation (must be 0).
    pub assignment_violations: u64,
    /// Committed swaps that did not lower the squared-error sum at the
    /// decision instant (Propositions 2 and 3; must be 0).
    pub proposition_violations: u64,
    /// Committed swaps that raised the squared-error sum on the true positions
    /// at commit (stale vote positions under delay; not a failure).
    pub stale_position_increases: u64,
    /// Longest time a robot's durable record said it was in doubt.
    pub max_in_doubt_s: f64,
    /// Frames the protocol rejected.
    pub frames_rejected: u64,
    /// Frames received, by what the authenticated link made of them.
    pub link: LinkStats,
    /// Where the swarm key came from: `file`, `inline` or `derived-from-seed`.
    pub key_source: String,
    /// The first violation, if any.
    pub first_violation: Option<String>,
    /// Largest wheel speed sent to a motor.
    pub max_wheel_speed_radps: f64,
    /// Largest position error at the end.
    pub final_max_error_m: f64,
    /// Control steps that stopped the motors on a fault.
    pub faults: u64,
    /// Fine tolerance used for `convergence_time_s`.
    pub convergence_tolerance_m: f64,
    /// Scenario warnings (e.g. Assumption 1).
    pub warnings: Vec<String>,
    /// Flash wear: durable writes by kind, erases, projected lifetime
    /// (`crate::wear`; null in summaries written before it).
    #[serde(default)]
    pub flash: Option<crate::wear::FlashReport>,
}

impl Summary {
    /// Builds the summary of a run.
    pub fn new(s: &Scenario, r: &RunResult, wall_time_s: f64) -> Self {
        let f = &r.figures;
        Summary {
            scenario: s.name.clone(),
            robots: s.robots,
            seed: s.seed,
            sim_time_s: r.sim_time_s,
            steps: r.steps,
            wall_time_s,
            converged: f.convergence_time_s.is_some(),
            convergence_time_s: f.convergence_time_s.map(round_ms),
            lower_bound_s: r.lower_bound.map(|b| round_ms(b.time_s)),
            lower_bound_distance_m: r.lower_bound.map(|b| b.distance_m),
            convergence_over_lower_bound: match (f.convergence_time_s, r.lower_bound) {
                (Some(t), Some(b)) if b.time_s > 0.0 => Some(t / b.time_s),
                _ => None,
            },
            assignment_cost_ratio: r.assignment_cost_ratio,
            coarse_convergence_time_s: f.coarse_convergence_time_s.map(round_ms),
            last_freeze_end_s: f.last_freeze_end_s.map(round_ms),
            robots_frozen_at_end: f.robots_frozen_at_end,
            frozen_fraction: f.frozen_fraction,
            min_pair_distance_m: f.min_pair_distance_m,
            collisions: f.collisions,
            goal_swaps: r.exchange.goal_swaps,
            swap_aborts: r.exchange.swap_aborts,
            exchange_attempts: r.exchange.attempts.started,
            aborts_by_reason: r.exchange.attempts.aborts,
            participant_aborts_by_reason: r.exchange.attempts.participant_aborts,
            rtt: r.exchange.attempts.rtt(),
            channel: r.channel,
            frames_sent: r.net.frames_sent,
            bytes_sent: r.net.bytes_sent,
            broadcasts_sent: r.net.broadcasts,
            assignment_violations: r.exchange.assignment_violations,
            proposition_violations: r.exchange.proposition_violations,
            stale_position_increases: r.exchange.stale_position_increases,
            max_in_doubt_s: r.exchange.max_in_doubt_s,
            frames_rejected: r.exchange.frames_rejected,
            link: r.exchange.link,
            key_source: match s.security.source {
                KeySource::File(_) => "file",
                KeySource::Inline => "inline",
                KeySource::DerivedFromSeed => "derived-from-seed",
            }
            .into(),
            first_violation: r.exchange.breaches.first().map(ToString::to_string),
            max_wheel_speed_radps: f.max_wheel_speed_radps,
            final_max_error_m: f.final_max_error_m,
            faults: f.faults,
            convergence_tolerance_m: s.convergence_tolerance_m,
            warnings: s.warnings.clone(),
            flash: Some(crate::wear::FlashReport::new(
                r.sim_time_s,
                s.robots,
                &r.writes,
                r.flash_wear.as_deref(),
                r.exchange.goal_swaps,
                f.convergence_time_s,
            )),
        }
    }

    /// JSON with the wall time removed: equal for equal seeds.
    pub fn deterministic_json(&self) -> String {
        let mut s = self.clone();
        s.wall_time_s = 0.0;
        serde_json::to_string_pretty(&s).unwrap_or_default()
    }

    /// A few lines for a person.
    pub fn human(&self) -> String {
        let opt = |v: Option<f64>| v.map_or("never".to_string(), |t| format!("{t:.1} s"));
        let mut out = format!(
            "{} (seed {}): {} robots, {:.1} s simulated in {} steps, {:.3} s wall\n",
            self.scenario, self.seed, self.robots, self.sim_time_s, self.steps, self.wall_time_s
        );
        out += &format!(
            "  converged to {} m: {}   (to 0.5 m: {})\n",
            self.convergence_tolerance_m,
            opt(self.convergence_time_s),
            opt(self.coarse_convergence_time_s)
        );
        if let (Some(lb), Some(d)) = (self.lower_bound_s, self.lower_bound_distance_m) {
            let ratio = self
                .convergence_over_lower_bound
                .map_or(String::new(), |r| format!(", converged at {r:.2}x it"));
            out += &format!("  physical limit: {lb:.1} s ({d:.2} m at the top speed){ratio}\n");
        }
        if let Some(r) = self.assignment_cost_ratio {
            out += &format!("  final assignment: {r:.3}x the optimal sum of squared distances (at t = 0)\n");
        }
        out += &format!(
            "  last freeze ended: {}   robots frozen {:.1} % of the time\n",
            opt(self.last_freeze_end_s),
            100.0 * self.frozen_fraction
        );
        out += &format!(
            "  closest approach: {:.3} m   collisions: {}   goal swaps: {}\n",
            self.min_pair_distance_m, self.collisions, self.goal_swaps
        );
        out += &format!(
            "  fastest wheel: {:.1} rad/s   faults: {}\n",
            self.max_wheel_speed_radps, self.faults
        );
        if self.frames_sent > 0 {
            out += &format!(
                "  exchange: {} swaps, {} aborts, {} frames ({} bytes), longest in doubt {:.3} s\n",
                self.goal_swaps, self.swap_aborts, self.frames_sent, self.bytes_sent, self.max_in_doubt_s
            );
            let a = &self.aborts_by_reason;
            out += &format!(
                "  attempts: {} proposals; aborts: {} no gain, {} peer busy, {} no answer, {} crossed, {} no longer helps, {} unknown goal\n",
                self.exchange_attempts,
                a.no_gain,
                a.peer_busy,
                a.no_answer,
                a.crossed,
                a.no_longer_helps,
                a.unknown_goal
            );
            if let Some(r) = &self.rtt {
                out += &format!(
                    "  round trip Propose→Vote ({} samples): p50 {:.1} ms, p90 {:.1} ms, p99 {:.1} ms, max {:.1} ms\n",
                    r.samples,
                    1e3 * r.p50_s,
                    1e3 * r.p90_s,
                    1e3 * r.p99_s,
                    1e3 * r.max_s
                );
            }
            if let Some(c) = &self.channel {
                out += &format!(
                    "  channel: utilisation mean {:.1} %, peak {:.1} % (1 s windows); {} frames lost to capacity, {} waited (longest {:.1} ms)\n",
                    100.0 * c.mean_utilisation,
                    100.0 * c.peak_utilisation,
                    c.frames_lost_to_capacity,
                    c.frames_queued,
                    1e3 * c.max_wait_s
                );
            }
            let l = &self.link;
            out += &format!(
                "  link ({} key): {} accepted ({} notices); refused {} replayed, {} bad tag, {} malformed, {} not ready, {} other; {} rewound senders and {} for want of a window (each a session rotation)\n",
                self.key_source,
                l.accepted,
                l.notices,
                l.replayed,
                l.bad_tag,
                l.malformed,
                l.not_ready,
                l.wrong_swarm + l.not_for_me + l.sender_mismatch + l.unknown_sender,
                l.rewound,
                l.table_full
            );
            out += &format!(
                "  flash writes: {} swap records, {} sealer records (epochs)\n",
                l.swap_writes, l.sealer_writes
            );
            if let Some(w) = &self.flash {
                let years = w
                    .projected_lifetime_years
                    .map_or("unbounded by this run".to_string(), |y| format!("{y:.1} years"));
                out += &format!(
                    "  flash wear: {:.2} writes per robot-hour, {} after convergence; {} erases; projected lifetime ({} x {} B pages, {} cycles): {}\n",
                    w.writes_per_robot_hour,
                    w.writes_after_convergence.map_or("-".to_string(), |n| n.to_string()),
                    w.erases.map_or("-".to_string(), |n| n.to_string()),
                    w.layout.pages_per_robot,
                    w.layout.page_bytes,
                    w.layout.rated_erases_per_page,
                    years
                );
            }
            out += &format!(
                "  checkers: {} assignment violations, {} proposition violations\n",
                self.assignment_violations, self.proposition_violations
            );
        }
        if let Some(v) = &self.first_violation {
            out += &format!("  FIRST VIOLATION: {v}\n");
        }
        for w in &self.warnings {
            out += &format!("  warning: {w}\n");
        }
        out
    }
}

fn round_ms(t: f64) -> f64 {
    (t * 1000.0).round() / 1000.0
}
