//! What the command-line test files share: the binary, a scratch folder per
//! test and `host-sim run` as a user types it. Each test file is a crate of
//! its own and uses only part of this.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `host-sim` binary under test.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_host-sim"))
}

/// The workspace root, where `scenarios/` is.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A fresh, empty folder `host-sim-{suite}-{pid}-{name}` in the temporary
/// folder.
pub fn scratch(suite: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("host-sim-{suite}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `host-sim run <scenario> <flags…> --out <out>`, ready to be run.
pub fn run(scenario: &Path, flags: &[&str], out: &Path) -> Command {
    let mut c = bin();
    c.arg("run").arg(scenario).args(flags).arg("--out").arg(out);
    c
}

/// The shipped paper-sim2 scenario run from the workspace root with `flags`
/// into `out`; fails the test unless the run succeeded.
pub fn paper_sim2(flags: &[&str], out: &Path) -> Output {
    let o = run(Path::new("scenarios/paper-sim2.toml"), flags, out)
        .current_dir(root())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    o
}
