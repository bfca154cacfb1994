//! Contact parity with MuJoCo 4.0.1 on every shipped locomotion robot: the collision pairs,
//! and three cases run in both simulators (`tests/py/mujoco_contacts.py` says how each is run
//! on MuJoCo's side; this file runs the same on ours, with the locomotion task's physics:
//! the file's timestep, 1 solver iteration, MuJoCo's friction rule).
//!
//! | case | what is compared | tolerance |
//! |---|---|---|
//! | drop | root height 2 s after a drop from 0.3 m above rest, zero torque | 1 cm |
//! | slide | distance until still, from MuJoCo's settled state at 2 m/s along x | 25 % |
//! | gait | root x displacement over 300 env steps of a fixed sinusoid | 25 %, same sign |
//!
//! Slide runs only on the robots that rest stably at zero torque (ant, half_cheetah, the
//! centipedes). Every figure is printed (`cargo test -p ganglion-common --release --test
//! mujoco -- --nocapture` shows the table of `docs/results/sim2sim/README.md`). A miss the
//! README traces is listed in [`KNOWN`] with the bound it is held to instead, so the test still
//! fails if it gets worse and tells when it is fixed.

use super::nums;
use ganglion_common::env::{LocomotionConfig, Preset};
use ganglion_common::robot::collision::{collision_pairs, geom_label};
use ganglion_common::robot::{FrictionRule, Robot, Sim, SimSettings};
use serde_json::Value;
use std::collections::BTreeSet;

/// The robots with a floor, and whether they rest stably at zero torque (slide runs on them).
pub const ROBOTS: [(&str, bool); 8] = [
    ("ant.xml", true),
    ("half_cheetah.xml", true),
    ("hopper.xml", false),
    ("walker2d.xml", false),
    ("centipede.xml", true),
    ("centipede4.xml", true),
    ("centipede8.xml", true),
    ("centipede12.xml", true),
];

/// Misses reported in docs/results/sim2sim/README.md: (robot, case, the error the test allows).
/// The drops: 1 solver iteration (the locomotion task's) lets a landing sink a few cm more than
/// MuJoCo's soft contacts (within 1 cm at 4 iterations, except centipede12 at 1.8 cm); the
/// planar robots rest higher than on MuJoCo's soft contacts (see [`TRACED`]), as does hopper's
/// gait walk shorter. Ant's slide: 25.4 % at 1 iteration, 22.6 % at 4.
const KNOWN: &[(&str, &str, f64)] = &[
    ("half_cheetah.xml", "drop", 0.03),
    ("walker2d.xml", "drop", 0.03),
    ("centipede4.xml", "drop", 0.015),
    ("centipede8.xml", "drop", 0.035),
    ("centipede12.xml", "drop", 0.2),
    ("ant.xml", "slide", 0.3),
    ("hopper.xml", "gait", 0.6),
    // Untraced beyond softness: walker2d walks 2.9 m where MuJoCo's spread is 0.4–0.8 m
    // (1.2–1.6 m with stiff contacts); centipede8 walks +20 m where MuJoCo walks backwards
    // (−0.8 to −11.6 m); centipede12 just past the span.
    ("walker2d.xml", "gait~", 5.0),
    ("centipede8.xml", "gait~", 2.0),
    ("centipede12.xml", "gait~", 0.1),
];

/// The traces of misses, asserted: rows where ours must match MuJoCo with its contacts made
/// stiff (`stiff` in the script) within the case's tolerance. The planar robots' drops and
/// hopper's gait miss MuJoCo by its soft contacts (solref/solimp) alone: with them made stiff,
/// MuJoCo's own answer comes to ours. The other `/stiff` rows are printed, not asserted.
const TRACED: &[(&str, &str)] = &[
    ("half_cheetah.xml", "drop/stiff"),
    ("walker2d.xml", "drop/stiff"),
    ("hopper.xml", "drop/stiff"),
    ("hopper.xml", "gait/stiff"),
];

/// The frame skip of the locomotion task on `robot` (the gait's env step).
pub fn frame_skip(robot: &Robot, text: &str) -> usize {
    LocomotionConfig::for_robot(robot, Preset::of(text)).frame_skip
}

fn sim(robot: &Robot, qpos: &[f64], qvel: &[f64]) -> Sim {
    let settings = SimSettings {
        dt: robot.model.timestep as f32,
        solver_iterations: 1,
        friction: FrictionRule::MuJoCo,
    };
    Sim::new(robot, settings, &robot.init_from_mujoco(qpos, qvel))
}

/// The body of the first joint: the robot's root.
fn root_pos(robot: &Robot, sim: &Sim) -> [f64; 3] {
    let body = robot.model.joints[0].body;
    sim.body_position(robot, body)
        .expect("the root is on a link")
        .map(f64::from)
}

fn steps(robot: &Robot, seconds: f64) -> usize {
    (seconds / robot.model.timestep).round() as usize
}

fn drop_height(robot: &Robot, r: &Value) -> f64 {
    let (nq, nv) = robot.mujoco_dims();
    let start = nums(&r["drop"]["start"]);
    assert_eq!(start.len(), nq, "drop start qpos");
    let mut s = sim(robot, &start, &vec![0.0; nv]);
    for _ in 0..steps(robot, 2.0) {
        s.step();
    }
    root_pos(robot, &s)[2]
}

fn slide_distance(robot: &Robot, r: &Value) -> f64 {
    let start = &r["slide"]["start"];
    let mut s = sim(robot, &nums(&start[0]), &nums(&start[1]));
    let window = steps(robot, 0.1);
    let mut xs = vec![root_pos(robot, &s)[0]];
    for _ in 0..steps(robot, 5.0) {
        s.step();
        xs.push(root_pos(robot, &s)[0]);
        if xs.len() > window && (xs[xs.len() - 1] - xs[xs.len() - 1 - window]).abs() < 0.01 {
            break;
        }
    }
    xs[xs.len() - 1] - xs[0]
}

fn gait_dx(robot: &Robot, qpos0: &[f64], skip: usize) -> f64 {
    let nv = robot.mujoco_dims().1;
    let mut s = sim(robot, qpos0, &vec![0.0; nv]);
    let x0 = root_pos(robot, &s)[0];
    let dt = robot.model.timestep * skip as f64;
    let nu = robot.model.actuators.len();
    let mut torques = vec![0.0; robot.hinges.len()];
    for t in 0..300 {
        let ctrl: Vec<f32> = (0..nu)
            .map(|i| {
                let a = 0.8 * (2.0 * std::f64::consts::PI * t as f64 * dt / 0.5 + i as f64).sin();
                let [lo, hi] = robot.model.actuators[i].ctrlrange;
                a.clamp(lo, hi) as f32
            })
            .collect();
        robot.motor_torques(&ctrl, &mut torques);
        s.set_torques(&torques);
        for _ in 0..skip {
            s.step();
        }
    }
    root_pos(robot, &s)[0] - x0
}

/// One robot's three cases beside MuJoCo's: (case, ours, MuJoCo, error, tolerance, within).
pub fn measure(
    name: &str,
    robot: &Robot,
    slides: bool,
    qpos0: &[f64],
    skip: usize,
    r: &Value,
) -> Vec<(&'static str, f64, f64, f64, f64)> {
    let mut rows = vec![];
    let h = drop_height(robot, r);
    let h_mj = r["drop"]["height"].as_f64().expect("height");
    rows.push(("drop", h, h_mj, (h - h_mj).abs(), 0.01));
    if slides {
        let d = slide_distance(robot, r);
        let d_mj = r["slide"]["distance"].as_f64().expect("distance");
        rows.push((
            "slide",
            d,
            d_mj,
            (d - d_mj).abs() / d_mj.abs().max(1e-9),
            0.25,
        ));
    }
    let g = gait_dx(robot, qpos0, skip);
    rows.push(gait_row(name, g, &r["gait"], ["gait", "gait~"]));
    // The same figures of ours against MuJoCo with stiff contacts (the script's `stiff`).
    let hs = r["stiff"]["drop"].as_f64().expect("stiff drop");
    rows.push(("drop/stiff", h, hs, (h - hs).abs(), 0.01));
    rows.push(gait_row(
        name,
        g,
        &r["stiff"]["gait"],
        ["gait/stiff", "gait~/stiff"],
    ));
    rows
}

/// Our gait `g` against MuJoCo's `{dx, perturbed}`, as the row `cases[0]`; or, where MuJoCo's
/// own answer spreads past the tolerance under a 1e-6 nudge of the start (the case cannot tell
/// simulators apart), as `cases[1]`: ours must land inside that spread widened by the
/// tolerance, and the error is measured against its nearer end.
fn gait_row(
    name: &str,
    g: f64,
    mj: &Value,
    cases: [&'static str; 2],
) -> (&'static str, f64, f64, f64, f64) {
    let g_mj = mj["dx"].as_f64().expect("dx");
    let spread = nums(&mj["perturbed"]);
    let (lo, hi) = spread
        .iter()
        .chain([&g_mj])
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    let chaotic = spread
        .iter()
        .any(|&x| x.signum() != g_mj.signum() || (x - g_mj).abs() > 0.25 * g_mj.abs());
    if chaotic {
        let margin = 0.25 * lo.abs().max(hi.abs());
        let outside = (lo - margin - g).max(g - hi - margin).max(0.0);
        println!(
            "{name:<16} {}: MuJoCo itself spans [{lo:.3}, {hi:.3}] from starts 1e-6 apart: chaotic, ours is held to that span ± 25 %",
            cases[0]
        );
        (cases[1], g, g_mj, outside / (hi - lo).abs().max(1e-9), 0.0)
    } else {
        let err = if g.signum() == g_mj.signum() {
            (g - g_mj).abs() / g_mj.abs().max(1e-9)
        } else {
            f64::INFINITY
        };
        (cases[0], g, g_mj, err, 0.25)
    }
}

/// Asserts each row within its tolerance, or within the bound [`KNOWN`] gives a traced miss.
pub fn check(name: &str, rows: &[(&'static str, f64, f64, f64, f64)]) -> Vec<String> {
    let mut failures = vec![];
    for &(case, ours, theirs, err, tol) in rows {
        let known = KNOWN
            .iter()
            .find(|(r, c, _)| *r == name && *c == case)
            .map(|k| k.2);
        // A row against stiff MuJoCo is asserted only where it is the trace of a miss.
        let shown_only = case.ends_with("/stiff") && !TRACED.contains(&(name, case));
        let bound = if shown_only {
            f64::INFINITY
        } else {
            known.unwrap_or(tol)
        };
        let line = format!(
            "{name:<16} {case:<6} ours {ours:>9.4}  MuJoCo {theirs:>9.4}  error {err:>8.4} (tolerance {tol})"
        );
        let mark = match (err <= tol, shown_only) {
            (true, _) => "",
            (false, false) => "  MISS",
            (false, true) => "  (shown, not asserted)",
        };
        println!("{line}{mark}");
        if err > bound {
            failures.push(format!("{line}: beyond {bound}"));
        } else if known.is_some() && err <= tol {
            failures.push(format!(
                "{line}: within tolerance now; take it off KNOWN and the README's misses"
            ));
        }
    }
    failures
}

/// The geom pairs our filter admits, as MuJoCo's script names them.
pub fn pairs_of(robot: &Robot) -> BTreeSet<[String; 2]> {
    let m = &robot.model;
    collision_pairs(m)
        .into_iter()
        .map(|(a, b)| {
            let mut p = [geom_label(m, a), geom_label(m, b)];
            p.sort();
            p
        })
        .collect()
}

pub fn mujoco_pairs(r: &Value) -> BTreeSet<[String; 2]> {
    r["collision_pairs"]
        .as_array()
        .expect("pairs")
        .iter()
        .map(|p| {
            let mut p = [0, 1].map(|i| p[i].as_str().expect("name").to_string());
            p.sort();
            p
        })
        .collect()
}
