//! The diagonal Gaussian action distribution with a state-independent log-std.

use crate::nn::Float;

const HALF_LN_2PI: f64 = 0.918_938_533_204_672_7;

/// log π(a) for one row: Σ −½((a − μ)/σ)² − log σ − ½ log 2π.
pub fn log_prob<T: Float>(a: &[T], mu: &[T], log_std: &[T]) -> T {
    let mut s = T::ZERO;
    for i in 0..a.len() {
        let z = (a[i] - mu[i]) / log_std[i].exp();
        s += T::from_f64(-0.5) * z * z - log_std[i] - T::from_f64(HALF_LN_2PI);
    }
    s
}

/// Entropy of the distribution: Σ log σ + ½(1 + log 2π).
pub fn entropy<T: Float>(log_std: &[T]) -> T {
    let mut s = T::ZERO;
    for l in log_std {
        s += *l + T::from_f64(0.5 + HALF_LN_2PI);
    }
    s
}

/// ∂ log π / ∂μ and ∂ log π / ∂ log σ for one row, added into `dmu` and `dlog_std` scaled by `w`.
pub fn log_prob_backward<T: Float>(
    a: &[T],
    mu: &[T],
    log_std: &[T],
    w: T,
    dmu: &mut [T],
    dlog_std: &mut [T],
) {
    for i in 0..a.len() {
        let inv_var = (T::from_f64(-2.0) * log_std[i]).exp();
        let d = a[i] - mu[i];
        dmu[i] += w * d * inv_var;
        dlog_std[i] += w * (d * d * inv_var - T::ONE);
    }
}
