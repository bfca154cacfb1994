//! What a run folder tells every process of the run: the `[run]` table of `config.toml` and
//! the `pipeline.toml` of the current learner start.

use crate::env::EnvKind;
use crate::policy::{HeadKind, PolicyKind, PolicySpec};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// What a run was asked to do; written as the `[run]` table of `config.toml`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    pub env: String,
    pub policy: String,
    pub feature_dim: usize,
    pub head: String,
    pub steps: u64,
    pub seed: u64,
    /// Envs over all collectors.
    pub envs: usize,
    /// Actor processes; 0 collects in the learner.
    #[serde(default)]
    pub actors: usize,
    /// Steps each env takes per iteration.
    #[serde(default)]
    pub steps_per_env: usize,
    /// Which episodes are recorded to MCAP: `all`, `none` or `every=N`.
    #[serde(default = "default_record")]
    pub record: String,
    /// Recording files rotate at this size, MiB.
    #[serde(default = "default_rotate_mib")]
    pub rotate_mib: u64,
}

fn default_record() -> String {
    "all".into()
}

fn default_rotate_mib() -> u64 {
    crate::record::DEFAULT_ROTATE_BYTES >> 20
}

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("{path}: {message}")]
    File { path: PathBuf, message: String },
}

impl RunSection {
    pub fn env_kind(&self) -> Result<EnvKind, String> {
        self.env.parse()
    }

    pub fn spec(&self) -> Result<PolicySpec, String> {
        Ok(PolicySpec {
            kind: self.policy.parse::<PolicyKind>()?,
            k: self.feature_dim,
            head: self.head.parse::<HeadKind>()?,
        })
    }

    pub fn record_mode(&self) -> Result<crate::record::RecordMode, String> {
        self.record.parse()
    }

    /// A recorder for collector `actor` (incarnation `incarnation`) of the run in `dir`, or
    /// `None` when the run records nothing.
    pub fn recorder(
        &self,
        dir: &Path,
        actor: u32,
        incarnation: u32,
        env: &dyn crate::env::Env,
        n_envs: usize,
    ) -> Result<Option<crate::record::Recorder>, RunError> {
        let mode = self.record_mode().map_err(|message| RunError::File {
            path: dir.join("config.toml"),
            message: format!("record: {message}"),
        })?;
        if mode == crate::record::RecordMode::None {
            return Ok(None);
        }
        let cfg = crate::record::RecorderConfig {
            dir: dir.join("episodes"),
            prefix: "actor",
            actor,
            incarnation,
            mode,
            rotate_bytes: self.rotate_mib.max(1) << 20,
            run_config: std::fs::read_to_string(dir.join("config.toml")).unwrap_or_default(),
        };
        crate::record::Recorder::new(cfg, env, n_envs)
            .map(Some)
            .map_err(|e| RunError::File {
                path: dir.join("episodes"),
                message: e.to_string(),
            })
    }

    /// Envs each actor steps.
    pub fn envs_per_actor(&self) -> usize {
        self.envs / self.actors.max(1)
    }

    /// Reads the `[run]` table of `dir/config.toml`, ignoring the rest.
    pub fn read(dir: &Path) -> Result<Self, RunError> {
        #[derive(Deserialize)]
        struct Only {
            run: RunSection,
        }
        let path = dir.join("config.toml");
        let text = read(&path)?;
        let only: Only = toml::from_str(&text).map_err(|e| RunError::File {
            path: path.clone(),
            message: e.message().to_string(),
        })?;
        Ok(only.run)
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
        let path = Self::path(dir);
        let tmp = dir.join(".pipeline.toml.tmp");
        let text = toml::to_string(self).expect("pipeline file serialises");
        std::fs::write(&tmp, text)
            .and_then(|_| std::fs::rename(&tmp, &path))
            .map_err(|e| RunError::File {
                path,
                message: e.to_string(),
            })
    }
}

fn read(path: &Path) -> Result<String, RunError> {
    std::fs::read_to_string(path).map_err(|e| RunError::File {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}
