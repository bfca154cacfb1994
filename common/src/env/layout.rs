//! The per-node observation layout: which slice of the flat observation each node owns.

use crate::robot::{JointGraph, NodeId, NodeType};

/// One node's slice of the flat observation.
#[derive(Clone, Debug)]
pub struct NodeSlice {
    pub node: NodeId,
    pub ty: NodeType,
    pub offset: usize,
    pub width: usize,
    /// Named parts of the slice, in order, with their widths.
    pub fields: Vec<(&'static str, usize)>,
}

/// The layout of a flat observation over a [`JointGraph`].
#[derive(Clone, Debug)]
pub struct ObsLayout {
    pub nodes: Vec<NodeSlice>,
    /// Total width of the flat observation.
    pub dim: usize,
    /// The observation is one flat vector in another simulator's order (all of it in the
    /// root's slice), not sliced per node: only `mlp` policies take it.
    pub flat: bool,
}

impl ObsLayout {
    /// Lays out nodes in graph order, each with the fields `fields_of(node)` gives.
    pub fn new(
        graph: &JointGraph,
        fields_of: impl Fn(NodeId) -> Vec<(&'static str, usize)>,
    ) -> Self {
        let mut offset = 0;
        let nodes = (0..graph.num_nodes())
            .map(|i| {
                let id = NodeId(i as u16);
                let fields = fields_of(id);
                let width = fields.iter().map(|f| f.1).sum();
                let s = NodeSlice {
                    node: id,
                    ty: graph.nodes()[i].ty,
                    offset,
                    width,
                    fields,
                };
                offset += width;
                s
            })
            .collect();
        ObsLayout {
            nodes,
            dim: offset,
            flat: false,
        }
    }

    /// A flat observation with `fields` in order, all in the root's slice (see `flat`).
    pub fn flat(graph: &JointGraph, fields: Vec<(&'static str, usize)>) -> Self {
        let mut layout = Self::new(graph, |id| {
            if id.index() == 0 {
                fields.clone()
            } else {
                vec![]
            }
        });
        layout.flat = true;
        layout
    }

    /// Coordinates that share normalisation statistics: for each node type and each position
    /// within its slices, that position in every node of the type. A shared encoder then sees
    /// every joint's observation on one scale.
    pub fn stat_groups(&self) -> Vec<Vec<usize>> {
        let mut types: Vec<NodeType> = self.nodes.iter().map(|n| n.ty).collect();
        types.sort();
        types.dedup();
        let mut groups = Vec::new();
        for ty in types {
            for o in 0..self.type_width(ty) {
                groups.push(
                    self.nodes
                        .iter()
                        .filter(|n| n.ty == ty && o < n.width)
                        .map(|n| n.offset + o)
                        .collect(),
                );
            }
        }
        groups
    }

    /// The padded width of node type `ty`: the widest slice of that type (0 if none).
    pub fn type_width(&self, ty: NodeType) -> usize {
        self.nodes
            .iter()
            .filter(|n| n.ty == ty)
            .map(|n| n.width)
            .max()
            .unwrap_or(0)
    }
}
