//! `report DIR`: the sweep's report, rebuilt from its folder without retraining: `report.md`
//! with `results.csv` and `curves.csv` beside it.

use super::VARIANTS;
use anyhow::Context;
use ganglion_common::metrics;
use serde_json::Value;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// The paper's 1M-step training times in minutes (Tables 1 and 2): nervenet, mlp, ours.
fn paper_minutes(env: &str, variant: &str) -> Option<f64> {
    let t = match env {
        "pr2" => [43.88, 35.87, 24.96],
        "centipede" => [72.61, 39.19, 28.95],
        _ => return None,
    };
    match variant {
        "nervenet" => Some(t[0]),
        "mlp" => Some(t[1]),
        "individual" => Some(t[2]),
        _ => None,
    }
}

/// Parameter counts of NerveNet's released checkpoints, where we have them (the paper gives
/// none we could check); a sentence for the table's preamble.
fn reference_counts(env: &str) -> &'static str {
    if env == "centipede" {
        " For scale, NerveNet's released CentipedeSix checkpoints count 71,473 (NerveNet policy, k=64) and 14,176 (MLP policy 64-64), to set beside our nervenet and mlp k=64 rows."
    } else {
        ""
    }
}

/// The task's eval measure and whether lower is better.
fn metric(env: &str) -> (&'static str, bool) {
    if env == "pr2" {
        ("mean_final_distance", true)
    } else {
        ("mean_forward_speed", false)
    }
}

struct Row {
    r: Value,
    curve: Vec<(u64, f64)>,
}

fn load(dir: &Path) -> anyhow::Result<(Value, Vec<Row>)> {
    let sweep: Value = serde_json::from_slice(
        &std::fs::read(dir.join("sweep.json"))
            .with_context(|| format!("{}: not a sweep folder (no sweep.json)", dir.display()))?,
    )
    .with_context(|| format!("{}: sweep.json", dir.display()))?;
    let mut rows = Vec::new();
    let runs = dir.join("runs");
    let mut names: Vec<_> = std::fs::read_dir(&runs)
        .with_context(|| format!("cannot read {}", runs.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    names.sort();
    for run in names {
        let Ok(bytes) = std::fs::read(run.join("result.json")) else {
            continue;
        };
        let r: Value = serde_json::from_slice(&bytes)
            .with_context(|| format!("{}: result.json", run.display()))?;
        let curve = metrics::read(&run.join("metrics.csv"))?
            .into_iter()
            .filter(|m| m.mean_return.is_finite())
            .map(|m| (m.step, m.mean_return))
            .collect();
        rows.push(Row { r, curve });
    }
    Ok((sweep, rows))
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

pub fn report(dir: &Path) -> anyhow::Result<()> {
    let (sweep, rows) = load(dir)?;
    anyhow::ensure!(!rows.is_empty(), "{}: no finished runs yet", dir.display());
    let env = sweep["env"].as_str().unwrap_or("pr2").to_string();
    let (mkey, lower) = metric(&env);
    // results.csv
    let mut csv = String::from(
        "name,variant,k,seed,steps,wall_s,cpu_s,policy_total,total,encoder,propagation,heads,log_std,value,mean_return,metric\n",
    );
    for Row { r, .. } in &rows {
        let p = &r["params"];
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{:.1},{:.1},{},{},{},{},{},{},{},{},{}",
            r["name"].as_str().unwrap_or(""),
            r["variant"].as_str().unwrap_or(""),
            r["k"],
            r["seed"],
            r["steps"],
            f(&r["wall_s"]),
            f(&r["cpu_s"]),
            p["policy_total"],
            p["total"],
            p["encoder"],
            p["propagation"],
            p["heads"],
            p["log_std"],
            p["value"],
            f(&r["eval"]["mean_return"]),
            f(&r["eval"][mkey])
        );
    }
    std::fs::write(dir.join("results.csv"), &csv)
        .with_context(|| format!("cannot write {}", dir.join("results.csv").display()))?;
    // curves.csv: mean, min and max over seeds of the per-iteration mean return.
    let mut curves: BTreeMap<(String, u64, u64), Vec<f64>> = BTreeMap::new();
    for Row { r, curve } in &rows {
        for (step, ret) in curve {
            curves
                .entry((
                    r["variant"].as_str().unwrap_or("").into(),
                    r["k"].as_u64().unwrap_or(0),
                    *step,
                ))
                .or_default()
                .push(*ret);
        }
    }
    let mut c = String::from("variant,k,step,seeds,mean_return,min_return,max_return\n");
    for ((v, k, step), xs) in &curves {
        let (mean, lo, hi) = spread(xs);
        let _ = writeln!(c, "{v},{k},{step},{},{mean},{lo},{hi}", xs.len());
    }
    std::fs::write(dir.join("curves.csv"), c)?;
    let figures = figures(dir, &curves, &rows, mkey)?;
    // Mean over seeds per (variant, k).
    let mut by: BTreeMap<(String, u64), Vec<&Value>> = BTreeMap::new();
    for Row { r, .. } in &rows {
        by.entry((
            r["variant"].as_str().unwrap_or("").into(),
            r["k"].as_u64().unwrap_or(0),
        ))
        .or_default()
        .push(r);
    }
    let mut md = markdown(&sweep, &env, mkey, lower, &by);
    md.push_str("\n## Figures\n\n");
    for (file, caption) in &figures {
        md.push_str(&format!("![{caption}]({file})\n\n{caption}\n\n"));
    }
    std::fs::write(dir.join("report.md"), md)
        .with_context(|| format!("cannot write {}", dir.join("report.md").display()))?;
    println!("{}", dir.join("report.md").display());
    Ok(())
}

type By<'a> = BTreeMap<(String, u64), Vec<&'a Value>>;

/// The mean, minimum and maximum of `xs` (over seeds).
fn spread(xs: &[f64]) -> (f64, f64, f64) {
    let mean = xs.iter().sum::<f64>() / xs.len() as f64;
    let (lo, hi) = xs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(*x), b.max(*x))
        });
    (mean, lo, hi)
}

/// " (97 %)": the mean eval success rate (pr2: final distance within 0.05 m), where the task
/// has one.
fn success(rs: &[&Value]) -> String {
    if rs.iter().all(|r| r["eval"]["success_rate"].is_number()) {
        format!(
            " ({:.0} %)",
            100.0 * mean_of(rs, |r| f(&r["eval"]["success_rate"]))
        )
    } else {
        String::new()
    }
}

/// The mean of `g` over the seeds' results `rs`.
fn mean_of(rs: &[&Value], g: impl Fn(&Value) -> f64) -> f64 {
    rs.iter().map(|r| g(r)).sum::<f64>() / rs.len() as f64
}

fn markdown(sweep: &Value, env: &str, mkey: &str, lower: bool, by: &By) -> String {
    let mut s = String::new();
    let ks: Vec<u64> = {
        let mut v: Vec<u64> = by.keys().map(|(_, k)| *k).collect();
        v.sort_unstable_by(|a, b| b.cmp(a));
        v.dedup();
        v
    };
    let _ = writeln!(s, "# {} sweep\n", sweep["preset"].as_str().unwrap_or("?"));
    let _ = writeln!(
        s,
        "- machine: {}\n- command(s): {}\n- git revision: `{}`\n- {} steps per run; dims {}; variants {}; seeds 1 to {}; {} actors; eval: {} fresh episodes, seed 12345",
        sweep["machine"].as_str().unwrap_or("?"),
        commands(sweep),
        sweep["git_revision"].as_str().unwrap_or("?"),
        sweep["steps"],
        sweep["dims"],
        super::sweep_variants(sweep).join(", "),
        sweep["seeds"],
        sweep["actors"],
        sweep["eval_episodes"]
    );
    let _ = writeln!(s, "{}", completeness(sweep, by));
    let sum = |key: &str| -> f64 { by.values().flatten().map(|r| f(&r[key])).sum() };
    let _ = writeln!(
        s,
        "Training time of the finished runs, summed: **wall {:.2} h, CPU {:.2} h** (learner and actors; eval and describe excluded; a run's time sums its starts).\n",
        sum("wall_s") / 3600.0,
        sum("cpu_s") / 3600.0
    );
    let better = if lower {
        "lower is better"
    } else {
        "higher is better"
    };
    let _ = writeln!(
        s,
        "## Feature reduction: final `{mkey}` by k ({better}; mean over seeds{})\n",
        if lower {
            "; in brackets the success rate, final distance within 0.05 m"
        } else {
            ""
        }
    );
    let _ = write!(s, "| policy |");
    for k in &ks {
        let _ = write!(s, " k={k} |");
    }
    let _ = writeln!(s, "\n|---|{}", "---|".repeat(ks.len()));
    for (v, _, _) in VARIANTS {
        let _ = write!(s, "| {v} |");
        for k in &ks {
            match by.get(&(v.to_string(), *k)) {
                Some(rs) => {
                    let _ = write!(
                        s,
                        " {:.4}{} |",
                        mean_of(rs, |r| f(&r["eval"][mkey])),
                        success(rs)
                    );
                }
                None => {
                    let _ = write!(s, " — |");
                }
            }
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(
        s,
        "\nLearning curves (mean, min and max over seeds of each iteration's mean return): `curves.csv`.\n"
    );
    let _ = writeln!(s, "## The paper's table: parameters, time and result\n");
    let _ = writeln!(
        s,
        "We count every trainable parameter: `policy_total` is the policy without the value net; the action model is the per-joint heads alone (A_u, or the shared output MLP of nervenet). The paper does not define its count.{}\n",
        reference_counts(env)
    );
    let _ = writeln!(
        s,
        "| policy | k | encoder | propagation | heads (action model) | log-std | policy_total | value | wall min / 1M | CPU min / 1M | paper min | {mkey} |\n|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    // Rows in the variants' order, k from large to small.
    let mut rows: Vec<(&(String, u64), &Vec<&Value>)> = by.iter().collect();
    let order = |v: &str| {
        VARIANTS
            .iter()
            .position(|x| x.0 == v)
            .unwrap_or(VARIANTS.len())
    };
    rows.sort_by_key(|((v, k), _)| (order(v), std::cmp::Reverse(*k)));
    for ((v, k), rs) in rows {
        let r = rs[0];
        let p = &r["params"];
        let per_m = 1e6 / f(&r["steps"]).max(1.0);
        let paper = if *k == 64 || v == "individual" {
            paper_minutes(env, v).map_or("—".into(), |m| format!("{m:.2}"))
        } else {
            "—".into()
        };
        let _ = writeln!(
            s,
            "| {v} | {k} | {} | {} | {} | {} | {} | {} | {:.1} | {:.1} | {paper} | {:.4}{} |",
            p["encoder"],
            p["propagation"],
            p["heads"],
            p["log_std"],
            p["policy_total"],
            p["value"],
            mean_of(rs, |r| f(&r["wall_s"])) * per_m / 60.0,
            mean_of(rs, |r| f(&r["cpu_s"])) * per_m / 60.0,
            mean_of(rs, |r| f(&r["eval"][mkey])),
            success(rs)
        );
    }
    let _ = writeln!(
        s,
        "\n## The paper's claims on our numbers\n\nOne result counts as worse than another when its `{mkey}` is {}; each claim names the figure or table that shows it.\n",
        if lower {
            "more than 25 % higher"
        } else {
            "more than 20 % lower"
        }
    );
    for line in claims(by, mkey, lower, &ks) {
        let _ = writeln!(s, "- {line}");
    }
    s
}

/// Every command that ran in the sweep folder, as inline code.
fn commands(sweep: &Value) -> String {
    let list: Vec<String> = match sweep["commands"].as_array() {
        Some(c) => c
            .iter()
            .filter_map(|c| c.as_str())
            .map(String::from)
            .collect(),
        None => vec![sweep["command"].as_str().unwrap_or("?").to_string()],
    };
    list.iter()
        .map(|c| format!("`{c}`"))
        .collect::<Vec<_>>()
        .join(", then ")
}

/// "- runs: n of m finished", naming the sweep's planned runs that have no result yet.
fn completeness(sweep: &Value, by: &By) -> String {
    let planned = super::planned_runs(sweep);
    let done: std::collections::HashSet<&str> = by
        .values()
        .flatten()
        .filter_map(|r| r["name"].as_str())
        .collect();
    let pending: Vec<&str> = planned
        .iter()
        .map(String::as_str)
        .filter(|n| !done.contains(n))
        .collect();
    if pending.is_empty() {
        format!("- runs: all {} finished\n", planned.len())
    } else {
        format!(
            "- runs: **{} of {} finished**; not yet run: {}. Figures and verdicts below use the finished runs only.\n",
            planned.len() - pending.len(),
            planned.len(),
            pending.join(", ")
        )
    }
}

fn claims(by: &By, mkey: &str, lower: bool, ks: &[u64]) -> Vec<String> {
    let m = |v: &str, k: u64| {
        by.get(&(v.to_string(), k))
            .map(|rs| mean_of(rs, |r| f(&r["eval"][mkey])))
    };
    let worse = |a: f64, b: f64| if lower { a > b * 1.25 } else { a < b * 0.8 };
    let (kmax, kmin) = (
        ks.first().copied().unwrap_or(0),
        ks.last().copied().unwrap_or(0),
    );
    let verdict = |ok: bool| if ok { "**holds**" } else { "**does not hold**" };
    let untested =
        |claim: &str, needs: String| format!("{claim}: **not tested** here (needs {needs})");
    let mut out = Vec::new();
    if let (Some(a), Some(b)) = (m("nervenet", kmin), m("nervenet", kmax)) {
        out.push(format!(
            "NerveNet degrades as k shrinks (k={kmin}: {a:.4} vs k={kmax}: {b:.4}): {} (curves-nervenet.png)",
            verdict(worse(a, b))
        ));
    } else {
        out.push(untested(
            "NerveNet degrades as k shrinks",
            format!("nervenet at k={kmin} and k={kmax}"),
        ));
    }
    let top = m("individual", kmax);
    if let (Some(a), Some(b)) = (m("individual", kmin), top) {
        out.push(format!("The per-joint linear controllers do not degrade (k={kmin}: {a:.4} vs k={kmax}: {b:.4}): {} (curves-individual.png)", verdict(!worse(a, b))));
    } else {
        out.push(untested(
            "The per-joint linear controllers do not degrade",
            format!("individual at k={kmin} and k={kmax}"),
        ));
    }
    let pairs: Vec<(u64, f64, f64)> = ks
        .iter()
        .filter_map(|k| Some((*k, m("individual", *k)?, m("individual-mlp-head", *k)?)))
        .collect();
    if !pairs.is_empty() {
        let fails: Vec<String> = pairs
            .iter()
            .filter(|(_, l, h)| worse(*l, *h))
            .map(|(k, l, h)| format!("k={k}: {l:.4} linear vs {h:.4} MLP"))
            .collect();
        let why = if fails.is_empty() {
            String::new()
        } else {
            format!("; worse at {}", fails.join(", "))
        };
        out.push(format!(
            "Linear heads match MLP heads at every k ({} ks compared{why}): {} (heads.png)",
            pairs.len(),
            verdict(fails.is_empty())
        ));
    } else {
        out.push(untested(
            "Linear heads match MLP heads",
            "individual and individual-mlp-head at one k".into(),
        ));
    }
    // The paper's tables set its method at a small k against the others at k=64; we take the
    // smallest k whose `individual` run is no worse than its largest-k run (it still learns).
    let Some(klearn) = ks
        .iter()
        .rev()
        .copied()
        .find(|k| matches!((m("individual", *k), top), (Some(a), Some(b)) if !worse(a, b)))
    else {
        out.push(untested(
            "Fewer parameters and faster training",
            format!("individual at k={kmax} to judge which k still learns"),
        ));
        return out;
    };
    out.push(format!(
        "The smallest k at which `individual` still learns (no worse than at k={kmax}): k={klearn}; the two claims after this one use it"
    ));
    // Each is judged against mlp and nervenet at k_max apart: one can hold and the other not.
    let against = |claim: &str, unit: &str, of: &dyn Fn(&[&Value]) -> f64| {
        let at = |v: &str, k: u64| by.get(&(v.to_string(), k)).map(|rs| of(rs));
        let i = at("individual", klearn)?;
        let parts: Vec<String> = ["mlp", "nervenet"]
            .iter()
            .filter_map(|v| {
                let x = at(v, kmax)?;
                Some(format!(
                    "against {v} k={kmax} ({x:.0}{unit}) {}",
                    verdict(i < x)
                ))
            })
            .collect();
        (!parts.is_empty()).then(|| {
            format!(
                "{claim}: individual k={klearn} ({i:.0}{unit}) {}",
                parts.join(", ")
            )
        })
    };
    out.extend(against(
        "Far fewer parameters (the table's policy_total)",
        "",
        &|rs| f(&rs[0]["params"]["policy_total"]),
    ));
    out.extend(against(
        "Trains faster (the table's wall minutes)",
        " s",
        &|rs| mean_of(rs, |r| f(&r["wall_s"])),
    ));
    out
}

/// Iterations in the learning curves' moving mean: one iteration's mean return covers only
/// the episodes that ended in it, so the raw curves of six k overlap as noise.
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

type Curves = BTreeMap<(String, u64, u64), Vec<f64>>;

/// The feature-reduction figure per policy (learning curves across k, mean and min–max over
/// seeds) and the linear-head figure (final eval measure by k, linear against MLP heads).
fn figures(
    dir: &Path,
    curves: &Curves,
    rows: &[Row],
    mkey: &str,
) -> anyhow::Result<Vec<(String, String)>> {
    let mut out = Vec::new();
    for (v, _, _) in VARIANTS {
        let mut series: BTreeMap<u64, Vec<(f64, f64, f64, f64)>> = BTreeMap::new();
        for ((cv, k, step), xs) in curves {
            if cv == v {
                let (mean, lo, hi) = spread(xs);
                series
                    .entry(*k)
                    .or_default()
                    .push((*step as f64, mean, lo, hi));
            }
        }
        for points in series.values_mut() {
            *points = moving_mean(points, SMOOTH);
        }
        if series.is_empty() {
            continue;
        }
        let s: Vec<super::plot::Series> = series
            .into_iter()
            .rev()
            .map(|(k, points)| super::plot::Series {
                label: format!("k={k}"),
                points,
            })
            .collect();
        let file = format!("curves-{v}.png");
        super::plot::lines(
            &dir.join(&file),
            &format!("{v}: mean return per iteration across k ({SMOOTH}-iteration moving mean)"),
            ("env steps", &|x| super::plot::short(*x)),
            "mean episode return",
            &s,
        )?;
        out.push((file, format!("Feature reduction, {v}: learning curves for each k (line: mean over seeds; band: min to max over seeds; both a moving mean over {SMOOTH} iterations).")));
    }
    let mut heads = Vec::new();
    for (v, label) in [
        ("individual", "linear heads A_u"),
        ("individual-mlp-head", "MLP heads"),
    ] {
        let mut by_k: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
        for Row { r, .. } in rows.iter().filter(|r| r.r["variant"] == v) {
            by_k.entry(r["k"].as_u64().unwrap_or(0))
                .or_default()
                .push(f(&r["eval"][mkey]));
        }
        let points = by_k
            .into_iter()
            .map(|(k, xs)| {
                let (mean, lo, hi) = spread(&xs);
                ((k as f64).log2(), mean, lo, hi)
            })
            .collect();
        heads.push(super::plot::Series {
            label: label.into(),
            points,
        });
    }
    if heads.iter().any(|s| !s.points.is_empty()) {
        let file = "heads.png".to_string();
        super::plot::lines(
            &dir.join(&file),
            &format!("individual: linear against MLP heads ({mkey})"),
            ("k (log scale)", &|x| {
                // Ticks fall between the k's too; label the powers of two only.
                if (x - x.round()).abs() < 1e-6 {
                    format!("{}", 2f64.powf(x.round()))
                } else {
                    String::new()
                }
            }),
            mkey,
            &heads,
        )?;
        out.push((file, format!("Linear heads: the final `{mkey}` of `individual` with linear heads A_u and with MLP heads, by k.")));
    }
    Ok(out)
}
