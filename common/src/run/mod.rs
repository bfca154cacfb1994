//! What a run folder tells every process of the run: the `[run]` table of `config.toml` and
//! the `pipeline.toml` of the current learner start.

use crate::env::{EnvKind, EnvSpec, ObsSet, TaskTable};
use crate::knob::{self, KnobError};
use crate::policy::{HeadKind, HeadSharing, PolicyKind, PolicySpec};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

mod file;
mod folder;
pub mod ppo;

pub use file::{ConfigFile, RunFile};
pub use folder::{
    Lock, copy_atomic, create, default_dir, latest_checkpoint, lock, replace_atomic, write_atomic,
};

/// What a run was asked to do; written as the `[run]` table of `config.toml`. The ranges of the
/// numeric keys are in `knob::run`; [`RunSection::validate`] checks them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    pub env: EnvKind,
    /// What the nodes observe (`--obs`). Absent in runs written before observation sets
    /// existed, which used the task's default (pr2: `jacobian`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub obs: Option<ObsSet>,
    /// The robot file of the generic tasks (`--robot`), absolute; absent for the built-in
    /// tasks and for a generic task on its default robot.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot: Option<String>,
    pub policy: PolicyKind,
    pub feature_dim: usize,
    pub head: HeadKind,
    /// `individual`'s head sharing, `per-joint` or `per-type` (absent: per-joint).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub head_sharing: Option<HeadSharing>,
    /// Env steps to train for ([1, 10^12]).
    pub steps: u64,
    /// Run seed (any u64).
    pub seed: u64,
    /// Envs over all collectors ([1, 4096]; a multiple of `actors`).
    pub envs: usize,
    /// Actor processes; 0 collects in the learner ([0, 64]).
    #[serde(default)]
    pub actors: usize,
    /// Steps each env takes per iteration: derived, `ppo.steps_per_iter` over `envs` rounded
    /// up. The learner always writes it (actors read it) and refuses a file whose value
    /// disagrees; 0 or absent means "derive it".
    #[serde(default)]
    pub steps_per_env: usize,
    /// Which episodes are recorded to MCAP: `all`, `none` or `every=N`.
    #[serde(default)]
    pub record: RecordMode,
    /// Recording files rotate at this size, MiB ([1, 1048576]).
    #[serde(default = "default_rotate_mib")]
    pub rotate_mib: u64,
    /// The `[task]` table beside `[run]` in `config.toml` (empty: the task's defaults).
    #[serde(skip)]
    pub task: TaskTable,
}

fn default_rotate_mib() -> u64 {
    DEFAULT_ROTATE_BYTES >> 20
}

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("{path}: {message}")]
    File { path: PathBuf, message: String },
    /// A TOML syntax or type error, already one line naming the file (see [`toml_error`]).
    #[error("{0}")]
    Toml(String),
}

impl RunError {
    /// A bad setting of the file `label`.
    pub fn at(label: &str, e: KnobError) -> Self {
        RunError::File {
            path: label.into(),
            message: e.to_string(),
        }
    }
}

/// One line for a TOML error in `text` read from `label`: `label:LINE: message`, with the key
/// named (`label:LINE: key: message`) when the error points at the value of a `key = value`
/// line, since serde's type errors do not name it.
pub fn toml_error(label: &str, text: &str, e: &toml::de::Error) -> String {
    let message = e.message().replace('\n', " ");
    let Some(span) = e.span() else {
        return format!("{label}: {message}");
    };
    let before = text.get(..span.start).unwrap_or(text);
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let line_no = before.matches('\n').count() + 1;
    let line = text[line_start..].lines().next().unwrap_or("");
    let key = line
        .split_once('=')
        .filter(|(k, _)| span.start > line_start + k.len())
        .map(|(k, _)| k.trim())
        .filter(|k| !k.is_empty() && !k.starts_with('['));
    match key {
        Some(key) => format!("{label}:{line_no}: {key}: {message}"),
        None => format!("{label}:{line_no}: {message}"),
    }
}

impl RunSection {
    /// Checks what serde cannot: numbers in their ranges, `envs` a multiple of `actors`, and
    /// the task on its robot with its `[task]` table (the names were parsed on reading).
    /// `steps_per_env` depends on the PPO table and is checked by the learner.
    pub fn validate(&self) -> Result<(), KnobError> {
        let task = |key: &str, value: String| {
            self.env_spec()
                .map(|_| ())
                .map_err(|reason| KnobError::invalid(key, value, reason))
        };
        if let Some(obs) = self.obs {
            task("obs", format!("{:?}", obs.name()))?;
        }
        if let Some(robot) = &self.robot {
            task("robot", format!("{robot:?}"))?;
        }
        if !self.task.is_empty() {
            self.env_spec().map_err(KnobError::Task)?;
        }
        if self.head_sharing == Some(HeadSharing::PerType) && self.policy != PolicyKind::Individual
        {
            return Err(KnobError::invalid(
                "head_sharing",
                "\"per-type\"",
                format!("is for individual, not {}", self.policy),
            ));
        }
        knob::run::STEPS.check("steps", self.steps)?;
        knob::run::ENVS.check("envs", self.envs)?;
        knob::run::ACTORS.check("actors", self.actors)?;
        knob::run::FEATURE_DIM.check("feature_dim", self.feature_dim)?;
        knob::run::ROTATE_MIB.check("rotate_mib", self.rotate_mib)?;
        if self.actors > 0 && !self.envs.is_multiple_of(self.actors) {
            return Err(KnobError::invalid(
                "envs",
                self.envs,
                format!("not a multiple of actors = {}", self.actors),
            ));
        }
        Ok(())
    }

    /// The task, its observation set and its robot file (loaded once per process).
    pub fn env_spec(&self) -> Result<EnvSpec, String> {
        let robot = self.robot.as_deref().map(Path::new);
        EnvSpec::build(Some(self.env), self.obs, robot)?.with_task(&self.task)
    }

    /// The policy architecture.
    pub fn spec(&self) -> PolicySpec {
        PolicySpec {
            kind: self.policy,
            k: self.feature_dim,
            head: self.head,
            sharing: self.head_sharing.unwrap_or_default(),
        }
    }

    /// Envs each actor steps.
    pub fn envs_per_actor(&self) -> usize {
        self.envs / self.actors.max(1)
    }
}

/// `pipeline.toml`: the iceoryx2 run id of the learner start that is running, so actors
/// started by hand find its services.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PipelineFile {
    pub run_id: String,
    /// How many times a learner has started on this folder before this one (0 = first).
    pub start: u32,
    /// Process id of the learner.
    pub learner_pid: u32,
    /// The checkpoint this start resumed from; actors restore their envs from it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resume_from: Option<PathBuf>,
}

impl PipelineFile {
    pub fn path(dir: &Path) -> PathBuf {
        dir.join("pipeline.toml")
    }

    pub fn read(dir: &Path) -> Result<Self, RunError> {
        let path = Self::path(dir);
        let text = read(&path)?;
        toml::from_str(&text).map_err(|e| RunError::File {
            path,
            message: e.message().to_string(),
        })
    }

    /// Written through a temporary file and a rename.
    pub fn write(&self, dir: &Path) -> Result<(), RunError> {
        let text = toml::to_string(self).expect("pipeline file serialises");
        write_atomic(&Self::path(dir), text.as_bytes())
    }
}

fn read(path: &Path) -> Result<String, RunError> {
    std::fs::read_to_string(path).map_err(|e| RunError::File {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Default size at which a file is closed and the next one begun.
pub const DEFAULT_ROTATE_BYTES: u64 = 256 << 20;

/// Which episodes to record (`all` by default).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum RecordMode {
    None,
    #[default]
    All,
    /// Every n-th episode of each recorder.
    Every(u64),
}

impl std::str::FromStr for RecordMode {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "none" => Ok(RecordMode::None),
            "all" => Ok(RecordMode::All),
            _ => match s.strip_prefix("every=").map(str::parse::<u64>) {
                Some(Ok(n)) if n >= 1 => Ok(RecordMode::Every(n)),
                _ => Err(format!("{s:?}: expected all, none or every=N with N ≥ 1")),
            },
        }
    }
}

impl Serialize for RecordMode {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for RecordMode {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        String::deserialize(d)?
            .parse()
            .map_err(serde::de::Error::custom)
    }
}

impl std::fmt::Display for RecordMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RecordMode::None => write!(f, "none"),
            RecordMode::All => write!(f, "all"),
            RecordMode::Every(n) => write!(f, "every={n}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RUN: &str = "[run]\nenv = \"pr2\"\npolicy = \"individual\"\nfeature_dim = 4\nhead = \"linear\"\nsteps = 4096\nseed = 1\nenvs = 8\nactors = 2\n";

    fn check(text: &str, expected: Result<(), &str>) {
        let dir = std::env::temp_dir().join(format!("ganglion-run-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        std::fs::write(dir.join("config.toml"), text).expect("write");
        let got = RunFile::read(&dir).map(|_| ());
        let _ = std::fs::remove_dir_all(&dir);
        let label = dir.join("config.toml").display().to_string();
        match (got, expected) {
            (Ok(()), Ok(())) => {}
            (Err(e), Err(want)) => assert_eq!(e.to_string(), format!("{label}{want}"), "{text}"),
            (got, want) => panic!("{text}: got {got:?}, want {want:?}"),
        }
    }

    #[test]
    fn the_run_table_is_validated_where_actors_read_it() {
        check(RUN, Ok(()));
        check(
            &RUN.replace("envs = 8", "envs = 0"),
            Err(": envs = 0 is out of range [1, 4096]"),
        );
        check(
            &RUN.replace("envs = 8", "envs = 7"),
            Err(": envs = 7: not a multiple of actors = 2"),
        );
        check(
            &RUN.replace("head = \"linear\"", "head = \"wide\""),
            Err(":5: head: unknown head 'wide' (linear or mlp)"),
        );
        check(
            &RUN.replace("feature_dim = 4", "feature_dim = 4096"),
            Err(": feature_dim = 4096 is out of range [1, 1024]"),
        );
        check(
            &RUN.replace(
                "env = \"pr2\"",
                "env = \"locomotion\"\nrobot = \"/nonexistent/r.xml\"",
            ),
            Err(
                ": robot = \"/nonexistent/r.xml\": /nonexistent/r.xml: cannot read: No such file or directory (os error 2)",
            ),
        );
        check(
            &RUN.replace("seed = 1", "seed = -1"),
            Err(":7: seed: invalid value: integer `-1`, expected u64"),
        );
        check(
            &format!("{RUN}colour = 3\n"),
            Err(
                ":10: unknown field `colour`, expected one of `env`, `obs`, `robot`, `policy`, `feature_dim`, `head`, `head_sharing`, `steps`, `seed`, `envs`, `actors`, `steps_per_env`, `record`, `rotate_mib`",
            ),
        );
    }
}
