//! Training and evaluation through the real binary: a short run, its files, and its errors.

use ganglion_tests::{
    assert_ok, last_json, learner, metrics, same_tensors, split_safetensors, summary, tmp,
};
use std::path::{Path, PathBuf};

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
    let j = summary(&out);
    // 3000 steps round up to two whole iterations of 2048.
    assert_eq!(j.steps, 4096);
    assert!(j.steps_per_s > 0.0);
    let ck = j.checkpoint.display().to_string();
    assert!(PathBuf::from(&ck).exists());
    assert!(dir.join("config.toml").exists());
    let rows = metrics(&dir);
    assert_eq!(
        rows.iter()
            .map(|r| (r.step, r.iteration))
            .collect::<Vec<_>>(),
        [(2048, 1), (4096, 2)],
        "one row per iteration"
    );
    assert!(rows.iter().all(|r| r.lr > 0.0 && r.policy_loss.is_finite()));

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
    let ck2 = summary(&out).checkpoint;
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

/// A short in-process run, as the acceptance check trains it.
const SMALL: [&str; 8] = [
    "--steps", "2048", "--actors", "0", "--envs", "8", "--record", "none",
];

/// `train --config dir/cfg.toml` (holding `text`) with [`SMALL`] into `dir/run`.
fn train_with_config(dir: &Path, text: &str, extra: &[&str]) -> std::process::Output {
    std::fs::create_dir_all(dir).expect("dir");
    let cfg = dir.join("cfg.toml");
    std::fs::write(&cfg, text).expect("write");
    let run = dir.join("run").display().to_string();
    let c = cfg.display().to_string();
    let args = [
        &["train", "--config", &c],
        &SMALL[..],
        &["--run-dir", &run, "--json"],
    ];
    learner(&[&args.concat()[..], extra].concat())
}

/// Exit 2 and exactly one stderr line, which contains every one of `needles`.
#[track_caller]
fn refused(out: &std::process::Output, needles: &[&str]) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "`{n}` not in: {err}");
    }
    err
}

#[test]
fn bad_config_is_a_one_line_error() {
    let dir = tmp("cfg");
    let out = train_with_config(&dir, "gamma = 0.99\nlearning_rat = 0.1\n", &[]);
    refused(&out, &["cfg.toml:2: unknown field `learning_rat`"]);
    let out = train_with_config(&dir, "clip = \"wide\"\n", &[]);
    refused(
        &out,
        &["cfg.toml:1: clip: invalid type: string \"wide\", expected f64"],
    );
    let out = train_with_config(&dir, "[run]\nenv = \"pr2\"\n", &[]);
    refused(&out, &["cfg.toml", "missing field"]);
    assert!(!dir.join("run").exists(), "a refused run left a folder");
}

#[test]
fn absurd_ppo_values_are_refused_naming_key_value_and_range() {
    let dir = tmp("absurd");
    for (kv, range) in [
        ("lr = 1e300", "(0, 1]"),
        ("clip = 1e300", "(0, 1]"),
        ("vf_coef = 1e300", "[0, 100]"),
        ("ent_coef = 1e300", "[0, 1]"),
        ("adam_eps = 1e300", "[1e-12, 0.01]"),
        ("max_grad_norm = 1e300", "(0, 1000] or \"off\""),
        ("obs_clip = 1e300", "(0, 1000] or \"off\""),
        ("lr = -1", "(0, 1]"),
        ("gamma = 1.5", "[0, 1]"),
        ("epochs = 100000", "[1, 1000]"),
    ] {
        let out = train_with_config(&dir, &format!("{kv}\n"), &[]);
        refused(&out, &[&format!("cfg.toml: {kv} is out of range {range}")]);
        assert!(
            !dir.join("run").exists(),
            "{kv}: a refused run left a folder"
        );
    }
    // Flags too, named as typed.
    let out = train_with_config(&dir, "", &["--feature-dim", "100000"]);
    refused(&out, &["--feature-dim 100000 is out of range [1, 1024]"]);
}

#[test]
fn extreme_but_legal_values_train() {
    let dir = tmp("extremes");
    let text = "gamma = 0.0\ngae_lambda = 0.0\nent_coef = 0.0\nvf_coef = 0.0\nmax_grad_norm = \"off\"\nobs_clip = \"off\"\n";
    let out = train_with_config(&dir, text, &[]);
    assert_ok(
        &out,
        "train with gamma = gae_lambda = ent_coef = vf_coef = 0 and clipping off",
    );
    assert_eq!(summary(&out).steps, 2048);
    let rows = metrics(&dir.join("run"));
    assert!(
        rows.iter()
            .all(|r| r.policy_loss.is_finite() && r.skipped_updates == 0)
    );
    // "off" is written back as "off", so the run resumes and repeats with it.
    let written = std::fs::read_to_string(dir.join("run/config.toml")).expect("config.toml");
    assert!(written.contains("max_grad_norm = \"off\"\n"), "{written}");
    assert!(written.contains("obs_clip = \"off\"\n"), "{written}");
}

#[test]
fn a_run_repeats_bit_identically_from_its_own_config_toml() {
    let (a, b, c) = (tmp("repeat_a"), tmp("repeat_b"), tmp("repeat_c"));
    let (da, db, dc) = (
        a.display().to_string(),
        b.display().to_string(),
        c.display().to_string(),
    );
    let out = learner(&[
        "train",
        "--steps",
        "4096",
        "--actors",
        "0",
        "--envs",
        "8",
        "--record",
        "none",
        "--seed",
        "5",
        "--feature-dim",
        "8",
        "--run-dir",
        &da,
        "--json",
    ]);
    assert_ok(&out, "train a");
    let ck_a = summary(&out).checkpoint;
    let cfg_a = a.join("config.toml").display().to_string();
    let out = learner(&["train", "--config", &cfg_a, "--run-dir", &db, "--json"]);
    assert_ok(&out, "train --config a/config.toml");
    let ck_b = summary(&out).checkpoint;
    assert!(
        same_tensors(&ck_a, &ck_b),
        "repeated from its config.toml, the run differs"
    );
    let text = |d: &Path| std::fs::read_to_string(d.join("config.toml")).expect("config.toml");
    assert_eq!(text(&a), text(&b));
    // Only flags typed on the command line override the file.
    let out = learner(&[
        "train",
        "--config",
        &cfg_a,
        "--run-dir",
        &dc,
        "--seed",
        "6",
        "--steps",
        "2048",
        "--json",
    ]);
    assert_ok(&out, "train --config a/config.toml --seed 6");
    let expected = text(&a)
        .replace("seed = 5\n", "seed = 6\n")
        .replace("steps = 4096\n", "steps = 2048\n");
    assert_eq!(text(&c), expected);
    // --resume keeps the run's own config.toml and refuses another one.
    let out = learner(&["train", "--resume", "--run-dir", &db, "--config", &cfg_a]);
    refused(
        &out,
        &["--config", "a resumed run keeps its own config.toml"],
    );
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
    let n = |key: &str| {
        p[key]
            .as_u64()
            .unwrap_or_else(|| panic!("no count {key}: {p}"))
    };
    // Each component counted by hand from the architecture (docs/policy.md), k = 64, on the
    // centipede's two node types (root 17 wide, joint 8), 145 observations and 16 actions.
    let (k, root, joint, obs, act) = (64u64, 17u64, 8u64, 145u64, 16u64);
    let linear = |i: u64, o: u64| i * o + o;
    assert_eq!(
        (
            j["type_widths"]["root"].as_u64(),
            j["type_widths"]["joint"].as_u64()
        ),
        (Some(root), Some(joint))
    );
    // One tanh layer per type.
    assert_eq!(n("encoder"), linear(root, k) + linear(joint, k));
    // Per type: the message MLP k→k→k and the GRU (input and hidden weights of 3 gates, 3k biases).
    assert_eq!(
        n("propagation"),
        2 * (2 * linear(k, k) + 2 * k * 3 * k + 3 * k)
    );
    // The shared head k→64→64→1.
    assert_eq!(n("heads"), linear(k, 64) + linear(64, 64) + linear(64, 1));
    assert_eq!(n("log_std"), act);
    // The value net on the flat observation, 64→64→1.
    assert_eq!(n("value"), linear(obs, 64) + linear(64, 64) + linear(64, 1));
    let sum = n("encoder") + n("propagation") + n("heads") + n("log_std");
    assert_eq!((n("policy_total"), n("total")), (sum, sum + n("value")));
    assert_eq!(
        sum, 76_305,
        "the count the committed centipede sweep reports"
    );
}

/// `--obs` picks an observation set; the run records it, its actors and eval use it,
/// `describe` shows it, and a set the task does not offer is refused.
#[test]
fn observation_sets_are_chosen_recorded_and_checked() {
    let dir = tmp("obs_broadcast");
    let d = dir.display().to_string();
    let out = learner(&[
        "train",
        "--obs",
        "broadcast",
        "--steps",
        "2048",
        "--actors",
        "1",
        "--envs-per-actor",
        "4",
        "--record",
        "none",
        "--run-dir",
        &d,
        "--json",
    ]);
    assert_ok(&out, "train --obs broadcast");
    let cfg = std::fs::read_to_string(dir.join("config.toml")).expect("config.toml");
    assert!(cfg.contains("obs = \"broadcast\""), "{cfg}");
    let ck = summary(&out).checkpoint.display().to_string();
    let ev = learner(&["eval", "--checkpoint", &ck, "--episodes", "2", "--json"]);
    assert_ok(&ev, "eval of a broadcast run");
    let dims: Vec<u64> = ["nervenet", "broadcast", "jacobian"]
        .iter()
        .map(|o| {
            let out = learner(&["describe", "--env", "pr2", "--obs", o, "--json"]);
            assert_ok(&out, format_args!("describe --obs {o}"));
            let j = last_json(&out);
            assert_eq!(j["obs"], *o);
            j["obs_dim"].as_u64().expect("obs_dim")
        })
        .collect();
    assert_eq!(dims, [23, 44, 69]);
    let bad = learner(&[
        "train",
        "--env",
        "centipede",
        "--obs",
        "jacobian",
        "--run-dir",
        &d,
    ]);
    let e = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(bad.status.code(), Some(2), "{e}");
    assert!(e.contains("--obs") && e.contains("offers nervenet"), "{e}");
}

#[test]
fn an_adaptive_run_resumed_midway_keeps_its_lr_and_its_bits() {
    let dir = tmp("adaptive");
    std::fs::create_dir_all(&dir).expect("dir");
    let cfg = dir.join("ad.toml");
    // A target this low makes NerveNet's rule move the lr at every iteration.
    std::fs::write(
        &cfg,
        "lr_schedule = \"adaptive\"\ntarget_kl = 0.001\ncheckpoint_every = 2\n",
    )
    .expect("write");
    let c = cfg.display().to_string();
    let run = |name: &str, extra: &[&str]| {
        let d = dir.join(name).display().to_string();
        let base = [
            "train", "--actors", "0", "--envs", "8", "--record", "none", "--seed", "4",
        ];
        let out = learner(&[&base[..], &["--run-dir", &d, "--json"], extra].concat());
        assert_ok(&out, format_args!("train {name} {extra:?}"));
        out
    };
    let whole = run("whole", &["--config", &c, "--steps", "16384"]);
    run("split", &["--config", &c, "--steps", "8192"]);
    let resumed = run("split", &["--resume", "--steps", "16384"]);
    let lrs = |name: &str| -> Vec<(u64, f64, Option<f64>)> {
        metrics(&dir.join(name))
            .iter()
            .map(|r| (r.iteration, r.lr, r.kl_batch))
            .collect()
    };
    let (a, b) = (lrs("whole"), lrs("split"));
    assert_eq!(a.len(), 8);
    assert_eq!(
        a, b,
        "the resumed run's lr or batch KL left the uninterrupted one's"
    );
    // The lr moved by NerveNet's factors, /2 or ×1.5, and the batch KL is logged.
    assert!(
        a.windows(2)
            .any(|w| [0.5, 1.5].contains(&(w[1].1 / w[0].1))),
        "{a:?}"
    );
    assert!(
        a.iter()
            .all(|r| r.2.is_some_and(|kl| kl.is_finite() && kl >= 0.0))
    );
    assert!(same_tensors(
        &summary(&whole).checkpoint,
        &summary(&resumed).checkpoint
    ));
    let text = std::fs::read_to_string(dir.join("whole/config.toml")).expect("config");
    assert!(
        text.contains("lr_schedule = \"adaptive\"") && !text.contains("anneal_lr"),
        "{text}"
    );
    // The schedule is the run's: a resumed run refuses another.
    let d = dir.join("split").display().to_string();
    let out = learner(&[
        "train",
        "--resume",
        "--run-dir",
        &d,
        "--lr-schedule",
        "constant",
    ]);
    refused(
        &out,
        &["--lr-schedule", "lr_schedule = \"adaptive\"", "leave"],
    );
}

#[test]
fn an_old_anneal_lr_trains_as_its_schedule_and_a_contradiction_is_refused() {
    let dir = tmp("anneal");
    let out = train_with_config(&dir, "anneal_lr = false\n", &[]);
    assert_ok(&out, "anneal_lr = false");
    let text = std::fs::read_to_string(dir.join("run/config.toml")).expect("config");
    assert!(
        text.contains("lr_schedule = \"constant\"") && !text.contains("anneal_lr"),
        "{text}"
    );
    let out = train_with_config(
        &tmp("anneal2"),
        "anneal_lr = true\nlr_schedule = \"adaptive\"\n",
        &[],
    );
    refused(
        &out,
        &["lr_schedule = \"adaptive\": disagrees with anneal_lr = true"],
    );
    let out = train_with_config(&tmp("anneal3"), "target_kl = 1e300\n", &[]);
    refused(&out, &["target_kl = 1e300 is out of range (0, 1]"]);
}

#[test]
fn resume_refuses_a_flag_that_contradicts_the_run_and_accepts_one_that_repeats_it() {
    let dir = tmp("resume-flags");
    let d = dir.display().to_string();
    let first = learner(
        &[
            &["train", "--seed", "3", "--run-dir", &d, "--json"],
            &SMALL[..],
        ]
        .concat(),
    );
    assert_ok(&first, "train");
    for (flag, value, theirs) in [
        ("--seed", "9", "seed = 3"),
        ("--env", "centipede", "env = \"pr2\""),
        ("--policy", "mlp", "policy = \"individual\""),
        ("--feature-dim", "8", "feature_dim = 4"),
    ] {
        let out = learner(&["train", "--resume", "--run-dir", &d, flag, value]);
        refused(&out, &[flag, theirs, "leave"]);
    }
    // The same values are no contradiction.
    let again = learner(&[
        "train",
        "--resume",
        "--run-dir",
        &d,
        "--seed",
        "3",
        "--env",
        "pr2",
        "--steps",
        "4096",
        "--json",
    ]);
    assert_ok(&again, "resume with the run's own seed and env");
    assert_eq!(summary(&again).steps, 4096);
}
