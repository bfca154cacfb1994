//! The two graph policies' shared body: per-type encoders, propagation, and action heads.
//!
//! - nervenet: a one-layer tanh encoder per type, T = 4 propagation steps, and one output MLP
//!   (k → 64 → 64 → 1) shared by every actuated joint;
//! - individual: the per-type MLP F (3 layers, 64 hidden) gives f_u, the same propagation gives
//!   g_u, and each actuated joint u has its own linear map A_u (or its own k → 32 → 1 MLP).

use crate::env::ObsLayout;
use crate::nn::fit;
use crate::nn::{Float, GraphShape, Linear, Mlp, MlpCache, ParamLayout, PropCache, Propagation};
use crate::robot::{JointGraph, NodeType};

const TYPES: [NodeType; 2] = [NodeType::Root, NodeType::Joint];

/// How each actuated joint's mean is read off its final state.
#[derive(Clone, Debug)]
pub enum Head {
    /// One MLP shared by all actuated joints (NerveNet's `unified` output).
    Shared(Mlp),
    /// One linear map A_u per actuated joint (the paper's method).
    PerJointLinear(Vec<Linear>),
    /// One small MLP per actuated joint (`--head mlp`).
    PerJointMlp(Vec<Mlp>),
}

#[derive(Clone, Debug)]
pub struct GraphNet {
    shape: GraphShape,
    /// Padded input width per type.
    type_width: Vec<usize>,
    /// (offset, width) of each node's slice in the flat observation.
    slices: Vec<(usize, usize)>,
    encoders: Vec<Mlp>,
    prop: Propagation,
    head: Head,
    /// Actuated nodes and the action coordinate each controls.
    actuated: Vec<(usize, usize)>,
    k: usize,
    n_act: usize,
}

/// What the backward pass needs and its scratch; reused from minibatch to minibatch.
#[derive(Clone, Debug, Default)]
pub struct GraphCache<T> {
    /// Per type: the zero-padded node observations, (nodes · rows) × type width.
    x: Vec<Vec<T>>,
    enc: Vec<MlpCache<T>>,
    prop: PropCache<T>,
    /// The shared head's input: the actuated nodes' final states, node-major.
    head_x: Vec<T>,
    /// The shared head's cache, or one per joint (MLP heads), or the linear heads' outputs.
    head: Vec<MlpCache<T>>,
    lin_y: Vec<T>,
    /// Gradients of the final states per type, and of one head's output column.
    dh: Vec<Vec<T>>,
    dcol: Vec<T>,
    dx: Vec<T>,
    rows: usize,
}

/// Which encoder and head a graph policy uses.
#[derive(Clone, Copy, Debug)]
pub enum GraphVariant {
    NerveNet,
    /// `per_type`: one head per node type, shared by its joints (`--head-sharing per-type`).
    Individual {
        mlp_head: bool,
        per_type: bool,
    },
}

/// One head per actuated joint (`head.<joint>`), or with `per_type` one per node type
/// (`head.<type>`) that the type's joints share. A shared head is one set of offsets into the
/// parameters, so each joint's backward pass adds its gradient into the same place.
fn heads<H: Clone>(
    graph: &JointGraph,
    actuated: &[(usize, usize)],
    per_type: bool,
    mut make: impl FnMut(&str) -> H,
) -> Vec<H> {
    let mut by_type: Vec<(NodeType, H)> = Vec::new();
    actuated
        .iter()
        .map(|&(u, _)| {
            let node = &graph.nodes()[u];
            if !per_type {
                return make(&format!("head.{}", node.name));
            }
            if let Some((_, h)) = by_type.iter().find(|(t, _)| *t == node.ty) {
                return h.clone();
            }
            let h = make(&format!("head.{}", node.ty.name()));
            by_type.push((node.ty, h.clone()));
            h
        })
        .collect()
}

impl GraphNet {
    pub fn new(
        layout: &mut ParamLayout,
        graph: &JointGraph,
        obs: &ObsLayout,
        k: usize,
        variant: GraphVariant,
    ) -> Self {
        let n = graph.num_nodes();
        let type_of = |ty: NodeType| TYPES.iter().position(|t| *t == ty).expect("known type");
        let node_type: Vec<usize> = graph.nodes().iter().map(|nd| type_of(nd.ty)).collect();
        let mut n_per_type = vec![0; TYPES.len()];
        let index_in_type = node_type
            .iter()
            .map(|&t| {
                n_per_type[t] += 1;
                n_per_type[t] - 1
            })
            .collect();
        let neighbours = (0..n)
            .map(|i| {
                graph
                    .neighbours(crate::robot::NodeId(i as u16))
                    .iter()
                    .map(|x| x.index())
                    .collect()
            })
            .collect();
        let shape = GraphShape {
            node_type,
            index_in_type,
            n_per_type,
            neighbours,
        };
        let type_width: Vec<usize> = TYPES.iter().map(|t| obs.type_width(*t)).collect();
        let root2 = std::f64::consts::SQRT_2;
        let encoders = TYPES
            .iter()
            .zip(&type_width)
            .map(|(t, &w)| {
                let name = format!("encoder.{}", t.name());
                match variant {
                    GraphVariant::NerveNet => Mlp::new(layout, &name, &[w, k], root2, true),
                    GraphVariant::Individual { .. } => {
                        Mlp::new(layout, &name, &[w, 64, 64, k], root2, true)
                    }
                }
            })
            .collect();
        let names: Vec<&str> = TYPES.iter().map(|t| t.name()).collect();
        let prop = Propagation::new(layout, "propagation", &names, k, 4);
        let actuated: Vec<(usize, usize)> = graph
            .nodes()
            .iter()
            .enumerate()
            .filter_map(|(i, nd)| nd.actuator.map(|a| (i, a)))
            .collect();
        let head = match variant {
            GraphVariant::NerveNet => Head::Shared(Mlp::new(
                layout,
                "head.shared",
                &[k, 64, 64, 1],
                0.01,
                false,
            )),
            GraphVariant::Individual {
                mlp_head: false,
                per_type,
            } => Head::PerJointLinear(heads(graph, &actuated, per_type, |name| {
                Linear::new(layout, name, k, 1, 0.01)
            })),
            GraphVariant::Individual {
                mlp_head: true,
                per_type,
            } => Head::PerJointMlp(heads(graph, &actuated, per_type, |name| {
                Mlp::new(layout, name, &[k, 32, 1], 0.01, false)
            })),
        };
        GraphNet {
            shape,
            type_width,
            slices: obs.nodes.iter().map(|s| (s.offset, s.width)).collect(),
            encoders,
            prop,
            head,
            n_act: actuated.len(),
            actuated,
            k,
        }
    }

    /// μ (rows × n_act, into `mu`) from normalised flat observations (rows × obs_dim).
    pub fn forward<T: Float>(
        &self,
        p: &[T],
        obs: &[T],
        rows: usize,
        c: &mut GraphCache<T>,
        mu: &mut Vec<T>,
    ) {
        let obs_dim = obs.len() / rows.max(1);
        let n_types = TYPES.len();
        c.rows = rows;
        c.x.resize_with(n_types, Vec::new);
        c.enc.resize_with(n_types, MlpCache::default);
        for t in 0..n_types {
            fit(
                &mut c.x[t],
                self.shape.n_per_type[t] * rows * self.type_width[t],
            );
        }
        // Padding columns stay zero: `fit` zeroes a buffer whenever its shape changes.
        for (u, &(off, w)) in self.slices.iter().enumerate() {
            let (t, i) = (self.shape.node_type[u], self.shape.index_in_type[u]);
            let tw = self.type_width[t];
            let dst = c.x[t][i * rows * tw..(i + 1) * rows * tw].chunks_exact_mut(tw);
            for (d, o) in dst.zip(obs.chunks_exact(obs_dim)) {
                d[..w].copy_from_slice(&o[off..off + w]);
            }
        }
        for t in 0..n_types {
            let n = self.shape.n_per_type[t] * rows;
            self.encoders[t].forward(p, &c.x[t], n, &mut c.enc[t]);
        }
        let h0: Vec<&[T]> = c.enc.iter().map(MlpCache::output).collect();
        self.prop.forward(p, &self.shape, &h0, rows, &mut c.prop);
        fit(mu, rows * self.n_act);
        self.head_forward(p, rows, c, mu);
    }

    /// Node `u`'s final states (rows × k).
    fn final_block<'a, T>(&self, prop: &'a PropCache<T>, u: usize, rows: usize) -> &'a [T] {
        let b = prop.output(self.shape.node_type[u]);
        let i = self.shape.index_in_type[u];
        &b[i * rows * self.k..(i + 1) * rows * self.k]
    }

    fn head_forward<T: Float>(&self, p: &[T], rows: usize, c: &mut GraphCache<T>, mu: &mut [T]) {
        let n_act = self.n_act;
        let scatter = |mu: &mut [T], a: usize, col: &[T]| {
            for (row, v) in mu.chunks_exact_mut(n_act).zip(col) {
                row[a] = *v;
            }
        };
        match &self.head {
            Head::Shared(mlp) => {
                c.head_x.clear();
                for &(u, _) in &self.actuated {
                    c.head_x
                        .extend_from_slice(self.final_block(&c.prop, u, rows));
                }
                c.head.resize_with(1, MlpCache::default);
                mlp.forward(p, &c.head_x, self.actuated.len() * rows, &mut c.head[0]);
                let out = c.head[0].output();
                for (i, &(_, a)) in self.actuated.iter().enumerate() {
                    scatter(mu, a, &out[i * rows..(i + 1) * rows]);
                }
            }
            Head::PerJointLinear(lins) => {
                for (lin, &(u, a)) in lins.iter().zip(&self.actuated) {
                    lin.forward(p, self.final_block(&c.prop, u, rows), rows, &mut c.lin_y);
                    scatter(mu, a, &c.lin_y);
                }
            }
            Head::PerJointMlp(mlps) => {
                c.head.resize_with(mlps.len(), MlpCache::default);
                for ((mlp, &(u, a)), hc) in mlps.iter().zip(&self.actuated).zip(&mut c.head) {
                    mlp.forward(p, self.final_block(&c.prop, u, rows), rows, hc);
                    scatter(mu, a, hc.output());
                }
            }
        }
    }

    /// Accumulates parameter gradients for dμ (rows × n_act) after a forward into `c`.
    pub fn backward<T: Float>(&self, p: &[T], g: &mut [T], c: &mut GraphCache<T>, dmu: &[T]) {
        let (rows, n_act) = (c.rows, self.n_act);
        let n_types = TYPES.len();
        c.dh.resize_with(n_types, Vec::new);
        for t in 0..n_types {
            fit(&mut c.dh[t], c.prop.output(t).len());
            c.dh[t].fill(T::ZERO);
        }
        let GraphCache {
            prop,
            head_x,
            head,
            dh,
            dcol,
            ..
        } = c;
        let block_of = |t_i: (usize, usize)| t_i.1 * rows * self.k..(t_i.1 + 1) * rows * self.k;
        let node = |u: usize| (self.shape.node_type[u], self.shape.index_in_type[u]);
        let add_block = |dh: &mut [Vec<T>], u: usize, d: &[T]| {
            let (t, i) = node(u);
            for (a, b) in dh[t][block_of((t, i))].iter_mut().zip(d) {
                *a += *b;
            }
        };
        let gather_col = |dcol: &mut Vec<T>, a: usize| {
            dcol.clear();
            dcol.extend(dmu.chunks_exact(n_act).map(|row| row[a]));
        };
        match &self.head {
            Head::Shared(mlp) => {
                dcol.clear();
                for &(_, a) in &self.actuated {
                    dcol.extend(dmu.chunks_exact(n_act).map(|row| row[a]));
                }
                let dx = mlp.backward(p, g, head_x, &mut head[0], dcol, true);
                let dx = dx.expect("dx");
                let bk = rows * self.k;
                for (i, &(u, _)) in self.actuated.iter().enumerate() {
                    add_block(dh, u, &dx[i * bk..(i + 1) * bk]);
                }
            }
            Head::PerJointLinear(lins) => {
                for (lin, &(u, a)) in lins.iter().zip(&self.actuated) {
                    gather_col(dcol, a);
                    let (t, _) = node(u);
                    let x = &prop.output(t)[block_of(node(u))];
                    lin.backward(p, g, x, dcol, rows, Some(&mut c.dx));
                    add_block(dh, u, &c.dx);
                }
            }
            Head::PerJointMlp(mlps) => {
                for ((mlp, &(u, a)), hc) in mlps.iter().zip(&self.actuated).zip(head.iter_mut()) {
                    gather_col(dcol, a);
                    let (t, _) = node(u);
                    let x = &prop.output(t)[block_of(node(u))];
                    let dx = mlp.backward(p, g, x, hc, dcol, true).expect("dx");
                    add_block(dh, u, dx);
                }
            }
        }
        let dh_final: Vec<&[T]> = dh.iter().map(Vec::as_slice).collect();
        {
            let h0: Vec<&[T]> = c.enc.iter().map(MlpCache::output).collect();
            self.prop.backward(p, g, &self.shape, &h0, prop, &dh_final);
        }
        for t in 0..n_types {
            self.encoders[t].backward(p, g, &c.x[t], &mut c.enc[t], prop.dh0(t), false);
        }
    }
}
