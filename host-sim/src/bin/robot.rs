//! `robot`: one robot agent as its own OS process, talking UDP on 127.0.0.1.
//!
//! `host-sim run <scenario> --transport udp` starts one of these per robot;
//! it is not meant to be started by hand. It runs the real firmware agent and
//! its own flash (`swarm_udp::robot`), exchanges postcard frames with its
//! peers over its own socket, and does each phase of a tick when the world
//! says so. It exits when the world says Shutdown, on its own after the
//! world has been silent for `--idle-exit-ms`, and at once when the world's
//! process dies (`--parent-pid`).

use clap::Parser;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;
use swarm_udp::robot::{RobotArgs, run};

#[derive(Parser)]
#[command(name = "robot", version, about = "One robot agent of a host-sim --transport udp run")]
struct Cli {
    /// Robot id.
    #[arg(long)]
    id: u16,
    /// The world's UDP address, e.g. 127.0.0.1:40000.
    #[arg(long)]
    world: SocketAddr,
    /// Own UDP port on 127.0.0.1 (0: the OS picks).
    #[arg(long, default_value_t = 0)]
    port: u16,
    /// Scenario file (the one the world runs).
    #[arg(long)]
    scenario: PathBuf,
    /// Override swarm.seed, as the world did.
    #[arg(long)]
    seed: Option<u64>,
    /// Exit when the world has said nothing for this long.
    #[arg(long, default_value_t = 30_000)]
    idle_exit_ms: u64,
    /// The world's process id: die with it (PR_SET_PDEATHSIG on Linux), and
    /// exit when standard input reaches its end (the world holds the pipe).
    #[arg(long)]
    parent_pid: Option<u32>,
}

/// Exit status of a robot whose world is gone.
const ORPHANED: i32 = 4;

/// Ties this process's life to the world's (`--parent-pid`).
fn die_with_parent(parent: u32) {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: prctl(PR_SET_PDEATHSIG) takes plain integers and touches
        // no memory of ours.
        let rc = unsafe { libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL as libc::c_ulong, 0, 0, 0) };
        // The world may have died before the prctl took effect: then this
        // process was re-parented already and no signal will come.
        if rc != 0 || std::os::unix::process::parent_id() != parent {
            std::process::exit(ORPHANED);
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = parent;
    // The backstop everywhere: the world's end of the stdin pipe closes when
    // the world dies, whatever kills it.
    std::thread::spawn(|| {
        use std::io::Read;
        let mut sink = [0u8; 64];
        let mut stdin = std::io::stdin();
        while matches!(stdin.read(&mut sink), Ok(n) if n > 0) {}
        std::process::exit(ORPHANED);
    });
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Some(parent) = cli.parent_pid {
        die_with_parent(parent);
    }
    let args = RobotArgs {
        id: cli.id,
        world: cli.world,
        port: cli.port,
        scenario: cli.scenario,
        seed: cli.seed,
        idle_exit: Duration::from_millis(cli.idle_exit_ms),
    };
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("robot {}: {e}", args.id);
            ExitCode::from(3)
        }
    }
}
