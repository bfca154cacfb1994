//! `experiment`: the paper's sweeps as one resumable command that outlives a machine, and
//! `report`.
//!
//! For every seed, k and policy variant it runs `train` (through the normal actor/learner
//! pipeline, recordings off), then `eval` and `describe`, with binaries pinned in the sweep
//! folder so a rebuild never swaps them mid-sweep. A run trains in `work/<name>/` (checkpoints;
//! git-ignored, as are the pinned binaries in `bin/`) and, once finished, its small outputs are
//! published into `runs/<name>/`, which is what gets committed: a run with a
//! `runs/<name>/result.json` is finished and skipped; a work folder without one is resumed from
//! its newest checkpoint, or started again when it has none (its checkpoints stayed on another
//! machine). Each run's wall and CPU time (learner and actors, `getrusage`), the CPU time other
//! processes of the machine used meanwhile (`/proc/stat`) and its binary's revision are summed
//! across starts in `time.json`.

mod claims;
mod figures;
mod health;
mod plan;
pub mod plot;
mod preset;
mod report;
mod revision;
mod run_files;
mod runner;
mod stats;
mod sweep;
mod tables;
mod timing;

pub use report::{cross_schedule, report};

use anyhow::Context;
use ganglion_common::signals;
use preset::{Run, VARIANTS, dedup_keep_order, preset, runs, variant_indices};
use run_files::{RunResult, read_json, write_json};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// `experiment`'s command line.
#[derive(clap::Args)]
pub struct ExperimentArgs {
    /// paper-pr2, paper-centipede, pr2-jacobian, paper-pr2-adaptive and
    /// paper-centipede-adaptive (the paper's grids under NerveNet's adaptive lr schedule), or
    /// mini (2 dims, 2 seeds, 4096 steps: a smoke test). Not with --run, which reads the
    /// sweep folder's.
    #[arg(long, required_unless_present = "run", conflicts_with = "run")]
    pub preset: Option<String>,
    /// Feature dims, comma-separated [default: the preset's; paper-*: 64,16,4,2; pr2-jacobian:
    /// 64,4,2; mini: 4,2].
    #[arg(long, value_delimiter = ',')]
    pub dims: Option<Vec<usize>>,
    /// Seeds 1 to N of every (variant, k) [default: the preset's; 3, mini 2]. A larger N in
    /// the same folder adds seeds N+1… beside the finished ones.
    #[arg(long)]
    pub seeds: Option<usize>,
    /// Env steps per run [default: 1000000; mini: 4096].
    #[arg(long)]
    pub steps: Option<u64>,
    /// Sweep folder; running the same command again continues it, on any machine that has
    /// its committed runs [default: recordings/experiment-<preset>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Actor processes per run.
    #[arg(long, default_value_t = 2)]
    pub actors: usize,
    /// Only these policy variants, comma-separated: mlp, nervenet, individual-mlp-head,
    /// individual [default: the preset's]. Running again with other dims, seeds or variants in
    /// the same folder adds their runs to the sweep (same preset and steps).
    #[arg(long, value_delimiter = ',')]
    pub variants: Option<Vec<String>>,
    /// Continue with binaries of another revision than the sweep's runs were trained with (the
    /// report then lists the revision of every run). Without it, such a sweep is refused and
    /// the commands that build the recorded revision are printed.
    #[arg(long)]
    pub allow_revision: bool,
    /// Set the sweep folder up (its record and pinned binaries) and print, instead of running
    /// them, one shell command per unfinished run. Each trains, evaluates and publishes one run
    /// folder and touches nothing else, so the lines can go to a Slurm array, GNU `parallel`
    /// or `xargs -P`; `report DIR` then reports whatever runs exist.
    #[arg(long, conflicts_with = "run")]
    pub plan: bool,
    /// Run only this run of the sweep in --out (set up by --plan or an earlier sweep), with
    /// its pinned binaries: what --plan's lines do.
    #[arg(long, requires = "out")]
    pub run: Option<String>,
}

/// What a sweep folder holds that git must never see: the pinned binaries and the runs' work
/// folders (checkpoints).
const GITIGNORE: &str = "# Written by `ganglion-learner experiment`: binaries and checkpoints stay out of git.\nbin/\nwork/\n";

pub fn experiment(a: ExperimentArgs) -> anyhow::Result<()> {
    if let (Some(name), Some(out)) = (&a.run, &a.out) {
        return plan::run_one(out, name);
    }
    let preset_name = a.preset.clone().context("--preset is required")?;
    let p = preset(&preset_name)?;
    let mut dims = a.dims.clone().unwrap_or_else(|| p.dims.clone());
    dedup_keep_order(&mut dims);
    anyhow::ensure!(
        !dims.is_empty() && dims.iter().all(|k| *k >= 1),
        "--dims must list feature dims ≥ 1"
    );
    let seeds = a.seeds.unwrap_or(p.seeds);
    anyhow::ensure!(seeds >= 1, "--seeds must be at least 1");
    let mut variants = variant_indices(a.variants.as_deref(), &p.variants)?;
    dedup_keep_order(&mut variants);
    let steps = a.steps.unwrap_or(p.steps);
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("recordings").join(format!("experiment-{preset_name}")));
    let all = runs(&dims, seeds, &variants);
    let argv: Vec<String> = std::env::args().collect();
    let command = argv.join(" ");
    let names: Vec<&str> = variants.iter().map(|v| VARIANTS[*v].0).collect();
    let new = json!({
        "preset": preset_name, "env": p.env.name(), "obs": p.obs, "dims": dims, "seeds": seeds,
        "lr_schedule": p.lr_schedule.map(|s| s.name()),
        "steps": steps, "variants": names, "actors": a.actors, "eval_episodes": p.eval_episodes,
        "command": command, "commands": [command],
        "runs": all.iter().map(|r| r.name.as_str()).collect::<Vec<_>>(),
        "machine": sweep::machine(), "ganglion_version": ganglion_common::VERSION,
    });
    // Nothing is written before the folder's record and binaries are known to fit.
    let old: Option<Value> = read_json(&out.join("sweep.json"))?;
    if let Some(old) = &old {
        sweep::extend_sweep(&out, old.clone(), &new)?;
    }
    let recorded = recorded_revisions(&out, old.as_ref())?;
    let bins = revision::pin(&out, &recorded, a.allow_revision, &argv)?;
    let mut new = new;
    new["revisions"] = json!([bins.revision]);
    let record = match old {
        Some(old) => sweep::extend_sweep(&out, old, &new)?,
        None => new,
    };
    std::fs::create_dir_all(out.join("runs"))
        .with_context(|| format!("cannot create {}", out.display()))?;
    if !out.join(".gitignore").exists() {
        ganglion_common::run::write_atomic(&out.join(".gitignore"), GITIGNORE.as_bytes())?;
    }
    write_json(&out.join("sweep.json"), &record)?;
    if a.plan {
        return plan::print(&out, &all, &bins);
    }
    signals::install();
    let setup = runner::Setup {
        preset: &p,
        steps,
        actors: a.actors,
        bins: &bins,
    };
    for (i, run) in all.iter().enumerate() {
        if out
            .join("runs")
            .join(&run.name)
            .join("result.json")
            .exists()
        {
            continue;
        }
        let (remaining, eta) = time_left(&out, &all);
        eprintln!(
            "[{}/{}] {} ({remaining} runs to go{eta})",
            i + 1,
            all.len(),
            run.name
        );
        runner::one_run(&setup, run, &out)?;
        if signals::stop_requested() {
            anyhow::bail!("interrupted; run the same command again to resume the sweep");
        }
    }
    eprintln!("all {} runs finished; writing the report", all.len());
    report(&out)
}

/// The revisions a sweep folder's runs were trained with, each with its count of finished
/// runs; the record's revisions with no finished run yet count 0.
fn recorded_revisions(out: &Path, sweep: Option<&Value>) -> anyhow::Result<Vec<(String, usize)>> {
    let mut counts: Vec<(String, usize)> = Vec::new();
    let mut add = |rev: &str, n: usize| match counts.iter_mut().find(|(r, _)| r == rev) {
        Some(c) => c.1 += n,
        None => counts.push((rev.to_string(), n)),
    };
    for r in report::finished(out)? {
        for rev in r.revision().split('+') {
            add(rev, 1);
        }
    }
    for rev in sweep.map(sweep::sweep_revisions).unwrap_or_default() {
        add(&rev, 0);
    }
    Ok(counts)
}

/// The unfinished runs and, once some run has finished, an estimate of the time they need:
/// each is priced at the mean wall time of the finished runs of its variant and k, else of its
/// variant, else of all (a graph net at k=64 costs ten times an MLP, so the last is flagged
/// as rough).
fn time_left(out: &Path, all: &[Run]) -> (usize, String) {
    let wall = |r: &Run| {
        read_json::<RunResult>(&out.join("runs").join(&r.name).join("result.json"))
            .ok()
            .flatten()
            .map(|j| j.wall_s)
    };
    let (done, todo): (Vec<(&Run, Option<f64>)>, _) = all
        .iter()
        .map(|r| (r, wall(r)))
        .partition(|(_, w)| w.is_some());
    let mean = |keep: &dyn Fn(&Run) -> bool| {
        let xs: Vec<f64> = done
            .iter()
            .filter(|(r, _)| keep(r))
            .filter_map(|(_, w)| *w)
            .collect();
        (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
    };
    if done.is_empty() {
        return (todo.len(), String::new());
    }
    let mut rough = false;
    let secs: f64 = todo
        .iter()
        .filter_map(|(t, _)| {
            mean(&|r| r.variant == t.variant && r.k == t.k)
                .or_else(|| mean(&|r| r.variant == t.variant))
                .or_else(|| {
                    rough = true;
                    mean(&|_| true)
                })
        })
        .sum();
    let hedge = if rough {
        ", a rough figure until every variant has finished a run"
    } else {
        ""
    };
    (
        todo.len(),
        format!(", about {:.0} min left{hedge}", secs / 60.0),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_left_prices_a_run_by_its_variant_and_k() {
        let out = std::env::temp_dir().join(format!("ganglion-eta-{}", std::process::id()));
        let all = runs(&[64, 4], 1, &[0, 1]);
        assert_eq!(time_left(&out, &all), (4, String::new()));
        for (name, wall) in [
            ("mlp-k64-s1", 60.0),
            ("nervenet-k64-s1", 600.0),
            ("mlp-k4-s1", 30.0),
        ] {
            let dir = out.join("runs").join(name);
            std::fs::create_dir_all(&dir).expect("tmp");
            let (variant, k) = name.split_once("-k").expect("name");
            let k = k.trim_end_matches("-s1").parse().expect("k");
            let r = run_files::sample(variant, k, 1, 0.01, wall);
            write_json(&dir.join("result.json"), &r).expect("write");
        }
        // nervenet-k4 has no finished twin at k=4, so it costs what nervenet-k64 took.
        assert_eq!(
            time_left(&out, &all),
            (1, ", about 10 min left".to_string())
        );
        // Before any nervenet run has finished, it is priced at the mean of all, and says so.
        let _ = std::fs::remove_dir_all(out.join("runs").join("nervenet-k64-s1"));
        let (n, eta) = time_left(&out, &all);
        assert_eq!(n, 2);
        assert!(
            eta.ends_with("until every variant has finished a run"),
            "{eta}"
        );
        let _ = std::fs::remove_dir_all(&out);
    }
}
