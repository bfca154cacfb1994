//! Physics fidelity: the rapier multibody against analytic answers and MuJoCo's semantics.

use ganglion_common::env::{Centipede, CentipedeConfig, Env, Reach, ReachConfig};
use ganglion_common::robot::{FrictionRule, Robot, Sim, SimInit, SimSettings};

/// The settings both robots run at: 0.01 s steps, one solver iteration.
const SETTINGS: SimSettings = SimSettings {
    dt: 0.01,
    solver_iterations: 1,
    friction: FrictionRule::Average,
};

/// A sphere of radius 0.1 m and density 1000 on a hinge about z, 0.3 m from the axis.
fn pendulum(damping: f64, armature: f64) -> Robot {
    let xml = format!(
        r#"<mujoco model="pendulum">
  <compiler angle="radian"/>
  <option timestep="0.01" gravity="0 0 0"/>
  <worldbody>
    <body name="arm" pos="0 0 0">
      <joint name="hinge" type="hinge" axis="0 0 1" damping="{damping}" armature="{armature}"/>
      <geom type="sphere" pos="0.3 0 0" size="0.1" density="1000"/>
    </body>
  </worldbody>
  <actuator><motor joint="hinge" gear="1"/></actuator>
</mujoco>"#
    );
    Robot::from_mjcf(&xml, "pendulum.xml").expect("valid pendulum")
}

fn pendulum_inertia() -> f64 {
    let (r, d) = (0.1f64, 0.3f64);
    let m = 1000.0 * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    0.4 * m * r * r + m * d * d
}

fn spin(robot: &Robot, tau: f32, steps: usize) -> f32 {
    let mut sim = Sim::new(robot, SETTINGS, &SimInit::default());
    sim.set_torques(&[tau]);
    for _ in 0..steps {
        sim.step();
    }
    sim.qdot(0)
}

#[test]
fn constant_torque_matches_tau_over_inertia_plus_armature() {
    for armature in [0.0, 0.5] {
        let robot = pendulum(0.0, armature);
        let omega = spin(&robot, 0.2, 50) as f64;
        let expected = 0.2 * 0.5 / (pendulum_inertia() + armature);
        let rel = (omega - expected).abs() / expected;
        assert!(
            rel < 0.005,
            "armature {armature}: ω {omega} vs τt/(I+a) {expected} ({rel:.4} off)"
        );
    }
}

#[test]
fn damping_gives_tau_over_d_terminal_velocity_and_no_hidden_default() {
    let robot = pendulum(2.0, 0.0);
    let omega = spin(&robot, 1.0, 2000) as f64;
    assert!(
        (omega - 0.5).abs() < 0.005,
        "terminal ω {omega}, expected τ/d = 0.5"
    );
    // With damping 0 nothing slows the joint down: rapier's default 0.1 must not apply.
    let free = pendulum(0.0, 0.0);
    let mut sim = Sim::new(
        &free,
        SETTINGS,
        &SimInit {
            qdot: vec![1.0],
            ..SimInit::default()
        },
    );
    for _ in 0..200 {
        sim.step();
    }
    assert!(
        (sim.qdot(0) - 1.0).abs() < 1e-3,
        "undamped joint slowed to {}",
        sim.qdot(0)
    );
}

#[test]
fn pr2_masses_match_mujoco_inertiafromgeom() {
    let robot = Robot::pr2();
    let mut sim = Sim::new(&robot, SETTINGS, &SimInit::default());
    sim.step();
    let total: f32 = sim.world.bodies.iter().map(|(_, b)| b.mass()).sum();
    assert!(
        (total - 13.67).abs() < 0.01,
        "arm mass {total} kg, robots.md says 13.67"
    );
}

#[test]
fn pr2_at_zero_action_stays_at_rest() {
    let mut env = Reach::new(ReachConfig::default());
    let q0 = [0.05, 0.2, -0.3, -0.5, 0.4, -0.2, 0.1];
    env.reset_to(&q0, [0.5, -0.5, 0.0]);
    let before = env.obs().to_vec();
    for _ in 0..100 {
        env.step(&[0.0; 7]).expect("valid action");
    }
    for (i, (a, b)) in env.hinge_angles().iter().zip(q0).enumerate() {
        assert!(
            (*a as f64 - b).abs() < 1e-5,
            "joint {i} drifted from {b} to {a}"
        );
    }
    for (i, (a, b)) in env.obs().iter().zip(&before).enumerate() {
        assert!((a - b).abs() < 1e-5, "obs[{i}] moved from {b} to {a}");
    }
}

#[test]
fn pr2_joint_limits_hold_under_maximal_torque() {
    let robot = Robot::pr2();
    for sign in [-1.0f32, 1.0] {
        let mut env = Reach::new(ReachConfig::default());
        env.reset_to(&[0.0; 7], [0.5, -0.5, 0.0]);
        let mut worst = 0.0f64;
        for t in 0..100 {
            // Alternate joints in opposite directions so every joint is driven hard into a stop.
            let a: Vec<f32> = (0..7)
                .map(|j| {
                    if (j + t / 50) % 2 == 0 {
                        2.0 * sign
                    } else {
                        -2.0 * sign
                    }
                })
                .collect();
            env.step(&a).expect("valid action");
            for (h, q) in env.hinge_angles().iter().enumerate() {
                let [lo, hi] = robot.model.joints[robot.hinges[h]]
                    .range
                    .expect("pr2 joints are limited");
                worst = worst.max(lo - *q as f64).max(*q as f64 - hi);
            }
        }

        // The accepted overshoot under full torque (ARCHITECTURE.md, Physics fidelity).
        assert!(
            worst < 0.01,
            "a joint passed its limit by {worst:.4} rad (bound 0.01)"
        );
    }
}

#[test]
fn pr2_reward_is_minus_the_distance_computed_by_hand() {
    let mut env = Reach::new(ReachConfig::default());
    let target = [0.5f32, -0.3, 0.2];
    env.reset_to(&[0.0; 7], target);
    // At q = 0 the fingertip centre is 0.1 m beyond the wrist at (0.821, −0.6, 0).
    let end = env.end_pos();
    for (a, b) in end.iter().zip([0.921f32, -0.6, 0.0]) {
        assert!((a - b).abs() < 1e-5, "end point {end:?}");
    }
    let out = env.step(&[0.0; 7]).expect("valid action");
    let obs = env.obs();
    let (e, t) = (&obs[0..3], &obs[3..6]);
    assert_eq!(t, &target);
    let d = ((e[0] - t[0]).powi(2) + (e[1] - t[1]).powi(2) + (e[2] - t[2]).powi(2)).sqrt();
    assert_eq!(out.reward, -d);
    let hand = ((0.921f32 - 0.5).powi(2) + (-0.6f32 + 0.3).powi(2) + 0.2f32.powi(2)).sqrt();
    assert!(
        (out.reward + hand).abs() < 1e-4,
        "reward {} vs −{hand}",
        out.reward
    );
}

#[test]
fn pr2_targets_are_reachable_end_points() {
    let mut env = Reach::new(ReachConfig::default());
    for seed in 0..20 {
        env.reset(seed);
        let t = env.target();
        // Every reachable point lies within the arm's reach from the shoulder (0.1, −0.6, 0).
        let r = ((t[0] - 0.1).powi(2) + (t[1] + 0.6).powi(2) + t[2].powi(2)).sqrt();
        assert!(
            r <= 0.4 + 0.321 + 0.1 + 1e-3,
            "seed {seed}: target {t:?} out of reach"
        );
        assert!(env.distance() > 0.0);
    }
}

#[test]
fn centipede_weight_rests_on_its_contacts() {
    let robot = Robot::centipede();
    let mut sim = Sim::new(&robot, SETTINGS, &SimInit::default());
    let mut w = vec![[0.0f32; 6]; sim.num_links()];
    let mut fz = 0.0;
    for i in 0..300 {
        sim.step();
        if i >= 250 {
            sim.contact_wrenches(&mut w);
            fz += w.iter().map(|x| x[5]).sum::<f32>() / 50.0;
        }
    }
    let weight = 22.93 * 9.81;
    assert!(
        (fz - weight).abs() / weight < 0.1,
        "mean contact force {fz} N vs weight {weight} N"
    );
}

fn centipede_after(init: SimInit) -> ganglion_common::env::StepOutcome {
    let mut env = Centipede::new(CentipedeConfig::default());
    env.reset_to(&init);
    env.step(&[0.0; 16]).expect("valid action")
}

#[test]
fn centipede_terminates_when_lifted_or_flipped() {
    let lifted = centipede_after(SimInit {
        root_pos_offset: [0.0, 0.0, 0.6],
        ..SimInit::default()
    });
    assert!(lifted.terminated && !lifted.diverged, "lifted: {lifted:?}");
    // Pitched 90° about y: the torsos stand on top of each other, far above the height band.
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let pitched = centipede_after(SimInit {
        root_rot: Some([h, 0.0, h, 0.0]),
        ..SimInit::default()
    });
    assert!(pitched.terminated, "pitched: {pitched:?}");
    // Yawed 90°: neighbouring torsos are 0.5 m apart sideways, past NerveNet's 0.45.
    let yawed = centipede_after(SimInit {
        root_rot: Some([h, 0.0, 0.0, h]),
        ..SimInit::default()
    });
    assert!(yawed.terminated, "yawed: {yawed:?}");
    let upright = centipede_after(SimInit::default());
    assert!(!upright.terminated, "upright: {upright:?}");
}

#[test]
fn centipede_ankles_start_at_thirty_degrees() {
    let mut env = Centipede::new(CentipedeConfig::default());
    env.reset_to(&SimInit::default());
    for node in [2usize, 4, 8, 10, 14, 16] {
        let q = env.node_obs(ganglion_common::robot::NodeId(node as u16))[0];
        assert!(
            (q - 30f32.to_radians()).abs() < 1e-6,
            "node {node} starts at {q} rad"
        );
    }
}

#[test]
fn centipede_limits_hold_under_bang_bang_torque() {
    let robot = Robot::centipede();
    let mut env = Centipede::new(CentipedeConfig::default());
    let mut rng = ganglion_common::rng::Rng::new(9);
    env.reset(4);
    let mut worst = 0.0f64;
    for t in 0..600 {
        let a: Vec<f32> = (0..16)
            .map(|_| if rng.next_f64() < 0.5 { -1.0 } else { 1.0 })
            .collect();
        let out = env.step(&a).expect("valid action");
        for node in &robot.graph.nodes()[1..] {
            let j = node.joint.expect("joint node");
            let [lo, hi] = robot.model.joints[j].range.expect("limited");
            let q = env.node_obs(ganglion_common::robot::NodeId(
                robot
                    .graph
                    .nodes()
                    .iter()
                    .position(|n| n.joint == Some(j))
                    .expect("node") as u16,
            ))[0] as f64;
            worst = worst.max(lo - q).max(q - hi);
        }
        if out.done() {
            env.reset(t);
        }
    }
    assert!(
        worst < 0.05,
        "a hinge passed its limit by {worst:.4} rad (bound 0.05)"
    );
}

#[test]
fn pr2_joint_angles_follow_mujocos_right_hand_rule() {
    let env = Reach::new(ReachConfig::default());
    // Elbow flex about +y by −1 rad lifts the forearm: the end point (0.421 m out) rises.
    let end = env.end_at(&[0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0]);
    let r = 0.321 + 0.1;
    let expected = [0.5 + r * 1f32.cos(), -0.6, r * 1f32.sin()];
    for (a, b) in end.iter().zip(expected) {
        assert!((a - b).abs() < 1e-4, "end {end:?}, expected {expected:?}");
    }
    // Shoulder pan about +z by +0.5 rad swings the arm towards +y.
    let end = env.end_at(&[0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let expected = [0.921 * 0.5f32.cos(), -0.6 + 0.921 * 0.5f32.sin(), 0.0];
    for (a, b) in end.iter().zip(expected) {
        assert!((a - b).abs() < 1e-4, "end {end:?}, expected {expected:?}");
    }
}

#[test]
fn pr2_joint_nodes_observe_their_end_point_jacobian_column() {
    let mut env = Reach::new(ReachConfig::default());
    let q = [0.3, 0.2, -0.4, -0.9, 0.5, -0.3, 0.2];
    env.reset_to(&q, [0.5, -0.5, 0.0]);
    let base = env.end_at(&q);
    for h in 0..7 {
        let mut qp = q;
        qp[h] += 1e-3;
        let moved = env.end_at(&qp);
        let node = env.node_of_hinge(h).expect("actuated");
        let col = &env.node_obs(node)[5..8];
        for i in 0..3 {
            let fd = (moved[i] - base[i]) / 1e-3;
            assert!(
                (fd - col[i]).abs() < 2e-3,
                "joint {h}: ∂end/∂q {fd} vs observed {}",
                col[i]
            );
        }
    }
}

/// Floor friction stops a robot that slides, whatever its root: MuJoCo stops half_cheetah from
/// 10 m/s within 3 s. rapier's friction once barely acted on a planar root (slide x, slide z,
/// hinge y: half_cheetah kept 9.96 m/s after 5 s, and learned to accelerate without end); see
/// `vendor/PATCHES.md`, patch 4.
#[test]
fn a_sliding_robot_stops_on_the_floor_whatever_its_root() {
    use ganglion_common::env::{EnvKind, EnvSpec, robot_file};
    let assets = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
    for name in ["half_cheetah.xml", "hopper.xml", "walker2d.xml", "ant.xml"] {
        let path = assets.join(name);
        let robot = Robot::load(&path).expect("robot loads");
        let file = robot_file::load(&path).expect("robot file");
        let env = EnvSpec::with_robot(EnvKind::Locomotion, None, Some(file))
            .expect("locomotion")
            .make();
        let settings = env.sim_settings();
        let mut init = SimInit {
            q: robot.rest_q(),
            ..Default::default()
        };
        if robot.articulation.free_base {
            init.root_vel[0] = 10.0;
        } else {
            init.qdot = vec![0.0; robot.hinges.len()];
            init.qdot[0] = 10.0; // rootx
        }
        let mut sim = Sim::new(&robot, settings, &init);
        for _ in 0..(3.0 / settings.dt) as usize {
            sim.step();
        }
        let vx = if robot.articulation.free_base {
            sim.root_velocity().0[0]
        } else {
            sim.qdot(0)
        };
        assert!(
            vx.abs() < 1.0,
            "{name}: still {vx} m/s after 3 s from 10 m/s"
        );
    }
}
