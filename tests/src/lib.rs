//! End-to-end tests of the ganglion binaries: helpers to find and run them.
//!
//! `cargo test --workspace` builds the `ganglion-learner` and `ganglion-actor` binaries next to
//! this crate's test executables, in the same target profile folder; [`bin`] finds them there.

use std::path::PathBuf;
use std::process::{Command, Output};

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
