//! Foxglove messages of a robot: its link shapes (`/scene`) and link poses (`/tf`).

use foxglove::messages::{
    Color, CubePrimitive, CylinderPrimitive, FrameTransform, FrameTransforms, Pose, Quaternion,
    SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3,
};
use ganglion_common::robot::{Frame, Pose3, Robot, Shape};

/// Envs of one file are laid out side by side, this far apart along y.
pub const ENV_SPACING_M: f64 = 2.0;

pub fn timestamp(t_ns: u64) -> Timestamp {
    Timestamp::new((t_ns / 1_000_000_000) as u32, (t_ns % 1_000_000_000) as u32)
}

pub fn env_frame(env: u32) -> String {
    format!("env{env}")
}

pub fn link_frame(env: u32, link: &str) -> String {
    format!("env{env}/{link}")
}

fn v3(p: [f64; 3]) -> Vector3 {
    Vector3 {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

fn identity() -> Quaternion {
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    }
}

/// The rotation taking +z onto the unit vector `d`.
fn z_to(d: [f64; 3]) -> Quaternion {
    let (x, y, z) = (-d[1], d[0], 0.0); // z × d
    let w = 1.0 + d[2];
    if w < 1e-9 {
        return Quaternion {
            x: 1.0,
            y: 0.0,
            z: 0.0,
            w: 0.0,
        };
    }
    let n = (x * x + y * y + z * z + w * w).sqrt();
    Quaternion {
        x: x / n,
        y: y / n,
        z: z / n,
        w: w / n,
    }
}

fn color(rgba: [f32; 4]) -> Color {
    Color {
        r: rgba[0] as f64,
        g: rgba[1] as f64,
        b: rgba[2] as f64,
        a: rgba[3] as f64,
    }
}

/// One entity per shown link, in its own frame (capsules as a cylinder and two spheres), and
/// the target as a red sphere in the env frame.
pub fn scene(robot: &Robot, env: u32, target: Option<[f32; 3]>, t_ns: u64) -> SceneUpdate {
    let art = &robot.articulation;
    let mut entities = Vec::new();
    for i in art.shown_links() {
        let link = &art.links[i];
        let (mut cylinders, mut spheres) = (Vec::new(), Vec::new());
        let mut cubes = Vec::new();
        for (body, off) in &link.frames {
            for &g in &robot.model.bodies[*body].geoms {
                let geom = &robot.model.geoms[g];
                let gf = off.compose(&Frame::new(geom.pos, geom.quat));
                let c = Some(color(geom.rgba));
                let posed = |size: [f64; 3]| {
                    let [w, x, y, z] = gf.rot;
                    (
                        Some(Pose {
                            position: Some(v3(gf.pos)),
                            orientation: Some(Quaternion { x, y, z, w }),
                        }),
                        Some(v3(size)),
                    )
                };
                match geom.shape {
                    Shape::Sphere { radius } => spheres.push(sphere(gf.pos, radius, c)),
                    Shape::Capsule { from, to, radius } => {
                        let (a, b) = (gf.point(from), gf.point(to));
                        cylinders.push(segment(a, b, radius, c));
                        spheres.push(sphere(a, radius, c));
                        spheres.push(sphere(b, radius, c));
                    }
                    Shape::Cylinder {
                        half_length,
                        radius,
                    } => {
                        let (pose, size) = posed([2.0 * radius, 2.0 * radius, 2.0 * half_length]);
                        cylinders.push(CylinderPrimitive {
                            pose,
                            size,
                            bottom_scale: 1.0,
                            top_scale: 1.0,
                            color: c,
                        });
                    }
                    Shape::Box { half } => {
                        let (pose, size) = posed(half.map(|h| 2.0 * h));
                        cubes.push(CubePrimitive {
                            pose,
                            size,
                            color: c,
                        });
                    }
                    Shape::Plane => {}
                }
            }
        }
        entities.push(SceneEntity {
            timestamp: Some(timestamp(t_ns)),
            frame_id: link_frame(env, &link.name),
            id: link_frame(env, &link.name),
            frame_locked: true,
            cylinders,
            spheres,
            cubes,
            ..Default::default()
        });
    }
    if let Some(p) = target {
        let red = Some(Color {
            r: 0.9,
            g: 0.1,
            b: 0.1,
            a: 0.9,
        });
        entities.push(SceneEntity {
            timestamp: Some(timestamp(t_ns)),
            frame_id: env_frame(env),
            id: format!("env{env}/target"),
            frame_locked: true,
            spheres: vec![sphere([p[0] as f64, p[1] as f64, p[2] as f64], 0.03, red)],
            ..Default::default()
        });
    }
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}

/// A cylinder of radius `radius` from `a` to `b`.
fn segment(a: [f64; 3], b: [f64; 3], radius: f64, color: Option<Color>) -> CylinderPrimitive {
    let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    let mid = [
        (a[0] + b[0]) / 2.0,
        (a[1] + b[1]) / 2.0,
        (a[2] + b[2]) / 2.0,
    ];
    let rot = if len > 0.0 {
        z_to([d[0] / len, d[1] / len, d[2] / len])
    } else {
        identity()
    };
    CylinderPrimitive {
        pose: Some(Pose {
            position: Some(v3(mid)),
            orientation: Some(rot),
        }),
        size: Some(Vector3 {
            x: 2.0 * radius,
            y: 2.0 * radius,
            z: len,
        }),
        bottom_scale: 1.0,
        top_scale: 1.0,
        color,
    }
}

fn sphere(p: [f64; 3], radius: f64, color: Option<Color>) -> SpherePrimitive {
    SpherePrimitive {
        pose: Some(Pose {
            position: Some(v3(p)),
            orientation: Some(identity()),
        }),
        size: Some(Vector3 {
            x: 2.0 * radius,
            y: 2.0 * radius,
            z: 2.0 * radius,
        }),
        color,
    }
}

/// The `/tf` message of env `env` (file slot `slot`): the env frame in the world (envs side
/// by side) and every link in the env frame, with poses still to be filled by
/// [`set_poses`]. The writer keeps one per env and refills it each step.
pub fn transforms_template(env: u32, slot: usize, names: &[String]) -> FrameTransforms {
    let mut transforms = Vec::with_capacity(names.len() + 1);
    transforms.push(FrameTransform {
        timestamp: None,
        parent_frame_id: "world".into(),
        child_frame_id: env_frame(env),
        translation: Some(v3([0.0, ENV_SPACING_M * slot as f64, 0.0])),
        rotation: Some(identity()),
    });
    for name in names {
        transforms.push(FrameTransform {
            timestamp: None,
            parent_frame_id: env_frame(env),
            child_frame_id: link_frame(env, name),
            translation: None,
            rotation: None,
        });
    }
    FrameTransforms { transforms }
}

/// Fills a [`transforms_template`] with the step's time and link poses.
pub fn set_poses(tf: &mut FrameTransforms, poses: &[Pose3], t_ns: u64) {
    let ts = Some(timestamp(t_ns));
    tf.transforms[0].timestamp = ts;
    for (t, p) in tf.transforms[1..].iter_mut().zip(poses) {
        t.timestamp = ts;
        t.translation = Some(v3([p.pos[0] as f64, p.pos[1] as f64, p.pos[2] as f64]));
        t.rotation = Some(Quaternion {
            x: p.rot[0] as f64,
            y: p.rot[1] as f64,
            z: p.rot[2] as f64,
            w: p.rot[3] as f64,
        });
    }
}

/// The link poses a `/tf` message holds for env `env`, in its order (the env frame aside).
pub fn poses_of(tf: &FrameTransforms, env: u32) -> Vec<Pose3> {
    let frame = env_frame(env);
    tf.transforms
        .iter()
        .filter(|t| t.parent_frame_id == frame)
        .map(|t| {
            let p = t.translation.unwrap_or_default();
            let r = t.rotation.unwrap_or_default();
            Pose3 {
                pos: [p.x as f32, p.y as f32, p.z as f32],
                rot: [r.x as f32, r.y as f32, r.z as f32, r.w as f32],
            }
        })
        .collect()
}
