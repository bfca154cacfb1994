//! The kinematic tree: bodies, joints, geoms and sites, and the motors that drive the joints.

use super::super::frame::{self, IDENTITY};
use super::super::model::{Actuator, Body, Geom, Joint, JointKind, Shape, Site};
use super::{MjcfError, Node, Parser};

/// Orientation attributes, accepted wherever a frame is.
const ORIENT: [&str; 5] = ["quat", "axisangle", "euler", "zaxis", "xyaxes"];

pub(super) const JOINT_ATTRS: &[&str] = &[
    "name",
    "class",
    "type",
    "pos",
    "axis",
    "range",
    "limited",
    "damping",
    "armature",
    "stiffness",
    "springref",
    "ref",
    "frictionloss",
    // MuJoCo's soft-constraint tuning of limits and friction loss, and metadata: ignored.
    "margin",
    "solimplimit",
    "solreflimit",
    "solimpfriction",
    "solreffriction",
    "user",
    "group",
];
pub(super) const GEOM_ATTRS: &[&str] = &[
    "name",
    "class",
    "type",
    "pos",
    "quat",
    "axisangle",
    "euler",
    "zaxis",
    "xyaxes",
    "size",
    "fromto",
    "density",
    "mass",
    "friction",
    "contype",
    "conaffinity",
    "condim",
    "rgba",
    // MuJoCo's contact softness, margins, priorities, rendering and metadata: ignored.
    "margin",
    "gap",
    "solimp",
    "solref",
    "solmix",
    "priority",
    "material",
    "group",
    "user",
];
pub(super) const SITE_ATTRS: &[&str] = &[
    "name",
    "class",
    "type",
    "pos",
    "quat",
    "axisangle",
    "euler",
    "zaxis",
    "xyaxes",
    "size",
    "rgba",
    "material",
    "group",
    "user",
];
pub(super) const MOTOR_ATTRS: &[&str] = &[
    "name",
    "class",
    "joint",
    "gear",
    "ctrlrange",
    "ctrllimited",
    "forcelimited",
    "user",
    "group",
];

impl<'a, 'i> Parser<'a, 'i> {
    pub(super) fn worldbody(&mut self, node: Node<'a, 'i>) -> Result<(), MjcfError> {
        self.check_attrs(node, &[])?;
        self.body_children(node, 0)
    }

    fn body_children(&mut self, node: Node<'a, 'i>, body: usize) -> Result<(), MjcfError> {
        for child in node.children().filter(Node::is_element) {
            match child.tag_name().name() {
                "body" => self.body(child, body)?,
                "geom" => self.geom(child, body)?,
                "site" => self.site(child, body)?,
                "joint" | "freejoint" if body == 0 => {
                    return Err(
                        self.err(child, "a joint must be inside a <body>, not in <worldbody>")
                    );
                }
                "joint" => self.joint(child, body, false)?,
                "freejoint" => self.joint(child, body, true)?,
                // Rendering only.
                "camera" | "light" => {}
                "inertial" => {
                    return Err(self.err(
                        child,
                        "explicit <inertial> is not supported: masses come from the geoms",
                    ));
                }
                other => return Err(self.err(child, format!("unsupported element <{other}>"))),
            }
        }
        Ok(())
    }

    fn body(&mut self, node: Node<'a, 'i>, parent: usize) -> Result<(), MjcfError> {
        let mut allowed = vec!["name", "pos", "childclass", "user", "mocap", "gravcomp"];
        allowed.extend(ORIENT);
        self.check_attrs(node, &allowed)?;
        if node.attribute("mocap") == Some("true") {
            return Err(self.err(node, "mocap bodies are not supported"));
        }
        self.zero(node, "gravcomp", "gravity compensation")?;
        let idx = self.model.bodies.len();
        let name = self.name(node, format!("body{idx}"));
        if self.model.body_by_name(&name).is_some() {
            return Err(self.err(node, format!("duplicate body name '{name}'")));
        }
        // MJCF has no body defaults, so these read the element's own attributes.
        let pos = self.floats::<3>(node, "pos")?.unwrap_or([0.0; 3]);
        let quat = self.orientation(node)?;
        self.model.bodies.push(Body {
            name,
            parent: Some(parent),
            pos,
            quat,
            joints: vec![],
            geoms: vec![],
            sites: vec![],
        });
        let pushed = match node.attribute("childclass") {
            Some(c) if self.classes.contains_key(c) => {
                self.childclass.push(c.to_string());
                true
            }
            Some(c) => return Err(self.err(node, format!("unknown default class '{c}'"))),
            None => false,
        };
        let out = self.body_children(node, idx);
        if pushed {
            self.childclass.pop();
        }
        out
    }

    fn joint(&mut self, node: Node<'a, 'i>, body: usize, free: bool) -> Result<(), MjcfError> {
        if free {
            self.check_attrs(node, &["name", "group"])?;
        } else {
            self.check_attrs(node, JOINT_ATTRS)?;
            self.class_of(node)?;
        }
        let idx = self.model.joints.len();
        let name = self.name(node, format!("joint{idx}"));
        if self.model.joint_by_name(&name).is_some() {
            return Err(self.err(node, format!("duplicate joint name '{name}'")));
        }
        let kind = if free {
            JointKind::Free
        } else {
            match self.attr(node, "type").as_deref().unwrap_or("hinge") {
                "hinge" => JointKind::Hinge,
                "slide" => JointKind::Slide,
                "free" => JointKind::Free,
                other => {
                    return Err(self.err(
                        node,
                        format!("unsupported joint type '{other}' (hinge, slide and free are)"),
                    ));
                }
            }
        };
        if kind == JointKind::Free {
            return self.free_joint(node, body, name);
        }
        let axis = self.floats::<3>(node, "axis")?.unwrap_or([0.0, 0.0, 1.0]);
        let norm = frame::norm(axis);
        if norm < 1e-9 {
            return Err(self.err(node, "attribute 'axis' must not be zero"));
        }
        // Angles of hinges are in the compiler's unit; slides are in metres.
        let angle = |v: f64| {
            if self.degrees && kind == JointKind::Hinge {
                v.to_radians()
            } else {
                v
            }
        };
        let range_attr = self.floats::<2>(node, "range")?;
        let range = match (
            self.limited(node, "limited", range_attr.is_some())?,
            range_attr,
        ) {
            (false, _) => None,
            (true, None) => return Err(self.err(node, "limited joint without 'range'")),
            (true, Some([lo, hi])) if lo > hi => {
                return Err(self.err(
                    node,
                    format!("attribute 'range': lower {lo} above upper {hi}"),
                ));
            }
            (true, Some(r)) => Some(r.map(angle)),
        };
        let damping = self.float(node, "damping", 0.0)?;
        let armature = self.float(node, "armature", 0.0)?;
        let stiffness = self.float(node, "stiffness", 0.0)?;
        if damping < 0.0 || armature < 0.0 || stiffness < 0.0 {
            return Err(self.err(node, "damping, armature and stiffness must not be negative"));
        }
        self.zero(node, "frictionloss", "joint friction loss")?;
        self.model.joints.push(Joint {
            name,
            kind,
            body,
            pos: self.floats::<3>(node, "pos")?.unwrap_or([0.0; 3]),
            axis: axis.map(|x| x / norm),
            range,
            damping,
            armature,
            stiffness,
            springref: angle(self.float(node, "springref", 0.0)?),
            reference: angle(self.float(node, "ref", 0.0)?),
        });
        self.model.bodies[body].joints.push(idx);
        Ok(())
    }

    fn free_joint(
        &mut self,
        node: Node<'a, 'i>,
        body: usize,
        name: String,
    ) -> Result<(), MjcfError> {
        if !self.model.bodies[body].joints.is_empty() {
            return Err(self.err(node, "a free joint must be its body's only joint"));
        }
        if self.model.bodies[body].parent != Some(0) {
            return Err(self.err(
                node,
                "a free joint is only supported on a child of <worldbody>",
            ));
        }
        for a in ["damping", "armature", "stiffness"] {
            self.zero(node, a, "a free joint with damping, armature or stiffness")?;
        }
        let idx = self.model.joints.len();
        self.model.joints.push(Joint {
            name,
            kind: JointKind::Free,
            body,
            pos: [0.0; 3],
            axis: [0.0, 0.0, 1.0],
            range: None,
            damping: 0.0,
            armature: 0.0,
            stiffness: 0.0,
            springref: 0.0,
            reference: 0.0,
        });
        self.model.bodies[body].joints.push(idx);
        Ok(())
    }

    /// The shape, position and orientation of a geom in its body frame.
    fn geom_shape(
        &self,
        node: Node<'a, 'i>,
        body: usize,
    ) -> Result<(Shape, [f64; 3], frame::Quat), MjcfError> {
        let kind = self.attr(node, "type").unwrap_or_else(|| "sphere".into());
        let size = self.floats_n(node, "size")?.unwrap_or_default();
        let positive = |i: usize, what: &str| match size.get(i) {
            Some(&v) if v > 0.0 => Ok(v),
            _ => Err(self.err(
                node,
                format!(
                    "attribute 'size': {kind} needs a positive {what} (value {})",
                    i + 1
                ),
            )),
        };
        let pos = self.floats::<3>(node, "pos")?.unwrap_or([0.0; 3]);
        let quat = self.orientation(node)?;
        let fromto = self.floats::<6>(node, "fromto")?;
        if fromto.is_some() && !matches!(kind.as_str(), "capsule" | "cylinder") {
            return Err(self.err(node, format!("'fromto' on a {kind} is not supported")));
        }
        let shape = match (kind.as_str(), fromto) {
            ("sphere", _) => (
                Shape::Sphere {
                    radius: positive(0, "radius")?,
                },
                pos,
                quat,
            ),
            // fromto is in the body frame; pos and orientation stay identity so the ends are
            // exactly where given.
            ("capsule", Some(ft)) => (
                Shape::Capsule {
                    from: [ft[0], ft[1], ft[2]],
                    to: [ft[3], ft[4], ft[5]],
                    radius: positive(0, "radius")?,
                },
                [0.0; 3],
                IDENTITY,
            ),
            ("capsule", None) => {
                let h = positive(1, "half-length")?;
                let radius = positive(0, "radius")?;
                let shape = Shape::Capsule {
                    from: [0.0, 0.0, -h],
                    to: [0.0, 0.0, h],
                    radius,
                };
                (shape, pos, quat)
            }
            ("cylinder", Some(ft)) => self.cylinder_fromto(node, ft, positive(0, "radius")?)?,
            ("cylinder", None) => {
                let shape = Shape::Cylinder {
                    half_length: positive(1, "half-length")?,
                    radius: positive(0, "radius")?,
                };
                (shape, pos, quat)
            }
            ("box", _) => {
                let half = [
                    positive(0, "x half-size")?,
                    positive(1, "y half-size")?,
                    positive(2, "z half-size")?,
                ];
                (Shape::Box { half }, pos, quat)
            }
            ("plane", _) if body == 0 => (Shape::Plane, pos, quat),
            ("plane", _) => return Err(self.err(node, "a plane is only supported in <worldbody>")),
            (other, _) => {
                return Err(self.err(
                    node,
                    format!("unsupported geom type '{other}' (sphere, capsule, cylinder, box and plane are)"),
                ));
            }
        };
        Ok(shape)
    }

    /// A cylinder between the two ends of `fromto` (body frame): centred on their midpoint,
    /// its z axis along them.
    fn cylinder_fromto(
        &self,
        node: Node<'a, 'i>,
        ft: [f64; 6],
        radius: f64,
    ) -> Result<(Shape, [f64; 3], frame::Quat), MjcfError> {
        let (a, b) = ([ft[0], ft[1], ft[2]], [ft[3], ft[4], ft[5]]);
        let d = frame::sub(b, a);
        let len = frame::norm(d);
        if len < 1e-12 {
            return Err(self.err(node, "attribute 'fromto': the ends coincide"));
        }
        let shape = Shape::Cylinder {
            half_length: len / 2.0,
            radius,
        };
        let mid = frame::add(a, d.map(|c| c / 2.0));
        Ok((
            shape,
            mid,
            frame::between([0.0, 0.0, 1.0], d.map(|c| c / len)),
        ))
    }

    fn geom(&mut self, node: Node<'a, 'i>, body: usize) -> Result<(), MjcfError> {
        self.check_attrs(node, GEOM_ATTRS)?;
        self.class_of(node)?;
        let idx = self.model.geoms.len();
        let (shape, pos, quat) = self.geom_shape(node, body)?;
        if shape == Shape::Plane && !frame::Frame::new(pos, quat).is_unrotated() {
            return Err(self.err(node, "a tilted plane is not supported"));
        }
        let mut density = self.float(node, "density", 1000.0)?;
        if density <= 0.0 {
            return Err(self.err(node, "attribute 'density' must be positive"));
        }
        let friction = self.first(node, "friction")?.unwrap_or(1.0);
        if friction < 0.0 {
            return Err(self.err(node, "attribute 'friction' must not be negative"));
        }
        let mut geom = Geom {
            name: self.name(node, format!("geom{idx}")),
            named: node.attribute("name").is_some(),
            body,
            pos,
            quat,
            shape,
            density,
            friction,
            contype: self.int(node, "contype", 1)?,
            conaffinity: self.int(node, "conaffinity", 1)?,
            condim: self.int(node, "condim", 3)?,
            margin: self.float(node, "margin", 0.0)?,
            rgba: self.rgba(node)?,
        };
        // MJCF's `mass` overrides density: density = mass / volume.
        if let Some(m) = self.floats::<1>(node, "mass")? {
            if m[0] <= 0.0 || geom.volume() <= 0.0 {
                return Err(self.err(node, "attribute 'mass' must be positive, on a solid geom"));
            }
            density = m[0] / geom.volume();
            geom.density = density;
        }
        if !matches!(geom.condim, 1 | 3 | 4 | 6) {
            return Err(self.err(node, "attribute 'condim': expected 1, 3, 4 or 6"));
        }
        self.model.geoms.push(geom);
        self.model.bodies[body].geoms.push(idx);
        Ok(())
    }

    fn site(&mut self, node: Node<'a, 'i>, body: usize) -> Result<(), MjcfError> {
        self.check_attrs(node, SITE_ATTRS)?;
        self.class_of(node)?;
        // Sites are points here: their orientation is parsed (so malformed values are
        // refused) and not kept.
        self.orientation(node)?;
        let idx = self.model.sites.len();
        let site = Site {
            name: self.name(node, format!("site{idx}")),
            body,
            pos: self.floats::<3>(node, "pos")?.unwrap_or([0.0; 3]),
            size: self.first(node, "size")?.unwrap_or(0.01),
            rgba: self.rgba(node)?,
        };
        self.model.sites.push(site);
        self.model.bodies[body].sites.push(idx);
        Ok(())
    }

    pub(super) fn actuators(&mut self, node: Node<'a, 'i>) -> Result<(), MjcfError> {
        self.check_attrs(node, &[])?;
        for child in node.children().filter(Node::is_element) {
            if child.tag_name().name() != "motor" {
                let other = child.tag_name().name();
                return Err(self.err(
                    child,
                    format!("unsupported actuator <{other}> (only <motor> is)"),
                ));
            }
            if child.has_attribute("tendon") {
                return Err(self.err(child, "actuated tendons are not supported"));
            }
            self.check_attrs(child, MOTOR_ATTRS)?;
            self.class_of(child)?;
            self.motor(child)?;
        }
        Ok(())
    }

    fn motor(&mut self, child: Node<'a, 'i>) -> Result<(), MjcfError> {
        let Some(jname) = self.attr(child, "joint") else {
            return Err(self.err(child, "a motor needs 'joint'"));
        };
        let Some(joint) = self.model.joint_by_name(&jname) else {
            return Err(self.err(child, format!("unknown joint '{jname}'")));
        };
        if self.model.joints[joint].kind == JointKind::Free {
            return Err(self.err(child, format!("joint '{jname}' is a free joint")));
        }
        if self.model.actuator_of(joint).is_some() {
            return Err(self.err(child, format!("joint '{jname}' already has a motor")));
        }
        if self.flag(child, "forcelimited", false)? {
            return Err(self.err(child, "force-limited motors are not supported"));
        }
        let range_attr = self.floats::<2>(child, "ctrlrange")?;
        let ctrlrange = match (
            self.limited(child, "ctrllimited", range_attr.is_some())?,
            range_attr,
        ) {
            (false, _) => [f64::NEG_INFINITY, f64::INFINITY],
            (true, Some([lo, hi])) if lo < hi => [lo, hi],
            (true, _) => {
                return Err(self.err(
                    child,
                    "ctrllimited motor needs 'ctrlrange' with lower < upper",
                ));
            }
        };
        let gear = self.first(child, "gear")?.unwrap_or(1.0);
        self.model.actuators.push(Actuator {
            joint,
            gear,
            ctrlrange,
        });
        Ok(())
    }
}
