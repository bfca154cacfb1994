//! Row-major matrix products (faer, or `kernels` for thin shapes), and the elementwise
//! activations.
//!
//! Activations are row-major `&[T]` of `rows × cols`; weights are row-major `n_in × n_out`
//! slices of the flat parameter buffer, so `y = x·W + b`.

use super::kernels::{self, thin};
use super::{Float, simd};
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use std::sync::atomic::{AtomicU64, Ordering};

/// Floating-point operations issued through the matmuls below (2·m·k·n each), for `bench`.
static MATMUL_FLOPS: AtomicU64 = AtomicU64::new(0);

/// The matmul flop counter since the process started.
pub fn matmul_flops() -> u64 {
    MATMUL_FLOPS.load(Ordering::Relaxed)
}

fn count(m: usize, k: usize, n: usize) {
    MATMUL_FLOPS.fetch_add((2 * m * k * n) as u64, Ordering::Relaxed);
}

fn accum(add: bool) -> Accum {
    if add { Accum::Add } else { Accum::Replace }
}

/// `c (m×n) (+)= a (m×k) · b (k×n)`.
pub fn gemm<T: Float>(c: &mut [T], a: &[T], b: &[T], m: usize, k: usize, n: usize, add: bool) {
    count(m, k, n);
    if thin(n, k) {
        return kernels::nn(c, a, b, m, k, n, add);
    }
    let cm = MatMut::from_row_major_slice_mut(c, m, n);
    let am = MatRef::from_row_major_slice(a, m, k);
    let bm = MatRef::from_row_major_slice(b, k, n);
    matmul(cm, accum(add), am, bm, T::ONE, Par::Seq);
}

/// `c (k×n) (+)= aᵀ · b`, with `a` (m×k) and `b` (m×n): the weight gradient xᵀ·dy.
pub fn gemm_tn<T: Float>(c: &mut [T], a: &[T], b: &[T], m: usize, k: usize, n: usize, add: bool) {
    count(m, k, n);
    let cm = MatMut::from_row_major_slice_mut(c, k, n);
    let am = MatRef::from_row_major_slice(a, m, k);
    let bm = MatRef::from_row_major_slice(b, m, n);
    matmul(cm, accum(add), am.transpose(), bm, T::ONE, Par::Seq);
}

/// `c (m×k) (+)= a · bᵀ`, with `a` (m×n) and `b` (k×n): the input gradient dy·Wᵀ.
pub fn gemm_nt<T: Float>(c: &mut [T], a: &[T], b: &[T], m: usize, n: usize, k: usize, add: bool) {
    count(m, k, n);
    if thin(k, n) {
        return kernels::nt(c, a, b, m, n, k, add);
    }
    let cm = MatMut::from_row_major_slice_mut(c, m, k);
    let am = MatRef::from_row_major_slice(a, m, n);
    let bm = MatRef::from_row_major_slice(b, k, n);
    matmul(cm, accum(add), am, bm.transpose(), T::ONE, Par::Seq);
}

/// Makes `v` exactly `n` long, zeroed only when its length changes: buffers are reused from
/// one minibatch to the next, and the matmuls overwrite them.
pub fn fit<T: Float>(v: &mut Vec<T>, n: usize) {
    if v.len() != n {
        v.clear();
        v.resize(n, T::ZERO);
    }
}

/// `c (m×n) = bias + a (m×k) · b (k×n)`, the bias in every row.
pub fn gemm_bias<T: Float>(c: &mut [T], a: &[T], b: &[T], bias: &[T], m: usize, k: usize) {
    let n = bias.len();
    for row in c.chunks_exact_mut(n) {
        row.copy_from_slice(bias);
    }
    gemm(c, a, b, m, k, n, true);
}

/// `g[j] += Σ_rows dy[row, j]`.
pub fn add_col_sums<T: Float>(g: &mut [T], dy: &[T]) {
    simd::run(
        #[inline(always)]
        || {
            for row in dy.chunks_exact(g.len()) {
                for (a, d) in g.iter_mut().zip(row) {
                    *a += *d;
                }
            }
        },
    )
}

pub fn tanh_inplace<T: Float>(y: &mut [T]) {
    simd::run(
        #[inline(always)]
        || {
            for v in y.iter_mut() {
                *v = Float::tanh(*v);
            }
        },
    )
}

/// `dy ← dy · (1 − y²)` for `y = tanh(x)`.
pub fn tanh_backward<T: Float>(dy: &mut [T], y: &[T]) {
    simd::run(
        #[inline(always)]
        || {
            for (d, v) in dy.iter_mut().zip(y) {
                *d *= T::ONE - *v * *v;
            }
        },
    )
}
