//! Robots: MJCF parsing, the rapier multibody built from it, and the joint graph.
//!
//! [`Robot`] is the static description (model, links, graph); [`Sim`] is one live rapier world.
//! The built-in robots are embedded at compile time, so the binaries never look for asset files.

mod articulation;
mod centipede_gen;
pub mod collision;
pub mod frame;
mod graph;
mod mjcf;
mod model;
mod sim;

pub use articulation::{Articulation, Link};
pub use centipede_gen::centipede_xml;
pub use frame::Frame;
pub use graph::{JointGraph, Node, NodeId, NodeType};
pub use mjcf::{MjcfError, load_file, parse};
pub use model::{Actuator, Body, Geom, Joint, JointKind, Model, Shape, Site};
pub use sim::{BodyInertia, FrictionRule, JointSpace, Pose3, Sim, SimInit, SimSettings};

use std::path::Path;

/// The PR2 arm of Gymnasium's Pusher (`common/assets/pr2.xml`).
pub const PR2_XML: &str = include_str!("../../assets/pr2.xml");
/// NerveNet's CentipedeSix (`common/assets/centipede.xml`).
pub const CENTIPEDE_XML: &str = include_str!("../../assets/centipede.xml");

/// A model that parsed but cannot be simulated as one robot.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    #[error(transparent)]
    Mjcf(#[from] MjcfError),
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
}

/// A robot ready to simulate: its model, its multibody links, its graph and its hinge DoFs.
#[derive(Clone, Debug)]
pub struct Robot {
    pub model: Model,
    pub articulation: Articulation,
    pub graph: JointGraph,
    /// Every one-DoF joint (model index; hinges and slides), in document order: the DoF order
    /// of [`Sim`].
    pub hinges: Vec<usize>,
    /// For each actuator, its index into `hinges`.
    pub actuator_hinge: Vec<usize>,
}

impl Robot {
    /// Parses MJCF text; `path` labels errors.
    pub fn from_mjcf(text: &str, path: &str) -> Result<Robot, RobotError> {
        let model = parse(text, path)?;
        Self::from_model(model, path)
    }

    /// Loads an MJCF file.
    pub fn load(path: &Path) -> Result<Robot, RobotError> {
        let label = path.display().to_string();
        let model = load_file(path)?;
        Self::from_model(model, &label)
    }

    fn from_model(model: Model, path: &str) -> Result<Robot, RobotError> {
        let invalid = |message: String| RobotError::Invalid {
            path: path.to_string(),
            message,
        };
        let n_free = model
            .joints
            .iter()
            .filter(|j| j.kind == JointKind::Free)
            .count();
        if n_free > 1 {
            return Err(invalid(format!(
                "{n_free} free joints: only one robot per file is supported"
            )));
        }
        if model.actuators.is_empty() {
            return Err(invalid("no <motor> actuators: nothing to control".into()));
        }
        let roots = model.bodies.iter().filter(|b| b.parent == Some(0)).count();
        if n_free == 1 && roots != 1 {
            return Err(invalid(
                "a free-base robot must be the only body in <worldbody>".into(),
            ));
        }
        let hinges: Vec<usize> = (0..model.joints.len())
            .filter(|&j| model.joints[j].kind != JointKind::Free)
            .collect();
        let actuator_hinge = model
            .actuators
            .iter()
            .map(|a| {
                hinges
                    .iter()
                    .position(|&h| h == a.joint)
                    .expect("motors drive hinges")
            })
            .collect();
        Ok(Robot {
            articulation: Articulation::new(&model),
            graph: JointGraph::from_model(&model),
            model,
            hinges,
            actuator_hinge,
        })
    }

    pub fn pr2() -> Robot {
        Self::from_mjcf(PR2_XML, "common/assets/pr2.xml").expect("the built-in pr2.xml is valid")
    }

    pub fn centipede() -> Robot {
        Self::from_mjcf(CENTIPEDE_XML, "common/assets/centipede.xml")
            .expect("the built-in centipede.xml is valid")
    }

    /// MuJoCo's `<motor>`: the generalized torque of each hinge (N·m, [`Robot::hinges`] order)
    /// for controls `ctrl` (actuator order, already clipped): gear × control on the driven
    /// hinge, 0 on hinges without a motor.
    pub fn motor_torques(&self, ctrl: &[f32], torques: &mut [f32]) {
        torques.fill(0.0);
        for ((act, &h), &c) in self
            .model
            .actuators
            .iter()
            .zip(&self.actuator_hinge)
            .zip(ctrl)
        {
            torques[h] += act.gear as f32 * c;
        }
    }

    /// The rest pose: every joint at the point of its range nearest its `ref` (MuJoCo's
    /// qpos0, 0 unless given; so CentipedeSix's ankles start at 30°, where NerveNet's XML
    /// starts them at 0, outside their range).
    pub fn rest_q(&self) -> Vec<f64> {
        self.hinges
            .iter()
            .map(|&j| {
                let joint = &self.model.joints[j];
                joint
                    .range
                    .map_or(joint.reference, |[lo, hi]| joint.reference.clamp(lo, hi))
            })
            .collect()
    }

    /// MuJoCo's qpos0 of each joint in [`Robot::hinges`] order: its `ref`, where the XML
    /// places the bodies.
    pub fn reference_q(&self) -> Vec<f64> {
        self.hinges
            .iter()
            .map(|&j| self.model.joints[j].reference)
            .collect()
    }

    /// Articulation link carrying model body `body`, with the body frame in it.
    pub fn link_of_body(&self, body: usize) -> Option<(usize, Frame)> {
        self.articulation.body_link.get(body).copied().flatten()
    }
}
