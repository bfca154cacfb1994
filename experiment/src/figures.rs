//! The report's figures and `curves.csv`: learning curves per variant across k (mean and 95 %
//! band over seeds), the final measure against k for every variant, and the linear-head figure
//! (both with 95 % error bars).

use super::plot::{self, Series};
use super::preset::VARIANTS;
use super::report::{By, Row, Task};
use super::stats::summary;
use super::tables::values;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// Each (variant, k, step)'s mean returns over the seeds that reached the step.
pub type Curves = BTreeMap<(String, u64, u64), Vec<f64>>;

pub fn curves(rows: &[Row]) -> Curves {
    let mut curves = Curves::new();
    for Row { r, curve, .. } in rows {
        for (step, ret) in curve {
            curves
                .entry((r.variant.clone(), r.k, *step))
                .or_default()
                .push(*ret);
        }
    }
    curves
}

/// The mean of `xs` and its 95 % Student-t interval (the mean alone for one value).
fn band(xs: &[f64]) -> (f64, f64, f64) {
    let s = summary(xs);
    let h = if s.half_width.is_finite() {
        s.half_width
    } else {
        0.0
    };
    (s.mean, s.mean - h, s.mean + h)
}

pub fn curves_csv(curves: &Curves) -> String {
    let mut c =
        String::from("variant,k,step,seeds,mean_return,ci95_lo,ci95_hi,min_return,max_return\n");
    for ((v, k, step), xs) in curves {
        let (mean, lo, hi) = band(xs);
        let min = xs.iter().copied().fold(f64::INFINITY, f64::min);
        let max = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let _ = writeln!(
            c,
            "{v},{k},{step},{},{mean},{lo},{hi},{min},{max}",
            xs.len()
        );
    }
    c
}

/// Iterations in the learning curves' moving mean: one iteration's mean return covers only
/// the episodes that ended in it, so raw curves of several k overlap as noise.
const SMOOTH: usize = 10;

/// The trailing moving mean over `w` points of the mean, low and high of each point.
fn moving_mean(points: &[(f64, f64, f64, f64)], w: usize) -> Vec<(f64, f64, f64, f64)> {
    (0..points.len())
        .map(|i| {
            let win = &points[i.saturating_sub(w - 1)..=i];
            let n = win.len() as f64;
            let avg = |g: fn(&(f64, f64, f64, f64)) -> f64| win.iter().map(g).sum::<f64>() / n;
            (points[i].0, avg(|p| p.1), avg(|p| p.2), avg(|p| p.3))
        })
        .collect()
}

/// Ticks of a log2(k) axis: the powers of two only.
fn k_ticks(x: &f64) -> String {
    if (x - x.round()).abs() < 1e-6 {
        format!("{}", 2f64.powf(x.round()))
    } else {
        String::new()
    }
}

/// The final measure of `variant` by k: (log2 k, mean, 95 % low, 95 % high).
fn by_k(by: &By, variant: &str, task: Task) -> Vec<(f64, f64, f64, f64)> {
    by.iter()
        .filter(|((v, _), _)| v == variant)
        .map(|((_, k), rs)| {
            let (m, lo, hi) = band(&values(rs, task));
            ((*k as f64).log2(), m, lo, hi)
        })
        .collect()
}

/// The learning curves of each variant across k.
fn curve_figures(dir: &Path, curves: &Curves) -> anyhow::Result<Vec<(String, String)>> {
    let mut out = Vec::new();
    for (v, _, _) in VARIANTS {
        let mut series: BTreeMap<u64, Vec<(f64, f64, f64, f64)>> = BTreeMap::new();
        for ((cv, k, step), xs) in curves {
            if cv == v {
                let (mean, lo, hi) = band(xs);
                series
                    .entry(*k)
                    .or_default()
                    .push((*step as f64, mean, lo, hi));
            }
        }
        if series.is_empty() {
            continue;
        }
        let s: Vec<Series> = series
            .into_iter()
            .rev()
            .map(|(k, points)| Series {
                label: format!("k={k}"),
                points: moving_mean(&points, SMOOTH),
            })
            .collect();
        let file = format!("curves-{v}.png");
        plot::lines(
            &dir.join(&file),
            &format!("{v}: mean return per iteration across k ({SMOOTH}-iteration moving mean)"),
            ("env steps", &|x| plot::short(*x)),
            "mean episode return",
            &s,
        )?;
        out.push((file, format!("Feature reduction, {v}: learning curves for each k (line: mean over seeds; band: 95 % Student-t interval over seeds, none with one seed; both a moving mean over {SMOOTH} iterations).")));
    }
    Ok(out)
}

/// Draws every figure into `dir` and returns (file, caption) of each.
pub fn draw(
    dir: &Path,
    curves: &Curves,
    by: &By,
    task: Task,
) -> anyhow::Result<Vec<(String, String)>> {
    let mut out = Vec::new();
    let mkey = task.mkey;
    let finals: Vec<Series> = VARIANTS
        .iter()
        .map(|(v, _, _)| Series {
            label: v.to_string(),
            points: by_k(by, v, task),
        })
        .filter(|s| !s.points.is_empty())
        .collect();
    let file = "final-vs-k.png".to_string();
    plot::error_bars(
        &dir.join(&file),
        &format!("final {mkey} against k, every variant (95 % CI over seeds)"),
        ("k (log scale)", &k_ticks),
        mkey,
        &finals,
    )?;
    out.push((file, format!("Final performance against k: the eval `{mkey}` of every variant at every k (point: mean over seeds; bar: 95 % Student-t interval; none with one seed). The picture of claims C1 and C2.")));
    out.extend(curve_figures(dir, curves)?);
    let heads: Vec<Series> = [
        ("individual", "linear heads A_u"),
        ("individual-mlp-head", "MLP heads"),
    ]
    .into_iter()
    .map(|(v, label)| Series {
        label: label.into(),
        points: by_k(by, v, task),
    })
    .collect();
    if heads.iter().any(|s| !s.points.is_empty()) {
        let file = "heads.png".to_string();
        plot::error_bars(
            &dir.join(&file),
            &format!("individual: linear against MLP heads ({mkey}, 95 % CI)"),
            ("k (log scale)", &k_ticks),
            mkey,
            &heads,
        )?;
        out.push((file, format!("Linear heads (claim C2): the final `{mkey}` of `individual` with linear heads A_u and with MLP heads, by k (mean and 95 % interval over seeds).")));
    }
    Ok(out)
}
