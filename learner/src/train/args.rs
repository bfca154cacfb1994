//! `train`'s command line, resolved once over a `--config` file into the new run's
//! [`RunFile`]: a flag given on the command line overrides the file, the file overrides
//! clap's defaults, and derived keys are computed, never copied.

use ganglion_common::env::{EnvKind, EnvSpec, ObsSet};
use ganglion_common::knob::run as ranges;
use ganglion_common::policy::{HeadKind, HeadSharing, PolicyKind};
use ganglion_common::run::ppo::PpoConfig;
use ganglion_common::run::{ConfigFile, RecordMode, RunFile, RunSection};
use std::path::PathBuf;

pub const DEFAULT_STEPS: u64 = 1_000_000;
pub const DEFAULT_ENVS: usize = 8;

/// A command-line value (given, or clap's default) and whether the user gave it.
#[derive(Clone, Debug, PartialEq)]
pub struct Flag<T> {
    pub value: T,
    pub given: bool,
}

impl<T> Flag<T> {
    /// A flag that is `None` when left out: given when typed, else `default`.
    pub fn or(typed: Option<T>, default: T) -> Self {
        match typed {
            Some(value) => Flag { value, given: true },
            None => Flag {
                value: default,
                given: false,
            },
        }
    }

    /// The command line's value when given there, else the file's, else clap's default.
    pub fn over(self, file: Option<T>) -> T {
        match file {
            Some(v) if !self.given => v,
            _ => self.value,
        }
    }
}

/// `train`'s options. Those a `--config` file can also set are [`Flag`]s or `Option`s, so
/// that only what the user typed overrides the file.
pub struct TrainArgs {
    pub env: Flag<EnvKind>,
    /// `--robot`, when given: the generic tasks' robot file.
    pub robot: Option<PathBuf>,
    /// `--obs`, when given.
    pub obs: Option<ObsSet>,
    pub policy: Flag<PolicyKind>,
    pub feature_dim: Flag<usize>,
    pub head: Flag<HeadKind>,
    pub head_sharing: Flag<HeadSharing>,
    pub steps: Option<u64>,
    pub seed: Flag<u64>,
    pub run_dir: Option<PathBuf>,
    pub actors: Flag<usize>,
    pub envs: Option<usize>,
    pub envs_per_actor: Flag<usize>,
    pub spawn: bool,
    pub resume: bool,
    pub record: Flag<RecordMode>,
    pub rotate_mib: Flag<u64>,
    pub config: Option<PathBuf>,
    /// `--lr-schedule`, when given: over the file's `[ppo] lr_schedule`.
    pub lr_schedule: Option<ganglion_common::run::ppo::LrSchedule>,
    pub json: bool,
    /// The live view and the remote actors' endpoint (not part of the run's config).
    pub net: crate::train::endpoints::NetArgs,
}

impl TrainArgs {
    /// Checks the numeric flags against their ranges, naming the flag.
    pub fn check_flags(&self) -> anyhow::Result<()> {
        if let Some(steps) = self.steps {
            ranges::STEPS.check("--steps", steps)?;
        }
        if let Some(envs) = self.envs {
            ranges::ENVS.check("--envs", envs)?;
        }
        ranges::ACTORS.check("--actors", self.actors.value)?;
        ranges::ENVS_PER_ACTOR.check("--envs-per-actor", self.envs_per_actor.value)?;
        ranges::FEATURE_DIM.check("--feature-dim", self.feature_dim.value)?;
        ranges::ROTATE_MIB.check("--rotate-mib", self.rotate_mib.value)?;
        Ok(())
    }

    /// Refuses a flag given to `--resume` that contradicts the run's `config.toml`, naming the
    /// flag: a resumed run keeps its settings (a flag that repeats them is accepted).
    pub fn check_resume(&self, file: &RunFile, cfg_path: &std::path::Path) -> anyhow::Result<()> {
        let r = &file.run;
        let spec = file.spec();
        let env_spec = file.env_spec()?;
        let differs = |flag: &str, given: bool, same: bool, theirs: String| {
            if given && !same {
                anyhow::bail!(
                    "{flag}: the run in {} has {theirs}; a resumed run keeps its config.toml, so leave {flag} out (or start a new run)",
                    cfg_path.parent().unwrap_or(cfg_path).display()
                );
            }
            Ok(())
        };
        differs(
            "--env",
            self.env.given,
            self.env.value == env_spec.kind,
            format!("env = {:?}", r.env.name()),
        )?;
        differs(
            "--obs",
            self.obs.is_some(),
            self.obs == Some(env_spec.obs),
            format!("obs = {:?}", env_spec.obs.name()),
        )?;
        let same_robot = self
            .robot
            .as_ref()
            .and_then(|p| std::fs::canonicalize(p).ok())
            .map(|p| p.display().to_string())
            == r.robot;
        differs(
            "--robot",
            self.robot.is_some(),
            same_robot,
            format!(
                "robot = {:?}",
                r.robot.as_deref().unwrap_or("the task's own")
            ),
        )?;
        differs(
            "--policy",
            self.policy.given,
            self.policy.value == spec.kind,
            format!("policy = {:?}", r.policy.name()),
        )?;
        differs(
            "--feature-dim",
            self.feature_dim.given,
            self.feature_dim.value == spec.k,
            format!("feature_dim = {}", r.feature_dim),
        )?;
        differs(
            "--head",
            self.head.given,
            self.head.value == spec.head,
            format!("head = {:?}", r.head.name()),
        )?;
        differs(
            "--head-sharing",
            self.head_sharing.given,
            self.head_sharing.value == spec.sharing,
            format!("head sharing {:?}", spec.sharing.name()),
        )?;
        differs(
            "--seed",
            self.seed.given,
            self.seed.value == r.seed,
            format!("seed = {}", r.seed),
        )?;
        differs(
            "--actors",
            self.actors.given,
            self.actors.value == r.actors,
            format!("actors = {}", r.actors),
        )?;
        differs(
            "--envs",
            self.envs.is_some(),
            self.envs == Some(r.envs),
            format!("envs = {}", r.envs),
        )?;
        differs(
            "--envs-per-actor",
            self.envs_per_actor.given,
            self.envs_per_actor.value == r.envs_per_actor(),
            format!("{} envs per actor", r.envs_per_actor()),
        )?;
        differs(
            "--record",
            self.record.given,
            self.record.value == r.record,
            format!("record = \"{}\"", r.record),
        )?;
        differs(
            "--rotate-mib",
            self.rotate_mib.given,
            self.rotate_mib.value == r.rotate_mib,
            format!("rotate_mib = {}", r.rotate_mib),
        )?;
        let schedule = file.ppo.schedule();
        differs(
            "--lr-schedule",
            self.lr_schedule.is_some(),
            self.lr_schedule == Some(schedule),
            format!("lr_schedule = {:?}", schedule.name()),
        )?;
        Ok(())
    }

    /// The `config.toml` of a new run: the `--config` file (a run's whole `config.toml`, or
    /// PPO settings alone) with the flags given on the command line over it.
    /// `steps_per_env` is recomputed from the result.
    pub fn fresh_run_file(&self) -> anyhow::Result<RunFile> {
        let (base, ppo, file_task) = match &self.config {
            Some(path) => match ConfigFile::read(path)? {
                ConfigFile::Run(f) => (Some(f.run), f.ppo, None),
                ConfigFile::Settings { ppo, task } => (None, ppo, Some(task)),
            },
            None => (None, PpoConfig::default(), None),
        };
        let mut ppo = ppo;
        if let Some(schedule) = self.lr_schedule {
            ppo.lr_schedule = Some(schedule);
        }
        self.check_flags()?;
        let b = base.as_ref();
        let env = b.map(|r| r.env);
        let spec = b.map(RunSection::spec);
        let actors = self.actors.clone().over(b.map(|r| r.actors));
        let envs = self.envs(actors, b.map(|r| r.envs))?;
        let mut kind = self.env.clone().over(env);
        if self.robot.is_some() && !self.env.given && !kind.is_generic() {
            kind = EnvKind::Locomotion;
        }
        // The file's observation set and robot carry over only to the file's own task.
        let same_task = b.filter(|_| env == Some(kind));
        let file_obs = same_task
            .map(RunSection::env_spec)
            .transpose()
            .map_err(anyhow::Error::msg)?
            .map(|s| s.obs);
        let robot = match &self.robot {
            Some(p) => Some(
                std::fs::canonicalize(p)
                    .map_err(|e| anyhow::anyhow!("--robot {}: {e}", p.display()))?
                    .display()
                    .to_string(),
            ),
            None => same_task.and_then(|r| r.robot.clone()),
        };
        let robot_path = robot.as_deref().map(std::path::Path::new);
        let env_spec = EnvSpec::build(Some(kind), self.obs.or(file_obs), robot_path)
            .map_err(|e| anyhow::anyhow!("--obs/--robot: {e}"))?;
        // A settings file's [task] applies to the task run; a run's, only to its own task.
        let task = file_task
            .or_else(|| same_task.map(|r| r.task.clone()))
            .unwrap_or_default();
        if let Err(e) = env_spec.with_task(&task) {
            let file = self
                .config
                .as_deref()
                .unwrap_or(std::path::Path::new("--config"));
            anyhow::bail!("{}: [task]: {e}", file.display());
        }
        let run = RunSection {
            env: kind,
            obs: Some(env_spec.obs),
            robot,
            policy: self.policy.clone().over(spec.map(|s| s.kind)),
            feature_dim: self.feature_dim.clone().over(spec.map(|s| s.k)),
            head: self.head.clone().over(spec.map(|s| s.head)),
            head_sharing: Some(self.head_sharing.clone().over(spec.map(|s| s.sharing)))
                .filter(|s| *s != HeadSharing::PerJoint),
            steps: self.steps.or(b.map(|r| r.steps)).unwrap_or(DEFAULT_STEPS),
            seed: self.seed.clone().over(b.map(|r| r.seed)),
            envs,
            actors,
            steps_per_env: ppo.steps_per_env(envs),
            record: self.record.clone().over(b.map(|r| r.record)),
            rotate_mib: self.rotate_mib.clone().over(b.map(|r| r.rotate_mib)),
            task,
        };
        Ok(RunFile { run, ppo })
    }

    /// Envs over all collectors. In-process: `--envs`, else the file's, else 8. With actors:
    /// `--envs-per-actor` × actors when given (or without a file; `--envs` must then agree),
    /// else `--envs` or the file's total, which the actors must share evenly.
    fn envs(&self, actors: usize, file_envs: Option<usize>) -> anyhow::Result<usize> {
        if actors == 0 {
            return Ok(self.envs.or(file_envs).unwrap_or(DEFAULT_ENVS));
        }
        let total = match file_envs {
            Some(n) if !self.envs_per_actor.given => {
                let total = self.envs.unwrap_or(n);
                anyhow::ensure!(
                    total.is_multiple_of(actors),
                    "{total} envs cannot be shared evenly by {actors} actors; give --envs-per-actor"
                );
                total
            }
            _ => {
                let total = actors * self.envs_per_actor.value;
                if let Some(n) = self.envs {
                    anyhow::ensure!(
                        n == total,
                        "--envs {n} disagrees with --actors {actors} × --envs-per-actor {}; with actors, leave --envs out",
                        self.envs_per_actor.value
                    );
                }
                total
            }
        };
        ranges::ENVS.check("envs", total)?;
        Ok(total)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flag<T>(value: T, given: bool) -> Flag<T> {
        Flag { value, given }
    }

    /// `train` with clap's defaults and nothing given.
    fn defaults() -> TrainArgs {
        TrainArgs {
            env: flag(EnvKind::Pr2, false),
            robot: None,
            obs: None,
            policy: flag(PolicyKind::Individual, false),
            feature_dim: flag(4, false),
            head: flag(HeadKind::Linear, false),
            head_sharing: flag(HeadSharing::PerJoint, false),
            steps: None,
            seed: flag(1, false),
            run_dir: None,
            actors: flag(2, false),
            envs: None,
            envs_per_actor: flag(4, false),
            spawn: true,
            resume: false,
            record: flag(RecordMode::All, false),
            rotate_mib: flag(256, false),
            config: None,
            lr_schedule: None,
            json: false,
            net: Default::default(),
        }
    }

    fn write(name: &str, text: &str) -> PathBuf {
        let p = std::env::temp_dir().join(format!("ganglion-args-{}-{name}", std::process::id()));
        std::fs::write(&p, text).expect("write");
        p
    }

    /// A run's config.toml: centipede nervenet k=16, 4096 steps, seed 9, 6 envs in-process.
    fn run_config() -> String {
        let mut args = defaults();
        args.env = flag(EnvKind::Centipede, true);
        args.policy = flag(PolicyKind::NerveNet, true);
        args.feature_dim = flag(16, true);
        args.steps = Some(4096);
        args.seed = flag(9, true);
        args.actors = flag(0, true);
        args.envs = Some(6);
        args.record = flag(RecordMode::None, true);
        let mut f = args.fresh_run_file().expect("resolves");
        f.ppo.epochs = 3;
        f.to_toml()
    }

    #[test]
    fn a_run_config_is_repeated_and_clap_defaults_do_not_override_it() {
        let text = run_config();
        let mut args = defaults();
        args.config = Some(write("repeat.toml", &text));
        let f = args.fresh_run_file().expect("resolves");
        assert_eq!(f.to_toml(), text);
    }

    #[test]
    fn flags_given_on_the_command_line_override_the_file() {
        let mut args = defaults();
        args.config = Some(write("override.toml", &run_config()));
        args.seed = flag(3, true);
        args.envs = Some(4);
        args.steps = Some(8192);
        let f = args.fresh_run_file().expect("resolves");
        assert_eq!((f.run.seed, f.run.envs, f.run.steps), (3, 4, 8192));
        // Derived from the new envs, not copied from the file's 342.
        assert_eq!(f.run.steps_per_env, 512);
        assert_eq!((f.run.env, f.ppo.epochs), (EnvKind::Centipede, 3));
    }

    #[test]
    fn actors_given_over_a_file_share_its_envs() {
        let mut args = defaults();
        args.config = Some(write("actors.toml", &run_config()));
        args.actors = flag(3, true);
        let f = args.fresh_run_file().expect("6 envs over 3 actors");
        assert_eq!((f.run.actors, f.run.envs), (3, 6));
        args.actors = flag(4, true);
        let err = args.fresh_run_file().expect_err("6 over 4").to_string();
        assert!(
            err.contains("6 envs cannot be shared evenly by 4 actors"),
            "{err}"
        );
        args.envs_per_actor = flag(2, true);
        assert_eq!(args.fresh_run_file().expect("given").run.envs, 8);
    }

    #[test]
    fn without_a_file_the_defaults_are_as_before() {
        let f = defaults().fresh_run_file().expect("resolves");
        assert_eq!(
            (f.run.actors, f.run.envs, f.run.steps),
            (2, 8, DEFAULT_STEPS)
        );
        assert_eq!(f.run.steps_per_env, 256);
        assert_eq!(f.ppo, PpoConfig::default());
        let mut args = defaults();
        args.envs = Some(6);
        assert!(args.fresh_run_file().is_err(), "--envs 6 against 2 × 4");
    }

    #[test]
    fn an_inconsistent_derived_key_is_refused() {
        let text = run_config().replace("steps_per_env = 342", "steps_per_env = 100");
        let mut args = defaults();
        args.config = Some(write("derived.toml", &text));
        let err = format!("{:#}", args.fresh_run_file().expect_err("inconsistent"));
        assert!(
            err.contains("steps_per_env = 100: disagrees with ppo.steps_per_iter = 2048 over envs = 6, which give 342"),
            "{err}"
        );
        // Left out, it is derived.
        let text = run_config().replace("steps_per_env = 342\n", "");
        args.config = Some(write("derived.toml", &text));
        assert_eq!(
            args.fresh_run_file().expect("derived").run.steps_per_env,
            342
        );
    }

    #[test]
    fn a_bad_run_table_or_flag_names_the_key() {
        let mut args = defaults();
        for (from, to, want) in [
            ("envs = 6", "envs = 0", "envs = 0 is out of range [1, 4096]"),
            ("seed = 9\n", "seed = 9\nsede = 1\n", "unknown field `sede`"),
            (
                "env = \"centipede\"",
                "env = \"walker\"",
                ":2: env: unknown env 'walker'",
            ),
        ] {
            let text = run_config().replace(from, to);
            assert_ne!(text, run_config(), "{from}");
            args.config = Some(write("bad-run.toml", &text));
            let err = format!("{:#}", args.fresh_run_file().expect_err(to));
            assert!(err.contains("bad-run.toml") && err.contains(want), "{err}");
        }
        let mut args = defaults();
        args.feature_dim = flag(100_000, true);
        let err = args.fresh_run_file().expect_err("huge k").to_string();
        assert_eq!(err, "--feature-dim 100000 is out of range [1, 1024]");
    }

    #[test]
    fn a_ppo_table_alone_or_bare_is_accepted() {
        for text in ["lr = 0.001\n", "[ppo]\nlr = 0.001\n"] {
            let mut args = defaults();
            args.config = Some(write("ppo.toml", text));
            let f = args.fresh_run_file().expect(text);
            assert_eq!(f.ppo.lr, 0.001);
            assert_eq!(f.run.env, EnvKind::Pr2);
        }
        let mut args = defaults();
        args.config = Some(write("mixed.toml", "lr = 0.001\n[ppo]\nepochs = 2\n"));
        let err = args.fresh_run_file().expect_err("mixed").to_string();
        assert!(err.contains("unknown field `lr`"), "{err}");
    }
}
