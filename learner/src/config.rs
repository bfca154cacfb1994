//! PPO hyperparameters: every knob in one struct, with its default, overridable by a TOML file.

use serde::{Deserialize, Serialize};
use std::path::Path;

/// PPO settings. Defaults follow NerveNet and CleanRL's continuous PPO (design.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Env steps per iteration, summed over all envs (default 2048).
    pub steps_per_iter: usize,
    /// Passes over each batch (default 10).
    pub epochs: usize,
    /// Minibatches per epoch (default 32).
    pub minibatches: usize,
    /// Adam learning rate at the start (default 3e-4).
    pub lr: f64,
    /// Decay the learning rate linearly to 0 over the run (default true).
    pub anneal_lr: bool,
    /// Discount γ (default 0.99).
    pub gamma: f64,
    /// GAE λ (default 0.95).
    pub gae_lambda: f64,
    /// Ratio clip ε (default 0.2).
    pub clip: f64,
    /// Value loss coefficient (default 0.5).
    pub vf_coef: f64,
    /// Entropy bonus coefficient (default 0).
    pub ent_coef: f64,
    /// Global gradient-norm clip (default 0.5).
    pub max_grad_norm: f64,
    /// Normalise advantages per minibatch (default true).
    pub norm_adv: bool,
    /// Normalise observations by their running statistics (default true).
    pub norm_obs: bool,
    /// Clip normalised observations to ±this (default 10).
    pub obs_clip: f64,
    /// Smallest standard deviation an observation coordinate is divided by (default 0.1,
    /// NerveNet's variance floor of 1e-2); 0 divides by √(var + 1e-8) alone.
    pub obs_std_floor: f64,
    /// Adam's ε (default 1e-5).
    pub adam_eps: f64,
    /// Scale rewards by the running std of the discounted return (default true).
    pub scale_rewards: bool,
    /// Write a checkpoint every this many iterations (default 50; the last is always written).
    pub checkpoint_every: usize,
    /// Threads for each minibatch gradient (default 2). The same value gives the same bits;
    /// another value changes the gradient's summation order.
    pub threads: usize,
    /// Collector threads of in-process collection, `--actors 0` (default 2). Any value gives
    /// the same bits.
    pub collect_threads: usize,
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            steps_per_iter: 2048,
            epochs: 10,
            minibatches: 32,
            lr: 3e-4,
            anneal_lr: true,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip: 0.2,
            vf_coef: 0.5,
            ent_coef: 0.0,
            max_grad_norm: 0.5,
            norm_adv: true,
            norm_obs: true,
            obs_clip: 10.0,
            obs_std_floor: 0.1,
            adam_eps: 1e-5,
            scale_rewards: true,
            checkpoint_every: 50,
            threads: 2,
            collect_threads: 2,
        }
    }
}

impl PpoConfig {
    /// Reads a TOML file of overrides; unknown keys and values out of range are errors that
    /// name the file and the field.
    pub fn from_file(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        Self::from_toml(&text, &path.display().to_string())
    }

    pub fn from_toml(text: &str, label: &str) -> anyhow::Result<Self> {
        let cfg: PpoConfig =
            toml::from_str(text).map_err(|e| anyhow::anyhow!("{label}: {}", e.message()))?;
        cfg.validate()
            .map_err(|e| anyhow::anyhow!("{label}: {e}"))?;
        Ok(cfg)
    }

    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), String> {
        let unit = |name: &str, v: f64| -> Result<(), String> {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(format!("field '{name}' = {v} is out of range [0, 1]"))
            }
        };
        let pos = |name: &str, v: f64| -> Result<(), String> {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(format!("field '{name}' = {v} must be positive"))
            }
        };
        let nonneg = |name: &str, v: f64| -> Result<(), String> {
            if v >= 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(format!("field '{name}' = {v} must not be negative"))
            }
        };
        let count = |name: &str, v: usize| -> Result<(), String> {
            if v >= 1 {
                Ok(())
            } else {
                Err(format!("field '{name}' = {v} must be at least 1"))
            }
        };
        count("steps_per_iter", self.steps_per_iter)?;
        count("epochs", self.epochs)?;
        count("minibatches", self.minibatches)?;
        count("checkpoint_every", self.checkpoint_every)?;
        count("threads", self.threads)?;
        count("collect_threads", self.collect_threads)?;
        if self.minibatches > self.steps_per_iter {
            return Err(format!(
                "field 'minibatches' = {} exceeds steps_per_iter = {}",
                self.minibatches, self.steps_per_iter
            ));
        }
        pos("lr", self.lr)?;
        unit("gamma", self.gamma)?;
        unit("gae_lambda", self.gae_lambda)?;
        pos("clip", self.clip)?;
        nonneg("vf_coef", self.vf_coef)?;
        nonneg("ent_coef", self.ent_coef)?;
        pos("max_grad_norm", self.max_grad_norm)?;
        pos("obs_clip", self.obs_clip)?;
        unit("obs_std_floor", self.obs_std_floor)?;
        pos("adam_eps", self.adam_eps)?;
        Ok(())
    }

    /// The frozen normaliser for one weights version (the identity with `norm_obs = false`).
    pub fn normaliser(
        &self,
        stats: &ganglion_common::norm::RunningStats,
    ) -> ganglion_common::norm::Normaliser {
        if self.norm_obs {
            stats.normaliser(self.obs_clip as f32, self.obs_std_floor)
        } else {
            ganglion_common::norm::Normaliser {
                mean: vec![0.0; stats.dim()],
                inv_std: vec![1.0; stats.dim()],
                clip: f32::INFINITY,
            }
        }
    }

    /// Steps per env per iteration, rounded up so an iteration is never short.
    pub fn steps_per_env(&self, n_envs: usize) -> usize {
        self.steps_per_iter.div_ceil(n_envs)
    }

    /// Iterations needed to reach at least `total_steps`.
    pub fn iterations_for(&self, total_steps: u64, n_envs: usize) -> u64 {
        let per_iter = (self.steps_per_env(n_envs) * n_envs) as u64;
        total_steps.div_ceil(per_iter).max(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_key_is_an_error_naming_it() {
        let err = PpoConfig::from_toml("gamma = 0.9\nlearning_rate = 1e-3\n", "cfg.toml")
            .expect_err("unknown key")
            .to_string();
        assert!(
            err.starts_with("cfg.toml:") && err.contains("learning_rate"),
            "{err}"
        );
    }

    #[test]
    fn out_of_range_value_is_an_error_naming_the_field() {
        let err = PpoConfig::from_toml("gamma = 1.5\n", "cfg.toml")
            .expect_err("range")
            .to_string();
        assert_eq!(err, "cfg.toml: field 'gamma' = 1.5 is out of range [0, 1]");
        let err = PpoConfig::from_toml("epochs = 0\n", "c.toml")
            .expect_err("range")
            .to_string();
        assert!(err.contains("'epochs'"), "{err}");
    }

    #[test]
    fn overrides_keep_other_defaults() {
        let cfg = PpoConfig::from_toml("epochs = 3\n", "c.toml").expect("valid");
        assert_eq!(cfg.epochs, 3);
        assert_eq!(cfg.minibatches, 32);
    }

    #[test]
    fn steps_round_up_to_whole_iterations() {
        let cfg = PpoConfig::default();
        assert_eq!(cfg.steps_per_env(3), 683);
        assert_eq!(cfg.iterations_for(2049, 8), 2);
        assert_eq!(cfg.iterations_for(2048, 8), 1);
    }
}
