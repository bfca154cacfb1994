//! Adam over the whole flat buffer, and global gradient-norm clipping.

use super::simd;

/// Adam's state: one moment pair per parameter.
#[derive(Clone, Debug, PartialEq)]
pub struct Adam {
    pub m: Vec<f32>,
    pub v: Vec<f32>,
    /// Updates taken (for bias correction).
    pub t: u64,
    /// Denominator epsilon (default 1e-5, as CleanRL).
    pub eps: f32,
}

impl Adam {
    pub fn new(n: usize, eps: f32) -> Self {
        Adam {
            m: vec![0.0; n],
            v: vec![0.0; n],
            t: 0,
            eps,
        }
    }

    /// One step of size `lr` with β = (0.9, 0.999).
    pub fn step(&mut self, params: &mut [f32], grads: &[f32], lr: f32) {
        self.step_scaled(params, grads, None, lr);
    }

    /// [`Adam::step`] on the gradients times `scale` (the factor of `clip_grad_norm`, if it
    /// clips): the same values as clipping first, in one pass.
    pub fn step_scaled(&mut self, params: &mut [f32], grads: &[f32], scale: Option<f32>, lr: f32) {
        const B1: f32 = 0.9;
        const B2: f32 = 0.999;
        self.t += 1;
        let c1 = 1.0 - B1.powi(self.t as i32);
        let c2 = 1.0 - B2.powi(self.t as i32);
        let step = lr * c2.sqrt() / c1;
        let eps = self.eps * c2.sqrt();
        let moments = self.m.iter_mut().zip(self.v.iter_mut());
        simd::run(
            #[inline(always)]
            || {
                for ((p, g), (m, v)) in params.iter_mut().zip(grads).zip(moments) {
                    let g = match scale {
                        Some(s) => *g * s,
                        None => *g,
                    };
                    *m = B1 * *m + (1.0 - B1) * g;
                    *v = B2 * *v + (1.0 - B2) * g * g;
                    *p -= step * *m / (v.sqrt() + eps);
                }
            },
        )
    }
}

/// The global L2 norm of `grads`, in f64.
pub fn grad_norm(grads: &[f32]) -> f64 {
    grads
        .iter()
        .map(|g| (*g as f64) * (*g as f64))
        .sum::<f64>()
        .sqrt()
}

/// Scales `grads` so their global norm is at most `max_norm`; returns the norm before.
pub fn clip_grad_norm(grads: &mut [f32], max_norm: f64) -> f64 {
    let norm = grad_norm(grads);
    if let Some(s) = clip_scale(norm, max_norm) {
        grads.iter_mut().for_each(|g| *g *= s);
    }
    norm
}

/// The factor that brings a gradient of norm `norm` down to `max_norm`, or `None` when it is
/// within it (an infinite `max_norm` never clips).
pub fn clip_scale(norm: f64, max_norm: f64) -> Option<f32> {
    (norm > max_norm).then(|| (max_norm / (norm + 1e-6)) as f32)
}
