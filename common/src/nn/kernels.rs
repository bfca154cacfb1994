//! Matrix products too thin for faer: faer's setup costs 0.2–2.5 µs a call whatever the size,
//! which at k = 4 was most of the time of a matmul of 224 × 4 × 12 (measured in `bench policy`
//! on pr2, individual k = 4). These loops have no setup; each output width up to
//! [`MAX_FIXED`] gets its own copy with the width known at compile time, so its accumulators
//! stay in registers.
//!
//! Every output element is summed in a fixed order that depends only on the shapes, so results
//! do not depend on how rows are batched into calls of the same shape.

use super::Float;
use super::simd;

/// The widest output (and, for [`fixed_width`], reduction) a thin kernel takes.
pub(crate) const MAX_FIXED: usize = 16;

/// The longest sum into an output of width ≤ 4 that a thin kernel takes.
const MAX_LONG: usize = 256;

/// Scratch for a transposed operand: `MAX_FIXED`² or 4 × `MAX_LONG` values at most.
const SCRATCH: usize = 4 * MAX_LONG;

/// Which thin kernel computes a product, if any; `out` is the width of each output row,
/// `red` the length of each sum, `long` the other dimension of the weight-like operand.
pub(crate) fn thin(out: usize, red: usize) -> bool {
    (out <= MAX_FIXED && red <= MAX_FIXED) || (out <= 4 && red <= MAX_LONG)
}

/// `c (m×n) (+)= a (m×k) · b (k×n)` for a thin shape ([`thin`]`(n, k)`).
pub(crate) fn nn<T: Float>(c: &mut [T], a: &[T], b: &[T], m: usize, k: usize, n: usize, add: bool) {
    if n <= MAX_FIXED && k <= MAX_FIXED {
        fixed_width(c, a, b, m, k, n, add);
    } else {
        // A long sum into a narrow output: dot products of rows of a with columns of b.
        let mut bt = [T::ZERO; SCRATCH];
        transpose(b, k, n, &mut bt);
        dots(c, a, &bt[..n * k], m, k, n, add);
    }
}

/// `c (m×k) (+)= a (m×n) · bᵀ` with `b` (k×n), for [`thin`]`(k, n)`.
pub(crate) fn nt<T: Float>(c: &mut [T], a: &[T], b: &[T], m: usize, n: usize, k: usize, add: bool) {
    if k <= MAX_FIXED && n <= MAX_FIXED {
        let mut bt = [T::ZERO; MAX_FIXED * MAX_FIXED];
        transpose(b, k, n, &mut bt);
        fixed_width(c, a, &bt[..n * k], m, n, k, add);
    } else {
        // The rows of b are the columns of bᵀ, so these are dot products as they stand.
        dots(c, a, b, m, n, k, add);
    }
}

/// `c (k×n) (+)= aᵀ · b` with `a` (m×k) and `b` (m×n), for [`thin`]`(n, k)` or
/// [`thin`]`(k, n)`: sums over the m rows in row order.
pub(crate) fn tn<T: Float>(c: &mut [T], a: &[T], b: &[T], m: usize, k: usize, n: usize, add: bool) {
    if !add {
        c.fill(T::ZERO);
    }
    if k <= n {
        outer_rows(c, a, b, m, k, n);
    } else {
        // Accumulate cᵀ, whose rows are long, then add it in.
        let mut ct = [T::ZERO; SCRATCH];
        let ct = &mut ct[..n * k];
        outer_rows(ct, b, a, m, n, k);
        simd::run(
            #[inline(always)]
            || {
                for (j, row) in ct.chunks_exact(k).enumerate() {
                    for (p, v) in row.iter().enumerate() {
                        c[p * n + j] += *v;
                    }
                }
            },
        );
    }
}

/// `dst (n×k) = srcᵀ` for `src` (k×n).
fn transpose<T: Float>(src: &[T], k: usize, n: usize, dst: &mut [T]) {
    for p in 0..k {
        for j in 0..n {
            dst[j * k + p] = src[p * n + j];
        }
    }
}

/// `c (k×n) += Σ_i a[i,:]ᵀ ⊗ b[i,:]`, with i in order.
fn outer_rows<T: Float>(c: &mut [T], a: &[T], b: &[T], m: usize, k: usize, n: usize) {
    macro_rules! widths {
        ($($w:literal)*) => {
            match n {
                $($w => simd::run(
                    #[inline(always)]
                    || outer_rows_of_width::<T, $w>(c, a, b, m, k),
                ),)*
                _ => simd::run(
                    #[inline(always)]
                    || {
                        for (ai, bi) in a.chunks_exact(k).zip(b.chunks_exact(n)).take(m) {
                            for (s, cp) in ai.iter().zip(c.chunks_exact_mut(n)) {
                                for (x, y) in cp.iter_mut().zip(bi) {
                                    *x += *s * *y;
                                }
                            }
                        }
                    },
                ),
            }
        };
    }
    widths!(1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16)
}

#[inline(always)]
fn outer_rows_of_width<T: Float, const N: usize>(
    c: &mut [T],
    a: &[T],
    b: &[T],
    m: usize,
    k: usize,
) {
    for (ai, bi) in a.chunks_exact(k).zip(b.chunks_exact(N)).take(m) {
        let mut bv = [T::ZERO; N];
        bv.copy_from_slice(bi);
        for (s, cp) in ai.iter().zip(c.chunks_exact_mut(N)) {
            for j in 0..N {
                cp[j] += *s * bv[j];
            }
        }
    }
}

/// `c[i,j] (+)= Σ_p a[i,p]·bt[j,p]`, each sum in 16 interleaved lanes then a fixed tree.
fn dots<T: Float>(c: &mut [T], a: &[T], bt: &[T], m: usize, k: usize, n: usize, add: bool) {
    simd::run(
        #[inline(always)]
        || {
            for (ci, ai) in c.chunks_exact_mut(n).zip(a.chunks_exact(k)).take(m) {
                for (cv, bj) in ci.iter_mut().zip(bt.chunks_exact(k)) {
                    let d = dot(ai, bj);
                    *cv = if add { *cv + d } else { d };
                }
            }
        },
    )
}

#[inline(always)]
fn dot<T: Float>(x: &[T], y: &[T]) -> T {
    let mut lanes = [T::ZERO; 16];
    let (xc, yc) = (x.chunks_exact(16), y.chunks_exact(16));
    let (xr, yr) = (xc.remainder(), yc.remainder());
    for (a, b) in xc.zip(yc) {
        for l in 0..16 {
            lanes[l] += a[l] * b[l];
        }
    }
    for (l, (a, b)) in xr.iter().zip(yr).enumerate() {
        lanes[l] += *a * *b;
    }
    let mut w = 16;
    while w > 1 {
        w /= 2;
        for l in 0..w {
            lanes[l] = lanes[l] + lanes[l + w];
        }
    }
    lanes[0]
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
    use crate::rng::Rng;

    fn random(n: usize, rng: &mut Rng) -> Vec<f64> {
        (0..n).map(|_| rng.normal()).collect()
    }

    /// Each thin kernel against the textbook triple loop, with and without accumulation.
    #[test]
    fn thin_kernels_match_the_triple_loop() {
        let mut rng = Rng::new(11);
        for (m, k, n) in [
            (7, 4, 12),
            (5, 64, 4),
            (3, 3, 1),
            (9, 16, 16),
            (4, 200, 3),
            (6, 1, 5),
        ] {
            let a = random(m * k, &mut rng);
            let b = random(k * n, &mut rng);
            let c0 = random(m * n, &mut rng);
            let at = random(m * k, &mut rng);
            let bm = random(m * n, &mut rng);
            let g0 = random(k * n, &mut rng);
            for add in [false, true] {
                let base = |x: f64| if add { x } else { 0.0 };
                let mut c = c0.clone();
                if thin(n, k) {
                    nn(&mut c, &a, &b, m, k, n, add);
                    for i in 0..m {
                        for j in 0..n {
                            let want = base(c0[i * n + j])
                                + (0..k).map(|p| a[i * k + p] * b[p * n + j]).sum::<f64>();
                            assert!((c[i * n + j] - want).abs() < 1e-9, "nn {m}x{k}x{n}");
                        }
                    }
                }
                // nt: c (m×n) = at' (m×k) · bᵀ with b (n×k): reuse b as n×k.
                if thin(n, k) {
                    let mut c = c0.clone();
                    nt(&mut c, &a, &b, m, k, n, add);
                    for i in 0..m {
                        for j in 0..n {
                            let want = base(c0[i * n + j])
                                + (0..k).map(|p| a[i * k + p] * b[j * k + p]).sum::<f64>();
                            assert!((c[i * n + j] - want).abs() < 1e-9, "nt {m}x{k}x{n}");
                        }
                    }
                }
                if thin(n, k) || thin(k, n) {
                    let mut g = g0.clone();
                    tn(&mut g, &at, &bm, m, k, n, add);
                    for p in 0..k {
                        for j in 0..n {
                            let want = base(g0[p * n + j])
                                + (0..m).map(|i| at[i * k + p] * bm[i * n + j]).sum::<f64>();
                            assert!((g[p * n + j] - want).abs() < 1e-9, "tn {m}x{k}x{n}");
                        }
                    }
                }
            }
        }
    }
}
