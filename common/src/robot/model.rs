//! The robot model as parsed from MJCF: bodies, joints, geoms, sites and motors, in SI units.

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

/// A `<body>`: a frame translated from its parent by `pos` (no rotation is supported).
#[derive(Clone, Debug)]
pub struct Body {
    pub name: String,
    /// Parent body index; `None` only for the world.
    pub parent: Option<usize>,
    /// Offset from the parent frame, in metres.
    pub pos: [f64; 3],
    /// Joints of this body, in document order.
    pub joints: Vec<usize>,
    pub geoms: Vec<usize>,
    pub sites: Vec<usize>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    Hinge,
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
    /// An infinite plane z = 0 of the geom frame (MuJoCo's size only affects rendering).
    Plane,
}

/// A `<geom>`: a collision and mass shape in its body's frame.
#[derive(Clone, Debug)]
pub struct Geom {
    pub name: String,
    pub body: usize,
    /// Offset in the body frame, metres.
    pub pos: [f64; 3],
    pub shape: Shape,
    /// kg/m³ (default 1000).
    pub density: f64,
    /// Sliding friction coefficient (the first of MuJoCo's three).
    pub friction: f64,
    pub contype: u32,
    pub conaffinity: u32,
    pub rgba: [f32; 4],
}

impl Geom {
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
