//! A robot instantiated in rapier: a multibody in reduced coordinates, driven by joint torques.
//!
//! Torque control follows MuJoCo's `<motor>`: the env computes gear × clipped control, and
//! [`Sim::set_torques`] applies it as equal and opposite torques about the hinge axis on the two
//! links it joins, which projects to exactly that generalized force on the hinge's DoF. MJCF
//! damping and armature go into rapier's per-DoF `damping` and `armature` (both implicit in the
//! augmented mass matrix); every other DoF's damping is set to 0, so rapier's default 0.1 never
//! applies. A slide takes its force at the anchor point on both links. Springs (MJCF
//! `stiffness`) are explicit generalized forces, recomputed before every physics step.
//! Joint positions are MuJoCo's `qpos`: rapier's joint coordinate plus the joint's `ref`.

mod build;
mod contacts;
mod dynamics;

pub use dynamics::{BodyInertia, JointSpace};

use super::Robot;
use build::v3;
use rapier3d::prelude::*;

/// Solver settings of a simulated robot.
#[derive(Clone, Copy, Debug)]
pub struct SimSettings {
    /// Physics step in seconds (the MJCF timestep).
    pub dt: f32,
    /// rapier's soft-TGS solver iterations per step (rapier's default is 4).
    pub solver_iterations: usize,
    /// How a robot geom's friction meets the floor's.
    pub friction: FrictionRule,
}

/// How two geoms' friction coefficients combine in a contact.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrictionRule {
    /// rapier's default, the mean of the two: what the pr2 and centipede tasks have always
    /// used, kept so their trajectories stay the same.
    Average,
    /// MuJoCo's: the larger of the two, and none when both geoms have `condim` 1.
    MuJoCo,
}

/// The initial state of an episode.
#[derive(Clone, Debug, Default)]
pub struct SimInit {
    /// Hinge angles in [`Robot::hinges`] order, radians; empty means [`Robot::rest_q`].
    pub q: Vec<f64>,
    /// Hinge velocities, rad/s.
    pub qdot: Vec<f64>,
    /// Free-base pose offset: position added to the MJCF position, and a rotation (w, x, y, z).
    pub root_pos_offset: [f64; 3],
    pub root_rot: Option<[f64; 4]>,
    /// Free-base velocity: linear (world frame) then angular (world frame).
    pub root_vel: [f64; 6],
}

/// One rigid link's pose in the world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose3 {
    pub pos: [f32; 3],
    /// (x, y, z, w).
    pub rot: [f32; 4],
}

/// A live physics world holding one robot.
pub struct Sim {
    pub world: PhysicsWorld,
    /// rapier body of each articulation link.
    link_bodies: Vec<RigidBodyHandle>,
    /// Per hinge or slide (in `Robot::hinges` order): where it acts, its DoF index.
    hinges: Vec<HingeSite>,
    hinge_dof: Vec<usize>,
    /// Multibody link id of each hinge's child link.
    hinge_link_id: Vec<usize>,
    /// Spring stiffness and rest position per hinge.
    springs: Vec<(f32, f32)>,
    /// MJCF `ref` per hinge: qpos = rapier coordinate + ref.
    reference: Vec<f64>,
    multibody: MultibodyIndex,
    /// Generalized torque per hinge, N·m, re-applied along the moving axes every step.
    torques: Vec<f32>,
    /// The static floor collider, if the model has a plane.
    pub floor: Option<ColliderHandle>,
    /// The hook that holds rapier's contact filter to MuJoCo's, where the two differ.
    filter: Option<contacts::PairFilter>,
}

/// Where one hinge or slide acts: its child link, its axis and anchor in that link, and the
/// dynamic parent body that takes the reaction (none for the fixed world).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct HingeSite {
    link: usize,
    axis: Vector,
    anchor: Vector,
    parent: Option<RigidBodyHandle>,
    slide: bool,
}

impl Sim {
    /// Builds a fresh world holding `robot` in the state `init`.
    pub fn new(robot: &Robot, settings: SimSettings, init: &SimInit) -> Self {
        let model = &robot.model;
        let mut world = PhysicsWorld::new();
        world.gravity = v3(model.gravity);
        world.integration_parameters.dt = settings.dt;
        world.integration_parameters.num_solver_iterations = settings.solver_iterations;
        // No fast-moving thin bodies here; CCD would only cost time.
        world.integration_parameters.max_ccd_substeps = 0;
        let build::Built {
            link_bodies,
            floor,
            filter,
        } = build::bodies(robot, &settings, init, &mut world);
        let hinges = build::joints(robot, &mut world, &link_bodies);
        let root = *world
            .multibody_joints
            .rigid_body_link(link_bodies[0])
            .expect("root link is in the multibody");
        let n = robot.hinges.len();
        let springs = robot
            .hinges
            .iter()
            .map(|&j| {
                let joint = &model.joints[j];
                (joint.stiffness as f32, joint.springref as f32)
            })
            .collect();
        let reference = robot
            .hinges
            .iter()
            .map(|&j| model.joints[j].reference)
            .collect();
        let mut sim = Sim {
            world,
            link_bodies,
            hinges,
            hinge_dof: vec![0; n],
            hinge_link_id: vec![0; n],
            springs,
            reference,
            multibody: root.multibody,
            torques: vec![0.0; n],
            floor,
            filter,
        };
        sim.init_state(robot, init);
        sim
    }

    fn init_state(&mut self, robot: &Robot, init: &SimInit) {
        let n_hinges = robot.hinges.len();
        // Forward kinematics first settles the root type (fixed or free) and so the DoF count.
        self.forward_kinematics(false);
        let hinge_link: Vec<usize> = self.hinges.iter().map(|s| s.link).collect();
        let reference = self.reference.clone();
        let link_bodies = self.link_bodies.clone();
        let mb = self.multibody_mut();
        let ndofs = mb.ndofs();
        let mut disp = vec![0.0f32; ndofs];
        let rest = robot.rest_q();
        let mut hinge_dof = vec![0; n_hinges];
        let mut hinge_link_id = vec![0; n_hinges];
        for h in 0..n_hinges {
            let link_id = mb
                .links()
                .position(|l| l.rigid_body_handle() == link_bodies[hinge_link[h]])
                .expect("hinge link in multibody");
            let dof = mb.link(link_id).expect("link").assembly_id();
            hinge_dof[h] = dof;
            hinge_link_id[h] = link_id;
            let q = if init.q.is_empty() {
                rest[h]
            } else {
                init.q.get(h).copied().unwrap_or(reference[h])
            };
            disp[dof] = if reference[h] == 0.0 {
                q
            } else {
                q - reference[h]
            } as f32;
        }
        mb.apply_displacements(&disp);
        // Exact MJCF damping and armature; zero everywhere else (rapier defaults to 0.1).
        mb.damping_mut().fill(0.0);
        mb.armature_mut().fill(0.0);
        for (&j, &dof) in robot.hinges.iter().zip(&hinge_dof) {
            let joint = &robot.model.joints[j];
            mb.damping_mut()[dof] = joint.damping as f32;
            mb.armature_mut()[dof] = joint.armature as f32;
        }
        {
            let mut v = mb.generalized_velocity_mut();
            v.fill(0.0);
            if robot.articulation.free_base {
                for (i, x) in init.root_vel.iter().enumerate() {
                    v[i] = *x as f32;
                }
            }
            for (h, &dof) in hinge_dof.iter().enumerate() {
                v[dof] = init.qdot.get(h).copied().unwrap_or(0.0) as f32;
            }
        }
        self.hinge_dof = hinge_dof;
        self.hinge_link_id = hinge_link_id;
        self.forward_kinematics(true);
    }

    /// Forward kinematics from the generalized coordinates; with `move_bodies`, the rigid bodies
    /// are placed too.
    fn forward_kinematics(&mut self, move_bodies: bool) {
        let Sim {
            world, multibody, ..
        } = self;
        let mb = world
            .multibody_joints
            .get_multibody_mut(*multibody)
            .expect("multibody exists");
        mb.forward_kinematics(&world.bodies, true);
        if move_bodies {
            mb.update_rigid_bodies(&mut world.bodies, true);
        }
    }

    fn multibody(&self) -> &Multibody {
        self.world
            .multibody_joints
            .get_multibody(self.multibody)
            .expect("multibody exists")
    }

    fn multibody_mut(&mut self) -> &mut Multibody {
        self.world
            .multibody_joints
            .get_multibody_mut(self.multibody)
            .expect("multibody exists")
    }

    /// Sets the generalized torque of each hinge (N·m, `Robot::hinges` order) until changed.
    pub fn set_torques(&mut self, tau: &[f32]) {
        self.torques.copy_from_slice(tau);
    }

    /// Advances one physics step of `dt`.
    pub fn step(&mut self) {
        for b in &self.link_bodies {
            self.world.bodies[*b].reset_torques(false);
        }
        for b in &self.link_bodies {
            self.world.bodies[*b].reset_forces(false);
        }
        for h in 0..self.torques.len() {
            let mut tau = self.torques[h];
            let (k, rest) = self.springs[h];
            if k != 0.0 {
                tau -= k * (self.q(h) - rest);
            }
            if tau == 0.0 {
                continue;
            }
            let site = self.hinges[h];
            let child = self.link_bodies[site.link];
            let pose = *self.world.bodies[child].position();
            let axis_world = pose.rotation * site.axis;
            let t = axis_world * tau;
            if site.slide {
                // A force at one point on both links: no couple on the links above.
                let at = pose * site.anchor;
                self.world.bodies[child].add_force_at_point(t, at, false);
                if let Some(parent) = site.parent {
                    self.world.bodies[parent].add_force_at_point(-t, at, false);
                }
                continue;
            }
            self.world.bodies[child].add_torque(t, false);
            if let Some(parent) = site.parent {
                self.world.bodies[parent].add_torque(-t, false);
            }
        }
        match &self.filter {
            Some(f) => self.world.step_with_events(f, &()),
            None => self.world.step(),
        }
    }

    /// Joint position (MuJoCo's qpos): radians for a hinge, metres for a slide.
    pub fn q(&self, h: usize) -> f32 {
        let mb = self.multibody();
        let i = if self.hinges[h].slide { 0 } else { 3 };
        let c = mb
            .link(self.hinge_link_id[h])
            .map_or(f32::NAN, |l| l.joint().coords()[i]);
        if self.reference[h] == 0.0 {
            c
        } else {
            (c as f64 + self.reference[h]) as f32
        }
    }

    /// Velocity of the world point `p` per unit velocity of hinge `h` (the Jacobian column
    /// axis × (p − anchor)), in m/s per rad/s.
    /// A slide's column is its axis.
    pub fn hinge_point_jacobian(&self, h: usize, p: [f32; 3]) -> [f32; 3] {
        let site = self.hinges[h];
        let pose = self.world.bodies[self.link_bodies[site.link]].position();
        let axis = pose.rotation * site.axis;
        if site.slide {
            return [axis.x, axis.y, axis.z];
        }
        let anchor = *pose * site.anchor;
        let j = axis.cross(Vector::new(p[0], p[1], p[2]) - anchor);
        [j.x, j.y, j.z]
    }

    /// Hinge velocity, rad/s.
    pub fn qdot(&self, h: usize) -> f32 {
        self.multibody().generalized_velocity()[self.hinge_dof[h]]
    }

    /// Pose of articulation link `link`.
    pub fn link_pose(&self, link: usize) -> Pose3 {
        let p = self.world.bodies[self.link_bodies[link]].position();
        let t = p.translation;
        let r = p.rotation;
        Pose3 {
            pos: [t.x, t.y, t.z],
            rot: [r.x, r.y, r.z, r.w],
        }
    }

    /// A point given in link `link`'s frame, in world coordinates.
    pub fn point_world(&self, link: usize, local: [f64; 3]) -> [f32; 3] {
        let p = self.world.bodies[self.link_bodies[link]].position();
        let w = *p * v3(local);
        [w.x, w.y, w.z]
    }

    /// World centre of mass of link `link`.
    pub fn link_com(&self, link: usize) -> [f32; 3] {
        let c = self.world.bodies[self.link_bodies[link]].center_of_mass();
        [c.x, c.y, c.z]
    }

    /// Root link linear velocity (world) and angular velocity (world).
    pub fn root_velocity(&self) -> ([f32; 3], [f32; 3]) {
        let rb = &self.world.bodies[self.link_bodies[0]];
        let (l, a) = (rb.linvel(), rb.angvel());
        ([l.x, l.y, l.z], [a.x, a.y, a.z])
    }

    /// Whether every link's pose and velocity is finite and nothing was quarantined.
    pub fn is_finite(&self) -> bool {
        self.world.quarantine().is_empty()
            && self.link_bodies.iter().all(|h| {
                let rb = &self.world.bodies[*h];
                rb.translation().is_finite()
                    && rb.rotation().is_finite()
                    && rb.linvel().is_finite()
                    && rb.angvel().is_finite()
            })
    }

    /// External contact force on each link from the last step, as MuJoCo's `cfrc_ext` rows:
    /// torque about the link's centre of mass, then force, in the world frame. Normal impulses
    /// only (rapier keeps friction impulses in a solver-internal basis).
    pub fn contact_wrenches(&self, out: &mut [[f32; 6]]) {
        for w in out.iter_mut() {
            *w = [0.0; 6];
        }
        let Some(floor) = self.floor else {
            return;
        };
        let inv_dt = 1.0 / self.world.integration_parameters.dt;
        for pair in self.world.narrow_phase.contact_pairs_with(floor) {
            let (other, sign) = if pair.collider1 == floor {
                (pair.collider2, 1.0)
            } else {
                (pair.collider1, -1.0)
            };
            let Some(col) = self.world.colliders.get(other) else {
                continue;
            };
            let li = contacts::link_of(col.user_data);
            if li >= out.len() {
                continue;
            }
            let com = self.world.bodies[self.link_bodies[li]].center_of_mass();
            let col_pos = col.position();
            let other_is_1 = pair.collider1 == other;
            for m in pair.manifolds() {
                for pt in &m.points {
                    let f = m.data.normal * (pt.data.impulse * inv_dt * sign);
                    let local = if other_is_1 { pt.local_p1 } else { pt.local_p2 };
                    let p = *col_pos * local;
                    let tq = (p - com).cross(f);
                    let w = &mut out[li];
                    w[0] += tq.x;
                    w[1] += tq.y;
                    w[2] += tq.z;
                    w[3] += f.x;
                    w[4] += f.y;
                    w[5] += f.z;
                }
            }
        }
    }

    pub fn num_links(&self) -> usize {
        self.link_bodies.len()
    }
}
