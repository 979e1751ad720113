//! The paper's figures, drawn from a run folder.
//!
//! `host-sim run` writes `trace.csv` and `events.csv`; [`write_all`] reads
//! them back and writes, next to them, one PNG and one SVG per panel of
//! Kowalczyk (2019):
//!
//! | file | panel |
//! |---|---|
//! | `fig-a-paths` | Figs. 5a, 12a: paths in the xy-plane |
//! | `fig-b-x`, `fig-c-y`, `fig-d-theta` | Figs. 5b–d, 12b–d: x(t), y(t), θ(t) |
//! | `fig-e-v`, `fig-f-omega` | Figs. 5e,f, 12e,f, 13c,d: applied v(t), ω(t) |
//! | `fig-g-freeze` | Figs. 5g, 12g: freeze signals (Assumption 2) |
//! | `fig-h-distances` | Figs. 5h, 12h, 13e: distances, r dashed |
//! | `fig-13a-wheel-right`, `fig-13b-wheel-left` | Fig. 13a,b: wheel speeds, ±ω_max dashed |
//!
//! and the browser viewer `viewer.html` ([`crate::viewer`]).
//!
//! Styling follows the paper (Section 4): three chosen robots in black, the
//! rest in grey. The paper does not say which three it chose; we take ids
//! 0, ⌊N/3⌋ and ⌊2N/3⌋ ([`highlighted`]), and every title says which.
//!
//! Distances: the paper draws all N(N−1)/2 pair distances (1128 for N = 48)
//! with three of them in black, again without saying which. We draw, in grey,
//! each robot's distance to its nearest neighbour (48 lines whose lower
//! envelope is the minimum over all 1128 pairs, also drawn, darker), and in
//! black the three pairs that came closest during the run, named in the
//! legend. That keeps the part of the panel that matters (near r) readable
//! and the files small.
//!
//! Output is deterministic: the same trace gives the same PNG and SVG bytes
//! (no time stamps, fixed PNG settings, integer pixel coordinates in the SVG).

pub mod compare_chart;
pub mod plot;
pub mod scale_chart;
pub use swarm_sim::trace;

use plot::{Ink, Line, Mark, Panel, RefLine, padded_range};
use plotters::style::BLACK;
use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Instant as WallClock;
use swarm_sim::Scenario;
use trace::{ReadError, Trace};

/// What the figures need to know about the run besides its trace.
#[derive(Debug, Clone, PartialEq)]
pub struct RunInfo {
    /// Scenario name.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// r of eq. (3).
    pub collision_radius_m: f64,
    /// R of eq. (3).
    pub avoidance_radius_m: f64,
    /// ω_max of the platform (Section 11).
    pub wheel_speed_max_radps: f64,
    /// Wheel speeds scaled by eqs. (41)–(43).
    pub saturate: bool,
}

impl From<&Scenario> for RunInfo {
    fn from(s: &Scenario) -> Self {
        RunInfo {
            scenario: s.name.clone(),
            seed: s.seed,
            collision_radius_m: f64::from(s.control.collision_radius_m),
            avoidance_radius_m: f64::from(s.control.avoidance_radius_m),
            wheel_speed_max_radps: f64::from(s.platform.wheel_speed_max_radps),
            saturate: s.platform.saturate,
        }
    }
}

/// Figures or the viewer could not be made.
#[derive(Debug, Clone, PartialEq)]
pub enum FigureError {
    /// An input file is missing or malformed.
    Read(ReadError),
    /// plotters failed while drawing this file.
    Draw {
        /// The output file.
        path: PathBuf,
        /// plotters' message.
        message: String,
    },
    /// An output file could not be written.
    Write {
        /// The output file.
        path: PathBuf,
        /// The I/O error.
        message: String,
    },
}

impl FigureError {
    pub(crate) fn draw(path: &Path, e: impl fmt::Display) -> Self {
        FigureError::Draw {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    }

    pub(crate) fn write(path: &Path, e: impl fmt::Display) -> Self {
        FigureError::Write {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    }
}

impl fmt::Display for FigureError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FigureError::Read(e) => write!(f, "{e}"),
            FigureError::Draw { path, message } => write!(f, "cannot draw {}: {message}", path.display()),
            FigureError::Write { path, message } => write!(f, "cannot write {}: {message}", path.display()),
        }
    }
}

impl std::error::Error for FigureError {}

impl From<ReadError> for FigureError {
    fn from(e: ReadError) -> Self {
        FigureError::Read(e)
    }
}

/// What [`write_all`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// Every file written, figures first, the viewer last.
    pub files: Vec<PathBuf>,
    /// Number of panels (each as PNG and SVG).
    pub panels: usize,
    /// Wall time to read the trace and draw the panels.
    pub figures_s: f64,
    /// Size of viewer.html.
    pub viewer_bytes: usize,
    /// Frames in the viewer (after decimation) and the trace's frames.
    pub viewer_frames: (usize, usize),
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let dir = self
            .files
            .first()
            .and_then(|p| p.parent())
            .map_or_else(String::new, |d| d.display().to_string());
        write!(
            f,
            "wrote {} panels (fig-*.png, fig-*.svg) in {:.2} s and viewer.html ({:.2} MB, {} of {} frames) to {dir}",
            self.panels,
            self.figures_s,
            self.viewer_bytes as f64 / 1e6,
            self.viewer_frames.0,
            self.viewer_frames.1,
        )
    }
}

/// Reads `dir/trace.csv` and `dir/events.csv`; writes the figures and `dir/viewer.html`.
pub fn write_all(dir: &Path, s: &Scenario) -> Result<Report, FigureError> {
    let info = RunInfo::from(s);
    let start = WallClock::now();
    let trace = Trace::load(&dir.join("trace.csv"))?;
    let events = trace::load_events(&dir.join("events.csv"))?;
    let mut files = write_figures(dir, &trace, &info)?;
    let panels = files.len() / 2;
    let figures_s = start.elapsed().as_secs_f64();
    let viewer = crate::viewer::write(dir, &trace, &events, &info)?;
    files.push(viewer.path.clone());
    Ok(Report {
        files,
        panels,
        figures_s,
        viewer_bytes: viewer.bytes,
        viewer_frames: (viewer.frames, trace.frames()),
    })
}

/// Draws every panel of `trace` into `dir`; returns the files written.
pub fn write_figures(dir: &Path, trace: &Trace, info: &RunInfo) -> Result<Vec<PathBuf>, FigureError> {
    let mut files = Vec::new();
    for p in panels(trace, info, &highlighted(trace.robots)) {
        files.extend(p.write(dir)?);
    }
    Ok(files)
}

/// The three robots drawn in black: ids 0, ⌊N/3⌋, ⌊2N/3⌋ (all of them if N < 3).
pub fn highlighted(robots: usize) -> Vec<usize> {
    let mut ids: Vec<usize> = (0..3).map(|k| k * robots / 3).filter(|&i| i < robots).collect();
    ids.dedup();
    ids
}

fn id_list(ids: &[usize]) -> String {
    ids.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(", ")
}

/// "robots 0, 16, 32" in black, "other 45 robots" in grey (if there are
/// others), by robot id: `highlight` holds positions in the trace, which
/// differ from ids in a trace of every k-th robot ("traced" then).
fn robots_legend(trace: &Trace, highlight: &[usize]) -> Vec<(String, Mark)> {
    let named: Vec<usize> = highlight
        .iter()
        .map(|&k| trace.ids.get(k).copied().unwrap_or(k))
        .collect();
    let mut out = vec![(format!("robots {}", id_list(&named)), Mark::Line(Ink::Black))];
    let n = trace.robots;
    if n > highlight.len() {
        let other = if trace.has_every_robot() {
            "other"
        } else {
            "other traced"
        };
        out.push((format!("{other} {} robots", n - highlight.len()), Mark::Line(Ink::Grey)));
    }
    out
}

const TIME_SERIES_PX: (u32, u32) = (960, 540);

/// Every panel, in the order of the table in the module doc; none for an
/// empty trace (which [`Trace::parse`] never returns).
pub fn panels(trace: &Trace, info: &RunInfo, highlight: &[usize]) -> Vec<Panel> {
    let n = trace.robots;
    if trace.t_s.is_empty() || trace.samples.len() != n * trace.frames() {
        return Vec::new();
    }
    let is_black = |id: usize| highlight.contains(&id);
    // Grey first, black last, so the chosen robots are drawn on top.
    let order: Vec<usize> = (0..n)
        .filter(|&i| !is_black(i))
        .chain(highlight.iter().copied())
        .collect();
    let ink = |id: usize| if is_black(id) { Ink::Black } else { Ink::Grey };
    let head = format!("{}, seed {}", info.scenario, info.seed);
    let robots_legend = robots_legend(trace, highlight);
    let t_range = time_range(&trace.t_s);

    let time_series = |stem: &str, title: &str, y_desc: &str, value: &dyn Fn(&trace::Sample) -> f64| {
        let lines: Vec<Line> = order
            .iter()
            .map(|&id| Line {
                points: trace.robot(id).map(|(t, s)| (t, value(s))).collect(),
                ink: ink(id),
            })
            .collect();
        Panel {
            stem: stem.into(),
            title: format!("{head}: {title}"),
            x_desc: "t [s]".into(),
            y_desc: y_desc.into(),
            x_range: t_range,
            y_range: padded_range(trace.samples.iter().map(value), 0.04),
            equal_aspect: false,
            size_px: TIME_SERIES_PX,
            lines,
            ref_lines: Vec::new(),
            legend: robots_legend.clone(),
            categories: Vec::new(),
            markers: Vec::new(),
        }
    };

    let mut out = Vec::new();

    // Figs. 5a, 12a: paths in the plane.
    let paths: Vec<Line> = order
        .iter()
        .map(|&id| Line {
            points: trace.robot(id).map(|(_, s)| (s.x_m, s.y_m)).collect(),
            ink: ink(id),
        })
        .collect();
    out.push(Panel {
        stem: "fig-a-paths".into(),
        title: format!("{head}: (a) paths in the xy-plane"),
        x_desc: "x [m]".into(),
        y_desc: "y [m]".into(),
        x_range: padded_range(trace.samples.iter().map(|s| s.x_m), 0.04),
        y_range: padded_range(trace.samples.iter().map(|s| s.y_m), 0.04),
        equal_aspect: true,
        size_px: (860, 860),
        lines: paths,
        ref_lines: Vec::new(),
        legend: robots_legend.clone(),
        categories: Vec::new(),
        markers: Vec::new(),
    });
    out.push(time_series("fig-b-x", "(b) x coordinates", "x [m]", &|s| s.x_m));
    out.push(time_series("fig-c-y", "(c) y coordinates", "y [m]", &|s| s.y_m));
    out.push(time_series("fig-d-theta", "(d) orientations θ", "θ [rad]", &|s| {
        s.theta_rad
    }));
    out.push(time_series(
        "fig-e-v",
        "(e) linear velocity control v",
        "v [m/s]",
        &|s| s.v_mps,
    ));
    out.push(time_series(
        "fig-f-omega",
        "(f) angular velocity control ω",
        "ω [rad/s]",
        &|s| s.omega_radps,
    ));
    out.push(freeze_panel(trace, &head, &order, &ink, highlight));
    out.push(distance_panel(trace, info, &head));

    // Fig. 13a,b: wheel speeds with ±ω_max.
    let sat = if info.saturate {
        "scaled by eqs. (41)–(43)"
    } else {
        "not scaled"
    };
    let w = info.wheel_speed_max_radps;
    for (stem, title, desc, f) in [
        (
            "fig-13a-wheel-right",
            "(13a) right wheel speeds ω_R",
            "ω_R [rad/s]",
            (|s: &trace::Sample| s.omega_r_radps) as fn(&trace::Sample) -> f64,
        ),
        (
            "fig-13b-wheel-left",
            "(13b) left wheel speeds ω_L",
            "ω_L [rad/s]",
            |s: &trace::Sample| s.omega_l_radps,
        ),
    ] {
        let mut p = time_series(stem, &format!("{title}, {sat}"), desc, &f);
        let (lo, hi) = p.y_range;
        p.y_range = padded_range([lo, hi, -w * 1.05, w * 1.05], 0.0);
        p.ref_lines = vec![RefLine::dashed(w), RefLine::dashed(-w)];
        p.legend.push((format!("±ω_max = ±{w:.1} rad/s"), Mark::Dashed(BLACK)));
        out.push(p);
    }
    out
}

/// Figs. 5g, 12g. The paper overlays all 48 0/1 signals; stacked, one row per
/// robot (raised while frozen), the same signals can be told apart.
fn freeze_panel(trace: &Trace, head: &str, order: &[usize], ink: &dyn Fn(usize) -> Ink, highlight: &[usize]) -> Panel {
    let n = trace.robots;
    let lines = order
        .iter()
        .map(|&id| {
            let level = |frozen: bool| id as f64 + if frozen { 0.8 } else { 0.0 };
            let mut points = Vec::new();
            let mut prev: Option<bool> = None;
            for (t, s) in trace.robot(id) {
                match prev {
                    None => points.push((t, level(s.frozen))),
                    // A step: the signal holds its value up to this sample.
                    Some(p) if p != s.frozen => {
                        points.push((t, level(p)));
                        points.push((t, level(s.frozen)));
                    }
                    Some(_) => {}
                }
                prev = Some(s.frozen);
            }
            if let (Some(p), Some(&t)) = (prev, trace.t_s.last()) {
                points.push((t, level(p)));
            }
            Line { points, ink: ink(id) }
        })
        .collect();
    Panel {
        stem: "fig-g-freeze".into(),
        title: format!("{head}: (g) 'freeze' signals (Assumption 2)"),
        x_desc: "t [s]".into(),
        y_desc: if trace.has_every_robot() {
            "robot id (step up = frozen)".into()
        } else {
            "traced robot, in id order (step up = frozen)".into()
        },
        x_range: time_range(&trace.t_s),
        y_range: (-0.5, n as f64 + 0.5),
        equal_aspect: false,
        size_px: (960, 760),
        lines,
        ref_lines: Vec::new(),
        legend: robots_legend(trace, highlight),
        categories: Vec::new(),
        markers: Vec::new(),
    }
}

/// Per frame: each robot's nearest-neighbour distance, and the minimum over
/// all pairs; over the run: the three pairs with the smallest distance.
#[derive(Debug, Clone, PartialEq)]
pub struct Distances {
    /// `nearest[id][frame]`.
    pub nearest_m: Vec<Vec<f64>>,
    /// Minimum over all pairs, per frame.
    pub min_m: Vec<f64>,
    /// Up to three pairs (i < j) in order of their closest approach, with it.
    pub closest_pairs: Vec<(usize, usize, f64)>,
}

/// Above this many robots the distances come from a grid, not all pairs.
const DISTANCES_ALL_PAIRS_MAX: usize = 256;

/// Cells of that grid, m: pairs closer than this are all found.
const DISTANCES_CELL_M: f64 = 3.0;

impl Distances {
    /// From the positions at each trace sample (the trace has no distances).
    /// Exact at any size: up to [`DISTANCES_ALL_PAIRS_MAX`] robots every
    /// pair is measured at every sample; above it, a grid of
    /// [`DISTANCES_CELL_M`] cells finds every pair closer than a cell, and
    /// only a robot with no neighbour that close is measured against all
    /// (so 10 000 robots need neither 10⁸ pair minima nor 10⁸ distances a
    /// sample).
    pub fn new(trace: &Trace) -> Distances {
        if trace.robots > DISTANCES_ALL_PAIRS_MAX {
            return Self::by_grid(trace);
        }
        Self::all_pairs(trace)
    }

    fn all_pairs(trace: &Trace) -> Distances {
        let n = trace.robots;
        let frames = trace.frames();
        let mut nearest_m = vec![vec![f64::INFINITY; frames]; n];
        let mut min_m = vec![f64::INFINITY; frames];
        let mut pair_min = vec![f64::INFINITY; n * n];
        for f in 0..frames {
            for i in 0..n {
                let a = trace.at(f, i);
                for j in i + 1..n {
                    let b = trace.at(f, j);
                    let d = (a.x_m - b.x_m).hypot(a.y_m - b.y_m);
                    nearest_m[i][f] = nearest_m[i][f].min(d);
                    nearest_m[j][f] = nearest_m[j][f].min(d);
                    min_m[f] = min_m[f].min(d);
                    let k = i * n + j;
                    pair_min[k] = pair_min[k].min(d);
                }
            }
        }
        let pairs: Vec<(usize, usize, f64)> = (0..n)
            .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
            .map(|(i, j)| (i, j, pair_min[i * n + j]))
            .collect();
        Distances {
            nearest_m,
            min_m,
            closest_pairs: closest_three(pairs),
        }
    }

    fn by_grid(trace: &Trace) -> Distances {
        let n = trace.robots;
        let frames = trace.frames();
        let mut nearest_m = vec![vec![f64::INFINITY; frames]; n];
        let mut min_m = vec![f64::INFINITY; frames];
        // Only pairs that ever came within a cell can be among the closest
        // three, unless fewer than three ever did (then see below).
        let mut close: std::collections::BTreeMap<(usize, usize), f64> = std::collections::BTreeMap::new();
        let mut near = Vec::new();
        let dist = |f: usize, i: usize, j: usize| {
            let (a, b) = (trace.at(f, i), trace.at(f, j));
            (a.x_m - b.x_m).hypot(a.y_m - b.y_m)
        };
        for f in 0..frames {
            let grid = swarm_sim::grid::Grid::build(
                DISTANCES_CELL_M,
                (0..n).map(|i| (i, [trace.at(f, i).x_m, trace.at(f, i).y_m])),
            );
            for (i, nearest) in nearest_m.iter_mut().enumerate() {
                let a = trace.at(f, i);
                grid.near([a.x_m, a.y_m], &mut near);
                let mut best = f64::INFINITY;
                for &j in near.iter().filter(|&&j| j != i) {
                    let d = dist(f, i, j);
                    best = best.min(d);
                    if d <= DISTANCES_CELL_M {
                        let e = close.entry((i.min(j), i.max(j))).or_insert(f64::INFINITY);
                        *e = e.min(d);
                    }
                }
                // Every robot within a cell is a candidate; past that, the
                // nearest may be anywhere.
                if best > DISTANCES_CELL_M {
                    best = (0..n).filter(|&j| j != i).map(|j| dist(f, i, j)).fold(best, f64::min);
                }
                nearest[f] = best;
                min_m[f] = min_m[f].min(best);
            }
        }
        let closest_pairs = if close.len() >= 3 {
            closest_three(close.into_iter().map(|((i, j), d)| (i, j, d)).collect())
        } else {
            // A sparse swarm: every pair, one at a time, without a table.
            let mut all = Vec::new();
            for i in 0..n {
                for j in i + 1..n {
                    all.push((i, j, (0..frames).map(|f| dist(f, i, j)).fold(f64::INFINITY, f64::min)));
                    if all.len() > 64 {
                        all = closest_three(all);
                    }
                }
            }
            closest_three(all)
        };
        Distances {
            nearest_m,
            min_m,
            closest_pairs,
        }
    }
}

/// The time axis over samples at `t_s` (not empty): first to last, or one
/// second from the first when there is only one time.
fn time_range(t_s: &[f64]) -> (f64, f64) {
    let (first, last) = (t_s[0], t_s[t_s.len() - 1]);
    if last > first {
        (first, last)
    } else {
        (first, first + 1.0)
    }
}

/// The three pairs with the smallest distance; ties broken by ids, so the
/// choice is deterministic.
fn closest_three(mut pairs: Vec<(usize, usize, f64)>) -> Vec<(usize, usize, f64)> {
    pairs.sort_by(|a, b| a.2.total_cmp(&b.2).then(a.0.cmp(&b.0)).then(a.1.cmp(&b.1)));
    pairs.truncate(3);
    pairs
}

/// Figs. 5h, 12h, 13e, with r dashed.
fn distance_panel(trace: &Trace, info: &RunInfo, head: &str) -> Panel {
    let d = Distances::new(trace);
    let t = &trace.t_s;
    let series = |v: &[f64]| -> Vec<(f64, f64)> { t.iter().copied().zip(v.iter().copied()).collect() };
    // With one robot there are no pairs: every distance is infinite, nothing is drawn.
    let mut lines: Vec<Line> = d
        .nearest_m
        .iter()
        .filter(|_| trace.robots >= 2)
        .map(|v| Line {
            points: series(v),
            ink: Ink::Grey,
        })
        .collect();
    let y_hi = d
        .nearest_m
        .iter()
        .flatten()
        .copied()
        .filter(|v| v.is_finite())
        .fold(info.avoidance_radius_m, f64::max);
    if trace.robots >= 2 {
        lines.push(Line {
            points: series(&d.min_m),
            ink: Ink::Dark,
        });
    }
    for &(i, j, _) in &d.closest_pairs {
        let v: Vec<f64> = (0..trace.frames())
            .map(|f| {
                let (a, b) = (trace.at(f, i), trace.at(f, j));
                (a.x_m - b.x_m).hypot(a.y_m - b.y_m)
            })
            .collect();
        lines.push(Line {
            points: series(&v),
            ink: Ink::Black,
        });
    }
    let pairs = d
        .closest_pairs
        .iter()
        .map(|&(i, j, m)| {
            let id = |k: usize| trace.ids.get(k).copied().unwrap_or(k);
            format!("{}–{} ({m:.2} m)", id(i), id(j))
        })
        .collect::<Vec<_>>()
        .join(", ");
    let n = trace.robots;
    let r = info.collision_radius_m;
    Panel {
        stem: "fig-h-distances".into(),
        title: if trace.has_every_robot() {
            format!("{head}: (h) distances between robots")
        } else {
            format!("{head}: (h) distances between the traced robots")
        },
        x_desc: "t [s]".into(),
        y_desc: "distance [m]".into(),
        x_range: time_range(t),
        y_range: (0.0, 1.05 * y_hi),
        equal_aspect: false,
        size_px: TIME_SERIES_PX,
        lines,
        ref_lines: vec![RefLine::dashed(r)],
        legend: vec![
            (
                format!("each robot to its nearest neighbour ({n})"),
                Mark::Line(Ink::Grey),
            ),
            (
                format!("minimum over all {} pairs", n * n.saturating_sub(1) / 2),
                Mark::Line(Ink::Dark),
            ),
            (format!("closest pairs: {pairs}"), Mark::Line(Ink::Black)),
            (format!("r = {r:.2} m (collision radius)"), Mark::Dashed(BLACK)),
        ],
        categories: Vec::new(),
        markers: Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_sim::trace::Sample;

    /// `robots` robots over `frames` frames, scattered: some close pairs,
    /// some robots alone farther than a cell from anyone.
    fn scattered(robots: usize, frames: usize) -> Trace {
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut rnd = |scale: f64| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 * scale
        };
        let mut samples = Vec::new();
        for _ in 0..frames {
            for i in 0..robots {
                // Every tenth robot far out, alone.
                let spread = if i % 10 == 0 { 2_000.0 } else { 60.0 };
                samples.push(Sample {
                    x_m: rnd(spread),
                    y_m: rnd(spread),
                    ..Sample::default()
                });
            }
        }
        Trace {
            robots,
            ids: (0..robots).collect(),
            t_s: (0..frames).map(|f| f as f64).collect(),
            samples,
        }
    }

    #[test]
    fn test_distances_by_grid_are_the_all_pairs_distances() {
        let t = scattered(DISTANCES_ALL_PAIRS_MAX + 44, 3);
        let (grid, all) = (Distances::by_grid(&t), Distances::all_pairs(&t));
        assert_eq!(grid, all);
        assert_eq!(Distances::new(&t), grid);
        // A sparse swarm, where fewer than three pairs ever come within a cell.
        let sparse = Trace {
            samples: t
                .samples
                .iter()
                .map(|s| Sample {
                    x_m: s.x_m * 100.0,
                    y_m: s.y_m * 100.0,
                    ..*s
                })
                .collect(),
            ..t.clone()
        };
        assert_eq!(Distances::by_grid(&sparse), Distances::all_pairs(&sparse));
    }
}
