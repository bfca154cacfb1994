//! The grid as independent jobs: `experiment --plan` prints one command per unfinished run,
//! and `experiment --out DIR --run NAME` (what each line runs) trains, evaluates and publishes
//! that run alone.
//!
//! A job writes only `work/<name>/` and `runs/<name>/`: the sweep's record and its pinned
//! binaries were set up by `--plan`, and a job only reads them, so any number of jobs can run
//! at once in one folder, on one host or on many that share it.

use super::preset::{Run, preset};
use super::revision::{Pinned, binary_revision};
use super::run_files::read_json;
use super::runner;
use anyhow::Context;
use ganglion_common::signals;
use serde_json::Value;
use std::path::Path;

/// Prints, on stdout and nothing else, the command of every run of `all` without a result.
pub fn print(out: &Path, all: &[Run], bins: &Pinned) -> anyhow::Result<()> {
    let out =
        std::fs::canonicalize(out).with_context(|| format!("cannot resolve {}", out.display()))?;
    let learner = out.join("bin").join("ganglion-learner");
    let todo: Vec<&Run> = all
        .iter()
        .filter(|r| !out.join("runs").join(&r.name).join("result.json").exists())
        .collect();
    for r in &todo {
        println!(
            "{} experiment --out {} --run {}",
            quoted(&learner.display().to_string()),
            quoted(&out.display().to_string()),
            quoted(&r.name)
        );
    }
    eprintln!(
        "{} of {} runs to go, with binaries of revision {}; then `report {}`",
        todo.len(),
        all.len(),
        bins.revision,
        out.display()
    );
    Ok(())
}

/// One shell word: left bare when it is plain, else in single quotes.
fn quoted(s: &str) -> String {
    let plain = !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"/._-+=:,@".contains(&b));
    if plain {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// Trains, evaluates and publishes the run `name` of the sweep in `out`, with the folder's
/// pinned binaries; a finished run is left as it is.
pub fn run_one(out: &Path, name: &str) -> anyhow::Result<()> {
    let sweep: Value = read_json(&out.join("sweep.json"))?.with_context(|| {
        format!(
            "{}: not a sweep folder (no sweep.json); set it up with `experiment --preset P --out {} --plan`",
            out.display(),
            out.display()
        )
    })?;
    let planned = super::sweep::planned_runs(&sweep);
    anyhow::ensure!(
        planned.iter().any(|r| r == name),
        "--run {name}: not a run of the sweep in {} (it plans {})",
        out.display(),
        planned.join(", ")
    );
    if out.join("runs").join(name).join("result.json").exists() {
        eprintln!("{name}: already finished");
        return Ok(());
    }
    let p = preset(sweep["preset"].as_str().unwrap_or_default())
        .with_context(|| format!("{}: its preset", out.join("sweep.json").display()))?;
    let run = the_run(&sweep, name)?;
    let bins = pinned(out)?;
    let recorded = super::sweep::sweep_revisions(&sweep);
    anyhow::ensure!(
        recorded.contains(&bins.revision),
        "{}: its pinned binaries are revision {}, which its record does not list ({}); set the folder up again with --plan",
        out.display(),
        bins.revision,
        recorded.join(", ")
    );
    let setup = runner::Setup {
        preset: &p,
        steps: sweep["steps"].as_u64().unwrap_or(p.steps),
        actors: sweep["actors"].as_u64().unwrap_or(2) as usize,
        bins: &bins,
    };
    signals::install();
    runner::one_run(&setup, &run, out)?;
    anyhow::ensure!(
        !signals::stop_requested(),
        "interrupted; run the same command again to resume {name}"
    );
    Ok(())
}

/// The planned run called `name`, with its variant, k and seed.
fn the_run(sweep: &Value, name: &str) -> anyhow::Result<Run> {
    super::sweep::grid(sweep)
        .into_iter()
        .find(|r| r.name == name)
        .with_context(|| format!("--run {name}: not in the sweep's grid"))
}

/// The binaries pinned in `out/bin/`.
fn pinned(out: &Path) -> anyhow::Result<Pinned> {
    let bin = out.join("bin");
    let (learner, actor) = (bin.join("ganglion-learner"), bin.join("ganglion-actor"));
    anyhow::ensure!(
        learner.exists() && actor.exists(),
        "{} holds no pinned binaries; set the folder up with `experiment --preset P --out {} --plan`",
        bin.display(),
        out.display()
    );
    let revision = binary_revision(&learner)?;
    Ok(Pinned {
        learner,
        actor,
        revision,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plain_word_stays_bare_and_others_are_quoted_for_sh() {
        assert_eq!(quoted("/tmp/sweep-1/bin"), "/tmp/sweep-1/bin");
        assert_eq!(quoted("a b"), "'a b'");
        assert_eq!(quoted("it's"), r"'it'\''s'");
        assert_eq!(quoted(""), "''");
    }
}
