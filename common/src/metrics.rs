//! What `train` and `eval` report, as types every reader shares: [`MetricsRow`], one row of a
//! run's `metrics.csv`, [`TrainSummary`], the JSON line `train --json` ends with, and
//! [`EvalSummary`], the one `eval --json` prints.
//!
//! `metrics.csv` is written and read by column name through serde, so renaming a field
//! changes the header that readers look up: a reader that still wants the old name fails on
//! the file, loudly, instead of reading another column.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One PPO iteration, as a row of `metrics.csv`. The header is the serde names below.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetricsRow {
    /// Env steps so far.
    pub step: u64,
    pub iteration: u64,
    /// Seconds since this learner start.
    pub wall_s: f64,
    /// Steps per second since this learner start.
    pub steps_per_s: f64,
    /// Episodes that ended in this iteration.
    pub episodes: usize,
    /// Their mean return; NaN when none ended.
    pub mean_return: f64,
    /// Their mean length in steps; NaN when none ended.
    pub mean_length: f64,
    #[serde(rename = "loss/policy")]
    pub policy_loss: f64,
    #[serde(rename = "loss/value")]
    pub value_loss: f64,
    #[serde(rename = "loss/entropy")]
    pub entropy: f64,
    #[serde(rename = "diag/approx_kl")]
    pub approx_kl: f64,
    /// The analytic KL(old ‖ new) over the whole batch after the last epoch (what the
    /// `adaptive` lr schedule reads); absent in files from before it was logged.
    #[serde(rename = "diag/kl_batch", default)]
    pub kl_batch: Option<f64>,
    #[serde(rename = "diag/clip_frac")]
    pub clip_frac: f64,
    #[serde(rename = "diag/explained_var")]
    pub explained_var: f64,
    #[serde(rename = "diag/grad_norm")]
    pub grad_norm: f64,
    /// Minibatch updates skipped by the NaN guard.
    #[serde(rename = "diag/skipped_updates")]
    pub skipped_updates: usize,
    /// Learning rate of this iteration.
    pub lr: f64,
    /// Seconds spent collecting.
    #[serde(rename = "perf/collect_s")]
    pub collect_s: f64,
    /// Seconds spent in the PPO update.
    #[serde(rename = "perf/update_s")]
    pub update_s: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum MetricsError {
    #[error("{path}: {message}")]
    File { path: PathBuf, message: String },
    #[error("train's JSON summary: {0}")]
    Summary(String),
}

fn file_error(path: &Path, e: impl std::fmt::Display) -> MetricsError {
    MetricsError::File {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// The header line of `metrics.csv`, without its newline.
pub fn header() -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    // Serialising into memory cannot fail.
    let _ = w.serialize(MetricsRow::default());
    let bytes = w.into_inner().unwrap_or_default();
    let text = String::from_utf8_lossy(&bytes);
    text.lines().next().unwrap_or_default().to_string()
}

/// Appends rows to a run's `metrics.csv`, one flushed line per iteration.
pub struct MetricsWriter {
    path: PathBuf,
    csv: csv::Writer<std::fs::File>,
    /// The file's columns, when it was begun by a version that wrote fewer: each row keeps to
    /// them (their indices into this version's columns).
    keep: Option<Vec<usize>>,
}

/// The columns of files from before `diag/kl_batch`, which a resumed run keeps writing.
const BEFORE_KL_BATCH: &str = "step,iteration,wall_s,steps_per_s,episodes,mean_return,mean_length,loss/policy,loss/value,loss/entropy,diag/approx_kl,diag/clip_frac,diag/explained_var,diag/grad_norm,diag/skipped_updates,lr,perf/collect_s,perf/update_s";

impl MetricsWriter {
    /// Opens `path` for appending. A new or empty file gets the header; an existing file must
    /// start with this version's header or an earlier one's (whose columns its rows then keep
    /// to), so a resumed run never appends rows under other columns.
    pub fn open(path: &Path) -> Result<Self, MetricsError> {
        let existing = match std::fs::read_to_string(path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
            Err(e) => return Err(file_error(path, e)),
        };
        let want = header();
        let keep = match existing.lines().next() {
            Some(first) if first == BEFORE_KL_BATCH => {
                let cols: Vec<&str> = want.split(',').collect();
                Some(
                    first
                        .split(',')
                        .filter_map(|c| cols.iter().position(|w| w == &c))
                        .collect(),
                )
            }
            Some(first) if first != want => {
                return Err(file_error(
                    path,
                    format!(
                        "its header is not this version's ({want}); resume with the version that started the run"
                    ),
                ));
            }
            _ => None,
        };
        let f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|e| file_error(path, e))?;
        let mut csv = csv::WriterBuilder::new().has_headers(false).from_writer(f);
        if existing.is_empty() {
            csv.write_record(want.split(','))
                .and_then(|_| Ok(csv.flush()?))
                .map_err(|e| file_error(path, e))?;
        }
        Ok(MetricsWriter {
            path: path.to_path_buf(),
            csv,
            keep,
        })
    }

    pub fn write(&mut self, row: &MetricsRow) -> Result<(), MetricsError> {
        let written = match &self.keep {
            None => self.csv.serialize(row),
            Some(keep) => {
                // The row as this version writes it, cut to the file's columns.
                let mut w = csv::WriterBuilder::new()
                    .has_headers(false)
                    .from_writer(Vec::new());
                w.serialize(row).map_err(|e| file_error(&self.path, e))?;
                let bytes = w.into_inner().map_err(|e| file_error(&self.path, e))?;
                let mut r = csv::ReaderBuilder::new()
                    .has_headers(false)
                    .from_reader(bytes.as_slice());
                let full = r
                    .records()
                    .next()
                    .transpose()
                    .map_err(|e| file_error(&self.path, e))?
                    .unwrap_or_default();
                let cut: Vec<&str> = keep.iter().map(|i| full.get(*i).unwrap_or("")).collect();
                self.csv.write_record(cut)
            }
        };
        written
            .and_then(|_| Ok(self.csv.flush()?))
            .map_err(|e| file_error(&self.path, e))
    }
}

/// Every row of a `metrics.csv`, read by column name. A missing or unknown column or a field
/// that does not parse is an error naming the file and the line.
pub fn read(path: &Path) -> Result<Vec<MetricsRow>, MetricsError> {
    let mut r = csv::Reader::from_path(path).map_err(|e| file_error(path, e))?;
    r.deserialize()
        .map(|row| row.map_err(|e| file_error(path, csv_message(&e))))
        .collect()
}

/// One row per iteration, in iteration order, the last of each: a `metrics.csv` repeats the
/// iterations after its last checkpoint when a start died, and the rerun's row is the one that
/// counts (a resumed run repeats them bit-identically, so only a row the dead start wrote past
/// its checkpoint is dropped).
pub fn last_per_iteration(rows: Vec<MetricsRow>) -> Vec<MetricsRow> {
    let last: std::collections::BTreeMap<u64, MetricsRow> =
        rows.into_iter().map(|r| (r.iteration, r)).collect();
    last.into_values().collect()
}

/// A csv error in one line: where it is and what is wrong.
fn csv_message(e: &csv::Error) -> String {
    match (e.position(), e.kind()) {
        (Some(p), csv::ErrorKind::Deserialize { err, .. }) => match err.field() {
            Some(field) => format!("line {}: field {}: {}", p.line(), field + 1, err.kind()),
            None => format!("line {}: {}", p.line(), err.kind()),
        },
        _ => e.to_string(),
    }
}

/// The JSON line `train --json` ends with; `experiment`, `bench train` and the tests read it
/// back as this type.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainSummary {
    /// Env steps the run has taken, over all its starts.
    pub steps: u64,
    pub iterations: u64,
    /// Seconds of this learner start.
    pub wall_s: f64,
    /// Steps per second of this learner start (0 when it trained nothing).
    pub steps_per_s: f64,
    /// Mean return of the episodes of the last iteration in which some ended.
    pub mean_return: Option<f64>,
    /// Minibatch updates skipped by the NaN guard.
    pub skipped_updates: usize,
    pub actors: usize,
    /// Actors respawned after a crash.
    pub respawns: u64,
    /// Rollout samples refused by their checks.
    pub dropped_samples: u64,
    /// `--verify-rollouts`: rollouts re-simulated, those refused, and the learner's seconds
    /// spent on it.
    #[serde(default)]
    pub verification: Verification,
    /// Frames and offers the learner's link refused before they reached the run (`--listen`).
    #[serde(default)]
    pub refused_frames: RefusedFrames,
    /// Stopped by Ctrl-C or SIGTERM before its last iteration.
    pub interrupted: bool,
    pub run_dir: PathBuf,
    /// The checkpoint of the last iteration.
    pub checkpoint: PathBuf,
    /// The git revision of the binary that trained (`crate::REVISION`); `unknown` in the
    /// summaries of binaries from before it was reported.
    #[serde(default = "unknown")]
    pub revision: String,
}

/// What the learner's link refused in one learner start, by kind (`ganglion_wire::FrameKind`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RefusedFrames {
    pub join: u64,
    pub announcement: u64,
    pub status: u64,
    pub rollout: u64,
}

/// What `train --verify-rollouts` did in one learner start.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Verification {
    pub checked: u64,
    pub failed: u64,
    pub seconds: f64,
}

fn unknown() -> String {
    "unknown".into()
}

impl TrainSummary {
    /// The summary in the last line of `stdout` that is a JSON object.
    pub fn from_stdout(stdout: &str) -> Result<Self, MetricsError> {
        let line = stdout
            .lines()
            .rev()
            .find(|l| l.trim_start().starts_with('{'))
            .ok_or_else(|| MetricsError::Summary("no JSON line on stdout".into()))?;
        serde_json::from_str(line).map_err(|e| MetricsError::Summary(e.to_string()))
    }
}

/// The JSON line `eval --json` prints: returns and lengths over the evaluation episodes, and
/// the task's measure.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    pub checkpoint: PathBuf,
    pub episodes: usize,
    /// The evaluation's seed (`eval --seed`); absent in summaries from before it was kept.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    pub mean_return: f64,
    /// Population standard deviation of the episodes' returns.
    pub std_return: f64,
    /// Mean episode length, steps.
    pub mean_length: f64,
    /// pr2: mean distance from the end point to the target at the episode's end, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_final_distance: Option<f64>,
    /// pr2: share of episodes that end within 0.05 m of the target.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub success_rate: Option<f64>,
    /// centipede: mean forward speed over the episode, m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_forward_speed: Option<f64>,
}

impl EvalSummary {
    /// The task's measure by its name (`mean_final_distance` or `mean_forward_speed`).
    pub fn metric(&self, name: &str) -> Option<f64> {
        match name {
            "mean_final_distance" => self.mean_final_distance,
            "mean_forward_speed" => self.mean_forward_speed,
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let p =
            std::env::temp_dir().join(format!("ganglion-metrics-{}-{name}", std::process::id()));
        let _ = std::fs::remove_file(&p);
        p
    }

    #[test]
    fn a_replayed_iteration_keeps_only_its_last_row() {
        let row = |iteration, mean_return| MetricsRow {
            iteration,
            step: iteration * 10,
            mean_return,
            ..MetricsRow::default()
        };
        let rows = vec![
            row(1, 1.0),
            row(2, 2.0),
            row(3, 3.0),
            row(2, 2.5),
            row(3, 3.5),
        ];
        let got: Vec<(u64, f64)> = last_per_iteration(rows)
            .iter()
            .map(|r| (r.iteration, r.mean_return))
            .collect();
        assert_eq!(got, [(1, 1.0), (2, 2.5), (3, 3.5)]);
    }

    #[test]
    fn header_keeps_the_published_column_names() {
        assert_eq!(
            header(),
            "step,iteration,wall_s,steps_per_s,episodes,mean_return,mean_length,loss/policy,loss/value,loss/entropy,diag/approx_kl,diag/kl_batch,diag/clip_frac,diag/explained_var,diag/grad_norm,diag/skipped_updates,lr,perf/collect_s,perf/update_s"
        );
    }

    #[test]
    fn a_file_from_before_the_batch_kl_is_continued_under_its_own_columns() {
        let path = tmp("continued.csv");
        std::fs::write(&path, format!("{BEFORE_KL_BATCH}\n")).expect("write");
        let mut w = MetricsWriter::open(&path).expect("an older header is accepted");
        let row = MetricsRow {
            step: 2048,
            iteration: 1,
            kl_batch: Some(0.5),
            lr: 3e-4,
            ..MetricsRow::default()
        };
        w.write(&row).expect("write");
        drop(w);
        let rows = read(&path).expect("reads back");
        assert_eq!(
            (rows.len(), rows[0].iteration, rows[0].lr, rows[0].kl_batch),
            (1, 1, 3e-4, None)
        );
        let text = std::fs::read_to_string(&path).expect("text");
        assert_eq!(text.lines().next(), Some(BEFORE_KL_BATCH));
        // Another header is still refused.
        std::fs::write(&path, "step,iteration\n").expect("write");
        assert!(MetricsWriter::open(&path).is_err());
    }

    #[test]
    fn a_file_from_before_the_batch_kl_reads_without_it() {
        let path = tmp("old.csv");
        std::fs::write(
            &path,
            "step,iteration,wall_s,steps_per_s,episodes,mean_return,mean_length,loss/policy,loss/value,loss/entropy,diag/approx_kl,diag/clip_frac,diag/explained_var,diag/grad_norm,diag/skipped_updates,lr,perf/collect_s,perf/update_s\n2048,1,0.2,9000,16,-78.4,100,-0.004,31.6,9.9,0.0015,0.0098,-0.06,12.0,0,0.0003,0.19,0.03\n",
        )
        .expect("write");
        let rows = read(&path).expect("an old file reads");
        assert_eq!(
            (rows.len(), rows[0].kl_batch, rows[0].approx_kl),
            (1, None, 0.0015)
        );
    }

    #[test]
    fn rows_read_back_by_name_including_nan() {
        let path = tmp("roundtrip.csv");
        let rows = [
            MetricsRow {
                step: 2048,
                iteration: 1,
                mean_return: f64::NAN,
                lr: 3e-4,
                ..MetricsRow::default()
            },
            MetricsRow {
                step: 4096,
                iteration: 2,
                episodes: 3,
                mean_return: -12.5,
                ..MetricsRow::default()
            },
        ];
        let mut w = MetricsWriter::open(&path).expect("open");
        w.write(&rows[0]).expect("write");
        drop(w);
        // A resumed run appends under the same header.
        let mut w = MetricsWriter::open(&path).expect("reopen");
        w.write(&rows[1]).expect("write");
        let back = read(&path).expect("read");
        assert_eq!(back.len(), 2);
        assert!(back[0].mean_return.is_nan());
        assert_eq!(back[0].lr, 3e-4);
        assert_eq!(back[1], rows[1]);
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn columns_are_found_by_name_not_position() {
        let path = tmp("reordered.csv");
        let h = header();
        let mut cols: Vec<&str> = h.split(',').collect();
        cols.swap(0, 5);
        let mut vals = vec!["0"; cols.len()];
        vals[0] = "-7.5"; // now the mean_return column
        vals[5] = "8192"; // now the step column
        std::fs::write(&path, format!("{}\n{}\n", cols.join(","), vals.join(","))).expect("write");
        let rows = read(&path).expect("read");
        assert_eq!((rows[0].step, rows[0].mean_return), (8192, -7.5));
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn a_renamed_or_bad_column_is_an_error_naming_the_file() {
        let path = tmp("renamed.csv");
        let renamed = header().replace("mean_return", "avg_return");
        let row = vec!["0"; renamed.split(',').count()].join(",");
        std::fs::write(&path, format!("{renamed}\n{row}\n")).expect("write");
        let err = read(&path).expect_err("renamed column").to_string();
        assert!(err.starts_with(&path.display().to_string()), "{err}");
        assert!(
            err.contains("avg_return") || err.contains("mean_return"),
            "{err}"
        );
        assert!(
            MetricsWriter::open(&path).is_err(),
            "appending under another header"
        );
        let mut bad = vec!["0"; header().split(',').count()];
        bad[1] = "two";
        std::fs::write(&path, format!("{}\n{}\n", header(), bad.join(","))).expect("write");
        let err = read(&path).expect_err("bad field").to_string();
        assert!(err.contains("line 2: field 2"), "{err}");
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn summary_round_trips_through_its_json_line() {
        let s = TrainSummary {
            steps: 4096,
            iterations: 2,
            wall_s: 1.5,
            steps_per_s: 2730.7,
            mean_return: None,
            skipped_updates: 0,
            actors: 0,
            respawns: 0,
            dropped_samples: 0,
            verification: Verification::default(),
            refused_frames: RefusedFrames::default(),
            interrupted: false,
            run_dir: "runs/a".into(),
            checkpoint: "runs/a/checkpoints/ckpt-000002.safetensors".into(),
            revision: "0123abc".into(),
        };
        let line = serde_json::to_string(&s).expect("serialises");
        assert!(line.contains("\"mean_return\":null"), "{line}");
        let stdout = format!("progress\n{line}\n");
        assert_eq!(TrainSummary::from_stdout(&stdout).expect("reads back"), s);
        assert!(TrainSummary::from_stdout("{\"steps\": 1}").is_err());
        // A summary of a binary from before the revision was reported reads as `unknown`.
        let old = line.replace(",\"revision\":\"0123abc\"", "");
        assert_ne!(old, line);
        assert_eq!(
            TrainSummary::from_stdout(&old).expect("reads").revision,
            "unknown"
        );
    }
}
