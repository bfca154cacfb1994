//! The report's header and tables: the sweep's record, the result per (variant, k) with its
//! 95 % interval and every seed's value, the paper's Tables 1 and 2, and the revisions.

use super::health::{HealthBy, mark};
use super::preset::VARIANTS;
use super::report::{By, Task};
use super::run_files::RunResult;
use super::stats::{Summary, summary};
use super::timing::{BUSY_SHARE, left_out, minutes};
use serde_json::Value;
use std::fmt::Write as _;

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
/// none we could check): CentipedeSix, NerveNet k=64 and the MLP policy 64-64.
fn reference_count(env: &str, variant: &str, k: u64) -> Option<usize> {
    match (env, variant, k) {
        ("centipede", "nervenet", 64) => Some(71_473),
        ("centipede", "mlp", 64) => Some(14_176),
        _ => None,
    }
}

/// "0.0123 ± 0.0040": the mean and the half-width of its 95 % interval; "0.0123 (1 seed)"
/// when one seed cannot give an interval.
pub fn pm(s: &Summary, decimals: usize) -> String {
    if s.half_width.is_finite() {
        format!("{:.decimals$} ± {:.decimals$}", s.mean, s.half_width)
    } else {
        format!("{:.decimals$} ({} seed)", s.mean, s.n)
    }
}

/// Decimals for the task's measure: metres to the tenth of a millimetre, speeds to cm/s.
pub fn decimals(task: Task) -> usize {
    if task.mkey == "mean_final_distance" {
        4
    } else {
        3
    }
}

/// The cells in the tables' order: variants in `VARIANTS` order, k from large to small.
pub fn order(by: &By) -> Vec<(String, u64)> {
    ordered(by)
        .into_iter()
        .map(|(key, _)| key.clone())
        .collect()
}

/// Variants in `VARIANTS` order, k from large to small.
fn ordered<'a, 'b>(by: &'b By<'a>) -> Vec<(&'b (String, u64), &'b Vec<&'a RunResult>)> {
    let order = |v: &str| {
        VARIANTS
            .iter()
            .position(|x| x.0 == v)
            .unwrap_or(VARIANTS.len())
    };
    let mut rows: Vec<_> = by.iter().collect();
    rows.sort_by_key(|((v, k), _)| (order(v), std::cmp::Reverse(*k)));
    rows
}

pub fn ks(by: &By) -> Vec<u64> {
    let mut v: Vec<u64> = by.keys().map(|(_, k)| *k).collect();
    v.sort_unstable_by(|a, b| b.cmp(a));
    v.dedup();
    v
}

pub fn header(sweep: &Value, by: &By) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# {} sweep\n", sweep["preset"].as_str().unwrap_or("?"));
    let obs: Vec<&str> = {
        let mut v: Vec<&str> = by.values().flatten().map(|r| r.obs()).collect();
        v.sort_unstable();
        v.dedup();
        v
    };
    let _ = writeln!(
        s,
        "- machine: {}\n- command(s): {}\n- task {}, observation set `{}`; {} steps per run; lr schedule {}; dims {}; variants {}; {}; {} actors; eval: {} fresh episodes, seed {}",
        sweep["machine"].as_str().unwrap_or("?"),
        commands(sweep),
        sweep["env"].as_str().unwrap_or("?"),
        obs.join("`, `"),
        sweep["steps"],
        sweep["lr_schedule"].as_str().unwrap_or("linear"),
        sweep["dims"],
        super::sweep::sweep_variants(sweep).join(", "),
        seeds_per_cell(sweep, by),
        sweep["actors"],
        sweep["eval_episodes"],
        eval_seeds(by)
    );
    let _ = writeln!(s, "{}", completeness(sweep, by));
    let runs: Vec<&&RunResult> = by.values().flatten().collect();
    let _ = writeln!(
        s,
        "Training time of the finished runs, summed: **wall {:.2} h, CPU {:.2} h** (learner and actors; eval and describe excluded; a run's time sums its starts).\n",
        runs.iter().map(|r| r.wall_s).sum::<f64>() / 3600.0,
        runs.iter().map(|r| r.cpu_s).sum::<f64>() / 3600.0
    );
    s
}

/// The runs' eval seeds: those their `result.json` records, and 12345 for runs from before it
/// was recorded (the runner's seed then, hard-coded).
fn eval_seeds(by: &By) -> String {
    let mut seeds: Vec<u64> = by
        .values()
        .flatten()
        .map(|r| r.eval.seed.unwrap_or(super::runner::EVAL_SEED))
        .collect();
    seeds.sort_unstable();
    seeds.dedup();
    let list: Vec<String> = seeds.iter().map(u64::to_string).collect();
    list.join(", ")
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

/// "3 seeds per cell", or "3 to 5 seeds per cell" when some cells have more seeds.
fn seeds_per_cell(sweep: &Value, by: &By) -> String {
    let counts = by.values().map(Vec::len);
    match (counts.clone().min(), counts.max()) {
        (Some(1), Some(1)) => "1 seed per cell".to_string(),
        (Some(lo), Some(hi)) if lo == hi => format!("{lo} seeds per cell"),
        (Some(lo), Some(hi)) => {
            format!("{lo} to {hi} seeds per cell (the tables give each cell's count)")
        }
        _ => format!("seeds 1 to {} planned", sweep["seeds"]),
    }
}

/// "- runs: n of m finished", naming the sweep's planned runs that have no result yet.
fn completeness(sweep: &Value, by: &By) -> String {
    let planned = super::sweep::planned_runs(sweep);
    let done: std::collections::HashSet<&str> =
        by.values().flatten().map(|r| r.name.as_str()).collect();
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

/// The measure of each run of `rs`.
pub fn values(rs: &[&RunResult], task: Task) -> Vec<f64> {
    rs.iter().map(|r| r.metric(task.mkey)).collect()
}

/// The final measure by k (mean ± 95 % interval), then every (variant, k) with its seeds.
pub fn feature_reduction(by: &By, health: &HealthBy, task: Task) -> String {
    let mut s = String::new();
    let ks = ks(by);
    let d = decimals(task);
    let better = match task.better {
        super::stats::Better::Lower => "lower is better",
        super::stats::Better::Higher => "higher is better",
    };
    let _ = writeln!(
        s,
        "## Feature reduction: final `{}` by k\n\n{better}; each cell is the mean over seeds ± the half-width of its 95 % confidence interval (Student t with n − 1 degrees of freedom over the seeds' values; one seed gives no interval).\n",
        task.mkey
    );
    let _ = write!(s, "| policy |");
    for k in &ks {
        let _ = write!(s, " k={k} |");
    }
    let _ = writeln!(s, "\n|---|{}", "---|".repeat(ks.len()));
    for (v, _, _) in VARIANTS {
        if !by.keys().any(|(bv, _)| bv == v) {
            continue;
        }
        let _ = write!(s, "| {v} |");
        for k in &ks {
            match by.get(&(v.to_string(), *k)) {
                Some(rs) => {
                    let m = mark(health, v, *k);
                    let _ = write!(s, " {}{m} |", pm(&summary(&values(rs, task)), d));
                }
                None => {
                    let _ = write!(s, " — |");
                }
            }
        }
        let _ = writeln!(s);
    }
    s.push_str(&per_seed(by, task));
    let _ = writeln!(
        s,
        "\n{} marks a cell whose PPO updates were large (see PPO health). The same per (variant, k): `summary.csv`; per run: `results.csv`.\n",
        super::health::MARK
    );
    s
}

/// Every (variant, k): seeds, mean, interval, sd and each seed's value.
fn per_seed(by: &By, task: Task) -> String {
    let mut s = String::new();
    let d = decimals(task);
    let _ = writeln!(
        s,
        "\n| policy | k | seeds | mean | 95 % CI | sd | every seed's value (seed: value){} |\n|---|---|---|---|---|---|---|",
        if task.mkey == "mean_final_distance" {
            "; success rate within 0.05 m"
        } else {
            ""
        }
    );
    for ((v, k), rs) in ordered(by) {
        let sm = summary(&values(rs, task));
        let ci = if sm.half_width.is_finite() {
            format!(
                "[{:.d$}, {:.d$}]",
                sm.mean - sm.half_width,
                sm.mean + sm.half_width
            )
        } else {
            "—".into()
        };
        let seeds: Vec<String> = rs
            .iter()
            .map(|r| {
                let ok = r
                    .eval
                    .success_rate
                    .map_or(String::new(), |x| format!(" ({:.0} %)", 100.0 * x));
                format!("{}: {:.d$}{ok}", r.seed, r.metric(task.mkey))
            })
            .collect();
        let sd = if sm.sd.is_finite() {
            format!("{:.d$}", sm.sd)
        } else {
            "—".into()
        };
        let _ = writeln!(
            s,
            "| {v} | {k} | {} | {:.d$} | {ci} | {sd} | {} |",
            sm.n,
            sm.mean,
            seeds.join(", ")
        );
    }
    s
}

/// Tables 1 and 2: parameters by component beside the reference counts, wall and CPU minutes
/// per 1M steps beside the paper's, and the result, each with its 95 % interval.
pub fn paper_table(env: &str, by: &By, health: &HealthBy, task: Task) -> String {
    let mut s = String::new();
    let all: Vec<&RunResult> = by.values().flatten().copied().collect();
    let _ = writeln!(s, "## The paper's table: parameters, time and result\n");
    let _ = writeln!(
        s,
        "Exact parameter counts by component from the policy's layout: `policy_total` is the policy without the value net; the heads are the per-joint action models alone (A_u, or the shared output MLP of nervenet). The paper gives no counts we could check; the reference column holds those of NerveNet's released CentipedeSix checkpoints where we have them.\n"
    );
    let _ = writeln!(
        s,
        "Times are minutes per 1M env steps (mean ± 95 % interval over seeds) of `train` alone, learner and actors, and use only the runs during which other processes used under {:.0} % of the machine's CPU (`/proc/stat`) and that `{}` does not list: {}.\n",
        100.0 * BUSY_SHARE,
        super::timing::EXCLUSIONS_FILE,
        left_out(&all)
    );
    let d = decimals(task);
    let _ = writeln!(
        s,
        "| policy | k | encoder | propagation | heads | log-std | policy_total | reference count | value | wall min / 1M | CPU min / 1M | paper min | {} |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        task.mkey
    );
    for ((v, k), rs) in ordered(by) {
        let p = &rs[0].params;
        let time = |secs: fn(&RunResult) -> f64| {
            let xs = minutes(rs, secs);
            if xs.is_empty() {
                "— (none timed)".to_string()
            } else {
                pm(&summary(&xs), 1)
            }
        };
        let paper = if *k == 64 || v == "individual" {
            paper_minutes(env, v).map_or("—".into(), |m| format!("{m:.2}"))
        } else {
            "—".into()
        };
        let reference = reference_count(env, v, *k).map_or("—".into(), |n| n.to_string());
        let _ = writeln!(
            s,
            "| {v} | {k} | {} | {} | {} | {} | {} | {reference} | {} | {} | {} | {paper} | {}{} |",
            p.encoder,
            p.propagation,
            p.heads,
            p.log_std,
            p.policy_total,
            p.value,
            time(|r| r.wall_s),
            time(|r| r.cpu_s),
            pm(&summary(&values(rs, task)), d),
            mark(health, v, *k)
        );
    }
    s
}

/// The binaries' revisions: one line when every run shares one, else each run's.
pub fn revisions(by: &By) -> String {
    let mut runs: Vec<&&RunResult> = by.values().flatten().collect();
    runs.sort_by(|a, b| a.name.cmp(&b.name));
    let mut revs: Vec<&str> = runs.iter().map(|r| r.revision()).collect();
    revs.sort_unstable();
    revs.dedup();
    if revs.len() == 1 {
        return format!(
            "\nEvery run was trained by binaries of revision `{}`.\n\n",
            revs[0]
        );
    }
    let mut s = format!(
        "\n## Revisions\n\nThe runs were trained by binaries of {} revisions (continued with `--allow-revision`):\n\n| run | revision |\n|---|---|\n",
        revs.len()
    );
    for r in runs {
        let _ = writeln!(s, "| {} | `{}` |", r.name, r.revision());
    }
    s.push('\n');
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::by_cell;
    use crate::run_files::sample;
    use std::collections::BTreeMap;

    #[test]
    fn the_header_counts_the_seeds_each_cell_has() {
        let runs: Vec<RunResult> = (1..=5)
            .map(|s| sample("mlp", 64, s, 0.01, 60.0))
            .chain((1..=3).map(|s| sample("individual", 16, s, 0.01, 60.0)))
            .collect();
        let mut by = by_cell(&runs);
        let sweep = serde_json::json!({"seeds": 5});
        assert_eq!(
            seeds_per_cell(&sweep, &by),
            "3 to 5 seeds per cell (the tables give each cell's count)"
        );
        by.remove(&("mlp".to_string(), 64));
        assert_eq!(seeds_per_cell(&sweep, &by), "3 seeds per cell");
        let one = by_cell(&runs[..1]);
        assert_eq!(seeds_per_cell(&sweep, &one), "1 seed per cell");
        assert_eq!(
            seeds_per_cell(&sweep, &BTreeMap::new()),
            "seeds 1 to 5 planned"
        );
    }
}
