//! PPO health per (variant, k): how far each update moved the policy. A cell whose updates are
//! too large is a finding about its PPO settings before it is one about its architecture, so
//! the report marks it beside its results.

use super::report::By;
use ganglion_common::metrics::MetricsRow;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// A cell whose median `diag/approx_kl` is above this is marked in the tables.
pub const MARK_KL: f64 = 0.05;
/// The KL above which an iteration counts as a large step.
pub const LARGE_KL: f64 = 0.1;
/// The mark of such a cell.
pub const MARK: &str = "†";

/// One run's iterations, as PPO health reads them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Steps {
    pub approx_kl: Vec<f64>,
    pub clip_frac: Vec<f64>,
    /// `diag/kl_batch`, where the file has it (files from before it do not).
    pub kl_batch: Vec<f64>,
}

impl Steps {
    /// The values of `rows`, one row per iteration as [`last_per_iteration`] gives them (a
    /// `metrics.csv` repeats the iterations after its last checkpoint when a start died, and
    /// the last row of each is the one that counts).
    ///
    /// [`last_per_iteration`]: ganglion_common::metrics::last_per_iteration
    pub fn of(rows: &[MetricsRow]) -> Steps {
        let finite = |x: f64| x.is_finite().then_some(x);
        Steps {
            approx_kl: rows.iter().filter_map(|r| finite(r.approx_kl)).collect(),
            clip_frac: rows.iter().filter_map(|r| finite(r.clip_frac)).collect(),
            kl_batch: rows
                .iter()
                .filter_map(|r| r.kl_batch.and_then(finite))
                .collect(),
        }
    }
}

/// The health of one (variant, k), over every iteration of all its seeds.
#[derive(Clone, Debug, PartialEq)]
pub struct Health {
    pub iterations: usize,
    pub median_kl: f64,
    pub median_clip: f64,
    /// NaN when no run of the cell logged it.
    pub median_kl_batch: f64,
    /// Share of iterations with `approx_kl` above [`LARGE_KL`].
    pub large_share: f64,
}

impl Health {
    pub fn of<'a>(runs: impl IntoIterator<Item = &'a Steps>) -> Health {
        let mut all = Steps::default();
        for s in runs {
            all.approx_kl.extend(&s.approx_kl);
            all.clip_frac.extend(&s.clip_frac);
            all.kl_batch.extend(&s.kl_batch);
        }
        let n = all.approx_kl.len();
        let large = all.approx_kl.iter().filter(|k| **k > LARGE_KL).count();
        Health {
            iterations: n,
            median_kl: median(&mut all.approx_kl),
            median_clip: median(&mut all.clip_frac),
            median_kl_batch: median(&mut all.kl_batch),
            large_share: if n == 0 {
                f64::NAN
            } else {
                large as f64 / n as f64
            },
        }
    }

    pub fn marked(&self) -> bool {
        self.median_kl > MARK_KL
    }
}

/// The median, NaN of nothing.
pub fn median(xs: &mut [f64]) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    xs.sort_by(f64::total_cmp);
    let m = xs.len() / 2;
    if xs.len() % 2 == 1 {
        xs[m]
    } else {
        (xs[m - 1] + xs[m]) / 2.0
    }
}

/// Each (variant, k)'s health, from the runs' steps by run name.
pub type HealthBy = BTreeMap<(String, u64), Health>;

pub fn by_cell(by: &By, steps: &BTreeMap<String, Steps>) -> HealthBy {
    by.iter()
        .map(|(key, rs)| {
            let h = Health::of(rs.iter().filter_map(|r| steps.get(&r.name)));
            (key.clone(), h)
        })
        .collect()
}

/// The mark after a cell's result, or nothing.
pub fn mark(h: &HealthBy, v: &str, k: u64) -> &'static str {
    match h.get(&(v.to_string(), k)) {
        Some(h) if h.marked() => MARK,
        _ => "",
    }
}

/// The report's section: every cell's health and what the mark means.
pub fn section(h: &HealthBy, order: &[(String, u64)]) -> String {
    let mut s = format!(
        "## PPO health\n\nHow far each update moved the policy, over every iteration of every seed of a cell (after a restart, the last row of each iteration). `approx_kl` is the minibatch estimate mean((ρ − 1) − log ρ) over the epochs, `kl_batch` the analytic KL(old ‖ new) over the whole batch after the last epoch (what the adaptive lr schedule reads, computed under that schedule alone; other runs have none), `clip_frac` the share of samples whose ratio left 1 ± ε. **{MARK}** marks a cell whose median `approx_kl` is above {MARK_KL}: its updates were large for PPO (the usual target is about 0.01–0.02), so its result says as much about its learning rate as about its architecture. The mark follows the cell in the tables above and below.\n\n| policy | k | iterations | median approx_kl | median kl_batch | median clip_frac | iterations with approx_kl > {LARGE_KL} | |\n|---|---|---|---|---|---|---|---|\n"
    );
    let f = |x: f64, d: usize| {
        if x.is_finite() {
            format!("{x:.d$}")
        } else {
            "—".into()
        }
    };
    for (v, k) in order {
        let Some(c) = h.get(&(v.clone(), *k)) else {
            continue;
        };
        let _ = writeln!(
            s,
            "| {v} | {k} | {} | {} | {} | {} | {} % | {} |",
            c.iterations,
            f(c.median_kl, 4),
            f(c.median_kl_batch, 4),
            f(c.median_clip, 3),
            f(100.0 * c.large_share, 0),
            if c.marked() { MARK } else { "" }
        );
    }
    s.push('\n');
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use ganglion_common::metrics::last_per_iteration;

    fn row(iteration: u64, kl: f64, clip: f64, batch: Option<f64>) -> MetricsRow {
        MetricsRow {
            iteration,
            approx_kl: kl,
            clip_frac: clip,
            kl_batch: batch,
            ..MetricsRow::default()
        }
    }

    #[test]
    fn a_replayed_iteration_counts_once_with_its_last_row() {
        // Iterations 2 and 3 were replayed after a restart; their second rows count.
        let rows = [
            row(1, 0.01, 0.1, None),
            row(2, 0.9, 0.9, None),
            row(3, 0.9, 0.9, None),
            row(2, 0.02, 0.2, None),
            row(3, 0.2, 0.3, None),
        ];
        let s = Steps::of(&last_per_iteration(rows.to_vec()));
        assert_eq!(s.approx_kl, [0.01, 0.02, 0.2]);
        assert!(s.kl_batch.is_empty(), "an old file has no kl_batch");
        let h = Health::of([&s]);
        assert_eq!((h.iterations, h.median_kl, h.median_clip), (3, 0.02, 0.2));
        assert!((h.large_share - 1.0 / 3.0).abs() < 1e-12);
        assert!(h.median_kl_batch.is_nan());
        assert!(!h.marked());
    }

    #[test]
    fn a_cell_pools_its_seeds_and_is_marked_above_the_line() {
        let a = Steps::of(&[row(1, 0.04, 0.5, Some(0.03)), row(2, 0.12, 0.6, Some(0.1))]);
        let b = Steps::of(&[row(1, 0.06, 0.5, Some(0.05)), row(2, 0.15, 0.7, Some(0.2))]);
        let h = Health::of([&a, &b]);
        assert_eq!(h.iterations, 4);
        assert!((h.median_kl - 0.09).abs() < 1e-12, "{h:?}");
        assert!((h.median_kl_batch - 0.075).abs() < 1e-12, "{h:?}");
        assert_eq!(h.large_share, 0.5);
        assert!(h.marked());
        assert!(median(&mut []).is_nan());
    }
}
