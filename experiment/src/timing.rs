//! Which runs' times count. A run's minutes count when the machine was quiet (other processes
//! used under [`BUSY_SHARE`] of its CPU while the run trained, from `/proc/stat`) and the
//! sweep's `timing-exclusions.toml` does not list it.
//!
//! The file is for what `/proc/stat` cannot see: a run trained on a slower host, say. Its
//! learning result stands (training is deterministic in its seed), but its minutes compare with
//! no other run's. Each entry says why, and the report repeats it.
//!
//! ```toml
//! [[exclude]]
//! why = "trained on a host 3.7x slower (bench sim: centipede 169.8 us per step, 38.9 before)"
//! runs = ["mlp-k16-s3", "nervenet-k16-s3"]
//! ```

use super::run_files::RunResult;
use serde::Deserialize;
use std::path::Path;

/// Runs whose machine was busier than this with other processes are left out of the times.
pub const BUSY_SHARE: f64 = 0.10;

/// The file, beside `sweep.json`, that lists runs whose times do not count.
pub const EXCLUSIONS_FILE: &str = "timing-exclusions.toml";

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Exclusions {
    #[serde(default)]
    pub exclude: Vec<Exclusion>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Exclusion {
    /// Why these runs' times do not compare, with the measurement that shows it.
    pub why: String,
    /// Run names, as under `runs/`.
    pub runs: Vec<String>,
}

impl Exclusions {
    /// The sweep folder's exclusions; none when it has no file.
    pub fn read(dir: &Path) -> anyhow::Result<Exclusions> {
        let path = dir.join(EXCLUSIONS_FILE);
        let text = match std::fs::read_to_string(&path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Exclusions::default()),
            Err(e) => anyhow::bail!("cannot read {}: {e}", path.display()),
        };
        toml::from_str(&text).map_err(|e| {
            let label = path.display().to_string();
            anyhow::anyhow!("{}", ganglion_common::run::toml_error(&label, &text, &e))
        })
    }

    /// Marks each listed run of `runs` as untimed, with its reason. A listed name that is not
    /// one of the sweep's `planned` runs is an error, so a typo cannot silently keep a run's
    /// times in; a planned run that has not finished here (a partial copy of the folder, a
    /// plan still running) has nothing to mark.
    pub fn apply(
        &self,
        mut runs: Vec<&mut RunResult>,
        planned: &[String],
        dir: &Path,
    ) -> anyhow::Result<()> {
        for ex in &self.exclude {
            for name in &ex.runs {
                if let Some(r) = runs.iter_mut().find(|r| &r.name == name) {
                    r.untimed = Some(ex.why.clone());
                } else if !planned.contains(name) {
                    anyhow::bail!(
                        "{}: run `{name}` is not a run of this sweep",
                        dir.join(EXCLUSIONS_FILE).display()
                    );
                }
            }
        }
        Ok(())
    }
}

/// Whether other processes used at least [`BUSY_SHARE`] of the machine during the run.
pub fn busy(r: &RunResult) -> bool {
    r.others_share.is_some_and(|x| x >= BUSY_SHARE)
}

/// Whether a run's times count: not excluded by the sweep's file, a quiet machine, and no
/// start that died with its sweep (whose iterations after its last checkpoint were trained
/// twice).
pub fn quiet(r: &RunResult) -> bool {
    r.untimed.is_none() && r.lost_starts == 0 && r.others_share.is_some_and(|x| x < BUSY_SHARE)
}

/// Minutes per 1M steps of each run of `rs` whose times count, by `secs`.
pub fn minutes(rs: &[&RunResult], secs: fn(&RunResult) -> f64) -> Vec<f64> {
    rs.iter()
        .filter(|r| quiet(r))
        .map(|r| secs(r) * 1e6 / (r.steps.max(1) as f64) / 60.0)
        .collect()
}

/// The report's sentence on which runs' times were left out, and why.
pub fn left_out(all: &[&RunResult]) -> String {
    let listed: Vec<&&RunResult> = all.iter().filter(|r| r.untimed.is_some()).collect();
    let rest = all.iter().filter(|r| r.untimed.is_none());
    let lost = rest.clone().filter(|r| r.lost_starts > 0).count();
    let rest = rest.filter(|r| r.lost_starts == 0);
    let busy_n = rest.clone().filter(|r| busy(r)).count();
    let unmeasured = rest.filter(|r| r.others_share.is_none()).count();
    let mut s = format!(
        "**{busy_n} of {} runs excluded as busy, {unmeasured} more unmeasured** (from before the measurement, or without `/proc/stat`)",
        all.len()
    );
    if lost > 0 {
        s.push_str(&format!(
            ", **{lost} more with a start that died with its sweep** (its iterations after the last checkpoint were trained twice)"
        ));
    }
    if !listed.is_empty() {
        let mut whys: Vec<&str> = Vec::new();
        for why in listed.iter().filter_map(|r| r.untimed.as_deref()) {
            if !whys.contains(&why) {
                whys.push(why);
            }
        }
        s.push_str(&format!(
            ", **and {} more listed in `{EXCLUSIONS_FILE}`** ({}: {})",
            listed.len(),
            listed
                .iter()
                .map(|r| r.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
            whys.join("; ")
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run_files::sample;

    /// A fresh folder of this test process.
    fn folder(name: &str) -> std::path::PathBuf {
        let dir =
            std::env::temp_dir().join(format!("ganglion-timing-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp folder");
        dir
    }

    fn run(name: &str, others: Option<f64>) -> RunResult {
        let mut r = sample("mlp", 64, 1, 0.01, 60.0);
        r.name = name.into();
        r.others_share = others;
        r
    }

    /// A sweep folder whose exclusions list run `b` as trained on a slow host.
    fn b_excluded_as_slow(name: &str) -> std::path::PathBuf {
        let dir = folder(name);
        std::fs::write(
            dir.join(EXCLUSIONS_FILE),
            "[[exclude]]\nwhy = \"slow host\"\nruns = [\"b\"]\n",
        )
        .expect("write");
        dir
    }

    #[test]
    fn a_listed_run_stops_counting_and_the_report_says_why() {
        let dir = b_excluded_as_slow("listed");
        let mut runs = [
            run("a", Some(0.0)),
            run("b", Some(0.0)),
            run("c", Some(0.5)),
        ];
        let ex = Exclusions::read(&dir).expect("read");
        ex.apply(runs.iter_mut().collect(), &[], &dir)
            .expect("apply");
        let refs: Vec<&RunResult> = runs.iter().collect();
        assert_eq!(minutes(&refs, |r| r.wall_s).len(), 1);
        let s = left_out(&refs);
        assert!(s.contains("1 of 3 runs excluded as busy"), "{s}");
        assert!(
            s.contains("1 more listed") && s.contains("b: slow host"),
            "{s}"
        );
    }

    #[test]
    fn a_run_with_a_start_lost_with_its_sweep_is_not_timed_and_the_report_says_why() {
        let mut lost = run("a", Some(0.0));
        lost.lost_starts = 1;
        let runs = [lost, run("b", Some(0.0))];
        let refs: Vec<&RunResult> = runs.iter().collect();
        assert_eq!(minutes(&refs, |r| r.wall_s).len(), 1);
        let s = left_out(&refs);
        assert!(
            s.contains("1 more with a start that died with its sweep"),
            "{s}"
        );
    }

    #[test]
    fn a_missing_file_excludes_nothing_and_a_bad_one_names_itself() {
        let dir = folder("bad");
        assert!(Exclusions::read(&dir).expect("none").exclude.is_empty());
        let path = dir.join(EXCLUSIONS_FILE);
        std::fs::write(&path, "[[exclude]]\nruns = [\"a\"]\n").expect("write");
        let err = Exclusions::read(&dir).expect_err("no why").to_string();
        assert!(
            err.contains(EXCLUSIONS_FILE) && err.contains("why"),
            "{err}"
        );
        std::fs::write(&path, "[[exclude]]\nwhy = \"x\"\nruns = [\"zz\"]\n").expect("write");
        let ex = Exclusions::read(&dir).expect("read");
        let mut a = run("a", None);
        let planned = ["a".to_string(), "b".to_string()];
        let err = ex.apply(vec![&mut a], &planned, &dir).expect_err("typo");
        assert!(err.to_string().contains("run `zz`"), "{err}");
    }

    #[test]
    fn a_listed_run_that_has_not_finished_yet_is_no_error() {
        let dir = b_excluded_as_slow("unfinished");
        let ex = Exclusions::read(&dir).expect("read");
        let mut a = run("a", Some(0.0));
        let planned = ["a".to_string(), "b".to_string()];
        ex.apply(vec![&mut a], &planned, &dir)
            .expect("b is planned, not finished");
        assert!(a.untimed.is_none());
    }
}
