//! The run folder: its `config.toml` (and what `--config` reads), default name, and the
//! exclusive files inside.

use super::ppo::PpoConfig;
use super::{RunError, RunSection, toml_error};
use crate::env::{EnvSpec, TaskTable};
use crate::knob::KnobError;
use crate::policy::PolicySpec;
use serde::{Deserialize, Serialize};
use std::path::Path;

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
    pub fn from_toml(text: &str, label: &str) -> Result<Self, RunError> {
        let mut f: RunFile =
            toml::from_str(text).map_err(|e| RunError::Toml(toml_error(label, text, &e)))?;
        f.check_derived().map_err(|e| RunError::at(label, e))?;
        Ok(f)
    }

    /// Reads and validates `dir/config.toml`.
    pub fn read(dir: &Path) -> Result<Self, RunError> {
        let path = dir.join("config.toml");
        Self::from_toml(&super::read(&path)?, &path.display().to_string())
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
    pub fn env_spec(&self) -> Result<EnvSpec, RunError> {
        self.run.env_spec().map_err(RunError::Toml)
    }

    pub fn spec(&self) -> PolicySpec {
        self.run.spec()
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
    pub fn read(path: &Path) -> Result<Self, RunError> {
        let text = std::fs::read_to_string(path).map_err(|e| RunError::File {
            path: path.to_path_buf(),
            message: format!("cannot read it: {e}"),
        })?;
        Self::from_toml(&text, &path.display().to_string())
    }

    pub fn from_toml(text: &str, label: &str) -> Result<Self, RunError> {
        let toml_err = |e: toml::de::Error| RunError::Toml(toml_error(label, text, &e));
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
            t.ppo.check().map_err(|e| RunError::at(label, e))?;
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

#[cfg(test)]
mod tests {
    use super::*;

    fn section() -> RunSection {
        RunSection {
            env: crate::env::EnvKind::Pr2,
            obs: None,
            robot: None,
            policy: crate::policy::PolicyKind::Individual,
            feature_dim: 4,
            head: crate::policy::HeadKind::Linear,
            head_sharing: None,
            steps: 2048,
            seed: 1,
            envs: 8,
            actors: 0,
            steps_per_env: 256,
            record: crate::run::RecordMode::None,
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
        run.env = crate::env::EnvKind::Locomotion;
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

    /// Every `config.toml` committed under `docs/results/` (the runs, the checkpoints' configs
    /// and the actors' copies are all this one format) reads with the one reader. Robot paths
    /// were written absolute on the machine that ran them; they are mapped onto this checkout.
    #[test]
    fn every_committed_run_config_reads_with_the_one_reader() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let mut stack = vec![root.join("docs/results")];
        let mut read = 0;
        while let Some(dir) = stack.pop() {
            for entry in std::fs::read_dir(&dir).expect("docs/results is readable") {
                let path = entry.expect("entry").path();
                if path.is_dir() {
                    stack.push(path);
                } else if path.file_name().is_some_and(|n| n == "config.toml") {
                    let text = std::fs::read_to_string(&path).expect("readable");
                    let here = format!("\"{}/common/assets/", root.display());
                    let text = text.replace("\"/work/main/common/assets/", &here);
                    let label = path.display().to_string();
                    if let Err(e) = RunFile::from_toml(&text, &label) {
                        panic!("{e}");
                    }
                    read += 1;
                }
            }
        }
        assert!(read >= 100, "only {read} committed configs found");
    }
}
