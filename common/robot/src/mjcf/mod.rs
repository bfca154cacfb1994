//! A strict loader for the MJCF that ganglion's robots and Gymnasium's locomotion robots use.
//!
//! We parse MJCF ourselves (with `roxmltree`) instead of through `rapier3d-mjcf`, because that
//! crate leaves rapier's default damping on zero-damping DoFs and resets joints to 0 on insertion,
//! and because our errors must name the file and line. Every element and attribute falls in one
//! of three sets: supported, parsed and ignored (visual-only, or MuJoCo solver tuning that rapier
//! has no counterpart for; listed in ARCHITECTURE.md), or refused with a one-line
//! `file:line: <element>: message` error. Anything we do not know is refused, never dropped:
//! it could change the dynamics.

mod body;
mod orient;

use super::model::{Body, Model};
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
        eulerseq: *b"xyz",
        autolimits: true,
        total_mass: None,
        classes: BTreeMap::new(),
        childclass: vec![],
        model: Model {
            name: String::new(),
            timestep: 0.002,
            gravity: [0.0, 0.0, -9.81],
            bodies: vec![Body {
                name: "world".into(),
                parent: None,
                pos: [0.0; 3],
                quat: super::frame::IDENTITY,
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

/// One `<default>` class: attributes per element kind (joint, geom, site, motor), already
/// merged with the enclosing classes'.
type Class = BTreeMap<String, BTreeMap<String, String>>;

/// The class every element falls back to (MJCF's top-level `<default>`).
const MAIN: &str = "main";

struct Parser<'a, 'i> {
    path: &'a str,
    doc: &'a roxmltree::Document<'i>,
    /// `compiler angle`: MJCF's default is degrees.
    degrees: bool,
    /// `compiler eulerseq` (default `xyz`).
    eulerseq: [u8; 3],
    /// `compiler autolimits` (default true): `limited` follows whether a range is given.
    autolimits: bool,
    /// `compiler settotalmass`: densities are scaled so the robot weighs this much.
    total_mass: Option<f64>,
    classes: BTreeMap<String, Class>,
    /// `childclass` of the enclosing bodies, innermost last.
    childclass: Vec<String>,
    model: Model,
}

/// Top-level elements that only affect rendering, sizes of MuJoCo's buffers, user data, sensor
/// read-outs or saved states: parsed as XML and ignored.
const IGNORED_TOP: &[&str] = &[
    "asset",
    "visual",
    "size",
    "statistic",
    "custom",
    "sensor",
    "keyframe",
    "extension",
];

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

    /// The class an element reads its defaults from: its `class`, else the enclosing
    /// `childclass`, else the main class.
    fn class_of(&self, node: Node<'a, 'i>) -> Result<&Class, MjcfError> {
        let name = node
            .attribute("class")
            .or(self.childclass.last().map(String::as_str))
            .unwrap_or(MAIN);
        match self.classes.get(name) {
            Some(c) => Ok(c),
            None if name == MAIN => Ok(&EMPTY_CLASS),
            None => Err(self.err(node, format!("unknown default class '{name}'"))),
        }
    }

    /// An attribute of the element, or of its default class for its kind.
    fn attr(&self, node: Node<'a, 'i>, name: &str) -> Option<String> {
        if let Some(v) = node.attribute(name) {
            return Some(v.to_string());
        }
        let kind = node.tag_name().name();
        self.class_of(node)
            .ok()?
            .get(kind)
            .and_then(|d| d.get(name).cloned())
    }

    fn floats_n(&self, node: Node<'a, 'i>, name: &str) -> Result<Option<Vec<f64>>, MjcfError> {
        let Some(text) = self.attr(node, name) else {
            return Ok(None);
        };
        let vals: Result<Vec<f64>, _> = text.split_whitespace().map(str::parse::<f64>).collect();
        match vals {
            Ok(v) if v.iter().all(|x| x.is_finite()) => Ok(Some(v)),
            _ => Err(self.err(
                node,
                format!("attribute '{name}': expected finite numbers, got '{text}'"),
            )),
        }
    }

    fn floats<const N: usize>(
        &self,
        node: Node<'a, 'i>,
        name: &str,
    ) -> Result<Option<[f64; N]>, MjcfError> {
        match self.floats_n(node, name)? {
            None => Ok(None),
            Some(v) if v.len() == N => {
                let mut out = [0.0; N];
                out.copy_from_slice(&v);
                Ok(Some(out))
            }
            Some(v) => Err(self.err(
                node,
                format!(
                    "attribute '{name}': expected {N} finite number(s), got {}",
                    v.len()
                ),
            )),
        }
    }

    fn float(&self, node: Node<'a, 'i>, name: &str, default: f64) -> Result<f64, MjcfError> {
        Ok(self.floats::<1>(node, name)?.map_or(default, |v| v[0]))
    }

    /// The first number of an attribute that MJCF lets carry more (friction, gear, size).
    fn first(&self, node: Node<'a, 'i>, name: &str) -> Result<Option<f64>, MjcfError> {
        match self.floats_n(node, name)? {
            None => Ok(None),
            Some(v) if v.is_empty() => Err(self.err(
                node,
                format!("attribute '{name}': expected at least one number"),
            )),
            Some(v) => Ok(Some(v[0])),
        }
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

    /// MJCF's `limited`/`ctrllimited`: true, false, or auto (limited when a range is given,
    /// which is also the default under `autolimits`).
    fn limited(&self, node: Node<'a, 'i>, name: &str, has_range: bool) -> Result<bool, MjcfError> {
        match self.attr(node, name).as_deref() {
            Some("auto") => Ok(has_range),
            None if self.autolimits => Ok(has_range),
            _ => self.flag(node, name, false),
        }
    }

    fn int(&self, node: Node<'a, 'i>, name: &str, default: u32) -> Result<u32, MjcfError> {
        match self.attr(node, name) {
            None => Ok(default),
            Some(v) => v.parse().map_err(|_| {
                self.err(
                    node,
                    format!("attribute '{name}': expected a non-negative integer, got '{v}'"),
                )
            }),
        }
    }

    /// Refuses a dynamics attribute that is set to anything but zero.
    fn zero(&self, node: Node<'a, 'i>, name: &str, what: &str) -> Result<(), MjcfError> {
        match self.floats_n(node, name)? {
            Some(v) if v.iter().any(|x| *x != 0.0) => Err(self.err(
                node,
                format!("attribute '{name}': {what} is not supported (only 0 is)"),
            )),
            _ => Ok(()),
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
                "default" => self.default(child, MAIN, &Class::new())?,
                "worldbody" | "actuator" | "tendon" => {}
                t if IGNORED_TOP.contains(&t) => {}
                "contact" => {
                    let what = child
                        .children()
                        .find(Node::is_element)
                        .map_or("contact".to_string(), |c| c.tag_name().name().to_string());
                    return Err(self.err(
                        child,
                        format!("<{what}>: explicit contact pairs and exclusions are not supported (the pairs are MuJoCo's contype/conaffinity filter; `describe --json` lists them)"),
                    ));
                }
                "equality" => {
                    return Err(self.err(
                        child,
                        "equality constraints (weld, connect, joint, tendon) change the dynamics and are not supported",
                    ));
                }
                other => {
                    return Err(
                        self.err(child, format!("unsupported element <{other}> in <mujoco>"))
                    );
                }
            }
        }
        for child in node.children().filter(Node::is_element) {
            match child.tag_name().name() {
                "worldbody" => self.worldbody(child)?,
                "actuator" => self.actuators(child)?,
                "tendon" => self.tendons(child)?,
                _ => {}
            }
        }
        self.scale_total_mass(node)
    }

    fn compiler(&mut self, node: Node<'a, 'i>) -> Result<(), MjcfError> {
        self.check_attrs(
            node,
            &[
                "angle",
                "coordinate",
                "inertiafromgeom",
                "settotalmass",
                "eulerseq",
                "autolimits",
                "meshdir",
                "texturedir",
                "assetdir",
            ],
        )?;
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
        // With no <inertial> element allowed, `auto` and `true` both take inertia from geoms.
        if let Some(v) = node
            .attribute("inertiafromgeom")
            .filter(|v| *v != "true" && *v != "auto")
        {
            return Err(self.err(
                node,
                format!(
                    "attribute 'inertiafromgeom': only 'true' and 'auto' are supported, got '{v}'"
                ),
            ));
        }
        if let Some(seq) = node.attribute("eulerseq") {
            let b = seq.as_bytes();
            if b.len() != 3 || !b.iter().all(|c| b"xyzXYZ".contains(c)) {
                return Err(self.err(
                    node,
                    format!("attribute 'eulerseq': expected three of xyzXYZ, got '{seq}'"),
                ));
            }
            self.eulerseq = [b[0], b[1], b[2]];
        }
        self.autolimits = self.flag(node, "autolimits", true)?;
        if let Some(m) = self.floats::<1>(node, "settotalmass")? {
            // MuJoCo treats a non-positive value as "off".
            self.total_mass = (m[0] > 0.0).then_some(m[0]);
        }
        Ok(())
    }

    fn option(&mut self, node: Node<'a, 'i>) -> Result<(), MjcfError> {
        // Solver tuning of MuJoCo's own solver; rapier has its own settings.
        const TUNING: &[&str] = &[
            "integrator",
            "iterations",
            "solver",
            "tolerance",
            "ls_iterations",
            "noslip_iterations",
            "cone",
            "impratio",
            "jacobian",
        ];
        for a in node.attributes() {
            match a.name() {
                "timestep" | "gravity" => {}
                n if TUNING.contains(&n) => {}
                "density" | "viscosity" | "wind" => {
                    self.zero(node, a.name(), "fluid drag")?;
                }
                n => return Err(self.err(node, format!("unsupported attribute '{n}'"))),
            }
        }
        if let Some(child) = node.children().find(Node::is_element) {
            let t = child.tag_name().name();
            return Err(self.err(child, format!("unsupported element <{t}> in <option>")));
        }
        self.model.timestep = self.float(node, "timestep", 0.002)?;
        if self.model.timestep <= 0.0 {
            return Err(self.err(node, "attribute 'timestep' must be positive"));
        }
        if let Some(g) = self.floats::<3>(node, "gravity")? {
            self.model.gravity = g;
        }
        Ok(())
    }

    /// A `<default>` element named `name`, inheriting `parent`, and its nested classes.
    fn default(&mut self, node: Node<'a, 'i>, name: &str, parent: &Class) -> Result<(), MjcfError> {
        self.check_attrs(node, &["class"])?;
        let mut class = parent.clone();
        let mut nested = vec![];
        for child in node.children().filter(Node::is_element) {
            let kind = child.tag_name().name();
            let allowed: &[&str] = match kind {
                "joint" => body::JOINT_ATTRS,
                "geom" => body::GEOM_ATTRS,
                "site" => body::SITE_ATTRS,
                "motor" => body::MOTOR_ATTRS,
                "default" => {
                    nested.push(child);
                    continue;
                }
                // Visual-only or for elements refused where they appear.
                "camera" | "light" | "material" | "mesh" | "texture" | "tendon" | "equality"
                | "general" | "position" | "velocity" | "pair" => continue,
                other => {
                    return Err(
                        self.err(child, format!("unsupported element <{other}> in <default>"))
                    );
                }
            };
            self.check_attrs(child, allowed)?;
            if child.attribute("name").is_some() || child.attribute("class").is_some() {
                return Err(self.err(child, "a default cannot carry a name or class"));
            }
            let map = class.entry(kind.to_string()).or_default();
            for a in child.attributes() {
                map.insert(a.name().to_string(), a.value().to_string());
            }
        }
        if self.classes.contains_key(name) {
            return Err(self.err(node, format!("duplicate default class '{name}'")));
        }
        self.classes.insert(name.to_string(), class.clone());
        for child in nested {
            let Some(cname) = child.attribute("class") else {
                return Err(self.err(child, "a nested <default> needs 'class'"));
            };
            self.default(child, cname, &class)?;
        }
        Ok(())
    }

    /// Inert tendons (no stiffness, damping, friction or limits, never actuated) are parsed
    /// and ignored; anything else changes the dynamics and is refused.
    fn tendons(&mut self, node: Node<'a, 'i>) -> Result<(), MjcfError> {
        for t in node.children().filter(Node::is_element) {
            let kind = t.tag_name().name();
            if kind != "fixed" && kind != "spatial" {
                return Err(self.err(t, format!("unsupported element <{kind}> in <tendon>")));
            }
            for a in ["stiffness", "damping", "frictionloss"] {
                self.zero(t, a, "a tendon with stiffness, damping or friction")?;
            }
            if t.attribute("limited") == Some("true")
                || (t.attribute("limited").is_none() && self.autolimits && t.has_attribute("range"))
            {
                return Err(self.err(
                    t,
                    "a limited tendon changes the dynamics and is not supported",
                ));
            }
        }
        Ok(())
    }

    /// `settotalmass`: every density scaled by one factor, as MuJoCo scales masses and
    /// inertias.
    fn scale_total_mass(&mut self, node: Node<'a, 'i>) -> Result<(), MjcfError> {
        let Some(target) = self.total_mass else {
            return Ok(());
        };
        let total = self.model.total_mass();
        if total <= 0.0 {
            return Err(self.err(node, "settotalmass on a model without mass"));
        }
        let factor = target / total;
        for g in self.model.geoms.iter_mut().filter(|g| g.body != 0) {
            g.density *= factor;
        }
        Ok(())
    }
}

static EMPTY_CLASS: Class = Class::new();
