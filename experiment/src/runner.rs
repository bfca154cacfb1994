//! One run of a sweep: `train` in its work folder (resumed from its checkpoint, or started
//! again when it has none), then `eval` and `describe`, then its small outputs published into
//! `runs/<name>/`.

use super::preset::{Preset, Run, VARIANTS};
use super::revision::Pinned;
use super::run_files::{
    HEARTBEAT_S, OpenStart, RunResult, RunTime, config_obs, read_json, write_json,
};
use anyhow::Context;
use ganglion_common::cpu::CpuClock;
use ganglion_common::metrics::{EvalSummary, TrainSummary};
use ganglion_common::signals;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Instant;

/// The files of a finished run that are committed with the sweep, copied from its work folder
/// (`result.json` is written last, beside them).
pub const PUBLISHED: [&str; 4] = ["config.toml", "metrics.csv", "time.json", "describe.json"];

/// The seed of every run's evaluation, recorded in its `result.json` as `eval.seed`.
pub const EVAL_SEED: u64 = 12345;

/// What one sweep command runs every run with.
pub struct Setup<'a> {
    pub preset: &'a Preset,
    pub steps: u64,
    pub actors: usize,
    pub bins: &'a Pinned,
}

/// Runs `bin args…` with the sweep's actor binary and returns its stdout; its stderr goes to
/// the terminal. Ctrl-C (or SIGTERM) on the sweep is passed on, so the run checkpoints before
/// the sweep stops.
fn run_stdout(bins: &Pinned, args: &[String], what: &str) -> anyhow::Result<String> {
    run_beating(bins, args, what, &mut |_| {})
}

/// [`run_stdout`], calling `beat` with the child's pid every [`HEARTBEAT_S`] while it runs.
fn run_beating(
    bins: &Pinned,
    args: &[String],
    what: &str,
    beat: &mut dyn FnMut(u32),
) -> anyhow::Result<String> {
    let mut child = Command::new(&bins.learner)
        .args(args)
        .env("GANGLION_ACTOR_BIN", &bins.actor)
        .env("GANGLION_SWEEP_PID", std::process::id().to_string())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .with_context(|| format!("cannot start {}", bins.learner.display()))?;
    let mut stdout = child.stdout.take().context("child stdout")?;
    let reader = std::thread::spawn(move || {
        let mut buf = Vec::new();
        let _ = std::io::Read::read_to_end(&mut stdout, &mut buf);
        buf
    });
    let mut forwarded = false;
    let mut last_beat = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait()? {
            break s;
        }
        if last_beat.elapsed().as_secs() >= HEARTBEAT_S {
            beat(child.id());
            last_beat = Instant::now();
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

/// The last line of a command's stdout that parses as `T`.
fn run_json<T: for<'de> serde::Deserialize<'de>>(
    bins: &Pinned,
    args: &[String],
    what: &str,
) -> anyhow::Result<T> {
    let out = run_stdout(bins, args, what)?;
    out.lines()
        .rev()
        .find_map(|l| serde_json::from_str(l).ok())
        .with_context(|| format!("{what} printed no JSON summary"))
}

fn strings(args: &[&str]) -> Vec<String> {
    args.iter().map(|a| a.to_string()).collect()
}

/// `train`'s command line for a fresh start of `run` in `work`.
fn fresh_args(s: &Setup, run: &Run, work: &Path) -> Vec<String> {
    let (_, policy, head) = VARIANTS[run.variant];
    let (k, steps, seed, actors) = (
        run.k.to_string(),
        s.steps.to_string(),
        run.seed.to_string(),
        s.actors.to_string(),
    );
    let w = work.display().to_string();
    let mut args = strings(&[
        "train",
        "--env",
        s.preset.env.name(),
        "--policy",
        policy,
        "--feature-dim",
        &k,
        "--head",
        head,
        "--steps",
        &steps,
        "--seed",
        &seed,
        "--actors",
        &actors,
        "--record",
        "none",
        "--run-dir",
        &w,
        "--json",
    ]);
    if let Some(obs) = s.preset.obs {
        args.extend(strings(&["--obs", obs]));
    }
    if let Some(schedule) = s.preset.lr_schedule {
        args.extend(strings(&["--lr-schedule", schedule.name()]));
    }
    args
}

/// Trains `run` in `work` to its end: resumed from its newest checkpoint, or started (again)
/// when the folder has none, e.g. when its checkpoints stayed on another machine. Its time
/// over every start is kept in `work/time.json`, which is written before `train` starts and
/// refreshed while it runs, so a start killed with the sweep is counted too.
fn train(s: &Setup, run: &Run, work: &Path) -> anyhow::Result<(TrainSummary, RunTime)> {
    let time_path = work.join("time.json");
    let mut time: RunTime = read_json(&time_path)?.unwrap_or_default();
    if let Some(wall) = time.close_lost() {
        eprintln!(
            "{}: its last start died with its sweep; counted with the {wall:.0} s of its last heartbeat",
            run.name
        );
    }
    if work.exists() {
        wait_for_lock(work)?;
    }
    let resume = ganglion_common::run::latest_checkpoint(work).is_ok();
    if work.exists() && !resume {
        eprintln!(
            "{}: no checkpoint to resume from; starting it again",
            run.name
        );
        clear_except(work, "time.json")?;
    }
    let args = if resume {
        let w = work.display().to_string();
        strings(&["train", "--resume", "--run-dir", &w, "--json"])
    } else {
        fresh_args(s, run, work)
    };
    std::fs::create_dir_all(work).with_context(|| format!("cannot create {}", work.display()))?;
    let clock = CpuClock::start();
    let revision = s.bins.revision.clone();
    let open = |used| {
        let mut t = time.clone();
        t.open = Some(OpenStart {
            revision: revision.clone(),
            used,
        });
        if let Err(e) = write_json(&time_path, &t) {
            eprintln!("warning: {e:#}");
        }
    };
    open(clock.sample(0.0));
    let what = format!("train {}", run.name);
    let trained = run_beating(s.bins, &args, &what, &mut |pid| {
        open(clock.sample(ganglion_common::cpu::tree_cpu_s(pid).unwrap_or(0.0)))
    })
    .and_then(|out| {
        TrainSummary::from_stdout(&out).with_context(|| format!("{what} printed no summary"))
    });
    // Time is summed across starts, including one that failed.
    time.add(&clock.stop(), &s.bins.revision);
    write_json(&time_path, &time)?;
    let trained = trained?;
    anyhow::ensure!(
        !trained.interrupted,
        "{} interrupted at its checkpoint; run the same command again to resume the sweep",
        run.name
    );
    Ok((trained, time))
}

/// Removes everything in `dir` but the file `keep`.
fn clear_except(dir: &Path, keep: &str) -> anyhow::Result<()> {
    for e in std::fs::read_dir(dir).with_context(|| format!("cannot read {}", dir.display()))? {
        let path = e?.path();
        if path.file_name().is_some_and(|n| n == keep) {
            continue;
        }
        let gone = if path.is_dir() {
            std::fs::remove_dir_all(&path)
        } else {
            std::fs::remove_file(&path)
        };
        gone.with_context(|| format!("cannot remove {}", path.display()))?;
    }
    Ok(())
}

/// Runs one run of the sweep in `out/work/<name>/` and publishes it into `out/runs/<name>/`.
pub fn one_run(s: &Setup, run: &Run, out: &Path) -> anyhow::Result<()> {
    let (variant, policy, head) = VARIANTS[run.variant];
    let work = out.join("work").join(&run.name);
    let (trained, time) = train(s, run, &work)?;
    let ck = trained.checkpoint.display().to_string();
    let episodes = s.preset.eval_episodes.to_string();
    let eval_args = strings(&[
        "eval",
        "--checkpoint",
        &ck,
        "--episodes",
        &episodes,
        "--seed",
        &EVAL_SEED.to_string(),
        "--json",
    ]);
    let eval: EvalSummary = run_json(s.bins, &eval_args, &format!("eval {}", run.name))?;
    let k = run.k.to_string();
    let mut describe_args = strings(&[
        "describe",
        "--env",
        s.preset.env.name(),
        "--policy",
        policy,
        "--feature-dim",
        &k,
        "--head",
        head,
        "--json",
    ]);
    if let Some(obs) = s.preset.obs {
        describe_args.extend(strings(&["--obs", obs]));
    }
    let described: serde_json::Value = run_json(s.bins, &describe_args, "describe")?;
    write_json(&work.join("describe.json"), &described)?;
    let params = serde_json::from_value(described["params"].clone())
        .context("describe --json: its params")?;
    let env = s.preset.env.name();
    let result = RunResult {
        name: run.name.clone(),
        variant: variant.into(),
        env: env.into(),
        obs: Some(config_obs(&work, env)?),
        policy: policy.into(),
        head: head.into(),
        k: run.k as u64,
        seed: run.seed,
        steps: trained.steps,
        wall_s: time.wall_s,
        cpu_s: time.cpu_s,
        others_cpu_s: time.others_cpu_s,
        others_share: time.others_share(),
        starts: time.starts,
        lost_starts: time.lost_starts,
        revision: Some(time.revisions.join("+")),
        untimed: None,
        train: trained,
        eval,
        params,
    };
    publish(&work, &out.join("runs").join(&run.name), &result)
}

/// Copies a finished run's small outputs from `work` into `dest`, `result.json` last, so a
/// `dest` with a `result.json` is always complete.
fn publish(work: &Path, dest: &Path, result: &RunResult) -> anyhow::Result<()> {
    std::fs::create_dir_all(dest).with_context(|| format!("cannot create {}", dest.display()))?;
    for name in PUBLISHED {
        let (src, dst) = (work.join(name), dest.join(name));
        let bytes =
            std::fs::read(&src).with_context(|| format!("cannot read {}", src.display()))?;
        ganglion_common::run::write_atomic(&dst, &bytes)?;
    }
    write_json(&dest.join("result.json"), result)
}

/// Waits up to 10 s for a learner of an earlier, killed sweep to checkpoint and release `dir`.
fn wait_for_lock(dir: &Path) -> anyhow::Result<()> {
    let t0 = Instant::now();
    loop {
        match ganglion_common::run::lock(dir) {
            Ok(_) => return Ok(()),
            Err(e) if t0.elapsed() > std::time::Duration::from_secs(10) => return Err(e.into()),
            Err(_) => std::thread::sleep(std::time::Duration::from_millis(200)),
        }
    }
}
