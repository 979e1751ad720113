//! Export of a run as MCAP, which Foxglove-compatible viewers open.
//!
//! Channels, JSON-encoded with JSON schemas:
//! - `/robot_NN/pose`: ROS-style `geometry_msgs/Pose` (z = 0, yaw as a quaternion);
//! - `/robot_NN/cmd_vel`: `geometry_msgs/Twist` (linear.x = v, angular.z = ω);
//! - `/events`: swaps (from `events.csv`) and freeze starts and ends (from the
//!   trace's freeze column).
//!
//! It reads the `trace.csv` and `events.csv` a run wrote (through the
//! engine's reader, `swarm_sim::trace`), so it can also be applied to old
//! runs. Chunks are compressed with zstd, the Foxglove default.

use std::collections::BTreeMap;
use std::fmt;
use std::fs;
use std::io::{self, BufWriter};
use std::path::{Path, PathBuf};
use swarm_sim::trace::{ReadError, Trace, load_events};

const POSE_SCHEMA: &str = r#"{"type":"object","properties":{"position":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"orientation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}}"#;
const TWIST_SCHEMA: &str = r#"{"type":"object","properties":{"linear":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"angular":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}}}}"#;
const EVENT_SCHEMA: &str = r#"{"type":"object","properties":{"kind":{"type":"string"},"robot":{"type":"integer"},"peer":{"type":"integer"},"t":{"type":"number"}}}"#;

fn ns(t_s: f64) -> u64 {
    (t_s * 1e9).round().max(0.0) as u64
}

/// Why a run cannot be exported ([`write_mcap`]).
#[derive(Debug)]
pub enum ExportError {
    /// The run folder's `trace.csv` or `events.csv` cannot be used.
    Read(ReadError),
    /// The output file cannot be written.
    Write {
        /// The output file.
        path: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// The MCAP writer failed.
    Mcap {
        /// The output file.
        path: PathBuf,
        /// Why.
        source: mcap::McapError,
    },
}

impl fmt::Display for ExportError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ExportError::Read(e) => write!(f, "{e}"),
            ExportError::Write { path, source } => write!(f, "cannot write {}: {source}", path.display()),
            ExportError::Mcap { path, source } => write!(f, "{}: {source}", path.display()),
        }
    }
}

impl std::error::Error for ExportError {}

impl From<ReadError> for ExportError {
    fn from(e: ReadError) -> Self {
        ExportError::Read(e)
    }
}

/// Writes `out` (e.g. `run.mcap`) from a run folder's `trace.csv` and `events.csv`.
pub fn write_mcap(dir: &Path, out: &Path) -> Result<(), ExportError> {
    let trace = Trace::load(&dir.join("trace.csv"))?;
    let events_path = dir.join("events.csv");
    // A run without exchange may have no events file: no swap events then.
    let events = if events_path.exists() {
        load_events(&events_path)?
    } else {
        Vec::new()
    };
    // Written under a temporary name and renamed when whole: a kill during
    // the export leaves no footerless `run.mcap`.
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = out.with_file_name(format!(".{name}.partial"));
    let write_err = |source: io::Error| ExportError::Write {
        path: out.to_path_buf(),
        source,
    };
    let file = fs::File::create(&tmp).map_err(write_err)?;
    let err = |source: mcap::McapError| ExportError::Mcap {
        path: out.to_path_buf(),
        source,
    };
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .create(BufWriter::new(file))
        .map_err(err)?;
    let pose_s = w
        .add_schema("geometry_msgs/Pose", "jsonschema", POSE_SCHEMA.as_bytes())
        .map_err(err)?;
    let twist_s = w
        .add_schema("geometry_msgs/Twist", "jsonschema", TWIST_SCHEMA.as_bytes())
        .map_err(err)?;
    let event_s = w
        .add_schema("swarm/Event", "jsonschema", EVENT_SCHEMA.as_bytes())
        .map_err(err)?;
    let meta = BTreeMap::new();
    let events_ch = w.add_channel(event_s, "/events", "json", &meta).map_err(err)?;
    let mut channels: BTreeMap<usize, (u16, u16)> = BTreeMap::new();
    let mut frozen: BTreeMap<usize, bool> = BTreeMap::new();
    let mut seq = 0u32;
    let mut write = |w: &mut mcap::Writer<BufWriter<fs::File>>, ch: u16, t_s: f64, body: String| {
        seq = seq.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: seq,
            log_time: ns(t_s),
            publish_time: ns(t_s),
        };
        w.write_to_known_channel(&header, body.as_bytes())
    };
    for (frame, &t_s) in trace.t_s.iter().enumerate() {
        for (k, &id) in trace.ids.iter().enumerate() {
            let r = trace.at(frame, k);
            let (pose_ch, twist_ch) = match channels.get(&id) {
                Some(c) => *c,
                None => {
                    let p = w
                        .add_channel(pose_s, &format!("/robot_{id:02}/pose"), "json", &meta)
                        .map_err(err)?;
                    let t = w
                        .add_channel(twist_s, &format!("/robot_{id:02}/cmd_vel"), "json", &meta)
                        .map_err(err)?;
                    channels.insert(id, (p, t));
                    (p, t)
                }
            };
            // The trace holds θ to 5 decimals; 6 in the quaternion keep all of it.
            let (qz, qw) = ((0.5 * r.theta_rad).sin(), (0.5 * r.theta_rad).cos());
            let pose = format!(
                r#"{{"position":{{"x":{},"y":{},"z":0.0}},"orientation":{{"x":0.0,"y":0.0,"z":{qz:.6},"w":{qw:.6}}}}}"#,
                r.x_m, r.y_m
            );
            write(&mut w, pose_ch, t_s, pose).map_err(err)?;
            let twist = format!(
                r#"{{"linear":{{"x":{},"y":0.0,"z":0.0}},"angular":{{"x":0.0,"y":0.0,"z":{}}}}}"#,
                r.v_mps, r.omega_radps
            );
            write(&mut w, twist_ch, t_s, twist).map_err(err)?;
            let was = frozen.insert(id, r.frozen).unwrap_or(false);
            if was != r.frozen {
                let kind = if r.frozen { "freeze_start" } else { "freeze_end" };
                let ev = format!(r#"{{"kind":"{kind}","robot":{id},"peer":-1,"t":{t_s}}}"#);
                write(&mut w, events_ch, t_s, ev).map_err(err)?;
            }
        }
    }
    for e in &events {
        let ev = format!(
            r#"{{"kind":"swap","robot":{},"peer":{},"t":{}}}"#,
            e.robot, e.peer, e.t_s
        );
        write(&mut w, events_ch, e.t_s, ev).map_err(err)?;
    }
    w.finish().map_err(err)?;
    let file = w.into_inner().into_inner().map_err(|e| write_err(e.into_error()))?;
    file.sync_all()
        .and_then(|()| fs::rename(&tmp, out))
        .map_err(write_err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_mcap_reads_back_poses_twists_and_events() {
        let dir = std::env::temp_dir().join(format!("mcap-test-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        fs::write(
            dir.join("trace.csv"),
            "t,id,x,y,theta,x_d,y_d,v,omega,omega_r,omega_l,freeze\n0.00,0,1.0,2.0,1.5707963,0,0,0.3,0.1,1,1,0\n0.00,1,3.0,4.0,0.0,0,0,0.2,0.0,1,1,1\n0.10,0,1.1,2.0,1.5707963,0,0,0.3,0.1,1,1,1\n0.10,1,3.0,4.0,0.0,0,0,0.2,0.0,1,1,1\n",
        )
        .unwrap();
        fs::write(
            dir.join("events.csv"),
            "t,kind,robot,peer,old_goal,new_goal\n0.05,swap,0,1,3,4\n",
        )
        .unwrap();
        let out = dir.join("run.mcap");
        write_mcap(&dir, &out).unwrap();
        let bytes = fs::read(&out).unwrap();
        let mut topics: BTreeMap<String, Vec<String>> = BTreeMap::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            topics
                .entry(m.channel.topic.clone())
                .or_default()
                .push(String::from_utf8(m.data.to_vec()).unwrap());
        }
        assert_eq!(topics["/robot_00/pose"].len(), 2);
        let pose: serde_json::Value = serde_json::from_str(&topics["/robot_00/pose"][0]).unwrap();
        assert!((pose["orientation"]["z"].as_f64().unwrap() - (0.25f64 * std::f64::consts::PI).sin()).abs() < 1e-6);
        assert_eq!(pose["position"]["x"], 1.0);
        let twist: serde_json::Value = serde_json::from_str(&topics["/robot_01/cmd_vel"][0]).unwrap();
        assert_eq!(twist["linear"]["x"], 0.2);
        let kinds: Vec<String> = topics["/events"]
            .iter()
            .map(|e| {
                serde_json::from_str::<serde_json::Value>(e).unwrap()["kind"]
                    .as_str()
                    .unwrap()
                    .to_string()
            })
            .collect();
        assert_eq!(kinds, ["freeze_start", "freeze_start", "swap"]);
    }

    #[test]
    fn test_a_whole_run_is_zstd_compressed_and_reads_back_in_full() {
        let dir = std::env::temp_dir().join(format!("mcap-zstd-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let (robots, frames) = (8, 200);
        let mut trace = String::from(swarm_sim::trace::TRACE_HEADER) + "\n";
        for f in 0..frames {
            for id in 0..robots {
                let t = f as f64 * 0.1;
                trace += &format!(
                    "{t:.2},{id},{:.5},{:.5},{:.5},0,0,0.10000,0.01000,8.0,8.0,0\n",
                    t * 0.1 + id as f64,
                    t * 0.05,
                    0.01 * t
                );
            }
        }
        fs::write(dir.join("trace.csv"), trace).unwrap();
        fs::write(dir.join("events.csv"), "t,kind,robot,peer,old_goal,new_goal\n").unwrap();
        let out = dir.join("run.mcap");
        write_mcap(&dir, &out).unwrap();
        let bytes = fs::read(&out).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary section");
        assert!(!summary.chunk_indexes.is_empty());
        assert!(summary.chunk_indexes.iter().all(|c| c.compression == "zstd"));
        let messages: Vec<_> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(messages.len(), 2 * robots * frames);
    }

    #[test]
    fn test_garbled_trace_names_file_and_line() {
        let dir = std::env::temp_dir().join(format!("mcap-bad-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        fs::write(dir.join("trace.csv"), "header\n1,2,3\n").unwrap();
        let e = write_mcap(&dir, &dir.join("x.mcap")).unwrap_err().to_string();
        assert!(e.contains("trace.csv:1"), "{e}");
    }
}
