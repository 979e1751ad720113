//! `viewer.html`: one self-contained page per run that animates the swarm.
//!
//! The page is `assets/viewer.html` with the run packed into a JSON block;
//! it fetches nothing, so it opens from disk with no network. It draws every
//! traced robot (all of them, or every k-th with `sim.trace_robot_stride`;
//! blue, red while frozen, Assumption 2) with its trail, its goal and a link
//! to it, and flashes each committed swap between two traced robots from
//! `events.csv`. Controls: a time slider, play/pause and speed, trail, follow
//! the swarm, robot ids, swap flashes; `?t=SECONDS` or `?frame=N` open it at
//! a given moment (`?play=1`, `?speed=X`, `?follow=0`, `?swaps=0`, `?ids=1`
//! too).
//!
//! For tests, `#status` carries the drawn state in data attributes:
//! `data-frame`, `data-frames`, `data-t` (two decimals), `data-robots` (disks
//! drawn), `data-frozen`, `data-flashing` (swaps within their 1.5 s, drawn
//! or not), `data-playing`.
//!
//! Packing: positions and goals as little-endian i16 in units of `scale_m`
//! (1 mm unless the run spans more than ±32 m), heading wrapped to [−π, π]
//! in units of 1e-4 rad, the freeze flag as one byte; each array base64. That
//! is about 15 bytes per robot and frame: a 200 s, 48-robot run at one frame
//! per 0.1 s (2000 frames) is about 1.4 MB. Longer or larger runs keep every
//! `stride`-th frame so that at most [`MAX_ROBOT_FRAMES`] robot-frames are
//! packed (about 4.5 MB); the page says so when it happens.

use crate::figures::{FigureError, RunInfo, highlighted};
use serde_json::json;
use std::path::{Path, PathBuf};
use swarm_sim::trace::{SwapEvent, Trace};

/// The page, with `__VIEWER_TITLE__` and `__VIEWER_DATA__` to fill.
static TEMPLATE: &str = include_str!("../assets/viewer.html");

/// Robot-frames packed at most; beyond this frames are decimated (≈ 4.5 MB page).
pub const MAX_ROBOT_FRAMES: usize = 300_000;

/// What [`write`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Written {
    /// `dir/viewer.html`.
    pub path: PathBuf,
    /// Its size.
    pub bytes: usize,
    /// Frames packed.
    pub frames: usize,
    /// Every `stride`-th trace frame was packed.
    pub stride: usize,
}

/// Writes `dir/viewer.html`.
pub fn write(dir: &Path, trace: &Trace, events: &[SwapEvent], info: &RunInfo) -> Result<Written, FigureError> {
    let (page, frames, stride) = page(trace, events, info);
    let path = dir.join("viewer.html");
    swarm_sim::outputs::write_atomic(&path, page.as_bytes()).map_err(|e| FigureError::write(&path, e))?;
    Ok(Written {
        path,
        bytes: page.len(),
        frames,
        stride,
    })
}

/// Keep every `stride`-th frame so that frames × robots ≤ [`MAX_ROBOT_FRAMES`].
pub fn stride(frames: usize, robots: usize) -> usize {
    (frames * robots).div_ceil(MAX_ROBOT_FRAMES).max(1)
}

/// The page; also the number of frames packed and the stride.
pub fn page(trace: &Trace, events: &[SwapEvent], info: &RunInfo) -> (String, usize, usize) {
    let n = trace.robots;
    let stride = stride(trace.frames(), n);
    let kept: Vec<usize> = (0..trace.frames()).step_by(stride).collect();
    let max_abs = trace
        .samples
        .iter()
        .flat_map(|s| [s.x_m, s.y_m, s.x_d_m, s.y_d_m])
        .fold(0.0f64, |m, v| m.max(v.abs()));
    // 1 mm, or coarser if the run does not fit in ±32767 of them.
    let scale_m = (max_abs / 32_000.0).max(1e-3);
    let q = |v: f64, scale: f64| (v / scale).round().clamp(-32_767.0, 32_767.0) as i16;
    let mut pos = Vec::with_capacity(kept.len() * n * 4);
    let mut goal = Vec::with_capacity(kept.len() * n * 4);
    let mut theta = Vec::with_capacity(kept.len() * n * 2);
    let mut freeze = Vec::with_capacity(kept.len() * n);
    for &f in &kept {
        for i in 0..n {
            let s = trace.at(f, i);
            pos.extend(q(s.x_m, scale_m).to_le_bytes());
            pos.extend(q(s.y_m, scale_m).to_le_bytes());
            goal.extend(q(s.x_d_m, scale_m).to_le_bytes());
            goal.extend(q(s.y_d_m, scale_m).to_le_bytes());
            let wrapped = s.theta_rad - std::f64::consts::TAU * (s.theta_rad / std::f64::consts::TAU).round();
            theta.extend(q(wrapped, 1e-4).to_le_bytes());
            freeze.push(u8::from(s.frozen));
        }
    }
    let t: Vec<f64> = kept.iter().map(|&f| (trace.t_s[f] * 1000.0).round() / 1000.0).collect();
    // The page draws robots by their position in the trace: a swap is kept
    // when both its robots were traced, and named by those positions.
    let at = |id: usize| trace.ids.binary_search(&id).ok();
    let swaps: Vec<[serde_json::Value; 5]> = events
        .iter()
        .filter_map(|e| Some((e, at(e.robot)?, at(e.peer)?)))
        .map(|(e, robot, peer)| {
            [
                json!(e.t_s),
                json!(robot),
                json!(peer),
                json!(e.old_goal),
                json!(e.new_goal),
            ]
        })
        .collect();
    let data = json!({
        "scenario": info.scenario,
        "seed": info.seed,
        "robots": n,
        "ids": trace.ids,
        "frames": kept.len(),
        "trace_frames": trace.frames(),
        "stride": stride,
        "collision_radius_m": info.collision_radius_m,
        "avoidance_radius_m": info.avoidance_radius_m,
        "highlight": highlighted(n),
        "scale_m": scale_m,
        "t": t,
        "pos": base64(&pos),
        "goal": base64(&goal),
        "theta": base64(&theta),
        "freeze": base64(&freeze),
        "swaps": swaps,
    });
    // `<` escaped so that no string in the data can close the script element.
    let data = data.to_string().replace('<', "\\u003c");
    let title = html_escape(&format!("{}, seed {}", info.scenario, info.seed));
    let page = TEMPLATE
        .replacen("__VIEWER_TITLE__", &title, 1)
        .replacen("__VIEWER_DATA__", &data, 1);
    (page, kept.len(), stride)
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// Standard base64 with padding (RFC 4648), as `atob` reads it.
pub fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let v = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        out.push(A[(v >> 18) as usize & 63] as char);
        out.push(A[(v >> 12) as usize & 63] as char);
        out.push(if c.len() > 1 {
            A[(v >> 6) as usize & 63] as char
        } else {
            '='
        });
        out.push(if c.len() > 2 { A[v as usize & 63] as char } else { '=' });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_base64_rfc4648_vectors() {
        for (i, o) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(i.as_bytes()), o);
        }
    }

    #[test]
    fn test_stride_keeps_paper_runs_whole() {
        assert_eq!(stride(2000, 48), 1);
        assert_eq!(stride(20_000, 48), 4);
        assert!(20_000usize.div_ceil(stride(20_000, 48)) * 48 <= MAX_ROBOT_FRAMES);
    }

    #[test]
    fn test_swaps_of_a_trace_of_every_third_robot_name_trace_positions() {
        let sample = swarm_sim::trace::Sample::default();
        let trace = Trace {
            robots: 3,
            ids: vec![0, 3, 6],
            t_s: vec![0.0],
            samples: vec![sample; 3],
        };
        let swap = |robot, peer| SwapEvent {
            t_s: 0.0,
            robot,
            peer,
            old_goal: 1,
            new_goal: 2,
        };
        let info = RunInfo {
            scenario: "s".into(),
            seed: 1,
            collision_radius_m: 0.3,
            avoidance_radius_m: 1.2,
            wheel_speed_max_radps: 48.6,
            saturate: false,
        };
        // Robots 3 and 6 are positions 1 and 2; robot 4 was not traced.
        let (page, _, _) = page(&trace, &[swap(3, 6), swap(3, 4), swap(6, 0)], &info);
        assert!(page.contains(r#""swaps":[[0.0,1,2,1,2],[0.0,2,0,1,2]]"#), "{page}");
        // The page labels robots by these ids, not by their positions.
        assert!(page.contains(r#""ids":[0,3,6]"#), "{page}");
    }

    #[test]
    fn test_template_has_placeholders_once() {
        assert_eq!(TEMPLATE.matches("__VIEWER_DATA__").count(), 1);
        assert_eq!(TEMPLATE.matches("__VIEWER_TITLE__").count(), 1);
        assert!(!TEMPLATE.contains("http://") && !TEMPLATE.contains("https://"));
    }
}
