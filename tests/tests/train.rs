//! Training and evaluation through the real binary: a short run, its files, and its errors.

use ganglion_tests::{assert_ok, last_json, learner, split_safetensors, tmp};
use std::path::PathBuf;

#[test]
fn short_train_then_eval() {
    let dir = tmp("train");
    let d = dir.display().to_string();
    let out = learner(&[
        "train",
        "--env",
        "pr2",
        "--policy",
        "individual",
        "--feature-dim",
        "4",
        "--steps",
        "3000",
        "--actors",
        "0",
        "--envs",
        "4",
        "--seed",
        "3",
        "--run-dir",
        &d,
        "--json",
    ]);
    assert_ok(&out, "train");
    let j = last_json(&out);
    // 3000 steps round up to two whole iterations of 2048.
    assert_eq!(j["steps"], 4096);
    assert!(j["steps_per_s"].as_f64().is_some_and(|x| x > 0.0));
    let ck = j["checkpoint"]
        .as_str()
        .expect("checkpoint path")
        .to_string();
    assert!(PathBuf::from(&ck).exists());
    assert!(dir.join("config.toml").exists());
    let metrics = std::fs::read_to_string(dir.join("metrics.csv")).expect("metrics.csv");
    assert_eq!(
        metrics.lines().count(),
        3,
        "header + one line per iteration"
    );
    assert!(metrics.starts_with(
        "step,iteration,wall_s,steps_per_s,episodes,mean_return,mean_length,loss/policy,loss/value"
    ));

    let out = learner(&[
        "eval",
        "--checkpoint",
        &ck,
        "--episodes",
        "5",
        "--seed",
        "9",
        "--json",
    ]);
    assert_ok(&out, "eval");
    let e = last_json(&out);
    for key in [
        "mean_return",
        "std_return",
        "mean_length",
        "mean_final_distance",
        "success_rate",
    ] {
        assert!(e[key].as_f64().is_some(), "eval --json lacks {key}: {e}");
    }
    assert_eq!(e["mean_length"], 100.0);

    // Same seed, same run: bit-identical checkpoints.
    let dir2 = tmp("train2");
    let out = learner(&[
        "train",
        "--steps",
        "3000",
        "--actors",
        "0",
        "--envs",
        "4",
        "--seed",
        "3",
        "--run-dir",
        &dir2.display().to_string(),
        "--json",
    ]);
    let ck2 = last_json(&out)["checkpoint"]
        .as_str()
        .expect("checkpoint")
        .to_string();
    let a = std::fs::read(&ck).expect("ckpt");
    let b = std::fs::read(&ck2).expect("ckpt2");
    let (ha, da) = split_safetensors(&a);
    let (hb, db) = split_safetensors(&b);
    assert_eq!(ha, hb, "same seed gave different checkpoint headers");
    assert!(da == db, "same seed gave different tensor data");

    // A flipped bit in the tensor data is refused in one line.
    let mut bytes = a.clone();
    let n = bytes.len();
    bytes[n - 5] ^= 1;
    let bad = dir.join("bad.safetensors");
    std::fs::write(&bad, &bytes).expect("write");
    let out = learner(&["eval", "--checkpoint", &bad.display().to_string()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("checksum mismatch"), "{err}");
}

#[test]
fn bad_config_is_a_one_line_error() {
    let dir = tmp("cfg");
    std::fs::create_dir_all(&dir).expect("dir");
    let cfg = dir.join("ppo.toml");
    std::fs::write(&cfg, "gamma = 0.99\nlearning_rat = 0.1\n").expect("write");
    let run = dir.join("run").display().to_string();
    let out = learner(&[
        "train",
        "--steps",
        "10",
        "--config",
        &cfg.display().to_string(),
        "--run-dir",
        &run,
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("ppo.toml") && err.contains("learning_rat"),
        "{err}"
    );
    std::fs::write(&cfg, "clip = -1\n").expect("write");
    let out = learner(&[
        "train",
        "--steps",
        "10",
        "--config",
        &cfg.display().to_string(),
        "--run-dir",
        &run,
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("field 'clip' = -1 must be positive"), "{err}");
}

#[test]
fn describe_counts_parameters_by_component() {
    let out = learner(&[
        "describe",
        "--env",
        "centipede",
        "--policy",
        "nervenet",
        "--feature-dim",
        "64",
        "--json",
    ]);
    let j = last_json(&out);
    let p = &j["params"];
    let sum: u64 = ["encoder", "propagation", "heads", "log_std"]
        .iter()
        .map(|k| p[*k].as_u64().expect("count"))
        .sum();
    assert_eq!(p["policy_total"].as_u64(), Some(sum));
    assert_eq!(
        p["total"].as_u64(),
        Some(sum + p["value"].as_u64().expect("value"))
    );
}
