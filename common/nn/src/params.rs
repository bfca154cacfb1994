//! The flat parameter buffer's layout: named tensors at offsets, and their initialisation.

use super::Float;
use ganglion_rng::Rng;

/// How a tensor starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Init {
    /// Orthogonal rows or columns scaled by the gain (weights).
    Orthogonal(f64),
    /// A constant (biases: 0; log-std: 0).
    Const(f64),
}

/// One named tensor in the flat buffer.
#[derive(Clone, Debug)]
pub struct ParamEntry {
    pub name: String,
    pub offset: usize,
    pub shape: Vec<usize>,
    pub init: Init,
}

impl ParamEntry {
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Where every tensor of a model lives in its one flat `Vec`.
#[derive(Clone, Debug, Default)]
pub struct ParamLayout {
    entries: Vec<ParamEntry>,
    len: usize,
}

impl ParamLayout {
    /// Reserves a tensor and returns its offset.
    pub fn add(&mut self, name: impl Into<String>, shape: &[usize], init: Init) -> usize {
        let offset = self.len;
        let entry = ParamEntry {
            name: name.into(),
            offset,
            shape: shape.to_vec(),
            init,
        };
        self.len += entry.len();
        self.entries.push(entry);
        offset
    }

    /// Total number of parameters.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn entries(&self) -> &[ParamEntry] {
        &self.entries
    }

    /// Parameters whose name starts with `prefix`.
    pub fn count_prefix(&self, prefix: &str) -> usize {
        self.entries
            .iter()
            .filter(|e| e.name.starts_with(prefix))
            .map(ParamEntry::len)
            .sum()
    }

    /// A fresh parameter vector, initialised from `rng` in entry order.
    pub fn init<T: Float>(&self, rng: &mut Rng) -> Vec<T> {
        let mut p = vec![T::ZERO; self.len];
        for e in &self.entries {
            let dst = &mut p[e.offset..e.offset + e.len()];
            match e.init {
                Init::Const(c) => dst.fill(T::from_f64(c)),
                Init::Orthogonal(gain) => {
                    let (rows, cols) = match e.shape.as_slice() {
                        [r, c] => (*r, *c),
                        [n] => (1, *n),
                        _ => (e.len(), 1),
                    };
                    for (d, v) in dst.iter_mut().zip(orthogonal(rows, cols, gain, rng)) {
                        *d = T::from_f64(v);
                    }
                }
            }
        }
        p
    }
}

/// A `rows × cols` row-major matrix with orthonormal columns (rows ≥ cols) or rows, times gain.
fn orthogonal(rows: usize, cols: usize, gain: f64, rng: &mut Rng) -> Vec<f64> {
    let (n, m) = if rows >= cols {
        (rows, cols)
    } else {
        (cols, rows)
    };
    // m Gaussian vectors of length n, orthonormalised by modified Gram-Schmidt.
    let mut q: Vec<Vec<f64>> = (0..m)
        .map(|_| (0..n).map(|_| rng.normal()).collect())
        .collect();
    for i in 0..m {
        for j in 0..i {
            let d: f64 = q[i].iter().zip(&q[j]).map(|(a, b)| a * b).sum();
            let (head, tail) = q.split_at_mut(i);
            for (a, b) in tail[0].iter_mut().zip(&head[j]) {
                *a -= d * b;
            }
        }
        let norm = q[i].iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-12);
        q[i].iter_mut().for_each(|x| *x /= norm);
    }
    let mut out = vec![0.0; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            out[r * cols + c] = gain * if rows >= cols { q[c][r] } else { q[r][c] };
        }
    }
    out
}
