//! Build fingerprint of the UDP transport, linked into host-sim and its `robot` binary.
//!
//! `cargo run` builds only the binary it runs, so after a source change the
//! `robot` binary beside `host-sim` can be stale, and a stale robot would
//! silently run different firmware. Both binaries embed this hash of the
//! sources they are built from (this crate, the engine, firmware, protocol,
//! Cargo.lock);
//! `host-sim run --transport udp` refuses robots whose hash differs.

use std::fs;
use std::path::{Path, PathBuf};

fn main() {
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    // host-sim/udp → the workspace root.
    let root = manifest
        .parent()
        .and_then(Path::parent)
        .map(Path::to_path_buf)
        .unwrap_or_default();
    let inputs = [
        manifest.join("src"),
        manifest.join("Cargo.toml"),
        root.join("host-sim").join("sim").join("src"),
        root.join("host-sim").join("sim").join("Cargo.toml"),
        root.join("firmware").join("src"),
        root.join("firmware").join("Cargo.toml"),
        root.join("protocol").join("src"),
        root.join("protocol").join("Cargo.toml"),
        root.join("Cargo.lock"),
    ];
    let mut files = Vec::new();
    for p in &inputs {
        println!("cargo:rerun-if-changed={}", p.display());
        collect(p, &mut files);
    }
    files.sort();
    // FNV-1a, 64 bit: no dependency, and stable across platforms.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for b in bytes {
            h ^= u64::from(*b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    for f in &files {
        eat(f.strip_prefix(&root).unwrap_or(f).to_string_lossy().as_bytes());
        eat(&fs::read(f).unwrap_or_default());
    }
    println!("cargo:rustc-env=HOST_SIM_BUILD_ID={h:016x}");
}

fn collect(p: &Path, out: &mut Vec<PathBuf>) {
    if p.is_file() {
        out.push(p.to_path_buf());
    } else if let Ok(entries) = fs::read_dir(p) {
        for e in entries.flatten() {
            collect(&e.path(), out);
        }
    }
}
