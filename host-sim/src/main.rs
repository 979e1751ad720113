//! `host-sim`: run scenarios of the swarm in lockstep.

use clap::{Parser, Subcommand, ValueEnum};
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant as WallClock;
use swarm_sim::outputs::RunDir;
use swarm_sim::report::Summary;
use swarm_sim::{Scenario, World};
use swarm_udp::{OnFailure, ProcessFault, UdpConfig};

/// mimalloc rather than the system allocator: a swarm of thousands
/// allocates and frees small vectors from both rayon threads in every round,
/// where glibc's allocator cost about 7 % of the time (docs/choices.md).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser)]
#[command(
    name = "host-sim",
    version,
    about = "Lockstep simulator for the Kowalczyk (2019) swarm firmware",
    after_help = EXIT_STATUS
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The exit statuses, for `--help` (also in the README and docs/outputs.md).
const EXIT_STATUS: &str = "Exit status:
  0      success
  2      usage error: a bad flag, flag combination or a request over a limit
  3      scenario error: a bad scenario file or key (the error names the key)
  4      robot failure: a robot process could not start, died or hung (--transport udp)
  5      run failure: the outputs could not be written (folder in use, disk full, ...)
  10-19  a checker found a breach (dst, and run: see docs/verification.md)
`host-sim verify DIR` exits 1 for a folder it cannot vouch for.";

#[derive(Subcommand)]
enum Command {
    /// Run one scenario; write summary.json, trace.csv and events.csv.
    Run(RunArgs),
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
    /// Check that a run folder is complete: its summary.json is there and
    /// every file it names has the size and SHA-256 it says. Exits 0 if so,
    /// 1 if not (saying why).
    Verify {
        /// The run folder (or a compare or scale folder, whose markers are
        /// compare.json and scale.json).
        dir: PathBuf,
    },
    /// The scale benchmark: the base scenario at each size (same density),
    /// with the exchange on and off, timed (no file output but the table);
    /// prints wall time per simulated second (the median over `--repeat`
    /// passes), the frames the robots heard, and the fitted slopes of both
    /// over N ≥ 1000, and writes scale.json and scale.png/svg.
    Scale {
        /// Base scenario: a grid formation, so that any size is allowed.
        #[arg(long, default_value = "scenarios/grid-10k-local.toml")]
        base: PathBuf,
        /// Swarm sizes, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "48,100,1000,3000,10000")]
        sizes: Vec<usize>,
        /// Simulated seconds per run.
        #[arg(long, default_value_t = 2.0)]
        duration_s: f64,
        /// Passes over every size and setting; each row is the median of its
        /// runs, which must all make the same swaps.
        #[arg(long, default_value_t = 1)]
        repeat: u32,
        /// Output folder (default: out/scale).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Time the simulation loop (no file output, no physical limits): median of repeated runs.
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

/// The arguments of `host-sim run`.
#[derive(clap::Args)]
struct RunArgs {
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
    /// Do not draw the figures (fig-*.png, fig-*.svg) or write viewer.html and run.mcap.
    #[arg(long)]
    no_figures: bool,
    /// Allow a trace of more than 10^8 robot-rows (about 8.5 GB).
    #[arg(long)]
    allow_large_output: bool,
    /// Where the robot agents run: in this process, or each as its own
    /// `robot` process exchanging frames over UDP on 127.0.0.1.
    #[arg(long, value_enum, default_value_t = Transport::Inproc)]
    transport: Transport,
    #[command(flatten)]
    udp: UdpArgs,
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
    // The lockstep loop runs on a worker of the pool its parallel phases use,
    // so that each phase splits from there instead of being handed to the
    // pool and waited for from outside it (two thread wake-ups a phase, a
    // dozen phases a tick).
    let result = match rayon::ThreadPoolBuilder::new().build() {
        Ok(pool) => pool.install(|| dispatch(cli.command)),
        Err(_) => dispatch(cli.command),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

/// Runs one command.
fn dispatch(command: Command) -> Result<ExitCode, Failure> {
    match command {
        Command::Run(args) => run(args),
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
        Command::Scale {
            base,
            sizes,
            duration_s,
            repeat,
            out,
        } => scale(&base, &sizes, duration_s, repeat, out),
        Command::Keygen { file } => keygen(&file),
        Command::Verify { dir } => Ok(verify(&dir)),
    }
}

/// Why a command failed; each kind has its own exit status (listed in
/// `--help`, the README and docs/outputs.md). The checkers' codes 10–17
/// (`swarm_sim::dst::Failure::exit_code`) are returned as successes' codes:
/// the run finished and wrote its outputs, and what it found is the verdict.
#[derive(Debug)]
enum Failure {
    /// A bad flag, flag combination or request over a limit (2, as clap's own).
    Usage(String),
    /// A bad scenario file or key (3).
    Scenario(String),
    /// A robot process could not start, died or stopped answering (4).
    Robot(String),
    /// The run could not write its outputs: folder in use, disk full, ... (5).
    Run(String),
}

impl Failure {
    fn exit_code(&self) -> u8 {
        match self {
            Failure::Usage(_) => 2,
            Failure::Scenario(_) => 3,
            Failure::Robot(_) => 4,
            Failure::Run(_) => 5,
        }
    }
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Failure::Usage(m) | Failure::Scenario(m) | Failure::Robot(m) | Failure::Run(m) => f.write_str(m),
        }
    }
}

impl From<swarm_sim::ScenarioError> for Failure {
    fn from(e: swarm_sim::ScenarioError) -> Self {
        Failure::Scenario(e.to_string())
    }
}

impl From<swarm_sim::outputs::OutputError> for Failure {
    fn from(e: swarm_sim::outputs::OutputError) -> Self {
        Failure::Run(e.to_string())
    }
}

impl From<swarm_udp::StartError> for Failure {
    fn from(e: swarm_udp::StartError) -> Self {
        use swarm_udp::StartError as S;
        match e {
            S::Scenario(e) => Failure::Scenario(e.to_string()),
            S::Config(_) | S::RobotBinary(_) => Failure::Usage(e.to_string()),
            S::BindWorld { .. } => Failure::Run(e.to_string()),
            _ => Failure::Robot(e.to_string()),
        }
    }
}

impl From<swarm_sim::sweep::ShardError> for Failure {
    fn from(e: swarm_sim::sweep::ShardError) -> Self {
        Failure::Usage(e.to_string())
    }
}

impl From<swarm_sim::sweep::MergeError> for Failure {
    fn from(e: swarm_sim::sweep::MergeError) -> Self {
        Failure::Usage(e.to_string())
    }
}

/// Messages from code that returns plain strings are usage errors unless a
/// caller says otherwise.
impl From<String> for Failure {
    fn from(m: String) -> Self {
        Failure::Usage(m)
    }
}

impl From<&str> for Failure {
    fn from(m: &str) -> Self {
        Failure::Usage(m.to_string())
    }
}

fn run_err(e: impl std::fmt::Display) -> Failure {
    Failure::Run(e.to_string())
}

type AnyError = Failure;

/// `host-sim verify DIR`: 0 for a folder whose marker vouches for its files.
fn verify(dir: &Path) -> ExitCode {
    let summary = swarm_sim::outputs::SUMMARY;
    // A run's summary, else a compare or scale folder's marker.
    let marker = ["compare.json", "scale.json"]
        .into_iter()
        .find(|m| !dir.join(summary).exists() && dir.join(m).exists())
        .unwrap_or(summary);
    match swarm_sim::outputs::verify(dir, marker) {
        Ok(v) => {
            let n = v["files"].as_array().map_or(0, Vec::len);
            println!("{}: complete; {marker} vouches for {n} files", dir.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("{e}");
            ExitCode::FAILURE
        }
    }
}

/// A key from the operating system's random source, never from a seed. The
/// file is created readable by its owner only (mode 0600 on Unix).
fn keygen(file: &Path) -> Result<ExitCode, AnyError> {
    use std::io::Read;
    let mut key = [0u8; 32];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut key))
        .map_err(|e| run_err(format!("cannot read /dev/urandom for a key: {e}")))?;
    let hex: String = key.iter().map(|b| format!("{b:02x}")).collect();
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create_new(true);
    #[cfg(unix)]
    std::os::unix::fs::OpenOptionsExt::mode(&mut options, 0o600);
    let mut out = options.open(file).map_err(|e| {
        let m = format!("cannot create {}: {e}", file.display());
        if e.kind() == std::io::ErrorKind::AlreadyExists {
            Failure::Usage(m)
        } else {
            Failure::Run(m)
        }
    })?;
    writeln!(out, "{hex}")
        .and_then(|()| out.sync_all())
        .map_err(|e| run_err(format!("cannot write {}: {e}", file.display())))?;
    println!(
        "wrote a new swarm key to {} (readable by its owner only)",
        file.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// The key `scenarios/simulation.key` holds: public on purpose, so it is
/// no secret to keep from other users.
const PUBLIC_SIMULATION_KEY: &str = include_str!("../../scenarios/simulation.key");

/// Warns when a scenario's key file can be read by others than its owner
/// (not for the shipped public simulation key).
fn warn_if_key_readable(s: &Scenario) {
    #[cfg(unix)]
    if let swarm_sim::scenario::KeySource::File(p) = &s.security.source {
        use std::os::unix::fs::PermissionsExt;
        let public = std::fs::read_to_string(p).is_ok_and(|k| k.trim() == PUBLIC_SIMULATION_KEY.trim());
        if let Ok(m) = std::fs::metadata(p)
            && m.permissions().mode() & 0o077 != 0
            && !public
        {
            eprintln!(
                "warning: the swarm key file {} can be read by others (mode {:o}); `chmod 600` it",
                p.display(),
                m.permissions().mode() & 0o777
            );
        }
    }
    #[cfg(not(unix))]
    let _ = s;
}

fn load(path: &Path, seed: Option<u64>) -> Result<Scenario, AnyError> {
    let mut s = Scenario::load(path)?;
    if let Some(seed) = seed {
        s.seed = seed;
    }
    Ok(s)
}

/// Robot-rows of trace a run may write without `--allow-large-output`
/// (about 85 bytes each: 10⁸ rows is about 8.5 GB).
const TRACE_ROWS_MAX: u64 = 100_000_000;

/// Trace size above which a run says how large its trace will be.
const TRACE_BYTES_ANNOUNCE: u64 = 1_000_000_000;

/// About how many bytes one trace row takes (measured on paper-sim1:
/// 8 083 951 bytes for 96 000 rows).
const TRACE_ROW_BYTES: u64 = 85;

/// The trace a run of `s` would write: rows and about how many bytes.
fn projected_trace(s: &Scenario) -> (u64, u64) {
    // One sample every `trace_every_steps` steps, from step 0, of every
    // `trace_robot_stride`-th robot from robot 0.
    let rows = s
        .steps()
        .div_ceil(s.trace_every_steps.max(1))
        .saturating_mul(s.robots.div_ceil(s.trace_robot_stride.max(1)) as u64);
    (rows, rows.saturating_mul(TRACE_ROW_BYTES))
}

fn run(args: RunArgs) -> Result<ExitCode, AnyError> {
    let RunArgs {
        scenario,
        seed,
        out,
        quiet,
        no_figures,
        allow_large_output,
        transport,
        udp,
    } = args;
    let (path, udp) = (scenario.as_path(), &udp);
    let s = load(path, seed)?;
    if transport == Transport::Inproc && udp.any() {
        return Err("the --udp-*, --robot-* and --on-robot-failure flags need --transport udp".into());
    }
    if transport == Transport::Udp && s.adversary_rate_hz > 0.0 {
        return Err(Failure::Scenario(
            "`adversary.rate_hz`: the simulated attacker runs with --transport inproc only".into(),
        ));
    }
    let (rows, bytes) = projected_trace(&s);
    if rows > TRACE_ROWS_MAX && !allow_large_output {
        return Err(Failure::Usage(format!(
            "this run would write {rows} trace rows (about {:.1} GB of trace.csv: sim.duration_s = {} s, swarm.robots = {}, every {} robot(s), a sample every {} steps); the limit is {TRACE_ROWS_MAX} rows without --allow-large-output (or trace fewer: a larger sim.trace_period_s or sim.trace_robot_stride)",
            bytes as f64 / 1e9,
            s.duration_s,
            s.robots,
            s.trace_robot_stride,
            s.trace_every_steps
        )));
    }
    if !quiet {
        warn_if_key_readable(&s);
        for w in &s.warnings {
            eprintln!("warning: {w}");
        }
        if bytes > TRACE_BYTES_ANNOUNCE {
            eprintln!(
                "note: trace.csv will be about {:.1} GB ({rows} rows)",
                bytes as f64 / 1e9
            );
        }
    }
    let mut dir = match out {
        Some(d) => RunDir::open(&d)?,
        None => RunDir::create_fresh(&PathBuf::from("out").join(format!("{}-seed{}", s.name, s.seed)))?,
    };
    match write_run(&mut dir, path, &s, quiet, no_figures, transport, udp) {
        Ok((summary, breach)) => {
            let summary_path = dir.path().join(swarm_sim::outputs::SUMMARY);
            let files: Vec<String> = dir.files().iter().map(|f| f.name.clone()).collect();
            dir.commit(&summary)?;
            if !quiet {
                print!("{}", summary.human());
                println!("  wrote {} (vouching for {})", summary_path.display(), files.join(", "));
            }
            Ok(breach.map_or(ExitCode::SUCCESS, ExitCode::from))
        }
        Err(f) => {
            let folder = dir.path().to_path_buf();
            match dir.fail(&f.to_string()) {
                Ok(record) => eprintln!("  (the run's outputs were removed; {} says why)", record.display()),
                Err(e) => eprintln!("warning: {e} (the folder {} is not to be trusted)", folder.display()),
            }
            Err(f)
        }
    }
}

/// Everything of a run but its summary.json: the files go into `dir` one by
/// one, each whole; returns the summary to commit and the exit code of the
/// first checker breach, if any.
fn write_run(
    dir: &mut RunDir,
    path: &Path,
    s: &Scenario,
    quiet: bool,
    no_figures: bool,
    transport: Transport,
    udp: &UdpArgs,
) -> Result<(Summary, Option<u8>), Failure> {
    let mut trace = dir.create("trace.csv")?;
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
    let result = world.run_with_progress(Some(&mut trace), &mut progress);
    if let Some(b) = &pb {
        b.finish_and_clear();
    }
    // The world stops with an I/O error for two reasons: the trace could not
    // be written (the error names the file), or a robot process failed.
    let result = result.map_err(|e| {
        if trace.failed() {
            Failure::Run(e.to_string())
        } else {
            Failure::Robot(e.to_string())
        }
    })?;
    let wall = start.elapsed().as_secs_f64();
    trace.finish()?;
    dir.adopt("trace.csv")?;
    let mut events = String::from("t,kind,robot,peer,old_goal,new_goal\n");
    for e in &result.exchange.swaps {
        events += &format!(
            "{:.2},swap,{},{},{},{}\n",
            e.t_s, e.robot, e.peer, e.old_goal, e.new_goal
        );
    }
    dir.write("events.csv", events.as_bytes())?;
    let mut summary = Summary::new(s, &result, wall);
    if let Some(t) = &result.transport {
        dir.write(
            "transport.json",
            (serde_json::to_string_pretty(t).map_err(run_err)? + "\n").as_bytes(),
        )?;
        if let Ok(t) = serde_json::from_value::<swarm_udp::TransportReport>(t.clone()) {
            // A robot carried dead (--on-robot-failure continue) is a result
            // to read beside the figures, not only a line on stderr.
            for f in &t.failures {
                summary.warnings.push(format!(
                    "robot {} failed at t = {:.2} s and was carried dead (motors off) to the end: {}",
                    f.robot, f.t_s, f.what
                ));
            }
            if !quiet {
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
    }
    // Figures, viewer and MCAP are all derived from the files just written.
    if !no_figures {
        let report = swarm_viz::figures::write_all(dir.path(), s).map_err(run_err)?;
        for f in &report.files {
            if let Some(name) = f.file_name().and_then(|n| n.to_str()) {
                dir.adopt(name)?;
            }
        }
        let mcap_path = dir.join("run.mcap");
        swarm_viz::mcap_export::write_mcap(dir.path(), &mcap_path).map_err(run_err)?;
        dir.adopt("run.mcap")?;
        if !quiet {
            println!("  {report}");
            println!("  wrote {} (open in Foxglove)", mcap_path.display());
        }
    }
    let breach = result.exchange.breaches.iter().map(|b| b.exit_code()).min();
    Ok((summary, breach))
}

fn bench(path: &Path, seed: Option<u64>, repeat: u32) -> Result<ExitCode, AnyError> {
    let s = load(path, seed)?;
    let mut times = Vec::new();
    for _ in 0..repeat.max(1) {
        let world = World::new(s.clone())?.without_limits();
        let start = WallClock::now();
        let r = world.run(None).map_err(|e| Failure::Robot(e.to_string()))?;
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

/// Longest `scale --duration-s`, so a typo cannot start a day-long benchmark.
const SCALE_DURATION_MAX_S: f64 = 3_600.0;

/// Most `scale --repeat` passes.
const SCALE_REPEAT_MAX: u32 = 100;

/// One timed run of the scale benchmark: the world's loop alone, and the
/// wall clock at the first progress report (every 100 steps) at or past
/// half of its steps, for its second half.
fn time_scale_run(s: &Scenario) -> Result<swarm_sim::scale::ScaleRun, AnyError> {
    let duration_s = s.duration_s;
    let world = World::new(s.clone())?.without_limits();
    let start = WallClock::now();
    let mut half: Option<(f64, WallClock)> = None;
    let mut at_half = |step: u64, steps: u64| {
        if half.is_none() && 2 * step >= steps && step < steps {
            // The simulated seconds left, and when.
            half = Some((duration_s * (steps - step) as f64 / steps as f64, WallClock::now()));
        }
    };
    let r = world
        .run_with_progress(None, &mut at_half)
        .map_err(|e| Failure::Robot(e.to_string()))?;
    let end = WallClock::now();
    Ok(swarm_sim::scale::ScaleRun {
        wall_s: (end - start).as_secs_f64(),
        swaps: r.exchange.swaps.len() as u64,
        heard: r.net.frames_delivered,
        late: half.map(|(left_s, t)| ((end - t).as_secs_f64(), left_s)),
    })
}

fn scale(
    base: &Path,
    sizes: &[usize],
    duration_s: f64,
    repeat: u32,
    out: Option<PathBuf>,
) -> Result<ExitCode, AnyError> {
    use swarm_sim::scale::{ScaleRow, ScaleRun, fitted_slope, fitted_slope_of, mean_first_goal_m, scenario_at};
    if !(duration_s.is_finite() && duration_s > 0.0 && duration_s <= SCALE_DURATION_MAX_S) {
        return Err(
            format!("--duration-s must be above 0 and at most {SCALE_DURATION_MAX_S}, got {duration_s}").into(),
        );
    }
    if sizes.is_empty() || sizes.contains(&0) {
        return Err("--sizes must list swarm sizes of at least 1".into());
    }
    if !(1..=SCALE_REPEAT_MAX).contains(&repeat) {
        return Err(format!("--repeat must be from 1 to {SCALE_REPEAT_MAX}, got {repeat}").into());
    }
    let text = std::fs::read_to_string(base).map_err(|e| format!("cannot read {}: {e}", base.display()))?;
    let name = base
        .file_stem()
        .map_or("scale".into(), |s| s.to_string_lossy().into_owned());
    // Every scenario is checked before the first run.
    let mut plan = Vec::new();
    for &n in sizes {
        for exchange in [false, true] {
            plan.push(scenario_at(&name, &text, base.parent(), n, exchange, duration_s)?);
        }
    }
    let dir = out.unwrap_or_else(|| PathBuf::from("out").join("scale"));
    let mut dir = RunDir::open_with_marker(&dir, "scale.json")?;
    // One pass over every size, then the next: a slow minute on a shared
    // machine then slows one run of each size, which the median leaves out.
    let mut runs: Vec<Vec<ScaleRun>> = vec![Vec::new(); plan.len()];
    for pass in 1..=repeat {
        for (s, cell) in plan.iter().zip(runs.iter_mut()) {
            let run = time_scale_run(s)?;
            if repeat > 1 {
                eprintln!(
                    "pass {pass}/{repeat}: {} robots, exchange {}: {:.4} wall s per simulated s",
                    s.robots,
                    if s.exchange.enabled { "on" } else { "off" },
                    run.wall_s / duration_s
                );
            }
            cell.push(run);
        }
    }
    println!(
        "| robots | exchange | wall s per simulated s | real-time factor | second half: wall s per simulated s | runs: fastest-slowest wall s per simulated s | swaps | frames heard per robot per simulated s | mean distance to first goal, m |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let mut rows = Vec::new();
    for (s, cell) in plan.iter().zip(&runs) {
        let mut row = ScaleRow::of_runs(s.robots, s.exchange.enabled, duration_s, cell).map_err(|e| {
            Failure::Robot(format!(
                "{} robots, exchange {}: {e}",
                s.robots,
                if s.exchange.enabled { "on" } else { "off" }
            ))
        })?;
        let first_goal_m = mean_first_goal_m(s)?;
        row.first_goal_m = Some(first_goal_m);
        let (fastest, slowest) = row.spread_per_simulated_s();
        println!(
            "| {} | {} | {:.4} | {:.2}x | {} | {}: {fastest:.4}-{slowest:.4} | {} | {:.1} | {first_goal_m:.1} |",
            row.robots,
            if row.exchange { "on" } else { "off" },
            row.wall_per_simulated_s(),
            row.real_time_factor(),
            row.late_wall_per_simulated_s()
                .map_or("-".into(), |w| format!("{w:.4}")),
            row.runs_wall_s.len(),
            row.swaps,
            row.heard_per_robot_s()
        );
        rows.push(row);
    }
    let big = |exchange: bool| -> Vec<&ScaleRow> {
        rows.iter()
            .filter(|r| r.exchange == exchange && r.robots >= 1000)
            .collect()
    };
    let (on, off) = (fitted_slope(&big(true)), fitted_slope(&big(false)));
    let heard_on = fitted_slope_of(&big(true), ScaleRow::heard_per_simulated_s);
    let show = |s: Option<f64>| {
        s.map_or("- (fewer than two sizes of at least 1000)".into(), |s| {
            format!("{s:.2}")
        })
    };
    println!(
        "\nfitted slope of wall time against N over N >= 1000: exchange on {}, off {}",
        show(on),
        show(off)
    );
    println!(
        "fitted slope of frames heard per simulated s against N over N >= 1000, exchange on: {} (the robots' reception work, docs/outputs.md)",
        show(heard_on)
    );
    let chart = swarm_viz::figures::scale_chart::write(dir.path(), &rows).map_err(run_err)?;
    for f in &chart {
        if let Some(name) = f.file_name().and_then(|n| n.to_str()) {
            dir.adopt(name)?;
        }
    }
    let folder = dir.path().to_path_buf();
    let body = serde_json::json!({
        "base": base.display().to_string(),
        "duration_s": duration_s,
        "repeat": repeat,
        "rows": rows,
        "slope_exchange_on": on,
        "slope_exchange_off": off,
        "slope_heard_exchange_on": heard_on,
    });
    dir.commit(&body)?;
    println!(
        "wrote {} and scale.png/svg beside it",
        folder.join("scale.json").display()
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

/// Seeds one `sweep`, `compare` or `dst` may run: each seed's report is kept
/// in memory (about a kilobyte), so this bounds the memory at about 1 GB.
const SEEDS_MAX: u64 = 1_000_000;

fn check_seeds(seeds: u64) -> Result<(), Failure> {
    if seeds == 0 {
        return Err("--seeds must be at least 1".into());
    }
    if seeds > SEEDS_MAX {
        return Err(format!("--seeds {seeds} is over the limit of {SEEDS_MAX} (split it with --shard K/N)").into());
    }
    Ok(())
}

/// The version and source build id, as sweep results record it.
fn build_version() -> String {
    format!("{} build {:016x}", env!("CARGO_PKG_VERSION"), swarm_udp::build_id())
}

fn sweep(
    path: &Path,
    seeds: u64,
    out: Option<PathBuf>,
    shard: Option<String>,
    quiet: bool,
) -> Result<ExitCode, AnyError> {
    check_seeds(seeds)?;
    let s = load(path, None)?;
    if !quiet {
        warn_if_key_readable(&s);
    }
    let (seed_list, file, shard) = match &shard {
        None => ((1..=seeds).collect::<Vec<u64>>(), "sweep.json".to_string(), None),
        Some(text) => {
            let (k, n) = swarm_sim::sweep::parse_shard(text)?;
            (
                swarm_sim::sweep::shard_seeds(seeds, k, n),
                format!("sweep-shard-{k}-of-{n}.json"),
                Some([k, n]),
            )
        }
    };
    if seed_list.is_empty() {
        return Err("this shard has no seeds (--shard K/N with N larger than --seeds)".into());
    }
    let bytes = fs::read(path).map_err(|e| Failure::Scenario(format!("cannot read {}: {e}", path.display())))?;
    let pb = progress_bar(seed_list.len() as u64, quiet, &s.name);
    let mut r = swarm_sim::sweep::sweep_with_progress(&s, &seed_list, threads(), &|| pb.inc(1))?;
    pb.finish_and_clear();
    r.origin = Some(swarm_sim::sweep::Origin {
        scenario_sha256: swarm_sim::outputs::sha256_hex(&bytes),
        robots: s.robots,
        exchange: s.exchange.enabled,
        version: build_version(),
        seed_count: seeds,
        shard,
    });
    print!("{}", swarm_sim::sweep::table(&r));
    if let Some(dir) = out {
        // Shards of one sweep share a folder: each file is written whole, but
        // the folder is not locked or cleaned.
        fs::create_dir_all(&dir).map_err(|e| run_err(format!("cannot create {}: {e}", dir.display())))?;
        let p = dir.join(file);
        let body = serde_json::to_string_pretty(&r).map_err(run_err)? + "\n";
        swarm_sim::outputs::write_atomic(&p, body.as_bytes())?;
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
        parts.push((f.display().to_string(), part));
    }
    let r = swarm_sim::sweep::merge(parts)?;
    print!("{}", swarm_sim::sweep::table(&r));
    if let Some(dir) = out {
        fs::create_dir_all(&dir).map_err(|e| run_err(format!("cannot create {}: {e}", dir.display())))?;
        let p = dir.join("sweep.json");
        let body = serde_json::to_string_pretty(&r).map_err(run_err)? + "\n";
        swarm_sim::outputs::write_atomic(&p, body.as_bytes())?;
        println!("  wrote {}", p.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn compare(seeds: u64, out: Option<PathBuf>, scenarios: &Path) -> Result<ExitCode, AnyError> {
    check_seeds(seeds)?;
    let dir = out.unwrap_or_else(|| PathBuf::from("out").join("compare"));
    // Locked and cleaned before the work, so a second compare into the same
    // folder fails at once rather than after the runs.
    let mut dir = RunDir::open_with_marker(&dir, "compare.json")?;
    let pb = progress_bar(
        (3 + (swarm_sim::compare::BEYOND.len() + swarm_sim::compare::CHANNEL.len()) as u64) * seeds,
        false,
        "compare",
    );
    let c = match swarm_sim::compare::compare_with_progress(scenarios, seeds, threads(), &|| pb.inc(1)) {
        Ok(c) => c,
        Err(e) => {
            let _ = dir.fail(&e.to_string());
            return Err(e.into());
        }
    };
    pb.finish_and_clear();
    let md = c.markdown();
    print!("{md}");
    dir.write("compare.md", md.as_bytes())?;
    let chart = swarm_viz::figures::compare_chart::write(dir.path(), &c).map_err(run_err)?;
    for f in &chart {
        if let Some(name) = f.file_name().and_then(|n| n.to_str()) {
            dir.adopt(name)?;
        }
    }
    let folder = dir.path().to_path_buf();
    // compare.json last: it is the folder's commit marker and names the rest.
    dir.commit(&c)?;
    println!(
        "\nwrote {} and {}",
        folder.join("compare.md").display(),
        folder.join("compare.json").display()
    );
    Ok(ExitCode::SUCCESS)
}

/// Longest `dst --duration-s`: one simulated day per seed.
const DST_DURATION_MAX_S: f64 = 86_400.0;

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
    if !duration_s.is_finite() || !(1.0..=DST_DURATION_MAX_S).contains(&duration_s) {
        return Err(format!("--duration-s must be from 1 to {DST_DURATION_MAX_S} s, got {duration_s}").into());
    }
    if one.is_none() {
        check_seeds(seeds)?;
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
        fs::create_dir_all(&dir).map_err(|e| run_err(format!("cannot create {}: {e}", dir.display())))?;
        let p = dir.join("dst.json");
        let body = serde_json::json!({ "totals": totals, "seeds": reports });
        let text = serde_json::to_string_pretty(&body).map_err(run_err)? + "\n";
        swarm_sim::outputs::write_atomic(&p, text.as_bytes())?;
    }
    print!("{}", totals.progress_table());
    let slow = totals.progress_failures();
    for msg in &slow {
        eprintln!("dst PROGRESS FAILED: {msg}");
        eprintln!(
            "  reproduce: host-sim dst --seeds {seeds} --duration-s {duration_s} --scenario {}",
            path.display()
        );
    }
    println!("{} ({:.1} s wall)", totals.line(), started.elapsed().as_secs_f64());
    let progress = (!slow.is_empty()).then_some(swarm_sim::dst::Failure::Progress);
    let worst = reports
        .iter()
        .flat_map(|r| r.failures.iter().map(|(f, _)| *f))
        .chain(progress)
        .min();
    Ok(worst.map_or(ExitCode::SUCCESS, |f| ExitCode::from(f.exit_code())))
}
