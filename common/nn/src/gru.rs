//! NerveNet's GRU cell: z = σ(m·Wxz + h·Whz + bz), r = σ(m·Wxr + h·Whr + br),
//! u = tanh(m·Wxu + (r⊙h)·Whu + bu), h' = z⊙h + (1 − z)⊙u.

use super::ops::{add_col_sums, fit, gemm, gemm_bias, gemm_nt, gemm_tn};
use super::{Float, Init, ParamLayout, simd};

/// Initial update-gate bias (NerveNet's is 0; see `Gru::new`).
pub const Z_BIAS: f64 = 2.0;

#[derive(Clone, Copy, Debug)]
pub struct Gru {
    /// Input weights [Wxz | Wxr | Wxu], k × 3k.
    wx: usize,
    /// State weights [Whz | Whr], k × 2k.
    wh: usize,
    /// Candidate state weights Whu, k × k.
    whu: usize,
    /// Biases [bz | br | bu], 3k (two tensors, contiguous).
    b: usize,
    pub k: usize,
}

/// What the backward pass needs from one GRU step (gates, candidate, output), and the
/// backward pass's scratch and results. Reused from minibatch to minibatch.
#[derive(Clone, Debug, Default)]
pub struct GruCache<T> {
    /// [az | ar | au] = b + m·Wx, rows × 3k.
    ax: Vec<T>,
    /// [hz | hr] = h·Wh, rows × 2k.
    ah: Vec<T>,
    z: Vec<T>,
    r: Vec<T>,
    rh: Vec<T>,
    u: Vec<T>,
    out: Vec<T>,
    /// Gradients of [az | ar | au], of au alone, of [az | ar], and of r⊙h.
    da: Vec<T>,
    da_u: Vec<T>,
    da_h: Vec<T>,
    drh: Vec<T>,
    dm: Vec<T>,
    dh: Vec<T>,
    rows: usize,
}

impl<T> GruCache<T> {
    /// h' of the last forward.
    pub fn output(&self) -> &[T] {
        &self.out
    }

    /// dm of the last backward.
    pub fn dm(&self) -> &[T] {
        &self.dm
    }

    /// dh of the last backward.
    pub fn dh(&self) -> &[T] {
        &self.dh
    }
}

impl Gru {
    /// Weights orthogonal with gain 1 (NerveNet), biases 0.
    pub fn new(layout: &mut ParamLayout, name: &str, k: usize) -> Self {
        let wx = layout.add(format!("{name}.w_x"), &[k, 3 * k], Init::Orthogonal(1.0));
        let wh = layout.add(format!("{name}.w_h"), &[k, 2 * k], Init::Orthogonal(1.0));
        let whu = layout.add(format!("{name}.w_hu"), &[k, k], Init::Orthogonal(1.0));
        // The update-gate bias starts at +2 (z ≈ 0.88), so a node keeps most of its own
        // features through the T rounds instead of averaging them away; the rest start at 0.
        // On pr2, individual k=4, 300k steps, seed 7: bias 0 → 0.37 m final distance, 1 → 0.26,
        // 2 → 0.18, 3 → 0.22.
        let b = layout.add(format!("{name}.bias_z"), &[k], Init::Const(Z_BIAS));
        layout.add(format!("{name}.bias_r_u"), &[2 * k], Init::Const(0.0));
        Gru { wx, wh, whu, b, k }
    }

    /// One update of `rows` states `h` with inputs `m`; h' is `c.output()`.
    pub fn forward<T: Float>(&self, p: &[T], m: &[T], h: &[T], rows: usize, c: &mut GruCache<T>) {
        let k = self.k;
        let n = rows * k;
        c.rows = rows;
        for v in [&mut c.z, &mut c.r, &mut c.rh, &mut c.u, &mut c.out] {
            fit(v, n);
        }
        fit(&mut c.ax, 3 * n);
        fit(&mut c.ah, 2 * n);
        let wx = &p[self.wx..self.wx + 3 * k * k];
        gemm_bias(&mut c.ax, m, wx, &p[self.b..self.b + 3 * k], rows, k);
        gemm(
            &mut c.ah,
            h,
            &p[self.wh..self.wh + 2 * k * k],
            rows,
            k,
            2 * k,
            false,
        );
        // Per element the operations and their order are those of the formulas; the loops run
        // over row slices of exact length k so that they vectorise.
        simd::run(
            #[inline(always)]
            || {
                let rows_k = c.z.chunks_exact_mut(k).zip(c.r.chunks_exact_mut(k));
                let rows_in = c.ax.chunks_exact(3 * k).zip(c.ah.chunks_exact(2 * k));
                let rows_rh = c.rh.chunks_exact_mut(k).zip(h.chunks_exact(k));
                for (((zi, ri), (axi, ahi)), (rhi, hi)) in rows_k.zip(rows_in).zip(rows_rh) {
                    for ((zv, a), b) in zi.iter_mut().zip(&axi[..k]).zip(&ahi[..k]) {
                        *zv = (*a + *b).sigmoid();
                    }
                    for ((rv, a), b) in ri.iter_mut().zip(&axi[k..2 * k]).zip(&ahi[k..]) {
                        *rv = (*a + *b).sigmoid();
                    }
                    for ((x, rv), hv) in rhi.iter_mut().zip(ri.iter()).zip(hi) {
                        *x = *rv * *hv;
                    }
                }
            },
        );
        gemm(
            &mut c.u,
            &c.rh,
            &p[self.whu..self.whu + k * k],
            rows,
            k,
            k,
            false,
        );
        simd::run(
            #[inline(always)]
            || {
                let rows_u = c.u.chunks_exact_mut(k).zip(c.ax.chunks_exact(3 * k));
                let rows_o = c.out.chunks_exact_mut(k).zip(c.z.chunks_exact(k));
                for (((ui, axi), (oi, zi)), hi) in rows_u.zip(rows_o).zip(h.chunks_exact(k)) {
                    for (((uv, a), o), (z, hv)) in ui
                        .iter_mut()
                        .zip(&axi[2 * k..])
                        .zip(oi)
                        .zip(zi.iter().zip(hi))
                    {
                        *uv = (*uv + *a).tanh();
                        *o = *z * *hv + (T::ONE - *z) * *uv;
                    }
                }
            },
        );
    }

    /// Backpropagates dh' for the inputs `m`, `h` of the last forward; the results are
    /// `c.dm()` and `c.dh()`.
    pub fn backward<T: Float>(
        &self,
        p: &[T],
        g: &mut [T],
        m: &[T],
        h: &[T],
        c: &mut GruCache<T>,
        dout: &[T],
    ) {
        let (k, rows) = (self.k, c.rows);
        let n = rows * k;
        for v in [&mut c.dh, &mut c.da_u, &mut c.drh, &mut c.dm] {
            fit(v, n);
        }
        fit(&mut c.da, 3 * n);
        fit(&mut c.da_h, 2 * n);
        self.gate_grads(c, h, dout);
        // Through u = tanh(… + (r⊙h)·Whu).
        let whu = self.whu..self.whu + k * k;
        gemm_tn(&mut g[whu.clone()], &c.rh, &c.da_u, rows, k, k, true);
        gemm_nt(&mut c.drh, &c.da_u, &p[whu], rows, k, k, false);
        self.reset_grads(c, h);
        // Input side: [az | ar | au] = b + m·Wx.
        let wx = self.wx..self.wx + 3 * k * k;
        gemm_tn(&mut g[wx.clone()], m, &c.da, rows, k, 3 * k, true);
        add_col_sums(&mut g[self.b..self.b + 3 * k], &c.da);
        gemm_nt(&mut c.dm, &c.da, &p[wx], rows, 3 * k, k, false);
        // State side: [az | ar] += h·Wh.
        let wh = self.wh..self.wh + 2 * k * k;
        gemm_tn(&mut g[wh.clone()], h, &c.da_h, rows, k, 2 * k, true);
        gemm_nt(&mut c.dh, &c.da_h, &p[wh], rows, 2 * k, k, true);
    }

    /// dh = dh'·z, and the gradients of az and au (written to `da` and `da_u`).
    fn gate_grads<T: Float>(&self, c: &mut GruCache<T>, h: &[T], dout: &[T]) {
        let k = self.k;
        simd::run(
            #[inline(always)]
            || {
                let ins = dout.chunks_exact(k).zip(h.chunks_exact(k));
                let gates = c.u.chunks_exact(k).zip(c.z.chunks_exact(k));
                let outs = c.dh.chunks_exact_mut(k).zip(c.da_u.chunks_exact_mut(k));
                for (((di, hi), (ui, zi)), ((dhi, daui), dai)) in
                    ins.zip(gates).zip(outs.zip(c.da.chunks_exact_mut(3 * k)))
                {
                    let (daz, rest) = dai.split_at_mut(k);
                    let dau_in = &mut rest[k..];
                    for j in 0..k {
                        let (d, z, u) = (di[j], zi[j], ui[j]);
                        dhi[j] = d * z;
                        let dz = d * (hi[j] - u);
                        let du = d * (T::ONE - z);
                        daui[j] = du * (T::ONE - u * u);
                        daz[j] = dz * z * (T::ONE - z);
                        dau_in[j] = daui[j];
                    }
                }
            },
        )
    }

    /// dh += d(r⊙h)·r, the gradient of ar, and [daz | dar] gathered into `da_h`.
    fn reset_grads<T: Float>(&self, c: &mut GruCache<T>, h: &[T]) {
        let k = self.k;
        simd::run(
            #[inline(always)]
            || {
                let ins = c.drh.chunks_exact(k).zip(c.r.chunks_exact(k));
                let outs = c.dh.chunks_exact_mut(k).zip(c.da.chunks_exact_mut(3 * k));
                for (((drhi, ri), (dhi, dai)), (hi, dahi)) in ins
                    .zip(outs)
                    .zip(h.chunks_exact(k).zip(c.da_h.chunks_exact_mut(2 * k)))
                {
                    for j in 0..k {
                        dhi[j] += drhi[j] * ri[j];
                        let dr = drhi[j] * hi[j];
                        dai[k + j] = dr * ri[j] * (T::ONE - ri[j]);
                    }
                    dahi.copy_from_slice(&dai[..2 * k]);
                }
            },
        )
    }
}
