//! The live view: a real Foxglove WebSocket client (Python `websockets`, subprotocol
//! `foxglove.sdk.v1`, in `tests/py/live_client.py`) subscribes to `/tf` and `/metrics` of a
//! running `train --live` and decodes one message of each.

use ganglion_tests::{
    IoxPrefix, Lines, assert_ok, checkpoint, free_port, same_tensors, signal, spawn_train, tmp,
    train,
};
use std::process::Command;
use std::time::Duration;

fn live_client(port: u16) -> serde_json::Value {
    live_client_with(port, &[])
}

fn live_client_with(port: u16, flags: &[&str]) -> serde_json::Value {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/py/live_client.py");
    let out = Command::new("python3")
        .args([script, &port.to_string(), "90"])
        .args(flags)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "the live client failed ({}): {}{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(stdout.lines().last().unwrap_or_default())
        .unwrap_or_else(|e| panic!("live client output is not JSON ({e}): {stdout}"))
}

fn check_view(v: &serde_json::Value, env: usize) {
    let frames: Vec<&str> = v["tf"]
        .as_array()
        .expect("a /tf message")
        .iter()
        .filter_map(|f| f.as_str())
        .collect();
    assert_eq!(frames.first(), Some(&format!("env{env}").as_str()), "{v}");
    let prefix = format!("env{env}/");
    assert!(
        frames.len() > 3 && frames[1..].iter().all(|f| f.starts_with(&prefix)),
        "/tf holds env {env}'s links: {v}"
    );
    let m = &v["metrics"];
    assert!(m["iteration"].as_u64().is_some_and(|i| i >= 1), "{v}");
    assert!(m["steps_per_s"].as_f64().is_some_and(|s| s > 0.0), "{v}");
}

fn live_run(tag: &str, extra: &[&str], env: usize) {
    let p = IoxPrefix::new(tag);
    let dir = tmp(tag);
    let port = free_port();
    let addr = format!("127.0.0.1:{port}");
    let live_env = env.to_string();
    let mut args = vec!["--steps", "1000000", "--record", "none", "--live", &addr];
    args.extend_from_slice(&["--live-env", &live_env]);
    args.extend_from_slice(extra);
    let child = spawn_train(&p, &dir, &args);
    let view = live_client(port);
    signal(child.id(), libc::SIGINT);
    let out = child.wait_with_output().expect("learner exits");
    assert_ok(&out, "train --live");
    check_view(&view, env);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_foxglove_client_sees_tf_and_metrics_of_an_in_process_run() {
    live_run("live-inproc", &["--actors", "0", "--envs", "4"], 3);
}

#[test]
fn a_foxglove_client_sees_tf_and_metrics_of_a_run_with_actors() {
    live_run(
        "live-actors",
        &["--actors", "2", "--envs-per-actor", "2"],
        0,
    );
}

/// A client that sends what a hostile one would (not-JSON text, client-publish, parameter,
/// service and asset requests, random binary frames) is offered no capability, still sees the
/// view, and the run's final weights are those of the same run without a view.
#[test]
fn a_client_sending_garbage_is_offered_nothing_and_changes_no_bit() {
    let p = IoxPrefix::new("live-garbage");
    let common = [
        "--actors", "0", "--envs", "4", "--steps", "40960", "--record", "none",
    ];
    let quiet_dir = tmp("live-garbage-quiet");
    let quiet = checkpoint(&train(&p, &quiet_dir, &common));
    let dir = tmp("live-garbage");
    let port = free_port();
    let addr = format!("127.0.0.1:{port}");
    let mut args = common.to_vec();
    args.extend_from_slice(&["--live", &addr]);
    let mut child = spawn_train(&p, &dir, &args);
    let lines = Lines::of_stderr(&mut child);
    lines.wait_for("live view: ws://", Duration::from_secs(60));
    let view = live_client_with(port, &["--garbage"]);
    let out = child.wait_with_output().expect("learner exits");
    let log = lines.text();
    assert!(out.status.success(), "train --live failed: {log}");
    assert_eq!(view["capabilities"], serde_json::json!([]), "{view}");
    assert!(view["metrics"]["iteration"].as_u64().is_some(), "{view}");
    let watched: ganglion_common::metrics::TrainSummary = serde_json::from_str(
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .last()
            .unwrap_or(""),
    )
    .expect("train --json summary");
    assert!(
        same_tensors(&quiet, &watched.checkpoint),
        "a garbage-sending client changed the run's weights"
    );
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&quiet_dir);
}
