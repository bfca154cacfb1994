//! Graph propagation: T rounds of messages from a per-type MLP on the sender's state, mean
//! aggregation over each receiver's neighbours, and a per-type GRU update.
//!
//! States are kept per node type as one row-major block `(n_nodes_of_type · B) × k`, node-major
//! (row `i·B + b` is sample b of the type's i-th node), so each layer runs as one matmul over all
//! samples and all nodes that share its weights.

use super::ops::fit;
use super::{Float, Gru, GruCache, Mlp, MlpCache, ParamLayout, simd};

/// The graph's shape as the network sees it.
#[derive(Clone, Debug)]
pub struct GraphShape {
    /// Type index of each node.
    pub node_type: Vec<usize>,
    /// Index of each node within its type.
    pub index_in_type: Vec<usize>,
    /// Nodes per type.
    pub n_per_type: Vec<usize>,
    /// Undirected neighbours of each node.
    pub neighbours: Vec<Vec<usize>>,
}

impl GraphShape {
    pub fn n_types(&self) -> usize {
        self.n_per_type.len()
    }

    pub fn n_nodes(&self) -> usize {
        self.node_type.len()
    }
}

/// The propagation network: one message MLP (k → k → k, tanh) and one GRU per node type.
#[derive(Clone, Debug)]
pub struct Propagation {
    pub msg: Vec<Mlp>,
    pub gru: Vec<Gru>,
    pub steps: usize,
    pub k: usize,
}

/// One round, per node type: the message MLP's cache, the aggregated messages (the GRU's
/// input) and the GRU's cache.
#[derive(Clone, Debug, Default)]
struct StepCache<T> {
    msg: Vec<MlpCache<T>>,
    agg: Vec<Vec<T>>,
    gru: Vec<GruCache<T>>,
}

/// What the backward pass needs (every round's caches) and its scratch; the gradient of the
/// initial states ends in `dh`. Reused from minibatch to minibatch.
#[derive(Clone, Debug, Default)]
pub struct PropCache<T> {
    steps: Vec<StepCache<T>>,
    dh: Vec<Vec<T>>,
    dmsg: Vec<Vec<T>>,
    rows: usize,
}

impl<T> PropCache<T> {
    /// Final states of type `t` after the last forward.
    pub fn output(&self, t: usize) -> &[T] {
        self.steps.last().expect("at least one step").gru[t].output()
    }

    /// Gradient of type `t`'s initial states after the last backward.
    pub fn dh0(&self, t: usize) -> &[T] {
        &self.dh[t]
    }
}

/// The states entering round `s`: the initial ones, or the previous round's GRU outputs.
fn state<'a, T>(h0: &[&'a [T]], done: &'a [StepCache<T>], s: usize, t: usize) -> &'a [T] {
    if s == 0 {
        h0[t]
    } else {
        done[s - 1].gru[t].output()
    }
}

impl Propagation {
    /// `steps` ≥ 1 rounds of messages over the types `type_names`.
    pub fn new(
        layout: &mut ParamLayout,
        name: &str,
        type_names: &[&str],
        k: usize,
        steps: usize,
    ) -> Self {
        assert!(steps >= 1, "propagation needs at least one step");
        let msg = type_names
            .iter()
            .map(|t| {
                Mlp::new(
                    layout,
                    &format!("{name}.message.{t}"),
                    &[k, k, k],
                    std::f64::consts::SQRT_2,
                    true,
                )
            })
            .collect();
        let gru = type_names
            .iter()
            .map(|t| Gru::new(layout, &format!("{name}.gru.{t}"), k))
            .collect();
        Propagation { msg, gru, steps, k }
    }

    /// Runs `steps` rounds from the states `h0` (one block per type) of `rows` samples; the
    /// final states are `c.output(t)`.
    pub fn forward<T: Float>(
        &self,
        p: &[T],
        g: &GraphShape,
        h0: &[&[T]],
        rows: usize,
        c: &mut PropCache<T>,
    ) {
        let (n_types, block) = (g.n_types(), rows * self.k);
        c.rows = rows;
        c.steps.resize_with(self.steps, StepCache::default);
        for s in 0..self.steps {
            let (done, rest) = c.steps.split_at_mut(s);
            let st = &mut rest[0];
            st.msg.resize_with(n_types, MlpCache::default);
            st.agg.resize_with(n_types, Vec::new);
            st.gru.resize_with(n_types, GruCache::default);
            for t in 0..n_types {
                let x = state(h0, done, s, t);
                self.msg[t].forward(p, x, g.n_per_type[t] * rows, &mut st.msg[t]);
                fit(&mut st.agg[t], g.n_per_type[t] * block);
                st.agg[t].fill(T::ZERO);
            }
            let src: Vec<&[T]> = st.msg.iter().map(MlpCache::output).collect();
            mean_over_neighbours(g, block, &src, &mut st.agg, false);
            for t in 0..n_types {
                let x = state(h0, done, s, t);
                let n = g.n_per_type[t] * rows;
                self.gru[t].forward(p, &st.agg[t], x, n, &mut st.gru[t]);
            }
        }
    }

    /// Backpropagates the gradient `dh` of the final states of the last forward from `h0`;
    /// the gradient of the initial states is `c.dh0(t)`.
    pub fn backward<T: Float>(
        &self,
        p: &[T],
        grad: &mut [T],
        g: &GraphShape,
        h0: &[&[T]],
        c: &mut PropCache<T>,
        dh: &[&[T]],
    ) {
        let n_types = g.n_types();
        let PropCache {
            steps,
            dh: dcur,
            dmsg,
            rows,
        } = c;
        let block = *rows * self.k;
        dcur.resize_with(n_types, Vec::new);
        dmsg.resize_with(n_types, Vec::new);
        for t in 0..n_types {
            fit(&mut dcur[t], dh[t].len());
            dcur[t].copy_from_slice(dh[t]);
        }
        for s in (0..self.steps).rev() {
            let (done, rest) = steps.split_at_mut(s);
            let st = &mut rest[0];
            for t in 0..n_types {
                let x = state(h0, done, s, t);
                self.gru[t].backward(p, grad, &st.agg[t], x, &mut st.gru[t], &dcur[t]);
                fit(&mut dmsg[t], g.n_per_type[t] * block);
                dmsg[t].fill(T::ZERO);
            }
            let src: Vec<&[T]> = st.gru.iter().map(GruCache::dm).collect();
            mean_over_neighbours(g, block, &src, dmsg, true);
            for t in 0..n_types {
                let x = state(h0, done, s, t);
                let dx = self.msg[t]
                    .backward(p, grad, x, &mut st.msg[t], &dmsg[t], true)
                    .expect("asked for dx");
                sum_into(&mut dcur[t], st.gru[t].dh(), dx);
            }
        }
    }
}

/// `dst = a + b`, elementwise.
fn sum_into<T: Float>(dst: &mut [T], a: &[T], b: &[T]) {
    simd::run(
        #[inline(always)]
        || {
            for ((d, x), y) in dst.iter_mut().zip(a).zip(b) {
                *d = *x + *y;
            }
        },
    )
}

/// Mean aggregation over each receiver's neighbours, on per-type blocks of `block` values.
/// Forward: dst[v] += src[u] / deg(v) for every neighbour u of v. Transposed (backward):
/// dst[u] += src[v] / deg(v).
fn mean_over_neighbours<T: Float>(
    g: &GraphShape,
    block: usize,
    src: &[&[T]],
    dst: &mut [Vec<T>],
    transpose: bool,
) {
    for v in 0..g.n_nodes() {
        let nb = &g.neighbours[v];
        if nb.is_empty() {
            continue;
        }
        let inv = T::from_f64(1.0 / nb.len() as f64);
        for &u in nb {
            let (from, to) = if transpose { (v, u) } else { (u, v) };
            let (tf, i_f) = (g.node_type[from], g.index_in_type[from]);
            let (tt, i_t) = (g.node_type[to], g.index_in_type[to]);
            let s = &src[tf][i_f * block..(i_f + 1) * block];
            let d = &mut dst[tt][i_t * block..(i_t + 1) * block];
            simd::run(
                #[inline(always)]
                || {
                    for (d, x) in d.iter_mut().zip(s) {
                        *d += *x * inv;
                    }
                },
            );
        }
    }
}
