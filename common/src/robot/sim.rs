//! A robot instantiated in rapier: a multibody in reduced coordinates, driven by joint torques.
//!
//! Torque control follows MuJoCo's `<motor>`: the env computes gear × clipped control, and
//! [`Sim::set_torques`] applies it as equal and opposite torques about the hinge axis on the two
//! links it joins, which projects to exactly that generalized force on the hinge's DoF. MJCF
//! damping and armature go into rapier's per-DoF `damping` and `armature` (both implicit in the
//! augmented mass matrix); every other DoF's damping is set to 0, so rapier's default 0.1 never
//! applies.

use super::Robot;
use super::model::Shape;
use rapier3d::prelude::*;

/// Solver settings of a simulated robot.
#[derive(Clone, Copy, Debug)]
pub struct SimSettings {
    /// Physics step in seconds (the MJCF timestep).
    pub dt: f32,
    /// rapier's soft-TGS solver iterations per step (rapier's default is 4).
    pub solver_iterations: usize,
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
    /// Per hinge (in `Robot::hinges` order): its child link and DoF index.
    hinge_link: Vec<usize>,
    hinge_dof: Vec<usize>,
    /// Hinge axis in its child link's frame.
    hinge_axis: Vec<Vector>,
    /// Hinge anchor in its child link's frame.
    hinge_anchor: Vec<Vector>,
    /// The dynamic parent body that takes the reaction torque (none for the fixed world).
    hinge_parent: Vec<Option<RigidBodyHandle>>,
    /// Multibody link id of each hinge's child link.
    hinge_link_id: Vec<usize>,
    multibody: MultibodyIndex,
    /// Generalized torque per hinge, N·m, re-applied along the moving axes every step.
    torques: Vec<f32>,
    /// The static floor collider, if the model has a plane.
    pub floor: Option<ColliderHandle>,
}

fn v3(a: [f64; 3]) -> Vector {
    Vector::new(a[0] as f32, a[1] as f32, a[2] as f32)
}

fn shape_of(shape: &Shape, pos: [f64; 3], offset: [f64; 3]) -> Option<SharedShape> {
    let o = v3(offset) + v3(pos);
    match *shape {
        Shape::Sphere { radius } => Some(SharedShape::ball(radius as f32)),
        Shape::Capsule { from, to, radius } => Some(SharedShape::capsule(
            v3(from) + o,
            v3(to) + o,
            radius as f32,
        )),
        Shape::Plane => None,
    }
}

impl Sim {
    /// Builds a fresh world holding `robot` in the state `init`.
    pub fn new(robot: &Robot, settings: SimSettings, init: &SimInit) -> Self {
        let model = &robot.model;
        let art = &robot.articulation;
        let mut world = PhysicsWorld::new();
        world.gravity = v3(model.gravity);
        world.integration_parameters.dt = settings.dt;
        world.integration_parameters.num_solver_iterations = settings.solver_iterations;
        // No fast-moving thin bodies here; CCD would only cost time.
        world.integration_parameters.max_ccd_substeps = 0;

        // Contacts are simulated against the floor plane only (no robot here touches itself),
        // so a geom gets a collider only if it can touch the floor; others give mass only.
        let floor_geom = model.bodies[0]
            .geoms
            .iter()
            .map(|&g| &model.geoms[g])
            .find(|g| g.shape == Shape::Plane && g.collides());
        let touches_floor = |g: &super::Geom| {
            floor_geom.is_some_and(|f| {
                (g.contype & f.conaffinity) != 0 || (f.contype & g.conaffinity) != 0
            })
        };
        let mut link_bodies = Vec::with_capacity(art.links.len());
        for (li, link) in art.links.iter().enumerate() {
            let mut pos = v3(link.world_pos0);
            let builder = if li == 0 && !art.free_base {
                RigidBodyBuilder::fixed()
            } else {
                if li == 0 {
                    pos += v3(init.root_pos_offset);
                }
                RigidBodyBuilder::dynamic().can_sleep(false)
            };
            let mut builder = builder.translation(pos);
            if li == 0
                && let Some([w, x, y, z]) = init.root_rot
            {
                let q = Rotation::from_xyzw(x as f32, y as f32, z as f32, w as f32).normalize();
                builder = builder.rotation(q.to_scaled_axis());
            }
            // Geoms that never touch anything contribute mass only.
            let mut mass = MassProperties::default();
            for &(body, offset) in &link.frames {
                for &g in &model.bodies[body].geoms {
                    let geom = &model.geoms[g];
                    if touches_floor(geom) {
                        continue;
                    }
                    if let Some(shape) = shape_of(&geom.shape, geom.pos, offset) {
                        let mut mp = shape.mass_properties(geom.density as f32);
                        if let Shape::Sphere { .. } = geom.shape {
                            mp =
                                mp.transform_by(&Pose::from_translation(v3(offset) + v3(geom.pos)));
                        }
                        mass += mp;
                    }
                }
            }
            let handle = world
                .bodies
                .insert(builder.additional_mass_properties(mass));
            for &(body, offset) in &link.frames {
                for &g in &model.bodies[body].geoms {
                    let geom = &model.geoms[g];
                    let Some(shape) = shape_of(&geom.shape, geom.pos, offset) else {
                        continue;
                    };
                    if !touches_floor(geom) {
                        continue;
                    }
                    let mut cb = ColliderBuilder::new(shape)
                        .density(geom.density as f32)
                        .friction(geom.friction as f32)
                        .collision_groups(groups(geom.contype, geom.conaffinity))
                        .user_data(li as u128);
                    if let Shape::Sphere { .. } = geom.shape {
                        cb = cb.translation(v3(offset) + v3(geom.pos));
                    }
                    world
                        .colliders
                        .insert_with_parent(cb, handle, &mut world.bodies);
                }
            }
            link_bodies.push(handle);
        }

        let mut floor = None;
        if let Some(geom) = floor_geom {
            {
                let cb = ColliderBuilder::halfspace(rapier3d::na::Unit::new_unchecked(Vector::Z))
                    .translation(v3(geom.pos))
                    .friction(geom.friction as f32)
                    .collision_groups(groups(geom.contype, geom.conaffinity))
                    .user_data(u128::MAX);
                floor = Some(world.colliders.insert(cb));
            }
        }

        let mut hinge_link = vec![0; robot.hinges.len()];
        let mut hinge_axis = vec![Vector::X; robot.hinges.len()];
        let mut hinge_anchor = vec![Vector::ZERO; robot.hinges.len()];
        let mut hinge_parent = vec![None; robot.hinges.len()];
        for (li, link) in art.links.iter().enumerate().skip(1) {
            let (Some(parent), Some(j)) = (link.parent, link.hinge) else {
                continue;
            };
            let joint = &model.joints[j];
            let axis = v3(joint.axis);
            let mut b = RevoluteJointBuilder::new(axis)
                .local_anchor1(v3(link.anchor_parent))
                .local_anchor2(v3(link.anchor_child))
                .contacts_enabled(false);
            if let Some([lo, hi]) = joint.range {
                b = b.limits([lo as f32, hi as f32]);
            }
            world
                .multibody_joints
                .insert(link_bodies[parent], link_bodies[li], b, true)
                .expect("articulation links form a tree");
            let h = robot
                .hinges
                .iter()
                .position(|&x| x == j)
                .expect("hinge listed");
            hinge_link[h] = li;
            hinge_axis[h] = axis;
            hinge_anchor[h] = v3(link.anchor_child);
            if parent != 0 || art.free_base {
                hinge_parent[h] = Some(link_bodies[parent]);
            }
        }

        let root = *world
            .multibody_joints
            .rigid_body_link(link_bodies[0])
            .expect("root link is in the multibody");
        let mut sim = Sim {
            world,
            link_bodies,
            hinge_link,
            hinge_dof: vec![0; robot.hinges.len()],
            hinge_axis,
            hinge_anchor,
            hinge_parent,
            hinge_link_id: vec![0; robot.hinges.len()],
            multibody: root.multibody,
            torques: vec![0.0; robot.hinges.len()],
            floor,
        };
        sim.init_state(robot, init);
        sim
    }

    fn init_state(&mut self, robot: &Robot, init: &SimInit) {
        let n_hinges = robot.hinges.len();
        // Forward kinematics first settles the root type (fixed or free) and so the DoF count.
        self.forward_kinematics(false);
        let hinge_link = self.hinge_link.clone();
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
            disp[dof] = if init.q.is_empty() {
                rest[h]
            } else {
                init.q.get(h).copied().unwrap_or(0.0)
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
        for h in 0..self.torques.len() {
            let tau = self.torques[h];
            if tau == 0.0 {
                continue;
            }
            let child = self.link_bodies[self.hinge_link[h]];
            let axis_world = *self.world.bodies[child].rotation() * self.hinge_axis[h];
            let t = axis_world * tau;
            self.world.bodies[child].add_torque(t, false);
            if let Some(parent) = self.hinge_parent[h] {
                self.world.bodies[parent].add_torque(-t, false);
            }
        }
        self.world.step();
    }

    /// Hinge angle, radians.
    pub fn q(&self, h: usize) -> f32 {
        let mb = self.multibody();
        mb.link(self.hinge_link_id[h])
            .map_or(f32::NAN, |l| l.joint().coords()[3])
    }

    /// Velocity of the world point `p` per unit velocity of hinge `h` (the Jacobian column
    /// axis × (p − anchor)), in m/s per rad/s.
    pub fn hinge_point_jacobian(&self, h: usize, p: [f32; 3]) -> [f32; 3] {
        let pose = self.world.bodies[self.link_bodies[self.hinge_link[h]]].position();
        let axis = pose.rotation * self.hinge_axis[h];
        let anchor = *pose * self.hinge_anchor[h];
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
            let li = col.user_data as usize;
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

/// MuJoCo's contact filter: two geoms touch if either's contype meets the other's conaffinity.
fn groups(contype: u32, conaffinity: u32) -> InteractionGroups {
    InteractionGroups::new(
        Group::from_bits_truncate(contype),
        Group::from_bits_truncate(conaffinity),
        InteractionTestMode::Or,
    )
}
