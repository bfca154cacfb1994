//! The two graph policies' shared body: per-type encoders, propagation, and action heads.
//!
//! - nervenet: a one-layer tanh encoder per type, T = 4 propagation steps, and one output MLP
//!   (k → 64 → 64 → 1) shared by every actuated joint;
//! - individual: the per-type MLP F (3 layers, 64 hidden) gives f_u, the same propagation gives
//!   g_u, and each actuated joint u has its own linear map A_u (or its own k → 32 → 1 MLP).

use crate::env::ObsLayout;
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

pub struct GraphCache<T> {
    enc: Vec<MlpCache<T>>,
    prop: PropCache<T>,
    /// Final states per type.
    h: Vec<Vec<T>>,
    head: Vec<MlpCache<T>>,
    rows: usize,
}

/// Which encoder and head a graph policy uses.
#[derive(Clone, Copy, Debug)]
pub enum GraphVariant {
    NerveNet,
    Individual { mlp_head: bool },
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
            GraphVariant::Individual { mlp_head: false } => Head::PerJointLinear(
                actuated
                    .iter()
                    .map(|&(u, _)| {
                        Linear::new(
                            layout,
                            &format!("head.{}", graph.nodes()[u].name),
                            k,
                            1,
                            0.01,
                        )
                    })
                    .collect(),
            ),
            GraphVariant::Individual { mlp_head: true } => Head::PerJointMlp(
                actuated
                    .iter()
                    .map(|&(u, _)| {
                        Mlp::new(
                            layout,
                            &format!("head.{}", graph.nodes()[u].name),
                            &[k, 32, 1],
                            0.01,
                            false,
                        )
                    })
                    .collect(),
            ),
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

    /// Node `u`'s final-state block (rows × k) in the per-type states `h`.
    fn block<'a, T>(&self, h: &'a [Vec<T>], u: usize, rows: usize) -> &'a [T] {
        let (t, i) = (self.shape.node_type[u], self.shape.index_in_type[u]);
        &h[t][i * rows * self.k..(i + 1) * rows * self.k]
    }

    /// μ (rows × n_act) from normalised flat observations (rows × obs_dim).
    pub fn forward<T: Float>(&self, p: &[T], obs: &[T], rows: usize) -> (Vec<T>, GraphCache<T>) {
        let obs_dim = obs.len() / rows.max(1);
        let mut x: Vec<Vec<T>> = (0..TYPES.len())
            .map(|t| vec![T::ZERO; self.shape.n_per_type[t] * rows * self.type_width[t]])
            .collect();
        for (u, &(off, w)) in self.slices.iter().enumerate() {
            let (t, i) = (self.shape.node_type[u], self.shape.index_in_type[u]);
            let tw = self.type_width[t];
            for b in 0..rows {
                let dst = (i * rows + b) * tw;
                x[t][dst..dst + w].copy_from_slice(&obs[b * obs_dim + off..b * obs_dim + off + w]);
            }
        }
        let enc: Vec<MlpCache<T>> = x
            .into_iter()
            .enumerate()
            .map(|(t, xt)| self.encoders[t].forward(p, xt, self.shape.n_per_type[t] * rows))
            .collect();
        let h0 = enc.iter().map(|c| c.output().to_vec()).collect();
        let (h, prop) = self.prop.forward(p, &self.shape, h0, rows);
        let mut mu = vec![T::ZERO; rows * self.n_act];
        let head = self.head_forward(p, &h, rows, &mut mu);
        (
            mu,
            GraphCache {
                enc,
                prop,
                h,
                head,
                rows,
            },
        )
    }

    fn head_forward<T: Float>(
        &self,
        p: &[T],
        h: &[Vec<T>],
        rows: usize,
        mu: &mut [T],
    ) -> Vec<MlpCache<T>> {
        let n_act = self.n_act;
        match &self.head {
            Head::Shared(mlp) => {
                let x: Vec<T> = self
                    .actuated
                    .iter()
                    .flat_map(|&(u, _)| self.block(h, u, rows).iter().copied())
                    .collect();
                let c = mlp.forward(p, x, self.actuated.len() * rows);
                for (i, &(_, a)) in self.actuated.iter().enumerate() {
                    for b in 0..rows {
                        mu[b * n_act + a] = c.output()[i * rows + b];
                    }
                }
                vec![c]
            }
            Head::PerJointLinear(lins) => {
                for (lin, &(u, a)) in lins.iter().zip(&self.actuated) {
                    let y = lin.forward(p, self.block(h, u, rows), rows);
                    for b in 0..rows {
                        mu[b * n_act + a] = y[b];
                    }
                }
                vec![]
            }
            Head::PerJointMlp(mlps) => mlps
                .iter()
                .zip(&self.actuated)
                .map(|(mlp, &(u, a))| {
                    let c = mlp.forward(p, self.block(h, u, rows).to_vec(), rows);
                    for b in 0..rows {
                        mu[b * n_act + a] = c.output()[b];
                    }
                    c
                })
                .collect(),
        }
    }

    /// Accumulates parameter gradients for dμ (rows × n_act).
    pub fn backward<T: Float>(&self, p: &[T], g: &mut [T], c: &GraphCache<T>, dmu: &[T]) {
        let (rows, k, n_act) = (c.rows, self.k, self.n_act);
        let mut dh: Vec<Vec<T>> = c.h.iter().map(|x| vec![T::ZERO; x.len()]).collect();
        let add_block = |dh: &mut Vec<Vec<T>>, u: usize, d: &[T]| {
            let (t, i) = (self.shape.node_type[u], self.shape.index_in_type[u]);
            for (a, b) in dh[t][i * rows * k..(i + 1) * rows * k].iter_mut().zip(d) {
                *a += *b;
            }
        };
        let dcol = |a: usize| -> Vec<T> { (0..rows).map(|b| dmu[b * n_act + a]).collect() };
        match &self.head {
            Head::Shared(mlp) => {
                let dy: Vec<T> = self.actuated.iter().flat_map(|&(_, a)| dcol(a)).collect();
                let dx = mlp.backward(p, g, &c.head[0], dy, true).expect("dx");
                for (i, &(u, _)) in self.actuated.iter().enumerate() {
                    add_block(&mut dh, u, &dx[i * rows * k..(i + 1) * rows * k]);
                }
            }
            Head::PerJointLinear(lins) => {
                for (lin, &(u, a)) in lins.iter().zip(&self.actuated) {
                    let x = self.block(&c.h, u, rows);
                    let dx = lin.backward(p, g, x, &dcol(a), rows, true).expect("dx");
                    add_block(&mut dh, u, &dx);
                }
            }
            Head::PerJointMlp(mlps) => {
                for ((mlp, &(u, a)), hc) in mlps.iter().zip(&self.actuated).zip(&c.head) {
                    let dx = mlp.backward(p, g, hc, dcol(a), true).expect("dx");
                    add_block(&mut dh, u, &dx);
                }
            }
        }
        let dh0 = self.prop.backward(p, g, &self.shape, &c.prop, dh);
        for (t, d) in dh0.into_iter().enumerate() {
            self.encoders[t].backward(p, g, &c.enc[t], d, false);
        }
    }
}
