//! The command line, run as a user would.

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_host-sim"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("host-sim-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn write_scenario(dir: &std::path::Path, text: &str) -> PathBuf {
    let p = dir.join("s.toml");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn run_writes_summary_and_trace() {
    let dir = scratch("ok");
    let sc = write_scenario(&dir, "[swarm]\nrobots = 4\n[sim]\nduration_s = 2.0\n");
    let out = dir.join("out");
    let o = bin()
        .args([
            "run",
            sc.to_str().unwrap(),
            "--seed",
            "7",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("collisions"), "{stdout}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "robots",
        "seed",
        "sim_time_s",
        "steps",
        "wall_time_s",
        "converged",
        "convergence_time_s",
        "coarse_convergence_time_s",
        "last_freeze_end_s",
        "min_pair_distance_m",
        "collisions",
        "goal_swaps",
        "max_wheel_speed_radps",
    ] {
        assert!(summary.get(key).is_some(), "summary.json lacks {key}");
    }
    assert_eq!(summary["seed"], 7);
    assert_eq!(summary["robots"], 4);
    assert_eq!(summary["steps"], 200);
    let trace = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    let mut lines = trace.lines();
    assert_eq!(
        lines.next(),
        Some("t,id,x,y,theta,x_d,y_d,v,omega,omega_r,omega_l,freeze")
    );
    // 2 s at one sample per 0.1 s, 4 robots.
    assert_eq!(lines.count(), 20 * 4);
}

#[test]
fn quiet_prints_nothing() {
    let dir = scratch("quiet");
    let sc = write_scenario(&dir, "[swarm]\nrobots = 2\n[sim]\nduration_s = 0.5\n");
    let o = bin()
        .args([
            "run",
            sc.to_str().unwrap(),
            "--quiet",
            "--out",
            dir.join("o").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success());
    assert!(o.stdout.is_empty() && o.stderr.is_empty());
}

#[test]
fn bad_scenario_names_the_key_and_exits_2() {
    let dir = scratch("bad");
    for (text, key) in [
        ("[control]\nk1 = -1.0\n", "control.k1"),
        ("[control]\nbogus = 1\n", "bogus"),
        ("[swarm]\nrobots = 0\n", "swarm.robots"),
        ("[control]\navoidance_radius_m = 0.1\n", "control.avoidance_radius_m"),
    ] {
        let sc = write_scenario(&dir, text);
        let o = bin()
            .args(["run", sc.to_str().unwrap(), "--out", dir.join("o").to_str().unwrap()])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{text}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(key), "{text}: {err}");
    }
}

#[test]
fn missing_file_and_bad_flag_are_clear_errors() {
    let o = bin().args(["run", "/nonexistent/x.toml"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent/x.toml"));
    let o = bin().args(["run", "x.toml", "--seed", "minus-one"]).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--seed"));
}

#[test]
fn sharded_sweep_merges_to_the_single_machine_table() {
    let dir = scratch("shard");
    let sc = write_scenario(&dir, "[swarm]\nrobots = 4\n[sim]\nduration_s = 2.0\n");
    let table = |o: std::process::Output| {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .filter(|l| !l.contains("wrote"))
            .collect::<Vec<_>>()
            .join("\n")
    };
    let whole = table(
        bin()
            .args(["sweep", sc.to_str().unwrap(), "--seeds", "5", "--quiet"])
            .output()
            .unwrap(),
    );
    let out = dir.join("shards");
    for k in ["1/2", "2/2"] {
        let o = bin()
            .args([
                "sweep",
                sc.to_str().unwrap(),
                "--seeds",
                "5",
                "--shard",
                k,
                "--quiet",
                "--out",
                out.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        assert!(o.status.success());
    }
    let merged = table(
        bin()
            .args([
                "merge",
                out.join("sweep-shard-1-of-2.json").to_str().unwrap(),
                out.join("sweep-shard-2-of-2.json").to_str().unwrap(),
            ])
            .output()
            .unwrap(),
    );
    assert_eq!(whole, merged);
    assert!(whole.contains("over 5 seeds"), "{whole}");
    let o = bin()
        .args(["sweep", sc.to_str().unwrap(), "--shard", "3/2"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--shard"));
}
