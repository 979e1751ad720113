//! `compare.png` / `compare.svg`: convergence time of sim1, sim2 and sim3
//! across seeds as box plots, with the paper's values marked.
//!
//! Each box spans the lower to the upper quartile of the converged runs,
//! with the median as a thick line and whiskers to the minimum and maximum;
//! every seed is a cross (×) beside its box. Runs that never converged have no
//! time and are counted under the category name instead. The paper's values
//! are red dashed lines over their box: 115 s for Simulation 1 (Section 4)
//! and "less than 20 s" for Simulation 2 (Section 10), drawn at 20 s as an
//! upper bound; Section 11 gives none for Simulation 3.

use super::FigureError;
use super::plot::{Ink, Line, Mark, Panel, RefLine};
use plotters::style::RGBColor;
use std::path::{Path, PathBuf};
use swarm_sim::compare::Comparison;

/// The paper's convergence times by scenario name, with the label drawn.
const PAPER_S: [(&str, f64, &str); 2] = [
    ("paper-sim1", 115.0, "paper: 115 s"),
    ("paper-sim2", 20.0, "paper: < 20 s"),
];

const PAPER_RED: RGBColor = RGBColor(200, 30, 30);

/// Writes `compare.png` and `compare.svg` in `dir`.
pub fn write(dir: &Path, c: &Comparison) -> Result<[PathBuf; 2], FigureError> {
    panel(c).write(dir)
}

/// Quartiles by linear interpolation between order statistics (type 7).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let h = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// The chart as a panel.
pub fn panel(c: &Comparison) -> Panel {
    let mut lines = Vec::new();
    let mut markers = Vec::new();
    let mut ref_lines = Vec::new();
    let mut categories = Vec::new();
    let mut y_hi: f64 = 0.0;
    for (k, sw) in c.sweeps.iter().enumerate() {
        let x = k as f64;
        let mut times: Vec<f64> = sw.runs.iter().filter_map(|r| r.convergence_time_s).collect();
        times.sort_by(f64::total_cmp);
        categories.push(format!("{} ({}/{} converged)", sw.scenario, times.len(), sw.runs.len()));
        if !times.is_empty() {
            let (min, max) = (times[0], times[times.len() - 1]);
            let (q1, med, q3) = (quantile(&times, 0.25), quantile(&times, 0.5), quantile(&times, 0.75));
            y_hi = y_hi.max(max);
            let (l, r) = (x - 0.12, x + 0.12);
            let black = |points: Vec<(f64, f64)>| Line {
                points,
                ink: Ink::Black,
            };
            lines.push(black(vec![(l, q1), (r, q1), (r, q3), (l, q3), (l, q1)]));
            lines.push(Line {
                points: vec![(l, med), (r, med)],
                ink: Ink::Bold,
            });
            lines.push(black(vec![(x, q3), (x, max)]));
            lines.push(black(vec![(x, q1), (x, min)]));
            lines.push(black(vec![(x - 0.08, max), (x + 0.08, max)]));
            lines.push(black(vec![(x - 0.08, min), (x + 0.08, min)]));
            markers.extend(times.iter().map(|&t| (x + 0.2, t)));
        }
        if let Some((_, t, label)) = PAPER_S.iter().find(|(name, _, _)| *name == sw.scenario) {
            y_hi = y_hi.max(*t);
            ref_lines.push(RefLine {
                y: *t,
                x_span: Some((x - 0.45, x + 0.45)),
                label: Some(label.to_string()),
                colour: PAPER_RED,
            });
        }
    }
    let n = c.sweeps.len().max(1);
    Panel {
        stem: "compare".into(),
        title: format!("Convergence time (all errors < 0.05 m) over seeds 1–{}", c.seeds),
        x_desc: "scenario".into(),
        y_desc: "convergence time [s]".into(),
        x_range: (-0.5, n as f64 - 0.5),
        y_range: (0.0, 1.12 * y_hi.max(1.0)),
        equal_aspect: false,
        size_px: (960, 600),
        lines,
        ref_lines,
        legend: vec![
            (
                "ours: quartiles, median, min–max; × = one seed".into(),
                Mark::Line(Ink::Black),
            ),
            ("the paper's value".into(), Mark::Dashed(PAPER_RED)),
        ],
        categories,
        markers,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_quantile_interpolates() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 1.0), 4.0);
        assert_eq!(quantile(&v, 0.5), 2.5);
        assert_eq!(quantile(&[7.0], 0.25), 7.0);
    }
}
