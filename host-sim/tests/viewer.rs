//! `viewer.html`, checked on a real paper-sim2 run: size, no network, the
//! packed data, and (when Chromium is installed) the DOM after load.
//!
//! `host-sim/tests/viewer-chromium.sh` runs the same browser checks and
//! installs Chromium when it is missing; here a missing browser only skips
//! the browser part.

mod support;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use swarm_sim::trace::Trace;

fn sim2_run() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("host-sim-viewer-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        support::paper_sim2(&["--quiet"], &dir);
        // Read only a folder whose summary vouches for its files.
        swarm_sim::outputs::verify(&dir, "summary.json").unwrap_or_else(|e| panic!("{e}"));
        dir
    })
}

fn page() -> String {
    std::fs::read_to_string(sim2_run().join("viewer.html")).unwrap()
}

/// The JSON block of the page.
fn data(page: &str) -> serde_json::Value {
    let open = r#"<script id="data" type="application/json">"#;
    let start = page.find(open).unwrap() + open.len();
    let end = start + page[start..].find("</script>").unwrap();
    serde_json::from_str(&page[start..end]).unwrap()
}

fn unbase64(s: &str) -> Vec<u8> {
    let val = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => panic!("bad base64 {c}"),
    };
    let mut out = Vec::new();
    for chunk in s.as_bytes().chunks(4) {
        let pad = chunk.iter().filter(|&&c| c == b'=').count();
        let v = chunk
            .iter()
            .map(|&c| if c == b'=' { 0 } else { u32::from(val(c)) })
            .fold(0u32, |a, d| (a << 6) | d);
        out.extend(&v.to_be_bytes()[1..4 - pad]);
    }
    out
}

#[test]
fn viewer_is_small_and_self_contained() {
    let page = page();
    println!("viewer.html for a 200 s, 48-robot run: {} bytes", page.len());
    assert!(page.len() < 5_000_000, "{} bytes", page.len());
    // Nothing to fetch: no URLs, no external scripts, styles or images.
    for bad in [
        "http://",
        "https://",
        "<script src",
        "<link",
        "<img",
        "@import",
        "fetch(",
    ] {
        assert!(!page.contains(bad), "viewer.html contains `{bad}`");
    }
    assert!(page.contains(r#"id="status""#));
    assert!(page.contains(r#"id="slider""#) && page.contains(r#"id="play""#) && page.contains(r#"id="speed""#));
}

#[test]
fn viewer_packs_every_frame_of_the_trace() {
    let d = data(&page());
    let trace = Trace::load(&sim2_run().join("trace.csv")).unwrap();
    assert_eq!(d["robots"], 48);
    assert_eq!(d["frames"], 2000);
    assert_eq!(d["stride"], 1);
    assert_eq!(d["t"][500].as_f64(), Some(50.0));
    let swaps = std::fs::read_to_string(sim2_run().join("events.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    assert_eq!(d["swaps"].as_array().unwrap().len(), swaps);
    let scale = d["scale_m"].as_f64().unwrap();
    let pos = unbase64(d["pos"].as_str().unwrap());
    let goal = unbase64(d["goal"].as_str().unwrap());
    let freeze = unbase64(d["freeze"].as_str().unwrap());
    assert_eq!(pos.len(), 2000 * 48 * 4);
    assert_eq!(freeze.len(), 2000 * 48);
    let i16_at = |b: &[u8], k: usize| f64::from(i16::from_le_bytes([b[2 * k], b[2 * k + 1]]));
    for (f, i) in [(0, 0), (500, 3), (1999, 47), (1234, 20)] {
        let s = trace.at(f, i);
        let k = 2 * (f * 48 + i);
        assert!(
            (i16_at(&pos, k) * scale - s.x_m).abs() <= scale,
            "x of robot {i} at frame {f}"
        );
        assert!((i16_at(&pos, k + 1) * scale - s.y_m).abs() <= scale);
        assert!((i16_at(&goal, k) * scale - s.x_d_m).abs() <= scale);
        assert!((i16_at(&goal, k + 1) * scale - s.y_d_m).abs() <= scale);
        assert_eq!(freeze[f * 48 + i] == 1, s.frozen);
    }
}

#[test]
fn long_runs_are_decimated_under_5_mb() {
    use swarm_sim::trace::Sample;
    use swarm_viz::figures::RunInfo;
    // 2000 s of 48 robots at 0.1 s: ten times the paper's runs.
    let (frames, robots) = (20_000, 48);
    let samples = (0..frames * robots)
        .map(|k| {
            let (f, i) = ((k / robots) as f64, (k % robots) as f64);
            Sample {
                x_m: 10.0 * (0.001 * f + i).cos(),
                y_m: 10.0 * (0.001 * f + i).sin(),
                theta_rad: 0.001 * f,
                x_d_m: i,
                y_d_m: -i,
                v_mps: 0.1,
                omega_radps: 0.01,
                omega_r_radps: 8.0,
                omega_l_radps: 8.0,
                frozen: k % 7 == 0,
            }
        })
        .collect();
    let trace = Trace {
        robots,
        ids: (0..robots).collect(),
        t_s: (0..frames).map(|f| f as f64 * 0.1).collect(),
        samples,
    };
    let info = RunInfo {
        scenario: "long".into(),
        seed: 1,
        collision_radius_m: 0.3,
        avoidance_radius_m: 1.2,
        wheel_speed_max_radps: 48.6,
        saturate: false,
    };
    let (page, kept, stride) = swarm_viz::viewer::page(&trace, &[], &info);
    assert_eq!(stride, 4);
    assert_eq!(kept, 5000);
    assert!(page.len() < 5_000_000, "{} bytes", page.len());
    let d = data(&page);
    assert_eq!(d["t"][1].as_f64(), Some(0.4));
    assert_eq!(d["trace_frames"], 20_000);
}

fn chromium() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
        .iter()
        .map(PathBuf::from)
        .find(|p| p.exists())
}

fn chromium_cmd(bin: &Path, profile: &Path) -> Command {
    let mut c = Command::new(bin);
    c.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        "--hide-scrollbars",
    ])
    .arg(format!("--user-data-dir={}", profile.display()));
    c
}

/// The `data-*` attributes of `#status` in a dumped DOM.
fn status(dom: &str) -> std::collections::BTreeMap<String, String> {
    let start = dom.find(r#"<div id="status""#).expect("no #status in the DOM");
    let tag = &dom[start..start + dom[start..].find('>').unwrap()];
    tag.split(" data-")
        .skip(1)
        .filter_map(|kv| {
            let (k, v) = kv.split_once("=\"")?;
            Some((k.to_string(), v.split('"').next()?.to_string()))
        })
        .collect()
}

#[test]
fn viewer_in_headless_chromium_opens_at_the_asked_moment() {
    let Some(bin) = chromium() else {
        println!("SKIPPED: no chromium; host-sim/tests/viewer-chromium.sh installs it and runs these checks");
        return;
    };
    let run = sim2_run();
    let trace = Trace::load(&run.join("trace.csv")).unwrap();
    let profile = run.join("chromium-profile");
    let url = |q: &str| {
        format!(
            "file://{}?{q}",
            run.join("viewer.html").canonicalize().unwrap().display()
        )
    };
    for (q, frame, t) in [("t=50", 500, "50.00"), ("frame=123", 123, "12.30"), ("t=-3", 0, "0.00")] {
        let o = chromium_cmd(&bin, &profile)
            .arg("--dump-dom")
            .arg(url(q))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let st = status(&String::from_utf8_lossy(&o.stdout));
        assert_eq!(st["frame"], frame.to_string(), "?{q}: {st:?}");
        assert_eq!(st["t"], t, "?{q}: {st:?}");
        assert_eq!(st["robots"], "48", "?{q}: {st:?}");
        assert_eq!(st["frames"], "2000", "?{q}: {st:?}");
        let frozen = (0..48).filter(|&i| trace.at(frame, i).frozen).count();
        assert_eq!(st["frozen"], frozen.to_string(), "?{q}: {st:?}");
        assert_eq!(st["playing"], "0");
    }
    // Swaps flash for 1.5 s after their commit (events.csv).
    let events = swarm_sim::trace::load_events(&run.join("events.csv")).unwrap();
    let o = chromium_cmd(&bin, &profile)
        .arg("--dump-dom")
        .arg(url("t=3"))
        .output()
        .unwrap();
    let st = status(&String::from_utf8_lossy(&o.stdout));
    let flashing = events.iter().filter(|e| (0.0..=1.5).contains(&(3.0 - e.t_s))).count();
    assert!(flashing > 0, "paper-sim2 seed 1 swaps in the first seconds");
    assert_eq!(st["flashing"], flashing.to_string(), "?t=3: {st:?}");

    // Play: with virtual time the clock runs and the frame moves on from t = 10 s.
    let o = chromium_cmd(&bin, &profile)
        .args(["--virtual-time-budget=2000", "--dump-dom"])
        .arg(url("t=10&play=1&speed=10"))
        .output()
        .unwrap();
    let st = status(&String::from_utf8_lossy(&o.stdout));
    assert_eq!(st["playing"], "1", "{st:?}");
    assert!(st["frame"].parse::<usize>().unwrap() > 100, "did not advance: {st:?}");

    let shot = Path::new(env!("CARGO_TARGET_TMPDIR")).join("viewer-t50.png");
    let o = chromium_cmd(&bin, &profile)
        .arg(format!("--screenshot={}", shot.display()))
        .arg("--window-size=1200,900")
        .arg(url("t=50"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(&shot).unwrap();
    assert!(bytes.starts_with(b"\x89PNG"), "not a PNG: {}", shot.display());
    println!("viewer screenshot: {}", shot.display());
}
