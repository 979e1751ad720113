//! `host-sim compare`: the paper's three simulations over many seeds, next to
//! the values the paper reports; then those three and the scenarios that go
//! beyond the paper (`fast-sim1..3`, `still-sim3`: the VFO law, a still
//! leader) against the physical limit of each run (crate::limit).

use crate::scenario::{Scenario, ScenarioError};
use crate::sweep::{Spread, SweepResult, sweep_with_progress};
use serde::Serialize;
use std::path::Path;

/// The paper's values for one row, as text (they are read off the paper, not measured).
const PAPER: [(&str, [&str; 3]); 8] = [
    ("convergence time, 0.05 m (s)", ["115", "< 20", "not given"]),
    (
        "convergence time, 0.5 m (s)",
        ["115 (read off Fig. 5)", "< 20 (Fig. 12)", "not given"],
    ),
    ("last freeze end (s)", ["108", "13", "not given"]),
    ("goal switches", ["0", "238", "not given"]),
    ("time frozen (fraction)", ["not given", "not given", "not given"]),
    ("min pair distance (m)", ["> 0.3", "> 0.3", "> 0.3"]),
    ("collisions (all seeds)", ["0", "0", "0"]),
    (
        "max wheel speed (rad/s)",
        ["exceeds platform", "exceeds platform", "48.6"],
    ),
];

/// The scenarios of the second table, after the paper's three.
pub const BEYOND: [&str; 4] = ["fast-sim1", "fast-sim2", "fast-sim3", "still-sim3"];

/// Scenarios swept only for the exchange table: the paper's radio replaced
/// by a shared channel (crate::channel).
pub const CHANNEL: [&str; 1] = ["paper-sim2-channel"];

/// The comparison table.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// Seeds 1..=N.
    pub seeds: u64,
    /// The three sweeps: sim1, sim2, sim3.
    pub sweeps: Vec<SweepResult>,
    /// Rows: (figure, paper values, measured cells).
    pub rows: Vec<Row>,
    /// The sweeps of [`BEYOND`], in that order.
    pub beyond: Vec<SweepResult>,
    /// Every scenario (the paper's three, then [`BEYOND`]) against its limit.
    pub limits: Vec<LimitRow>,
    /// What the exchange tried, for every scenario with exchange.
    pub exchange: Vec<ExchangeRow>,
}

/// One scenario's exchange: attempts, aborts by reason, round trips, and
/// the channel if it has one. "median (min–max)" cells over the seeds;
/// abort reasons are totals over the seeds.
#[derive(Debug, Clone, Serialize)]
pub struct ExchangeRow {
    /// Scenario name.
    pub scenario: String,
    /// Proposals started.
    pub attempts: String,
    /// Committed swaps.
    pub swaps: String,
    /// Aborts at the proposer over all seeds, by reason:
    /// no gain / peer busy / no answer / crossed / no longer helps / unknown goal.
    pub aborts: String,
    /// Round trip p50, p90, p99 and max, ms (medians over the seeds).
    pub rtt_ms: String,
    /// Mean and peak channel utilisation, % (medians), and frames lost to
    /// capacity over all seeds; "ideal" without a channel.
    pub channel: String,
}

impl ExchangeRow {
    fn of(r: &SweepResult) -> Self {
        let spread =
            |f: &dyn Fn(&crate::report::Summary) -> Option<f64>| Spread::of(&r.runs.iter().map(f).collect::<Vec<_>>());
        let mut a = crate::attempts::AbortCounts::default();
        for s in &r.runs {
            let b = &s.aborts_by_reason;
            a.no_gain += b.no_gain;
            a.peer_busy += b.peer_busy;
            a.no_answer += b.no_answer;
            a.crossed += b.crossed;
            a.no_longer_helps += b.no_longer_helps;
            a.unknown_goal += b.unknown_goal;
        }
        let ms = |f: fn(&crate::attempts::RttPercentiles) -> f64| {
            spread(&|s| s.rtt.as_ref().map(|p| 1e3 * f(p)))
                .median
                .map_or("-".to_string(), |v| format!("{v:.0}"))
        };
        let channel = if r.runs.iter().any(|s| s.channel.is_some()) {
            let lost: u64 = r
                .runs
                .iter()
                .filter_map(|s| s.channel)
                .map(|c| c.frames_lost_to_capacity)
                .sum();
            format!(
                "{} / {}; {lost} lost",
                spread(&|s| s.channel.map(|c| 100.0 * c.mean_utilisation)).cell(1),
                spread(&|s| s.channel.map(|c| 100.0 * c.peak_utilisation)).cell(1)
            )
        } else {
            "ideal".into()
        };
        ExchangeRow {
            scenario: r.scenario.clone(),
            attempts: spread(&|s| Some(s.exchange_attempts as f64)).cell(0),
            swaps: r.goal_swaps.cell(0),
            aborts: format!(
                "{} / {} / {} / {} / {} / {}",
                a.no_gain, a.peer_busy, a.no_answer, a.crossed, a.no_longer_helps, a.unknown_goal
            ),
            rtt_ms: format!(
                "{} / {} / {} / {}",
                ms(|p| p.p50_s),
                ms(|p| p.p90_s),
                ms(|p| p.p99_s),
                ms(|p| p.max_s)
            ),
            channel,
        }
    }
}

/// One scenario against the physical limit: "median (min–max)" cells.
#[derive(Debug, Clone, Serialize)]
pub struct LimitRow {
    /// Scenario name.
    pub scenario: String,
    /// Convergence to 0.05 m, seconds, and how many seeds converged.
    pub convergence_s: String,
    /// `lower_bound_s`.
    pub lower_bound_s: String,
    /// Convergence ÷ lower bound, per seed.
    pub ratio: String,
    /// Last freeze end, seconds.
    pub last_freeze_end_s: String,
    /// Final assignment cost ÷ optimal.
    pub assignment_cost_ratio: String,
    /// Collisions over all seeds.
    pub collisions: usize,
    /// Fastest wheel over all seeds, rad/s.
    pub max_wheel_speed_radps: String,
}

impl LimitRow {
    fn of(r: &SweepResult) -> Self {
        LimitRow {
            scenario: r.scenario.clone(),
            convergence_s: format!("{} [{}/{}]", r.convergence_time_s.cell(1), r.converged, r.runs.len()),
            lower_bound_s: r.lower_bound_s.cell(1),
            ratio: r.convergence_over_lower_bound.cell(2),
            last_freeze_end_s: r.last_freeze_end_s.cell(1),
            assignment_cost_ratio: r.assignment_cost_ratio.cell(3),
            collisions: r.collisions_total,
            max_wheel_speed_radps: format!("{:.1}", r.max_wheel_speed_radps),
        }
    }
}

/// One row of the table.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// What is compared.
    pub figure: String,
    /// The paper's value for sim1, sim2, sim3.
    pub paper: Vec<String>,
    /// Measured here, "median (min–max)", for sim1, sim2, sim3.
    pub measured: Vec<String>,
}

/// Runs `paper-sim1`, `-sim2`, `-sim3` from `dir` over seeds 1..=`seeds`.
pub fn compare(dir: &Path, seeds: u64, threads: usize) -> Result<Comparison, ScenarioError> {
    compare_with_progress(dir, seeds, threads, &|| {})
}

/// As [`compare`], calling `tick` after each run.
pub fn compare_with_progress(
    dir: &Path,
    seeds: u64,
    threads: usize,
    tick: &(dyn Fn() + Sync),
) -> Result<Comparison, ScenarioError> {
    let seed_list: Vec<u64> = (1..=seeds).collect();
    let run = |name: &str| -> Result<SweepResult, ScenarioError> {
        let s = Scenario::load(&dir.join(format!("{name}.toml")))?;
        sweep_with_progress(&s, &seed_list, threads, tick)
    };
    let sweeps = ["paper-sim1", "paper-sim2", "paper-sim3"]
        .iter()
        .map(|n| run(n))
        .collect::<Result<Vec<_>, _>>()?;
    let beyond = BEYOND.iter().map(|n| run(n)).collect::<Result<Vec<_>, _>>()?;
    let limits = sweeps.iter().chain(&beyond).map(LimitRow::of).collect();
    let channel = CHANNEL.iter().map(|n| run(n)).collect::<Result<Vec<_>, _>>()?;
    let exchange = sweeps
        .iter()
        .chain(&beyond)
        .chain(&channel)
        .filter(|r| r.runs.iter().any(|s| s.frames_sent > 0))
        .map(ExchangeRow::of)
        .collect();
    let measured: Vec<[String; 8]> = sweeps.iter().map(cells).collect();
    let rows = PAPER
        .iter()
        .enumerate()
        .map(|(k, (figure, paper))| Row {
            figure: figure.to_string(),
            paper: paper.iter().map(|p| p.to_string()).collect(),
            measured: measured.iter().map(|m| m[k].clone()).collect(),
        })
        .collect();
    Ok(Comparison {
        seeds,
        sweeps,
        rows,
        beyond,
        limits,
        exchange,
    })
}

fn cells(r: &SweepResult) -> [String; 8] {
    let max_wheel = r.runs.iter().map(|s| s.max_wheel_speed_radps).fold(0.0, f64::max);
    [
        format!(
            "{} [{}/{} converged]",
            r.convergence_time_s.cell(1),
            r.converged,
            r.runs.len()
        ),
        r.coarse_convergence_time_s.cell(1),
        r.last_freeze_end_s.cell(1),
        r.goal_swaps.cell(0),
        r.frozen_fraction.cell(3),
        r.min_pair_distance_m.cell(3),
        r.collisions_total.to_string(),
        format!("{max_wheel:.1}"),
    ]
}

impl Comparison {
    /// The table as Markdown.
    pub fn markdown(&self) -> String {
        let mut out = format!(
            "Paper values beside ours: median (min–max) over seeds 1–{}.\n\n| figure | paper sim1 | ours sim1 | paper sim2 | ours sim2 | paper sim3 | ours sim3 |\n|---|---|---|---|---|---|---|\n",
            self.seeds
        );
        for r in &self.rows {
            out += &format!(
                "| {} | {} | {} | {} | {} | {} | {} |\n",
                r.figure, r.paper[0], r.measured[0], r.paper[1], r.measured[1], r.paper[2], r.measured[2]
            );
        }
        out += "\nAgainst the physical limit (`lower_bound_s`: the bottleneck assignment at the top speed, the leader's motion counted; docs/outputs.md).\n\n| scenario | convergence 0.05 m (s) [converged] | limit (s) | convergence ÷ limit | last freeze end (s) | assignment cost ÷ optimal | collisions | fastest wheel (rad/s) |\n|---|---|---|---|---|---|---|---|\n";
        for r in &self.limits {
            out += &format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} |\n",
                r.scenario,
                r.convergence_s,
                r.lower_bound_s,
                r.ratio,
                r.last_freeze_end_s,
                r.assignment_cost_ratio,
                r.collisions,
                r.max_wheel_speed_radps
            );
        }
        out += "\nThe exchange (docs/outputs.md): proposals started, swaps, aborts at the proposer summed over the seeds (no gain / peer busy / no answer / crossed / no longer helps / unknown goal), Propose→Vote round trips (medians over the seeds), and the shared channel (mean / peak utilisation over 1 s windows, %; frames lost to capacity).\n\n| scenario | attempts | swaps | aborts by reason | round trip p50 / p90 / p99 / max (ms) | channel |\n|---|---|---|---|---|---|\n";
        for r in &self.exchange {
            out += &format!(
                "| {} | {} | {} | {} | {} | {} |\n",
                r.scenario, r.attempts, r.swaps, r.aborts, r.rtt_ms, r.channel
            );
        }
        out
    }
}
