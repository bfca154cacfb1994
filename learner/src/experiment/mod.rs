//! `experiment`: the paper's sweeps as one resumable command, and `report`.
//!
//! For every seed, k and policy variant it runs `train` (through the normal actor/learner
//! pipeline, recordings off), then `eval` and `describe`, with binaries copied into the sweep
//! folder so a rebuild never swaps them mid-sweep. A run with a `result.json` is finished and
//! skipped; a run folder without one is resumed from its newest checkpoint. Each run's wall and
//! CPU time (learner and actors, from `getrusage`) are summed across resumes in `time.json`.

pub mod plot;
mod report;
// The report uses it once the sweeps run several seeds (issue 14).
#[allow(dead_code)]
mod stats;

pub use report::report;

use anyhow::Context;
use ganglion_common::env::EnvKind;
use ganglion_common::metrics::TrainSummary;
use ganglion_common::signals;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

/// `experiment`'s command line.
#[derive(clap::Args)]
pub struct ExperimentArgs {
    /// paper-pr2, paper-centipede, or mini (2 dims, 4096 steps: a smoke test).
    #[arg(long)]
    pub preset: String,
    /// Feature dims, comma-separated [default: 64,32,16,8,4,2; mini: 4,2].
    #[arg(long, value_delimiter = ',')]
    pub dims: Option<Vec<usize>>,
    /// Seeds per (policy, k).
    #[arg(long, default_value_t = 1)]
    pub seeds: usize,
    /// Env steps per run [default: 1000000; mini: 4096].
    #[arg(long)]
    pub steps: Option<u64>,
    /// Sweep folder; running the same command again resumes it [default:
    /// recordings/experiment-<preset>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Actor processes per run.
    #[arg(long, default_value_t = 2)]
    pub actors: usize,
    /// Only these policy variants, comma-separated: mlp, nervenet, individual-mlp-head,
    /// individual [default: all four]. Running again with other dims, seeds or variants in the
    /// same folder adds their runs to the sweep (same preset and steps).
    #[arg(long, value_delimiter = ',')]
    pub variants: Option<Vec<String>>,
}

/// A named sweep: its task, dims, length and evaluation.
struct Preset {
    env: EnvKind,
    dims: Vec<usize>,
    steps: u64,
    eval_episodes: usize,
}

fn preset(name: &str) -> anyhow::Result<Preset> {
    let paper = |env| Preset {
        env,
        dims: vec![64, 32, 16, 8, 4, 2],
        steps: 1_000_000,
        eval_episodes: 100,
    };
    Ok(match name {
        "paper-pr2" => paper(EnvKind::Pr2),
        "paper-centipede" => paper(EnvKind::Centipede),
        // A miniature for CI: two dims, two iterations per run.
        "mini" => Preset {
            env: EnvKind::Pr2,
            dims: vec![4, 2],
            steps: 4096,
            eval_episodes: 4,
        },
        other => anyhow::bail!("--preset {other}: expected paper-pr2, paper-centipede or mini"),
    })
}

/// The four policies of every k: (name, --policy, --head).
pub const VARIANTS: [(&str, &str, &str); 4] = [
    ("mlp", "mlp", "linear"),
    ("nervenet", "nervenet", "linear"),
    ("individual-mlp-head", "individual", "mlp"),
    ("individual", "individual", "linear"),
];

/// One run of the sweep.
struct Run {
    name: String,
    variant: usize,
    k: usize,
    seed: u64,
}

fn runs(dims: &[usize], seeds: usize, variants: &[usize]) -> Vec<Run> {
    let mut out = Vec::new();
    for seed in 1..=seeds as u64 {
        for &k in dims {
            for &variant in variants {
                let name = VARIANTS[variant].0;
                out.push(Run {
                    name: format!("{name}-k{k}-s{seed}"),
                    variant,
                    k,
                    seed,
                });
            }
        }
    }
    out
}

fn dedup_keep_order(v: &mut Vec<usize>) {
    let mut seen = std::collections::HashSet::new();
    v.retain(|x| seen.insert(*x));
}

/// The variant names a sweep record covers (all four for folders from before `--variants`).
pub(crate) fn sweep_variants(sweep: &Value) -> Vec<String> {
    match sweep["variants"].as_array() {
        Some(v) => v
            .iter()
            .filter_map(|v| v.as_str())
            .map(String::from)
            .collect(),
        None => VARIANTS.iter().map(|v| v.0.to_string()).collect(),
    }
}

/// The names of the runs a sweep record plans: its `runs`, or for folders from before that
/// list, every seed × k × variant.
pub(crate) fn planned_runs(sweep: &Value) -> Vec<String> {
    if let Some(r) = sweep["runs"].as_array() {
        return r
            .iter()
            .filter_map(|r| r.as_str())
            .map(String::from)
            .collect();
    }
    let dims: Vec<usize> = sweep["dims"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|k| k.as_u64().map(|k| k as usize))
        .collect();
    let seeds = sweep["seeds"].as_u64().unwrap_or(1) as usize;
    let variants: Vec<usize> = sweep_variants(sweep)
        .iter()
        .filter_map(|n| VARIANTS.iter().position(|v| v.0 == n))
        .collect();
    runs(&dims, seeds, &variants)
        .into_iter()
        .map(|r| r.name)
        .collect()
}

/// Indices into `VARIANTS` of the names given to `--variants` (all four by default).
fn variant_indices(names: Option<&[String]>) -> anyhow::Result<Vec<usize>> {
    let Some(names) = names else {
        return Ok((0..VARIANTS.len()).collect());
    };
    anyhow::ensure!(
        !names.is_empty(),
        "--variants must name at least one variant"
    );
    names
        .iter()
        .map(|n| {
            VARIANTS
                .iter()
                .position(|(v, _, _)| v == n)
                .with_context(|| {
                    format!(
                        "--variants {n}: expected mlp, nervenet, individual-mlp-head or individual"
                    )
                })
        })
        .collect()
}

/// The sweep record of a folder that already holds one: the same preset and steps are
/// required (their runs would not be comparable); other dims, seeds and variants add runs, and
/// every command that ran in the folder is kept.
fn extend_sweep(out: &Path, mut old: Value, new: &Value) -> anyhow::Result<Value> {
    anyhow::ensure!(
        old["preset"] == new["preset"] && old["steps"] == new["steps"],
        "{} holds another sweep ({} with {} steps per run); pick another --out",
        out.display(),
        old["preset"],
        old["steps"]
    );
    anyhow::ensure!(
        old["actors"] == new["actors"],
        "{} was swept with --actors {}; its times are only comparable with the same count",
        out.display(),
        old["actors"]
    );
    // Folders from before `--variants` ran all four over their dims, under one command.
    old["runs"] = json!(planned_runs(&old));
    old["variants"] = json!(sweep_variants(&old));
    if old["commands"].is_null() {
        old["commands"] = json!([old["command"].clone()]);
    }
    let mut union = |key: &str| {
        let mut v: Vec<Value> = old[key].as_array().cloned().unwrap_or_default();
        for x in new[key].as_array().into_iter().flatten() {
            if !v.contains(x) {
                v.push(x.clone());
            }
        }
        old[key] = Value::Array(v);
    };
    union("dims");
    union("variants");
    union("commands");
    union("runs");
    if new["seeds"].as_u64() > old["seeds"].as_u64() {
        old["seeds"] = new["seeds"].clone();
    }
    Ok(old)
}

/// CPU seconds (user + system) of this process's waited-for descendants so far.
pub fn children_cpu_s() -> f64 {
    // SAFETY: getrusage fills the struct we pass.
    let ru = unsafe {
        let mut ru: libc::rusage = std::mem::zeroed();
        libc::getrusage(libc::RUSAGE_CHILDREN, &mut ru);
        ru
    };
    let t = |tv: libc::timeval| tv.tv_sec as f64 + tv.tv_usec as f64 * 1e-6;
    t(ru.ru_utime) + t(ru.ru_stime)
}

fn write_json(path: &Path, v: &Value) -> anyhow::Result<()> {
    crate::run::write_atomic(path, &serde_json::to_vec_pretty(v)?)
}

fn read_json(path: &Path) -> Option<Value> {
    serde_json::from_slice(&std::fs::read(path).ok()?).ok()
}

/// Copies the learner and actor binaries into `out/bin` once; later starts reuse them.
fn pinned_binaries(out: &Path) -> anyhow::Result<(PathBuf, PathBuf)> {
    let bin = out.join("bin");
    std::fs::create_dir_all(&bin).with_context(|| format!("cannot create {}", bin.display()))?;
    let (learner, actor) = (bin.join("ganglion-learner"), bin.join("ganglion-actor"));
    if !learner.exists() || !actor.exists() {
        let exe = std::env::current_exe()?;
        let actor_src = crate::supervisor::actor_bin()?;
        for (src, dst) in [(&exe, &learner), (&actor_src, &actor)] {
            let tmp = dst.with_extension("tmp");
            std::fs::copy(src, &tmp)
                .and_then(|_| std::fs::rename(&tmp, dst))
                .with_context(|| format!("cannot copy {} to {}", src.display(), dst.display()))?;
        }
    }
    Ok((learner, actor))
}

fn last_json_line(out: &[u8]) -> Option<Value> {
    String::from_utf8_lossy(out)
        .lines()
        .rev()
        .find_map(|l| serde_json::from_str(l).ok())
}

/// Runs `bin args…` with the sweep's actor binary and returns its stdout; its stderr goes to
/// the terminal. Ctrl-C (or SIGTERM) on the sweep is passed on, so the run checkpoints before
/// the sweep stops.
fn run_stdout(bin: &Path, actor: &Path, args: &[String], what: &str) -> anyhow::Result<String> {
    let mut child = Command::new(bin)
        .args(args)
        .env("GANGLION_ACTOR_BIN", actor)
        .env("GANGLION_SWEEP_PID", std::process::id().to_string())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .with_context(|| format!("cannot start {}", bin.display()))?;
    let mut stdout = child.stdout.take().context("child stdout")?;
    let reader = std::thread::spawn(move || {
        let mut buf = Vec::new();
        let _ = std::io::Read::read_to_end(&mut stdout, &mut buf);
        buf
    });
    let mut forwarded = false;
    let status = loop {
        if let Some(s) = child.try_wait()? {
            break s;
        }
        if signals::stop_requested() && !forwarded {
            // SAFETY: kill(2) on our own child.
            unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
            forwarded = true;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    let out = reader.join().unwrap_or_default();
    anyhow::ensure!(status.success(), "{what} failed ({status})");
    Ok(String::from_utf8_lossy(&out).into_owned())
}

/// As [`run_stdout`], for a command that ends with one JSON line.
fn run_json(bin: &Path, actor: &Path, args: &[String], what: &str) -> anyhow::Result<Value> {
    let out = run_stdout(bin, actor, args, what)?;
    last_json_line(out.as_bytes()).with_context(|| format!("{what} printed no JSON summary"))
}

pub fn experiment(a: ExperimentArgs) -> anyhow::Result<()> {
    let p = preset(&a.preset)?;
    let mut dims = a.dims.clone().unwrap_or_else(|| p.dims.clone());
    dedup_keep_order(&mut dims);
    anyhow::ensure!(
        !dims.is_empty() && dims.iter().all(|k| *k >= 1),
        "--dims must list feature dims ≥ 1"
    );
    anyhow::ensure!(a.seeds >= 1, "--seeds must be at least 1");
    let mut variants = variant_indices(a.variants.as_deref())?;
    dedup_keep_order(&mut variants);
    let steps = a.steps.unwrap_or(p.steps);
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("recordings").join(format!("experiment-{}", a.preset)));
    std::fs::create_dir_all(out.join("runs"))
        .with_context(|| format!("cannot create {}", out.display()))?;
    let all = runs(&dims, a.seeds, &variants);
    let command = std::env::args().collect::<Vec<_>>().join(" ");
    let names: Vec<&str> = variants.iter().map(|v| VARIANTS[*v].0).collect();
    let sweep = json!({
        "preset": a.preset, "env": p.env.name(), "dims": dims, "seeds": a.seeds, "steps": steps,
        "variants": names, "actors": a.actors, "eval_episodes": p.eval_episodes,
        "command": command, "commands": [command],
        "runs": all.iter().map(|r| r.name.as_str()).collect::<Vec<_>>(),
        "git_revision": git_revision(), "machine": machine(), "ganglion_version": ganglion_common::VERSION,
    });
    let sweep = match read_json(&out.join("sweep.json")) {
        Some(old) => extend_sweep(&out, old, &sweep)?,
        None => sweep,
    };
    write_json(&out.join("sweep.json"), &sweep)?;
    let (learner, actor) = pinned_binaries(&out)?;
    signals::install();
    for (i, run) in all.iter().enumerate() {
        let dir = out.join("runs").join(&run.name);
        if dir.join("result.json").exists() {
            continue;
        }
        let (remaining, eta) = time_left(&out, &all);
        eprintln!(
            "[{}/{}] {} ({remaining} runs to go{eta})",
            i + 1,
            all.len(),
            run.name
        );
        one_run(&p, run, steps, a.actors, &dir, (&learner, &actor))?;
        if signals::stop_requested() {
            anyhow::bail!("interrupted; run the same command again to resume the sweep");
        }
    }
    eprintln!("all {} runs finished; writing the report", all.len());
    report(&out)
}

/// The unfinished runs and, once some run has finished, an estimate of the time they need:
/// each is priced at the mean wall time of the finished runs of its variant and k, else of its
/// variant, else of all (a graph net at k=64 costs ten times an MLP).
fn time_left(out: &Path, all: &[Run]) -> (usize, String) {
    let wall = |r: &Run| {
        read_json(&out.join("runs").join(&r.name).join("result.json"))
            .and_then(|j| j["wall_s"].as_f64())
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
    let secs: f64 = todo
        .iter()
        .filter_map(|(t, _)| {
            mean(&|r| r.variant == t.variant && r.k == t.k)
                .or_else(|| mean(&|r| r.variant == t.variant))
                .or_else(|| mean(&|_| true))
        })
        .sum();
    (todo.len(), format!(", about {:.0} min left", secs / 60.0))
}

fn one_run(
    p: &Preset,
    run: &Run,
    steps: u64,
    actors: usize,
    dir: &Path,
    bins: (&Path, &Path),
) -> anyhow::Result<()> {
    let (_, policy, head) = VARIANTS[run.variant];
    let d = dir.display().to_string();
    if dir.exists() {
        wait_for_lock(dir)?;
    }
    let train_args: Vec<String> = if dir.join("config.toml").exists() {
        ["train", "--resume", "--run-dir", &d, "--json"]
            .map(String::from)
            .to_vec()
    } else {
        let (k, s, seed, a) = (
            run.k.to_string(),
            steps.to_string(),
            run.seed.to_string(),
            actors.to_string(),
        );
        [
            "train",
            "--env",
            p.env.name(),
            "--policy",
            policy,
            "--feature-dim",
            &k,
            "--head",
            head,
            "--steps",
            &s,
            "--seed",
            &seed,
            "--actors",
            &a,
            "--record",
            "none",
            "--run-dir",
            &d,
            "--json",
        ]
        .map(String::from)
        .to_vec()
    };
    let (cpu0, wall0) = (children_cpu_s(), Instant::now());
    let what = format!("train {}", run.name);
    let trained = run_stdout(bins.0, bins.1, &train_args, &what).and_then(|out| {
        TrainSummary::from_stdout(&out).with_context(|| format!("{what} printed no summary"))
    });
    // Time is summed across resumes, including a start that failed.
    let mut time = read_json(&dir.join("time.json"))
        .unwrap_or(json!({"wall_s": 0.0, "cpu_s": 0.0, "starts": 0}));
    time["wall_s"] = json!(time["wall_s"].as_f64().unwrap_or(0.0) + wall0.elapsed().as_secs_f64());
    time["cpu_s"] = json!(time["cpu_s"].as_f64().unwrap_or(0.0) + children_cpu_s() - cpu0);
    time["starts"] = json!(time["starts"].as_u64().unwrap_or(0) + 1);
    if dir.exists() {
        write_json(&dir.join("time.json"), &time)?;
    }
    let trained = trained?;
    anyhow::ensure!(
        !trained.interrupted,
        "{} interrupted at its checkpoint; run the same command again to resume the sweep",
        run.name
    );
    let ck = trained.checkpoint.display().to_string();
    let eval_args = [
        "eval",
        "--checkpoint",
        &ck,
        "--episodes",
        &p.eval_episodes.to_string(),
        "--seed",
        "12345",
        "--json",
    ]
    .map(String::from)
    .to_vec();
    let eval = run_json(bins.0, bins.1, &eval_args, &format!("eval {}", run.name))?;
    let describe_args = [
        "describe",
        "--env",
        p.env.name(),
        "--policy",
        policy,
        "--feature-dim",
        &run.k.to_string(),
        "--head",
        head,
        "--json",
    ]
    .map(String::from)
    .to_vec();
    let described = run_json(bins.0, bins.1, &describe_args, "describe")?;
    let result = json!({
        "name": run.name, "variant": VARIANTS[run.variant].0, "env": p.env.name(), "policy": policy, "head": head,
        "k": run.k, "seed": run.seed, "steps": trained.steps, "wall_s": time["wall_s"], "cpu_s": time["cpu_s"],
        "starts": time["starts"], "train": trained, "eval": eval, "params": described["params"],
    });
    write_json(&dir.join("result.json"), &result)
}

/// The revision of the source tree the running binary was built in.
/// Waits up to 10 s for a learner of an earlier, killed sweep to checkpoint and release `dir`.
fn wait_for_lock(dir: &Path) -> anyhow::Result<()> {
    let t0 = Instant::now();
    loop {
        match crate::run::lock(dir) {
            Ok(_) => return Ok(()),
            Err(e) if t0.elapsed() > std::time::Duration::from_secs(10) => return Err(e),
            Err(_) => std::thread::sleep(std::time::Duration::from_millis(200)),
        }
    }
}

fn git_revision() -> String {
    let here = std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(Path::to_path_buf))
        .unwrap_or_default();
    Command::new("git")
        .arg("-C")
        .arg(here)
        .args(["rev-parse", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into())
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    format!("{cores} cores, {cpu}")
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
            write_json(&dir.join("result.json"), &json!({"wall_s": wall})).expect("write");
        }
        // nervenet-k4 has no finished twin at k=4, so it costs what nervenet-k64 took.
        assert_eq!(
            time_left(&out, &all),
            (1, ", about 10 min left".to_string())
        );
        let _ = std::fs::remove_dir_all(&out);
    }

    #[test]
    fn extending_an_old_sweep_keeps_its_planned_runs_and_refuses_other_steps() {
        // A sweep.json from before `--variants`: no runs, variants or commands.
        let old = json!({"preset": "paper-pr2", "steps": 1000, "actors": 2, "seeds": 1,
            "dims": [64, 4], "command": "experiment --preset paper-pr2"});
        let new = json!({"preset": "paper-pr2", "steps": 1000, "actors": 2, "seeds": 1,
            "dims": [2], "variants": ["individual"], "runs": ["individual-k2-s1"],
            "commands": ["experiment --preset paper-pr2 --dims 2 --variants individual"]});
        let out = Path::new("sweep");
        let merged = extend_sweep(out, old.clone(), &new).expect("same preset and steps");
        let planned = planned_runs(&merged);
        assert_eq!(planned.len(), 9, "{planned:?}");
        assert!(planned.contains(&"nervenet-k4-s1".to_string()));
        assert_eq!(planned.last().map(String::as_str), Some("individual-k2-s1"));
        assert_eq!(merged["commands"].as_array().map(Vec::len), Some(2));
        assert_eq!(merged["dims"], json!([64, 4, 2]));
        let mut other = new.clone();
        other["steps"] = json!(2000);
        assert!(extend_sweep(out, old.clone(), &other).is_err());
        other = new;
        other["actors"] = json!(1);
        assert!(extend_sweep(out, old, &other).is_err());
    }
}
