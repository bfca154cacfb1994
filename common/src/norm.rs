//! Running mean and variance (the parallel-merge form used by CleanRL's normalisers).
//!
//! Statistics are f64 and folded in one fixed order, so they are the same for any actor split.

/// Added to the variance before its square root, as in gym's `NormalizeObservation`.
pub const VAR_EPS: f64 = 1e-8;

/// Running statistics of a vector quantity.
#[derive(Clone, Debug, PartialEq)]
pub struct RunningStats {
    pub mean: Vec<f64>,
    pub var: Vec<f64>,
    /// Samples folded so far (starts at 1e-4, as gym's RunningMeanStd).
    pub count: f64,
}

impl RunningStats {
    pub fn new(dim: usize) -> Self {
        RunningStats {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 1e-4,
        }
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Folds `rows` samples (row-major `rows × dim`) into the statistics.
    pub fn update(&mut self, xs: &[f32], rows: usize) {
        if rows == 0 {
            return;
        }
        let d = self.dim();
        let n = rows as f64;
        let mut bmean = vec![0.0; d];
        for row in xs.chunks_exact(d) {
            for (m, x) in bmean.iter_mut().zip(row) {
                *m += *x as f64;
            }
        }
        bmean.iter_mut().for_each(|m| *m /= n);
        let mut bvar = vec![0.0; d];
        for row in xs.chunks_exact(d) {
            for j in 0..d {
                let e = row[j] as f64 - bmean[j];
                bvar[j] += e * e;
            }
        }
        bvar.iter_mut().for_each(|v| *v /= n);
        let tot = self.count + n;
        for j in 0..d {
            let delta = bmean[j] - self.mean[j];
            let m2 = self.var[j] * self.count + bvar[j] * n + delta * delta * self.count * n / tot;
            self.mean[j] += delta * n / tot;
            self.var[j] = m2 / tot;
        }
        self.count = tot;
    }

    /// Folds `rows` samples in, with each group of coordinates sharing one mean and variance
    /// (pooled over the rows and the group's members). Coordinates outside every group are not
    /// updated. Every member of a group gets the same update, so members stay equal.
    pub fn update_grouped(&mut self, xs: &[f32], rows: usize, groups: &[Vec<usize>]) {
        if rows == 0 {
            return;
        }
        let d = self.dim();
        let n = rows as f64;
        let tot = self.count + n;
        for g in groups {
            let m = (rows * g.len()) as f64;
            let mut bmean = 0.0;
            for row in xs.chunks_exact(d) {
                for &j in g {
                    bmean += row[j] as f64;
                }
            }
            bmean /= m;
            let mut bvar = 0.0;
            for row in xs.chunks_exact(d) {
                for &j in g {
                    bvar += (row[j] as f64 - bmean).powi(2);
                }
            }
            bvar /= m;
            for &j in g {
                let delta = bmean - self.mean[j];
                let m2 = self.var[j] * self.count + bvar * n + delta * delta * self.count * n / tot;
                self.mean[j] += delta * n / tot;
                self.var[j] = m2 / tot;
            }
        }
        self.count = tot;
    }

    /// A frozen f32 normaliser: `clip((x − mean) / max(√(var + VAR_EPS), std_floor), ±clip)`.
    ///
    /// A floor keeps a near-constant coordinate (a contact force that is almost always 0)
    /// from being multiplied by thousands; NerveNet floors the variance at 1e-2, the same as a
    /// `std_floor` of 0.1. A floor of 0 leaves only `VAR_EPS` (the learner's default).
    pub fn normaliser(&self, clip: f32, std_floor: f64) -> Normaliser {
        Normaliser {
            mean: self.mean.iter().map(|m| *m as f32).collect(),
            inv_std: self
                .var
                .iter()
                .map(|v| (1.0 / (v + VAR_EPS).sqrt().max(std_floor)) as f32)
                .collect(),
            clip,
        }
    }

    pub fn is_finite(&self) -> bool {
        self.count.is_finite() && self.mean.iter().chain(&self.var).all(|x| x.is_finite())
    }
}

/// Observation normalisation with statistics frozen for one weights version.
#[derive(Clone, Debug, PartialEq)]
pub struct Normaliser {
    pub mean: Vec<f32>,
    pub inv_std: Vec<f32>,
    pub clip: f32,
}

impl Normaliser {
    /// Normalises `raw` (rows × dim) into `out`.
    pub fn apply(&self, raw: &[f32], out: &mut [f32]) {
        let d = self.mean.len();
        for (i, (o, x)) in out.iter_mut().zip(raw).enumerate() {
            let j = i % d;
            *o = ((x - self.mean[j]) * self.inv_std[j]).clamp(-self.clip, self.clip);
        }
    }

    pub fn apply_vec(&self, raw: &[f32]) -> Vec<f32> {
        let mut out = vec![0.0; raw.len()];
        self.apply(raw, &mut out);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_std_floor_bounds_the_scale_of_a_near_constant_coordinate() {
        let mut s = RunningStats::new(2);
        s.var = vec![1e-8, 4.0];
        let n = s.normaliser(10.0, 0.0);
        assert_eq!(n.inv_std, vec![10.0, 0.5]);
        // Without the floor the near-constant coordinate is scaled by 1 / √(2e-8) ≈ 7071.
        let n = s.normaliser(10.0, 0.0);
        assert!((n.inv_std[0] - 7071.07).abs() < 0.1, "{}", n.inv_std[0]);
    }

    #[test]
    fn grouped_statistics_pool_their_members() {
        // Two coordinates in one group: their pooled mean of {1, 3} is 2 for both.
        let mut s = RunningStats::new(3);
        s.count = 0.0;
        s.update_grouped(&[1.0, 3.0, 5.0, 1.0, 3.0, 7.0], 2, &[vec![0, 1], vec![2]]);
        assert_eq!(s.mean, vec![2.0, 2.0, 6.0]);
        assert_eq!(s.var, vec![1.0, 1.0, 1.0]);
    }

    #[test]
    fn merged_batches_equal_one_pass_statistics() {
        let xs: Vec<f32> = (0..40)
            .map(|i| ((i * 7919) % 23) as f32 * 0.5 - 3.0)
            .collect();
        let mut a = RunningStats::new(2);
        a.count = 0.0;
        a.update(&xs, 20);
        let mut b = RunningStats::new(2);
        b.count = 0.0;
        b.update(&xs[..16], 8);
        b.update(&xs[16..], 12);
        for j in 0..2 {
            assert!((a.mean[j] - b.mean[j]).abs() < 1e-12);
            assert!((a.var[j] - b.var[j]).abs() < 1e-12);
            let col: Vec<f64> = xs.iter().skip(j).step_by(2).map(|x| *x as f64).collect();
            let m = col.iter().sum::<f64>() / 20.0;
            let v = col.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 20.0;
            assert!((a.mean[j] - m).abs() < 1e-12 && (a.var[j] - v).abs() < 1e-12);
        }
    }
}
