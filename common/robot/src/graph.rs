//! The joint graph that the graph policies propagate over.
//!
//! The rule, applied to the MJCF kinematic tree: the nodes are the root (the free base, or the
//! world for a fixed base) plus every actuated hinge, in document order. Each hinge is joined to
//! its parent node: the first actuated hinge of its own body if it is not that hinge itself,
//! else the first actuated hinge of the nearest ancestor body that has one, else the root.
//! Joint-less bodies are skipped, so the PR2 arm is a chain. On CentipedeSix this reproduces
//! NerveNet's `nB` / `nN,Rn` graph (17 nodes, 16 edges).

use super::model::{JointKind, Model};

/// A node index in a [`JointGraph`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct NodeId(pub u16);

impl NodeId {
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// What a node stands for; nodes of one type share their weights in the graph policies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum NodeType {
    Root,
    Joint,
}

impl NodeType {
    pub fn name(self) -> &'static str {
        match self {
            NodeType::Root => "root",
            NodeType::Joint => "joint",
        }
    }
}

/// One node of the graph.
#[derive(Clone, Debug)]
pub struct Node {
    pub name: String,
    pub ty: NodeType,
    /// The model joint (None for a fixed-base root).
    pub joint: Option<usize>,
    /// The actuator index, i.e. the action coordinate this node controls.
    pub actuator: Option<usize>,
    /// The parent node, None for the root.
    pub parent: Option<NodeId>,
}

/// The robot's joint graph: a tree rooted at node 0.
#[derive(Clone, Debug)]
pub struct JointGraph {
    nodes: Vec<Node>,
    /// Undirected edges as (parent, child).
    edges: Vec<(NodeId, NodeId)>,
}

impl JointGraph {
    /// Derives the graph of `model` by the rule in the module docs.
    pub fn from_model(model: &Model) -> Self {
        let root_joint = model.joints.iter().position(|j| j.kind == JointKind::Free);
        let root_name = root_joint.map_or("root".to_string(), |j| {
            model.bodies[model.joints[j].body].name.clone()
        });
        let mut nodes = vec![Node {
            name: root_name,
            ty: NodeType::Root,
            joint: root_joint,
            actuator: None,
            parent: None,
        }];
        // First actuated hinge node of each body, filled in document order.
        let mut first_of_body: Vec<Option<NodeId>> = vec![None; model.bodies.len()];
        for (j, joint) in model.joints.iter().enumerate() {
            let Some(actuator) = model.actuator_of(j) else {
                continue;
            };
            let id = NodeId(nodes.len() as u16);
            let parent = first_of_body[joint.body].or_else(|| {
                let mut b = model.bodies[joint.body].parent;
                while let Some(body) = b {
                    if let Some(n) = first_of_body[body] {
                        return Some(n);
                    }
                    b = model.bodies[body].parent;
                }
                None
            });
            nodes.push(Node {
                name: joint.name.clone(),
                ty: NodeType::Joint,
                joint: Some(j),
                actuator: Some(actuator),
                parent: Some(parent.unwrap_or(NodeId(0))),
            });
            if first_of_body[joint.body].is_none() {
                first_of_body[joint.body] = Some(id);
            }
        }
        let edges = nodes
            .iter()
            .enumerate()
            .filter_map(|(i, n)| n.parent.map(|p| (p, NodeId(i as u16))))
            .collect();
        JointGraph { nodes, edges }
    }

    pub fn num_nodes(&self) -> usize {
        self.nodes.len()
    }

    pub fn node(&self, id: NodeId) -> Option<&Node> {
        self.nodes.get(id.index())
    }

    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    /// Undirected edges as (parent, child), in child order.
    pub fn edges(&self) -> &[(NodeId, NodeId)] {
        &self.edges
    }

    /// Neighbours of `id` (parent first, then children in order).
    pub fn neighbours(&self, id: NodeId) -> Vec<NodeId> {
        let mut out: Vec<NodeId> = self.nodes[id.index()].parent.into_iter().collect();
        out.extend(self.edges.iter().filter(|e| e.0 == id).map(|e| e.1));
        out
    }
}
