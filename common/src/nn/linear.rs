//! A dense layer `y = x·W + b` and a tanh MLP built from them.

use super::ops::{add_bias, add_col_sums, gemm, gemm_nt, gemm_tn, tanh_backward, tanh_inplace};
use super::{Float, Init, ParamLayout};

/// A dense layer whose `W` (n_in × n_out, row-major) and `b` live in the flat buffer.
#[derive(Clone, Copy, Debug)]
pub struct Linear {
    pub w: usize,
    pub b: usize,
    pub n_in: usize,
    pub n_out: usize,
}

impl Linear {
    /// Reserves `name.weight` (orthogonal, `gain`) and `name.bias` (zeros).
    pub fn new(layout: &mut ParamLayout, name: &str, n_in: usize, n_out: usize, gain: f64) -> Self {
        let w = layout.add(
            format!("{name}.weight"),
            &[n_in, n_out],
            Init::Orthogonal(gain),
        );
        let b = layout.add(format!("{name}.bias"), &[n_out], Init::Const(0.0));
        Linear { w, b, n_in, n_out }
    }

    fn weight<'a, T>(&self, p: &'a [T]) -> &'a [T] {
        &p[self.w..self.w + self.n_in * self.n_out]
    }

    /// `y = x·W + b` for `rows` rows.
    pub fn forward<T: Float>(&self, p: &[T], x: &[T], rows: usize) -> Vec<T> {
        let mut y = vec![T::ZERO; rows * self.n_out];
        gemm(
            &mut y,
            x,
            self.weight(p),
            rows,
            self.n_in,
            self.n_out,
            false,
        );
        add_bias(&mut y, &p[self.b..self.b + self.n_out]);
        y
    }

    /// Accumulates dW = xᵀ·dy and db = Σ dy into `g`; returns dx = dy·Wᵀ if asked.
    pub fn backward<T: Float>(
        &self,
        p: &[T],
        g: &mut [T],
        x: &[T],
        dy: &[T],
        rows: usize,
        want_dx: bool,
    ) -> Option<Vec<T>> {
        gemm_tn(
            &mut g[self.w..self.w + self.n_in * self.n_out],
            x,
            dy,
            rows,
            self.n_in,
            self.n_out,
            true,
        );
        add_col_sums(&mut g[self.b..self.b + self.n_out], dy);
        want_dx.then(|| {
            let mut dx = vec![T::ZERO; rows * self.n_in];
            gemm_nt(
                &mut dx,
                dy,
                self.weight(p),
                rows,
                self.n_out,
                self.n_in,
                false,
            );
            dx
        })
    }
}

/// Linear layers with tanh between them (and optionally after the last).
#[derive(Clone, Debug)]
pub struct Mlp {
    pub layers: Vec<Linear>,
    pub tanh_out: bool,
}

/// What [`Mlp::forward`] keeps for [`Mlp::backward`]: each layer's input, then the output.
#[derive(Clone, Debug)]
pub struct MlpCache<T> {
    acts: Vec<Vec<T>>,
    rows: usize,
}

impl<T> MlpCache<T> {
    pub fn output(&self) -> &[T] {
        self.acts.last().expect("an MLP has layers")
    }
}

impl Mlp {
    /// `sizes` = [in, hidden…, out]; hidden layers get gain √2, the last `out_gain`.
    pub fn new(
        layout: &mut ParamLayout,
        name: &str,
        sizes: &[usize],
        out_gain: f64,
        tanh_out: bool,
    ) -> Self {
        let n = sizes.len() - 1;
        let layers = (0..n)
            .map(|i| {
                let gain = if i + 1 == n {
                    out_gain
                } else {
                    std::f64::consts::SQRT_2
                };
                Linear::new(layout, &format!("{name}.{i}"), sizes[i], sizes[i + 1], gain)
            })
            .collect();
        Mlp { layers, tanh_out }
    }

    pub fn n_in(&self) -> usize {
        self.layers[0].n_in
    }

    pub fn n_out(&self) -> usize {
        self.layers.last().expect("an MLP has layers").n_out
    }

    fn tanh_after(&self, i: usize) -> bool {
        i + 1 < self.layers.len() || self.tanh_out
    }

    pub fn forward<T: Float>(&self, p: &[T], x: Vec<T>, rows: usize) -> MlpCache<T> {
        let mut acts = Vec::with_capacity(self.layers.len() + 1);
        acts.push(x);
        for (i, l) in self.layers.iter().enumerate() {
            let mut y = l.forward(p, acts.last().expect("input"), rows);
            if self.tanh_after(i) {
                tanh_inplace(&mut y);
            }
            acts.push(y);
        }
        MlpCache { acts, rows }
    }

    /// Backpropagates `dy` (gradient of the output); returns the input gradient if asked.
    pub fn backward<T: Float>(
        &self,
        p: &[T],
        g: &mut [T],
        cache: &MlpCache<T>,
        mut dy: Vec<T>,
        want_dx: bool,
    ) -> Option<Vec<T>> {
        for i in (0..self.layers.len()).rev() {
            if self.tanh_after(i) {
                tanh_backward(&mut dy, &cache.acts[i + 1]);
            }
            let need = want_dx || i > 0;
            match self.layers[i].backward(p, g, &cache.acts[i], &dy, cache.rows, need) {
                Some(dx) => dy = dx,
                None => return None,
            }
        }
        Some(dy)
    }
}
