//! Matrix products too thin for faer: faer's setup costs 0.1–2.5 µs a call whatever the size,
//! which at k = 4 was most of the time of the propagation's products (224 × 4 × 8 took 2.5 µs
//! as `dy·Wᵀ` in `bench policy` on pr2, individual k = 4). These loops have no setup; each
//! output width up to [`MAX_FIXED`] gets its own copy with the width known at compile time, so
//! its accumulators stay in registers. The weight gradients `xᵀ·dy` stay on faer, which was
//! faster there than any loop tried.
//!
//! Every output element is summed in a fixed order that depends only on the shapes, so results
//! do not depend on how rows are batched into calls of the same shape.

use super::Float;
use super::simd;

/// The widest output and the longest sum a thin kernel takes.
pub(crate) const MAX_FIXED: usize = 16;

/// Whether a product with output rows of width `out` and sums of length `red` is thin.
pub(crate) fn thin(out: usize, red: usize) -> bool {
    out <= MAX_FIXED && red <= MAX_FIXED
}

/// `c (m×n) (+)= a (m×k) · b (k×n)` for [`thin`]`(n, k)`.
pub(crate) fn nn<T: Float>(c: &mut [T], a: &[T], b: &[T], m: usize, k: usize, n: usize, add: bool) {
    fixed_width(c, a, b, m, k, n, add);
}

/// `c (m×k) (+)= a (m×n) · bᵀ` with `b` (k×n), for [`thin`]`(k, n)`.
pub(crate) fn nt<T: Float>(c: &mut [T], a: &[T], b: &[T], m: usize, n: usize, k: usize, add: bool) {
    let mut bt = [T::ZERO; MAX_FIXED * MAX_FIXED];
    for p in 0..k {
        for j in 0..n {
            bt[j * k + p] = b[p * n + j];
        }
    }
    fixed_width(c, a, &bt[..n * k], m, n, k, add);
}

/// `c (m×n) (+)= a (m×k) · b (k×n)` for n, k ≤ [`MAX_FIXED`], with n fixed at compile time.
fn fixed_width<T: Float>(c: &mut [T], a: &[T], b: &[T], m: usize, k: usize, n: usize, add: bool) {
    macro_rules! widths {
        ($($w:literal)*) => {
            match n {
                $($w => simd::run(
                    #[inline(always)]
                    || rows_of_width::<T, $w>(c, a, b, m, k, add),
                ),)*
                _ => unreachable!("thin widths are at most {MAX_FIXED}"),
            }
        };
    }
    widths!(1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16)
}

#[inline(always)]
fn rows_of_width<T: Float, const N: usize>(
    c: &mut [T],
    a: &[T],
    b: &[T],
    m: usize,
    k: usize,
    add: bool,
) {
    for (ci, ai) in c.chunks_exact_mut(N).zip(a.chunks_exact(k)).take(m) {
        let mut acc = [T::ZERO; N];
        if add {
            acc.copy_from_slice(ci);
        }
        for (s, bp) in ai.iter().zip(b.chunks_exact(N)) {
            for j in 0..N {
                acc[j] += *s * bp[j];
            }
        }
        ci.copy_from_slice(&acc);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ganglion_rng::Rng;

    fn random(n: usize, rng: &mut Rng) -> Vec<f64> {
        (0..n).map(|_| rng.normal()).collect()
    }

    /// Each thin kernel against the textbook triple loop, with and without accumulation.
    #[test]
    fn thin_kernels_match_the_triple_loop() {
        let mut rng = Rng::new(11);
        for (m, k, n) in [(7, 4, 12), (3, 3, 1), (9, 16, 16), (6, 1, 5), (5, 12, 4)] {
            let a = random(m * k, &mut rng);
            let b = random(k * n, &mut rng);
            let c0 = random(m * n, &mut rng);
            for add in [false, true] {
                let base = |x: f64| if add { x } else { 0.0 };
                let mut c = c0.clone();
                nn(&mut c, &a, &b, m, k, n, add);
                let mut d = c0.clone();
                // b read as n×k: d = a·bᵀ.
                nt(&mut d, &a, &b, m, k, n, add);
                for i in 0..m {
                    for j in 0..n {
                        let want = base(c0[i * n + j])
                            + (0..k).map(|p| a[i * k + p] * b[p * n + j]).sum::<f64>();
                        assert!((c[i * n + j] - want).abs() < 1e-9, "nn {m}x{k}x{n}");
                        let want = base(c0[i * n + j])
                            + (0..k).map(|p| a[i * k + p] * b[j * k + p]).sum::<f64>();
                        assert!((d[i * n + j] - want).abs() < 1e-9, "nt {m}x{k}x{n}");
                    }
                }
            }
        }
    }
}
