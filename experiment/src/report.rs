//! `report DIR`: the sweep's report, rebuilt from its folder without retraining: `report.md`
//! with `results.csv` (one row per run), `summary.csv` (per variant and k, over seeds) and
//! `curves.csv` beside it, and the PNG figures.

use super::run_files::{RunResult, read_json};
use super::stats::{Better, summary};
use anyhow::Context;
use ganglion_common::metrics;
use serde_json::Value;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A task's eval measure and the verdict rule's margin on it.
#[derive(Clone, Copy)]
pub struct Task {
    pub mkey: &'static str,
    pub better: Better,
    /// Relative margin of "worse" (0.25: 25 % worse than the reference's mean).
    pub margin: f64,
}

impl Task {
    pub fn of(env: &str) -> Task {
        if env == "pr2" {
            Task {
                mkey: "mean_final_distance",
                better: Better::Lower,
                margin: 0.25,
            }
        } else {
            Task {
                mkey: "mean_forward_speed",
                better: Better::Higher,
                margin: 0.2,
            }
        }
    }
}

/// A finished run, its learning curve (step, mean return of the iteration) and its PPO steps.
pub struct Row {
    pub r: RunResult,
    pub curve: Vec<(u64, f64)>,
    pub steps: super::health::Steps,
}

/// The finished runs under `dir/runs/`, by name: every `runs/<name>/result.json`.
/// Their `untimed` is unset: the sweep's timing exclusions are the report's business.
pub fn finished(dir: &Path) -> anyhow::Result<Vec<RunResult>> {
    Ok(result_paths(dir)?
        .into_iter()
        .map(|p| read_json::<RunResult>(&p.join("result.json")))
        .collect::<anyhow::Result<Vec<_>>>()?
        .into_iter()
        .flatten()
        .collect())
}

fn result_paths(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let runs = dir.join("runs");
    if !runs.exists() {
        return Ok(Vec::new());
    }
    let mut names: Vec<PathBuf> = std::fs::read_dir(&runs)
        .with_context(|| format!("cannot read {}", runs.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("result.json").exists())
        .collect();
    names.sort();
    Ok(names)
}

/// The sweep's record and its finished runs, with the runs that `timing-exclusions.toml` lists
/// marked untimed.
fn load(dir: &Path) -> anyhow::Result<(Value, Vec<Row>)> {
    let sweep: Value = read_json(&dir.join("sweep.json"))?
        .with_context(|| format!("{}: not a sweep folder (no sweep.json)", dir.display()))?;
    let exclusions = super::timing::Exclusions::read(dir)?;
    let mut rows = Vec::new();
    for run in result_paths(dir)? {
        let Some(r) = read_json::<RunResult>(&run.join("result.json"))? else {
            continue;
        };
        let m = metrics::last_per_iteration(metrics::read(&run.join("metrics.csv"))?);
        let steps = super::health::Steps::of(&m);
        let curve = m
            .into_iter()
            .filter(|m| m.mean_return.is_finite())
            .map(|m| (m.step, m.mean_return))
            .collect();
        rows.push(Row { r, curve, steps });
    }
    let planned = super::sweep::planned_runs(&sweep);
    exclusions.apply(
        rows.iter_mut().map(|row| &mut row.r).collect(),
        &planned,
        dir,
    )?;
    Ok((sweep, rows))
}

/// The finished runs of each (variant, k).
pub type By<'a> = BTreeMap<(String, u64), Vec<&'a RunResult>>;

/// Groups runs by (variant, k), in the order given.
pub fn by_cell<'a>(runs: impl IntoIterator<Item = &'a RunResult>) -> By<'a> {
    let mut by: By = BTreeMap::new();
    for r in runs {
        by.entry((r.variant.clone(), r.k)).or_default().push(r);
    }
    by
}

pub fn report(dir: &Path) -> anyhow::Result<()> {
    let (sweep, rows) = load(dir)?;
    anyhow::ensure!(!rows.is_empty(), "{}: no finished runs yet", dir.display());
    let env = sweep["env"].as_str().unwrap_or("pr2").to_string();
    let task = Task::of(&env);
    let by = by_cell(rows.iter().map(|row| &row.r));
    let steps = rows
        .iter()
        .map(|row| (row.r.name.clone(), row.steps.clone()))
        .collect();
    let health = super::health::by_cell(&by, &steps);
    write(dir, "results.csv", &results_csv(&rows, task.mkey))?;
    write(dir, "summary.csv", &summary_csv(&by, &health, task.mkey))?;
    let curves = super::figures::curves(&rows);
    write(dir, "curves.csv", &super::figures::curves_csv(&curves))?;
    let figures = super::figures::draw(dir, &curves, &by, task)?;
    let mut md = super::tables::header(&sweep, &by);
    md.push_str(&super::claims::rule(task));
    md.push_str(&super::tables::feature_reduction(&by, &health, task));
    md.push_str(&super::health::section(&health, &super::tables::order(&by)));
    md.push_str(&super::tables::paper_table(&env, &by, &health, task));
    md.push_str(&super::tables::revisions(&by));
    md.push_str(&super::claims::section(&by, task, paper_reduction(&env)));
    md.push_str("\n## Figures\n\n");
    for (file, caption) in &figures {
        let _ = write!(md, "![{caption}]({file})\n\n{caption}\n\n");
    }
    write(dir, "report.md", &md)?;
    println!("{}", dir.join("report.md").display());
    Ok(())
}

/// One sweep folder's verdicts, as a column pair of the cross-schedule table.
struct Judged {
    env: String,
    verdicts: Vec<(String, super::stats::Rule, super::claims::Verdict)>,
    /// (finished, planned) runs when the grid is not complete yet.
    partial: Option<(usize, usize)>,
}

/// `d`'s verdicts, checked to be a sweep of schedule `want`; `None` when no run has finished.
fn judge(d: &Path, want: &str) -> anyhow::Result<Option<Judged>> {
    let (sweep, rows) = load(d).map_err(|e| anyhow::anyhow!("--cross {e:#}"))?;
    let schedule = sweep["lr_schedule"].as_str().unwrap_or("linear");
    anyhow::ensure!(
        schedule == want,
        "--cross {}: its runs use lr_schedule {schedule:?}, and this column is {want:?} (pairs are LINEAR,ADAPTIVE)",
        d.display()
    );
    if rows.is_empty() {
        return Ok(None);
    }
    let env = sweep["env"].as_str().unwrap_or("pr2").to_string();
    let by = by_cell(rows.iter().map(|row| &row.r));
    let verdicts = super::claims::verdicts(&by, Task::of(&env));
    let planned = super::sweep::planned_runs(&sweep).len();
    let partial = (rows.len() < planned).then_some((rows.len(), planned));
    Ok(Some(Judged {
        env,
        verdicts,
        partial,
    }))
}

/// `report --cross LINEAR,ADAPTIVE …`: prints [`cross_table`].
pub fn cross_schedule(dirs: &[PathBuf]) -> anyhow::Result<()> {
    print!("{}", cross_table(dirs)?);
    Ok(())
}

/// Per pair of sweeps of one task, every claim's verdict under each schedule and each rule, and
/// **robust** where all four agree on complete grids. A grid still running gives its verdicts
/// so far, with its run count beside each.
pub fn cross_table(dirs: &[PathBuf]) -> anyhow::Result<String> {
    anyhow::ensure!(
        !dirs.is_empty() && dirs.len().is_multiple_of(2),
        "--cross takes pairs of sweep folders, LINEAR,ADAPTIVE; got {}",
        dirs.len()
    );
    let mut md = String::from(
        "| task | claim | linear, symmetric (primary) | linear, one-sided | adaptive, symmetric (primary) | adaptive, one-sided | |\n|---|---|---|---|---|---|---|\n",
    );
    for pair in dirs.chunks(2) {
        let linear = judge(&pair[0], "linear")?
            .with_context(|| format!("--cross {}: no finished runs", pair[0].display()))?;
        let adaptive = judge(&pair[1], "adaptive")?;
        if let Some(a) = &adaptive {
            anyhow::ensure!(
                linear.env == a.env,
                "--cross {},{}: a pair must be of one task ({} and {})",
                pair[0].display(),
                pair[1].display(),
                linear.env,
                a.env
            );
        }
        let mut names: Vec<&String> = Vec::new();
        for (n, _, _) in &linear.verdicts {
            if !names.contains(&n) {
                names.push(n);
            }
        }
        for name in names {
            let cells: Vec<CrossCell> = [Some(&linear), adaptive.as_ref()]
                .into_iter()
                .flat_map(|j| {
                    super::stats::Rule::ALL
                        .into_iter()
                        .map(move |rule| cross_cell(j, name, rule))
                })
                .collect();
            let robust = cells.iter().all(|c| {
                c.complete
                    && c.word == cells[0].word
                    && !["—", "not tested"].contains(&c.word.as_str())
            });
            let words: Vec<&str> = cells.iter().map(|c| c.shown.as_str()).collect();
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} |",
                linear.env,
                name.replace(" | ", ", "),
                words.join(" | "),
                if robust { "**robust**" } else { "" }
            );
        }
    }
    Ok(md)
}

/// One cell of the cross-schedule table.
struct CrossCell {
    /// The verdict's word; "not started" when its grid has no finished run.
    word: String,
    /// The word as the table shows it: with the run count of a grid still running.
    shown: String,
    /// Whether its grid is complete.
    complete: bool,
}

/// The claim `name`'s verdict under `rule` in `j`.
fn cross_cell(j: Option<&Judged>, name: &str, rule: super::stats::Rule) -> CrossCell {
    let Some(j) = j else {
        let word = "not started".to_string();
        return CrossCell {
            shown: word.clone(),
            word,
            complete: false,
        };
    };
    let word = j
        .verdicts
        .iter()
        .find(|(n, r, _)| n == name && *r == rule)
        .map_or("—".to_string(), |(_, _, v)| v.short().to_string());
    let shown = match j.partial {
        Some((n, m)) => format!("{word} (so far: {n} of {m} runs)"),
        None => word.clone(),
    };
    CrossCell {
        word,
        shown,
        complete: j.partial.is_none(),
    }
}

/// The paper's parameter reduction of its method against its opponents, in per cent
/// (Tables 1 and 2).
pub fn paper_reduction(env: &str) -> Option<f64> {
    match env {
        "pr2" => Some(99.67),
        "centipede" => Some(99.86),
        _ => None,
    }
}

fn write(dir: &Path, name: &str, text: &str) -> anyhow::Result<()> {
    let path = dir.join(name);
    std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// A number for a CSV cell: empty when unknown.
fn cell(x: Option<f64>) -> String {
    x.filter(|x| x.is_finite())
        .map_or(String::new(), |x| format!("{x}"))
}

/// One row per run; `timed` says whether its times count (`timing::quiet`).
fn results_csv(rows: &[Row], mkey: &str) -> String {
    let mut csv = String::from(
        "name,variant,obs,k,seed,steps,revision,wall_s,cpu_s,others_share,timed,policy_total,total,encoder,propagation,heads,log_std,value,mean_return,metric\n",
    );
    for Row { r, .. } in rows {
        let p = &r.params;
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{:.1},{:.1},{},{},{},{},{},{},{},{},{},{},{}",
            r.name,
            r.variant,
            r.obs(),
            r.k,
            r.seed,
            r.steps,
            r.revision(),
            r.wall_s,
            r.cpu_s,
            cell(r.others_share),
            super::timing::quiet(r),
            p.policy_total,
            p.total,
            p.encoder,
            p.propagation,
            p.heads,
            p.log_std,
            p.value,
            r.eval.mean_return,
            r.metric(mkey)
        );
    }
    csv
}

/// Per (variant, k): the seeds, mean, sample sd and 95 % Student-t interval of the measure,
/// and its PPO health.
fn summary_csv(by: &By, health: &super::health::HealthBy, mkey: &str) -> String {
    let mut csv = String::from(
        "variant,k,n,mean,sd,ci95_lo,ci95_hi,seed_values,median_approx_kl,median_kl_batch,median_clip_frac,large_kl_share\n",
    );
    for ((v, k), rs) in by {
        let xs: Vec<f64> = rs.iter().map(|r| r.metric(mkey)).collect();
        let s = summary(&xs);
        let values: Vec<String> = xs.iter().map(|x| format!("{x}")).collect();
        let h = health.get(&(v.clone(), *k));
        let _ = writeln!(
            csv,
            "{v},{k},{},{},{},{},{},{},{},{},{},{}",
            s.n,
            s.mean,
            cell(Some(s.sd)),
            cell(Some(s.mean - s.half_width)),
            cell(Some(s.mean + s.half_width)),
            values.join(" "),
            cell(h.map(|h| h.median_kl)),
            cell(h.map(|h| h.median_kl_batch)),
            cell(h.map(|h| h.median_clip)),
            cell(h.map(|h| h.large_share)),
        );
    }
    csv
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run_files::sample;

    /// A pr2 sweep folder of schedule `schedule` planning 3 seeds × k ∈ {64, 2} × the four
    /// variants, of which seeds up to `done` have finished.
    fn sweep(name: &str, schedule: &str, done: u64) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("ganglion-cross-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut planned = Vec::new();
        for seed in 1..=3 {
            for k in [64, 2] {
                for (v, _, _) in crate::preset::VARIANTS {
                    let distance = if k == 2 { 0.3 } else { 0.05 } + 0.01 * seed as f64;
                    let r = sample(v, k, seed, distance, 60.0);
                    planned.push(r.name.clone());
                    if seed <= done {
                        let run = dir.join("runs").join(&r.name);
                        std::fs::create_dir_all(&run).expect("mkdir");
                        let json = serde_json::to_string(&r).expect("json");
                        std::fs::write(run.join("result.json"), json).expect("write");
                        let csv = format!("{}\n", metrics::header());
                        std::fs::write(run.join("metrics.csv"), csv).expect("write");
                    }
                }
            }
        }
        let record = serde_json::json!({"env": "pr2", "lr_schedule": schedule, "runs": planned});
        std::fs::write(dir.join("sweep.json"), record.to_string()).expect("write");
        dir
    }

    #[test]
    fn a_grid_still_running_gives_its_verdicts_so_far_and_nothing_robust() {
        let linear = sweep("linear", "linear", 3);
        let running =
            cross_table(&[linear.clone(), sweep("running", "adaptive", 1)]).expect("table");
        assert!(running.contains("(so far: 8 of 24 runs)"), "{running}");
        assert!(!running.contains("**robust**"), "{running}");
        let complete = cross_table(&[linear, sweep("complete", "adaptive", 3)]).expect("table");
        assert!(!complete.contains("so far"), "{complete}");
        assert!(complete.contains("**robust**"), "{complete}");
    }
}
