//! `host-sim run --transport udp`: robots as separate processes over real UDP
//! on loopback. Every run here is bounded in time, and every test checks that
//! no robot process outlives its world.

mod support;

use std::fs;
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use swarm_sim::{Scenario, World};
use swarm_udp::{OnFailure, UdpConfig};

const HOST_SIM: &str = env!("CARGO_BIN_EXE_host-sim");
const ROBOT: &str = env!("CARGO_BIN_EXE_robot");

fn scratch(name: &str) -> PathBuf {
    support::scratch("udp", name)
}

/// paper-sim2 with `robots` robots for `duration_s`, written into `dir`.
fn paper_sim2(dir: &Path, robots: usize, duration_s: f64) -> PathBuf {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/paper-sim2.toml");
    let text = fs::read_to_string(&shipped).unwrap();
    assert!(text.contains("\nrobots = 48\n") && text.contains("\nduration_s = 200.0\n"));
    let text = text
        .replace("\nrobots = 48\n", &format!("\nrobots = {robots}\n"))
        .replace("\nduration_s = 200.0\n", &format!("\nduration_s = {duration_s:.1}\n"));
    let p = dir.join(format!("sim2-{robots}.toml"));
    fs::write(&p, text).unwrap();
    // The key file the scenario names, beside it (its path is relative).
    fs::copy(shipped.with_file_name("simulation.key"), dir.join("simulation.key")).unwrap();
    p
}

/// What one bounded run of host-sim left.
struct Run {
    code: Option<i32>,
    stdout: String,
    stderr: String,
    wall_s: f64,
}

/// Runs host-sim with `args`; kills it (and fails) if it takes longer than
/// `limit`. Afterwards no robot process loading `scenario` may be left.
fn run_bounded(dir: &Path, name: &str, scenario: &Path, args: &[&str], limit: Duration) -> Run {
    let (out_path, err_path) = (dir.join(format!("{name}.stdout")), dir.join(format!("{name}.stderr")));
    let started = Instant::now();
    let mut child = Command::new(HOST_SIM)
        .arg("run")
        .arg(scenario)
        .args(args)
        .stdin(Stdio::null())
        .stdout(fs::File::create(&out_path).unwrap())
        .stderr(fs::File::create(&err_path).unwrap())
        .spawn()
        .unwrap();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if started.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            kill_leftovers(scenario);
            panic!("host-sim run {args:?} did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let wall_s = started.elapsed().as_secs_f64();
    let left = leftover_robots(scenario);
    kill_leftovers(scenario);
    assert!(left.is_empty(), "robot processes outlived the world: {left:?}");
    Run {
        code: status.code(),
        stdout: fs::read_to_string(out_path).unwrap(),
        stderr: fs::read_to_string(err_path).unwrap(),
        wall_s,
    }
}

/// The processes (in /proc; none without it) for which `keep` holds.
fn processes(keep: impl Fn(u32) -> bool) -> Vec<u32> {
    let Ok(entries) = fs::read_dir("/proc") else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|&pid| keep(pid))
        .collect()
}

/// The fields of `/proc/<pid>/stat` after `pid (comm)`: state, ppid, ...
fn stat_after_comm(pid: u32) -> Option<String> {
    let st = fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    Some(st.rsplit_once(')').map_or("", |(_, r)| r).to_owned())
}

/// Robot processes whose command line names this (test-unique) scenario file.
fn leftover_robots(scenario: &Path) -> Vec<u32> {
    let needle = scenario.to_string_lossy().into_owned();
    processes(|pid| {
        fs::read(format!("/proc/{pid}/cmdline")).is_ok_and(|c| {
            let c = String::from_utf8_lossy(&c).replace('\0', " ");
            c.contains("--world") && c.contains(&needle)
        })
    })
}

fn kill_leftovers(scenario: &Path) {
    for pid in leftover_robots(scenario) {
        let _ = Command::new("kill").arg("-9").arg(pid.to_string()).status();
    }
}

fn fnv(bytes: &[u8]) -> u64 {
    firmware::digest::Digest::of(bytes)
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&fs::read_to_string(path).unwrap()).unwrap()
}

/// summary.json without its wall time, as text; of the files it vouches
/// for, only those both transports write (not udp's transport.json).
fn summary_without_wall(dir: &Path) -> String {
    let mut s = swarm_sim::outputs::verify(dir, "summary.json").unwrap();
    let o = s.as_object_mut().unwrap();
    o.remove("wall_time_s");
    if let Some(serde_json::Value::Array(files)) = o.get_mut("files") {
        files.retain(|f| f["name"] != "transport.json");
    }
    // What the flash itself says (erases, bytes programmed and what is
    // projected from them) is known only where the flash is: null under
    // udp, where each robot process owns its flash. The writes agree.
    if let Some(serde_json::Value::Object(flash)) = o.get_mut("flash") {
        for key in [
            "erases",
            "max_page_erases",
            "max_robot_bytes_programmed",
            "erases_per_page_per_robot_hour_mean",
            "erases_per_page_per_robot_hour_max",
            "projected_lifetime_years",
            "bytes_per_robot_for_10_years",
        ] {
            flash.remove(key);
        }
    }
    serde_json::to_string_pretty(&s).unwrap()
}

/// Same trace, events and summary (but wall time); prints the hashes.
fn assert_same_result(what: &str, inproc: &Path, udp: &Path) {
    for f in ["trace.csv", "events.csv"] {
        let (a, b) = (fs::read(inproc.join(f)).unwrap(), fs::read(udp.join(f)).unwrap());
        eprintln!("{what}: {f} fnv1a inproc {:016x} udp {:016x}", fnv(&a), fnv(&b));
        assert!(a == b, "{what}: {f} differs between --transport inproc and udp");
    }
    let (a, b) = (summary_without_wall(inproc), summary_without_wall(udp));
    eprintln!(
        "{what}: summary.json without wall_time_s fnv1a inproc {:016x} udp {:016x}",
        fnv(a.as_bytes()),
        fnv(b.as_bytes())
    );
    assert_eq!(a, b, "{what}: summary differs");
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The arguments of a quiet run without figures: `flags`, then `--out out`.
fn quiet_run<'a>(flags: &[&'a str], out: &'a Path) -> Vec<&'a str> {
    let mut a = vec!["--quiet", "--no-figures"];
    a.extend_from_slice(flags);
    a.extend(["--out", path(out)]);
    a
}

/// The same over UDP: `--transport udp`, then `flags`.
fn udp_run<'a>(flags: &[&'a str], out: &'a Path) -> Vec<&'a str> {
    let mut a = vec!["--transport", "udp"];
    a.extend_from_slice(flags);
    quiet_run(&a, out)
}

/// Runs the same `robots`-robot paper-sim2 scenario in process and over UDP,
/// asserts both succeed with the same result; gives the UDP run's folder and stdout.
fn inproc_equals_udp(name: &str, robots: usize, duration_s: f64, limit: Duration) -> (PathBuf, String) {
    let dir = scratch(name);
    let sc = paper_sim2(&dir, robots, duration_s);
    let (a, b) = (dir.join("inproc"), dir.join("udp"));
    let r = run_bounded(&dir, "inproc", &sc, &quiet_run(&[], &a), limit);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let args = ["--no-figures", "--transport", "udp", "--out", path(&b)];
    let r = run_bounded(&dir, "udp", &sc, &args, limit);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    eprintln!("{robots} robots x {duration_s} s over UDP: {:.2} s wall", r.wall_s);
    assert!(r.stdout.contains("comparable to inproc: yes"), "{}", r.stdout);
    let what = format!("paper-sim2, {robots} robots, {duration_s} s, seed 1");
    assert_same_result(&what, &a, &b);
    (b, r.stdout)
}

#[test]
fn udp_run_of_8_robots_equals_the_inproc_run() {
    let (b, _) = inproc_equals_udp("eq8", 8, 60.0, Duration::from_secs(120));
    let t = json(&b.join("transport.json"));
    assert_eq!(t["robot_processes"], 8);
    assert_eq!(t["comparable_to_inproc"], true);
    // The frames really went over the sockets, one datagram each, and one
    // to each of the 7 others for a beacon (8 robots beacon every second).
    let s = json(&b.join("summary.json"));
    let (sent, broadcasts) = (
        s["frames_sent"].as_u64().unwrap(),
        s["broadcasts_sent"].as_u64().unwrap(),
    );
    assert!(
        broadcasts >= 8 * 59 && sent > broadcasts,
        "{sent} frames, {broadcasts} broadcasts"
    );
    let datagrams = sent - broadcasts + 7 * broadcasts;
    assert_eq!(t["peer_sent"], datagrams);
    assert_eq!(t["peer_received"], datagrams);
}

#[test]
fn udp_run_of_48_robots_equals_the_inproc_run() {
    inproc_equals_udp("eq48", 48, 10.0, Duration::from_secs(180));
}

#[test]
fn udp_with_drops_at_the_sockets_converges_without_violations() {
    let dir = scratch("drop");
    let sc = paper_sim2(&dir, 8, 120.0);
    let out = dir.join("out");
    let args = udp_run(&["--udp-drop", "0.2"], &out);
    let r = run_bounded(&dir, "drop", &sc, &args, Duration::from_secs(240));
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let s = json(&out.join("summary.json"));
    let t = json(&out.join("transport.json"));
    eprintln!(
        "8 robots x 120 s, 20 % drop: {:.2} s wall, converged at {} s, {} swaps, {} datagrams dropped",
        r.wall_s, s["convergence_time_s"], s["goal_swaps"], t["peer_dropped"]
    );
    assert_eq!(s["assignment_violations"], 0, "{}", s["first_violation"]);
    assert_eq!(s["proposition_violations"], 0, "{}", s["first_violation"]);
    assert_eq!(s["collisions"], 0);
    assert_eq!(s["converged"], true, "{s}");
    // About a fifth of all frames were lost, and the swarm still swapped goals.
    let (sent, dropped) = (s["frames_sent"].as_f64().unwrap(), t["peer_dropped"].as_f64().unwrap());
    assert!((0.15..0.25).contains(&(dropped / sent)), "{dropped} of {sent}");
    assert!(s["goal_swaps"].as_u64().unwrap() > 0);
    assert_eq!(t["comparable_to_inproc"], false);
}

#[test]
fn killed_robot_stops_the_run_with_its_name() {
    let dir = scratch("kill-stop");
    let sc = paper_sim2(&dir, 8, 30.0);
    let o = dir.join("o");
    let args = udp_run(&["--udp-kill", "3@5.0"], &o);
    let r = run_bounded(&dir, "run", &sc, &args, Duration::from_secs(60));
    assert_eq!(r.code, Some(4), "a robot failure exits 4: {}", r.stderr);
    assert!(
        r.stderr.contains("robot 3's process") && r.stderr.contains("died") && r.stderr.contains("t = 5.00 s"),
        "{}",
        r.stderr
    );
    assert!(r.stderr.contains("--on-robot-failure stop"), "{}", r.stderr);
    // The folder says the run failed, and holds nothing that looks like a result.
    let failed = fs::read_to_string(o.join("FAILED.json")).unwrap();
    assert!(failed.contains("robot 3's process"), "{failed}");
    let mut left: Vec<String> = fs::read_dir(&o)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    left.sort();
    assert_eq!(left, [".host-sim.lock", "FAILED.json"]);
    let e = swarm_sim::outputs::verify(&o, "summary.json").unwrap_err().to_string();
    assert!(e.contains("the run failed"), "{e}");
}

#[test]
fn killed_robot_is_carried_dead_when_asked() {
    let dir = scratch("kill-continue");
    let sc = paper_sim2(&dir, 8, 20.0);
    let out = dir.join("o");
    let args = udp_run(&["--udp-kill", "3@5.0", "--on-robot-failure", "continue"], &out);
    let r = run_bounded(&dir, "run", &sc, &args, Duration::from_secs(60));
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert!(
        r.stderr.contains("robot 3") && r.stderr.contains("carrying on"),
        "{}",
        r.stderr
    );
    let t = json(&out.join("transport.json"));
    assert_eq!(t["failures"][0]["robot"], 3, "{t}");
    assert_eq!(t["failures"][0]["t_s"], 5.0, "{t}");
    assert_eq!(t["robots_without_stats"], serde_json::json!([3]));
    let s = swarm_sim::outputs::verify(&out, "summary.json").unwrap();
    // The dead robot is in the summary: which, when and why.
    let w = s["warnings"].as_array().unwrap();
    assert!(
        w.iter().any(|w| {
            let w = w.as_str().unwrap();
            w.contains("robot 3 failed at t = 5.00 s") && w.contains("died")
        }),
        "{w:?}"
    );
    assert_eq!(s["assignment_violations"], 0, "{}", s["first_violation"]);
    assert_eq!(s["proposition_violations"], 0, "{}", s["first_violation"]);
    // A dead robot's motors are off: it does not move after 5 s.
    let trace = fs::read_to_string(out.join("trace.csv")).unwrap();
    let rows: Vec<String> = trace
        .lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let t: f64 = f.first()?.parse().ok()?;
            (f.get(1) == Some(&"3") && t >= 5.1).then(|| format!("{},{}", f[2], f[3]))
        })
        .collect();
    assert!(
        rows.len() > 100 && rows.iter().all(|xy| *xy == rows[0]),
        "{:?}",
        &rows[..3]
    );
}

#[test]
fn hung_robot_times_out_then_stops_or_is_carried_dead() {
    let dir = scratch("hang");
    let sc = paper_sim2(&dir, 8, 6.0);
    let started = Instant::now();
    let (oa, ob) = (dir.join("a"), dir.join("b"));
    let args = udp_run(&["--udp-hang", "5@2.0", "--robot-timeout-ms", "300"], &oa);
    let r = run_bounded(&dir, "stop", &sc, &args, Duration::from_secs(60));
    assert_eq!(r.code, Some(4), "{}", r.stderr);
    assert!(
        r.stderr.contains("robot 5's process") && r.stderr.contains("did not answer within 300 ms"),
        "{}",
        r.stderr
    );
    let args = udp_run(
        &[
            "--udp-hang",
            "5@2.0",
            "--robot-timeout-ms",
            "300",
            "--on-robot-failure",
            "continue",
        ],
        &ob,
    );
    let r = run_bounded(&dir, "continue", &sc, &args, Duration::from_secs(60));
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let t = json(&dir.join("b").join("transport.json"));
    assert_eq!(t["failures"][0]["robot"], 5, "{t}");
    // The hung process waited out once, not once per tick.
    assert!(started.elapsed() < Duration::from_secs(50));
}

/// Live robot processes that are children of `parent` (zombies, already
/// dead, do not count).
fn robot_children(parent: u32) -> Vec<u32> {
    processes(|pid| {
        stat_after_comm(pid).is_some_and(|rest| {
            let f: Vec<&str> = rest.split_whitespace().collect();
            f.first() != Some(&"Z") && f.get(1) == Some(&parent.to_string().as_str())
        }) && fs::read(format!("/proc/{pid}/cmdline")).is_ok_and(|c| String::from_utf8_lossy(&c).contains("--world"))
    })
}

/// Whether `pid` is a live (not zombie) process.
fn alive(pid: u32) -> bool {
    stat_after_comm(pid).is_some_and(|rest| rest.split_whitespace().next() != Some("Z"))
}

#[test]
fn robots_die_with_a_world_killed_by_sigkill_or_sigterm() {
    if !Path::new("/proc/self/stat").exists() {
        return; // The check reads /proc.
    }
    let dir = scratch("orphans");
    // Long enough that the world is still running when it is killed.
    let sc = paper_sim2(&dir, 4, 3000.0);
    for signal in ["-KILL", "-TERM"] {
        let o = dir.join(format!("o{signal}"));
        let mut world = Command::new(HOST_SIM)
            .arg("run")
            .arg(&sc)
            .args(udp_run(&[], &o))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        // Wait for all four robots (bounded: a world that never starts them fails).
        let started = Instant::now();
        let robots = loop {
            let r = robot_children(world.id());
            if r.len() == 4 {
                break r;
            }
            assert!(
                started.elapsed() < Duration::from_secs(60),
                "robots did not start: {r:?}"
            );
            std::thread::sleep(Duration::from_millis(20));
        };
        Command::new("kill")
            .arg(signal)
            .arg(world.id().to_string())
            .status()
            .unwrap();
        world.wait().unwrap();
        let killed = Instant::now();
        while robots.iter().any(|&p| alive(p)) && killed.elapsed() < Duration::from_secs(1) {
            std::thread::sleep(Duration::from_millis(10));
        }
        let left: Vec<u32> = robots.iter().copied().filter(|&p| alive(p)).collect();
        for p in &left {
            let _ = Command::new("kill").arg("-9").arg(p.to_string()).status();
        }
        assert!(
            left.is_empty(),
            "kill {signal}: robot processes outlived their world by 1 s: {left:?}"
        );
        // And the folder says the run did not finish.
        let e = swarm_sim::outputs::verify(&o, "summary.json").unwrap_err().to_string();
        assert!(e.contains("was killed"), "{e}");
    }
}

#[test]
fn ports_in_use_are_clear_errors() {
    let dir = scratch("ports");
    let sc = paper_sim2(&dir, 4, 1.0);
    // The world's own port taken.
    let taken = UdpSocket::bind("127.0.0.1:0").unwrap();
    let p = taken.local_addr().unwrap().port();
    let base = p.to_string();
    let (oa, ob) = (dir.join("a"), dir.join("b"));
    let args = udp_run(&["--udp-base-port", &base], &oa);
    let r = run_bounded(&dir, "world", &sc, &args, Duration::from_secs(60));
    // The world's own socket: a run failure (5), not a robot's.
    assert_eq!(r.code, Some(5), "{}", r.stderr);
    assert!(
        r.stderr
            .contains(&format!("cannot bind the world's UDP socket 127.0.0.1:{p}")),
        "{}",
        r.stderr
    );
    // Robot 2's port (base + 1 + 2) taken.
    let base = (p - 3).to_string();
    let args = udp_run(&["--udp-base-port", &base], &ob);
    let r = run_bounded(&dir, "robot", &sc, &args, Duration::from_secs(60));
    assert_eq!(r.code, Some(4), "{}", r.stderr);
    // Robot 2's port is the one we hold; the ports of robots 0 and 1 are
    // ephemeral ports that a concurrent test may happen to hold too, so the
    // robot named may be an earlier one, but the error must name the robot
    // and the port it could not bind.
    let ours = format!("robot 2 could not start: cannot bind its UDP port 127.0.0.1:{p}");
    let earlier = (1..3u16).any(|k| {
        r.stderr.contains(&format!(
            "robot {} could not start: cannot bind its UDP port 127.0.0.1:{}",
            k - 1,
            p - 3 + k
        ))
    });
    assert!(r.stderr.contains(&ours) || earlier, "{}", r.stderr);
    drop(taken);
}

#[test]
fn garbled_and_foreign_datagrams_change_nothing() {
    let dir = scratch("garbled");
    let sc = paper_sim2(&dir, 4, 10.0);
    let (a, b) = (dir.join("inproc"), dir.join("udp"));
    let limit = Duration::from_secs(120);
    let r = run_bounded(&dir, "inproc", &sc, &quiet_run(&[], &a), limit);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let base = UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let noise = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let s = UdpSocket::bind("127.0.0.1:0").unwrap();
            // Junk, a wrong version, a truncated body, and a well-formed peer
            // frame that claims to come from robot 1 (but not from its port).
            let fake = swarm_udp::codec::to_vec(&swarm_udp::codec::PeerFrame {
                tag: swarm_udp::codec::Tag {
                    now_us: 0,
                    round: 0,
                    from: 1,
                    index: 0,
                },
                frame: vec![1, 2, 3],
            })
            .unwrap();
            let junk: [&[u8]; 5] = [&[0xff; 40], &[9, 1, 2, 3], &[1], &[1, 0x80], &fake];
            let mut sent = 0u32;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) && sent < 200_000 {
                for port in base..=base + 4 {
                    for j in junk {
                        let _ = s.send_to(j, ("127.0.0.1", port));
                        sent += 1;
                    }
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        })
    };
    let port = base.to_string();
    let args = udp_run(&["--udp-base-port", &port], &b);
    let r = run_bounded(&dir, "udp", &sc, &args, limit);
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    noise.join().unwrap();
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert_same_result("paper-sim2, 4 robots, 10 s, under garbage", &a, &b);
    let t = json(&b.join("transport.json"));
    assert!(t["garbled_at_world"].as_u64().unwrap() > 0, "{t}");
    assert!(t["garbled_at_robots"].as_u64().unwrap() > 0, "{t}");
}

#[test]
fn udp_flags_are_checked() {
    let dir = scratch("flags");
    let sc = paper_sim2(&dir, 4, 1.0);
    let o = dir.join("o");
    for (args, expect) in [
        (vec!["--udp-drop", "0.1"], "need --transport udp"),
        (
            vec!["--transport", "udp", "--udp-drop", "1.5"],
            "--udp-drop 1.5 must be in [0, 1]",
        ),
        (vec!["--transport", "udp", "--udp-kill", "9@1.0"], "names robot 9"),
        (vec!["--transport", "udp", "--udp-kill", "three"], "ROBOT@SECONDS"),
        (
            vec!["--transport", "udp", "--robot-bin", "/nonexistent/robot"],
            "no robot binary at /nonexistent/robot",
        ),
    ] {
        let r = run_bounded(&dir, "flags", &sc, &quiet_run(&args, &o), Duration::from_secs(30));
        assert_ne!(r.code, Some(0), "{args:?}");
        assert!(r.stderr.contains(expect), "{args:?}: {}", r.stderr);
    }
}

/// Through the library: every firmware call the world makes for a robot is
/// the same in both transports (`World::tap`).
#[test]
fn udp_world_makes_the_same_firmware_calls() {
    let dir = scratch("tap");
    let sc = paper_sim2(&dir, 8, 3.0);
    let s = Scenario::load(&sc).unwrap();
    let mut local = World::new(s.clone()).unwrap();
    let mut cfg = UdpConfig::new(PathBuf::from(ROBOT), sc.clone());
    cfg.on_failure = OnFailure::Stop;
    let mut remote = swarm_udp::fleet::world(s.clone(), &cfg).unwrap();
    local.tap(2);
    remote.tap(2);
    for _ in 0..s.steps() {
        local.step();
        remote.step();
        assert_eq!(remote.transport_stopped(), None);
    }
    let (calls_local, calls_remote) = (local.tapped().unwrap(), remote.tapped().unwrap());
    assert!(calls_local.len() > 3 * s.steps() as usize);
    assert!(calls_local == calls_remote, "the firmware calls differ");
    assert_eq!(local.goal_of(), remote.goal_of());
    assert_eq!(local.outputs(), remote.outputs());
    assert_eq!(local.records(), remote.records());
    assert!(remote.robot_pid(0).is_some() && remote.robots().is_empty());
    drop(remote);
    assert!(leftover_robots(&sc).is_empty());
}
