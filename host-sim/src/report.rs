//! `summary.json` and the summary a person reads.

use crate::scenario::Scenario;
use crate::world::RunResult;
use serde::Serialize;

/// The keys of `summary.json`. Names are fixed: other tooling reads them.
#[derive(Debug, Clone, Serialize, PartialEq)]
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
            coarse_convergence_time_s: f.coarse_convergence_time_s.map(round_ms),
            last_freeze_end_s: f.last_freeze_end_s.map(round_ms),
            robots_frozen_at_end: f.robots_frozen_at_end,
            frozen_fraction: f.frozen_fraction,
            min_pair_distance_m: f.min_pair_distance_m,
            collisions: f.collisions,
            goal_swaps: 0,
            max_wheel_speed_radps: f.max_wheel_speed_radps,
            final_max_error_m: f.final_max_error_m,
            faults: f.faults,
            convergence_tolerance_m: s.convergence_tolerance_m,
            warnings: s.warnings.clone(),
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
        for w in &self.warnings {
            out += &format!("  warning: {w}\n");
        }
        out
    }
}

fn round_ms(t: f64) -> f64 {
    (t * 1000.0).round() / 1000.0
}
