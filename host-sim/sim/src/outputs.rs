//! Output folders that are complete or clearly failed, never a plausible mix.
//!
//! A [`RunDir`] is one writer's hold on a folder:
//! - **One writer.** [`RunDir::open`] takes an exclusive advisory lock on
//!   `DIR/.host-sim.lock` (`File::try_lock`) and fails at once, naming the
//!   holder's pid, if another run has it. [`RunDir::create_fresh`] picks a new
//!   folder with an exclusive `create_dir`, so two runs never pick the same one.
//! - **Stale outputs go first.** Opening removes what this tool wrote there
//!   before (the files the old marker or record names, and its `.*.partial`
//!   temporaries), never a file it did not write.
//! - **Atomic files.** Every file is written to `DIR/.<name>.partial`, synced,
//!   and renamed into place when complete.
//! - **A commit marker.** [`RunDir::commit`] writes the marker (`summary.json`
//!   for a run) last, with a `files` list: every file it vouches for, with its
//!   size and SHA-256. [`verify`] is how a reader trusts a folder.
//! - **A failure says so.** While a run is under way `INCOMPLETE.json` names
//!   the files written so far; it is removed by the commit. A run that fails
//!   with an error removes its files and leaves `FAILED.json` with the error
//!   ([`RunDir::fail`]). A run killed outright leaves `INCOMPLETE.json` and no
//!   marker.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::fmt;
use std::fs::{self, File, OpenOptions};
use std::io::{self, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

/// The lock file every writer of a folder holds.
pub const LOCK: &str = ".host-sim.lock";
/// The record of a run under way (or killed): it names the files written so far.
pub const INCOMPLETE: &str = "INCOMPLETE.json";
/// The record of a run that stopped with an error.
pub const FAILED: &str = "FAILED.json";
/// The commit marker of a run folder.
pub const SUMMARY: &str = "summary.json";

/// Names an earlier version of this tool wrote without a `files` list.
const LEGACY: [&str; 6] = [
    "trace.csv",
    "events.csv",
    "transport.json",
    "viewer.html",
    "run.mcap",
    "summary.json",
];

/// One file a marker vouches for.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileEntry {
    /// File name inside the folder (no path separators).
    pub name: String,
    /// Size in bytes.
    pub bytes: u64,
    /// SHA-256 of the contents, lower-case hex (as `sha256sum` prints it).
    pub sha256: String,
}

/// An output error; every one names the file or folder.
#[derive(Debug)]
pub struct OutputError(pub String);

impl fmt::Display for OutputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for OutputError {}

fn io_err(what: &str, path: &Path, e: io::Error) -> OutputError {
    OutputError(format!("cannot {what} {}: {e}", path.display()))
}

/// A folder this process writes, locked for as long as the value lives.
#[derive(Debug)]
pub struct RunDir {
    dir: PathBuf,
    /// Held for the lock; closing it releases the lock.
    _lock: File,
    written: Vec<FileEntry>,
    /// Files of an earlier run still to be removed (kept in the record until gone).
    stale: Vec<String>,
    /// The commit marker's name (`summary.json` for a run).
    marker: &'static str,
}

/// The record kept in `INCOMPLETE.json` and `FAILED.json`.
#[derive(Debug, Serialize, Deserialize)]
struct Record {
    status: String,
    #[serde(default)]
    error: Option<String>,
    #[serde(default)]
    files: Vec<String>,
}

#[derive(Deserialize)]
struct Marker {
    files: Option<Vec<FileEntry>>,
}

impl RunDir {
    /// Creates `dir` if needed, locks it, and removes this tool's earlier
    /// outputs; its commit marker is `summary.json`.
    pub fn open(dir: &Path) -> Result<RunDir, OutputError> {
        Self::open_with_marker(dir, SUMMARY)
    }

    /// As [`RunDir::open`], for a folder whose commit marker is `marker`
    /// (`compare.json` for `host-sim compare`).
    pub fn open_with_marker(dir: &Path, marker: &'static str) -> Result<RunDir, OutputError> {
        fs::create_dir_all(dir).map_err(|e| io_err("create output folder", dir, e))?;
        Self::lock_and_clean(dir, marker)
    }

    /// A new folder `base`, or `base-2`, `base-3`, ...: the first that an
    /// exclusive `create_dir` makes, so two runs never share one.
    pub fn create_fresh(base: &Path) -> Result<RunDir, OutputError> {
        if let Some(parent) = base.parent().filter(|p| !p.as_os_str().is_empty()) {
            fs::create_dir_all(parent).map_err(|e| io_err("create output folder", parent, e))?;
        }
        for k in 1..=10_000u32 {
            let dir = if k == 1 {
                base.to_path_buf()
            } else {
                PathBuf::from(format!("{}-{k}", base.display()))
            };
            match fs::create_dir(&dir) {
                Ok(()) => return Self::lock_and_clean(&dir, SUMMARY),
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(io_err("create output folder", &dir, e)),
            }
        }
        Err(OutputError(format!(
            "{}: 10000 folders of that name exist already; pass --out",
            base.display()
        )))
    }

    fn lock_and_clean(dir: &Path, marker: &'static str) -> Result<RunDir, OutputError> {
        let lock_path = dir.join(LOCK);
        let mut lock = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&lock_path)
            .map_err(|e| io_err("open lock file", &lock_path, e))?;
        match lock.try_lock() {
            Ok(()) => {}
            Err(fs::TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = lock.read_to_string(&mut holder);
                let holder = holder.trim();
                return Err(OutputError(format!(
                    "output folder {} is in use by another run ({}); wait for it or pass another --out",
                    dir.display(),
                    if holder.is_empty() {
                        "holder unknown".to_string()
                    } else {
                        holder.to_string()
                    }
                )));
            }
            Err(fs::TryLockError::Error(e)) => return Err(io_err("lock", &lock_path, e)),
        }
        // Who holds it, for the error a second run prints.
        let _ = lock.set_len(0);
        let _ = writeln!(lock, "host-sim pid {}", std::process::id());
        let mut me = RunDir {
            dir: dir.to_path_buf(),
            _lock: lock,
            written: Vec::new(),
            stale: Vec::new(),
            marker,
        };
        me.stale = me.earlier_outputs()?;
        // The record names what is still to go before anything goes, so a
        // crash half-way through the clean-up still leaves a marked folder.
        me.save_record()?;
        remove_if_there(&dir.join(marker))?;
        while let Some(name) = me.stale.pop() {
            remove_if_there(&dir.join(&name))?;
        }
        remove_if_there(&dir.join(FAILED))?;
        me.save_record()?;
        Ok(me)
    }

    /// What this tool wrote here before: the files named by the old marker
    /// and records, and its own temporaries.
    fn earlier_outputs(&self) -> Result<Vec<String>, OutputError> {
        let mut names = Vec::new();
        let marker = self.dir.join(self.marker);
        if let Ok(text) = fs::read_to_string(&marker) {
            match serde_json::from_str::<Marker>(&text) {
                Ok(Marker { files: Some(files) }) => names.extend(files.into_iter().map(|f| f.name)),
                // A marker from before the `files` list: the fixed names and figures.
                _ if self.marker == SUMMARY => {
                    names.extend(LEGACY.iter().map(|s| s.to_string()));
                    names.extend(
                        self.listing()?
                            .into_iter()
                            .filter(|n| n.starts_with("fig-") && (n.ends_with(".png") || n.ends_with(".svg"))),
                    );
                }
                _ => names.extend(["compare.md", "compare.png", "compare.svg"].map(String::from)),
            }
        }
        for record in [INCOMPLETE, FAILED] {
            if let Ok(text) = fs::read_to_string(self.dir.join(record))
                && let Ok(r) = serde_json::from_str::<Record>(&text)
            {
                names.extend(r.files);
            }
        }
        names.extend(
            self.listing()?
                .into_iter()
                .filter(|n| n.starts_with('.') && n.ends_with(".partial")),
        );
        // Only plain names inside this folder, whatever a record says.
        names.retain(|n| is_plain_name(n) && n != LOCK && n != INCOMPLETE);
        names.sort();
        names.dedup();
        Ok(names)
    }

    fn listing(&self) -> Result<Vec<String>, OutputError> {
        let rd = fs::read_dir(&self.dir).map_err(|e| io_err("list", &self.dir, e))?;
        Ok(rd
            .filter_map(Result::ok)
            .filter_map(|e| e.file_name().into_string().ok())
            .collect())
    }

    fn save_record(&self) -> Result<(), OutputError> {
        let mut files: Vec<String> = self.written.iter().map(|f| f.name.clone()).collect();
        files.extend(self.stale.iter().cloned());
        let r = Record {
            status: "incomplete: a run is writing this folder, or was killed before it finished".into(),
            error: None,
            files,
        };
        let body = serde_json::to_string_pretty(&r).unwrap_or_default() + "\n";
        write_atomic(&self.dir.join(INCOMPLETE), body.as_bytes())
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.dir
    }

    /// `DIR/name`.
    pub fn join(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// Writes `name` atomically and records it.
    pub fn write(&mut self, name: &str, bytes: &[u8]) -> Result<PathBuf, OutputError> {
        let path = self.dir.join(name);
        write_atomic(&path, bytes)?;
        self.adopt(name)?;
        Ok(path)
    }

    /// A streaming writer for `name`; [`PartialFile::finish`] renames it into
    /// place, then [`RunDir::adopt`] records it.
    pub fn create(&self, name: &str) -> Result<PartialFile, OutputError> {
        PartialFile::create(&self.dir.join(name))
    }

    /// Records `name`, a file that was written atomically into this folder
    /// (by [`write_atomic`] or a [`PartialFile`]).
    pub fn adopt(&mut self, name: &str) -> Result<(), OutputError> {
        let entry = digest(&self.dir, name)?;
        self.written.retain(|f| f.name != name);
        self.written.push(entry);
        self.save_record()
    }

    /// The files recorded so far.
    pub fn files(&self) -> &[FileEntry] {
        &self.written
    }

    /// Writes the commit marker last: `body`'s JSON object with a `files`
    /// list of everything recorded; then the run is complete and
    /// `INCOMPLETE.json` goes.
    pub fn commit<T: Serialize>(self, body: &T) -> Result<PathBuf, OutputError> {
        let marker = self.marker;
        #[derive(Serialize)]
        struct Committed<'a, T: Serialize> {
            #[serde(flatten)]
            body: &'a T,
            files: &'a [FileEntry],
        }
        let mut files = self.written.clone();
        files.sort_by(|a, b| a.name.cmp(&b.name));
        let text = serde_json::to_string_pretty(&Committed { body, files: &files })
            .map_err(|e| OutputError(format!("cannot encode {marker}: {e}")))?
            + "\n";
        let path = self.dir.join(marker);
        write_atomic(&path, text.as_bytes())?;
        remove_if_there(&self.dir.join(INCOMPLETE))?;
        sync_dir(&self.dir);
        Ok(path)
    }

    /// Removes what this run wrote and leaves `FAILED.json` with `error`.
    pub fn fail(self, error: &str) -> Result<PathBuf, OutputError> {
        for f in &self.written {
            remove_if_there(&self.dir.join(&f.name))?;
        }
        for n in self.listing()? {
            if n.starts_with('.') && n.ends_with(".partial") {
                remove_if_there(&self.dir.join(&n))?;
            }
        }
        let r = Record {
            status: "failed: this run stopped with an error and its outputs were removed".into(),
            error: Some(error.to_string()),
            files: Vec::new(),
        };
        let path = self.dir.join(FAILED);
        let body = serde_json::to_string_pretty(&r).unwrap_or_default() + "\n";
        write_atomic(&path, body.as_bytes())?;
        remove_if_there(&self.dir.join(INCOMPLETE))?;
        Ok(path)
    }
}

fn is_plain_name(n: &str) -> bool {
    !n.is_empty() && n != "." && n != ".." && !n.contains('/') && !n.contains('\\')
}

fn remove_if_there(path: &Path) -> Result<(), OutputError> {
    match fs::remove_file(path) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(io_err("remove", path, e)),
    }
}

fn sync_dir(dir: &Path) {
    // Makes the renames durable on a power cut; not every platform can open a
    // folder, and nothing else depends on it, so a failure is ignored.
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
}

/// `.name.partial` beside `path`.
fn partial_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.partial"))
}

/// Writes `bytes` to `path` through a temporary beside it and a rename: the
/// file is there whole or not at all. Errors name `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let mut f = PartialFile::create(path)?;
    f.write_all(bytes).map_err(|e| OutputError(e.to_string()))?;
    f.finish()
}

/// A file being written under a temporary name; renamed into place by
/// [`PartialFile::finish`], removed if dropped unfinished.
#[derive(Debug)]
pub struct PartialFile {
    path: PathBuf,
    tmp: PathBuf,
    w: Option<BufWriter<File>>,
    failed: bool,
}

impl PartialFile {
    /// Starts writing `path` (into `.name.partial` beside it).
    pub fn create(path: &Path) -> Result<PartialFile, OutputError> {
        let tmp = partial_path(path);
        let f = File::create(&tmp).map_err(|e| io_err("write", path, e))?;
        Ok(PartialFile {
            path: path.to_path_buf(),
            tmp,
            w: Some(BufWriter::new(f)),
            failed: false,
        })
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether a write has failed (the error names the file).
    pub fn failed(&self) -> bool {
        self.failed
    }

    /// Flushes, syncs and renames the file into place.
    pub fn finish(mut self) -> Result<(), OutputError> {
        let Some(w) = self.w.take() else {
            return Err(OutputError(format!(
                "cannot write {}: finished twice",
                self.path.display()
            )));
        };
        let f = w
            .into_inner()
            .map_err(|e| io_err("write", &self.path, e.into_error()))?;
        f.sync_all().map_err(|e| io_err("write", &self.path, e))?;
        drop(f);
        fs::rename(&self.tmp, &self.path).map_err(|e| io_err("write", &self.path, e))
    }

    fn named(&mut self, e: io::Error) -> io::Error {
        self.failed = true;
        io::Error::new(e.kind(), format!("cannot write {}: {e}", self.path.display()))
    }
}

impl Write for PartialFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let r = match self.w.as_mut() {
            Some(w) => w.write(buf),
            None => Err(io::Error::other("already finished")),
        };
        r.map_err(|e| self.named(e))
    }

    fn flush(&mut self) -> io::Result<()> {
        let r = match self.w.as_mut() {
            Some(w) => w.flush(),
            None => Ok(()),
        };
        r.map_err(|e| self.named(e))
    }
}

impl Drop for PartialFile {
    fn drop(&mut self) {
        if self.w.take().is_some() {
            let _ = fs::remove_file(&self.tmp);
        }
    }
}

/// SHA-256 of `bytes`, lower-case hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// Size and SHA-256 of `dir/name`.
pub fn digest(dir: &Path, name: &str) -> Result<FileEntry, OutputError> {
    let path = dir.join(name);
    let mut f = File::open(&path).map_err(|e| io_err("read", &path, e))?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    let mut bytes = 0u64;
    loop {
        let n = f.read(&mut buf).map_err(|e| io_err("read", &path, e))?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
        bytes += n as u64;
    }
    let sha256 = h.finalize().iter().map(|b| format!("{b:02x}")).collect();
    Ok(FileEntry {
        name: name.to_string(),
        bytes,
        sha256,
    })
}

/// Trusts `dir` only if its `marker` is there and every file it names has
/// the size and digest it says; returns the marker's JSON. The error says
/// what is wrong: no marker (and whether the run failed or never finished),
/// a missing file, or one that changed.
pub fn verify(dir: &Path, marker: &str) -> Result<serde_json::Value, OutputError> {
    let path = dir.join(marker);
    let text = match fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            let why = if dir.join(FAILED).exists() {
                format!("the run failed (see {})", dir.join(FAILED).display())
            } else if dir.join(INCOMPLETE).exists() {
                format!(
                    "the run is still going or was killed (see {})",
                    dir.join(INCOMPLETE).display()
                )
            } else {
                "no run finished there".to_string()
            };
            return Err(OutputError(format!("{} has no {marker}: {why}", dir.display())));
        }
        Err(e) => return Err(io_err("read", &path, e)),
    };
    let value: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| OutputError(format!("{}: not JSON: {e}", path.display())))?;
    let files: Vec<FileEntry> = value
        .get("files")
        .cloned()
        .map(serde_json::from_value)
        .transpose()
        .map_err(|e| OutputError(format!("{}: bad `files` list: {e}", path.display())))?
        .ok_or_else(|| {
            OutputError(format!(
                "{} has no `files` list (written by an older host-sim?): its folder cannot be trusted",
                path.display()
            ))
        })?;
    for f in &files {
        if !is_plain_name(&f.name) {
            return Err(OutputError(format!(
                "{}: names `{}`, not a file of its folder",
                path.display(),
                f.name
            )));
        }
        let p = dir.join(&f.name);
        if !p.exists() {
            return Err(OutputError(format!(
                "{} vouches for {}, which is missing",
                path.display(),
                p.display()
            )));
        }
        let now = digest(dir, &f.name)?;
        if now != *f {
            return Err(OutputError(format!(
                "{} vouches for {} ({} bytes, sha256 {}) but it is now {} bytes, sha256 {}",
                path.display(),
                p.display(),
                f.bytes,
                f.sha256,
                now.bytes,
                now.sha256
            )));
        }
    }
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("swarm-outputs-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        d
    }

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn test_commit_vouches_for_every_file_and_verify_catches_a_change() {
        let d = scratch("commit");
        let mut run = RunDir::open(&d).unwrap();
        run.write("a.csv", b"hello\n").unwrap();
        let mut w = run.create("b.csv").unwrap();
        w.write_all(b"x,y\n").unwrap();
        w.finish().unwrap();
        run.adopt("b.csv").unwrap();
        run.commit(&serde_json::json!({"seed": 1})).unwrap();
        assert_eq!(names(&d), [".host-sim.lock", "a.csv", "b.csv", "summary.json"]);
        let v = verify(&d, SUMMARY).unwrap();
        assert_eq!(v["seed"], 1);
        assert_eq!(
            v["files"][0]["sha256"],
            // sha256sum of "hello\n".
            "5891b5b522d5df086d0ff0b110fbd9d21bb4fc7163af34d08286a2e846f6be03"
        );
        fs::write(d.join("b.csv"), "x,y\n1,2\n").unwrap();
        let e = verify(&d, SUMMARY).unwrap_err().to_string();
        assert!(e.contains("b.csv") && e.contains("now 8 bytes"), "{e}");
        fs::remove_file(d.join("a.csv")).unwrap();
        assert!(verify(&d, SUMMARY).unwrap_err().to_string().contains("missing"));
    }

    #[test]
    fn test_second_writer_is_refused_naming_the_holder() {
        let d = scratch("lock");
        let first = RunDir::open(&d).unwrap();
        let e = RunDir::open(&d).unwrap_err().to_string();
        assert!(
            e.contains("in use by another run") && e.contains(&format!("pid {}", std::process::id())),
            "{e}"
        );
        drop(first);
        RunDir::open(&d).unwrap();
    }

    #[test]
    fn test_reopen_removes_only_earlier_outputs() {
        let d = scratch("reopen");
        let mut run = RunDir::open(&d).unwrap();
        run.write("viewer.html", b"old").unwrap();
        run.write("trace.csv", b"old").unwrap();
        run.commit(&serde_json::json!({})).unwrap();
        fs::write(d.join("notes.txt"), "mine").unwrap();
        fs::write(d.join(".trace.csv.partial"), "torn").unwrap();
        let run = RunDir::open(&d).unwrap();
        assert_eq!(names(&d), [".host-sim.lock", "INCOMPLETE.json", "notes.txt"]);
        drop(run);
    }

    #[test]
    fn test_reopen_of_a_folder_from_before_the_files_list_removes_its_outputs() {
        let d = scratch("legacy");
        fs::create_dir_all(&d).unwrap();
        for f in [
            "summary.json",
            "trace.csv",
            "events.csv",
            "viewer.html",
            "run.mcap",
            "fig-a-paths.png",
        ] {
            fs::write(d.join(f), "{}").unwrap();
        }
        fs::write(d.join("figures-notes.txt"), "mine").unwrap();
        let _run = RunDir::open(&d).unwrap();
        assert_eq!(names(&d), [".host-sim.lock", "INCOMPLETE.json", "figures-notes.txt"]);
    }

    #[test]
    fn test_killed_run_is_marked_and_its_files_go_on_the_next_open() {
        let d = scratch("killed");
        let mut run = RunDir::open(&d).unwrap();
        run.write("trace.csv", b"half").unwrap();
        // As if killed: the lock goes with the process, the record stays.
        drop(run);
        let e = verify(&d, SUMMARY).unwrap_err().to_string();
        assert!(e.contains("was killed"), "{e}");
        let _run = RunDir::open(&d).unwrap();
        assert_eq!(names(&d), [".host-sim.lock", "INCOMPLETE.json"]);
    }

    #[test]
    fn test_failed_run_leaves_only_a_failure_record() {
        let d = scratch("failed");
        let mut run = RunDir::open(&d).unwrap();
        run.write("trace.csv", b"half").unwrap();
        run.fail("robot 3 died").unwrap();
        assert_eq!(names(&d), [".host-sim.lock", "FAILED.json"]);
        let e = verify(&d, SUMMARY).unwrap_err().to_string();
        assert!(e.contains("the run failed"), "{e}");
        assert!(fs::read_to_string(d.join(FAILED)).unwrap().contains("robot 3 died"));
    }

    #[test]
    fn test_full_disk_error_names_the_file() {
        let d = scratch("full");
        let run = RunDir::open(&d).unwrap();
        // The temporary is a link to a device that is always full (ENOSPC).
        if !Path::new("/dev/full").exists() {
            return;
        }
        #[cfg(unix)]
        std::os::unix::fs::symlink("/dev/full", d.join(".trace.csv.partial")).unwrap();
        let mut w = run.create("trace.csv").unwrap();
        let e = w.write_all(&[b'x'; 100_000]).and_then(|()| w.flush()).unwrap_err();
        assert!(w.failed());
        let e = e.to_string();
        assert!(e.contains("trace.csv") && e.contains("No space left"), "{e}");
    }
}
