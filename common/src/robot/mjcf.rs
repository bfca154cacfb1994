//! A strict loader for the subset of MJCF that ganglion's robots use.
//!
//! We parse MJCF ourselves (with `roxmltree`) instead of through `rapier3d-mjcf`, because that
//! crate leaves rapier's default damping on zero-damping DoFs and resets joints to 0 on insertion,
//! and because our errors must name the file and line. Anything outside the subset is refused
//! with a one-line error, never silently ignored: an element or attribute that we do not
//! understand could change the dynamics.

use super::model::{Actuator, Body, Geom, Joint, JointKind, Model, Shape, Site};
use std::collections::BTreeMap;
use std::path::Path;

/// An MJCF file that could not be read or understood.
#[derive(Debug, thiserror::Error)]
pub enum MjcfError {
    #[error("{path}: cannot read: {err}")]
    Read { path: String, err: std::io::Error },
    #[error("{path}: malformed XML: {message}")]
    Xml { path: String, message: String },
    #[error("{path}:{line}: <{element}>: {message}")]
    At {
        path: String,
        line: u32,
        element: String,
        message: String,
    },
}

/// Reads and parses an MJCF file.
pub fn load_file(path: &Path) -> Result<Model, MjcfError> {
    let label = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|err| MjcfError::Read {
        path: label.clone(),
        err,
    })?;
    parse(&text, &label)
}

/// Parses MJCF text; `path` only labels errors.
pub fn parse(text: &str, path: &str) -> Result<Model, MjcfError> {
    let doc = roxmltree::Document::parse(text).map_err(|e| MjcfError::Xml {
        path: path.to_string(),
        message: e.to_string(),
    })?;
    let mut p = Parser {
        path,
        doc: &doc,
        degrees: true,
        defaults: BTreeMap::new(),
        model: Model {
            name: String::new(),
            timestep: 0.002,
            gravity: [0.0, 0.0, -9.81],
            bodies: vec![Body {
                name: "world".into(),
                parent: None,
                pos: [0.0; 3],
                joints: vec![],
                geoms: vec![],
                sites: vec![],
            }],
            joints: vec![],
            geoms: vec![],
            sites: vec![],
            actuators: vec![],
        },
    };
    p.root(doc.root_element())?;
    Ok(p.model)
}

type Node<'a, 'i> = roxmltree::Node<'a, 'i>;

struct Parser<'a, 'i> {
    path: &'a str,
    doc: &'a roxmltree::Document<'i>,
    /// `compiler angle`: MJCF's default is degrees.
    degrees: bool,
    /// `<default>` attributes per element name (joint, geom, motor).
    defaults: BTreeMap<String, BTreeMap<String, String>>,
    model: Model,
}

impl<'a, 'i> Parser<'a, 'i> {
    fn err(&self, node: Node, message: impl Into<String>) -> MjcfError {
        MjcfError::At {
            path: self.path.to_string(),
            line: self.doc.text_pos_at(node.range().start).row,
            element: node.tag_name().name().to_string(),
            message: message.into(),
        }
    }

    /// Refuses attributes outside `allowed`.
    fn check_attrs(&self, node: Node, allowed: &[&str]) -> Result<(), MjcfError> {
        for a in node.attributes() {
            if !allowed.contains(&a.name()) {
                return Err(self.err(node, format!("unsupported attribute '{}'", a.name())));
            }
        }
        Ok(())
    }

    /// An attribute of the element, or of `<default>` for its kind.
    fn attr(&self, node: Node<'a, 'i>, name: &str) -> Option<String> {
        node.attribute(name).map(str::to_string).or_else(|| {
            self.defaults
                .get(node.tag_name().name())
                .and_then(|d| d.get(name).cloned())
        })
    }

    fn floats<const N: usize>(
        &self,
        node: Node<'a, 'i>,
        name: &str,
    ) -> Result<Option<[f64; N]>, MjcfError> {
        let Some(text) = self.attr(node, name) else {
            return Ok(None);
        };
        let vals: Result<Vec<f64>, _> = text.split_whitespace().map(str::parse::<f64>).collect();
        match vals {
            Ok(v) if v.len() == N && v.iter().all(|x| x.is_finite()) => {
                let mut out = [0.0; N];
                out.copy_from_slice(&v);
                Ok(Some(out))
            }
            _ => Err(self.err(
                node,
                format!("attribute '{name}': expected {N} finite number(s), got '{text}'"),
            )),
        }
    }

    fn float(&self, node: Node<'a, 'i>, name: &str, default: f64) -> Result<f64, MjcfError> {
        Ok(self.floats::<1>(node, name)?.map_or(default, |v| v[0]))
    }

    fn flag(&self, node: Node<'a, 'i>, name: &str, default: bool) -> Result<bool, MjcfError> {
        match self.attr(node, name).as_deref() {
            None => Ok(default),
            Some("true") => Ok(true),
            Some("false") => Ok(false),
            Some(v) => Err(self.err(
                node,
                format!("attribute '{name}': expected true or false, got '{v}'"),
            )),
        }
    }

    fn rgba(&self, node: Node<'a, 'i>) -> Result<[f32; 4], MjcfError> {
        let v = self
            .floats::<4>(node, "rgba")?
            .unwrap_or([0.5, 0.5, 0.5, 1.0]);
        Ok(v.map(|x| x as f32))
    }

    fn name(&self, node: Node<'a, 'i>, fallback: String) -> String {
        node.attribute("name").map_or(fallback, str::to_string)
    }

    fn root(&mut self, node: Node<'a, 'i>) -> Result<(), MjcfError> {
        if node.tag_name().name() != "mujoco" {
            return Err(self.err(node, "the root element must be <mujoco>"));
        }
        self.check_attrs(node, &["model"])?;
        self.model.name = node.attribute("model").unwrap_or("robot").to_string();
        // Compiler, option and defaults change how everything else reads, so take them first.
        for child in node.children().filter(Node::is_element) {
            match child.tag_name().name() {
                "compiler" => self.compiler(child)?,
                "option" => self.option(child)?,
                "default" => self.default(child)?,
                "worldbody" | "actuator" => {}
                other => {
                    return Err(
                        self.err(child, format!("unsupported element <{other}> in <mujoco>"))
                    );
                }
            }
        }
        for child in node.children().filter(Node::is_element) {
            match child.tag_name().name() {
                "worldbody" => self.body_children(child, 0)?,
                "actuator" => self.actuators(child)?,
                _ => {}
            }
        }
        Ok(())
    }

    fn compiler(&mut self, node: Node<'a, 'i>) -> Result<(), MjcfError> {
        self.check_attrs(node, &["angle", "coordinate", "inertiafromgeom"])?;
        self.degrees = match node.attribute("angle").unwrap_or("degree") {
            "degree" => true,
            "radian" => false,
            v => {
                return Err(self.err(
                    node,
                    format!("attribute 'angle': expected degree or radian, got '{v}'"),
                ));
            }
        };
        if let Some(c) = node.attribute("coordinate").filter(|c| *c != "local") {
            return Err(self.err(
                node,
                format!("attribute 'coordinate': only 'local' is supported, got '{c}'"),
            ));
        }
        if let Some(v) = node.attribute("inertiafromgeom").filter(|v| *v != "true") {
            return Err(self.err(
                node,
                format!("attribute 'inertiafromgeom': only 'true' is supported, got '{v}'"),
            ));
        }
        Ok(())
    }

    fn option(&mut self, node: Node<'a, 'i>) -> Result<(), MjcfError> {
        // `iterations` and `integrator` tune MuJoCo's own solver; rapier has its own settings.
        self.check_attrs(node, &["timestep", "gravity", "integrator", "iterations"])?;
        self.model.timestep = self.float(node, "timestep", 0.002)?;
        if self.model.timestep <= 0.0 {
            return Err(self.err(node, "attribute 'timestep' must be positive"));
        }
        if let Some(g) = self.floats::<3>(node, "gravity")? {
            self.model.gravity = g;
        }
        Ok(())
    }

    fn default(&mut self, node: Node<'a, 'i>) -> Result<(), MjcfError> {
        self.check_attrs(node, &[])?;
        for child in node.children().filter(Node::is_element) {
            let kind = child.tag_name().name();
            let allowed: &[&str] = match kind {
                "joint" => JOINT_ATTRS,
                "geom" => GEOM_ATTRS,
                "motor" => MOTOR_ATTRS,
                other => {
                    return Err(
                        self.err(child, format!("unsupported element <{other}> in <default>"))
                    );
                }
            };
            self.check_attrs(child, allowed)?;
            if child.attribute("name").is_some() {
                return Err(self.err(child, "a default cannot carry a name"));
            }
            let map = self.defaults.entry(kind.to_string()).or_default();
            for a in child.attributes() {
                map.insert(a.name().to_string(), a.value().to_string());
            }
        }
        Ok(())
    }

    fn body_children(&mut self, node: Node<'a, 'i>, body: usize) -> Result<(), MjcfError> {
        for child in node.children().filter(Node::is_element) {
            match child.tag_name().name() {
                "body" => self.body(child, body)?,
                "geom" => self.geom(child, body)?,
                "site" => self.site(child, body)?,
                "joint" if body == 0 => {
                    return Err(
                        self.err(child, "a joint must be inside a <body>, not in <worldbody>")
                    );
                }
                "joint" => self.joint(child, body)?,
                other => return Err(self.err(child, format!("unsupported element <{other}>"))),
            }
        }
        Ok(())
    }

    fn body(&mut self, node: Node<'a, 'i>, parent: usize) -> Result<(), MjcfError> {
        self.check_attrs(node, &["name", "pos"])?;
        let idx = self.model.bodies.len();
        let name = self.name(node, format!("body{idx}"));
        if self.model.body_by_name(&name).is_some() {
            return Err(self.err(node, format!("duplicate body name '{name}'")));
        }
        self.model.bodies.push(Body {
            name,
            parent: Some(parent),
            pos: self.floats::<3>(node, "pos")?.unwrap_or([0.0; 3]),
            joints: vec![],
            geoms: vec![],
            sites: vec![],
        });
        self.body_children(node, idx)
    }

    fn joint(&mut self, node: Node<'a, 'i>, body: usize) -> Result<(), MjcfError> {
        self.check_attrs(node, JOINT_ATTRS)?;
        let idx = self.model.joints.len();
        let name = self.name(node, format!("joint{idx}"));
        if self.model.joint_by_name(&name).is_some() {
            return Err(self.err(node, format!("duplicate joint name '{name}'")));
        }
        let kind = match self.attr(node, "type").as_deref().unwrap_or("hinge") {
            "hinge" => JointKind::Hinge,
            "free" => JointKind::Free,
            other => {
                return Err(self.err(
                    node,
                    format!("unsupported joint type '{other}' (hinge and free are)"),
                ));
            }
        };
        let axis = self.floats::<3>(node, "axis")?.unwrap_or([0.0, 0.0, 1.0]);
        let norm = axis.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm < 1e-9 {
            return Err(self.err(node, "attribute 'axis' must not be zero"));
        }
        let limited = self.flag(node, "limited", false)?;
        let range = match (limited, self.floats::<2>(node, "range")?) {
            (false, _) => None,
            (true, None) => return Err(self.err(node, "limited joint without 'range'")),
            (true, Some([lo, hi])) if lo > hi => {
                return Err(self.err(
                    node,
                    format!("attribute 'range': lower {lo} above upper {hi}"),
                ));
            }
            (true, Some(r)) => Some(if self.degrees {
                r.map(f64::to_radians)
            } else {
                r
            }),
        };
        if kind == JointKind::Free && !self.model.bodies[body].joints.is_empty() {
            return Err(self.err(node, "a free joint must be its body's only joint"));
        }
        if kind == JointKind::Free && self.model.bodies[body].parent != Some(0) {
            return Err(self.err(
                node,
                "a free joint is only supported on a child of <worldbody>",
            ));
        }
        let damping = self.float(node, "damping", 0.0)?;
        let armature = self.float(node, "armature", 0.0)?;
        if damping < 0.0 || armature < 0.0 {
            return Err(self.err(node, "damping and armature must not be negative"));
        }
        self.model.joints.push(Joint {
            name,
            kind,
            body,
            pos: self.floats::<3>(node, "pos")?.unwrap_or([0.0; 3]),
            axis: axis.map(|x| x / norm),
            range,
            damping,
            armature,
        });
        self.model.bodies[body].joints.push(idx);
        Ok(())
    }

    fn geom(&mut self, node: Node<'a, 'i>, body: usize) -> Result<(), MjcfError> {
        self.check_attrs(node, GEOM_ATTRS)?;
        let idx = self.model.geoms.len();
        let kind = self.attr(node, "type").unwrap_or_else(|| "sphere".into());
        let size = self.attr(node, "size").unwrap_or_default();
        let first_size: Option<f64> = size.split_whitespace().next().and_then(|s| s.parse().ok());
        let radius = || match first_size {
            Some(r) if r > 0.0 && r.is_finite() => Ok(r),
            _ => Err(self.err(
                node,
                format!("attribute 'size': expected a positive radius, got '{size}'"),
            )),
        };
        let mut pos = self.floats::<3>(node, "pos")?.unwrap_or([0.0; 3]);
        let shape = match kind.as_str() {
            "sphere" => Shape::Sphere { radius: radius()? },
            "capsule" => {
                let Some(ft) = self.floats::<6>(node, "fromto")? else {
                    return Err(self.err(
                        node,
                        "a capsule needs 'fromto' (size with half-length is not supported)",
                    ));
                };
                // fromto is in the body frame; keep pos at zero so the ends stay where given.
                pos = [0.0; 3];
                Shape::Capsule {
                    from: [ft[0], ft[1], ft[2]],
                    to: [ft[3], ft[4], ft[5]],
                    radius: radius()?,
                }
            }
            "plane" if body == 0 => Shape::Plane,
            "plane" => return Err(self.err(node, "a plane is only supported in <worldbody>")),
            other => {
                return Err(self.err(
                    node,
                    format!("unsupported geom type '{other}' (sphere, capsule and plane are)"),
                ));
            }
        };
        let density = self.float(node, "density", 1000.0)?;
        if density <= 0.0 {
            return Err(self.err(node, "attribute 'density' must be positive"));
        }
        let friction = self.attr(node, "friction").unwrap_or_else(|| "1".into());
        let friction: f64 = match friction.split_whitespace().next().map(str::parse::<f64>) {
            Some(Ok(f)) if f >= 0.0 => f,
            _ => {
                return Err(self.err(
                    node,
                    format!(
                        "attribute 'friction': expected a non-negative number, got '{friction}'"
                    ),
                ));
            }
        };
        let int = |name: &str| -> Result<u32, MjcfError> {
            match self.attr(node, name) {
                None => Ok(1),
                Some(v) => v.parse().map_err(|_| {
                    self.err(
                        node,
                        format!("attribute '{name}': expected an integer, got '{v}'"),
                    )
                }),
            }
        };
        let geom = Geom {
            name: self.name(node, format!("geom{idx}")),
            body,
            pos,
            shape,
            density,
            friction,
            contype: int("contype")?,
            conaffinity: int("conaffinity")?,
            rgba: self.rgba(node)?,
        };
        self.model.geoms.push(geom);
        self.model.bodies[body].geoms.push(idx);
        Ok(())
    }

    fn site(&mut self, node: Node<'a, 'i>, body: usize) -> Result<(), MjcfError> {
        self.check_attrs(node, &["name", "pos", "size", "rgba"])?;
        let idx = self.model.sites.len();
        let site = Site {
            name: self.name(node, format!("site{idx}")),
            body,
            pos: self.floats::<3>(node, "pos")?.unwrap_or([0.0; 3]),
            size: self.float(node, "size", 0.01)?,
            rgba: self.rgba(node)?,
        };
        self.model.sites.push(site);
        self.model.bodies[body].sites.push(idx);
        Ok(())
    }

    fn actuators(&mut self, node: Node<'a, 'i>) -> Result<(), MjcfError> {
        self.check_attrs(node, &[])?;
        for child in node.children().filter(Node::is_element) {
            if child.tag_name().name() != "motor" {
                let other = child.tag_name().name();
                return Err(self.err(
                    child,
                    format!("unsupported actuator <{other}> (only <motor> is)"),
                ));
            }
            self.check_attrs(child, MOTOR_ATTRS)?;
            let Some(jname) = child.attribute("joint") else {
                return Err(self.err(child, "a motor needs 'joint'"));
            };
            let Some(joint) = self.model.joint_by_name(jname) else {
                return Err(self.err(child, format!("unknown joint '{jname}'")));
            };
            if self.model.joints[joint].kind != JointKind::Hinge {
                return Err(self.err(child, format!("joint '{jname}' is not a hinge")));
            }
            if self.model.actuator_of(joint).is_some() {
                return Err(self.err(child, format!("joint '{jname}' already has a motor")));
            }
            let limited = self.flag(child, "ctrllimited", false)?;
            let ctrlrange = match (limited, self.floats::<2>(child, "ctrlrange")?) {
                (false, _) => [f64::NEG_INFINITY, f64::INFINITY],
                (true, Some([lo, hi])) if lo < hi => [lo, hi],
                (true, _) => {
                    return Err(self.err(
                        child,
                        "ctrllimited motor needs 'ctrlrange' with lower < upper",
                    ));
                }
            };
            let gear = self.float(child, "gear", 1.0)?;
            self.model.actuators.push(Actuator {
                joint,
                gear,
                ctrlrange,
            });
        }
        Ok(())
    }
}

const JOINT_ATTRS: &[&str] = &[
    "name", "type", "pos", "axis", "range", "limited", "damping", "armature", "margin",
];
const GEOM_ATTRS: &[&str] = &[
    "name",
    "type",
    "pos",
    "size",
    "fromto",
    "density",
    "friction",
    "contype",
    "conaffinity",
    "condim",
    "margin",
    "rgba",
];
const MOTOR_ATTRS: &[&str] = &["joint", "gear", "ctrlrange", "ctrllimited"];
