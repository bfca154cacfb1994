//! End-to-end tests of the ganglion binaries: helpers to find and run them.
//!
//! `cargo test --workspace` builds the `ganglion-learner` and `ganglion-actor` binaries next to
//! this crate's test executables, in the same target profile folder; [`bin`] finds them there.

pub mod fuzz;
pub mod remote;

use ganglion_common::metrics::{self, MetricsRow, TrainSummary};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Path of a workspace binary built by the same cargo invocation as this test.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test>-<hash> -> target/<profile>/<name>
    let dir = exe
        .parent()
        .and_then(|d| d.parent())
        .expect("target profile folder");
    let path = dir.join(name);
    assert!(
        path.exists(),
        "{} is not built: run `cargo build --workspace --release` before the tests (the README test command does)",
        path.display()
    );
    path
}

/// Runs `ganglion-learner` with `args` and returns its output.
pub fn learner(args: &[&str]) -> Output {
    Command::new(bin("ganglion-learner"))
        .args(args)
        .output()
        .expect("ganglion-learner starts")
}

/// The last line of stdout parsed as one JSON object.
pub fn last_json(out: &Output) -> serde_json::Value {
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout.lines().last().unwrap_or_default();
    serde_json::from_str(line)
        .unwrap_or_else(|e| panic!("last stdout line is not JSON ({e}): {line}"))
}

/// The summary a `train --json` output ends with.
#[track_caller]
pub fn summary(out: &Output) -> TrainSummary {
    TrainSummary::from_stdout(&String::from_utf8_lossy(&out.stdout))
        .unwrap_or_else(|e| panic!("{e}; stderr: {}", String::from_utf8_lossy(&out.stderr)))
}

/// The rows of a run's `metrics.csv`, read by column name.
pub fn metrics(dir: &Path) -> Vec<MetricsRow> {
    metrics::read(&dir.join("metrics.csv")).unwrap_or_else(|e| panic!("{e}"))
}

/// A fresh temporary folder path (removed if it exists) unique to this test process.
pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ganglion-e2e-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A safetensors file as (parsed JSON header, tensor bytes); the header's key order is free.
pub fn split_safetensors(bytes: &[u8]) -> (serde_json::Value, &[u8]) {
    let n = u64::from_le_bytes(bytes[..8].try_into().expect("8 bytes")) as usize;
    let header = serde_json::from_slice(&bytes[8..8 + n]).expect("JSON header");
    (header, &bytes[8 + n..])
}

/// Whether two checkpoints hold the same tensors, bit for bit (metadata aside).
pub fn same_tensors(a: &Path, b: &Path) -> bool {
    let (a, b) = (
        std::fs::read(a).expect("ckpt a"),
        std::fs::read(b).expect("ckpt b"),
    );
    let ((mut ha, da), (mut hb, db)) = (split_safetensors(&a), split_safetensors(&b));
    for h in [&mut ha, &mut hb] {
        h.as_object_mut()
            .expect("header object")
            .remove("__metadata__");
    }
    ha == hb && da == db
}

/// An iceoryx2 file prefix of one test: processes started through [`IoxPrefix::learner`] use
/// it, and dropping it removes whatever is left under it in `/dev/shm`.
pub struct IoxPrefix(pub String);

impl IoxPrefix {
    pub fn new(tag: &str) -> Self {
        IoxPrefix(format!("gt_{tag}_{}_", std::process::id()))
    }

    /// `ganglion-learner` with this prefix.
    pub fn learner(&self) -> Command {
        let mut c = Command::new(bin("ganglion-learner"));
        c.env("GANGLION_IOX_PREFIX", &self.0);
        c
    }

    /// Entries under this prefix in `/dev/shm`, the iceoryx2 global-management file aside.
    pub fn shm_entries(&self) -> Vec<String> {
        std::fs::read_dir("/dev/shm")
            .map(|d| {
                d.filter_map(|e| e.ok())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .filter(|n| n.starts_with(&self.0) && !n.ends_with("global_mgmt"))
                    .collect()
            })
            .unwrap_or_default()
    }
}

impl Drop for IoxPrefix {
    fn drop(&mut self) {
        if let Ok(d) = std::fs::read_dir("/dev/shm") {
            for e in d.filter_map(|e| e.ok()) {
                if e.file_name().to_string_lossy().starts_with(&self.0) {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
    }
}

/// Child processes of `pid` (over all its threads).
pub fn children(pid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    if let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) {
        for t in tasks.filter_map(|t| t.ok()) {
            if let Ok(s) = std::fs::read_to_string(t.path().join("children")) {
                out.extend(s.split_whitespace().filter_map(|x| x.parse::<u32>().ok()));
            }
        }
    }
    out
}

/// Whether process `pid` exists and is not a zombie.
pub fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| {
            !s.rsplit(')')
                .next()
                .unwrap_or("")
                .trim_start()
                .starts_with('Z')
        })
        .unwrap_or(false)
}

/// Sends `sig` to `pid`.
pub fn signal(pid: u32, sig: i32) {
    // SAFETY: kill(2) with a pid and signal number.
    unsafe {
        libc::kill(pid as i32, sig);
    }
}

/// Asserts that a finished process exited 0; the panic names `what` and quotes its stderr.
#[track_caller]
pub fn assert_ok(out: &Output, what: impl std::fmt::Display) {
    assert!(
        out.status.success(),
        "{what} failed ({}): {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `train` on pr2 individual k=4, seed 5, in `dir`, under prefix `p`; asserts success.
pub fn train(p: &IoxPrefix, dir: &Path, extra: &[&str]) -> Output {
    let out = train_command(p, dir, extra)
        .output()
        .expect("learner starts");
    assert_ok(&out, format_args!("train {extra:?}"));
    out
}

/// As [`train`], started in the background with piped output.
pub fn spawn_train(p: &IoxPrefix, dir: &Path, extra: &[&str]) -> Child {
    train_command(p, dir, extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("learner starts")
}

/// The learner's arguments of the tests' standard run: `train` on pr2 individual k=4, seed 5,
/// with a JSON summary (the run folder follows).
pub const TRAIN: [&str; 11] = [
    "train",
    "--env",
    "pr2",
    "--policy",
    "individual",
    "--feature-dim",
    "4",
    "--seed",
    "5",
    "--json",
    "--run-dir",
];

/// [`TRAIN`] in `dir` under prefix `p`, then `extra`.
pub fn train_command(p: &IoxPrefix, dir: &Path, extra: &[&str]) -> Command {
    let mut c = p.learner();
    c.args(TRAIN).arg(dir).args(extra);
    c
}

/// The final checkpoint named by a `train --json` output.
pub fn checkpoint(out: &Output) -> PathBuf {
    summary(out).checkpoint
}

/// Waits until `pid` has `n` live children and returns them.
pub fn wait_children(pid: u32, n: usize) -> Vec<u32> {
    let t0 = Instant::now();
    loop {
        let c: Vec<u32> = children(pid).into_iter().filter(|c| alive(*c)).collect();
        if c.len() >= n {
            return c;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "no {n} actors under the learner"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Waits until the run's metrics.csv has `n` iterations.
pub fn wait_iterations(dir: &Path, n: usize) {
    let t0 = Instant::now();
    while std::fs::read_to_string(dir.join("metrics.csv")).map_or(0, |m| m.lines().count()) < n + 1
    {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "the run made no progress"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A TCP port of 127.0.0.1 nothing listens on right now.
pub fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind a free port");
    l.local_addr().expect("local address").port()
}

/// Waits, up to `within`, until `ready()` holds; panics saying `what` did not happen.
#[track_caller]
pub fn wait_until(what: &str, within: Duration, mut ready: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !ready() {
        assert!(
            t0.elapsed() < within,
            "{what} did not happen within {within:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The lines a child writes to stderr, read as they come by a thread, so a test can wait for
/// a line and still see the whole log at the end.
pub struct Lines(
    std::sync::Arc<std::sync::Mutex<Vec<String>>>,
    Option<std::thread::JoinHandle<()>>,
);

impl Lines {
    /// Takes `child`'s piped stderr.
    pub fn of_stderr(child: &mut Child) -> Lines {
        use std::io::BufRead as _;
        let err = child.stderr.take().expect("stderr is piped");
        let lines = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let sink = lines.clone();
        let t = std::thread::spawn(move || {
            for l in std::io::BufReader::new(err).lines().map_while(Result::ok) {
                sink.lock().expect("lines").push(l);
            }
        });
        Lines(lines, Some(t))
    }

    /// Waits up to `within` for a line containing `needle`.
    #[track_caller]
    pub fn wait_for(&self, needle: &str, within: Duration) {
        wait_until(&format!("a stderr line with {needle:?}"), within, || {
            self.0
                .lock()
                .expect("lines")
                .iter()
                .any(|l| l.contains(needle))
        });
    }

    /// The lines so far.
    pub fn lines(&self) -> Vec<String> {
        self.0.lock().expect("lines").clone()
    }

    /// Every line so far, once the child has closed its stderr.
    pub fn text(mut self) -> String {
        if let Some(t) = self.1.take() {
            let _ = t.join();
        }
        self.0.lock().expect("lines").join("\n")
    }
}
