//! Graph propagation: T rounds of messages from a per-type MLP on the sender's state, mean
//! aggregation over each receiver's neighbours, and a per-type GRU update.
//!
//! States are kept per node type as one row-major block `(n_nodes_of_type · B) × k`, node-major
//! (row `i·B + b` is sample b of the type's i-th node), so each layer runs as one matmul over all
//! samples and all nodes that share its weights.

use super::{Float, Gru, GruCache, Mlp, MlpCache, ParamLayout};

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

/// One round's message and GRU caches, per node type.
type StepCache<T> = (Vec<MlpCache<T>>, Vec<GruCache<T>>);

/// What the backward pass needs: per step, the message and GRU caches of each type.
#[derive(Clone, Debug)]
pub struct PropCache<T> {
    steps: Vec<StepCache<T>>,
    rows: usize,
}

impl Propagation {
    pub fn new(
        layout: &mut ParamLayout,
        name: &str,
        type_names: &[&str],
        k: usize,
        steps: usize,
    ) -> Self {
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

    /// Runs `steps` rounds from the states `h` (one block per type) of `rows` samples.
    pub fn forward<T: Float>(
        &self,
        p: &[T],
        g: &GraphShape,
        mut h: Vec<Vec<T>>,
        rows: usize,
    ) -> (Vec<Vec<T>>, PropCache<T>) {
        let k = self.k;
        let block = rows * k;
        let mut cache = PropCache {
            steps: Vec::with_capacity(self.steps),
            rows,
        };
        for _ in 0..self.steps {
            let msg: Vec<MlpCache<T>> = (0..g.n_types())
                .map(|t| self.msg[t].forward(p, h[t].clone(), g.n_per_type[t] * rows))
                .collect();
            let mut agg: Vec<Vec<T>> = (0..g.n_types())
                .map(|t| vec![T::ZERO; g.n_per_type[t] * block])
                .collect();
            let src: Vec<&[T]> = msg.iter().map(|c| c.output()).collect();
            mean_over_neighbours(g, block, &src, &mut agg, false);
            let mut grus = Vec::with_capacity(g.n_types());
            let mut next = Vec::with_capacity(g.n_types());
            for (t, (a, ht)) in agg.into_iter().zip(h).enumerate() {
                let (out, c) = self.gru[t].forward(p, a, ht, g.n_per_type[t] * rows);
                next.push(out);
                grus.push(c);
            }
            h = next;
            cache.steps.push((msg, grus));
        }
        (h, cache)
    }

    /// Backpropagates the gradient of the final states; returns that of the initial states.
    pub fn backward<T: Float>(
        &self,
        p: &[T],
        grad: &mut [T],
        g: &GraphShape,
        cache: &PropCache<T>,
        mut dh: Vec<Vec<T>>,
    ) -> Vec<Vec<T>> {
        let block = cache.rows * self.k;
        for (msg, grus) in cache.steps.iter().rev() {
            let mut dagg = Vec::with_capacity(g.n_types());
            let mut dprev = Vec::with_capacity(g.n_types());
            for t in 0..g.n_types() {
                let (dm, dh_t) = self.gru[t].backward(p, grad, &grus[t], &dh[t]);
                dagg.push(dm);
                dprev.push(dh_t);
            }
            let mut dmsg: Vec<Vec<T>> = (0..g.n_types())
                .map(|t| vec![T::ZERO; g.n_per_type[t] * block])
                .collect();
            let src: Vec<&[T]> = dagg.iter().map(Vec::as_slice).collect();
            mean_over_neighbours(g, block, &src, &mut dmsg, true);
            for t in 0..g.n_types() {
                let dx = self.msg[t]
                    .backward(p, grad, &msg[t], std::mem::take(&mut dmsg[t]), true)
                    .expect("asked for dx");
                for (a, b) in dprev[t].iter_mut().zip(dx) {
                    *a += b;
                }
            }
            dh = dprev;
        }
        dh
    }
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
            for (d, x) in dst[tt][i_t * block..(i_t + 1) * block].iter_mut().zip(s) {
                *d += *x * inv;
            }
        }
    }
}
