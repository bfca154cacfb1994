//! NerveNet's GRU cell: z = σ(m·Wxz + h·Whz + bz), r = σ(m·Wxr + h·Whr + br),
//! u = tanh(m·Wxu + (r⊙h)·Whu + bu), h' = z⊙h + (1 − z)⊙u.

use super::ops::{add_bias, add_col_sums, gemm, gemm_nt, gemm_tn};
use super::{Float, Init, ParamLayout};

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

/// What the backward pass needs from one GRU step.
#[derive(Clone, Debug)]
pub struct GruCache<T> {
    m: Vec<T>,
    h: Vec<T>,
    z: Vec<T>,
    r: Vec<T>,
    rh: Vec<T>,
    u: Vec<T>,
    rows: usize,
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

    /// One update of `rows` states `h` with inputs `m`; returns h' and the cache.
    pub fn forward<T: Float>(
        &self,
        p: &[T],
        m: Vec<T>,
        h: Vec<T>,
        rows: usize,
    ) -> (Vec<T>, GruCache<T>) {
        let k = self.k;
        let mut ax = vec![T::ZERO; rows * 3 * k];
        gemm(
            &mut ax,
            &m,
            &p[self.wx..self.wx + 3 * k * k],
            rows,
            k,
            3 * k,
            false,
        );
        add_bias(&mut ax, &p[self.b..self.b + 3 * k]);
        let mut ah = vec![T::ZERO; rows * 2 * k];
        gemm(
            &mut ah,
            &h,
            &p[self.wh..self.wh + 2 * k * k],
            rows,
            k,
            2 * k,
            false,
        );
        // The elementwise loops run over row slices of exact length k (no bounds checks), so
        // they vectorise; per element the operations and their order are those of the formulas.
        let (mut z, mut r) = (vec![T::ZERO; rows * k], vec![T::ZERO; rows * k]);
        for (((zi, ri), axi), ahi) in z
            .chunks_exact_mut(k)
            .zip(r.chunks_exact_mut(k))
            .zip(ax.chunks_exact(3 * k))
            .zip(ah.chunks_exact(2 * k))
        {
            for ((zv, a), b) in zi.iter_mut().zip(&axi[..k]).zip(&ahi[..k]) {
                *zv = (*a + *b).sigmoid();
            }
            for ((rv, a), b) in ri.iter_mut().zip(&axi[k..2 * k]).zip(&ahi[k..]) {
                *rv = (*a + *b).sigmoid();
            }
        }
        let rh: Vec<T> = r.iter().zip(&h).map(|(a, b)| *a * *b).collect();
        let mut u = vec![T::ZERO; rows * k];
        gemm(
            &mut u,
            &rh,
            &p[self.whu..self.whu + k * k],
            rows,
            k,
            k,
            false,
        );
        for (ui, axi) in u.chunks_exact_mut(k).zip(ax.chunks_exact(3 * k)) {
            for (uv, a) in ui.iter_mut().zip(&axi[2 * k..]) {
                *uv = (*uv + *a).tanh();
            }
        }
        let out = z
            .iter()
            .zip(&h)
            .zip(&u)
            .map(|((z, h), u)| *z * *h + (T::ONE - *z) * *u)
            .collect();
        (
            out,
            GruCache {
                m,
                h,
                z,
                r,
                rh,
                u,
                rows,
            },
        )
    }

    /// Backpropagates dh'; returns (dm, dh).
    pub fn backward<T: Float>(
        &self,
        p: &[T],
        g: &mut [T],
        c: &GruCache<T>,
        dout: &[T],
    ) -> (Vec<T>, Vec<T>) {
        let (k, rows) = (self.k, c.rows);
        let n = rows * k;
        let mut dh: Vec<T> = dout.iter().zip(&c.z).map(|(d, z)| *d * *z).collect();
        let mut da_u = vec![T::ZERO; n];
        let mut da = vec![T::ZERO; rows * 3 * k];
        for i in 0..rows {
            let row = i * k..(i + 1) * k;
            let (d, h, u, z) = (
                &dout[row.clone()],
                &c.h[row.clone()],
                &c.u[row.clone()],
                &c.z[row.clone()],
            );
            let dau = &mut da_u[row];
            let (daz, rest) = da[i * 3 * k..(i + 1) * 3 * k].split_at_mut(k);
            let dau_in = &mut rest[k..];
            for j in 0..k {
                let dz = d[j] * (h[j] - u[j]);
                let du = d[j] * (T::ONE - z[j]);
                dau[j] = du * (T::ONE - u[j] * u[j]);
                daz[j] = dz * z[j] * (T::ONE - z[j]);
                dau_in[j] = dau[j];
            }
        }
        // Through u = tanh(… + (r⊙h)·Whu).
        gemm_tn(
            &mut g[self.whu..self.whu + k * k],
            &c.rh,
            &da_u,
            rows,
            k,
            k,
            true,
        );
        let mut drh = vec![T::ZERO; n];
        gemm_nt(
            &mut drh,
            &da_u,
            &p[self.whu..self.whu + k * k],
            rows,
            k,
            k,
            false,
        );
        for i in 0..rows {
            let row = i * k..(i + 1) * k;
            let (dhi, drhi) = (&mut dh[row.clone()], &drh[row.clone()]);
            let (r, h) = (&c.r[row.clone()], &c.h[row]);
            let dar = &mut da[i * 3 * k + k..i * 3 * k + 2 * k];
            for j in 0..k {
                dhi[j] += drhi[j] * r[j];
                let dr = drhi[j] * h[j];
                dar[j] = dr * r[j] * (T::ONE - r[j]);
            }
        }
        // Input side: [az | ar | au] = m·Wx + b.
        gemm_tn(
            &mut g[self.wx..self.wx + 3 * k * k],
            &c.m,
            &da,
            rows,
            k,
            3 * k,
            true,
        );
        add_col_sums(&mut g[self.b..self.b + 3 * k], &da);
        let mut dm = vec![T::ZERO; n];
        gemm_nt(
            &mut dm,
            &da,
            &p[self.wx..self.wx + 3 * k * k],
            rows,
            3 * k,
            k,
            false,
        );
        // State side: [az | ar] += h·Wh.
        let da_h: Vec<T> = (0..rows)
            .flat_map(|i| da[i * 3 * k..i * 3 * k + 2 * k].iter().copied())
            .collect();
        gemm_tn(
            &mut g[self.wh..self.wh + 2 * k * k],
            &c.h,
            &da_h,
            rows,
            k,
            2 * k,
            true,
        );
        gemm_nt(
            &mut dh,
            &da_h,
            &p[self.wh..self.wh + 2 * k * k],
            rows,
            2 * k,
            k,
            true,
        );
        (dm, dh)
    }
}
