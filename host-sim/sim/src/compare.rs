//! `host-sim compare`: the paper's three simulations over many seeds, next to
//! the values the paper reports.

use crate::scenario::{Scenario, ScenarioError};
use crate::sweep::{SweepResult, sweep_with_progress};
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

/// The comparison table.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// Seeds 1..=N.
    pub seeds: u64,
    /// The three sweeps: sim1, sim2, sim3.
    pub sweeps: Vec<SweepResult>,
    /// Rows: (figure, paper values, measured cells).
    pub rows: Vec<Row>,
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
    let mut sweeps = Vec::new();
    for name in ["paper-sim1", "paper-sim2", "paper-sim3"] {
        let s = Scenario::load(&dir.join(format!("{name}.toml")))?;
        sweeps.push(sweep_with_progress(&s, &seed_list, threads, tick)?);
    }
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
    Ok(Comparison { seeds, sweeps, rows })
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
        out
    }
}
