//! Flat parameters, layers with hand-written backward passes on faer, Adam.
//!
//! Every model keeps all its parameters in one flat buffer described by a [`ParamLayout`];
//! layers are offsets into it and gradients go into a buffer of the same shape. Everything is
//! generic over [`Float`] so that the gradient checks run in f64. Architecture invariant: `nn`
//! knows nothing about robots and does no I/O.

mod adam;
mod float;
mod graph;
mod gru;
mod kernels;
mod linear;
mod ops;
mod params;
mod simd;

pub use ops::fit;
pub use ops::{gemm, matmul_flops};

pub use adam::{Adam, clip_grad_norm, clip_scale, grad_norm};
pub use float::Float;
pub use graph::{GraphShape, PropCache, Propagation};
pub use gru::{Gru, GruCache};
pub use linear::{Linear, Mlp, MlpCache};
pub use params::{Init, ParamEntry, ParamLayout};

pub mod gradcheck;

#[cfg(test)]
mod tests;
