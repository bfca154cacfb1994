//! Floor friction on a capsule (23 kg, lying along x) that slides at 10 m/s, in upstream rapier3d
//! 0.36.1. With friction 1 it should stop within about 1 s (g = 9.81 m/s²), as the free rigid
//! body and the multibody on two slides do. On a planar root (slide x, slide z, hinge y, as
//! MuJoCo's half_cheetah, hopper and walker2d) it keeps most of its speed, and as a rigid body
//! locked to the xz plane it keeps all of it.
use rapier3d::prelude::*;

const STEPS: usize = 300;

fn world() -> PhysicsWorld {
    let mut w = PhysicsWorld::new();
    w.integration_parameters.dt = 0.01;
    w.integration_parameters.num_solver_iterations = 1;
    w.gravity = Vector::new(0.0, 0.0, -9.81);
    let floor = ColliderBuilder::halfspace(rapier3d::na::Unit::new_unchecked(Vector::Z));
    w.colliders.insert(floor.friction(1.0));
    w
}

fn capsule() -> ColliderBuilder {
    ColliderBuilder::capsule_x(0.3, 0.1).density(1000.0).friction(1.0)
}

/// x velocity every 0.5 s of a capsule on a multibody chain from a fixed base.
fn multibody(with_hinge: bool) -> Vec<f32> {
    let mut w = world();
    let at = Vector::new(0.0, 0.0, 0.1);
    let mut parent = w.bodies.insert(RigidBodyBuilder::fixed().translation(at));
    let mut joints: Vec<GenericJoint> = vec![
        PrismaticJointBuilder::new(Vector::X).into(),
        PrismaticJointBuilder::new(Vector::Z).into(),
    ];
    if with_hinge {
        joints.push(RevoluteJointBuilder::new(Vector::Y).into());
    }
    let n = joints.len();
    for (i, j) in joints.into_iter().enumerate() {
        let b = w.bodies.insert(RigidBodyBuilder::dynamic().can_sleep(false).translation(at));
        if i == n - 1 {
            w.colliders.insert_with_parent(capsule(), b, &mut w.bodies);
        }
        w.multibody_joints.insert(parent, b, j, true).expect("joint");
        parent = b;
    }
    let mb = w.multibody_joints.rigid_body_link(parent).expect("link").multibody;
    w.step();
    let m = w.multibody_joints.get_multibody_mut(mb).expect("multibody");
    m.damping_mut().fill(0.0);
    m.generalized_velocity_mut()[0] = 10.0;
    (0..STEPS)
        .filter_map(|i| {
            w.step();
            let v = w.multibody_joints.get_multibody(mb).expect("mb").generalized_velocity()[0];
            (i % 50 == 49).then_some(v)
        })
        .collect()
}

/// x velocity every 0.5 s of the capsule as a rigid body, free or locked to the xz plane.
fn rigid(locked: bool) -> Vec<f32> {
    let mut w = world();
    let axes = if locked {
        LockedAxes::TRANSLATION_LOCKED_Y | LockedAxes::ROTATION_LOCKED_X | LockedAxes::ROTATION_LOCKED_Z
    } else {
        LockedAxes::empty()
    };
    let rb = RigidBodyBuilder::dynamic()
        .can_sleep(false)
        .translation(Vector::new(0.0, 0.0, 0.1))
        .linvel(Vector::new(10.0, 0.0, 0.0))
        .locked_axes(axes);
    let b = w.bodies.insert(rb);
    w.colliders.insert_with_parent(capsule(), b, &mut w.bodies);
    (0..STEPS)
        .filter_map(|i| {
            w.step();
            (i % 50 == 49).then_some(w.bodies[b].linvel().x)
        })
        .collect()
}

fn main() {
    println!("x velocity every 0.5 s, from 10 m/s:");
    println!("  free rigid body                      {:.2?}", rigid(false));
    println!("  multibody: slide x, slide z          {:.2?}", multibody(false));
    println!("  multibody: slide x, slide z, hinge y {:.2?}", multibody(true));
    println!("  rigid body locked to the xz plane    {:.2?}", rigid(true));
}
