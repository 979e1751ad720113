//! One panel as data ([`Panel`]), and its drawing with plotters to PNG and SVG.
//!
//! The figures are described first (lines, reference lines, ranges, labels)
//! and drawn after, by one generic function for both backends, so the PNG and
//! the SVG of a panel cannot disagree.
//!
//! Fonts: no system font is looked up. `host-sim/assets/DejaVuSans.ttf` is
//! compiled in and registered with plotters' `ab_glyph` font table under the
//! family `sans-serif` the first time a panel is drawn ([`register_font`]).

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};
use std::sync::Once;

use super::FigureError;

/// DejaVu Sans 2.37 from Debian's fonts-dejavu-core; licence in assets/DejaVuSans-LICENSE.txt.
static FONT_TTF: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
/// The family name the panels ask for.
pub const FONT_FAMILY: &str = "sans-serif";

static REGISTER: Once = Once::new();

/// Registers the embedded font with plotters (once per process; later calls do nothing).
pub fn register_font() {
    REGISTER.call_once(|| {
        // The bytes are a valid TrueType file checked in with the source; a
        // failure here is a build defect, caught by the tests that draw.
        if plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, FONT_TTF).is_err() {
            eprintln!("warning: embedded font assets/DejaVuSans.ttf did not load; text will be missing");
        }
    });
}

/// How a line is drawn. The paper's figures use two inks: the three chosen
/// robots (or pairs) in black, everything else in grey.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ink {
    /// The 45 robots (or 1128 pairs) not singled out.
    Grey,
    /// The chosen robots or pairs.
    Black,
    /// A summary line (the minimum over all pairs), drawn thicker than grey.
    Dark,
    /// A thick black line (the median of a box plot).
    Bold,
}

impl Ink {
    fn style(self) -> ShapeStyle {
        match self {
            Ink::Grey => RGBColor(175, 175, 175).stroke_width(1),
            Ink::Black => BLACK.stroke_width(1),
            Ink::Dark => RGBColor(90, 90, 90).stroke_width(2),
            Ink::Bold => BLACK.stroke_width(3),
        }
    }
}

/// The sample drawn beside a legend entry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mark {
    /// A solid line in this ink.
    Line(Ink),
    /// A dashed line in this colour, as [`RefLine`]s are drawn.
    Dashed(RGBColor),
}

/// A polyline in data coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    /// Points in data coordinates, in drawing order.
    pub points: Vec<(f64, f64)>,
    /// Its ink.
    pub ink: Ink,
}

/// A dashed horizontal reference line (r, ±ω_max, a value the paper reports).
#[derive(Debug, Clone, PartialEq)]
pub struct RefLine {
    /// Its y value.
    pub y: f64,
    /// From where to where on x; `None`: across the whole plot.
    pub x_span: Option<(f64, f64)>,
    /// Text drawn just above its left end.
    pub label: Option<String>,
    /// Its colour.
    pub colour: RGBColor,
}

impl RefLine {
    /// Black, dashed, across the plot, unlabelled: the paper's r line.
    pub fn dashed(y: f64) -> Self {
        RefLine {
            y,
            x_span: None,
            label: None,
            colour: BLACK,
        }
    }
}

/// One panel of a figure.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// File name without extension, e.g. `fig-b-x`.
    pub stem: String,
    /// Title drawn above the plot.
    pub title: String,
    /// x-axis label, with its unit.
    pub x_desc: String,
    /// y-axis label, with its unit.
    pub y_desc: String,
    /// Data range on x.
    pub x_range: (f64, f64),
    /// Data range on y; lines are clipped to it.
    pub y_range: (f64, f64),
    /// Scale x and y alike (paths in the plane): the ranges are widened to fit.
    pub equal_aspect: bool,
    /// Image size in pixels.
    pub size_px: (u32, u32),
    /// Lines, drawn in order (grey first so black stays on top).
    pub lines: Vec<Line>,
    /// Dashed reference lines.
    pub ref_lines: Vec<RefLine>,
    /// Legend entries: text and how its sample is drawn.
    pub legend: Vec<(String, Mark)>,
    /// Category names for x = 0, 1, 2, ... (a bar or box chart); empty: numeric x labels.
    pub categories: Vec<String>,
    /// Small cross markers (individual runs of a box chart).
    pub markers: Vec<(f64, f64)>,
}

const MARGIN_PX: i32 = 12;
const X_LABEL_AREA_PX: i32 = 48;
const Y_LABEL_AREA_PX: i32 = 72;
const TITLE_PT: f64 = 19.0;
const DESC_PT: f64 = 16.0;
const TICK_PT: f64 = 14.0;
const LEGEND_PT: f64 = 14.0;

impl Panel {
    /// Writes `<stem>.png` and `<stem>.svg` in `dir`; returns both paths.
    pub fn write(&self, dir: &Path) -> Result<[PathBuf; 2], FigureError> {
        register_font();
        let (w, h) = self.size_px;
        let png_path = dir.join(format!("{}.png", self.stem));
        let svg_path = dir.join(format!("{}.svg", self.stem));

        let mut rgb = vec![0u8; w as usize * h as usize * 3];
        {
            let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
            draw(&root, self).map_err(|e| FigureError::draw(&png_path, e))?;
            root.present().map_err(|e| FigureError::draw(&png_path, e))?;
        }
        let png = encode_png(&rgb, (w, h)).map_err(|e| FigureError::draw(&png_path, e))?;
        swarm_sim::outputs::write_atomic(&png_path, &png).map_err(|e| FigureError::write(&png_path, e))?;

        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
            draw(&root, self).map_err(|e| FigureError::draw(&svg_path, e))?;
            root.present().map_err(|e| FigureError::draw(&svg_path, e))?;
        }
        swarm_sim::outputs::write_atomic(&svg_path, svg.as_bytes()).map_err(|e| FigureError::write(&svg_path, e))?;
        Ok([png_path, svg_path])
    }
}

/// PNG, 8-bit RGB, one fixed deflate setting: the same pixels always give the same bytes.
fn encode_png(rgb: &[u8], (w, h): (u32, u32)) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Fast);
        let mut writer = enc.write_header()?;
        writer.write_image_data(rgb)?;
    }
    Ok(out)
}

fn font(pt: f64) -> FontDesc<'static> {
    (FONT_FAMILY, pt).into_font()
}

/// Draws `p` on `root`: the one drawing routine for both backends.
fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    p: &Panel,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let area = root.margin(MARGIN_PX, MARGIN_PX, MARGIN_PX, MARGIN_PX + 8);
    let area = area.titled(&p.title, font(TITLE_PT))?;
    let (aw, ah) = area.dim_in_pixel();
    let plot_px = (
        (aw as i32 - Y_LABEL_AREA_PX).max(1) as f64,
        (ah as i32 - X_LABEL_AREA_PX).max(1) as f64,
    );
    let (x_range, y_range) = if p.equal_aspect {
        equal_aspect(p.x_range, p.y_range, plot_px)
    } else {
        (p.x_range, p.y_range)
    };
    let mut chart = ChartBuilder::on(&area)
        .x_label_area_size(X_LABEL_AREA_PX)
        .y_label_area_size(Y_LABEL_AREA_PX)
        .build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)?;
    let categories = |x: &f64| {
        let k = x.round();
        if (x - k).abs() < 1e-6 && k >= 0.0 {
            p.categories.get(k as usize).cloned().unwrap_or_default()
        } else {
            String::new()
        }
    };
    let mut mesh = chart.configure_mesh();
    mesh.x_label_formatter(&tick).y_label_formatter(&tick);
    if !p.categories.is_empty() {
        mesh.x_label_formatter(&categories).disable_x_mesh();
    }
    mesh.x_desc(p.x_desc.as_str())
        .y_desc(p.y_desc.as_str())
        .axis_desc_style(font(DESC_PT))
        .label_style(font(TICK_PT))
        .bold_line_style(RGBColor(228, 228, 228))
        .light_line_style(TRANSPARENT)
        .x_labels(8)
        .y_labels(8)
        .draw()?;

    for line in &p.lines {
        let style = line.ink.style();
        for piece in clip(&line.points, x_range, y_range) {
            let piece = dedup_pixels(&piece, |pt| chart.backend_coord(pt));
            if piece.len() >= 2 {
                chart.draw_series(std::iter::once(PathElement::new(piece, style)))?;
            }
        }
    }
    for &(x, y) in &p.markers {
        chart.draw_series(std::iter::once(Cross::new((x, y), 4, BLACK.stroke_width(1))))?;
    }
    for r in &p.ref_lines {
        if r.y >= y_range.0 && r.y <= y_range.1 {
            let (x0, x1) = r.x_span.unwrap_or(x_range);
            chart.draw_series(DashedLineSeries::new(
                [(x0, r.y), (x1, r.y)],
                8,
                6,
                r.colour.stroke_width(2),
            ))?;
            if let Some(text) = &r.label {
                let style = font(LEGEND_PT).color(&r.colour).pos(Pos::new(HPos::Left, VPos::Bottom));
                chart.draw_series(std::iter::once(Text::new(text.clone(), (x0, r.y), style)))?;
            }
        }
    }
    if !p.legend.is_empty() {
        for (text, ink) in &p.legend {
            // An empty series carries only the legend entry.
            let anno = chart.draw_series(std::iter::empty::<PathElement<(f64, f64)>>())?;
            match *ink {
                Mark::Line(ink) => {
                    let style = ink.style();
                    anno.label(text.as_str())
                        .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], style));
                }
                Mark::Dashed(colour) => {
                    let style = colour.stroke_width(2);
                    anno.label(text.as_str()).legend(move |(x, y)| {
                        EmptyElement::at((x, y))
                            + PathElement::new([(0, 0), (9, 0)], style)
                            + PathElement::new([(15, 0), (24, 0)], style)
                    });
                }
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font(font(LEGEND_PT))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(120, 120, 120))
            .draw()?;
    }
    Ok(())
}

/// A tick label: `20`, not `20.0`; `0.25`, not `0.25000000000000006`.
fn tick(v: &f64) -> String {
    let r = (v * 1e6).round() / 1e6;
    if r == 0.0 {
        "0".into()
    } else if r == r.trunc() {
        format!("{r:.0}")
    } else {
        format!("{r}")
    }
}

/// Widens one of the ranges so that a metre is as long on x as on y.
fn equal_aspect(x: (f64, f64), y: (f64, f64), plot_px: (f64, f64)) -> ((f64, f64), (f64, f64)) {
    let m_per_px = ((x.1 - x.0) / plot_px.0).max((y.1 - y.0) / plot_px.1);
    let widen = |r: (f64, f64), px: f64| {
        let c = 0.5 * (r.0 + r.1);
        let half = 0.5 * m_per_px * px;
        (c - half, c + half)
    };
    (widen(x, plot_px.0), widen(y, plot_px.1))
}

/// Drops points that land on the same pixel as the point kept before them.
/// The drawn line moves by at most one pixel; a 2000-sample line that stays
/// still after convergence shrinks to a handful of points in the SVG.
fn dedup_pixels(points: &[(f64, f64)], to_px: impl Fn(&(f64, f64)) -> (i32, i32)) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(points.len());
    let mut last_px = None;
    for (k, p) in points.iter().enumerate() {
        let px = to_px(p);
        // Keep the last point too, so the line ends where the data ends.
        if Some(px) != last_px || k + 1 == points.len() {
            out.push(*p);
            last_px = Some(px);
        }
    }
    out
}

/// Cuts a polyline into the pieces inside the box (Liang–Barsky on each
/// segment). plotters clamps points outside the plotting area onto its
/// border, which would draw false flat lines along the edge.
pub fn clip(points: &[(f64, f64)], xr: (f64, f64), yr: (f64, f64)) -> Vec<Vec<(f64, f64)>> {
    let inside = |p: (f64, f64)| p.0 >= xr.0 && p.0 <= xr.1 && p.1 >= yr.0 && p.1 <= yr.1;
    let mut pieces: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    if points.len() == 1 && inside(points[0]) {
        return vec![points.to_vec()];
    }
    for w in points.windows(2) {
        let (a, b) = (w[0], w[1]);
        match clip_segment(a, b, xr, yr) {
            Some((ca, cb)) => {
                if current.last() != Some(&ca) {
                    if !current.is_empty() {
                        pieces.push(std::mem::take(&mut current));
                    }
                    current.push(ca);
                }
                current.push(cb);
                if cb != b {
                    pieces.push(std::mem::take(&mut current));
                }
            }
            None => {
                if !current.is_empty() {
                    pieces.push(std::mem::take(&mut current));
                }
            }
        }
    }
    if !current.is_empty() {
        pieces.push(current);
    }
    pieces
}

fn clip_segment(a: (f64, f64), b: (f64, f64), xr: (f64, f64), yr: (f64, f64)) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let mut t0: f64 = 0.0;
    let mut t1: f64 = 1.0;
    for (p, q) in [(-dx, a.0 - xr.0), (dx, xr.1 - a.0), (-dy, a.1 - yr.0), (dy, yr.1 - a.1)] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    let at = |t: f64| {
        if t == 0.0 {
            a
        } else if t == 1.0 {
            b
        } else {
            (a.0 + t * dx, a.1 + t * dy)
        }
    };
    Some((at(t0), at(t1)))
}

/// `(min, max)` of the values, widened by `pad` of the span on each side; a
/// constant or empty series gets a span of ±1 around its value.
pub fn padded_range(values: impl IntoIterator<Item = f64>, pad: f64) -> (f64, f64) {
    let (lo, hi) = values
        .into_iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if !lo.is_finite() || !hi.is_finite() {
        return (-1.0, 1.0);
    }
    if hi - lo < 1e-9 {
        return (lo - 1.0, hi + 1.0);
    }
    let d = pad * (hi - lo);
    (lo - d, hi + d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_tick_labels() {
        assert_eq!(tick(&20.0), "20");
        assert_eq!(tick(&-0.0), "0");
        assert_eq!(tick(&0.25000000000000006), "0.25");
        assert_eq!(tick(&-2.5), "-2.5");
    }

    #[test]
    fn test_clip_inside_is_unchanged() {
        let pts = vec![(0.0, 0.0), (1.0, 1.0), (2.0, 0.5)];
        assert_eq!(clip(&pts, (0.0, 2.0), (0.0, 1.0)), vec![pts]);
    }

    #[test]
    fn test_clip_excursion_splits_at_the_border() {
        let pts = vec![(0.0, 0.5), (1.0, 1.5), (2.0, 0.5)];
        let pieces = clip(&pts, (0.0, 2.0), (0.0, 1.0));
        assert_eq!(pieces.len(), 2);
        assert_eq!(pieces[0], vec![(0.0, 0.5), (0.5, 1.0)]);
        assert_eq!(pieces[1], vec![(1.5, 1.0), (2.0, 0.5)]);
    }

    #[test]
    fn test_clip_fully_outside_is_empty() {
        assert!(clip(&[(0.0, 5.0), (1.0, 6.0)], (0.0, 2.0), (0.0, 1.0)).is_empty());
    }

    #[test]
    fn test_equal_aspect_gives_equal_scale() {
        let (x, y) = equal_aspect((0.0, 10.0), (0.0, 1.0), (500.0, 250.0));
        assert!(((x.1 - x.0) / 500.0 - (y.1 - y.0) / 250.0).abs() < 1e-12);
        assert_eq!(x, (0.0, 10.0));
    }

    #[test]
    fn test_dedup_keeps_ends() {
        let px = |p: &(f64, f64)| (p.0 as i32, p.1 as i32);
        let pts = vec![(0.0, 0.0), (0.1, 0.0), (0.2, 0.0), (5.0, 0.0)];
        assert_eq!(dedup_pixels(&pts, px), vec![(0.0, 0.0), (5.0, 0.0)]);
        let pts = vec![(0.0, 0.0), (0.1, 0.0)];
        assert_eq!(dedup_pixels(&pts, px), pts);
    }
}
