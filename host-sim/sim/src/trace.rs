//! Reading a run back from its folder: `trace.csv` and `events.csv`, as
//! `host-sim run` writes them (see `World::run` and `main.rs`).
//!
//! The reader is strict: the header must be exactly the one written, every
//! row must have every column, rows come grouped by time with robot ids in
//! ascending order from 0 (all of 0..N, or every k-th with
//! `sim.trace_robot_stride = k`), and every frame has the same ids. Anything else is a
//! [`ReadError`] naming the file, the line and the column, never a panic:
//! figures and the viewer are made from these files, so a hand-edited or cut
//! file must fail in a way a person can act on.

use std::fmt;
use std::path::{Path, PathBuf};

/// The header `World::run` writes; the reader accepts no other.
pub const TRACE_HEADER: &str = "t,id,x,y,theta,x_d,y_d,v,omega,omega_r,omega_l,freeze";
/// The header `host-sim run` writes for committed swaps.
pub const EVENTS_HEADER: &str = "t,kind,robot,peer,old_goal,new_goal";

/// A run folder file that cannot be used.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadError {
    /// The file at fault.
    pub path: PathBuf,
    /// 1-based line number; 0 when the file as a whole is at fault (cannot be opened, empty).
    pub line: usize,
    /// What is wrong.
    pub message: String,
}

impl ReadError {
    /// An error at `line` of `path`.
    fn at(path: &Path, line: usize, message: String) -> Self {
        ReadError {
            path: path.to_path_buf(),
            line,
            message,
        }
    }
}

impl fmt::Display for ReadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line == 0 {
            write!(f, "{}: {}", self.path.display(), self.message)
        } else {
            write!(f, "{}:{}: {}", self.path.display(), self.line, self.message)
        }
    }
}

impl std::error::Error for ReadError {}

/// One robot at one trace sample: a row of `trace.csv`. The default is a
/// robot at rest at the origin, heading along x, with its goal there too.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    /// Position x.
    pub x_m: f64,
    /// Position y.
    pub y_m: f64,
    /// Heading θ, unwrapped (continuous), as integrated by the plant.
    pub theta_rad: f64,
    /// The goal the controller tracked, x_d (eq. 2 with the current permutation).
    pub x_d_m: f64,
    /// The goal the controller tracked, y_d.
    pub y_d_m: f64,
    /// Applied linear velocity v (eq. 16, after Assumption 3 and eqs. 41–43).
    pub v_mps: f64,
    /// Applied angular velocity ω.
    pub omega_radps: f64,
    /// Right wheel speed sent to the motor.
    pub omega_r_radps: f64,
    /// Left wheel speed sent to the motor.
    pub omega_l_radps: f64,
    /// Frozen (Assumption 2).
    pub frozen: bool,
}

/// A whole `trace.csv`: `frames × robots` samples, frame-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// Robots traced: N, or ⌈N / k⌉ with `sim.trace_robot_stride = k`.
    /// Every index named `id` below is a position among them (0..robots);
    /// [`Trace::ids`] gives each its robot id.
    pub robots: usize,
    /// The robot id of each traced position, ascending from 0.
    pub ids: Vec<usize>,
    /// The time of each frame.
    pub t_s: Vec<f64>,
    /// `samples[frame * robots + id]`.
    pub samples: Vec<Sample>,
}

impl Trace {
    /// Every robot of the run is traced (no `sim.trace_robot_stride`): each
    /// position is its robot's id.
    pub fn has_every_robot(&self) -> bool {
        self.ids.iter().enumerate().all(|(k, &id)| k == id)
    }

    /// Number of frames (trace samples per robot).
    pub fn frames(&self) -> usize {
        self.t_s.len()
    }

    /// Robot `id` at frame `frame`. Panics if out of range, as slice indexing does.
    pub fn at(&self, frame: usize, id: usize) -> &Sample {
        &self.samples[frame * self.robots + id]
    }

    /// Every frame's sample of robot `id`, with its time.
    pub fn robot(&self, id: usize) -> impl Iterator<Item = (f64, &Sample)> + '_ {
        self.t_s.iter().enumerate().map(move |(f, t)| (*t, self.at(f, id)))
    }

    /// Reads `trace.csv`.
    pub fn load(path: &Path) -> Result<Trace, ReadError> {
        let text = read(path)?;
        Trace::parse(path, &text)
    }

    /// Parses the text of a trace file; `path` is only used in errors.
    pub fn parse(path: &Path, text: &str) -> Result<Trace, ReadError> {
        let fail = |line: usize, message: String| ReadError::at(path, line, message);
        let lines = body(path, text, TRACE_HEADER)?;
        let columns: Vec<&str> = TRACE_HEADER.split(',').collect();
        let mut t_s: Vec<f64> = Vec::new();
        let mut samples = Vec::new();
        // Robots in the frame being read; the first complete frame fixes N.
        let mut in_frame = 0usize;
        let mut robots: Option<usize> = None;
        let mut ids: Vec<usize> = Vec::new();
        let mut last_line = 1;
        for (line, row) in lines {
            last_line = line;
            let Some(fields) = split_row(path, line, row, TRACE_HEADER)? else {
                continue;
            };
            let num = |k: usize| -> Result<f64, ReadError> {
                let v: f64 = fields[k].trim().parse().map_err(|_| {
                    fail(
                        line,
                        format!("column `{}`: cannot parse `{}` as a number", columns[k], fields[k]),
                    )
                })?;
                if v.is_finite() {
                    Ok(v)
                } else {
                    Err(fail(
                        line,
                        format!("column `{}`: `{}` is not finite", columns[k], fields[k]),
                    ))
                }
            };
            let t = num(0)?;
            let id: usize = fields[1]
                .trim()
                .parse()
                .map_err(|_| fail(line, format!("column `id`: cannot parse `{}` as a robot id", fields[1])))?;
            let frozen = match fields[11].trim() {
                "0" => false,
                "1" => true,
                other => return Err(fail(line, format!("column `freeze`: expected 0 or 1, found `{other}`"))),
            };
            // Rows are grouped by time, robot 0 first: id 0 opens a frame. The
            // first frame fixes the traced ids (ascending: every robot, or
            // every k-th with `sim.trace_robot_stride`); every frame repeats them.
            if id == 0 {
                if let Some(&prev) = t_s.last() {
                    if robots.is_none() {
                        robots = Some(in_frame);
                    }
                    if Some(in_frame) != robots {
                        return Err(fail(
                            line - 1,
                            format!(
                                "frame at t = {prev} has {in_frame} robots, earlier frames have {}",
                                robots.unwrap_or(0)
                            ),
                        ));
                    }
                    if t <= prev {
                        return Err(fail(
                            line,
                            format!("time {t} does not increase (previous frame at {prev})"),
                        ));
                    }
                }
                t_s.push(t);
                in_frame = 0;
            } else if t_s.is_empty() {
                return Err(fail(line, format!("first row has robot id {id}, expected 0")));
            }
            if let Some(n) = robots {
                match ids.get(in_frame) {
                    None => return Err(fail(line, format!("robot id {id} but earlier frames have {n} robots"))),
                    Some(&expected) if id != expected => {
                        return Err(fail(line, format!("robot id {id} out of order, expected {expected}")));
                    }
                    Some(_) => {}
                }
            } else {
                // The writer traces 0, k, 2k, …: the second row fixes k.
                let expected = match ids.as_slice() {
                    [_, k, ..] => Some(ids.len() * k),
                    _ => None,
                };
                match (expected, ids.last()) {
                    (Some(e), _) if id != e => {
                        return Err(fail(line, format!("robot id {id} out of order, expected {e}")));
                    }
                    (None, Some(&last)) if id <= last => {
                        return Err(fail(
                            line,
                            format!("robot id {id} out of order, expected more than {last}"),
                        ));
                    }
                    _ => ids.push(id),
                }
            }
            if t != *t_s.last().unwrap_or(&t) {
                return Err(fail(
                    line,
                    format!("time {t} differs from the frame's time {}", t_s.last().unwrap_or(&t)),
                ));
            }
            samples.push(Sample {
                x_m: num(2)?,
                y_m: num(3)?,
                theta_rad: num(4)?,
                x_d_m: num(5)?,
                y_d_m: num(6)?,
                v_mps: num(7)?,
                omega_radps: num(8)?,
                omega_r_radps: num(9)?,
                omega_l_radps: num(10)?,
                frozen,
            });
            in_frame += 1;
        }
        if t_s.is_empty() {
            return Err(fail(0, "no rows after the header".into()));
        }
        let robots = robots.unwrap_or(in_frame);
        if in_frame != robots {
            return Err(fail(
                last_line,
                format!("last frame has {in_frame} robots, earlier frames have {robots} (file cut short?)"),
            ));
        }
        Ok(Trace {
            robots,
            ids,
            t_s,
            samples,
        })
    }
}

/// One committed goal swap: a row of `events.csv`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SwapEvent {
    /// Commit time.
    pub t_s: f64,
    /// The robot that recorded the commit.
    pub robot: usize,
    /// Its partner.
    pub peer: usize,
    /// Goal index before.
    pub old_goal: usize,
    /// Goal index after.
    pub new_goal: usize,
}

/// Reads `events.csv`.
pub fn load_events(path: &Path) -> Result<Vec<SwapEvent>, ReadError> {
    let text = read(path)?;
    parse_events(path, &text)
}

/// Parses the text of an events file; `path` is only used in errors.
pub fn parse_events(path: &Path, text: &str) -> Result<Vec<SwapEvent>, ReadError> {
    let fail = |line: usize, message: String| ReadError::at(path, line, message);
    let lines = body(path, text, EVENTS_HEADER)?;
    let columns: Vec<&str> = EVENTS_HEADER.split(',').collect();
    let mut out = Vec::new();
    for (line, row) in lines {
        let Some(fields) = split_row(path, line, row, EVENTS_HEADER)? else {
            continue;
        };
        if fields[1] != "swap" {
            // Other kinds may be appended later; the viewer only flashes swaps.
            continue;
        }
        let t_s: f64 = fields[0]
            .parse()
            .ok()
            .filter(|t: &f64| t.is_finite())
            .ok_or_else(|| fail(line, format!("column `t`: cannot parse `{}` as a time", fields[0])))?;
        let int = |k: usize| -> Result<usize, ReadError> {
            fields[k].parse().map_err(|_| {
                fail(
                    line,
                    format!("column `{}`: cannot parse `{}` as an index", columns[k], fields[k]),
                )
            })
        };
        out.push(SwapEvent {
            t_s,
            robot: int(2)?,
            peer: int(3)?,
            old_goal: int(4)?,
            new_goal: int(5)?,
        });
    }
    Ok(out)
}

fn read(path: &Path) -> Result<String, ReadError> {
    std::fs::read_to_string(path).map_err(|e| ReadError::at(path, 0, format!("cannot read: {e}")))
}

/// The lines of `text` after its header, numbered from 1 and without a
/// trailing `\r`; an error unless the header is `header`.
fn body<'a>(path: &Path, text: &'a str, header: &str) -> Result<impl Iterator<Item = (usize, &'a str)>, ReadError> {
    let mut lines = text.lines().enumerate().map(|(k, l)| (k + 1, l.trim_end_matches('\r')));
    check_header(path, lines.next(), header)?;
    Ok(lines)
}

/// The fields of data row `row` (at `line`) of a file whose header is
/// `header`: `None` for an empty row, an error if it has the wrong number
/// of columns.
fn split_row<'a>(path: &Path, line: usize, row: &'a str, header: &str) -> Result<Option<Vec<&'a str>>, ReadError> {
    if row.is_empty() {
        return Ok(None);
    }
    let fields: Vec<&str> = row.split(',').collect();
    let columns = header.split(',').count();
    if fields.len() != columns {
        let message = format!("expected {columns} columns ({header}), found {}", fields.len());
        return Err(ReadError::at(path, line, message));
    }
    Ok(Some(fields))
}

fn check_header(path: &Path, first: Option<(usize, &str)>, expected: &str) -> Result<(), ReadError> {
    match first {
        Some((_, h)) if h == expected => Ok(()),
        Some((line, h)) => Err(ReadError::at(
            path,
            line,
            format!("header is `{h}`, expected `{expected}`"),
        )),
        None => Err(ReadError::at(path, 0, "file is empty (no header)".into())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> &'static Path {
        Path::new("run/trace.csv")
    }

    fn row(t: f64, id: usize) -> String {
        format!("{t:.2},{id},1.0,2.0,0.5,3.0,4.0,0.1,0.2,8.0,7.0,0\n")
    }

    #[test]
    fn test_trace_two_frames_two_robots() {
        let text = format!(
            "{TRACE_HEADER}\n{}{}{}{}",
            row(0.0, 0),
            row(0.0, 1),
            row(0.1, 0),
            row(0.1, 1)
        );
        let t = Trace::parse(p(), &text).unwrap();
        assert_eq!(t.robots, 2);
        assert!(t.has_every_robot());
        assert_eq!(t.frames(), 2);
        assert_eq!(t.t_s, vec![0.0, 0.1]);
        assert_eq!(t.at(1, 1).omega_l_radps, 7.0);
        assert!(!t.at(0, 0).frozen);
    }

    #[test]
    fn test_trace_garbled_number_names_line_and_column() {
        let text = format!("{TRACE_HEADER}\n{}0.00,1,1.0,abc,0,0,0,0,0,0,0,0\n", row(0.0, 0));
        let e = Trace::parse(p(), &text).unwrap_err();
        assert_eq!(e.line, 3);
        assert!(e.to_string().contains("run/trace.csv:3"), "{e}");
        assert!(e.message.contains("column `y`"), "{e}");
    }

    #[test]
    fn test_trace_cut_short_is_an_error() {
        let text = format!("{TRACE_HEADER}\n{}{}{}", row(0.0, 0), row(0.0, 1), row(0.1, 0));
        let e = Trace::parse(p(), &text).unwrap_err();
        assert_eq!(e.line, 4);
        assert!(e.message.contains("cut short"), "{e}");
    }

    #[test]
    fn test_trace_wrong_header_and_empty() {
        let e = Trace::parse(p(), "t,id,x\n").unwrap_err();
        assert_eq!(e.line, 1);
        let e = Trace::parse(p(), "").unwrap_err();
        assert_eq!(e.line, 0);
        let e = Trace::parse(p(), &format!("{TRACE_HEADER}\n")).unwrap_err();
        assert!(e.message.contains("no rows"), "{e}");
    }

    #[test]
    fn test_trace_short_row_and_bad_freeze() {
        let text = format!("{TRACE_HEADER}\n0.00,0,1,2\n");
        assert!(Trace::parse(p(), &text).unwrap_err().message.contains("columns"));
        let text = format!("{TRACE_HEADER}\n0.00,0,1,2,0,0,0,0,0,0,0,2\n");
        assert!(Trace::parse(p(), &text).unwrap_err().message.contains("freeze"));
    }

    #[test]
    fn test_trace_of_every_third_robot_keeps_its_ids() {
        let text = format!(
            "{TRACE_HEADER}\n{}{}{}{}{}{}",
            row(0.0, 0),
            row(0.0, 3),
            row(0.0, 6),
            row(0.1, 0),
            row(0.1, 3),
            row(0.1, 6)
        );
        let t = Trace::parse(p(), &text).unwrap();
        assert_eq!((t.robots, t.frames()), (3, 2));
        assert_eq!(t.ids, vec![0, 3, 6]);
        assert!(!t.has_every_robot());
        // A later frame must repeat the first frame's ids.
        let text = format!(
            "{TRACE_HEADER}\n{}{}{}{}",
            row(0.0, 0),
            row(0.0, 3),
            row(0.1, 0),
            row(0.1, 2)
        );
        let e = Trace::parse(p(), &text).unwrap_err();
        assert!(e.message.contains("robot id 2 out of order, expected 3"), "{e}");
    }

    #[test]
    fn test_trace_ids_out_of_order() {
        let text = format!("{TRACE_HEADER}\n{}{}{}", row(0.0, 0), row(0.0, 2), row(0.0, 1));
        assert!(Trace::parse(p(), &text).unwrap_err().message.contains("out of order"));
        let text = format!("{TRACE_HEADER}\n{}{}{}", row(0.0, 0), row(0.0, 1), row(0.0, 1));
        assert!(Trace::parse(p(), &text).unwrap_err().message.contains("out of order"));
        // A row missing from the first frame: ids 0, 1, 3 are no stride.
        let text = format!("{TRACE_HEADER}\n{}{}{}", row(0.0, 0), row(0.0, 1), row(0.0, 3));
        let e = Trace::parse(p(), &text).unwrap_err();
        assert!(e.message.contains("robot id 3 out of order, expected 2"), "{e}");
        assert_eq!(e.line, 4);
        let text = format!("{TRACE_HEADER}\n{}", row(0.0, 1));
        assert!(Trace::parse(p(), &text).unwrap_err().message.contains("expected 0"));
    }

    #[test]
    fn test_events_parse_and_errors() {
        let q = Path::new("run/events.csv");
        let ev = parse_events(q, &format!("{EVENTS_HEADER}\n0.01,swap,11,6,19,32\n")).unwrap();
        assert_eq!(
            ev,
            vec![SwapEvent {
                t_s: 0.01,
                robot: 11,
                peer: 6,
                old_goal: 19,
                new_goal: 32
            }]
        );
        let e = parse_events(q, &format!("{EVENTS_HEADER}\n0.01,swap,x,6,19,32\n")).unwrap_err();
        assert_eq!(e.line, 2);
        assert!(e.message.contains("column `robot`"), "{e}");
    }
}
