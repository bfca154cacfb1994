//! Building the rapier world of a robot: link bodies with their geoms' mass, colliders for the
//! geoms MuJoCo's filter lets touch something, and one multibody joint per hinge or slide.

use super::super::Robot;
use super::super::collision::collision_pairs;
use super::super::frame::{self, Frame};
use super::super::model::{Geom, JointKind, Shape};
use super::contacts::{self, ColliderGeoms, PairFilter};
use super::{FrictionRule, SimInit, SimSettings};
use rapier3d::prelude::*;

pub(super) fn v3(a: [f64; 3]) -> Vector {
    Vector::new(a[0] as f32, a[1] as f32, a[2] as f32)
}

fn rot(q: frame::Quat) -> Rotation {
    Rotation::from_xyzw(q[1] as f32, q[2] as f32, q[3] as f32, q[0] as f32).normalize()
}

fn pose(f: &Frame) -> Pose {
    Pose::from_parts(v3(f.pos), rot(f.rot))
}

/// The shape of an unrotated geom in its link frame (`pos` and `offset` only translate), built
/// as ganglion always has for the fixed-axis robots (pr2, centipede) so their numbers stay.
fn shape_unrotated(shape: &Shape, pos: [f64; 3], offset: [f64; 3]) -> Option<SharedShape> {
    let o = v3(offset) + v3(pos);
    match *shape {
        Shape::Sphere { radius } => Some(SharedShape::ball(radius as f32)),
        Shape::Capsule { from, to, radius } => Some(SharedShape::capsule(
            v3(from) + o,
            v3(to) + o,
            radius as f32,
        )),
        _ => None,
    }
}

/// A geom's shape in its own frame, and the pose of that frame in the link; rapier cylinders
/// run along y, MJCF's along z.
fn shape_posed(geom: &Geom, offset: &Frame) -> Option<(SharedShape, Pose)> {
    let at = offset.compose(&Frame::new(geom.pos, geom.quat));
    let (shape, extra) = match geom.shape {
        Shape::Sphere { radius } => (SharedShape::ball(radius as f32), frame::IDENTITY),
        Shape::Capsule { from, to, radius } => (
            SharedShape::capsule(v3(from), v3(to), radius as f32),
            frame::IDENTITY,
        ),
        Shape::Cylinder {
            half_length,
            radius,
        } => (
            SharedShape::cylinder(half_length as f32, radius as f32),
            frame::axis_angle([1.0, 0.0, 0.0], std::f64::consts::FRAC_PI_2),
        ),
        Shape::Box { half } => (
            SharedShape::cuboid(half[0] as f32, half[1] as f32, half[2] as f32),
            frame::IDENTITY,
        ),
        Shape::Plane => return None,
    };
    Some((shape, pose(&at.compose(&Frame::new([0.0; 3], extra)))))
}

/// Whether a geom needs the posed path (anything but an unrotated sphere or capsule).
fn needs_pose(geom: &Geom, offset: &Frame) -> bool {
    !offset.is_unrotated()
        || geom.quat != frame::IDENTITY
        || !matches!(geom.shape, Shape::Sphere { .. } | Shape::Capsule { .. })
}

/// The mass properties of a geom in its link frame.
pub(crate) fn geom_mass(geom: &Geom, offset: &Frame) -> Option<MassProperties> {
    let density = geom.density as f32;
    if needs_pose(geom, offset) {
        let (shape, p) = shape_posed(geom, offset)?;
        return Some(shape.mass_properties(density).transform_by(&p));
    }
    let shape = shape_unrotated(&geom.shape, geom.pos, offset.pos)?;
    let mut mp = shape.mass_properties(density);
    if let Shape::Sphere { .. } = geom.shape {
        mp = mp.transform_by(&Pose::from_translation(v3(offset.pos) + v3(geom.pos)));
    }
    Some(mp)
}

/// A collider builder for a geom, placed in its link frame.
fn geom_collider(geom: &Geom, offset: &Frame) -> Option<ColliderBuilder> {
    if needs_pose(geom, offset) {
        let (shape, p) = shape_posed(geom, offset)?;
        return Some(ColliderBuilder::new(shape).position(p));
    }
    let shape = shape_unrotated(&geom.shape, geom.pos, offset.pos)?;
    let mut cb = ColliderBuilder::new(shape);
    if let Shape::Sphere { .. } = geom.shape {
        cb = cb.translation(v3(offset.pos) + v3(geom.pos));
    }
    Some(cb)
}

/// What [`bodies`] built: the link bodies, the floor collider, and the hook that holds
/// rapier's contact filter to MuJoCo's where the two differ.
pub(super) struct Built {
    pub link_bodies: Vec<RigidBodyHandle>,
    pub floor: Option<ColliderHandle>,
    pub filter: Option<PairFilter>,
}

/// The world's link bodies (with mass) and the colliders of the geoms MuJoCo's filter lets
/// touch something ([`collision_pairs`]); the other geoms give mass only.
pub(super) fn bodies(
    robot: &Robot,
    settings: &SimSettings,
    init: &SimInit,
    world: &mut PhysicsWorld,
) -> Built {
    let model = &robot.model;
    let art = &robot.articulation;
    let floor_index = model.bodies[0]
        .geoms
        .iter()
        .copied()
        .find(|&g| model.geoms[g].shape == Shape::Plane && model.geoms[g].collides());
    let floor_geom = floor_index.map(|g| &model.geoms[g]);
    let mut colliding = vec![false; model.geoms.len()];
    for (a, b) in collision_pairs(model) {
        colliding[a] = true;
        colliding[b] = true;
    }
    let mut placed = ColliderGeoms(floor_index.map(|g| (g, None)).into_iter().collect());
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
        let start_rot = match init.root_rot {
            Some(q) if li == 0 => Some(q),
            _ => (link.world_rot0 != frame::IDENTITY).then_some(link.world_rot0),
        };
        if let Some([w, x, y, z]) = start_rot {
            let q = Rotation::from_xyzw(x as f32, y as f32, z as f32, w as f32).normalize();
            builder = builder.rotation(q.to_scaled_axis());
        }
        let mut mass = MassProperties::default();
        for (body, offset) in &link.frames {
            for &g in &model.bodies[*body].geoms {
                if !colliding[g]
                    && let Some(mp) = geom_mass(&model.geoms[g], offset)
                {
                    mass += mp;
                }
            }
        }
        let handle = world
            .bodies
            .insert(builder.additional_mass_properties(mass));
        let cx = ColliderContext {
            colliding: &colliding,
            floor: floor_geom,
            rule: settings.friction,
        };
        link_colliders(robot, li, handle, &cx, &mut placed, world);
        link_bodies.push(handle);
    }
    let floor = floor_index.map(|g| {
        let geom = &model.geoms[g];
        let cb = ColliderBuilder::halfspace(rapier3d::na::Unit::new_unchecked(Vector::Z))
            .translation(v3(geom.pos))
            .friction(geom.friction as f32)
            .collision_groups(groups(geom.contype, geom.conaffinity))
            .user_data(contacts::user_data(None, g));
        world.colliders.insert(cb)
    });
    let filter = placed.filter(robot);
    if filter.is_some() {
        for (_, c) in world.colliders.iter_mut() {
            c.set_active_hooks(ActiveHooks::FILTER_CONTACT_PAIRS);
        }
    }
    Built {
        link_bodies,
        floor,
        filter,
    }
}

/// What decides a geom's collider: whether it collides at all, and its friction.
struct ColliderContext<'a> {
    colliding: &'a [bool],
    floor: Option<&'a Geom>,
    rule: FrictionRule,
}

/// Colliders for link `li`'s colliding geoms; each is recorded in `placed`.
fn link_colliders(
    robot: &Robot,
    li: usize,
    handle: RigidBodyHandle,
    cx: &ColliderContext,
    placed: &mut ColliderGeoms,
    world: &mut PhysicsWorld,
) {
    let model = &robot.model;
    for (body, offset) in &robot.articulation.links[li].frames {
        for &g in &model.bodies[*body].geoms {
            let geom = &model.geoms[g];
            if !cx.colliding[g] {
                continue;
            }
            let Some(cb) = geom_collider(geom, offset) else {
                continue;
            };
            let cb = contact_material(cb, geom, cx.floor.unwrap_or(geom), cx.rule)
                .density(geom.density as f32)
                .collision_groups(groups(geom.contype, geom.conaffinity))
                .user_data(contacts::user_data(Some(li), g));
            world
                .colliders
                .insert_with_parent(cb, handle, &mut world.bodies);
            placed.0.push((g, Some(li)));
        }
    }
}

/// Friction of a robot geom: against the floor where there is one (MuJoCo's rule takes both
/// geoms' condim; a collider has one setting, so a pair of two robot geoms gets the one made
/// for the floor).
fn contact_material(
    cb: ColliderBuilder,
    geom: &Geom,
    floor: &Geom,
    rule: FrictionRule,
) -> ColliderBuilder {
    match rule {
        FrictionRule::Average => cb.friction(geom.friction as f32),
        // MuJoCo: the larger condim and, for friction, the larger coefficient of the two.
        FrictionRule::MuJoCo if geom.condim.max(floor.condim) == 1 => cb
            .friction(0.0)
            .friction_combine_rule(CoefficientCombineRule::Min),
        FrictionRule::MuJoCo => cb
            .friction(geom.friction as f32)
            .friction_combine_rule(CoefficientCombineRule::Max),
    }
    .contact_skin(match rule {
        // MuJoCo keeps a pair `margin` apart (the larger of the two geoms'; the floor's is 0
        // in every shipped file, and rapier adds the two skins).
        FrictionRule::MuJoCo => geom.margin.max(0.0) as f32,
        FrictionRule::Average => 0.0,
    })
}

/// One multibody joint per hinge or slide link; returns, per `Robot::hinges` entry, its child
/// link, axis and anchor in that link, and the dynamic parent body that takes the reaction.
pub(super) fn joints(
    robot: &Robot,
    world: &mut PhysicsWorld,
    link_bodies: &[RigidBodyHandle],
) -> Vec<super::HingeSite> {
    let model = &robot.model;
    let art = &robot.articulation;
    let mut sites = vec![super::HingeSite::default(); robot.hinges.len()];
    for (li, link) in art.links.iter().enumerate().skip(1) {
        let (Some(parent), Some(j)) = (link.parent, link.hinge) else {
            continue;
        };
        let joint = &model.joints[j];
        let axis = v3(joint.axis);
        let limits = joint
            .range
            .map(|[lo, hi]| [(lo - joint.reference) as f32, (hi - joint.reference) as f32]);
        let data: GenericJoint = if link.rot_in_parent == frame::IDENTITY {
            match joint.kind {
                JointKind::Slide => {
                    let mut b = PrismaticJointBuilder::new(axis)
                        .local_anchor1(v3(link.anchor_parent))
                        .local_anchor2(v3(link.anchor_child))
                        .contacts_enabled(false);
                    if let Some(l) = limits {
                        b = b.limits(l);
                    }
                    b.into()
                }
                _ => {
                    let mut b = RevoluteJointBuilder::new(axis)
                        .local_anchor1(v3(link.anchor_parent))
                        .local_anchor2(v3(link.anchor_child))
                        .contacts_enabled(false);
                    if let Some(l) = limits {
                        b = b.limits(l);
                    }
                    b.into()
                }
            }
        } else {
            rotated_joint(joint.kind, joint.axis, link, limits)
        };
        world
            .multibody_joints
            .insert(link_bodies[parent], link_bodies[li], data, true)
            .expect("articulation links form a tree");
        let h = robot
            .hinges
            .iter()
            .position(|&x| x == j)
            .expect("hinge listed");
        sites[h] = super::HingeSite {
            link: li,
            axis,
            anchor: v3(link.anchor_child),
            parent: (parent != 0 || art.free_base).then_some(link_bodies[parent]),
            slide: joint.kind == JointKind::Slide,
        };
    }
    sites
}

/// A joint between links whose frames differ by a rotation: explicit joint frames, the child's
/// with x along the axis, the parent's the same frame seen from the parent at q = `ref`.
fn rotated_joint(
    kind: JointKind,
    axis: [f64; 3],
    link: &super::super::Link,
    limits: Option<[f32; 2]>,
) -> GenericJoint {
    let x_to_axis = frame::between([1.0, 0.0, 0.0], axis);
    let frame2 = Frame::new(link.anchor_child, x_to_axis);
    let frame1 = Frame::new(
        link.anchor_parent,
        frame::mul(link.rot_in_parent, x_to_axis),
    );
    let (mask, free_axis) = match kind {
        JointKind::Slide => (JointAxesMask::LOCKED_PRISMATIC_AXES, JointAxis::LinX),
        _ => (JointAxesMask::LOCKED_REVOLUTE_AXES, JointAxis::AngX),
    };
    let mut b = GenericJointBuilder::new(mask)
        .local_frame1(pose(&frame1))
        .local_frame2(pose(&frame2))
        .contacts_enabled(false);
    if let Some(l) = limits {
        b = b.limits(free_axis, l);
    }
    b.build()
}

/// MuJoCo's contact filter: two geoms touch if either's contype meets the other's conaffinity.
fn groups(contype: u32, conaffinity: u32) -> InteractionGroups {
    InteractionGroups::new(
        Group::from_bits_truncate(contype),
        Group::from_bits_truncate(conaffinity),
        InteractionTestMode::Or,
    )
}
