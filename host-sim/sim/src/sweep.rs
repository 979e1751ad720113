//! Runs one scenario over many seeds and summarises the spread.
//!
//! Seeds run on worker threads, but each run is independent and results are
//! stored by seed, so the figures do not depend on the number of threads.

use crate::report::Summary;
use crate::scenario::{Scenario, ScenarioError};
use crate::world::World;
use rayon::prelude::*;
use serde::Serialize;
use std::fmt;
use std::time::Instant as WallClock;

/// Median, minimum and maximum of one figure across seeds. A run that never
/// reached the figure (e.g. did not converge) counts as +∞, so the median is
/// conservative; `missing` says how many.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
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

/// What a sweep result was made from, so that `merge` can refuse results
/// that do not belong together.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq, Eq)]
pub struct Origin {
    /// SHA-256 of the scenario file's bytes.
    pub scenario_sha256: String,
    /// `swarm.robots`.
    pub robots: usize,
    /// `exchange.enabled`.
    pub exchange: bool,
    /// The version and source build id of the binary that ran it.
    pub version: String,
    /// N of `--seeds N`: the whole sweep is seeds 1..=N.
    pub seed_count: u64,
    /// `--shard K/N`, as `[K, N]`; null for a whole sweep.
    pub shard: Option<[u64; 2]>,
}

/// A scenario over seeds `first..first + count`.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct SweepResult {
    /// Scenario name.
    pub scenario: String,
    /// What it was made from (`host-sim sweep` fills it in; null from the library).
    #[serde(default)]
    pub origin: Option<Origin>,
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
    /// Spread of `lower_bound_s`, the physical limit (crate::limit).
    pub lower_bound_s: Spread,
    /// Spread of `convergence_over_lower_bound`, per seed.
    pub convergence_over_lower_bound: Spread,
    /// Spread of `assignment_cost_ratio`.
    pub assignment_cost_ratio: Spread,
    /// Largest wheel speed sent to a motor in any seed.
    pub max_wheel_speed_radps: f64,
    /// Total collisions over all seeds.
    pub collisions_total: usize,
    /// Runs that converged.
    pub converged: usize,
}

/// Runs `scenario` for each seed in `seeds` on up to `threads` threads.
pub fn sweep(scenario: &Scenario, seeds: &[u64], threads: usize) -> Result<SweepResult, ScenarioError> {
    sweep_with_progress(scenario, seeds, threads, &|| {})
}

/// As [`sweep`], calling `tick` after each seed (from worker threads).
pub fn sweep_with_progress(
    scenario: &Scenario,
    seeds: &[u64],
    threads: usize,
    tick: &(dyn Fn() + Sync),
) -> Result<SweepResult, ScenarioError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|e| ScenarioError {
            key: String::new(),
            message: format!("cannot start worker threads: {e}"),
        })?;
    // `collect` keeps seed order whatever the scheduling, so results do not
    // depend on the number of threads.
    let runs: Result<Vec<Summary>, ScenarioError> = pool.install(|| {
        seeds
            .par_iter()
            .map(|&seed| {
                let mut s = scenario.clone();
                s.seed = seed;
                let r = run_one(&s);
                tick();
                r
            })
            .collect()
    });
    Ok(summarise(&scenario.name, seeds, runs?))
}

/// The seeds of shard `k` of `n` (1-based) among seeds 1..=`count`:
/// seeds s with (s − 1) mod n = k − 1. The shards partition the seeds.
pub fn shard_seeds(count: u64, k: u64, n: u64) -> Vec<u64> {
    (1..=count)
        .filter(|s| n > 0 && (s - 1) % n == k.wrapping_sub(1))
        .collect()
}

/// A `--shard` value that is not `K/N` with 1 ≤ K ≤ N.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ShardError {
    /// No `/`; the text as given.
    NotKOverN(String),
    /// K or N is not a whole number; that part as given.
    NotWhole(String),
    /// Not 1 ≤ K ≤ N.
    OutOfRange {
        /// K.
        k: u64,
        /// N.
        n: u64,
    },
}

impl fmt::Display for ShardError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ShardError::NotKOverN(text) => write!(f, "--shard must look like K/N, got `{text}`"),
            ShardError::NotWhole(part) => write!(f, "--shard: `{part}` is not a whole number"),
            ShardError::OutOfRange { k, n } => write!(f, "--shard needs 1 <= K <= N, got {k}/{n}"),
        }
    }
}

impl std::error::Error for ShardError {}

/// Parses `K/N` with 1 ≤ K ≤ N.
pub fn parse_shard(text: &str) -> Result<(u64, u64), ShardError> {
    let (k, n) = text
        .split_once('/')
        .ok_or_else(|| ShardError::NotKOverN(text.to_string()))?;
    let k: u64 = k.trim().parse().map_err(|_| ShardError::NotWhole(k.to_string()))?;
    let n: u64 = n.trim().parse().map_err(|_| ShardError::NotWhole(n.to_string()))?;
    if n == 0 || k == 0 || k > n {
        return Err(ShardError::OutOfRange { k, n });
    }
    Ok((k, n))
}

/// Why shard results cannot be merged; each names the parts (by their labels).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MergeError {
    /// No parts.
    Nothing,
    /// A part has no [`Origin`].
    NoOrigin {
        /// The part.
        label: String,
    },
    /// A part's origin differs from the first part's.
    Differs {
        /// The part.
        label: String,
        /// The first part.
        first: String,
        /// What differs.
        what: &'static str,
        /// The first part's value.
        expected: String,
        /// This part's value.
        found: String,
    },
    /// A part's shard is not one of N.
    NotAShard {
        /// The part.
        label: String,
        /// Its K.
        k: u64,
        /// Its N.
        n: u64,
    },
    /// Two parts are the same shard.
    GivenTwice {
        /// K.
        k: u64,
        /// N.
        n: u64,
        /// The part seen first.
        first: String,
        /// The part seen second.
        second: String,
    },
    /// A part is of another scenario (by name).
    OtherScenario {
        /// The part's scenario.
        found: String,
        /// The first part's.
        expected: String,
    },
    /// A part's seeds are not those of its shard.
    WrongSeeds {
        /// The part.
        label: String,
        /// Its K.
        k: u64,
        /// Its N.
        n: u64,
        /// `--seeds` of the sweep.
        seed_count: u64,
    },
    /// Shards no part holds, as `K/N`.
    Missing(Vec<String>),
    /// A seed in two parts.
    SeedTwice(u64),
}

impl fmt::Display for MergeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MergeError::Nothing => f.write_str("nothing to merge"),
            MergeError::NoOrigin { label } => write!(
                f,
                "{label}: has no `origin` (made by an older host-sim?), so it cannot be checked; run its sweep again"
            ),
            MergeError::Differs {
                label,
                first,
                what,
                expected,
                found,
            } => write!(
                f,
                "cannot merge {label} with {first}: {what} differs ({found} against {expected})"
            ),
            MergeError::NotAShard { label, k, n } => write!(f, "{label}: shard {k}/{n} is not a shard"),
            MergeError::GivenTwice { k, n, first, second } => {
                write!(f, "shard {k}/{n} is given twice: {first} and {second}")
            }
            MergeError::OtherScenario { found, expected } => {
                write!(f, "cannot merge scenario `{found}` with `{expected}`")
            }
            MergeError::WrongSeeds {
                label,
                k,
                n,
                seed_count,
            } => write!(
                f,
                "{label}: its seeds are not those of shard {k}/{n} of --seeds {seed_count}"
            ),
            MergeError::Missing(shards) => write!(
                f,
                "shard {} missing: every shard of the sweep is needed",
                shards.join(", ")
            ),
            MergeError::SeedTwice(seed) => write!(f, "seed {seed} appears in two shards"),
        }
    }
}

impl std::error::Error for MergeError {}

/// Combines shard results of one sweep into the result a single machine
/// would have produced. Each part comes with a label (its file name) for the
/// errors. Refused, naming the parts: a part without its origin, parts of
/// different scenario files, robot counts, exchange settings, binaries, seed
/// counts or shard counts, and a shard that is missing or given twice.
pub fn merge(parts: Vec<(String, SweepResult)>) -> Result<SweepResult, MergeError> {
    let Some((first_label, first)) = parts.first() else {
        return Err(MergeError::Nothing);
    };
    let origin_of = |label: &str, p: &SweepResult| {
        p.origin.clone().ok_or_else(|| MergeError::NoOrigin {
            label: label.to_string(),
        })
    };
    let o0 = origin_of(first_label, first)?;
    let n = o0.shard.map_or(1, |[_, n]| n);
    let mut holder: Vec<Option<&str>> = vec![None; n as usize];
    let name = first.scenario.clone();
    let mut runs: Vec<Summary> = Vec::new();
    for (label, p) in &parts {
        let o = origin_of(label, p)?;
        let differ = |what: &'static str, a: String, b: String| MergeError::Differs {
            label: label.clone(),
            first: first_label.clone(),
            what,
            expected: a,
            found: b,
        };
        if o.scenario_sha256 != o0.scenario_sha256 {
            return Err(differ(
                "the scenario file's content (sha256)",
                o0.scenario_sha256[..12.min(o0.scenario_sha256.len())].to_string(),
                o.scenario_sha256[..12.min(o.scenario_sha256.len())].to_string(),
            ));
        }
        if o.robots != o0.robots {
            return Err(differ("swarm.robots", o0.robots.to_string(), o.robots.to_string()));
        }
        if o.exchange != o0.exchange {
            return Err(differ(
                "exchange.enabled",
                o0.exchange.to_string(),
                o.exchange.to_string(),
            ));
        }
        if o.version != o0.version {
            return Err(differ("the host-sim build", o0.version.clone(), o.version.clone()));
        }
        if o.seed_count != o0.seed_count {
            return Err(differ("--seeds", o0.seed_count.to_string(), o.seed_count.to_string()));
        }
        let (k, this_n) = o.shard.map_or((1, 1), |[k, n]| (k, n));
        if this_n != n {
            return Err(differ(
                "the shard count N of --shard K/N",
                n.to_string(),
                this_n.to_string(),
            ));
        }
        if k == 0 || k > n {
            return Err(MergeError::NotAShard {
                label: label.clone(),
                k,
                n,
            });
        }
        if let Some(other) = holder[(k - 1) as usize] {
            return Err(MergeError::GivenTwice {
                k,
                n,
                first: other.to_string(),
                second: label.clone(),
            });
        }
        holder[(k - 1) as usize] = Some(label.as_str());
        if p.scenario != name {
            return Err(MergeError::OtherScenario {
                found: p.scenario.clone(),
                expected: name.clone(),
            });
        }
        let expected = shard_seeds(o.seed_count, k, n);
        if p.seeds != expected || p.runs.iter().map(|r| r.seed).ne(expected.iter().copied()) {
            return Err(MergeError::WrongSeeds {
                label: label.clone(),
                k,
                n,
                seed_count: o.seed_count,
            });
        }
        runs.extend(p.runs.iter().cloned());
    }
    let missing: Vec<String> = (1..=n)
        .filter(|k| holder[(*k - 1) as usize].is_none())
        .map(|k| format!("{k}/{n}"))
        .collect();
    if !missing.is_empty() {
        return Err(MergeError::Missing(missing));
    }
    runs.sort_by_key(|r| r.seed);
    if let Some(w) = runs.windows(2).find(|w| w[0].seed == w[1].seed) {
        return Err(MergeError::SeedTwice(w[0].seed));
    }
    let seeds: Vec<u64> = runs.iter().map(|r| r.seed).collect();
    let mut merged = summarise(&name, &seeds, runs);
    merged.origin = Some(Origin { shard: None, ..o0 });
    Ok(merged)
}

/// The table `host-sim sweep` and `host-sim merge` print.
pub fn table(r: &SweepResult) -> String {
    let mut out = format!("{} over {} seeds: median (min–max)\n", r.scenario, r.seeds.len());
    out += &format!(
        "  convergence time (0.05 m): {} s, converged {}/{}\n",
        r.convergence_time_s.cell(1),
        r.converged,
        r.seeds.len()
    );
    out += &format!(
        "  convergence time (0.5 m):  {} s\n",
        r.coarse_convergence_time_s.cell(1)
    );
    if r.lower_bound_s.missing < r.seeds.len() {
        out += &format!("  physical limit:            {} s\n", r.lower_bound_s.cell(1));
        out += &format!(
            "  convergence / limit:       {}\n",
            r.convergence_over_lower_bound.cell(2)
        );
    }
    if r.assignment_cost_ratio.missing < r.seeds.len() {
        out += &format!("  assignment cost / optimal: {}\n", r.assignment_cost_ratio.cell(3));
    }
    out += &format!("  last freeze end:           {} s\n", r.last_freeze_end_s.cell(1));
    out += &format!("  frozen fraction:           {}\n", r.frozen_fraction.cell(3));
    out += &format!("  min pair distance:         {} m\n", r.min_pair_distance_m.cell(3));
    out += &format!("  goal swaps:                {}\n", r.goal_swaps.cell(0));
    out += &format!("  fastest wheel:             {:.1} rad/s\n", r.max_wheel_speed_radps);
    out += &format!("  collisions (all seeds):    {}\n", r.collisions_total);
    out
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

fn summarise(scenario: &str, seeds: &[u64], runs: Vec<Summary>) -> SweepResult {
    let col = |f: fn(&Summary) -> Option<f64>| Spread::of(&runs.iter().map(f).collect::<Vec<_>>());
    SweepResult {
        scenario: scenario.to_string(),
        origin: None,
        seeds: seeds.to_vec(),
        convergence_time_s: col(|s| s.convergence_time_s),
        coarse_convergence_time_s: col(|s| s.coarse_convergence_time_s),
        last_freeze_end_s: col(|s| s.last_freeze_end_s),
        min_pair_distance_m: col(|s| Some(s.min_pair_distance_m)),
        goal_swaps: col(|s| Some(s.goal_swaps as f64)),
        frozen_fraction: col(|s| Some(s.frozen_fraction)),
        lower_bound_s: col(|s| s.lower_bound_s),
        convergence_over_lower_bound: col(|s| s.convergence_over_lower_bound),
        assignment_cost_ratio: col(|s| s.assignment_cost_ratio),
        max_wheel_speed_radps: runs.iter().map(|s| s.max_wheel_speed_radps).fold(0.0, f64::max),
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

    #[test]
    fn test_shards_partition_the_seeds_and_merge_to_the_whole() {
        let mut all: Vec<u64> = (1..=3).flat_map(|k| shard_seeds(10, k, 3)).collect();
        all.sort();
        assert_eq!(all, (1..=10).collect::<Vec<_>>());
        assert_eq!(shard_seeds(10, 2, 3), [2, 5, 8]);
        let s = Scenario::parse("t", "[swarm]\nrobots = 5\n[sim]\nduration_s = 2.0\n").unwrap();
        let mut whole = sweep(&s, &(1..=7).collect::<Vec<_>>(), 2).unwrap();
        whole.origin = Some(origin(None));
        let parts = shards(&s);
        let merged = merge(parts).unwrap();
        let strip = |r: &SweepResult| {
            let mut r = r.clone();
            for run in &mut r.runs {
                run.wall_time_s = 0.0;
            }
            serde_json::to_string(&r).unwrap()
        };
        assert_eq!(strip(&merged), strip(&whole));
        assert_eq!(table(&merged), table(&whole));
    }

    #[test]
    fn test_bad_shard_and_merge_inputs_are_named() {
        assert!(parse_shard("3/2").unwrap_err().to_string().contains("1 <= K <= N"));
        assert!(parse_shard("x/2").unwrap_err().to_string().contains("`x`"));
        assert!(parse_shard("2").unwrap_err().to_string().contains("K/N"));
        assert_eq!(parse_shard("2/5"), Ok((2, 5)));
        assert!(merge(vec![]).is_err());
    }

    fn origin(shard: Option<[u64; 2]>) -> Origin {
        Origin {
            scenario_sha256: "ab".repeat(32),
            robots: 5,
            exchange: false,
            version: "0.1.0 build 1".into(),
            seed_count: 7,
            shard,
        }
    }

    /// Labelled sweep results, as `merge` takes them.
    type Parts = Vec<(String, SweepResult)>;

    /// The three shards of seeds 1..=7, through JSON as they travel between machines.
    fn shards(s: &Scenario) -> Parts {
        (1..=3)
            .map(|k| {
                let mut p = sweep(s, &shard_seeds(7, k, 3), 1).unwrap();
                p.origin = Some(origin(Some([k, 3])));
                let p = serde_json::from_str(&serde_json::to_string(&p).unwrap()).unwrap();
                (format!("sweep-shard-{k}-of-3.json"), p)
            })
            .collect()
    }

    #[test]
    fn test_merge_refuses_shards_that_do_not_belong_together() {
        let s = Scenario::parse("t", "[swarm]\nrobots = 5\n[sim]\nduration_s = 1.0\n").unwrap();
        let refused = |edit: &dyn Fn(&mut Parts)| {
            let mut parts = shards(&s);
            edit(&mut parts);
            merge(parts).unwrap_err().to_string()
        };
        fn o(p: &mut (String, SweepResult)) -> &mut Origin {
            p.1.origin.as_mut().unwrap()
        }
        let e = refused(&|p| o(&mut p[1]).scenario_sha256 = "cd".repeat(32));
        assert!(
            e.contains("sweep-shard-2-of-3.json") && e.contains("scenario file's content"),
            "{e}"
        );
        let e = refused(&|p| o(&mut p[2]).robots = 48);
        assert!(e.contains("swarm.robots differs (48 against 5)"), "{e}");
        let e = refused(&|p| o(&mut p[2]).exchange = true);
        assert!(e.contains("exchange.enabled"), "{e}");
        let e = refused(&|p| o(&mut p[0]).version = "0.2.0".into());
        assert!(e.contains("host-sim build"), "{e}");
        let e = refused(&|p| o(&mut p[1]).seed_count = 8);
        assert!(e.contains("--seeds"), "{e}");
        let e = refused(&|p| {
            p.remove(1);
        });
        assert_eq!(e, "shard 2/3 missing: every shard of the sweep is needed");
        let e = refused(&|p| {
            let again = p[0].clone();
            p.push((String::from("copy.json"), again.1));
        });
        assert!(
            e.contains("shard 1/3 is given twice: sweep-shard-1-of-3.json and copy.json"),
            "{e}"
        );
        let e = refused(&|p| p[1].1.origin = None);
        assert!(e.contains("sweep-shard-2-of-3.json: has no `origin`"), "{e}");
        let e = refused(&|p| {
            p[1].1.runs.pop();
        });
        assert!(e.contains("not those of shard 2/3"), "{e}");
    }
}
