//! The run folder: its `config.toml` (and what `--config` reads), default name, and the
//! exclusive files inside.

use crate::config::PpoConfig;
use anyhow::Context;
use ganglion_common::env::{EnvKind, EnvSpec, TaskTable};
use ganglion_common::knob::KnobError;
use ganglion_common::policy::PolicySpec;
pub use ganglion_common::run::RunSection;
use ganglion_common::run::toml_error;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The whole `config.toml` of a run: what `--resume` and the actors read, and what
/// `train --config` accepts to repeat a run.
/// Its `[task]` table is `run.task`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(from = "RunFileTables", into = "RunFileTables")]
pub struct RunFile {
    pub run: RunSection,
    /// PPO settings; an absent table means the defaults.
    pub ppo: PpoConfig,
}

/// The tables of `config.toml` as they are written: `[run]`, `[task]` (when not empty) and
/// `[ppo]`.
#[derive(Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RunFileTables {
    run: RunSection,
    #[serde(default, skip_serializing_if = "TaskTable::is_empty")]
    task: TaskTable,
    #[serde(default)]
    ppo: PpoConfig,
}

impl From<RunFileTables> for RunFile {
    fn from(t: RunFileTables) -> Self {
        let mut run = t.run;
        run.task = t.task;
        RunFile { run, ppo: t.ppo }
    }
}

impl From<RunFile> for RunFileTables {
    fn from(f: RunFile) -> Self {
        RunFileTables {
            task: f.run.task.clone(),
            run: f.run,
            ppo: f.ppo,
        }
    }
}

impl RunFile {
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a run config serialises")
    }

    /// Reads and validates a whole `config.toml`: both tables' keys, and the derived
    /// `steps_per_env` against `ppo.steps_per_iter` and `envs` (filled in when absent).
    pub fn from_toml(text: &str, label: &str) -> anyhow::Result<Self> {
        let mut f: RunFile =
            toml::from_str(text).map_err(|e| anyhow::anyhow!(toml_error(label, text, &e)))?;
        f.check_derived()
            .map_err(|e| anyhow::anyhow!("{label}: {e}"))?;
        Ok(f)
    }

    fn check_derived(&mut self) -> Result<(), KnobError> {
        self.ppo.check()?;
        self.run.validate()?;
        let derived = self.ppo.steps_per_env(self.run.envs);
        match self.run.steps_per_env {
            0 => self.run.steps_per_env = derived,
            n if n == derived => {}
            n => {
                return Err(KnobError::invalid(
                    "steps_per_env",
                    n,
                    format!(
                        "disagrees with ppo.steps_per_iter = {} over envs = {}, which give {derived}; leave it out to derive it",
                        self.ppo.steps_per_iter, self.run.envs
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The task and its observation set.
    pub fn env_spec(&self) -> anyhow::Result<EnvSpec> {
        self.run.env_spec().map_err(anyhow::Error::msg)
    }

    pub fn spec(&self) -> anyhow::Result<PolicySpec> {
        self.run.spec().map_err(anyhow::Error::msg)
    }
}

/// What `train --config` reads: a run's whole `config.toml` (a `[run]` table, and `[ppo]` and
/// `[task]`), or settings alone: PPO settings as a bare table, or `[ppo]` and `[task]` tables.
#[derive(Debug)]
// Read once per start, so the size of the larger variant does not matter.
#[allow(clippy::large_enum_variant)]
pub enum ConfigFile {
    Run(RunFile),
    Settings { ppo: PpoConfig, task: TaskTable },
}

impl ConfigFile {
    pub fn read(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        Self::from_toml(&text, &path.display().to_string())
    }

    pub fn from_toml(text: &str, label: &str) -> anyhow::Result<Self> {
        let toml_err = |e: toml::de::Error| anyhow::anyhow!(toml_error(label, text, &e));
        let table: toml::Table = toml::from_str(text).map_err(toml_err)?;
        if table.contains_key("run") {
            return RunFile::from_toml(text, label).map(ConfigFile::Run);
        }
        if table.contains_key("ppo") || table.contains_key("task") {
            #[derive(Deserialize)]
            #[serde(deny_unknown_fields)]
            struct Tables {
                #[serde(default)]
                ppo: PpoConfig,
                #[serde(default)]
                task: TaskTable,
            }
            let mut t: Tables = toml::from_str(text).map_err(toml_err)?;
            t.ppo.check().map_err(|e| anyhow::anyhow!("{label}: {e}"))?;
            return Ok(ConfigFile::Settings {
                ppo: t.ppo,
                task: t.task,
            });
        }
        let ppo = PpoConfig::from_toml(text, label)?;
        Ok(ConfigFile::Settings {
            ppo,
            task: TaskTable::default(),
        })
    }
}

/// `recordings/<env>-<policy>-k<K>-<UTC time>/`.
pub fn default_dir(env: EnvKind, spec: &PolicySpec) -> PathBuf {
    PathBuf::from("recordings").join(format!("{env}-{}-k{}-{}", spec.kind, spec.k, utc_stamp()))
}

/// Creates the run folder and its `checkpoints/`.
pub fn create(dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir.join("checkpoints"))
        .with_context(|| format!("cannot create run folder {}", dir.display()))
}

/// Writes `bytes` to `path` through a temporary file and a rename, so a crash never leaves a
/// half-written file under the final name.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, bytes)
        .and_then(|_| std::fs::rename(&tmp, path))
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Holds an exclusive `flock` on the run folder for as long as it lives, so a second learner
/// on the same folder refuses to start.
pub struct Lock(#[allow(dead_code)] std::fs::File);

pub fn lock(dir: &Path) -> anyhow::Result<Lock> {
    use std::os::fd::AsRawFd;
    let path = dir.join(".lock");
    let f = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .with_context(|| format!("cannot open {}", path.display()))?;
    // SAFETY: flock on a file descriptor we own.
    let rc = unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
    anyhow::ensure!(
        rc == 0,
        "{}: another learner is already running on this run folder",
        dir.display()
    );
    Ok(Lock(f))
}

/// The newest `checkpoints/ckpt-*.safetensors` of a run folder.
pub fn latest_checkpoint(dir: &Path) -> anyhow::Result<PathBuf> {
    let ck = dir.join("checkpoints");
    let mut found: Vec<PathBuf> = std::fs::read_dir(&ck)
        .with_context(|| format!("cannot read {}", ck.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("ckpt-") && n.ends_with(".safetensors"))
        })
        .collect();
    found.sort();
    found
        .pop()
        .with_context(|| format!("{}: no checkpoint to resume from", ck.display()))
}

/// `YYYYmmdd-HHMMSS` in UTC, from the system clock (civil-from-days, no time-zone data).
fn utc_stamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn section() -> RunSection {
        RunSection {
            env: "pr2".into(),
            obs: None,
            robot: None,
            policy: "individual".into(),
            feature_dim: 4,
            head: "linear".into(),
            head_sharing: None,
            steps: 2048,
            seed: 1,
            envs: 8,
            actors: 0,
            steps_per_env: 256,
            record: "none".into(),
            rotate_mib: 256,
            task: TaskTable::default(),
        }
    }

    #[test]
    fn a_run_written_before_the_std_floor_keeps_none() {
        let f = RunFile {
            run: section(),
            ppo: PpoConfig {
                obs_std_floor: 0.1,
                ..PpoConfig::default()
            },
        };
        let text = f.to_toml();
        assert_eq!(
            RunFile::from_toml(&text, "new")
                .expect("new")
                .ppo
                .obs_std_floor,
            0.1
        );
        let old: String = text
            .lines()
            .filter(|l| !l.starts_with("obs_std_floor"))
            .map(|l| format!("{l}\n"))
            .collect();
        assert_eq!(
            RunFile::from_toml(&old, "old")
                .expect("old")
                .ppo
                .obs_std_floor,
            0.0
        );
    }

    #[test]
    fn the_task_table_round_trips_and_is_checked() {
        let mut run = section();
        run.env = "locomotion".into();
        run.task = toml::from_str("ctrl_cost = 0.25\nmax_steps = 300").expect("task");
        let f = RunFile {
            run,
            ppo: PpoConfig::default(),
        };
        let text = f.to_toml();
        assert!(text.contains("[task]"), "{text}");
        let back = RunFile::from_toml(&text, "c.toml").expect("round trip");
        assert_eq!(back, f);
        let spec = back.env_spec().expect("spec");
        assert_eq!(spec.task.map(|t| t.max_steps), Some(Some(300)));
        // No [task] table is written when nothing is overridden.
        assert!(
            !RunFile {
                run: section(),
                ppo: PpoConfig::default()
            }
            .to_toml()
            .contains("[task]")
        );
        let bad = text.replace("ctrl_cost = 0.25", "ctrl_cost = 1e300");
        let e = RunFile::from_toml(&bad, "c.toml").unwrap_err().to_string();
        assert!(
            e.starts_with("c.toml: ") && e.contains("task.ctrl_cost"),
            "{e}"
        );
        let pr2 = text.replace("env = \"locomotion\"", "env = \"pr2\"");
        let e = RunFile::from_toml(&pr2, "c.toml").unwrap_err().to_string();
        assert!(e.contains("takes no [task] table"), "{e}");
        let settings = ConfigFile::from_toml("[task]\nhealthy_reward = 0.5\n", "t.toml");
        assert!(
            matches!(settings, Ok(ConfigFile::Settings { task, .. }) if task.healthy_reward == Some(0.5))
        );
    }
}
