//! The robot model as parsed from MJCF: bodies, joints, geoms, sites and motors, in SI units.

use super::frame::Quat;

/// A parsed MJCF robot. Index 0 of `bodies` is the world body.
#[derive(Clone, Debug)]
pub struct Model {
    /// `<mujoco model="…">`.
    pub name: String,
    /// Physics step in seconds (`<option timestep>`, default 0.002 as in MuJoCo).
    pub timestep: f64,
    /// Gravity in m/s² (`<option gravity>`, default (0, 0, −9.81)).
    pub gravity: [f64; 3],
    pub bodies: Vec<Body>,
    pub joints: Vec<Joint>,
    pub geoms: Vec<Geom>,
    pub sites: Vec<Site>,
    /// Motors in `<actuator>` order, which is the action order.
    pub actuators: Vec<Actuator>,
}

/// A `<body>`: a frame placed in its parent by `pos` and `quat`.
#[derive(Clone, Debug)]
pub struct Body {
    pub name: String,
    /// Parent body index; `None` only for the world.
    pub parent: Option<usize>,
    /// Offset from the parent frame, in metres.
    pub pos: [f64; 3],
    /// Orientation in the parent frame (w, x, y, z), from any of MJCF's orientation forms.
    pub quat: Quat,
    /// Joints of this body, in document order.
    pub joints: Vec<usize>,
    pub geoms: Vec<usize>,
    pub sites: Vec<usize>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    Hinge,
    /// A prismatic joint (MJCF `slide`), metres.
    Slide,
    Free,
}

/// A `<joint>`.
#[derive(Clone, Debug)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    pub body: usize,
    /// Anchor in the body frame, metres.
    pub pos: [f64; 3],
    /// Unit axis in the body frame.
    pub axis: [f64; 3],
    /// Limits in radians (converted from degrees where the compiler says so).
    pub range: Option<[f64; 2]>,
    /// Viscous damping, N·m·s/rad (default 0).
    pub damping: f64,
    /// Reflected rotor inertia added to the DoF's diagonal, kg·m² (default 0).
    pub armature: f64,
    /// Spring stiffness towards `springref`, N·m/rad or N/m (default 0).
    pub stiffness: f64,
    /// Spring rest position, radians or metres (default 0).
    pub springref: f64,
    /// MJCF `ref`: the joint position at which the body sits where the XML puts it (MuJoCo's
    /// `qpos0`), radians or metres (default 0).
    pub reference: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    Sphere {
        radius: f64,
    },
    /// A capsule between two points of the geom frame.
    Capsule {
        from: [f64; 3],
        to: [f64; 3],
        radius: f64,
    },
    /// A cylinder along the geom frame's z axis, centred on its origin.
    Cylinder {
        half_length: f64,
        radius: f64,
    },
    /// A box with half-sizes along the geom frame's axes.
    Box {
        half: [f64; 3],
    },
    /// An infinite plane z = 0 of the geom frame (MuJoCo's size only affects rendering).
    Plane,
}

/// A `<geom>`: a collision and mass shape in its body's frame.
#[derive(Clone, Debug)]
pub struct Geom {
    pub name: String,
    /// Whether the file names it (`name` is `geom<i>` otherwise).
    pub named: bool,
    pub body: usize,
    /// Offset in the body frame, metres.
    pub pos: [f64; 3],
    /// Orientation in the body frame (w, x, y, z).
    pub quat: Quat,
    pub shape: Shape,
    /// kg/m³ (default 1000).
    pub density: f64,
    /// Sliding friction coefficient (the first of MuJoCo's three).
    pub friction: f64,
    pub contype: u32,
    pub conaffinity: u32,
    /// MuJoCo's contact dimensionality: 1 is frictionless, 3 and more have friction.
    pub condim: u32,
    /// MuJoCo's contact `margin`, metres: contacts act from this distance on.
    pub margin: f64,
    pub rgba: [f32; 4],
}

impl Geom {
    /// Volume in m³ (0 for a plane), as MuJoCo computes it for `inertiafromgeom`.
    pub fn volume(&self) -> f64 {
        use std::f64::consts::PI;
        match self.shape {
            Shape::Sphere { radius } => 4.0 / 3.0 * PI * radius.powi(3),
            Shape::Capsule { from, to, radius } => {
                let d = super::frame::norm(super::frame::sub(to, from));
                PI * radius * radius * d + 4.0 / 3.0 * PI * radius.powi(3)
            }
            Shape::Cylinder {
                half_length,
                radius,
            } => PI * radius * radius * 2.0 * half_length,
            Shape::Box { half } => 8.0 * half[0] * half[1] * half[2],
            Shape::Plane => 0.0,
        }
    }

    /// Mass in kg.
    pub fn mass(&self) -> f64 {
        self.volume() * self.density
    }

    /// Whether this geom takes part in any contact (MuJoCo's contype/conaffinity filter).
    pub fn collides(&self) -> bool {
        self.contype != 0 || self.conaffinity != 0
    }
}

/// A `<site>`: a named point of interest in a body frame.
#[derive(Clone, Debug)]
pub struct Site {
    pub name: String,
    pub body: usize,
    pub pos: [f64; 3],
    pub size: f64,
    pub rgba: [f32; 4],
}

/// A `<motor>`: torque = gear × clamp(control, ctrlrange).
#[derive(Clone, Debug)]
pub struct Actuator {
    pub joint: usize,
    pub gear: f64,
    pub ctrlrange: [f64; 2],
}

impl Model {
    /// Total mass in kg: every body's geoms.
    pub fn total_mass(&self) -> f64 {
        self.geoms
            .iter()
            .filter(|g| g.body != 0)
            .map(Geom::mass)
            .sum()
    }

    /// Mass of body `body` in kg.
    pub fn body_mass(&self, body: usize) -> f64 {
        self.bodies[body]
            .geoms
            .iter()
            .map(|&g| self.geoms[g].mass())
            .sum()
    }

    pub fn body_by_name(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }

    pub fn joint_by_name(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    pub fn site_by_name(&self, name: &str) -> Option<usize> {
        self.sites.iter().position(|s| s.name == name)
    }

    /// The actuator driving joint `joint`, if any.
    pub fn actuator_of(&self, joint: usize) -> Option<usize> {
        self.actuators.iter().position(|a| a.joint == joint)
    }
}
