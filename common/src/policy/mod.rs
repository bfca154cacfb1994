//! Policies: mlp, nervenet and individual, each with a Gaussian head and a value MLP.
//!
//! A [`Policy`] is a pure function of its flat parameters: it holds only the layout. The same
//! object serves the actor (batched sampling, deterministic mean) and the learner (forward with
//! caches, backward). Observations given to it are already normalised.

mod gaussian;
mod graphnet;

pub use gaussian::{entropy, log_prob, log_prob_backward};
pub use graphnet::{GraphCache, GraphNet, GraphVariant, Head};

use crate::env::ObsLayout;
use crate::nn::{Float, Init, Mlp, MlpCache, ParamLayout};
use crate::rng::Rng;
use crate::robot::JointGraph;

crate::named_enum! {
    /// Which policy architecture.
    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    pub enum PolicyKind("policy") {
        Mlp = "mlp",
        NerveNet = "nervenet",
        Individual = "individual",
    }
}

crate::named_enum! {
    /// The per-joint head of the `individual` policy.
    #[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
    pub enum HeadKind("head") {
        /// One linear map A_u per joint (the paper's method).
        #[default]
        Linear = "linear",
        /// One k → 32 → 1 tanh MLP per joint.
        Mlp = "mlp",
    }
}

crate::named_enum! {
    /// Which joints share one head of the `individual` policy (`--head-sharing`).
    #[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
    pub enum HeadSharing("head sharing") {
        /// One head per actuated joint, A_u (the paper's method).
        #[default]
        PerJoint = "per-joint",
        /// One head per node type, shared by the joints of that type: the policy then has no
        /// per-joint tensor and runs on robots with other joint counts (`eval --robot`).
        PerType = "per-type",
    }
}

/// Everything that fixes a policy's architecture.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PolicySpec {
    pub kind: PolicyKind,
    /// Feature dimension k (`--feature-dim`).
    pub k: usize,
    /// Only meaningful for `individual`.
    pub head: HeadKind,
    /// Only meaningful for `individual`.
    pub sharing: HeadSharing,
}

impl PolicySpec {
    /// `kind` with feature dimension `k`, and `individual`'s heads at their defaults: linear
    /// and per joint (the paper's method).
    pub fn of(kind: PolicyKind, k: usize) -> Self {
        PolicySpec {
            kind,
            k,
            head: HeadKind::Linear,
            sharing: HeadSharing::PerJoint,
        }
    }
}

/// Exact parameter counts by component.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ParamCounts {
    pub total: usize,
    pub policy_total: usize,
    pub encoder: usize,
    pub propagation: usize,
    pub heads: usize,
    pub log_std: usize,
    pub value: usize,
}

#[derive(Clone, Debug)]
enum Body {
    Mlp(Mlp),
    Graph(Box<GraphNet>),
}

/// A policy and its value function over one flat parameter buffer.
#[derive(Clone, Debug)]
pub struct Policy {
    pub spec: PolicySpec,
    pub layout: ParamLayout,
    body: Body,
    value: Mlp,
    log_std: usize,
    pub obs_dim: usize,
    pub n_act: usize,
}

/// A training forward pass: means, values and what backward needs. One `Forward` (from
/// [`Policy::new_forward`]) serves minibatch after minibatch without allocating.
pub struct Forward<T> {
    pub mu: Vec<T>,
    pub value: Vec<T>,
    body: BodyCache<T>,
    vcache: MlpCache<T>,
}

enum BodyCache<T> {
    Mlp(MlpCache<T>),
    Graph(Box<GraphCache<T>>),
}

/// Inference runs in chunks of this many rows (the last one zero-padded), so every matmul has
/// the same shape whatever the batch: then a row's result is bitwise independent of how the
/// rows were batched. faer picks its kernel by shape, so this is what makes the guarantee hold.
pub const INFER_ROWS: usize = 8;

impl Policy {
    /// The policy `spec` on `env`'s graph, observation layout and actions.
    pub fn for_env(spec: PolicySpec, env: &dyn crate::env::Env) -> Result<Self, String> {
        Policy::new(spec, env.graph(), env.layout(), env.action_dim())
    }

    pub fn new(
        spec: PolicySpec,
        graph: &JointGraph,
        obs: &ObsLayout,
        n_act: usize,
    ) -> Result<Self, String> {
        if spec.k == 0 {
            return Err("feature dimension must be at least 1".into());
        }
        if obs.flat && spec.kind != PolicyKind::Mlp {
            return Err(format!(
                "{} needs an observation sliced per node; this set is flat (another simulator's order), so it serves --policy mlp only",
                spec.kind
            ));
        }
        if spec.sharing == HeadSharing::PerType && spec.kind != PolicyKind::Individual {
            return Err(format!(
                "--head-sharing per-type is for individual; {} has no per-joint heads",
                spec.kind
            ));
        }
        let mut layout = ParamLayout::default();
        let obs_dim = obs.dim;
        let body = match spec.kind {
            PolicyKind::Mlp => Body::Mlp(Mlp::new(
                &mut layout,
                "encoder",
                &[obs_dim, spec.k, spec.k, n_act],
                0.01,
                false,
            )),
            PolicyKind::NerveNet | PolicyKind::Individual => {
                let variant = match spec.kind {
                    PolicyKind::NerveNet => GraphVariant::NerveNet,
                    _ => GraphVariant::Individual {
                        mlp_head: spec.head == HeadKind::Mlp,
                        per_type: spec.sharing == HeadSharing::PerType,
                    },
                };
                Body::Graph(Box::new(GraphNet::new(
                    &mut layout,
                    graph,
                    obs,
                    spec.k,
                    variant,
                )))
            }
        };
        let log_std = layout.add("log_std", &[n_act], Init::Const(0.0));
        let value = Mlp::new(&mut layout, "value", &[obs_dim, 64, 64, 1], 1.0, false);
        Ok(Policy {
            spec,
            layout,
            body,
            value,
            log_std,
            obs_dim,
            n_act,
        })
    }

    pub fn num_params(&self) -> usize {
        self.layout.len()
    }

    /// Fresh parameters from `seed` (orthogonal weights, zero biases, log-std 0).
    pub fn init_params(&self, seed: u64) -> Vec<f32> {
        self.layout.init(&mut Rng::new(seed))
    }

    pub fn counts(&self) -> ParamCounts {
        let c = |p: &str| self.layout.count_prefix(p);
        let mut counts = ParamCounts {
            total: self.layout.len(),
            policy_total: self.layout.len() - c("value."),
            encoder: c("encoder."),
            propagation: c("propagation."),
            heads: c("head."),
            log_std: c("log_std"),
            value: c("value."),
        };
        if let Body::Mlp(m) = &self.body {
            // The MLP policy's last layer is its action head.
            let last = m.layers.last().expect("layers");
            let head = last.n_in * last.n_out + last.n_out;
            counts.encoder -= head;
            counts.heads = head;
        }
        counts
    }

    pub fn log_std<'a, T>(&self, p: &'a [T]) -> &'a [T] {
        &p[self.log_std..self.log_std + self.n_act]
    }

    pub fn log_std_offset(&self) -> usize {
        self.log_std
    }

    /// An empty forward pass to run [`Policy::forward_into`] into.
    pub fn new_forward<T: Float>(&self) -> Forward<T> {
        Forward {
            mu: Vec::new(),
            value: Vec::new(),
            body: self.new_body_cache(),
            vcache: MlpCache::default(),
        }
    }

    fn new_body_cache<T: Float>(&self) -> BodyCache<T> {
        match &self.body {
            Body::Mlp(_) => BodyCache::Mlp(MlpCache::default()),
            Body::Graph(_) => BodyCache::Graph(Box::default()),
        }
    }

    /// Training forward over `rows` normalised observations.
    pub fn forward<T: Float>(&self, p: &[T], obs: &[T], rows: usize) -> Forward<T> {
        let mut f = self.new_forward();
        self.forward_into(p, obs, rows, &mut f);
        f
    }

    /// [`Policy::forward`] into the buffers of an earlier forward pass.
    pub fn forward_into<T: Float>(&self, p: &[T], obs: &[T], rows: usize, f: &mut Forward<T>) {
        self.body_forward(p, obs, rows, &mut f.body, &mut f.mu);
        self.value.forward(p, obs, rows, &mut f.vcache);
        f.value.clear();
        f.value.extend_from_slice(f.vcache.output());
    }

    fn body_forward<T: Float>(
        &self,
        p: &[T],
        obs: &[T],
        rows: usize,
        cache: &mut BodyCache<T>,
        mu: &mut Vec<T>,
    ) {
        match (&self.body, cache) {
            (Body::Mlp(m), BodyCache::Mlp(c)) => {
                m.forward(p, obs, rows, c);
                mu.clear();
                mu.extend_from_slice(c.output());
            }
            (Body::Graph(g), BodyCache::Graph(c)) => g.forward(p, obs, rows, c, mu),
            _ => unreachable!("cache from another body"),
        }
    }

    /// Accumulates into `g` the gradients for dμ (rows × n_act) and dV (rows), after a
    /// forward of `obs` into `f`. The log-std gradient is the caller's, since it does not flow
    /// through the body.
    pub fn backward<T: Float>(
        &self,
        p: &[T],
        g: &mut [T],
        f: &mut Forward<T>,
        obs: &[T],
        dmu: &[T],
        dvalue: &[T],
    ) {
        match (&self.body, &mut f.body) {
            (Body::Mlp(m), BodyCache::Mlp(c)) => {
                m.backward(p, g, obs, c, dmu, false);
            }
            (Body::Graph(net), BodyCache::Graph(c)) => net.backward(p, g, c, dmu),
            _ => unreachable!("cache from another body"),
        }
        self.value.backward(p, g, obs, &mut f.vcache, dvalue, false);
    }

    /// Values of `rows` normalised observations (learner side; not batch-invariant).
    pub fn values(&self, p: &[f32], obs: &[f32], rows: usize) -> Vec<f32> {
        let mut c = MlpCache::default();
        self.value.forward(p, obs, rows, &mut c);
        c.output().to_vec()
    }

    /// The deterministic mean action, bitwise independent of how rows are batched.
    pub fn mean(&self, p: &[f32], obs: &[f32], rows: usize) -> Vec<f32> {
        let mut out = Vec::with_capacity(rows * self.n_act);
        let mut chunk = vec![0.0f32; INFER_ROWS * self.obs_dim];
        let mut cache = self.new_body_cache();
        let mut mu = Vec::new();
        for start in (0..rows).step_by(INFER_ROWS) {
            let n = INFER_ROWS.min(rows - start);
            chunk.fill(0.0);
            chunk[..n * self.obs_dim]
                .copy_from_slice(&obs[start * self.obs_dim..(start + n) * self.obs_dim]);
            self.body_forward(p, &chunk, INFER_ROWS, &mut cache, &mut mu);
            out.extend_from_slice(&mu[..n * self.n_act]);
        }
        out
    }

    /// Samples one action per row, row `i` drawing from `rngs[i]`; returns (actions, log π).
    /// Actions are unclipped; the env clips them.
    pub fn sample(
        &self,
        p: &[f32],
        obs: &[f32],
        rows: usize,
        rngs: &mut [Rng],
    ) -> (Vec<f32>, Vec<f32>) {
        let mu = self.mean(p, obs, rows);
        let ls = self.log_std(p);
        let mut actions = mu.clone();
        let mut logp = Vec::with_capacity(rows);
        for (b, rng) in rngs.iter_mut().enumerate().take(rows) {
            let row = &mut actions[b * self.n_act..(b + 1) * self.n_act];
            for (i, a) in row.iter_mut().enumerate() {
                *a += ls[i].exp() * rng.normal() as f32;
            }
            logp.push(log_prob(row, &mu[b * self.n_act..(b + 1) * self.n_act], ls));
        }
        (actions, logp)
    }
}

#[cfg(test)]
mod tests;
