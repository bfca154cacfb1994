//! The finite-difference gradient check every layer and policy is tested with, in f64.

use ganglion_rng::Rng;

/// Central differences of `loss` at `samples` random coordinates of `x` against `grad`;
/// panics naming the first coordinate whose relative error exceeds 1e-5.
pub fn check_grad(
    name: &str,
    x: &mut [f64],
    grad: &[f64],
    loss: &mut dyn FnMut(&[f64]) -> f64,
    samples: usize,
    seed: u64,
) {
    let mut rng = Rng::new(seed);
    let h = 1e-5;
    for _ in 0..samples {
        let i = rng.below(x.len());
        let orig = x[i];
        x[i] = orig + h;
        let up = loss(x);
        x[i] = orig - h;
        let down = loss(x);
        x[i] = orig;
        let fd = (up - down) / (2.0 * h);
        // Relative error, with a floor so that tiny gradients are judged by their absolute error.
        let err = (fd - grad[i]).abs() / (fd.abs() + grad[i].abs()).max(1e-3);
        assert!(
            err < 1e-5,
            "{name}: coordinate {i}: finite difference {fd} vs backward {}",
            grad[i]
        );
    }
}
