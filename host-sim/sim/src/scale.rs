//! The scale benchmark's swarms (issue 14): one base scenario (by default
//! `scenarios/grid-10k-local.toml`, a grid formation with a 10 m radio)
//! taken to N robots at the same density, with the exchange on or off, and
//! the slope of wall time against N on log-log axes.
//!
//! Only the swarm's size changes: a random start square grows with the grid
//! (its half width is the base's times √(N / N_base)), so every robot has
//! as many neighbours in sensing and radio range at every N. The timing
//! itself is the caller's (the `host-sim scale` command): nothing here
//! reads a clock, so every run is the same run at every repetition.
//!
//! A shared machine's speed changes from one minute to the next, so the
//! benchmark can time each size several times, one pass over every size
//! after another, and report the median ([`ScaleRow::of_runs`]): a slow
//! minute then costs one run of each size, not all runs of one. The
//! repetitions double as a determinism check: each must make the same swaps.
//!
//! The robots' radio work is counted beside the time: the frames the radio
//! handed to a receiver ([`ScaleRow::heard`]), each a frame some robot's
//! firmware had to look at. Whether it stays flat per robot is the base's
//! to say, not the simulator's: in `grid-10k` a robot starts anywhere in a
//! square as wide as the grid, so its first goal is half the grid away
//! ([`mean_first_goal_m`]) and it trades more often the larger the swarm,
//! each trade sending two beacons to its neighbourhood; in `grid-10k-local`
//! the first goal is as far at every N. The slope of the work against N
//! ([`fitted_slope_of`]) is the growth no simulator can take out of the
//! wall time's, only the firmware or the exchange itself.

use crate::scenario::{Scenario, ScenarioError, ScenarioFile};
use std::path::Path;

/// One size of the benchmark, timed.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ScaleRow {
    /// Robots.
    pub robots: usize,
    /// Goal exchange on.
    pub exchange: bool,
    /// Simulated seconds.
    pub simulated_s: f64,
    /// Wall seconds the run took (the world's loop, no file output).
    pub wall_s: f64,
    /// Goal swaps committed.
    pub swaps: u64,
    /// Wall seconds of the run's second half: from the first hundredth
    /// step at or past half of the steps to the end (`None` for a run too
    /// short to have one). Most of a large swarm's swaps happen in its
    /// first seconds (10 000 robots: 98 % in the first 3 of 10 s), each
    /// sending two beacons to its neighbourhood; the second half is the
    /// swarm holding and trading little.
    #[serde(default)]
    pub late_wall_s: Option<f64>,
    /// Simulated seconds of that second half.
    #[serde(default)]
    pub late_simulated_s: Option<f64>,
    /// Every run's wall seconds, in the order they ran; `wall_s` and
    /// `late_wall_s` are the medians over them (empty in a file from before
    /// repetitions: one run, `wall_s`).
    #[serde(default)]
    pub runs_wall_s: Vec<f64>,
    /// Frames the radio handed to a receiver (a broadcast counts once per
    /// robot that heard it): the firmware's reception work (0 in a file
    /// from before it was counted).
    #[serde(default)]
    pub heard: u64,
    /// The mean distance from a robot's start to its first goal, m
    /// ([`mean_first_goal_m`]; `None` in a file from before it was kept).
    #[serde(default)]
    pub first_goal_m: Option<f64>,
}

/// One timed run of one size ([`ScaleRow::of_runs`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScaleRun {
    /// Wall seconds of the whole run.
    pub wall_s: f64,
    /// Goal swaps committed.
    pub swaps: u64,
    /// Wall and simulated seconds of its second half, if it has one.
    pub late: Option<(f64, f64)>,
    /// Frames the radio handed to a receiver ([`ScaleRow::heard`]).
    pub heard: u64,
}

/// Why repeated runs of one size make no row.
#[derive(Debug, Clone, PartialEq)]
pub enum ScaleError {
    /// No run at all.
    NoRuns,
    /// Two runs of the same scenario disagree: the simulation is not
    /// reproducible, and its timings are not of one run.
    NotReproducible {
        /// Which run (from 1) first disagrees with the first.
        run: usize,
        /// What differs.
        what: String,
    },
}

impl std::fmt::Display for ScaleError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ScaleError::NoRuns => write!(f, "no timed run"),
            ScaleError::NotReproducible { run, what } => {
                write!(f, "run {run} is not the same run as run 1: {what}")
            }
        }
    }
}

/// The median of `xs` (the mean of the middle two for an even count);
/// `None` if empty.
pub fn median(xs: &[f64]) -> Option<f64> {
    let mut xs = xs.to_vec();
    xs.sort_by(f64::total_cmp);
    let mid = xs.len() / 2;
    match xs.len() {
        0 => None,
        n if n % 2 == 1 => xs.get(mid).copied(),
        _ => Some((xs.get(mid - 1)? + xs.get(mid)?) / 2.0),
    }
}

impl ScaleRow {
    /// The row of `robots` robots (exchange `exchange`, `simulated_s`
    /// simulated seconds) from its timed runs: the median wall seconds of
    /// the whole and of the second half. Every run must have made the same
    /// swaps and have had the same second half, as one seed's runs do.
    pub fn of_runs(robots: usize, exchange: bool, simulated_s: f64, runs: &[ScaleRun]) -> Result<Self, ScaleError> {
        let first = runs.first().ok_or(ScaleError::NoRuns)?;
        for (k, run) in runs.iter().enumerate().skip(1) {
            let what = if run.swaps != first.swaps {
                format!("{} swaps against {}", run.swaps, first.swaps)
            } else if run.heard != first.heard {
                format!("{} frames heard against {}", run.heard, first.heard)
            } else if run.late.map(|l| l.1) != first.late.map(|l| l.1) {
                format!(
                    "a second half of {:?} simulated s against {:?}",
                    run.late.map(|l| l.1),
                    first.late.map(|l| l.1)
                )
            } else {
                continue;
            };
            return Err(ScaleError::NotReproducible { run: k + 1, what });
        }
        let walls: Vec<f64> = runs.iter().map(|r| r.wall_s).collect();
        let lates: Vec<f64> = runs.iter().filter_map(|r| r.late.map(|l| l.0)).collect();
        Ok(ScaleRow {
            robots,
            exchange,
            simulated_s,
            wall_s: median(&walls).unwrap_or(first.wall_s),
            swaps: first.swaps,
            late_wall_s: first.late.and(median(&lates)),
            late_simulated_s: first.late.map(|l| l.1),
            runs_wall_s: walls,
            heard: first.heard,
            first_goal_m: None,
        })
    }

    /// Frames heard per simulated second, by the whole swarm
    /// ([`ScaleRow::heard`]).
    pub fn heard_per_simulated_s(&self) -> f64 {
        self.heard as f64 / self.simulated_s
    }

    /// Frames heard per robot per simulated second.
    pub fn heard_per_robot_s(&self) -> f64 {
        self.heard_per_simulated_s() / self.robots.max(1) as f64
    }

    /// The fastest and slowest runs' wall seconds per simulated second
    /// (both `wall_s`'s for a row of one run).
    pub fn spread_per_simulated_s(&self) -> (f64, f64) {
        let (lo, hi) = self
            .runs_wall_s
            .iter()
            .fold((self.wall_s, self.wall_s), |(lo, hi), &w| (lo.min(w), hi.max(w)));
        (lo / self.simulated_s, hi / self.simulated_s)
    }

    /// Wall seconds per simulated second (the real-time factor's inverse).
    pub fn wall_per_simulated_s(&self) -> f64 {
        self.wall_s / self.simulated_s
    }

    /// Simulated seconds per wall second: above 1 is faster than real time.
    pub fn real_time_factor(&self) -> f64 {
        self.simulated_s / self.wall_s
    }

    /// [`ScaleRow::wall_per_simulated_s`] over the run's second half.
    pub fn late_wall_per_simulated_s(&self) -> Option<f64> {
        match (self.late_wall_s, self.late_simulated_s) {
            (Some(w), Some(s)) if s > 0.0 => Some(w / s),
            _ => None,
        }
    }
}

/// The base scenario `text` (named `name`, relative paths from `dir`) with
/// `robots` robots at the base's density, the exchange `exchange`, for
/// `duration_s` simulated seconds.
pub fn scenario_at(
    name: &str,
    text: &str,
    dir: Option<&Path>,
    robots: usize,
    exchange: bool,
    duration_s: f64,
) -> Result<Scenario, ScenarioError> {
    let mut file: ScenarioFile = toml::from_str(text).map_err(|e| ScenarioError {
        key: String::new(),
        message: format!("{name}: {}", e.to_string().trim_end()),
    })?;
    let base = file.swarm.robots.max(1) as f64;
    file.swarm.start_half_width_m *= (robots as f64 / base).sqrt();
    file.swarm.robots = robots as i64;
    file.exchange.enabled = exchange;
    file.sim.duration_s = duration_s;
    Scenario::from_file_in(&format!("{name}-n{robots}"), file, dir)
}

/// The mean distance from a robot's start to its first goal at t = 0, m:
/// how far the exchange has to carry the goals. In `grid-10k` it grows
/// with the grid's width (√N); in `grid-10k-local` it is the same at every N.
pub fn mean_first_goal_m(s: &Scenario) -> Result<f64, ScenarioError> {
    let (plants, goal_of) = crate::world::initial_state(s)?;
    let total_m: f64 = plants
        .iter()
        .zip(&goal_of)
        .map(|(p, &g)| {
            let q = s.goal_at_start(g);
            (p.x_m - q[0]).hypot(p.y_m - q[1])
        })
        .sum();
    Ok(total_m / plants.len().max(1) as f64)
}

/// The least-squares slope of ln(wall per simulated second) against ln(N)
/// over `rows` (at least two distinct N); `None` otherwise.
pub fn fitted_slope(rows: &[&ScaleRow]) -> Option<f64> {
    fitted_slope_of(rows, ScaleRow::wall_per_simulated_s)
}

/// The least-squares slope of ln(`of(row)`) against ln(N) over the `rows`
/// where it is positive and finite (at least two distinct N); `None`
/// otherwise.
pub fn fitted_slope_of(rows: &[&ScaleRow], of: impl Fn(&ScaleRow) -> f64) -> Option<f64> {
    let points: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| ((r.robots as f64).ln(), of(r).ln()))
        // No robots, or nothing (or no time) to measure: no logarithm.
        .filter(|&(x, y)| x.is_finite() && y.is_finite())
        .collect();
    let mx = points.iter().map(|p| p.0).sum::<f64>() / points.len() as f64;
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    // Σ(x − x̄)(y − ȳ) = Σ(x − x̄)·y, as the deviations from x̄ sum to 0.
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * p.1).sum();
    // Fewer than two distinct N (no points: x̄ and sxx are NaN) fit no slope.
    (sxx > 0.0).then(|| sxy / sxx)
}

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: &str = "[swarm]\nrobots = 100\nformation = \"grid\"\nstart_half_width_m = 10.0\nstart_min_separation_m = 0.6\n[exchange]\nenabled = true\nrange_m = 10.0\n";

    #[test]
    fn test_scenario_at_keeps_the_density_and_sets_the_rest() {
        let s = scenario_at("base", BASE, None, 400, false, 2.0).unwrap();
        assert_eq!((s.robots, s.exchange.enabled, s.duration_s), (400, false, 2.0));
        // Four times the robots on four times the floor.
        assert_eq!(s.start_half_width_m, 20.0);
        assert_eq!(s.name, "base-n400");
        assert!(scenario_at("base", "[swarm\n", None, 4, true, 1.0).is_err());
    }

    /// A robot's first goal is as far as its start and the assignment put
    /// it: half the square away on average when both are random, and so
    /// twice as far at four times the robots; the same at every size when
    /// robots start by their goals and the assignment is local.
    #[test]
    fn test_the_first_goal_is_further_away_only_in_a_random_assignment() {
        let exact = Scenario::parse(
            "two",
            "[swarm]\nrobots = 2\ngoals = [[1.0, 0.0], [0.0, 2.0]]\nstart = [[4.0, 0.0, 0.0], [0.0, -1.0, 0.0]]\nassignment = \"identity\"\n[leader]\nx_m = 0.0\ny_m = 0.0\n",
        )
        .unwrap();
        assert_eq!(mean_first_goal_m(&exact).unwrap(), 3.0);
        let random = |n| mean_first_goal_m(&scenario_at("base", BASE, None, n, false, 1.0).unwrap()).unwrap();
        let (small, large) = (random(400), random(1600));
        // A start in a square 40 m wide, a goal on a grid 28.5 m wide.
        assert!(small > 15.0 && small < 25.0, "{small}");
        assert!((large / small - 2.0).abs() < 0.15, "{small} then {large}");
        let local_base = BASE.replace(
            "start_half_width_m = 10.0\n",
            "start_near_goals_m = 3.75\nassignment = \"local\"\nassignment_block_m = 7.5\n",
        );
        let local = |n| mean_first_goal_m(&scenario_at("base", &local_base, None, n, false, 1.0).unwrap()).unwrap();
        let (small, large) = (local(400), local(1600));
        assert!(small > 2.0 && small < 10.0, "{small}");
        assert!((large / small - 1.0).abs() < 0.1, "{small} then {large}");
    }

    /// The second half's rate is its own wall time over its own simulated
    /// time, and there is none without both, or over no simulated time.
    #[test]
    fn test_the_second_half_rate_is_its_wall_over_its_simulated_seconds() {
        let row = |late_wall_s, late_simulated_s| ScaleRow {
            robots: 10,
            exchange: true,
            simulated_s: 10.0,
            wall_s: 12.0,
            swaps: 0,
            late_wall_s,
            late_simulated_s,
            runs_wall_s: Vec::new(),
            heard: 0,
            first_goal_m: None,
        };
        assert_eq!(row(Some(3.0), Some(5.0)).late_wall_per_simulated_s(), Some(0.6));
        assert_eq!(row(Some(3.0), Some(5.0)).wall_per_simulated_s(), 1.2);
        assert_eq!(row(None, Some(5.0)).late_wall_per_simulated_s(), None);
        assert_eq!(row(Some(3.0), None).late_wall_per_simulated_s(), None);
        assert_eq!(row(Some(3.0), Some(0.0)).late_wall_per_simulated_s(), None);
    }

    #[test]
    fn test_the_median_is_the_middle_run_or_the_mean_of_the_middle_two() {
        assert_eq!(median(&[]), None);
        assert_eq!(median(&[4.0]), Some(4.0));
        assert_eq!(median(&[9.0, 1.0, 5.0]), Some(5.0));
        assert_eq!(median(&[9.0, 1.0, 5.0, 2.0]), Some(3.5));
    }

    /// Repeated runs give the median of the whole and of the second half,
    /// keep every run's time, and refuse runs that are not the same run.
    #[test]
    fn test_repeated_runs_report_their_medians_and_must_agree() {
        let run = |wall_s, late_wall_s| ScaleRun {
            wall_s,
            swaps: 7,
            late: Some((late_wall_s, 1.0)),
            heard: 40,
        };
        let runs = [run(3.0, 1.0), run(9.0, 4.0), run(4.0, 2.0)];
        let row = ScaleRow::of_runs(100, true, 2.0, &runs).unwrap();
        assert_eq!((row.robots, row.exchange, row.simulated_s), (100, true, 2.0));
        assert_eq!(
            (row.wall_s, row.late_wall_s, row.late_simulated_s),
            (4.0, Some(2.0), Some(1.0))
        );
        assert_eq!((row.swaps, row.runs_wall_s.as_slice()), (7, &[3.0, 9.0, 4.0][..]));
        assert_eq!((row.heard, row.heard_per_robot_s()), (40, 0.2));
        assert_eq!(row.spread_per_simulated_s(), (1.5, 4.5));
        // One run is that run.
        let one = ScaleRow::of_runs(100, false, 2.0, &runs[1..2]).unwrap();
        assert_eq!(
            (one.wall_s, one.late_wall_s, one.spread_per_simulated_s()),
            (9.0, Some(4.0), (4.5, 4.5))
        );
        assert_eq!(ScaleRow::of_runs(1, true, 2.0, &[]), Err(ScaleError::NoRuns));
        let mut other = runs;
        other[2].swaps = 8;
        let err = ScaleRow::of_runs(100, true, 2.0, &other).unwrap_err();
        assert_eq!(
            err,
            ScaleError::NotReproducible {
                run: 3,
                what: "8 swaps against 7".into()
            }
        );
        assert_eq!(err.to_string(), "run 3 is not the same run as run 1: 8 swaps against 7");
        assert_eq!(ScaleError::NoRuns.to_string(), "no timed run");
        other[2].swaps = 7;
        other[1].heard = 41;
        assert_eq!(
            ScaleRow::of_runs(100, true, 2.0, &other).unwrap_err().to_string(),
            "run 2 is not the same run as run 1: 41 frames heard against 40"
        );
        other[1].heard = 40;
        other[1].late = None;
        assert!(matches!(
            ScaleRow::of_runs(100, true, 2.0, &other),
            Err(ScaleError::NotReproducible { run: 2, .. })
        ));
        // No second half in any run: none in the row.
        let short = [ScaleRun { late: None, ..runs[0] }; 2];
        assert_eq!(ScaleRow::of_runs(100, true, 2.0, &short).unwrap().late_wall_s, None);
    }

    #[test]
    fn test_fitted_slope_recovers_a_power_law() {
        let rows: Vec<ScaleRow> = [100usize, 1_000, 10_000]
            .iter()
            .map(|&n| ScaleRow {
                robots: n,
                exchange: true,
                simulated_s: 2.0,
                wall_s: 2.0 * 1e-4 * (n as f64).powf(1.3),
                swaps: 0,
                late_wall_s: None,
                late_simulated_s: None,
                runs_wall_s: Vec::new(),
                heard: (3.0 * (n as f64).powf(1.25)) as u64,
                first_goal_m: None,
            })
            .collect();
        let all: Vec<&ScaleRow> = rows.iter().collect();
        let slope = fitted_slope(&all).unwrap();
        assert!((slope - 1.3).abs() < 1e-9, "{slope}");
        assert_eq!(fitted_slope(&rows.iter().take(1).collect::<Vec<_>>()), None);
        assert_eq!(fitted_slope(&[]), None);
        // Two runs of one size have no slope either.
        assert_eq!(fitted_slope(&[&rows[1], &rows[1]]), None);
        // A line through the origin of the logarithms and one far from it.
        let at = |n: usize, wall_s: f64| ScaleRow {
            robots: n,
            wall_s,
            ..rows[0].clone()
        };
        let (a, b) = (at(1, 2.0), at(1_000_000, 2.0 * 1e-6));
        let s = fitted_slope(&[&a, &b]).unwrap();
        assert!((s + 1.0).abs() < 1e-9, "{s}");
        let heard = fitted_slope_of(&all, ScaleRow::heard_per_simulated_s).unwrap();
        assert!((heard - 1.25).abs() < 1e-3, "{heard}");
        let per_robot = fitted_slope_of(&all, ScaleRow::heard_per_robot_s).unwrap();
        assert!((per_robot - 0.25).abs() < 1e-3, "{per_robot}");
        // A size that heard nothing has no logarithm: it is left out.
        let mut none = rows.clone();
        none[0].heard = 0;
        let two = fitted_slope_of(&none.iter().collect::<Vec<_>>(), ScaleRow::heard_per_simulated_s).unwrap();
        assert!((two - 1.25).abs() < 1e-3, "{two}");
        // A row of no robots, or of no simulated time, is left out too.
        let mut odd = rows.clone();
        odd[0].robots = 0;
        let two = fitted_slope_of(&odd.iter().collect::<Vec<_>>(), ScaleRow::heard_per_simulated_s).unwrap();
        assert!((two - 1.25).abs() < 1e-3, "{two}");
        odd[0].robots = 100;
        odd[0].simulated_s = 0.0;
        let two = fitted_slope(&odd.iter().collect::<Vec<_>>()).unwrap();
        assert!((two - 1.3).abs() < 1e-9, "{two}");
        none[1].heard = 0;
        assert_eq!(
            fitted_slope_of(&none.iter().collect::<Vec<_>>(), ScaleRow::heard_per_simulated_s),
            None
        );
    }
}
