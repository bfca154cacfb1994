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
        let (mut z, mut r) = (vec![T::ZERO; rows * k], vec![T::ZERO; rows * k]);
        for i in 0..rows {
            for j in 0..k {
                z[i * k + j] = (ax[i * 3 * k + j] + ah[i * 2 * k + j]).sigmoid();
                r[i * k + j] = (ax[i * 3 * k + k + j] + ah[i * 2 * k + k + j]).sigmoid();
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
        for i in 0..rows {
            for j in 0..k {
                u[i * k + j] = (u[i * k + j] + ax[i * 3 * k + 2 * k + j]).tanh();
            }
        }
        let out = (0..rows * k)
            .map(|i| z[i] * h[i] + (T::ONE - z[i]) * u[i])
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
        let mut dh: Vec<T> = (0..n).map(|i| dout[i] * c.z[i]).collect();
        let mut da_u = vec![T::ZERO; n];
        let mut da = vec![T::ZERO; rows * 3 * k];
        for i in 0..rows {
            for j in 0..k {
                let t = i * k + j;
                let dz = dout[t] * (c.h[t] - c.u[t]);
                let du = dout[t] * (T::ONE - c.z[t]);
                da_u[t] = du * (T::ONE - c.u[t] * c.u[t]);
                da[i * 3 * k + j] = dz * c.z[t] * (T::ONE - c.z[t]);
                da[i * 3 * k + 2 * k + j] = da_u[t];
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
            for j in 0..k {
                let t = i * k + j;
                dh[t] += drh[t] * c.r[t];
                let dr = drh[t] * c.h[t];
                da[i * 3 * k + k + j] = dr * c.r[t] * (T::ONE - c.r[t]);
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
