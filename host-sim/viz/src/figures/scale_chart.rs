//! `scale.png` / `scale.svg`: wall time per simulated second against the
//! number of robots, on log-log axes (log10 of both), one line with the
//! exchange on and one with it off, each labelled with its fitted slope
//! (`swarm_sim::scale::fitted_slope`, over N ≥ 1000). The dashed line at 0
//! is real time: below it the simulator is faster than the swarm.

use super::FigureError;
use super::plot::{Ink, Line, Mark, Panel, RefLine};
use plotters::style::RGBColor;
use std::path::{Path, PathBuf};
use swarm_sim::scale::{ScaleRow, fitted_slope};

const REAL_TIME: RGBColor = RGBColor(200, 30, 30);

/// Writes `scale.png` and `scale.svg` in `dir`.
pub fn write(dir: &Path, rows: &[ScaleRow]) -> Result<[PathBuf; 2], FigureError> {
    panel(rows).write(dir)
}

/// The rows of one setting, by N, as log10 points.
fn series(rows: &[ScaleRow], exchange: bool) -> Vec<(f64, f64)> {
    let mut v: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.exchange == exchange && r.wall_s > 0.0)
        .map(|r| ((r.robots as f64).log10(), r.wall_per_simulated_s().log10()))
        .collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    v
}

/// The legend text of one setting, with its slope over N ≥ 1000.
fn label(rows: &[ScaleRow], exchange: bool) -> String {
    let big: Vec<&ScaleRow> = rows
        .iter()
        .filter(|r| r.exchange == exchange && r.robots >= 1000)
        .collect();
    let what = if exchange { "exchange on" } else { "exchange off" };
    match fitted_slope(&big) {
        Some(s) => format!("{what}: slope {s:.2} over N ≥ 1000"),
        None => what.to_string(),
    }
}

/// The chart as a panel.
pub fn panel(rows: &[ScaleRow]) -> Panel {
    let (on, off) = (series(rows, true), series(rows, false));
    let all = on.iter().chain(&off);
    let (mut x_lo, mut x_hi, mut y_lo, mut y_hi) = (f64::MAX, f64::MIN, 0.0f64, 0.0f64);
    for &(x, y) in all {
        (x_lo, x_hi, y_lo, y_hi) = (x_lo.min(x), x_hi.max(x), y_lo.min(y), y_hi.max(y));
    }
    if x_lo > x_hi {
        (x_lo, x_hi) = (1.0, 4.0);
    }
    let markers = on.iter().chain(&off).copied().collect();
    Panel {
        stem: "scale".into(),
        title: "Wall time per simulated second against swarm size (log-log)".into(),
        x_desc: "log10 robots".into(),
        y_desc: "log10 wall s per simulated s".into(),
        x_range: (x_lo - 0.1, x_hi + 0.1),
        y_range: (y_lo - 0.3, y_hi + 0.9),
        equal_aspect: false,
        size_px: (960, 600),
        lines: vec![
            Line {
                points: on,
                ink: Ink::Bold,
            },
            Line {
                points: off,
                ink: Ink::Grey,
            },
        ],
        ref_lines: vec![RefLine {
            y: 0.0,
            x_span: None,
            label: Some("real time".into()),
            colour: REAL_TIME,
        }],
        legend: vec![
            (label(rows, true), Mark::Line(Ink::Bold)),
            (label(rows, false), Mark::Line(Ink::Grey)),
            ("real time (1 wall s per simulated s)".into(), Mark::Dashed(REAL_TIME)),
        ],
        categories: Vec::new(),
        markers,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(robots: usize, exchange: bool, wall_s: f64) -> ScaleRow {
        ScaleRow {
            robots,
            exchange,
            simulated_s: 2.0,
            wall_s,
            swaps: 0,
            late_wall_s: None,
            late_simulated_s: None,
            runs_wall_s: Vec::new(),
            heard: 0,
            first_goal_m: None,
        }
    }

    #[test]
    fn test_panel_plots_both_settings_in_log_space_with_their_slopes() {
        let rows = [
            row(1_000, true, 2.0),
            row(10_000, true, 40.0),
            row(1_000, false, 0.4),
            row(10_000, false, 4.0),
        ];
        let p = panel(&rows);
        assert_eq!(p.lines[0].points, [(3.0, 0.0), (4.0, 20f64.log10())]);
        assert_eq!(p.lines[1].points.len(), 2);
        assert!(p.legend[0].0.contains("slope 1.30"), "{}", p.legend[0].0);
        assert!(p.legend[1].0.contains("slope 1.00"), "{}", p.legend[1].0);
    }
}
