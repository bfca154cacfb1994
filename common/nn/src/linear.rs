//! A dense layer `y = x·W + b` and a tanh MLP built from them.

use super::ops::{add_col_sums, fit, gemm_bias, gemm_nt, gemm_tn, tanh_backward, tanh_inplace};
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

    /// `y = b + x·W` for `rows` rows, into `y` (resized to rows × n_out).
    pub fn forward<T: Float>(&self, p: &[T], x: &[T], rows: usize, y: &mut Vec<T>) {
        fit(y, rows * self.n_out);
        let bias = &p[self.b..self.b + self.n_out];
        gemm_bias(y, x, self.weight(p), bias, rows, self.n_in);
    }

    /// Accumulates dW = xᵀ·dy and db = Σ dy into `g`; writes dx = dy·Wᵀ into `dx` if given.
    pub fn backward<T: Float>(
        &self,
        p: &[T],
        g: &mut [T],
        x: &[T],
        dy: &[T],
        rows: usize,
        dx: Option<&mut Vec<T>>,
    ) {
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
        if let Some(dx) = dx {
            fit(dx, rows * self.n_in);
            gemm_nt(dx, dy, self.weight(p), rows, self.n_out, self.n_in, false);
        }
    }
}

/// Linear layers with tanh between them (and optionally after the last).
#[derive(Clone, Debug)]
pub struct Mlp {
    pub layers: Vec<Linear>,
    pub tanh_out: bool,
}

/// What [`Mlp::forward`] keeps for [`Mlp::backward`] (each layer's output), and the backward
/// pass's scratch. One cache serves minibatch after minibatch without allocating.
#[derive(Clone, Debug, Default)]
pub struct MlpCache<T> {
    outs: Vec<Vec<T>>,
    grads: [Vec<T>; 2],
    rows: usize,
}

impl<T> MlpCache<T> {
    pub fn output(&self) -> &[T] {
        self.outs.last().expect("an MLP has layers")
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

    /// Runs `rows` rows of `x` through the layers; the output is `c.output()`.
    pub fn forward<T: Float>(&self, p: &[T], x: &[T], rows: usize, c: &mut MlpCache<T>) {
        c.rows = rows;
        c.outs.resize_with(self.layers.len(), Vec::new);
        for (i, l) in self.layers.iter().enumerate() {
            let (done, rest) = c.outs.split_at_mut(i);
            let input = done.last().map_or(x, Vec::as_slice);
            l.forward(p, input, rows, &mut rest[0]);
            if self.tanh_after(i) {
                tanh_inplace(&mut rest[0]);
            }
        }
    }

    /// Backpropagates `dy` (gradient of the output) for the input `x` of the last forward;
    /// returns the input gradient if asked.
    pub fn backward<'c, T: Float>(
        &self,
        p: &[T],
        g: &mut [T],
        x: &[T],
        c: &'c mut MlpCache<T>,
        dy: &[T],
        want_dx: bool,
    ) -> Option<&'c [T]> {
        let MlpCache { outs, grads, rows } = c;
        let [d, dx] = grads;
        fit(d, dy.len());
        d.copy_from_slice(dy);
        for i in (0..self.layers.len()).rev() {
            if self.tanh_after(i) {
                tanh_backward(d, &outs[i]);
            }
            let input = if i == 0 { x } else { &outs[i - 1] };
            let need = want_dx || i > 0;
            self.layers[i].backward(p, g, input, d, *rows, need.then_some(&mut *dx));
            if !need {
                return None;
            }
            std::mem::swap(d, dx);
        }
        Some(d.as_slice())
    }
}
