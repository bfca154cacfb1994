//! A trained policy read back from its checkpoint: the env it was trained on, its
//! architecture, its parameters and the frozen observation normaliser. This is everything
//! `eval` and the Python package need to act, read one way for both.

use crate::checkpoint::{self, CheckpointError, Meta};
use crate::env::EnvSpec;
use crate::knob::Limit;
use crate::norm::{Normaliser, RunningStats};
use crate::policy::Policy;
use crate::rng::Rng;
use crate::run::RunFile;
use std::path::{Path, PathBuf};

/// How observations are normalised before a policy sees them: the `norm_obs`, `obs_clip` and
/// `obs_std_floor` knobs of a run's `[ppo]` table. The defaults here are PPO's defaults.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NormSettings {
    pub norm_obs: bool,
    pub obs_clip: Limit,
    pub obs_std_floor: f64,
}

impl Default for NormSettings {
    fn default() -> Self {
        NormSettings {
            norm_obs: true,
            obs_clip: Limit::At(10.0),
            obs_std_floor: 0.0,
        }
    }
}

impl NormSettings {
    /// The frozen normaliser these settings make of `stats` (the identity when `norm_obs` is
    /// off).
    pub fn normaliser(&self, stats: &RunningStats) -> Normaliser {
        if self.norm_obs {
            stats.normaliser(self.obs_clip.bound() as f32, self.obs_std_floor)
        } else {
            Normaliser {
                mean: vec![0.0; stats.dim()],
                inv_std: vec![1.0; stats.dim()],
                clip: f32::INFINITY,
            }
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum TrainedError {
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// The run config stored in the checkpoint is unreadable or names what this build lacks.
    #[error("{path}: {message}")]
    Config { path: PathBuf, message: String },
}

/// A policy as training left it, ready to act on raw observations.
#[derive(Clone, Debug)]
pub struct TrainedPolicy {
    pub meta: Meta,
    /// The task and observation set it was trained on.
    pub env: EnvSpec,
    pub policy: Policy,
    pub params: Vec<f32>,
    /// The observation statistics and how they normalise (`norm` is the two combined).
    pub obs_stats: RunningStats,
    pub norm_settings: NormSettings,
    pub norm: Normaliser,
}

impl TrainedPolicy {
    /// Reads `path`, a checkpoint of `train`, checking every tensor against the architecture
    /// its own config describes.
    pub fn load(path: &Path) -> Result<Self, TrainedError> {
        let meta = checkpoint::read_meta(path)?;
        let bad = |message: String| TrainedError::Config {
            path: path.to_path_buf(),
            message,
        };
        let file = RunFile::from_toml(&meta.config, "metadata 'config'")
            .map_err(|e| bad(e.to_string()))?;
        let in_config = |message: String| bad(format!("metadata 'config': {message}"));
        let env = file.run.env_spec().map_err(in_config)?;
        let spec = file.run.spec();
        let norm = file.ppo.norm_settings();
        let probe = env.make();
        let policy = Policy::for_env(spec, &*probe).map_err(in_config)?;
        let ck = checkpoint::load(path, &policy.layout, policy.obs_dim)?;
        Ok(TrainedPolicy {
            meta,
            env,
            norm: norm.normaliser(&ck.obs_stats),
            norm_settings: norm,
            obs_stats: ck.obs_stats,
            params: ck.params,
            policy,
        })
    }

    /// The action means for `rows` raw observations (row-major, `rows × obs_dim`).
    pub fn mean(&self, raw_obs: &[f32], rows: usize) -> Vec<f32> {
        self.policy
            .mean(&self.params, &self.norm.apply_vec(raw_obs), rows)
    }

    /// One sampled action per row, row `i` drawing from `rngs[i]`; unclipped, as in training.
    pub fn sample(&self, raw_obs: &[f32], rows: usize, rngs: &mut [Rng]) -> Vec<f32> {
        let obs = self.norm.apply_vec(raw_obs);
        self.policy.sample(&self.params, &obs, rows, rngs).0
    }
}
