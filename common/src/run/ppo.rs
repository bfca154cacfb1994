//! PPO hyperparameters: every knob in one struct, with its default and its valid range,
//! overridable by a TOML file.

use super::{RunError, toml_error};
use crate::knob::{KnobError, Limit};
use crate::trained::NormSettings;
use serde::{Deserialize, Serialize};

/// PPO settings. Defaults follow NerveNet and CleanRL's continuous PPO (design.md). Every knob
/// has a valid range with a finite upper bound (in brackets below, also in `ranges`); a value
/// outside it is refused by [`PpoConfig::validate`]. The two clipping bounds can be switched off
/// with the string `"off"`, never with a huge number.
///
/// Three knobs steer the learner's loop rather than the algorithm: `checkpoint_every`,
/// `threads` and `collect_threads`. They stay in `[ppo]` because every run folder written so
/// far (the committed sweeps among them) has them there, and a second table would need a
/// second reader for the old files.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Env steps per iteration, summed over all envs (default 2048; [1, 1048576]).
    pub steps_per_iter: usize,
    /// Passes over each batch (default 10; [1, 1000]).
    pub epochs: usize,
    /// Minibatches per epoch (default 32; [1, 65536], at most `steps_per_iter`).
    pub minibatches: usize,
    /// Adam learning rate at the start (default 3e-4; (0, 1]).
    pub lr: f64,
    /// How the learning rate moves over the run: `linear` (to 0 at the end, the default),
    /// `adaptive` (NerveNet's rule on the batch KL, see [`LrSchedule`]) or `constant`. Always
    /// `Some` once read ([`PpoConfig::check`] folds an old file's `anneal_lr` into it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lr_schedule: Option<LrSchedule>,
    /// The KL(old ‖ new) per iteration that `adaptive` steers to (default 0.01; (0, 1]).
    /// Checked under every schedule.
    pub target_kl: f64,
    /// Old files' switch, read and never written: `true` is `linear`, `false` `constant`.
    #[serde(default, skip_serializing)]
    pub anneal_lr: Option<bool>,
    /// Discount γ (default 0.99; [0, 1]).
    pub gamma: f64,
    /// GAE λ (default 0.95; [0, 1]).
    pub gae_lambda: f64,
    /// Ratio clip ε (default 0.2; (0, 1]).
    pub clip: f64,
    /// Value loss coefficient (default 0.5; [0, 100]).
    pub vf_coef: f64,
    /// Entropy bonus coefficient (default 0; [0, 1]).
    pub ent_coef: f64,
    /// Global gradient-norm clip (default 0.5; (0, 1000] or `"off"`).
    pub max_grad_norm: Limit,
    /// Normalise advantages per minibatch (default true).
    pub norm_adv: bool,
    /// Normalise observations by their running statistics (default true).
    pub norm_obs: bool,
    /// Clip normalised observations to ±this (default 10; (0, 1000] or `"off"`).
    pub obs_clip: Limit,
    /// Smallest standard deviation an observation coordinate is divided by (default 0: none,
    /// √(var + 1e-8) alone; [0, 1]). NerveNet floors the variance at 1e-2, a floor of 0.1;
    /// on centipede it was not shown harmless (README, Training), so it is not the default.
    pub obs_std_floor: f64,
    /// Adam's ε (default 1e-5; [1e-12, 0.01]: it is applied in f32, where a smaller value
    /// rounds to 0 and a zero gradient would give 0/0).
    pub adam_eps: f64,
    /// Scale rewards by the running std of the discounted return (default true).
    pub scale_rewards: bool,
    /// Write a checkpoint every this many iterations (default 50; [1, 1000000]; the last is
    /// always written).
    pub checkpoint_every: usize,
    /// Threads for each minibatch gradient (default 2; [1, 256]). The same value gives the
    /// same bits; another value changes the gradient's summation order.
    pub threads: usize,
    /// Collector threads of in-process collection, `--actors 0` (default 2; [1, 256]). Any
    /// value gives the same bits.
    pub collect_threads: usize,
}

crate::named_enum! {
    /// How the learning rate moves over a run.
    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    pub enum LrSchedule("lr schedule") {
        /// `lr · (1 − (i − 1)/n)` at iteration i of n (CleanRL's annealing).
        Linear = "linear",
        /// NerveNet's `update_adaptive_hyperparams`: after each update, the analytic
        /// KL(old ‖ new) over the whole batch; above 2 × `target_kl` the lr halves, below
        /// 0.5 × `target_kl` it grows by 1.5, and it stays within [3e-10, 1e-2]. The lr in
        /// force is learner state.
        Adaptive = "adaptive",
        /// `lr` throughout.
        Constant = "constant",
    }
}

impl LrSchedule {
    /// The schedule an old file's `anneal_lr` meant.
    fn of_anneal(anneal: bool) -> Self {
        if anneal {
            LrSchedule::Linear
        } else {
            LrSchedule::Constant
        }
    }
}

/// NerveNet's adaptive rule: the lr of the next iteration after one whose batch KL was `kl`.
/// A NaN KL (every minibatch skipped) leaves the lr as it is.
pub fn adapt_lr(lr: f64, kl: f64, target_kl: f64) -> f64 {
    const LOWEST: f64 = 3e-10;
    const HIGHEST: f64 = 1e-2;
    let next = if kl > 2.0 * target_kl {
        lr / 2.0
    } else if kl < 0.5 * target_kl {
        lr * 1.5
    } else {
        lr
    };
    next.clamp(LOWEST, HIGHEST)
}

/// The valid range of each numeric knob of [`PpoConfig`].
pub mod ranges {
    use crate::knob::Range;

    pub const STEPS_PER_ITER: Range<usize> = Range::closed(1, 1 << 20);
    pub const EPOCHS: Range<usize> = Range::closed(1, 1000);
    pub const MINIBATCHES: Range<usize> = Range::closed(1, 1 << 16);
    pub const LR: Range<f64> = Range::open_closed(0.0, 1.0);
    pub const TARGET_KL: Range<f64> = Range::open_closed(0.0, 1.0);
    pub const GAMMA: Range<f64> = Range::closed(0.0, 1.0);
    pub const GAE_LAMBDA: Range<f64> = Range::closed(0.0, 1.0);
    pub const CLIP: Range<f64> = Range::open_closed(0.0, 1.0);
    pub const VF_COEF: Range<f64> = Range::closed(0.0, 100.0);
    pub const ENT_COEF: Range<f64> = Range::closed(0.0, 1.0);
    pub const MAX_GRAD_NORM: Range<f64> = Range::open_closed(0.0, 1000.0);
    pub const OBS_CLIP: Range<f64> = Range::open_closed(0.0, 1000.0);
    pub const OBS_STD_FLOOR: Range<f64> = Range::closed(0.0, 1.0);
    pub const ADAM_EPS: Range<f64> = Range::closed(1e-12, 1e-2);
    pub const CHECKPOINT_EVERY: Range<usize> = Range::closed(1, 1_000_000);
    pub const THREADS: Range<usize> = Range::closed(1, 256);
    pub const COLLECT_THREADS: Range<usize> = Range::closed(1, 256);
}

impl Default for PpoConfig {
    fn default() -> Self {
        let norm = NormSettings::default();
        PpoConfig {
            steps_per_iter: 2048,
            epochs: 10,
            minibatches: 32,
            lr: 3e-4,
            lr_schedule: Some(LrSchedule::Linear),
            target_kl: 0.01,
            anneal_lr: None,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip: 0.2,
            vf_coef: 0.5,
            ent_coef: 0.0,
            max_grad_norm: Limit::At(0.5),
            norm_adv: true,
            norm_obs: norm.norm_obs,
            obs_clip: norm.obs_clip,
            obs_std_floor: norm.obs_std_floor,
            adam_eps: 1e-5,
            scale_rewards: true,
            checkpoint_every: 50,
            threads: 2,
            collect_threads: 2,
        }
    }
}

impl PpoConfig {
    /// Reads a bare TOML table of overrides; unknown keys and values out of range are errors
    /// that name the file and the key.
    pub fn from_toml(text: &str, label: &str) -> Result<Self, RunError> {
        let mut cfg: PpoConfig =
            toml::from_str(text).map_err(|e| RunError::Toml(toml_error(label, text, &e)))?;
        cfg.check().map_err(|e| RunError::at(label, e))?;
        Ok(cfg)
    }

    /// What every reader of a PPO table calls: folds an old file's `anneal_lr` into
    /// `lr_schedule` (refusing a file whose two keys disagree), then [`PpoConfig::validate`].
    pub fn check(&mut self) -> Result<(), KnobError> {
        if let Some(anneal) = self.anneal_lr.take() {
            let old = LrSchedule::of_anneal(anneal);
            match self.lr_schedule {
                Some(s) if s != old => {
                    return Err(KnobError::invalid(
                        "lr_schedule",
                        format!("{:?}", s.name()),
                        format!(
                            "disagrees with anneal_lr = {anneal} (which means {:?}); give lr_schedule alone",
                            old.name()
                        ),
                    ));
                }
                _ => self.lr_schedule = Some(old),
            }
        }
        self.lr_schedule.get_or_insert(LrSchedule::Linear);
        self.validate()
    }

    /// The schedule in force (`linear` for a table that names none).
    pub fn schedule(&self) -> LrSchedule {
        self.lr_schedule
            .or(self.anneal_lr.map(LrSchedule::of_anneal))
            .unwrap_or(LrSchedule::Linear)
    }

    /// The lr of iteration `it` (from 1) of `iterations` under a schedule that depends on the
    /// iteration alone; `adaptive` gives the lr it is handed, `in_force`.
    pub fn lr_at(&self, it: u64, iterations: u64, in_force: f64) -> f64 {
        match self.schedule() {
            LrSchedule::Linear => self.lr * (1.0 - (it - 1) as f64 / iterations as f64),
            LrSchedule::Constant => self.lr,
            LrSchedule::Adaptive => in_force,
        }
    }

    /// Checks every knob against its range, and minibatches against steps_per_iter.
    pub fn validate(&self) -> Result<(), KnobError> {
        use ranges::*;
        STEPS_PER_ITER.check("steps_per_iter", self.steps_per_iter)?;
        EPOCHS.check("epochs", self.epochs)?;
        MINIBATCHES.check("minibatches", self.minibatches)?;
        if self.minibatches > self.steps_per_iter {
            return Err(KnobError::invalid(
                "minibatches",
                self.minibatches,
                format!("more than steps_per_iter = {}", self.steps_per_iter),
            ));
        }
        LR.check("lr", self.lr)?;
        TARGET_KL.check("target_kl", self.target_kl)?;
        GAMMA.check("gamma", self.gamma)?;
        GAE_LAMBDA.check("gae_lambda", self.gae_lambda)?;
        CLIP.check("clip", self.clip)?;
        VF_COEF.check("vf_coef", self.vf_coef)?;
        ENT_COEF.check("ent_coef", self.ent_coef)?;
        self.max_grad_norm.check("max_grad_norm", &MAX_GRAD_NORM)?;
        self.obs_clip.check("obs_clip", &OBS_CLIP)?;
        OBS_STD_FLOOR.check("obs_std_floor", self.obs_std_floor)?;
        ADAM_EPS.check("adam_eps", self.adam_eps)?;
        CHECKPOINT_EVERY.check("checkpoint_every", self.checkpoint_every)?;
        THREADS.check("threads", self.threads)?;
        COLLECT_THREADS.check("collect_threads", self.collect_threads)?;
        Ok(())
    }

    /// How observations are normalised: the `norm_obs`, `obs_clip` and `obs_std_floor` knobs.
    pub fn norm_settings(&self) -> NormSettings {
        NormSettings {
            norm_obs: self.norm_obs,
            obs_clip: self.obs_clip,
            obs_std_floor: self.obs_std_floor,
        }
    }

    /// The frozen normaliser for one weights version (the identity with `norm_obs = false`).
    pub fn normaliser(&self, stats: &crate::norm::RunningStats) -> crate::norm::Normaliser {
        self.norm_settings().normaliser(stats)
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

    fn check(text: &str, expected: Result<(), &str>) {
        let got = PpoConfig::from_toml(text, "c.toml").map(|_| ());
        match (got, expected) {
            (Ok(()), Ok(())) => {}
            (Err(e), Err(want)) => assert_eq!(e.to_string(), want, "{text}"),
            (got, want) => panic!("{text}: got {got:?}, want {want:?}"),
        }
    }

    #[test]
    fn absurd_values_are_refused_naming_key_value_and_range() {
        check(
            "lr = 1e300",
            Err("c.toml: lr = 1e300 is out of range (0, 1]"),
        );
        check("lr = -1", Err("c.toml: lr = -1 is out of range (0, 1]"));
        check("lr = nan", Err("c.toml: lr = NaN is out of range (0, 1]"));
        check(
            "clip = 1e300",
            Err("c.toml: clip = 1e300 is out of range (0, 1]"),
        );
        check(
            "gamma = 1.5",
            Err("c.toml: gamma = 1.5 is out of range [0, 1]"),
        );
        check(
            "gae_lambda = inf",
            Err("c.toml: gae_lambda = inf is out of range [0, 1]"),
        );
        check(
            "vf_coef = 1e300",
            Err("c.toml: vf_coef = 1e300 is out of range [0, 100]"),
        );
        check(
            "ent_coef = 1e300",
            Err("c.toml: ent_coef = 1e300 is out of range [0, 1]"),
        );
        check(
            "adam_eps = 1e300",
            Err("c.toml: adam_eps = 1e300 is out of range [1e-12, 0.01]"),
        );
        check(
            "adam_eps = 1e-300",
            Err("c.toml: adam_eps = 1e-300 is out of range [1e-12, 0.01]"),
        );
        check(
            "max_grad_norm = 1e300",
            Err("c.toml: max_grad_norm = 1e300 is out of range (0, 1000] or \"off\""),
        );
        check(
            "obs_clip = 1e300",
            Err("c.toml: obs_clip = 1e300 is out of range (0, 1000] or \"off\""),
        );
        check(
            "epochs = 0",
            Err("c.toml: epochs = 0 is out of range [1, 1000]"),
        );
        check(
            "steps_per_iter = 100000000",
            Err("c.toml: steps_per_iter = 100000000 is out of range [1, 1048576]"),
        );
        check(
            "threads = 100000",
            Err("c.toml: threads = 100000 is out of range [1, 256]"),
        );
        check(
            "steps_per_iter = 16\nminibatches = 32",
            Err("c.toml: minibatches = 32: more than steps_per_iter = 16"),
        );
    }

    #[test]
    fn extreme_but_legal_values_are_accepted() {
        for text in [
            "gamma = 0.0",
            "gae_lambda = 0.0",
            "ent_coef = 0.0",
            "vf_coef = 0.0",
            "gamma = 1\ngae_lambda = 1\nlr = 1\nclip = 1\nent_coef = 1\nvf_coef = 100",
            "max_grad_norm = \"off\"\nobs_clip = \"off\"",
            "max_grad_norm = 1000\nobs_clip = 1000\nadam_eps = 0.01",
        ] {
            check(text, Ok(()));
        }
    }

    #[test]
    fn a_huge_number_is_not_off_but_off_is() {
        check(
            "max_grad_norm = \"none\"",
            Err(
                "c.toml:1: max_grad_norm: invalid value: string \"none\", expected a number or \"off\"",
            ),
        );
        let cfg = PpoConfig::from_toml("obs_clip = \"off\"\n", "c.toml").expect("off");
        assert_eq!(cfg.obs_clip, Limit::Off);
        let stats = crate::norm::RunningStats::new(3);
        assert_eq!(cfg.normaliser(&stats).clip, f32::INFINITY);
    }

    #[test]
    fn max_grad_norm_off_leaves_the_gradient_as_it_is() {
        use crate::nn::clip_grad_norm;
        let mut g = vec![3.0f32, 4.0];
        assert_eq!(clip_grad_norm(&mut g, Limit::Off.bound()), 5.0);
        assert_eq!(g, [3.0, 4.0]);
        clip_grad_norm(&mut g, Limit::At(1.0).bound());
        assert!(
            (g[0] - 0.6).abs() < 1e-6 && (g[1] - 0.8).abs() < 1e-6,
            "{g:?}"
        );
    }

    #[test]
    fn a_wrong_type_names_the_line_and_key() {
        check(
            "gamma = 0.9\nlr = \"fast\"\n",
            Err("c.toml:2: lr: invalid type: string \"fast\", expected f64"),
        );
        check(
            "epochs = -3\n",
            Err("c.toml:1: epochs: invalid value: integer `-3`, expected usize"),
        );
    }

    #[test]
    fn off_round_trips_through_toml() {
        let cfg = PpoConfig {
            max_grad_norm: Limit::Off,
            obs_clip: Limit::At(5.0),
            ..PpoConfig::default()
        };
        let text = toml::to_string(&cfg).expect("serialises");
        assert!(text.contains("max_grad_norm = \"off\"\n"), "{text}");
        assert_eq!(
            PpoConfig::from_toml(&text, "c.toml").expect("reads back"),
            cfg
        );
        let default = toml::to_string(&PpoConfig::default()).expect("serialises");
        assert_eq!(
            PpoConfig::from_toml(&default, "c.toml").expect("reads back"),
            PpoConfig::default()
        );
    }

    #[test]
    fn an_old_anneal_lr_reads_as_its_schedule_and_is_never_written() {
        for (text, want) in [
            ("anneal_lr = true\n", LrSchedule::Linear),
            ("anneal_lr = false\n", LrSchedule::Constant),
            (
                "anneal_lr = false\nlr_schedule = \"constant\"\n",
                LrSchedule::Constant,
            ),
            ("lr_schedule = \"adaptive\"\n", LrSchedule::Adaptive),
            ("", LrSchedule::Linear),
        ] {
            let cfg = PpoConfig::from_toml(text, "c.toml").expect(text);
            assert_eq!(
                (cfg.lr_schedule, cfg.anneal_lr),
                (Some(want), None),
                "{text}"
            );
            let written = toml::to_string(&cfg).expect("serialises");
            assert!(!written.contains("anneal_lr"), "{written}");
            assert!(
                written.contains(&format!("lr_schedule = \"{}\"", want.name())),
                "{written}"
            );
        }
        // An old file's config repeats the defaults it ran with.
        assert_eq!(
            PpoConfig::from_toml("anneal_lr = true\n", "c.toml").expect("old"),
            PpoConfig::default()
        );
    }

    #[test]
    fn a_schedule_that_contradicts_anneal_lr_or_a_bad_target_kl_is_refused() {
        check(
            "anneal_lr = true\nlr_schedule = \"adaptive\"",
            Err(
                "c.toml: lr_schedule = \"adaptive\": disagrees with anneal_lr = true (which means \"linear\"); give lr_schedule alone",
            ),
        );
        check(
            "lr_schedule = \"cosine\"",
            Err(
                "c.toml:1: lr_schedule: unknown lr schedule 'cosine' (linear, adaptive or constant)",
            ),
        );
        // Checked under every schedule, so a typo cannot wait for the day it is used.
        check(
            "target_kl = 1e300",
            Err("c.toml: target_kl = 1e300 is out of range (0, 1]"),
        );
        check(
            "target_kl = 0",
            Err("c.toml: target_kl = 0 is out of range (0, 1]"),
        );
        check("target_kl = 1\nlr_schedule = \"constant\"", Ok(()));
    }

    #[test]
    fn the_adaptive_rule_halves_grows_and_clamps_as_nervenet_does() {
        // A scripted KL sequence against target 0.01: above 0.02 halves, below 0.005 grows by
        // 1.5, in between keeps; the lr never leaves [3e-10, 1e-2].
        let kls = [0.03, 0.03, 0.01, 0.001, 0.02, 0.0049, 0.0201, f64::NAN];
        let mut lr = 3e-4;
        let mut seen = Vec::new();
        for kl in kls {
            lr = adapt_lr(lr, kl, 0.01);
            seen.push(lr);
        }
        let want = [
            1.5e-4, 7.5e-5, 7.5e-5, 1.125e-4, 1.125e-4, 1.6875e-4, 8.4375e-5, 8.4375e-5,
        ];
        for (got, want) in seen.iter().zip(want) {
            assert!((got - want).abs() <= 1e-18, "{seen:?}");
        }
        // Scripted into both clamps: growing from 4e-3 reaches 1e-2 and stays; halving from
        // 1e-9 reaches 3e-10 and stays; growing again leaves the lower clamp.
        let script = |mut lr: f64, kls: &[f64]| -> Vec<f64> {
            kls.iter()
                .map(|&kl| {
                    lr = adapt_lr(lr, kl, 0.01);
                    lr
                })
                .collect()
        };
        let up = script(4e-3, &[0.0, 0.0, 0.0, 0.0, 0.01, 0.03]);
        let want_up = [6e-3, 9e-3, 1e-2, 1e-2, 1e-2, 5e-3];
        let down = script(1e-9, &[1.0, 1.0, 1.0, 0.0]);
        let want_down = [5e-10, 3e-10, 3e-10, 4.5e-10];
        for (got, want) in up.iter().chain(&down).zip(want_up.iter().chain(&want_down)) {
            assert!((got - want).abs() <= 1e-12 * want, "{up:?} {down:?}");
        }
    }

    #[test]
    fn the_linear_schedule_is_the_old_annealing() {
        let cfg = PpoConfig::default();
        assert_eq!(cfg.lr_at(1, 4, 9.0), 3e-4);
        assert_eq!(cfg.lr_at(3, 4, 9.0), 3e-4 * (1.0 - 2.0 / 4.0));
        let c = PpoConfig {
            lr_schedule: Some(LrSchedule::Adaptive),
            ..PpoConfig::default()
        };
        assert_eq!(c.lr_at(3, 4, 9.0), 9.0);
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
