//! The joint graph and per-node observation slices as plain Python data, what a PyTorch
//! Geometric user needs to build a graph policy.

use ganglion_common::env::Env;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

pub fn graph_dict<'py>(py: Python<'py>, env: &dyn Env) -> PyResult<Bound<'py, PyDict>> {
    let g = env.graph();
    let layout = env.layout();
    let nodes = PyList::empty(py);
    for (node, slice) in g.nodes().iter().zip(&layout.nodes) {
        let d = PyDict::new(py);
        d.set_item("name", &node.name)?;
        d.set_item("type", node.ty.name())?;
        d.set_item("actuator", node.actuator)?;
        d.set_item("joint", node.joint)?;
        d.set_item("parent", node.parent.map(|p| p.index()))?;
        d.set_item("obs_slice", (slice.offset, slice.offset + slice.width))?;
        d.set_item("obs_fields", slice.fields.clone())?;
        nodes.append(d)?;
    }
    let edges: Vec<(usize, usize)> = g
        .edges()
        .iter()
        .map(|(a, b)| (a.index(), b.index()))
        .collect();
    let mut types: Vec<&str> = Vec::new();
    for n in g.nodes() {
        if !types.contains(&n.ty.name()) {
            types.push(n.ty.name());
        }
    }
    let out = PyDict::new(py);
    out.set_item("nodes", nodes)?;
    out.set_item("edges", edges)?;
    out.set_item("node_types", types)?;
    out.set_item("obs_dim", layout.dim)?;
    out.set_item("action_dim", env.action_dim())?;
    Ok(out)
}
