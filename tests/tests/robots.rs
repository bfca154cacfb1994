//! Robots from MJCF files. Every shipped robot trains through the real binary, a run
//! on a robot file keeps its robot (eval and actor processes load it from config.toml), and a
//! file the loader refuses gives one line naming its file and line.

use ganglion_tests::{IoxPrefix, assert_ok, learner, summary, tmp};
use std::path::PathBuf;

fn asset(name: &str) -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../common/assets")
        .join(name)
        .display()
        .to_string()
}

const SHIPPED: [&str; 7] = [
    "ant.xml",
    "half_cheetah.xml",
    "hopper.xml",
    "walker2d.xml",
    "centipede4.xml",
    "centipede8.xml",
    "centipede12.xml",
];

#[test]
fn every_shipped_robot_trains_50k_steps() {
    for name in SHIPPED {
        let dir = tmp(&format!("robot-{name}"));
        let d = dir.display().to_string();
        let f = asset(name);
        let out = learner(&[
            "train",
            "--robot",
            &f,
            "--steps",
            "50000",
            "--actors",
            "0",
            "--envs",
            "4",
            "--record",
            "none",
            "--run-dir",
            &d,
            "--json",
        ]);
        assert_ok(&out, format_args!("train --robot {name}"));
        let s = summary(&out);
        assert!(s.steps >= 50_000, "{name}: {} steps", s.steps);
        let config = std::fs::read_to_string(dir.join("config.toml")).expect("config.toml");
        assert!(
            config.contains("env = \"locomotion\"") && config.contains(name),
            "{name}: config.toml does not keep the task and robot:\n{config}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn a_robot_run_evaluates_and_runs_actor_processes() {
    let p = IoxPrefix::new("robots");
    let dir = tmp("robot-actors");
    let d = dir.display().to_string();
    let f = asset("hopper.xml");
    let out = p
        .learner()
        .args([
            "train",
            "--robot",
            &f,
            "--steps",
            "4096",
            "--actors",
            "1",
            "--envs-per-actor",
            "4",
            "--record",
            "all",
            "--run-dir",
            &d,
            "--json",
        ])
        .output()
        .expect("learner starts");
    assert_ok(&out, "train --robot hopper.xml --actors 1");
    let ckpt = std::fs::read_dir(dir.join("checkpoints"))
        .expect("checkpoints")
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .max()
        .expect("a checkpoint");
    let ev = learner(&[
        "eval",
        "--checkpoint",
        &ckpt.display().to_string(),
        "--episodes",
        "2",
        "--json",
    ]);
    assert_ok(&ev, "eval of a hopper run");
    let j = ganglion_tests::last_json(&ev);
    assert!(
        j["mean_forward_speed"].as_f64().is_some_and(f64::is_finite),
        "{j}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn describe_reports_masses_and_refuses_with_file_and_line() {
    let out = learner(&["describe", "--robot", &asset("half_cheetah.xml"), "--json"]);
    assert_ok(&out, "describe --robot half_cheetah.xml");
    let j = ganglion_tests::last_json(&out);
    let total = j["total_mass"].as_f64().expect("total_mass");
    assert!((total - 14.0).abs() < 1e-9, "settotalmass 14: {total}");
    let bodies = j["bodies"].as_array().expect("bodies");
    let sum: f64 = bodies
        .iter()
        .map(|b| b["mass"].as_f64().expect("mass"))
        .sum();
    assert!((sum - total).abs() < 1e-9 && bodies.len() == 7, "{j}");
    assert_eq!(j["preset"], "half_cheetah");
    let bad = tmp("bad-robot.xml");
    std::fs::write(
        &bad,
        "<mujoco>\n<worldbody>\n<body name=\"b\"><joint name=\"j\"/><geom size=\"0.1\"/></body>\n</worldbody>\n<equality><weld body1=\"b\"/></equality>\n</mujoco>\n",
    )
    .expect("write");
    let out = learner(&["describe", "--robot", &bad.display().to_string()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad-robot.xml:5") && err.contains("equality") && err.lines().count() == 1,
        "{err}"
    );
    let _ = std::fs::remove_file(&bad);
}

fn train_centipede4(policy: &str, dir: &std::path::Path) -> String {
    train_centipede4_with(policy, &[], dir)
}

fn train_centipede4_with(policy: &str, extra: &[&str], dir: &std::path::Path) -> String {
    let d = dir.display().to_string();
    let f = asset("centipede4.xml");
    let mut args = vec![
        "train",
        "--robot",
        &f,
        "--policy",
        policy,
        "--feature-dim",
        "8",
        "--steps",
        "2048",
        "--actors",
        "0",
        "--envs",
        "4",
        "--record",
        "none",
        "--run-dir",
        &d,
        "--json",
    ];
    args.extend(extra);
    let out = learner(&args);
    assert_ok(&out, format_args!("train {policy} on centipede4"));
    summary(&out).checkpoint.display().to_string()
}

#[test]
fn nervenet_transfers_across_body_sizes_and_per_joint_policies_are_refused() {
    let dir = tmp("transfer-nervenet");
    let ckpt = train_centipede4("nervenet", &dir);
    let eval = |robot: Option<&str>| {
        let mut args = vec!["eval", "--checkpoint", &ckpt, "--episodes", "3", "--json"];
        let f = robot.map(asset);
        if let Some(f) = &f {
            args.extend(["--robot", f.as_str()]);
        }
        let out = learner(&args);
        assert_ok(&out, format_args!("eval --robot {robot:?}"));
        ganglion_tests::last_json(&out)
    };
    // On its own robot, the transferred policy is the policy itself.
    assert_eq!(
        eval(None)["mean_return"],
        eval(Some("centipede4.xml"))["mean_return"]
    );
    for other in ["centipede.xml", "centipede8.xml"] {
        let j = eval(Some(other));
        assert!(
            j["mean_forward_speed"].as_f64().is_some_and(f64::is_finite),
            "{other}: {j}"
        );
    }
    for (policy, needle) in [("individual", "head."), ("mlp", "mlp")] {
        let d = tmp(&format!("transfer-{policy}"));
        let c = train_centipede4(policy, &d);
        let out = learner(&[
            "eval",
            "--checkpoint",
            &c,
            "--robot",
            &asset("centipede8.xml"),
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(needle) && err.contains("joint count"),
            "{policy}: {err}"
        );
        let _ = std::fs::remove_dir_all(&d);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn individual_with_per_type_heads_transfers() {
    let dir = tmp("transfer-per-type");
    let ckpt = train_centipede4_with("individual", &["--head-sharing", "per-type"], &dir);
    for other in ["centipede4.xml", "centipede8.xml"] {
        let f = asset(other);
        let out = learner(&[
            "eval",
            "--checkpoint",
            &ckpt,
            "--robot",
            &f,
            "--episodes",
            "2",
            "--json",
        ]);
        assert_ok(&out, format_args!("eval per-type individual on {other}"));
        let j = ganglion_tests::last_json(&out);
        assert!(
            j["mean_forward_speed"].as_f64().is_some_and(f64::is_finite),
            "{other}: {j}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_task_table_sets_the_task_and_is_kept_in_the_run() {
    let dir = tmp("task-table");
    std::fs::create_dir_all(&dir).expect("tmp dir");
    let cfg = dir.join("task.toml");
    std::fs::write(&cfg, "[task]\nmax_steps = 40\nhealthy_reward = 0.5\n").expect("write");
    let run = dir.join("run");
    let (c, r, f) = (
        cfg.display().to_string(),
        run.display().to_string(),
        asset("hopper.xml"),
    );
    let base = [
        "--steps", "2048", "--actors", "0", "--envs", "4", "--record", "none",
    ];
    let mut args = vec![
        "train",
        "--robot",
        &f,
        "--config",
        &c,
        "--run-dir",
        &r,
        "--json",
    ];
    args.extend(base);
    let out = learner(&args);
    assert_ok(&out, "train --config task.toml");
    let written = std::fs::read_to_string(run.join("config.toml")).expect("config.toml");
    assert!(
        written.contains("[task]") && written.contains("max_steps = 40"),
        "{written}"
    );
    let ckpt = summary(&out).checkpoint.display().to_string();
    let ev = learner(&["eval", "--checkpoint", &ckpt, "--episodes", "3", "--json"]);
    assert_ok(&ev, "eval of a run with a [task] table");
    let j = ganglion_tests::last_json(&ev);
    assert!(j["mean_length"].as_f64().is_some_and(|l| l <= 40.0), "{j}");
    // A key that does not fit the task, and one out of range, name the file and the key.
    for (bad, needle) in [
        ("[task]\nhealthy_reward = 0.5\n", "reach"),
        ("[task]\nctrl_cost = 1e300\n", "task.ctrl_cost"),
    ] {
        std::fs::write(&cfg, bad).expect("write");
        let task = if needle == "reach" {
            "reach"
        } else {
            "locomotion"
        };
        let robot = if task == "reach" {
            asset("pr2.xml")
        } else {
            f.clone()
        };
        let out = learner(&[
            "train", "--task", task, "--robot", &robot, "--config", &c, "--steps", "2048",
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            out.status.code() == Some(2) && err.contains("task.toml") && err.contains(needle),
            "{bad}: {err}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
