//! ganglion's robots against MuJoCo (PyPI `mujoco`, pinned in tests/py/requirements.txt), on
//! every shipped robot: each body's mass and inertia within 0.1 %, the bodies' world positions
//! at qpos0 within 1e-6 m, and at 20 random states the mass matrix with armature (`mj_fullM`)
//! and the bias forces (`qfrc_bias`) within 0.1 % of the largest entry, and the spring and
//! damper forces separately (ganglion integrates damping implicitly, MuJoCo's qacc is explicit).
//!
//! The reference comes from `tests/py/mujoco_reference.py` run by `python3` (or
//! `$GANGLION_PYTHON`). Without it the test fails; `GANGLION_SKIP_MUJOCO=1` skips it for a
//! local run (CI never sets it).

#[path = "mujoco/contacts.rs"]
mod contacts;

use ganglion_common::robot::{FrictionRule, Robot, Sim, SimSettings};
use serde_json::Value;
use std::path::PathBuf;
use std::process::Command;

const ROBOTS: [&str; 8] = [
    "ant.xml",
    "half_cheetah.xml",
    "hopper.xml",
    "walker2d.xml",
    "centipede.xml",
    "centipede4.xml",
    "pr2.xml",
    "centipede8.xml",
];

fn reference(files: &[PathBuf]) -> Option<Value> {
    let args: Vec<String> = std::iter::once("16".to_string())
        .chain(files.iter().map(|f| f.display().to_string()))
        .collect();
    python_json("mujoco_reference.py", &args)
}

/// Runs `tests/py/SCRIPT ARGS…` and parses its JSON; `None` only when the MuJoCo comparison is
/// skipped on purpose.
fn python_json(script: &str, args: &[String]) -> Option<Value> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let python = std::env::var("GANGLION_PYTHON").unwrap_or_else(|_| "python3".into());
    // MuJoCo writes its warnings (settotalmass is deprecated) to MUJOCO_LOG.TXT in the
    // working folder: keep that out of the source tree.
    let out = Command::new(&python)
        .current_dir(std::env::temp_dir())
        .arg(root.join("tests/py").join(script))
        .args(args)
        .output();
    let skip = std::env::var_os("GANGLION_SKIP_MUJOCO").is_some();
    match out {
        Ok(o) if o.status.success() => {
            Some(serde_json::from_slice(&o.stdout).expect("the reference script prints JSON"))
        }
        _ if skip => {
            eprintln!("GANGLION_SKIP_MUJOCO is set: the MuJoCo comparison is skipped");
            None
        }
        Ok(o) => panic!(
            "{python} tests/py/{script} failed (pip install -r tests/py/requirements.txt, or GANGLION_SKIP_MUJOCO=1 to skip locally): {}",
            String::from_utf8_lossy(&o.stderr)
                .lines()
                .last()
                .unwrap_or("")
        ),
        Err(e) => panic!("cannot run {python}: {e}"),
    }
}

fn nums(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn close_rel(what: &str, ours: &[f64], theirs: &[f64], rel: f64) {
    let scale = theirs.iter().fold(0.0f64, |m, x| m.max(x.abs())).max(1e-12);
    for (i, (a, b)) in ours.iter().zip(theirs).enumerate() {
        assert!(
            (a - b).abs() <= rel * scale,
            "{what}[{i}]: ours {a}, MuJoCo {b} (largest entry {scale})"
        );
    }
    assert_eq!(ours.len(), theirs.len(), "{what}: length");
}

fn check_bodies(name: &str, robot: &Robot, r: &Value) {
    let bodies = r["bodies"].as_array().expect("bodies");
    assert_eq!(bodies.len(), robot.model.bodies.len(), "{name}: body count");
    let settings = SimSettings {
        dt: 0.002,
        solver_iterations: 1,
        friction: FrictionRule::MuJoCo,
    };
    let init = ganglion_common::robot::SimInit {
        q: robot.reference_q(),
        ..Default::default()
    };
    let sim = Sim::new(robot, settings, &init);
    for (b, rb) in bodies.iter().enumerate().skip(1) {
        let ours = robot.body_inertia(b);
        let what = format!("{name}: body {} ({})", b, robot.model.bodies[b].name);
        let mass = rb["mass"].as_f64().expect("mass");
        assert!(
            (ours.mass - mass).abs() <= 1e-3 * mass,
            "{what}: mass {} vs {mass}",
            ours.mass
        );
        let inertia: Vec<f64> = rb["inertia"]
            .as_array()
            .expect("rows")
            .iter()
            .flat_map(nums)
            .collect();
        let flat: Vec<f64> = ours.inertia.iter().flatten().copied().collect();
        close_rel(&format!("{what} inertia"), &flat, &inertia, 1e-3);
        let com = nums(&rb["com"]);
        for k in 0..3 {
            assert!(
                (ours.com[k] - com[k]).abs() < 1e-6,
                "{what}: com {:?} vs {com:?}",
                ours.com
            );
        }
        let p = sim.body_position(robot, b).expect("body on a link");
        let x = nums(&rb["xpos"]);
        for k in 0..3 {
            assert!(
                (p[k] as f64 - x[k]).abs() <= 1e-6,
                "{what}: position {p:?}, MuJoCo {x:?}"
            );
        }
    }
}

fn check_states(name: &str, robot: &Robot, r: &Value) {
    let settings = SimSettings {
        dt: 1e-6,
        solver_iterations: 1,
        friction: FrictionRule::MuJoCo,
    };
    for (s, st) in r["states"].as_array().expect("states").iter().enumerate() {
        let init = robot.init_from_mujoco(&nums(&st["qpos"]), &nums(&st["qvel"]));
        let mut sim = Sim::new(robot, settings, &init);
        let js = sim.joint_space(robot);
        let what = |q: &str| format!("{name} state {s}: {q}");
        let m_ref: Vec<f64> = st["mass_matrix"]
            .as_array()
            .expect("rows")
            .iter()
            .flat_map(nums)
            .collect();
        let m: Vec<f64> = js.mass.iter().flatten().copied().collect();
        close_rel(&what("mass matrix"), &m, &m_ref, 1e-3);
        close_rel(&what("bias"), &js.bias, &nums(&st["bias"]), 1e-3);
        close_rel(&what("spring"), &js.spring, &nums(&st["spring"]), 1e-4);
        close_rel(&what("damper"), &js.damper, &nums(&st["damper"]), 1e-4);
    }
}

#[test]
fn robots_match_mujoco() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets");
    let files: Vec<PathBuf> = ROBOTS.iter().map(|f| dir.join(f)).collect();
    let Some(refs) = reference(&files) else {
        return;
    };
    for (name, file) in ROBOTS.iter().zip(&files) {
        let robot = Robot::load(file).unwrap_or_else(|e| panic!("{e}"));
        let r = &refs[file.display().to_string()];
        check_bodies(name, &robot, r);
        check_states(name, &robot, r);
    }
}

#[test]
fn collision_pairs_and_contacts_match_mujoco() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets");
    let mut robots = vec![];
    let mut args = vec![];
    for (file, slides) in contacts::ROBOTS.iter().copied().chain([("pr2.xml", false)]) {
        let path = dir.join(file);
        let text = std::fs::read_to_string(&path).expect("shipped robot");
        let robot = Robot::from_mjcf(&text, file).unwrap_or_else(|e| panic!("{e}"));
        let skip = if file == "pr2.xml" {
            0
        } else {
            contacts::frame_skip(&robot, &text)
        };
        let flag = if slides { "@slide" } else { "" };
        args.push(format!("{}@{skip}{flag}", path.display()));
        robots.push((file, path, robot, slides, skip));
    }
    let Some(refs) = python_json("mujoco_contacts.py", &args) else {
        return;
    };
    let mut failures = vec![];
    for (file, path, robot, slides, skip) in &robots {
        let r = &refs[path.display().to_string()];
        assert_eq!(
            contacts::pairs_of(robot),
            contacts::mujoco_pairs(r),
            "{file}: the collision pairs differ from MuJoCo's filter"
        );
        if *skip == 0 {
            continue;
        }
        let rest = nums(&r["rest"]);
        let rows = contacts::measure(file, robot, *slides, &rest, *skip, r);
        failures.extend(contacts::check(file, &rows));
    }
    assert!(
        failures.is_empty(),
        "contact parity:\n{}",
        failures.join("\n")
    );
}
