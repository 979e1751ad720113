//! `host-sim`: run scenarios of the swarm in lockstep.

use clap::{Parser, Subcommand, ValueEnum};
use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant as WallClock;
use swarm_sim::report::Summary;
use swarm_sim::{Scenario, World};
use swarm_udp::{OnFailure, ProcessFault, UdpConfig};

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
        /// Where the robot agents run: in this process, or each as its own
        /// `robot` process exchanging frames over UDP on 127.0.0.1.
        #[arg(long, value_enum, default_value_t = Transport::Inproc)]
        transport: Transport,
        #[command(flatten)]
        udp: UdpArgs,
    },
    /// Write a new random 256-bit swarm key (64 hex digits) to FILE, for a
    /// scenario's `[security] key_file`. Refuses to overwrite a file.
    Keygen {
        /// Where to write the key.
        file: PathBuf,
    },
    /// Run one scenario over seeds 1..=N and print the spread of its figures.
    Sweep {
        /// Scenario TOML file.
        scenario: PathBuf,
        /// Number of seeds (1..=N).
        #[arg(long, default_value_t = 20)]
        seeds: u64,
        /// Write sweep.json here (sweep-shard-K-of-N.json with --shard).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Run only shard K of N of the seeds (seeds s with (s-1) mod N = K-1),
        /// for job arrays; combine the shards' JSON with `host-sim merge`.
        #[arg(long)]
        shard: Option<String>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Combine sweep JSON files from shards into the table one machine prints.
    Merge {
        /// sweep.json / sweep-shard-*.json files of one scenario.
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Write the merged sweep.json here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Run the paper's three simulations over seeds 1..=N; print the table
    /// beside the paper's values, then those and fast-sim1..3 and still-sim3
    /// against the physical limit; write compare.json and compare.md.
    Compare {
        /// Number of seeds.
        #[arg(long, default_value_t = 20)]
        seeds: u64,
        /// Output folder (default: out/compare).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Folder holding paper-sim1..3.toml, fast-sim1..3.toml and still-sim3.toml.
        #[arg(long, default_value = "scenarios")]
        scenarios: PathBuf,
    },
    /// Deterministic fault simulation of the goal exchange: many seeds, each
    /// with its own fault rates; a safety phase with faults, then a liveness
    /// phase in which they heal. Exits 0 only if every seed held every invariant.
    Dst {
        /// Number of seeds (1..=N).
        #[arg(long, default_value_t = 200)]
        seeds: u64,
        /// Simulated seconds per seed (faults in the first half).
        #[arg(long, default_value_t = 120.0)]
        duration_s: f64,
        /// Run only this seed, and print its fault plan and report.
        #[arg(long)]
        seed: Option<u64>,
        /// Base scenario (the swarm, controller and protocol settings).
        #[arg(long, default_value = "scenarios/paper-sim3.toml")]
        scenario: PathBuf,
        /// Write dst.json (every seed's report) into this folder.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Test the checkers: plant a deliberately broken robot in every seed
        /// (corrupt-record, mirrored-position, blind, deaf-when-prepared,
        /// wrong-goal, stuck-wheels, link-rollback); the DST must then fail
        /// with the exit code of the checker it trips.
        #[arg(long)]
        plant: Option<swarm_sim::planted::Planted>,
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

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Transport {
    /// Every agent in this process (the default).
    Inproc,
    /// Every agent in its own `robot` process, frames over UDP on loopback.
    Udp,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum FailurePolicy {
    /// Stop the run with an error naming the robot.
    Stop,
    /// Carry on with that robot dead (motors off).
    Continue,
}

/// The flags of `--transport udp`.
#[derive(clap::Args)]
struct UdpArgs {
    /// With --transport udp: the world binds this UDP port and robot i binds
    /// PORT+1+i [default: 0, the OS picks every port].
    #[arg(long, value_name = "PORT")]
    udp_base_port: Option<u16>,
    /// With --transport udp: longest wait for a robot process's reply before
    /// it counts as failed [default: 2000].
    #[arg(long, value_name = "MS")]
    robot_timeout_ms: Option<u64>,
    /// With --transport udp: what a robot process that dies or hangs does to
    /// the run [default: stop].
    #[arg(long, value_enum)]
    on_robot_failure: Option<FailurePolicy>,
    /// With --transport udp: drop each robot-to-robot datagram at the sender's
    /// socket with this probability (seeded) [default: 0].
    #[arg(long, value_name = "P")]
    udp_drop: Option<f64>,
    /// With --transport udp: how long a robot waits for a frame that the world
    /// says was sent before it counts the frame as lost [default: 50].
    #[arg(long, value_name = "MS")]
    udp_frame_wait_ms: Option<u64>,
    /// With --transport udp: the robot binary [default: `robot` beside this executable].
    #[arg(long, value_name = "PATH")]
    robot_bin: Option<PathBuf>,
    /// With --transport udp, fault injection: SIGKILL robot ID's process at
    /// T seconds of simulated time (ID@T; repeatable).
    #[arg(long, value_name = "ID@T")]
    udp_kill: Vec<ProcessFault>,
    /// With --transport udp, fault injection: robot ID's process stops
    /// answering at T seconds of simulated time (ID@T; repeatable).
    #[arg(long, value_name = "ID@T")]
    udp_hang: Vec<ProcessFault>,
}

impl UdpArgs {
    fn any(&self) -> bool {
        self.udp_base_port.is_some()
            || self.robot_timeout_ms.is_some()
            || self.on_robot_failure.is_some()
            || self.udp_drop.is_some()
            || self.udp_frame_wait_ms.is_some()
            || self.robot_bin.is_some()
            || !self.udp_kill.is_empty()
            || !self.udp_hang.is_empty()
    }

    fn config(&self, scenario_path: &Path) -> Result<UdpConfig, AnyError> {
        let robot_bin = match &self.robot_bin {
            Some(p) => p.clone(),
            None => std::env::current_exe()
                .map_err(|e| format!("cannot locate this executable to find the robot binary beside it: {e}"))?
                .with_file_name(format!("robot{}", std::env::consts::EXE_SUFFIX)),
        };
        let mut c = UdpConfig::new(robot_bin, scenario_path.to_path_buf());
        if let Some(p) = self.udp_base_port {
            c.base_port = p;
        }
        if let Some(ms) = self.robot_timeout_ms {
            c.robot_timeout = std::time::Duration::from_millis(ms);
        }
        if let Some(f) = self.on_robot_failure {
            c.on_failure = match f {
                FailurePolicy::Stop => OnFailure::Stop,
                FailurePolicy::Continue => OnFailure::Continue,
            };
        }
        if let Some(p) = self.udp_drop {
            c.drop_probability = p;
        }
        if let Some(ms) = self.udp_frame_wait_ms {
            c.frame_wait = std::time::Duration::from_millis(ms);
        }
        c.kill.clone_from(&self.udp_kill);
        c.hang.clone_from(&self.udp_hang);
        Ok(c)
    }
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
            transport,
            udp,
        } => run(&scenario, seed, out, quiet, no_figures, transport, &udp),
        Command::Sweep {
            scenario,
            seeds,
            out,
            shard,
            quiet,
        } => sweep(&scenario, seeds, out, shard, quiet),
        Command::Merge { files, out } => merge(&files, out),
        Command::Compare { seeds, out, scenarios } => compare(seeds, out, &scenarios),
        Command::Dst {
            seeds,
            duration_s,
            seed,
            scenario,
            out,
            plant,
        } => dst(&scenario, seeds, duration_s, seed, out, plant),
        Command::Bench { scenario, seed, repeat } => bench(&scenario, seed, repeat),
        Command::Keygen { file } => keygen(&file),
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

/// A key from the operating system's random source, never from a seed.
fn keygen(file: &Path) -> Result<ExitCode, AnyError> {
    use std::io::{Read, Write};
    let mut key = [0u8; 32];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut key))
        .map_err(|e| format!("cannot read /dev/urandom for a key: {e}"))?;
    let hex: String = key.iter().map(|b| format!("{b:02x}")).collect();
    let mut out = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(file)
        .map_err(|e| format!("cannot create {}: {e}", file.display()))?;
    writeln!(out, "{hex}").map_err(|e| format!("cannot write {}: {e}", file.display()))?;
    println!("wrote a new swarm key to {}", file.display());
    Ok(ExitCode::SUCCESS)
}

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
    transport: Transport,
    udp: &UdpArgs,
) -> Result<ExitCode, AnyError> {
    let s = load(path, seed)?;
    if transport == Transport::Inproc && udp.any() {
        return Err("the --udp-*, --robot-* and --on-robot-failure flags need --transport udp".into());
    }
    if transport == Transport::Udp && s.adversary_rate_hz > 0.0 {
        return Err("`adversary.rate_hz`: the simulated attacker runs with --transport inproc only".into());
    }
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
    let world = match transport {
        Transport::Inproc => World::new(s.clone())?,
        Transport::Udp => swarm_udp::fleet::world(s.clone(), &udp.config(path)?)?,
    };
    let start = WallClock::now();
    let mut pb: Option<indicatif::ProgressBar> = None;
    let mut progress = |step: u64, steps: u64| {
        // A bar only for runs that last more than about a second.
        if pb.is_none() && start.elapsed().as_secs_f64() > 1.0 {
            pb = Some(progress_bar(steps, quiet, &s.name));
        }
        if let Some(b) = &pb {
            b.set_position(step);
        }
    };
    let result = world.run_with_progress(Some(&mut trace), &mut progress)?;
    if let Some(b) = &pb {
        b.finish_and_clear();
    }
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
    if let Some(t) = &result.transport {
        let p = dir.join("transport.json");
        fs::write(&p, serde_json::to_string_pretty(t)? + "\n")
            .map_err(|e| format!("cannot write {}: {e}", p.display()))?;
        if !quiet && let Ok(t) = serde_json::from_value::<swarm_udp::TransportReport>(t.clone()) {
            println!(
                "  udp: {} robot processes, {} control requests, {} peer datagrams sent, {} dropped at the sockets, {} lost otherwise, {} robot failures; comparable to inproc: {}",
                t.robot_processes,
                t.requests,
                t.peer_sent,
                t.peer_dropped,
                t.frames_missing,
                t.failures.len(),
                if t.comparable_to_inproc { "yes" } else { "no" }
            );
        }
    }
    if !quiet {
        print!("{}", summary.human());
        println!(
            "  wrote {}, {} and {}",
            summary_path.display(),
            trace_path.display(),
            events_path.display()
        );
    }
    // Figures, viewer and MCAP are all derived from the files just written.
    if !no_figures {
        let report = swarm_viz::figures::write_all(&dir, &s)?;
        let mcap_path = dir.join("run.mcap");
        swarm_viz::mcap_export::write_mcap(&dir, &mcap_path)?;
        if !quiet {
            println!("  {report}");
            println!("  wrote {} (open in Foxglove)", mcap_path.display());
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
        swarm_sim::time::Seconds::as_secs_f64(&s.dt),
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

/// A progress bar on stderr, or a hidden one when stderr is not a terminal
/// or the user asked for quiet.
fn progress_bar(len: u64, quiet: bool, what: &str) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if quiet || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let pb = indicatif::ProgressBar::new(len);
    if let Ok(style) = indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ({eta} left)") {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_message(what.to_string());
    pb
}

fn sweep(
    path: &Path,
    seeds: u64,
    out: Option<PathBuf>,
    shard: Option<String>,
    quiet: bool,
) -> Result<ExitCode, AnyError> {
    let s = load(path, None)?;
    if seeds == 0 {
        return Err("--seeds must be at least 1".into());
    }
    let (seed_list, file) = match &shard {
        None => ((1..=seeds).collect::<Vec<u64>>(), "sweep.json".to_string()),
        Some(text) => {
            let (k, n) = swarm_sim::sweep::parse_shard(text)?;
            (
                swarm_sim::sweep::shard_seeds(seeds, k, n),
                format!("sweep-shard-{k}-of-{n}.json"),
            )
        }
    };
    if seed_list.is_empty() {
        return Err("this shard has no seeds".into());
    }
    let pb = progress_bar(seed_list.len() as u64, quiet, &s.name);
    let r = swarm_sim::sweep::sweep_with_progress(&s, &seed_list, threads(), &|| pb.inc(1))?;
    pb.finish_and_clear();
    print!("{}", swarm_sim::sweep::table(&r));
    if let Some(dir) = out {
        fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        let p = dir.join(file);
        fs::write(&p, serde_json::to_string_pretty(&r)? + "\n")
            .map_err(|e| format!("cannot write {}: {e}", p.display()))?;
        println!("  wrote {}", p.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn merge(files: &[PathBuf], out: Option<PathBuf>) -> Result<ExitCode, AnyError> {
    let mut parts = Vec::new();
    for f in files {
        let text = fs::read_to_string(f).map_err(|e| format!("cannot read {}: {e}", f.display()))?;
        let part: swarm_sim::sweep::SweepResult =
            serde_json::from_str(&text).map_err(|e| format!("{}: not a sweep result: {e}", f.display()))?;
        parts.push(part);
    }
    let r = swarm_sim::sweep::merge(parts)?;
    print!("{}", swarm_sim::sweep::table(&r));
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
    let pb = progress_bar((3 + swarm_sim::compare::BEYOND.len() as u64) * seeds, false, "compare");
    let c = swarm_sim::compare::compare_with_progress(scenarios, seeds, threads(), &|| pb.inc(1))?;
    pb.finish_and_clear();
    let md = c.markdown();
    print!("{md}");
    let dir = out.unwrap_or_else(|| PathBuf::from("out").join("compare"));
    fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    fs::write(dir.join("compare.md"), &md).map_err(|e| format!("cannot write compare.md: {e}"))?;
    fs::write(dir.join("compare.json"), serde_json::to_string_pretty(&c)? + "\n")
        .map_err(|e| format!("cannot write compare.json: {e}"))?;
    swarm_viz::figures::compare_chart::write(&dir, &c)?;
    println!(
        "\nwrote {} and {}",
        dir.join("compare.md").display(),
        dir.join("compare.json").display()
    );
    Ok(ExitCode::SUCCESS)
}

fn dst(
    path: &Path,
    seeds: u64,
    duration_s: f64,
    one: Option<u64>,
    out: Option<PathBuf>,
    plant: Option<swarm_sim::planted::Planted>,
) -> Result<ExitCode, AnyError> {
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicU64, Ordering};
    use swarm_sim::dst::{DstTotals, run_seed_planted};
    if !duration_s.is_finite() || duration_s < 1.0 {
        return Err("--duration-s must be at least 1".into());
    }
    if seeds == 0 && one.is_none() {
        return Err("--seeds must be at least 1".into());
    }
    let base = load(path, None)?;
    let seed_list: Vec<u64> = match one {
        Some(k) => vec![k],
        None => (1..=seeds).collect(),
    };
    let next = AtomicU64::new(0);
    let done = AtomicU64::new(0);
    let slots: Vec<Mutex<Option<swarm_sim::dst::SeedReport>>> = seed_list.iter().map(|_| Mutex::new(None)).collect();
    let started = WallClock::now();
    std::thread::scope(|scope| {
        for _ in 0..threads().min(seed_list.len()) {
            scope.spawn(|| {
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed) as usize;
                    let Some(&seed) = seed_list.get(k) else { break };
                    let r = run_seed_planted(&base, seed, duration_s, plant);
                    if !r.failures.is_empty() {
                        eprintln!("seed {seed} FAILED: {:?}", r.failures);
                        eprintln!(
                            "  reproduce: host-sim dst --seed {seed} --duration-s {duration_s} --scenario {}",
                            path.display()
                        );
                    }
                    *slots[k].lock().unwrap_or_else(|e| e.into_inner()) = Some(r);
                    let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                    if seed_list.len() >= 50 && d.is_multiple_of((seed_list.len() as u64 / 20).max(1)) {
                        let el = started.elapsed().as_secs_f64();
                        let eta = el / d as f64 * (seed_list.len() as u64 - d) as f64;
                        eprintln!(
                            "dst: {d}/{} seeds, {el:.0} s elapsed, about {eta:.0} s left",
                            seed_list.len()
                        );
                    }
                }
            });
        }
    });
    let reports: Vec<swarm_sim::dst::SeedReport> = slots
        .into_iter()
        .filter_map(|m| m.into_inner().unwrap_or_else(|e| e.into_inner()))
        .collect();
    let mut totals = DstTotals::default();
    for r in &reports {
        totals.add(r);
    }
    if let Some(k) = one
        && let Some(r) = reports.first()
    {
        println!("seed {k}: plan {:?}", r.plan);
        println!(
            "  faults {:?}\n  swaps {}, max in doubt {:.3} s ({:.3} s after heal), final max error {:.3} m, trace hash {:016x}",
            r.faults, r.goal_swaps, r.max_in_doubt_s, r.max_in_doubt_after_heal_s, r.final_max_error_m, r.trace_hash
        );
    }
    if let Some(dir) = out {
        fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        let p = dir.join("dst.json");
        let body = serde_json::json!({ "totals": totals, "seeds": reports });
        fs::write(&p, serde_json::to_string_pretty(&body)? + "\n")
            .map_err(|e| format!("cannot write {}: {e}", p.display()))?;
    }
    println!("{} ({:.1} s wall)", totals.line(), started.elapsed().as_secs_f64());
    let worst = reports.iter().flat_map(|r| r.failures.iter().map(|(f, _)| *f)).min();
    Ok(worst.map_or(ExitCode::SUCCESS, |f| ExitCode::from(f.exit_code())))
}
