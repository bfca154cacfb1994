//! The joint-space quantities MuJoCo reports, read from the rapier multibody in MuJoCo's DoF
//! order and conventions, so tests can hold the two side by side: the mass matrix with armature
//! (`mj_fullM`), the bias forces (`qfrc_bias`: gravity and Coriolis) and the spring and damper
//! forces (`qfrc_spring`, `qfrc_damper`).
//!
//! MuJoCo's DoFs are its joints in document order, a free joint first as (linear velocity of
//! the body origin in the world, angular velocity in the body frame); ganglion's free root is
//! (linear, angular) in the world, so a free root's block is rotated by the root's orientation.

use super::super::Robot;
use super::super::frame::Frame;
use super::build;
use super::{Sim, SimInit};
use rapier3d::na::{DMatrix, DVector};
use rapier3d::prelude::*;

/// Joint-space dynamics at one state, in MuJoCo's DoF order.
#[derive(Clone, Debug)]
pub struct JointSpace {
    /// Mass matrix with armature, row-major `nv × nv`.
    pub mass: Vec<Vec<f64>>,
    /// Gravity and Coriolis/centrifugal forces (MuJoCo's sign: M q̈ = τ − bias).
    pub bias: Vec<f64>,
    /// −stiffness · (q − springref) per DoF.
    pub spring: Vec<f64>,
    /// −damping · q̇ per DoF.
    pub damper: Vec<f64>,
}

/// A robot's mass properties per body, from its geoms, as the simulation uses them.
#[derive(Clone, Copy, Debug)]
pub struct BodyInertia {
    pub mass: f64,
    /// Centre of mass in the body frame, metres.
    pub com: [f64; 3],
    /// Inertia tensor about the centre of mass, body axes, kg·m².
    pub inertia: [[f64; 3]; 3],
}

impl Robot {
    /// Body `body`'s mass, centre of mass and inertia, from its geoms (rapier's mass
    /// properties, the ones the links get).
    pub fn body_inertia(&self, body: usize) -> BodyInertia {
        let mut mp = MassProperties::default();
        for &g in &self.model.bodies[body].geoms {
            if let Some(m) = build::geom_mass(&self.model.geoms[g], &Frame::IDENTITY) {
                mp += m;
            }
        }
        let i = mp.reconstruct_inertia_matrix();
        let c = mp.local_com;
        let cols = [i.x_axis, i.y_axis, i.z_axis];
        BodyInertia {
            mass: mp.mass() as f64,
            com: [c.x as f64, c.y as f64, c.z as f64],
            inertia: std::array::from_fn(|r| {
                std::array::from_fn(|k| {
                    let col = cols[k];
                    [col.x, col.y, col.z][r] as f64
                })
            }),
        }
    }

    /// MuJoCo's `nq` and `nv`: a free root's 7 and 6, then one per hinge or slide.
    pub fn mujoco_dims(&self) -> (usize, usize) {
        let free = usize::from(self.articulation.free_base);
        (7 * free + self.hinges.len(), 6 * free + self.hinges.len())
    }

    /// The state `SimInit` of MuJoCo's `qpos` and `qvel` (free root first, as MuJoCo orders).
    pub fn init_from_mujoco(&self, qpos: &[f64], qvel: &[f64]) -> SimInit {
        let (mut q, mut v) = (qpos, qvel);
        let mut init = SimInit::default();
        if self.articulation.free_base {
            let root = &self.articulation.links[0];
            init.root_pos_offset = std::array::from_fn(|i| q[i] - root.world_pos0[i]);
            let rot = [q[3], q[4], q[5], q[6]];
            init.root_rot = Some(rot);
            let w = Frame::new([0.0; 3], rot).vector([v[3], v[4], v[5]]);
            init.root_vel = [v[0], v[1], v[2], w[0], w[1], w[2]];
            (q, v) = (&q[7..], &v[6..]);
        }
        init.q = q.to_vec();
        init.qdot = v.to_vec();
        init
    }
}

impl Sim {
    /// For each MuJoCo DoF, the rapier DoF.
    fn mujoco_dofs(&self, robot: &Robot) -> Vec<usize> {
        let root: Vec<usize> = if robot.articulation.free_base {
            (0..6).collect()
        } else {
            vec![]
        };
        root.into_iter()
            .chain(self.hinge_dof.iter().copied())
            .collect()
    }

    /// The joint-space dynamics at the current state. Takes one physics step (with damping,
    /// springs and torques off, restored afterwards) to read rapier's free accelerations, so the
    /// bias forces are exact only as dt → 0: build the sim with a tiny dt (1e-6 s) for this.
    pub fn joint_space(&mut self, robot: &Robot) -> JointSpace {
        let dofs = self.mujoco_dofs(robot);
        let spring: Vec<f64> = self.dof_values(robot, |s, h| {
            let (k, rest) = s.springs[h];
            -(k as f64) * (s.q(h) as f64 - rest as f64)
        });
        let damper = self.dof_values(robot, |s, h| {
            -robot.model.joints[robot.hinges[h]].damping * s.qdot(h) as f64
        });
        // rapier folds a body's additional mass in at its next step; do it now.
        for &h in &self.link_bodies {
            let PhysicsWorld {
                bodies, colliders, ..
            } = &mut self.world;
            bodies[h].recompute_mass_properties_from_colliders(colliders);
        }
        let (saved_damping, saved_springs, saved_torques) = {
            let t = self.torques.clone();
            let sp = std::mem::replace(&mut self.springs, vec![(0.0, 0.0); t.len()]);
            self.torques.fill(0.0);
            let bodies = &self.world.bodies;
            let mb = self
                .world
                .multibody_joints
                .get_multibody_mut(self.multibody)
                .expect("multibody exists");
            let d = mb.damping().clone();
            mb.damping_mut().fill(0.0);
            mb.dof_inverse_inertia(bodies);
            (d, sp, t)
        };
        let m_r = {
            let lu = self.multibody().inv_augmented_mass();
            let mut m: DMatrix<f32> = lu.l() * lu.u();
            lu.p().inv_permute_rows(&mut m);
            m
        };
        self.step();
        let a: DVector<f32> = self.multibody().generalized_acceleration().into_owned();
        let bias_r = -(&m_r * a);
        self.springs = saved_springs;
        self.torques = saved_torques;
        self.multibody_mut().damping_mut().copy_from(&saved_damping);
        // MuJoCo's free-root angular DoFs are body-frame: ω_world = R ω_body.
        let n = dofs.len();
        let mut t = DMatrix::<f64>::zeros(self.multibody().ndofs(), n);
        for (i, &d) in dofs.iter().enumerate() {
            t[(d, i)] = 1.0;
        }
        if robot.articulation.free_base {
            let r = self.world.bodies[self.link_bodies[0]].rotation();
            let cols = [*r * Vector::X, *r * Vector::Y, *r * Vector::Z];
            for (k, c) in cols.iter().enumerate() {
                t[(3, 3 + k)] = c.x as f64;
                t[(4, 3 + k)] = c.y as f64;
                t[(5, 3 + k)] = c.z as f64;
            }
        }
        let m = t.transpose() * m_r.cast::<f64>() * &t;
        let bias = t.transpose() * bias_r.cast::<f64>();
        JointSpace {
            mass: (0..n)
                .map(|i| (0..n).map(|j| m[(i, j)]).collect())
                .collect(),
            bias: bias.iter().copied().collect(),
            spring,
            damper,
        }
    }

    /// A per-hinge value in MuJoCo's DoF order (0 on a free root's DoFs).
    fn dof_values(&self, robot: &Robot, f: impl Fn(&Sim, usize) -> f64) -> Vec<f64> {
        let root = if robot.articulation.free_base { 6 } else { 0 };
        (0..root)
            .map(|_| 0.0)
            .chain((0..robot.hinges.len()).map(|h| f(self, h)))
            .collect()
    }

    /// The state as MuJoCo's `qpos` and `qvel`, the inverse of [`Robot::init_from_mujoco`]: a
    /// free root's position and quaternion (w, x, y, z), then its linear velocity in the world
    /// and angular velocity in the body frame; every hinge and slide in document order, a
    /// slide with its `ref` added back.
    pub fn mujoco_state(&self, robot: &Robot) -> (Vec<f64>, Vec<f64>) {
        let (nq, nv) = robot.mujoco_dims();
        let (mut qpos, mut qvel) = (Vec::with_capacity(nq), Vec::with_capacity(nv));
        if robot.articulation.free_base {
            let rb = &self.world.bodies[self.link_bodies[0]];
            let (t, r) = (rb.translation(), *rb.rotation());
            qpos.extend([t.x, t.y, t.z, r.w, r.x, r.y, r.z].map(f64::from));
            let v = self.multibody().generalized_velocity();
            let local = r.inverse() * Vector::new(v[3], v[4], v[5]);
            qvel.extend([v[0], v[1], v[2], local.x, local.y, local.z].map(f64::from));
        }
        for h in 0..robot.hinges.len() {
            qpos.push(self.q(h) as f64);
            qvel.push(self.qdot(h) as f64);
        }
        (qpos, qvel)
    }

    /// World position of body `body`'s frame origin.
    pub fn body_position(&self, robot: &Robot, body: usize) -> Option<[f32; 3]> {
        let (link, f) = robot.link_of_body(body)?;
        Some(self.point_world(link, f.pos))
    }
}
