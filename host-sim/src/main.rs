//! `host-sim`: run scenarios of the swarm in lockstep.

use clap::{Parser, Subcommand};
use host_sim::report::Summary;
use host_sim::{Scenario, World};
use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant as WallClock;

#[derive(Parser)]
#[command(
    name = "host-sim",
    version,
    about = "Lockstep simulator for the Kowalczyk (2019) swarm firmware"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run one scenario; write summary.json, trace.csv and events.csv.
    Run {
        /// Scenario TOML file, e.g. scenarios/paper-sim1.toml.
        scenario: PathBuf,
        /// Override swarm.seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Output folder (default: a new folder under out/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print nothing but errors.
        #[arg(long)]
        quiet: bool,
        /// Do not draw the figures (fig-*.png, fig-*.svg) or write viewer.html.
        #[arg(long)]
        no_figures: bool,
    },
    /// Run one scenario over seeds 1..=N and print the spread of its figures.
    Sweep {
        /// Scenario TOML file.
        scenario: PathBuf,
        /// Number of seeds (1..=N).
        #[arg(long, default_value_t = 20)]
        seeds: u64,
        /// Write sweep.json here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Run the paper's three simulations over seeds 1..=N; print the table
    /// beside the paper's values and write compare.json and compare.md.
    Compare {
        /// Number of seeds.
        #[arg(long, default_value_t = 20)]
        seeds: u64,
        /// Output folder (default: out/compare).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Folder holding paper-sim1.toml, paper-sim2.toml and paper-sim3.toml.
        #[arg(long, default_value = "scenarios")]
        scenarios: PathBuf,
    },
    /// Time the simulation loop (no file output): median of repeated runs.
    Bench {
        /// Scenario TOML file.
        scenario: PathBuf,
        /// Override swarm.seed.
        #[arg(long)]
        seed: Option<u64>,
        /// How many runs.
        #[arg(long, default_value_t = 5)]
        repeat: u32,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run {
            scenario,
            seed,
            out,
            quiet,
            no_figures,
        } => run(&scenario, seed, out, quiet, no_figures),
        Command::Sweep { scenario, seeds, out } => sweep(&scenario, seeds, out),
        Command::Compare { seeds, out, scenarios } => compare(seeds, out, &scenarios),
        Command::Bench { scenario, seed, repeat } => bench(&scenario, seed, repeat),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

type AnyError = Box<dyn std::error::Error>;

fn load(path: &Path, seed: Option<u64>) -> Result<Scenario, AnyError> {
    let mut s = Scenario::load(path)?;
    if let Some(seed) = seed {
        s.seed = seed;
    }
    Ok(s)
}

/// A fresh folder under out/: out/<scenario>-seed<N>, then -2, -3, ...
fn fresh_out_dir(s: &Scenario) -> PathBuf {
    let base = PathBuf::from("out").join(format!("{}-seed{}", s.name, s.seed));
    let mut dir = base.clone();
    let mut k = 2;
    while dir.exists() {
        dir = PathBuf::from(format!("{}-{k}", base.display()));
        k += 1;
    }
    dir
}

fn run(
    path: &Path,
    seed: Option<u64>,
    out: Option<PathBuf>,
    quiet: bool,
    no_figures: bool,
) -> Result<ExitCode, AnyError> {
    let s = load(path, seed)?;
    if !quiet {
        for w in &s.warnings {
            eprintln!("warning: {w}");
        }
    }
    let dir = out.unwrap_or_else(|| fresh_out_dir(&s));
    fs::create_dir_all(&dir).map_err(|e| format!("cannot create output folder {}: {e}", dir.display()))?;
    let trace_path = dir.join("trace.csv");
    let file = File::create(&trace_path).map_err(|e| format!("cannot write {}: {e}", trace_path.display()))?;
    let mut trace = BufWriter::new(file);
    let world = World::new(s.clone())?;
    let start = WallClock::now();
    let result = world.run(Some(&mut trace))?;
    let wall = start.elapsed().as_secs_f64();
    trace.flush()?;
    let events_path = dir.join("events.csv");
    let mut events = String::from("t,kind,robot,peer,old_goal,new_goal\n");
    for e in &result.exchange.swaps {
        events += &format!(
            "{:.2},swap,{},{},{},{}\n",
            e.t_s, e.robot, e.peer, e.old_goal, e.new_goal
        );
    }
    fs::write(&events_path, events).map_err(|e| format!("cannot write {}: {e}", events_path.display()))?;
    let summary = Summary::new(&s, &result, wall);
    let summary_path = dir.join("summary.json");
    fs::write(&summary_path, serde_json::to_string_pretty(&summary)? + "\n")
        .map_err(|e| format!("cannot write {}: {e}", summary_path.display()))?;
    if !quiet {
        print!("{}", summary.human());
        println!(
            "  wrote {}, {} and {}",
            summary_path.display(),
            trace_path.display(),
            events_path.display()
        );
    }
    if !no_figures {
        let report = host_sim::figures::write_all(&dir, &s)?;
        if !quiet {
            println!("  {report}");
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn bench(path: &Path, seed: Option<u64>, repeat: u32) -> Result<ExitCode, AnyError> {
    let s = load(path, seed)?;
    let mut times = Vec::new();
    for _ in 0..repeat.max(1) {
        let world = World::new(s.clone())?;
        let start = WallClock::now();
        let r = world.run(None)?;
        times.push(start.elapsed().as_secs_f64());
        std::hint::black_box(r);
    }
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    println!(
        "{}: {} robots x {:.0} s at dt = {} s ({} steps): median {:.3} s wall over {} runs (min {:.3}, max {:.3})",
        s.name,
        s.robots,
        s.duration_s,
        s.dt.micros as f64 * 1e-6,
        s.steps(),
        median,
        times.len(),
        times[0],
        times[times.len() - 1]
    );
    Ok(ExitCode::SUCCESS)
}

fn threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

fn sweep(path: &Path, seeds: u64, out: Option<PathBuf>) -> Result<ExitCode, AnyError> {
    let s = load(path, None)?;
    if seeds == 0 {
        return Err("--seeds must be at least 1".into());
    }
    let seed_list: Vec<u64> = (1..=seeds).collect();
    let r = host_sim::sweep::sweep(&s, &seed_list, threads())?;
    println!("{} over seeds 1..={seeds}: median (min–max)", r.scenario);
    println!(
        "  convergence time (0.05 m): {} s, converged {}/{}",
        r.convergence_time_s.cell(1),
        r.converged,
        seeds
    );
    println!("  convergence time (0.5 m):  {} s", r.coarse_convergence_time_s.cell(1));
    println!("  last freeze end:           {} s", r.last_freeze_end_s.cell(1));
    println!("  frozen fraction:           {}", r.frozen_fraction.cell(3));
    println!("  min pair distance:         {} m", r.min_pair_distance_m.cell(3));
    println!("  goal swaps:                {}", r.goal_swaps.cell(0));
    println!("  collisions (all seeds):    {}", r.collisions_total);
    if let Some(dir) = out {
        fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        let p = dir.join("sweep.json");
        fs::write(&p, serde_json::to_string_pretty(&r)? + "\n")
            .map_err(|e| format!("cannot write {}: {e}", p.display()))?;
        println!("  wrote {}", p.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn compare(seeds: u64, out: Option<PathBuf>, scenarios: &Path) -> Result<ExitCode, AnyError> {
    if seeds == 0 {
        return Err("--seeds must be at least 1".into());
    }
    let c = host_sim::compare::compare(scenarios, seeds, threads())?;
    let md = c.markdown();
    print!("{md}");
    let dir = out.unwrap_or_else(|| PathBuf::from("out").join("compare"));
    fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    fs::write(dir.join("compare.md"), &md).map_err(|e| format!("cannot write compare.md: {e}"))?;
    fs::write(dir.join("compare.json"), serde_json::to_string_pretty(&c)? + "\n")
        .map_err(|e| format!("cannot write compare.json: {e}"))?;
    host_sim::figures::compare_chart::write(&dir, &c)?;
    println!(
        "\nwrote {} and {}",
        dir.join("compare.md").display(),
        dir.join("compare.json").display()
    );
    Ok(ExitCode::SUCCESS)
}
