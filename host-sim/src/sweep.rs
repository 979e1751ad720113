//! Runs one scenario over many seeds and summarises the spread.
//!
//! Seeds run on worker threads, but each run is independent and results are
//! stored by seed, so the figures do not depend on the number of threads.

use crate::report::Summary;
use crate::scenario::{Scenario, ScenarioError};
use crate::world::World;
use serde::Serialize;
use std::sync::Mutex;
use std::time::Instant as WallClock;

/// Median, minimum and maximum of one figure across seeds. A run that never
/// reached the figure (e.g. did not converge) counts as +∞, so the median is
/// conservative; `missing` says how many.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Spread {
    /// Median (null if more than half the runs are missing).
    pub median: Option<f64>,
    /// Smallest.
    pub min: Option<f64>,
    /// Largest (null if any run is missing).
    pub max: Option<f64>,
    /// Runs without a value.
    pub missing: usize,
}

impl Spread {
    /// The spread of the values, `None` counting as +∞.
    pub fn of(values: &[Option<f64>]) -> Spread {
        let mut v: Vec<f64> = values.iter().map(|x| x.unwrap_or(f64::INFINITY)).collect();
        v.sort_by(f64::total_cmp);
        let fin = |x: f64| if x.is_finite() { Some(x) } else { None };
        let median = if v.is_empty() {
            None
        } else if v.len() % 2 == 1 {
            fin(v[v.len() / 2])
        } else {
            fin(0.5 * (v[v.len() / 2 - 1] + v[v.len() / 2]))
        };
        Spread {
            median,
            min: v.first().copied().and_then(fin),
            max: v.last().copied().and_then(fin),
            missing: values.iter().filter(|x| x.is_none()).count(),
        }
    }

    /// "120.3 (105.1–125.0)" for tables.
    pub fn cell(&self, digits: usize) -> String {
        let f = |x: Option<f64>| x.map_or("never".to_string(), |v| format!("{v:.digits$}"));
        format!("{} ({}–{})", f(self.median), f(self.min), f(self.max))
    }
}

/// A scenario over seeds `first..first + count`.
#[derive(Debug, Clone, Serialize)]
pub struct SweepResult {
    /// Scenario name.
    pub scenario: String,
    /// Seeds run, in order.
    pub seeds: Vec<u64>,
    /// One summary per seed, in seed order.
    pub runs: Vec<Summary>,
    /// Spread of `convergence_time_s`.
    pub convergence_time_s: Spread,
    /// Spread of `coarse_convergence_time_s`.
    pub coarse_convergence_time_s: Spread,
    /// Spread of `last_freeze_end_s`.
    pub last_freeze_end_s: Spread,
    /// Spread of `min_pair_distance_m`.
    pub min_pair_distance_m: Spread,
    /// Spread of `goal_swaps`.
    pub goal_swaps: Spread,
    /// Spread of `frozen_fraction`.
    pub frozen_fraction: Spread,
    /// Total collisions over all seeds.
    pub collisions_total: usize,
    /// Runs that converged.
    pub converged: usize,
}

/// Runs `scenario` for each seed in `seeds` on up to `threads` threads.
pub fn sweep(scenario: &Scenario, seeds: &[u64], threads: usize) -> Result<SweepResult, ScenarioError> {
    let slots: Vec<Mutex<Option<Result<Summary, ScenarioError>>>> = seeds.iter().map(|_| Mutex::new(None)).collect();
    let next = Mutex::new(0usize);
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1).min(seeds.len().max(1)) {
            scope.spawn(|| {
                loop {
                    let k = {
                        let mut n = next.lock().unwrap_or_else(|e| e.into_inner());
                        let k = *n;
                        *n += 1;
                        k
                    };
                    let Some(&seed) = seeds.get(k) else { break };
                    let mut s = scenario.clone();
                    s.seed = seed;
                    let r = run_one(&s);
                    *slots[k].lock().unwrap_or_else(|e| e.into_inner()) = Some(r);
                }
            });
        }
    });
    let mut runs = Vec::with_capacity(seeds.len());
    for slot in slots {
        match slot.into_inner().unwrap_or_else(|e| e.into_inner()) {
            Some(Ok(s)) => runs.push(s),
            Some(Err(e)) => return Err(e),
            None => {
                return Err(ScenarioError {
                    key: String::new(),
                    message: "a sweep worker did not finish".into(),
                });
            }
        }
    }
    Ok(summarise(scenario, seeds, runs))
}

fn run_one(s: &Scenario) -> Result<Summary, ScenarioError> {
    let world = World::new(s.clone())?;
    let start = WallClock::now();
    let r = world.run(None).map_err(|e| ScenarioError {
        key: String::new(),
        message: format!("run failed: {e}"),
    })?;
    Ok(Summary::new(s, &r, start.elapsed().as_secs_f64()))
}

fn summarise(scenario: &Scenario, seeds: &[u64], runs: Vec<Summary>) -> SweepResult {
    let col = |f: fn(&Summary) -> Option<f64>| Spread::of(&runs.iter().map(f).collect::<Vec<_>>());
    SweepResult {
        scenario: scenario.name.clone(),
        seeds: seeds.to_vec(),
        convergence_time_s: col(|s| s.convergence_time_s),
        coarse_convergence_time_s: col(|s| s.coarse_convergence_time_s),
        last_freeze_end_s: col(|s| s.last_freeze_end_s),
        min_pair_distance_m: col(|s| Some(s.min_pair_distance_m)),
        goal_swaps: col(|s| Some(s.goal_swaps as f64)),
        frozen_fraction: col(|s| Some(s.frozen_fraction)),
        collisions_total: runs.iter().map(|s| s.collisions).sum(),
        converged: runs.iter().filter(|s| s.converged).count(),
        runs,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_spread_counts_missing_as_infinite() {
        let s = Spread::of(&[Some(3.0), None, Some(1.0)]);
        assert_eq!((s.median, s.min, s.max, s.missing), (Some(3.0), Some(1.0), None, 1));
        let s = Spread::of(&[Some(2.0), Some(4.0)]);
        assert_eq!(s.median, Some(3.0));
    }

    #[test]
    fn test_sweep_does_not_depend_on_thread_count() {
        let mut s = Scenario::parse("t", "[swarm]\nrobots = 6\n[sim]\nduration_s = 3.0\n").unwrap();
        s.seed = 0;
        let strip = |r: SweepResult| r.runs.iter().map(|s| s.deterministic_json()).collect::<Vec<_>>();
        let one = strip(sweep(&s, &[1, 2, 3, 4], 1).unwrap());
        let three = strip(sweep(&s, &[1, 2, 3, 4], 3).unwrap());
        assert_eq!(one, three);
    }
}
