//! The figures `host-sim run` draws, checked on a real paper-sim2 run.

mod support;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use support::root;
use swarm_sim::Scenario;
use swarm_sim::trace::Trace;
use swarm_viz::figures::{FigureError, RunInfo, write_all, write_figures};

/// (stem, size in pixels, text that must appear in the SVG: axis labels with units).
const PANELS: [(&str, (u32, u32), &[&str]); 10] = [
    (
        "fig-a-paths",
        (860, 860),
        &["x [m]", "y [m]", "paths in the xy-plane", "robots 0, 16, 32"],
    ),
    ("fig-b-x", (960, 540), &["t [s]", "x [m]"]),
    ("fig-c-y", (960, 540), &["t [s]", "y [m]"]),
    ("fig-d-theta", (960, 540), &["t [s]", "θ [rad]"]),
    ("fig-e-v", (960, 540), &["t [s]", "v [m/s]"]),
    ("fig-f-omega", (960, 540), &["t [s]", "ω [rad/s]"]),
    ("fig-g-freeze", (960, 760), &["t [s]", "robot id", "Assumption 2"]),
    (
        "fig-h-distances",
        (960, 540),
        &[
            "t [s]",
            "distance [m]",
            "r = 0.30 m",
            "minimum over all 1128 pairs",
            "closest pairs",
        ],
    ),
    (
        "fig-13a-wheel-right",
        (960, 540),
        &["t [s]", "ω_R [rad/s]", "±ω_max = ±48.6 rad/s"],
    ),
    (
        "fig-13b-wheel-left",
        (960, 540),
        &["t [s]", "ω_L [rad/s]", "±ω_max = ±48.6 rad/s"],
    ),
];

fn scratch(name: &str) -> PathBuf {
    support::scratch("figures", name)
}

/// One 200 s, 48-robot paper-sim2 run through the command line, shared by the tests.
fn sim2_run() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = scratch("sim2").join("run");
        let o = support::paper_sim2(&[], &dir);
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(stdout.contains("wrote 10 panels"), "{stdout}");
        // Read only a folder whose summary vouches for its files.
        swarm_sim::outputs::verify(&dir, "summary.json").unwrap_or_else(|e| panic!("{e}"));
        dir
    })
}

fn png_size(path: &Path) -> (u32, u32) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file)).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    // Not blank: the picture has dark (black lines, text) and light pixels.
    let px = &buf[..info.buffer_size()];
    assert!(
        px.iter().any(|&b| b < 40) && px.iter().any(|&b| b > 240),
        "{}",
        path.display()
    );
    (info.width, info.height)
}

#[test]
fn run_writes_every_panel_as_png_and_svg() {
    let dir = sim2_run();
    for (stem, size, texts) in PANELS {
        let png = dir.join(format!("{stem}.png"));
        assert_eq!(png_size(&png), size, "{}", png.display());
        let svg = std::fs::read_to_string(dir.join(format!("{stem}.svg"))).unwrap();
        assert!(svg.starts_with("<svg"), "{stem}.svg");
        assert!(svg.contains(&format!("width=\"{}\"", size.0)), "{stem}.svg");
        for t in texts {
            assert!(svg.contains(t), "{stem}.svg lacks `{t}`");
        }
        assert!(svg.contains("paper-sim2, seed 1"), "{stem}.svg lacks its title");
    }
}

#[test]
fn figures_are_deterministic_and_fast() {
    let run = sim2_run();
    let s = Scenario::load(&root().join("scenarios/paper-sim2.toml")).unwrap();
    let trace = Trace::load(&run.join("trace.csv")).unwrap();
    let (a, b) = (scratch("det-a"), scratch("det-b"));
    let start = std::time::Instant::now();
    let files_a = write_figures(&a, &trace, &RunInfo::from(&s)).unwrap();
    let seconds = start.elapsed().as_secs_f64();
    let files_b = write_figures(&b, &trace, &RunInfo::from(&s)).unwrap();
    assert_eq!(files_a.len(), 20);
    for (fa, fb) in files_a.iter().zip(&files_b) {
        assert_eq!(
            std::fs::read(fa).unwrap(),
            std::fs::read(fb).unwrap(),
            "{} differs",
            fa.display()
        );
        // And the same bytes as the ones `host-sim run` wrote.
        assert_eq!(
            std::fs::read(fa).unwrap(),
            std::fs::read(run.join(fa.file_name().unwrap())).unwrap()
        );
    }
    println!("figures for a 200 s, 48-robot run: {seconds:.3} s");
    if !cfg!(debug_assertions) {
        // Release: about 0.3 s on one core; the bound leaves room for a busy machine.
        assert!(seconds < 5.0, "figures took {seconds:.2} s");
    }
}

#[test]
fn no_figures_skips_figures_and_viewer() {
    let dir = scratch("nofig");
    support::paper_sim2(&["--no-figures"], &dir);
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        names.iter().all(|n| !n.ends_with(".png") && !n.ends_with(".svg")),
        "{names:?}"
    );
    assert!(!names.contains(&"viewer.html".to_string()), "{names:?}");
    assert!(names.contains(&"trace.csv".to_string()));
}

#[test]
fn bad_trace_names_file_and_line() {
    let s = Scenario::load(&root().join("scenarios/paper-sim2.toml")).unwrap();
    let dir = scratch("bad");
    // Missing file.
    let e = write_all(&dir, &s).unwrap_err();
    assert!(matches!(e, FigureError::Read(_)));
    let msg = e.to_string();
    assert!(msg.contains("trace.csv") && msg.contains("cannot read"), "{msg}");

    // A garbled number on line 4.
    let good = std::fs::read_to_string(sim2_run().join("trace.csv")).unwrap();
    let mut lines: Vec<String> = good.lines().take(200).map(String::from).collect();
    lines[3] = lines[3].replacen(",", ",x", 3);
    std::fs::write(dir.join("trace.csv"), lines.join("\n")).unwrap();
    std::fs::copy(sim2_run().join("events.csv"), dir.join("events.csv")).unwrap();
    let msg = write_all(&dir, &s).unwrap_err().to_string();
    assert!(
        msg.contains(&format!("{}:4:", dir.join("trace.csv").display())),
        "{msg}"
    );

    // Cut short in the middle of a frame.
    std::fs::write(
        dir.join("trace.csv"),
        good.lines().take(60).collect::<Vec<_>>().join("\n"),
    )
    .unwrap();
    let msg = write_all(&dir, &s).unwrap_err().to_string();
    assert!(msg.contains("trace.csv:60:") && msg.contains("cut short"), "{msg}");

    // A good trace but garbled events.
    std::fs::write(dir.join("trace.csv"), &good).unwrap();
    std::fs::write(
        dir.join("events.csv"),
        "t,kind,robot,peer,old_goal,new_goal\n1.0,swap,1,2\n",
    )
    .unwrap();
    let msg = write_all(&dir, &s).unwrap_err().to_string();
    assert!(msg.contains("events.csv:2:"), "{msg}");
}

#[test]
fn compare_chart_marks_the_paper_values() {
    let c = swarm_sim::compare::compare(&root().join("scenarios"), 2, 2).unwrap();
    let dir = scratch("compare");
    let [png, svg] = swarm_viz::figures::compare_chart::write(&dir, &c).unwrap();
    assert_eq!(png_size(&png), (960, 600));
    let svg = std::fs::read_to_string(svg).unwrap();
    for t in [
        "convergence time [s]",
        "paper: 115 s",
        "paper: < 20 s",
        "paper-sim1 (",
        "paper-sim2 (",
        "paper-sim3 (",
        "seeds 1–2",
    ] {
        let escaped = t.replace('<', "&lt;");
        assert!(svg.contains(&escaped), "compare.svg lacks `{t}`");
    }
}
