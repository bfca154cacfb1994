//! The shipped robots: Gymnasium's four load with MuJoCo's masses and actuators, the
//! centipede family comes from the generator, and every joint graph follows the one rule.

use ganglion_common::robot::{JointKind, Robot, centipede_xml};
use std::path::PathBuf;

fn asset(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("assets")
        .join(name)
}

fn load(name: &str) -> Robot {
    Robot::load(&asset(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// MuJoCo 4.0.1's `body_mass.sum()` and `nu` on Gymnasium's own files (the MuJoCo
/// comparison test checks every body; these pin the totals without Python).
const GYMNASIUM: [(&str, f64, usize); 4] = [
    ("ant.xml", 0.9108800827073915, 8),
    ("half_cheetah.xml", 14.000000000000002, 6),
    ("hopper.xml", 15.820013405927003, 3),
    ("walker2d.xml", 23.67713663255508, 6),
];

#[test]
fn gymnasium_robots_have_mujocos_mass_and_actuators() {
    for (name, mass, nu) in GYMNASIUM {
        let r = load(name);
        let m = r.model.total_mass();
        assert!(
            (m - mass).abs() <= 1e-9 * mass,
            "{name}: {m} kg, MuJoCo {mass}"
        );
        assert_eq!(r.model.actuators.len(), nu, "{name}");
    }
}

#[test]
fn shipped_centipedes_are_the_generators_output() {
    for legs in [4, 8, 12] {
        let path = asset(&format!("centipede{legs}.xml"));
        let text = centipede_xml(legs);
        if std::env::var_os("GANGLION_WRITE_ASSETS").is_some() {
            std::fs::write(&path, &text).expect("write asset");
        }
        let shipped = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            shipped == text,
            "{} differs from centipede_xml({legs}); rerun with GANGLION_WRITE_ASSETS=1",
            path.display()
        );
    }
}

#[test]
fn generated_centipede_six_is_centipede_xml() {
    let ours = Robot::from_mjcf(&centipede_xml(6), "gen6").expect("generated six loads");
    let shipped = Robot::centipede();
    let (a, b) = (&ours.model, &shipped.model);
    assert_eq!(a.bodies.len(), b.bodies.len());
    for (x, y) in a.bodies.iter().zip(&b.bodies) {
        assert_eq!((&x.name, x.parent, x.pos), (&y.name, y.parent, y.pos));
    }
    for (x, y) in a.joints.iter().zip(&b.joints) {
        assert_eq!(
            (&x.name, x.axis, x.pos, x.range),
            (&y.name, y.axis, y.pos, y.range)
        );
        assert_eq!((x.damping, x.armature), (y.damping, y.armature));
    }
    for (x, y) in a.geoms.iter().zip(&b.geoms) {
        assert_eq!(
            (&x.shape, x.density, x.friction),
            (&y.shape, y.density, y.friction)
        );
    }
    let acts = |m: &ganglion_common::robot::Model| -> Vec<(String, f64)> {
        m.actuators
            .iter()
            .map(|x| (m.joints[x.joint].name.clone(), x.gear))
            .collect()
    };
    assert_eq!(acts(a), acts(b));
}

/// NerveNet's `nB`/`nN,Rn` graph of a centipede with `legs` legs, built from its rule as
/// robots.md §3.4 states it for CentipedeSix: root–hip of each leg on torso 0 and root–body_1;
/// hip_i–ankle_i; body_k–bodyupdown_k, body_k–hips of torso k's legs, body_k–body_{k+1}.
fn nervenet_edges(legs: usize) -> Vec<(String, String)> {
    let hip = |i: usize| {
        format!(
            "{}_{i}",
            if i.is_multiple_of(2) {
                "lefthip"
            } else {
                "righthip"
            }
        )
    };
    let torsos = legs / 2;
    let mut e = vec![];
    let head = |k: usize| {
        if k == 0 {
            "torso_0".to_string()
        } else {
            format!("body_{k}")
        }
    };
    for k in 0..torsos {
        if k > 0 {
            e.push((head(k - 1), head(k)));
            e.push((head(k), format!("bodyupdown_{k}")));
        }
        for i in [2 * k, 2 * k + 1] {
            e.push((head(k), hip(i)));
            e.push((hip(i), format!("ankle_{i}")));
        }
    }
    e.sort();
    e
}

#[test]
fn centipede_graphs_are_nervenets() {
    for legs in [4, 6, 8, 12] {
        let r = Robot::from_mjcf(&centipede_xml(legs), "gen").expect("loads");
        let g = &r.graph;
        assert_eq!(g.num_nodes(), 1 + 3 * legs - 2, "{legs} legs");
        assert_eq!(r.model.actuators.len(), 3 * legs - 2);
        let name = |id: ganglion_common::robot::NodeId| g.nodes()[id.index()].name.clone();
        let mut ours: Vec<(String, String)> =
            g.edges().iter().map(|&(a, b)| (name(a), name(b))).collect();
        ours.sort();
        assert_eq!(ours, nervenet_edges(legs), "{legs} legs");
        let mass = r.model.total_mass();
        let expect = 22.93 / 6.0 * legs as f64;
        assert!(
            (mass - expect).abs() < 0.01 * expect,
            "{legs} legs: {mass} kg"
        );
    }
}

#[test]
fn planar_roots_are_slides_and_a_hinge() {
    for name in ["half_cheetah.xml", "hopper.xml", "walker2d.xml"] {
        let r = load(name);
        let kinds: Vec<JointKind> = r.model.joints[..3].iter().map(|j| j.kind).collect();
        assert_eq!(
            kinds,
            [JointKind::Slide, JointKind::Slide, JointKind::Hinge],
            "{name}"
        );
        assert!(!r.articulation.free_base);
        // The root joints are unactuated, so every joint node hangs off the root by the rule.
        assert_eq!(r.graph.num_nodes(), 1 + r.model.actuators.len());
    }
}
