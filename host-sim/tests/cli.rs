//! The command line, run as a user would.

mod support;

use std::path::{Path, PathBuf};
use std::process::Command;
use support::{bin, run};

fn scratch(name: &str) -> PathBuf {
    support::scratch("cli", name)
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
    let o = run(&sc, &["--seed", "7"], &out).output().unwrap();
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
fn run_traces_every_kth_robot_and_draws_from_that_trace() {
    // 10 robots, every 4th traced: ids 0, 4, 8 in every frame; the figures,
    // the viewer and the MCAP file are made from that trace.
    let dir = scratch("stride");
    let sc = write_scenario(
        &dir,
        "[swarm]\nrobots = 10\n[sim]\nduration_s = 1.0\ntrace_robot_stride = 4\n",
    );
    let out = dir.join("out");
    let o = bin()
        .args(["run", sc.to_str().unwrap(), "--quiet", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let trace = swarm_sim::trace::Trace::load(&out.join("trace.csv")).unwrap();
    assert_eq!(trace.ids, vec![0, 4, 8]);
    assert_eq!((trace.robots, trace.frames()), (3, 10));
    for name in ["viewer.html", "run.mcap", "fig-a-paths.png"] {
        assert!(out.join(name).is_file(), "{name} missing");
    }
    let mcap = std::fs::read(out.join("run.mcap")).unwrap();
    assert!(mcap.windows(14).any(|w| w == b"/robot_08/pose"));
    assert!(!mcap.windows(14).any(|w| w == b"/robot_01/pose"));
}

#[test]
fn quiet_prints_nothing() {
    let dir = scratch("quiet");
    let sc = write_scenario(&dir, "[swarm]\nrobots = 2\n[sim]\nduration_s = 0.5\n");
    let o = run(&sc, &["--quiet"], &dir.join("o")).output().unwrap();
    assert!(o.status.success());
    assert!(o.stdout.is_empty() && o.stderr.is_empty());
}

#[test]
fn bad_scenario_names_the_key_and_exits_3() {
    let dir = scratch("bad");
    for (text, key) in [
        ("[control]\nk1 = -1.0\n", "control.k1"),
        ("[control]\nbogus = 1\n", "bogus"),
        ("[swarm]\nrobots = 0\n", "swarm.robots"),
        ("[control]\navoidance_radius_m = 0.1\n", "control.avoidance_radius_m"),
    ] {
        let sc = write_scenario(&dir, text);
        let o = run(&sc, &[], &dir.join("o")).output().unwrap();
        assert_eq!(o.status.code(), Some(3), "{text}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(key), "{text}: {err}");
        // Refused before any folder is made.
        assert!(!dir.join("o").exists(), "{text}");
    }
}

#[test]
fn missing_file_and_bad_flag_are_clear_errors() {
    let o = bin().args(["run", "/nonexistent/x.toml"]).output().unwrap();
    assert_eq!(o.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent/x.toml"));
    let o = bin().args(["run", "x.toml", "--seed", "minus-one"]).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--seed"));
}

#[test]
fn sharded_sweep_merges_to_the_single_machine_table() {
    let dir = scratch("shard");
    let sc = write_scenario(&dir, "[swarm]\nrobots = 4\n[sim]\nduration_s = 2.0\n");
    let table = |o: std::process::Output| table_of(&o);
    let whole = table(sweep(&sc, "5", &[]).output().unwrap());
    let out = dir.join("shards");
    for k in ["1/2", "2/2"] {
        let o = sweep(&sc, "5", &["--shard", k, "--out", out.to_str().unwrap()])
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

/// `host-sim sweep <scenario> --seeds <seeds> --quiet <flags…>`, ready to be run.
fn sweep(sc: &Path, seeds: &str, flags: &[&str]) -> Command {
    let mut c = bin();
    c.arg("sweep").arg(sc).args(["--seeds", seeds, "--quiet"]).args(flags);
    c
}

fn run_args(sc: &Path, seed: &str, out: &Path, extra: &[&str]) -> Command {
    let mut c = run(sc, &["--quiet", "--seed", seed], out);
    c.args(extra);
    c
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    v.sort();
    v
}

/// The files summary.json vouches for, with their digests.
fn vouched(dir: &Path) -> serde_json::Value {
    swarm_sim::outputs::verify(dir, "summary.json").unwrap()["files"].clone()
}

#[test]
fn summary_vouches_for_every_file_with_size_and_sha256() {
    let dir = scratch("vouch");
    let sc = write_scenario(&dir, "[swarm]\nrobots = 4\n[sim]\nduration_s = 2.0\n");
    let out = dir.join("o");
    assert!(run_args(&sc, "3", &out, &[]).status().unwrap().success());
    let files = vouched(&out);
    let listed: Vec<&str> = files
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["name"].as_str().unwrap())
        .collect();
    // Everything in the folder but the marker and the lock is vouched for.
    let mut on_disk = names(&out);
    on_disk.retain(|n| n != "summary.json" && n != ".host-sim.lock");
    assert_eq!(listed, on_disk);
    assert!(listed.contains(&"run.mcap") && listed.contains(&"viewer.html") && listed.contains(&"trace.csv"));
    // A second run of the seed writes the same bytes (the wall time aside).
    let again = dir.join("again");
    assert!(run_args(&sc, "3", &again, &[]).status().unwrap().success());
    assert_eq!(vouched(&again), files);
}

#[test]
fn rerun_removes_stale_outputs_but_not_the_users_files() {
    let dir = scratch("rerun");
    let sc = write_scenario(&dir, "[swarm]\nrobots = 4\n[sim]\nduration_s = 2.0\n");
    let out = dir.join("o");
    assert!(run_args(&sc, "1", &out, &[]).status().unwrap().success());
    assert!(out.join("viewer.html").exists() && out.join("run.mcap").exists());
    std::fs::write(out.join("my-notes.txt"), "mine").unwrap();
    assert!(run_args(&sc, "2", &out, &["--no-figures"]).status().unwrap().success());
    assert_eq!(
        names(&out),
        [
            ".host-sim.lock",
            "events.csv",
            "my-notes.txt",
            "summary.json",
            "trace.csv"
        ]
    );
    assert_eq!(swarm_sim::outputs::verify(&out, "summary.json").unwrap()["seed"], 2);
}

#[test]
fn run_into_a_locked_folder_fails_at_once_naming_the_holder() {
    let dir = scratch("locked");
    let sc = write_scenario(&dir, "[swarm]\nrobots = 4\n[sim]\nduration_s = 2.0\n");
    let out = dir.join("o");
    // This test process holds the folder as a run would.
    let held = swarm_sim::outputs::RunDir::open(&out).unwrap();
    let o = run_args(&sc, "1", &out, &[]).output().unwrap();
    assert_eq!(o.status.code(), Some(5));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("is in use by another run") && err.contains(&format!("pid {}", std::process::id())),
        "{err}"
    );
    // The holder's folder is untouched by the refused run.
    assert_eq!(names(&out), [".host-sim.lock", "INCOMPLETE.json"]);
    drop(held);
    assert!(run_args(&sc, "1", &out, &[]).status().unwrap().success());
}

#[test]
fn parallel_runs_into_one_folder_never_mix() {
    let dir = scratch("parallel");
    let sc = write_scenario(&dir, "[swarm]\nrobots = 8\n[sim]\nduration_s = 60.0\n");
    let out = dir.join("o");
    let flags = ["--no-figures"];
    let a = run_args(&sc, "1", &out, &flags)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let b = run_args(&sc, "2", &out, &flags).output().unwrap();
    let a = a.wait_with_output().unwrap();
    let codes = (a.status.code(), b.status.code());
    // Either one was refused because the other held the folder, or they did
    // not overlap; never both writing at once.
    assert!(
        matches!(codes, (Some(0), Some(0)) | (Some(0), Some(5)) | (Some(5), Some(0))),
        "{codes:?}: {} {}",
        String::from_utf8_lossy(&a.stderr),
        String::from_utf8_lossy(&b.stderr)
    );
    let seed = swarm_sim::outputs::verify(&out, "summary.json").unwrap()["seed"]
        .as_u64()
        .unwrap();
    // Whatever won, the folder is exactly that seed's run.
    let alone = dir.join(format!("alone-{seed}"));
    assert!(
        run_args(&sc, &seed.to_string(), &alone, &flags)
            .status()
            .unwrap()
            .success()
    );
    assert_eq!(vouched(&out), vouched(&alone));
}

#[test]
fn parallel_runs_without_out_pick_distinct_folders() {
    let dir = scratch("default-out");
    let sc = write_scenario(&dir, "[swarm]\nrobots = 4\n[sim]\nduration_s = 2.0\n");
    let spawn = || {
        bin()
            .current_dir(&dir)
            .args(["run", sc.to_str().unwrap(), "--quiet", "--seed", "1", "--no-figures"])
            .spawn()
            .unwrap()
    };
    let kids: Vec<_> = (0..4).map(|_| spawn()).collect();
    for k in kids {
        assert!(k.wait_with_output().unwrap().status.success());
    }
    let got = names(&dir.join("out"));
    assert_eq!(got, ["s-seed1", "s-seed1-2", "s-seed1-3", "s-seed1-4"]);
    for d in got {
        swarm_sim::outputs::verify(&dir.join("out").join(d), "summary.json").unwrap();
    }
}

#[test]
fn run_killed_mid_way_leaves_no_plausible_mix() {
    let dir = scratch("killed");
    let quick = write_scenario(&dir, "[swarm]\nrobots = 4\n[sim]\nduration_s = 2.0\n");
    let out = dir.join("o");
    assert!(run_args(&quick, "1", &out, &[]).status().unwrap().success());
    // A long run into the same folder, killed once it is writing its trace.
    let long = dir.join("long.toml");
    std::fs::write(&long, "[swarm]\nrobots = 48\n[sim]\nduration_s = 5000.0\n").unwrap();
    let mut child = run_args(&long, "2", &out, &[]).spawn().unwrap();
    let partial = out.join(".trace.csv.partial");
    while !std::fs::metadata(&partial).is_ok_and(|m| m.len() > 0) {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the long run ended before it was killed"
        );
        std::thread::yield_now();
    }
    child.kill().unwrap();
    child.wait().unwrap();
    // Nothing of seed 1 is left to be taken for seed 2's, and no summary.
    let left = names(&out);
    assert_eq!(
        left,
        [".host-sim.lock", ".trace.csv.partial", "INCOMPLETE.json"],
        "{left:?}"
    );
    let e = swarm_sim::outputs::verify(&out, "summary.json")
        .unwrap_err()
        .to_string();
    assert!(e.contains("was killed"), "{e}");
    // The next run cleans up after it.
    assert!(
        run_args(&quick, "3", &out, &["--no-figures"])
            .status()
            .unwrap()
            .success()
    );
    assert_eq!(
        names(&out),
        [".host-sim.lock", "events.csv", "summary.json", "trace.csv"]
    );
}

#[test]
fn requests_over_a_limit_are_usage_errors_naming_the_flag_or_key() {
    let dir = scratch("limits");
    let sc = write_scenario(&dir, "[swarm]\nrobots = 4\n[sim]\nduration_s = 2.0\n");
    let sc = sc.to_str().unwrap();
    let long = dir.join("long.toml");
    std::fs::write(&long, "[sim]\nduration_s = 1e6\n").unwrap();
    let out = dir.join("o");
    let cases: [(Vec<&str>, &str); 5] = [
        (
            vec!["sweep", sc, "--seeds", "18446744073709551615"],
            "--seeds 18446744073709551615 is over the limit",
        ),
        (
            vec!["dst", "--seeds", "1000000000000"],
            "--seeds 1000000000000 is over the limit",
        ),
        (
            vec!["dst", "--seeds", "2", "--duration-s", "1e9"],
            "--duration-s must be from 1 to",
        ),
        (vec!["compare", "--seeds", "0"], "--seeds must be at least 1"),
        (
            vec!["run", long.to_str().unwrap(), "--out", out.to_str().unwrap()],
            "sim.duration_s = 1000000 s",
        ),
    ];
    for (args, message) in cases {
        let o = bin().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(message) && !err.contains("panicked"), "{args:?}: {err}");
    }
    assert!(!out.exists(), "refused before any folder is made");
}

#[test]
fn help_lists_the_exit_statuses() {
    let o = bin().arg("--help").output().unwrap();
    let help = String::from_utf8_lossy(&o.stdout);
    for line in [
        "2      usage error",
        "3      scenario error",
        "4      robot failure",
        "5      run failure",
        "10-19",
    ] {
        assert!(help.contains(line), "{help}");
    }
}

#[cfg(unix)]
#[test]
fn keygen_writes_a_key_only_its_owner_can_read() {
    use std::os::unix::fs::PermissionsExt;
    let dir = scratch("keygen");
    let key = dir.join("swarm.key");
    let o = bin().args(["keygen", key.to_str().unwrap()]).output().unwrap();
    assert!(o.status.success());
    assert_eq!(std::fs::metadata(&key).unwrap().permissions().mode() & 0o777, 0o600);
    // Refuses to overwrite it.
    let o = bin().args(["keygen", key.to_str().unwrap()]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    // A scenario naming a key file others can read gets a warning.
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o644)).unwrap();
    let sc = write_scenario(
        &dir,
        "[swarm]\nrobots = 2\n[sim]\nduration_s = 0.5\n[security]\nkey_file = \"swarm.key\"\n",
    );
    let o = run(&sc, &["--no-figures"], &dir.join("o")).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("can be read by others (mode 644)"));
}

/// The table lines of a sweep or merge (without the `wrote` line).
fn table_of(o: &std::process::Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter(|l| !l.contains("wrote"))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn cluster_recipe_shards_as_separate_processes_merge_to_the_single_machine_table() {
    let dir = scratch("cluster");
    let sc = write_scenario(&dir, "[swarm]\nrobots = 4\n[sim]\nduration_s = 2.0\n");
    let recipe = Path::new(env!("CARGO_MANIFEST_DIR")).join("cluster");
    let out = dir.join("shards");
    let whole = table_of(&sweep(&sc, "7", &[]).output().unwrap());
    // The job array's three tasks, at once, as Slurm would start them.
    let tasks: Vec<_> = (1..=3)
        .map(|k| {
            Command::new("bash")
                .arg(recipe.join("sweep-array.sh"))
                .args([sc.to_str().unwrap(), "7", out.to_str().unwrap()])
                .env("SLURM_ARRAY_TASK_ID", k.to_string())
                .env("SLURM_ARRAY_TASK_COUNT", "3")
                .env("HOST_SIM", env!("CARGO_BIN_EXE_host-sim"))
                .stdout(std::process::Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    for t in tasks {
        assert!(t.wait_with_output().unwrap().status.success());
    }
    let merge = || {
        Command::new("bash")
            .arg(recipe.join("merge.sh"))
            .args([out.to_str().unwrap(), "3"])
            .env("HOST_SIM", env!("CARGO_BIN_EXE_host-sim"))
            .output()
            .unwrap()
    };
    assert_eq!(table_of(&merge()), whole);
    assert!(out.join("merged").join("sweep.json").exists());
    // With a task's shard lost, the merge step fails and names it.
    std::fs::remove_file(out.join("sweep-shard-2-of-3.json")).unwrap();
    let o = merge();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("shard 2/3 missing"));
}

#[test]
fn merge_refuses_shards_of_different_swarms_with_the_same_file_name() {
    let dir = scratch("bad-merge");
    let (a, b) = (dir.join("a"), dir.join("b"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    // Both files are named short.toml: 48 robots exchanging, 8 without.
    let big = write_scenario(
        &a,
        "[swarm]\nrobots = 48\n[exchange]\nenabled = true\n[sim]\nduration_s = 0.5\n",
    );
    let small = write_scenario(&b, "[swarm]\nrobots = 8\n[sim]\nduration_s = 0.5\n");
    let shard = |sc: &Path, k: &str, out: &Path| {
        let short = sc.with_file_name("short.toml");
        std::fs::rename(sc, &short).ok();
        let o = sweep(&short, "2", &["--shard", k, "--out"]).arg(out).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    shard(&big, "1/2", &a);
    shard(&small, "2/2", &b);
    let o = bin()
        .arg("merge")
        .arg(a.join("sweep-shard-1-of-2.json"))
        .arg(b.join("sweep-shard-2-of-2.json"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("sweep-shard-2-of-2.json") && err.contains("scenario file's content"),
        "{err}"
    );
    // One shard of two: refused, naming the missing one.
    let o = bin()
        .arg("merge")
        .arg(a.join("sweep-shard-1-of-2.json"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("shard 2/2 missing"));
}

#[test]
fn scale_times_each_size_both_ways_and_fits_the_slope() {
    let dir = scratch("scale");
    let base = dir.join("grid.toml");
    let text = "[swarm]\nrobots = 16\nformation = \"grid\"\nstart_half_width_m = 4.0\nstart_min_separation_m = 0.6\n[exchange]\nenabled = true\nrange_m = 10.0\n[security]\nkey_file = \"k.key\"\n";
    std::fs::write(&base, text).unwrap();
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/simulation.key"),
        dir.join("k.key"),
    )
    .unwrap();
    let out = dir.join("o");
    let args = [
        "--sizes",
        "1000,1200",
        "--duration-s",
        "0.05",
        "--out",
        out.to_str().unwrap(),
    ];
    let r = bin().arg("scale").arg("--base").arg(&base).args(args).output().unwrap();
    let stdout = String::from_utf8_lossy(&r.stdout);
    assert!(r.status.success(), "{stdout}{}", String::from_utf8_lossy(&r.stderr));
    // A row per size and setting, and a slope for each setting.
    for row in ["| 1000 | off |", "| 1000 | on |", "| 1200 | off |", "| 1200 | on |"] {
        assert!(stdout.contains(row), "no `{row}` in {stdout}");
    }
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("scale.json")).unwrap()).unwrap();
    assert_eq!(json["rows"].as_array().map(Vec::len), Some(4));
    assert!(
        json["slope_exchange_on"].is_f64() && json["slope_exchange_off"].is_f64(),
        "{json}"
    );
    // The radio's work: none without the exchange, frames heard with it,
    // and its slope beside the wall time's.
    for row in json["rows"].as_array().unwrap() {
        let heard = row["heard"].as_u64().unwrap();
        assert_eq!(heard > 0, row["exchange"].as_bool().unwrap(), "{row}");
    }
    assert!(json["slope_heard_exchange_on"].is_f64(), "{json}");
    // How far the goals start from their robots: in metres, in every row.
    assert!(stdout.contains("mean distance to first goal, m"), "{stdout}");
    for row in json["rows"].as_array().unwrap() {
        assert!(row["first_goal_m"].as_f64().is_some_and(|d| d > 1.0), "{row}");
    }
    assert!(
        stdout.contains("fitted slope of frames heard per simulated s"),
        "{stdout}"
    );
    assert!(json["rows"][0]["wall_s"].as_f64().is_some_and(|w| w > 0.0));
    // Five steps have no second half to time (it is timed from a hundredth step).
    assert!(json["rows"][0]["late_wall_s"].is_null(), "{json}");
    let v = bin().arg("verify").arg(&out).output().unwrap();
    assert!(v.status.success(), "{}", String::from_utf8_lossy(&v.stderr));
    // 200 steps: the second half is the last 100, timed within the whole.
    let long = dir.join("long");
    let r = bin()
        .arg("scale")
        .arg("--base")
        .arg(&base)
        .args(["--sizes", "16", "--duration-s", "2", "--repeat", "3"])
        .args(["--out", long.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    // Three passes, each run's time on stderr, and each row the median of three.
    let err = String::from_utf8_lossy(&r.stderr);
    for pass in 1..=3 {
        assert!(err.contains(&format!("pass {pass}/3: 16 robots, exchange on")), "{err}");
    }
    assert!(String::from_utf8_lossy(&r.stdout).contains("| 16 | on |"));
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(long.join("scale.json")).unwrap()).unwrap();
    assert_eq!(json["repeat"].as_u64(), Some(3));
    for row in json["rows"].as_array().unwrap() {
        assert_eq!(row["late_simulated_s"].as_f64(), Some(1.0), "{row}");
        let (late, whole) = (row["late_wall_s"].as_f64().unwrap(), row["wall_s"].as_f64().unwrap());
        assert!(late > 0.0 && late <= whole, "{row}");
        let mut runs: Vec<f64> = row["runs_wall_s"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|w| w.as_f64())
            .collect();
        runs.sort_by(f64::total_cmp);
        assert_eq!(runs.len(), 3, "{row}");
        assert_eq!(runs[1], whole, "{row}");
    }
    // Bad requests name the flag.
    for (flags, says) in [
        (vec!["--sizes", "0"], "--sizes must list"),
        (vec!["--duration-s", "1e9"], "--duration-s must be above 0"),
        (vec!["--repeat", "0"], "--repeat must be from 1 to 100"),
    ] {
        let r = bin()
            .arg("scale")
            .arg("--base")
            .arg(&base)
            .args(&flags)
            .output()
            .unwrap();
        assert_eq!(r.status.code(), Some(2), "{flags:?}");
        assert!(String::from_utf8_lossy(&r.stderr).contains(says), "{flags:?}");
    }
}
