//! What a sweep keeps of each run: `time.json` (its time over every start) and `result.json`
//! (what `report` reads), as typed files.

use super::preset::default_obs;
use anyhow::Context;
use ganglion_common::cpu::CpuUse;
use ganglion_common::metrics::{EvalSummary, TrainSummary};
use ganglion_common::policy::ParamCounts;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A run's `time.json`: its training time summed over its starts, including starts that
/// failed or were interrupted. Files from before the CPU of other processes was recorded read
/// with `others_cpu_s` absent.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunTime {
    /// Wall seconds of `train`.
    pub wall_s: f64,
    /// CPU seconds of the learner and its actors (`getrusage`).
    pub cpu_s: f64,
    /// CPU seconds every other process of the machine used meanwhile (`/proc/stat`); absent
    /// when some start could not read it.
    #[serde(default)]
    pub others_cpu_s: Option<f64>,
    /// The machine's CPU seconds over the starts (wall × cores), the denominator of
    /// [`RunTime::others_share`].
    #[serde(default)]
    pub capacity_s: f64,
    pub starts: u64,
    /// The revision of the binary of each start, repeats removed.
    #[serde(default)]
    pub revisions: Vec<String>,
    /// Starts that died with their sweep (killed before `train` returned), counted in
    /// `starts` with the time of their last heartbeat.
    #[serde(default)]
    pub lost_starts: u64,
    /// The start in progress: written before `train` starts and refreshed every
    /// [`HEARTBEAT_S`] while it runs, so a start killed with its sweep still counts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub open: Option<OpenStart>,
}

/// Seconds between refreshes of a start in progress in `time.json`.
pub const HEARTBEAT_S: u64 = 10;

/// What a start in progress had used at its last heartbeat.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OpenStart {
    pub revision: String,
    pub used: CpuUse,
}

impl RunTime {
    /// Adds one start, measured by a `cpu::CpuClock`, of a binary of `revision`.
    pub fn add(&mut self, u: &CpuUse, revision: &str) {
        let cores = ganglion_common::cpu::cores() as f64;
        self.others_cpu_s = if self.starts == 0 {
            u.others_cpu_s
        } else {
            self.others_cpu_s.zip(u.others_cpu_s).map(|(a, b)| a + b)
        };
        self.wall_s += u.wall_s;
        self.cpu_s += u.own_cpu_s;
        self.capacity_s += u.wall_s * cores;
        self.starts += 1;
        if !self.revisions.iter().any(|r| r == revision) {
            self.revisions.push(revision.to_string());
        }
    }

    /// Counts a start that was still open, one whose sweep died with it, at its last
    /// heartbeat; returns its wall seconds.
    pub fn close_lost(&mut self) -> Option<f64> {
        let open = self.open.take()?;
        self.add(&open.used, &open.revision);
        self.lost_starts += 1;
        Some(open.used.wall_s)
    }

    /// The share of the machine other processes used during the run's starts.
    pub fn others_share(&self) -> Option<f64> {
        self.others_cpu_s
            .filter(|_| self.capacity_s > 0.0)
            .map(|o| o / self.capacity_s)
    }
}

/// A finished run's `result.json`. Its presence in `runs/<name>/` is what makes the run
/// finished.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    pub name: String,
    /// One of `preset::VARIANTS`.
    pub variant: String,
    pub env: String,
    /// The run's observation set (its config.toml `[run] obs`); absent in results from
    /// before `--obs`, which used the task's default.
    #[serde(default)]
    pub obs: Option<String>,
    pub policy: String,
    pub head: String,
    pub k: u64,
    pub seed: u64,
    /// Env steps trained.
    pub steps: u64,
    pub wall_s: f64,
    pub cpu_s: f64,
    #[serde(default)]
    pub others_cpu_s: Option<f64>,
    /// The share of the machine other processes used while it trained (see `RunTime`).
    #[serde(default)]
    pub others_share: Option<f64>,
    pub starts: u64,
    /// Starts that died with their sweep (see `RunTime::lost_starts`): their time is in
    /// `wall_s`, with the iterations after their last checkpoint, which were trained again.
    #[serde(default)]
    pub lost_starts: u64,
    /// The revision of the binary that trained it, or several joined by `+` when its starts
    /// ran different ones (`--allow-revision`); absent in results from before it was recorded.
    #[serde(default)]
    pub revision: Option<String>,
    /// Why the sweep's `timing-exclusions.toml` leaves this run's times out; set by the report
    /// when it loads the runs, never stored in `result.json`.
    #[serde(skip)]
    pub untimed: Option<String>,
    pub train: TrainSummary,
    pub eval: EvalSummary,
    pub params: ParamCounts,
}

impl RunResult {
    pub fn obs(&self) -> &str {
        self.obs
            .as_deref()
            .unwrap_or_else(|| default_obs(&self.env))
    }

    pub fn revision(&self) -> &str {
        self.revision.as_deref().unwrap_or("unknown")
    }

    /// The eval measure `mkey`, NaN where the run has none.
    pub fn metric(&self, mkey: &str) -> f64 {
        self.eval.metric(mkey).unwrap_or(f64::NAN)
    }
}

pub fn write_json<T: Serialize>(path: &Path, v: &T) -> anyhow::Result<()> {
    Ok(ganglion_common::run::write_atomic(
        path,
        &serde_json::to_vec_pretty(v)?,
    )?)
}

/// The file at `path` as `T`; `None` when it does not exist, an error naming the file when it
/// does not parse.
pub fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> anyhow::Result<Option<T>> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    serde_json::from_slice(&bytes)
        .map(Some)
        .with_context(|| format!("{}: not a valid {}", path.display(), file_name(path)))
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// The `[run] obs` of a run folder's config.toml, or the task's default where it names none.
pub fn config_obs(dir: &Path, env: &str) -> anyhow::Result<String> {
    let path = dir.join("config.toml");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let v: toml::Value = toml::from_str(&text).map_err(|e| {
        anyhow::anyhow!(
            "{}",
            ganglion_common::run::toml_error(&path.display().to_string(), &text, &e)
        )
    })?;
    Ok(v.get("run")
        .and_then(|r| r.get("obs"))
        .and_then(|o| o.as_str())
        .unwrap_or_else(|| default_obs(env))
        .to_string())
}

/// A finished pr2 run with the given eval distance and wall time, for the tests of the
/// modules that read results.
#[cfg(test)]
pub fn sample(variant: &str, k: u64, seed: u64, distance: f64, wall_s: f64) -> RunResult {
    let name = format!("{variant}-k{k}-s{seed}");
    RunResult {
        name: name.clone(),
        variant: variant.into(),
        env: "pr2".into(),
        obs: Some("broadcast".into()),
        policy: variant.split('-').next().unwrap_or(variant).into(),
        head: "linear".into(),
        k,
        seed,
        steps: 1_000_000,
        wall_s,
        cpu_s: 2.0 * wall_s,
        others_cpu_s: Some(0.0),
        others_share: Some(0.0),
        starts: 1,
        lost_starts: 0,
        revision: Some("abc".into()),
        untimed: None,
        train: TrainSummary {
            steps: 1_000_000,
            iterations: 489,
            wall_s,
            steps_per_s: 1e6 / wall_s,
            mean_return: Some(-10.0),
            skipped_updates: 0,
            actors: 2,
            respawns: 0,
            dropped_samples: 0,
            verification: Default::default(),
            refused_frames: Default::default(),
            interrupted: false,
            run_dir: format!("work/{name}").into(),
            checkpoint: format!("work/{name}/checkpoints/ckpt-000489.safetensors").into(),
            revision: "abc".into(),
        },
        eval: EvalSummary {
            checkpoint: "ckpt".into(),
            episodes: 100,
            seed: Some(12345),
            mean_return: -10.0,
            std_return: 1.0,
            mean_length: 100.0,
            mean_final_distance: Some(distance),
            success_rate: Some(1.0),
            mean_forward_speed: None,
        },
        params: ParamCounts {
            total: 100 * k as usize,
            policy_total: 60 * k as usize,
            encoder: 40 * k as usize,
            propagation: 10 * k as usize,
            heads: 10 * k as usize,
            log_std: 7,
            value: 40 * k as usize,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn start(wall_s: f64, others: Option<f64>) -> CpuUse {
        CpuUse {
            wall_s,
            own_cpu_s: wall_s,
            others_cpu_s: others,
            others_share: None,
        }
    }

    #[test]
    fn time_sums_starts_and_the_share_of_other_processes() {
        let mut t = RunTime::default();
        t.add(&start(10.0, Some(1.0)), "aaa");
        t.add(&start(30.0, Some(3.0)), "aaa");
        assert_eq!((t.wall_s, t.starts, t.revisions.len()), (40.0, 2, 1));
        let cores = ganglion_common::cpu::cores() as f64;
        let share = t.others_share().expect("measured");
        assert!((share - 4.0 / (40.0 * cores)).abs() < 1e-12, "{share}");
        // One start without /proc/stat makes the whole run unmeasured; a second binary is kept.
        t.add(&start(1.0, None), "bbb");
        assert_eq!((t.others_share(), t.revisions.len()), (None, 2));
        // A time.json from before the field reads as unmeasured.
        let old: RunTime =
            serde_json::from_str(r#"{"wall_s": 5.0, "cpu_s": 9.0, "starts": 1}"#).expect("old");
        assert_eq!((old.others_share(), old.starts), (None, 1));
    }

    #[test]
    fn a_start_that_died_with_its_sweep_counts_at_its_last_heartbeat() {
        let mut t = RunTime::default();
        t.add(&start(100.0, Some(0.0)), "aaa");
        t.open = Some(OpenStart {
            revision: "aaa".into(),
            used: start(520.0, Some(5.0)),
        });
        let back: RunTime =
            serde_json::from_str(&serde_json::to_string(&t).expect("json")).expect("reads");
        assert_eq!(back, t);
        let mut t = back;
        assert_eq!(t.close_lost(), Some(520.0));
        assert_eq!((t.starts, t.lost_starts, t.wall_s), (2, 1, 620.0));
        assert_eq!(t.others_cpu_s, Some(5.0));
        assert!(t.open.is_none());
        assert_eq!(t.close_lost(), None, "closed once");
    }
}
