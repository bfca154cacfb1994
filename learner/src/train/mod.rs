//! `train`: the training loop around `ppo::update`, collecting in-process or through actor
//! processes, with metrics, checkpoints, resume, Ctrl-C and progress.

pub mod args;
pub mod endpoints;
pub mod ledger;
pub mod pipeline;
pub mod ppo;
pub mod progress;
pub mod supervisor;
pub mod verify;
pub mod watch;

use crate::train::args::TrainArgs;
use crate::train::pipeline::{Halt, Pipeline, PipelineArgs};
use crate::train::progress::Progress;
use anyhow::Context;
use ganglion_common::checkpoint::{self, Meta};
use ganglion_common::env::EnvSpec;
use ganglion_common::metrics::{MetricsRow, MetricsWriter, TrainSummary};
use ganglion_common::norm::Normaliser;
use ganglion_common::policy::Policy;
use ganglion_common::run::PipelineFile;
use ganglion_common::run::ppo::{LrSchedule, PpoConfig, adapt_lr};
use ganglion_common::run::{self, RunFile};
use ganglion_common::signals;
use ganglion_rollout::episode::EnvTracker;
use ganglion_rollout::{EnvGroup, Rollout, RolloutShape, collect_all};
use ganglion_wire as wire;
use ppo::LearnerState;
use std::path::PathBuf;
use std::time::Instant;

/// A resolved run: its folder, files, policy and learner state.
struct Setup {
    dir: PathBuf,
    _lock: run::Lock,
    run_file: RunFile,
    config_text: String,
    cfg: PpoConfig,
    env_spec: EnvSpec,
    policy: Policy,
    state: LearnerState,
    tracker: EnvTracker,
    start: u32,
    resumed_from: Option<PathBuf>,
}

/// Where an iteration's rollout comes from.
enum Collector {
    InProcess(Vec<EnvGroup>),
    Actors(Box<Pipeline>),
}

/// The weights one iteration collects with.
struct Weights<'a> {
    version: u64,
    policy: &'a Policy,
    params: &'a [f32],
    norm: &'a Normaliser,
}

impl Collector {
    /// One rollout of every env with `w`; actors' rollouts must continue where `tracker`'s
    /// envs are.
    fn collect(
        &mut self,
        w: Weights<'_>,
        shape: RolloutShape,
        tracker: &EnvTracker,
        progress: &Progress,
    ) -> Result<Rollout, Halt> {
        let Weights {
            version,
            policy,
            params,
            norm,
        } = w;
        match self {
            Collector::InProcess(groups) => Ok(collect_all(
                groups,
                policy,
                params,
                norm,
                version,
                shape.n_steps,
            )),
            Collector::Actors(p) => p.collect(version, params, norm, shape, tracker, &mut |l| {
                progress.println(l)
            }),
        }
    }

    fn live(&self) -> Option<usize> {
        match self {
            Collector::InProcess(_) => None,
            Collector::Actors(p) => Some(p.live()),
        }
    }
}

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    signals::install();
    // Started by `experiment`: die (checkpointing, as on Ctrl-C) when it does.
    if let Some(ppid) = std::env::var("GANGLION_SWEEP_PID")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        anyhow::ensure!(
            signals::die_with_parent(ppid),
            "the sweep that started this run is gone"
        );
    }
    let opening = crate::train::endpoints::Opening::of(&args.net)?;
    let mut s = if args.resume {
        resume(&args)?
    } else {
        fresh(&args)?
    };
    let r = s.run_file.run.clone();
    let run_id = wire::new_run_id();
    PipelineFile {
        run_id: run_id.clone(),
        start: s.start,
        learner_pid: std::process::id(),
        resume_from: s.resumed_from.clone(),
    }
    .write(&s.dir)?;
    let first_incarnation = s.start * wire::INCARNATIONS_PER_START;
    let mut collector = if r.actors == 0 {
        let parts = s.cfg.collect_threads.clamp(1, r.envs);
        let env = s.env_spec.make();
        let groups = (0..parts)
            .map(|p| {
                let (lo, hi) = (p * r.envs / parts, (p + 1) * r.envs / parts);
                let mut g = EnvGroup::restore(s.env_spec, r.seed, lo, &s.tracker.cursors[lo..hi])
                    .map_err(|e| anyhow::anyhow!("cannot restore the envs: {e}"))?;
                // In-process collectors record as actors 0..parts would.
                let rec = ganglion_record::for_run(
                    &r,
                    &s.dir,
                    p as u32,
                    first_incarnation,
                    env.as_ref(),
                    hi - lo,
                )?;
                if let Some(rec) = rec {
                    g.set_recorder(rec);
                }
                Ok(g)
            })
            .collect::<anyhow::Result<_>>()?;
        Collector::InProcess(groups)
    } else {
        let resumed = s.resumed_from.is_some();
        let slot_shape = RolloutShape {
            n_envs: r.envs_per_actor(),
            n_steps: r.steps_per_env,
            obs_dim: s.policy.obs_dim,
            n_act: s.policy.n_act,
        };
        let listen = opening.map(|o| {
            let join = wire::JoinInfo {
                run_id: run_id.clone(),
                config: s.config_text.clone(),
                start: s.start,
                resumed,
                incarnations: vec![first_incarnation; r.actors],
                cursors: if resumed {
                    s.tracker.cursors.clone()
                } else {
                    Vec::new()
                },
            };
            o.listen(join, slot_shape)
        });
        let p = Pipeline::start(
            PipelineArgs {
                run_dir: s.dir.clone(),
                run_id,
                slots: r.actors,
                envs_per_actor: r.envs_per_actor(),
                spawn: args.spawn,
                first_incarnation,
                listen,
                verifier: crate::train::verify::Verifier::new(
                    s.env_spec,
                    &s.policy,
                    r.seed,
                    args.net.verify_fraction(),
                ),
            },
            s.policy.num_params(),
            s.policy.obs_dim,
        )?;
        if let Some(at) = &args.net.listen {
            let tls = match args.net.tls {
                Some(_) => " --tls DIR/actor-K",
                None => "",
            };
            eprintln!(
                "listening on {at}: actors on other hosts join with `ganglion-actor --connect {at}{tls} --actor-id K`, K in 0..{}",
                r.actors
            );
        } else if !args.spawn {
            eprintln!(
                "waiting for {} actors: run `ganglion-actor --run-dir {} --actor-id K` for K in 0..{}",
                r.actors,
                s.dir.display(),
                r.actors
            );
        }
        Collector::Actors(Box::new(p))
    };
    let live = crate::live::Live::start(&args.net.live, s.env_spec, r.seed, r.envs)?;
    let result = train_loop(&mut s, &mut collector, args.json, live.as_ref());
    drop(live);
    let recorded = match &mut collector {
        Collector::Actors(p) => {
            p.shutdown();
            Ok(())
        }
        Collector::InProcess(groups) => groups.iter_mut().try_for_each(|g| g.finish_recording()),
    };
    // A training error comes first; a recording failure is reported when training succeeded.
    result?;
    recorded.context("recording")
}

fn train_loop(
    s: &mut Setup,
    collector: &mut Collector,
    json: bool,
    live: Option<&crate::live::Live>,
) -> anyhow::Result<()> {
    let r = s.run_file.run.clone();
    let iterations = s.cfg.iterations_for(r.steps, r.envs);
    let env = s.env_spec.make();
    let shape = RolloutShape {
        n_envs: r.envs,
        n_steps: r.steps_per_env,
        obs_dim: env.layout().dim,
        n_act: env.action_dim(),
    };
    let mut metrics = MetricsWriter::open(&s.dir.join("metrics.csv"))?;
    let progress = Progress::new(iterations, s.state.iteration);
    let start = Instant::now();
    let step0 = s.state.step;
    let (mut last_return, mut skipped, mut interrupted) = (f64::NAN, 0usize, false);
    let mut last_ckpt = PathBuf::new();
    if s.state.iteration >= iterations {
        eprintln!(
            "nothing to train: the run is at iteration {} of {iterations}",
            s.state.iteration
        );
        last_ckpt = save(s)?;
    }
    for it in s.state.iteration + 1..=iterations {
        let lr = s.cfg.lr_at(it, iterations, s.state.lr);
        let norm = s.cfg.normaliser(&s.state.obs_stats);
        let t0 = Instant::now();
        let w = Weights {
            version: it,
            policy: &s.policy,
            params: &s.state.params,
            norm: &norm,
        };
        let batch = match collector.collect(w, shape, &s.tracker, &progress) {
            Ok(b) => b,
            Err(Halt::Interrupted) => {
                interrupted = true;
                break;
            }
            Err(Halt::Failed(e)) => return Err(e),
        };
        let t1 = Instant::now();
        let stats = ppo::update(&s.policy, &s.cfg, &mut s.state, &batch, &norm, lr);
        if s.cfg.schedule() == LrSchedule::Adaptive {
            s.state.lr = adapt_lr(lr, stats.kl_batch, s.cfg.target_kl);
        }
        let times = [(t1 - t0).as_secs_f64(), t1.elapsed().as_secs_f64()];
        skipped += stats.skipped;
        if stats.skipped > 0 {
            progress.println(&format!(
                "iteration {it}: skipped {} minibatch updates with a non-finite loss or gradient",
                stats.skipped
            ));
        }
        let view = live.map(|l| (l, l.frame(&s.tracker, &batch, it)));
        let episodes = s.tracker.track(&batch);
        let (mean_ret, mean_len) = mean_episode(&episodes);
        if !episodes.is_empty() {
            last_return = mean_ret;
        }
        let wall = start.elapsed().as_secs_f64();
        let sps = steps_per_s(s.state.step - step0, wall);
        let row = MetricsRow {
            step: s.state.step,
            iteration: s.state.iteration,
            wall_s: round_to(wall, 1e3),
            steps_per_s: round_to(sps, 10.0),
            episodes: episodes.len(),
            mean_return: mean_ret,
            mean_length: mean_len,
            policy_loss: stats.policy_loss,
            value_loss: stats.value_loss,
            entropy: stats.entropy,
            approx_kl: stats.approx_kl,
            kl_batch: (s.cfg.schedule() == LrSchedule::Adaptive).then_some(stats.kl_batch),
            clip_frac: stats.clip_frac,
            explained_var: stats.explained_var,
            grad_norm: stats.grad_norm,
            skipped_updates: stats.skipped,
            lr,
            collect_s: round_to(times[0], 1e4),
            update_s: round_to(times[1], 1e4),
        };
        metrics.write(&row)?;
        if let Some((l, frame)) = view {
            l.offer(frame, crate::live::Metrics::of(&row));
        }
        if it.is_multiple_of(s.cfg.checkpoint_every as u64) || it == iterations {
            last_ckpt = save(s)?;
        }
        progress.update(it, s.state.step, sps, last_return, collector.live());
        if signals::stop_requested() {
            interrupted = it < iterations;
            break;
        }
    }
    progress.finish();
    if interrupted && !last_ckpt.ends_with(ckpt_name(s.state.iteration)) {
        last_ckpt = save(s)?;
    }
    if interrupted {
        eprintln!(
            "interrupted after iteration {}: checkpoint {}; continue with `train --resume --run-dir {}`",
            s.state.iteration,
            last_ckpt.display(),
            s.dir.display()
        );
    }
    let wall = start.elapsed().as_secs_f64();
    let sps = steps_per_s(s.state.step - step0, wall);
    let (dropped, respawns, verification, refused_frames) = match collector {
        Collector::InProcess(_) => (0, 0, Default::default(), Default::default()),
        Collector::Actors(p) => (
            p.dropped(),
            p.respawns(),
            p.verification(),
            p.refused_frames(&mut |l| eprintln!("{l}")),
        ),
    };
    if verification.checked > 0 {
        eprintln!(
            "verified {} rollouts by re-simulation ({} refused) in {:.2} s, {:.1} % of this start's {wall:.1} s",
            verification.checked,
            verification.failed,
            verification.seconds,
            100.0 * verification.seconds / wall.max(1e-9)
        );
    }
    let summary = TrainSummary {
        steps: s.state.step,
        iterations: s.state.iteration,
        wall_s: wall,
        steps_per_s: sps,
        mean_return: last_return.is_finite().then_some(last_return),
        skipped_updates: skipped,
        actors: r.actors,
        respawns,
        dropped_samples: dropped,
        verification,
        refused_frames,
        interrupted,
        run_dir: s.dir.clone(),
        checkpoint: last_ckpt.clone(),
        revision: ganglion_common::REVISION.to_string(),
    };
    if json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        println!(
            "trained {} steps in {wall:.1} s ({sps:.0} steps/s); last mean return {last_return:.3}\ncheckpoint: {}",
            s.state.step,
            last_ckpt.display()
        );
    }
    Ok(())
}

fn mean_episode(episodes: &[(f64, usize)]) -> (f64, f64) {
    if episodes.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = episodes.len() as f64;
    let r = episodes.iter().map(|e| e.0).sum::<f64>() / n;
    let l = episodes.iter().map(|e| e.1 as f64).sum::<f64>() / n;
    (r, l)
}

/// A new run folder from the command line (over a `--config` file). Everything is checked
/// before the folder is made, so a refused run leaves nothing behind.
fn fresh(args: &TrainArgs) -> anyhow::Result<Setup> {
    let run_file = args.fresh_run_file()?;
    let r = &run_file.run;
    let (env_spec, spec) = (run_file.env_spec()?, run_file.spec());
    let env = env_spec.make();
    let policy = Policy::for_env(spec, &*env).map_err(|e| anyhow::anyhow!("policy: {e}"))?;
    let dir = args
        .run_dir
        .clone()
        .unwrap_or_else(|| run::default_dir(env_spec.kind, &spec));
    if dir.join("config.toml").exists() {
        anyhow::bail!(
            "{} already holds a run; continue it with --resume, or pick another --run-dir",
            dir.display()
        );
    }
    run::create(&dir)?;
    let lock = run::lock(&dir)?;
    let state = LearnerState::new(&policy, env.layout(), &run_file.ppo, r.envs, r.seed);
    let tracker = EnvTracker::new(r.envs, env.action_dim());
    finish_setup(
        dir,
        lock,
        run_file,
        env_spec,
        policy,
        (state, tracker),
        (0, None),
    )
}

/// The run in `--run-dir`, from its newest checkpoint.
fn resume(args: &TrainArgs) -> anyhow::Result<Setup> {
    let dir = args
        .run_dir
        .clone()
        .context("--resume needs --run-dir: the run folder to continue")?;
    if let Some(c) = &args.config {
        anyhow::bail!(
            "--config {}: a resumed run keeps its own config.toml; leave --config out, or start a new run from it without --resume",
            c.display()
        );
    }
    args.check_flags()?;
    let cfg_path = dir.join("config.toml");
    let text = std::fs::read_to_string(&cfg_path)
        .with_context(|| format!("cannot read {}", cfg_path.display()))?;
    let lock = run::lock(&dir)?;
    let mut run_file = RunFile::from_toml(&text, &cfg_path.display().to_string())?;
    args.check_resume(&run_file, &cfg_path)?;
    if let Some(steps) = args.steps {
        run_file.run.steps = steps;
    }
    let env_spec = run_file.env_spec()?;
    let env = env_spec.make();
    let policy = Policy::new(run_file.spec(), env.graph(), env.layout(), env.action_dim())
        .map_err(|e| anyhow::anyhow!("{}: {e}", cfg_path.display()))?;
    let ck_path = run::latest_checkpoint(&dir)?;
    let ck = checkpoint::load(&ck_path, &policy.layout, policy.obs_dim)?;
    let r = &run_file.run;
    let mut state = LearnerState::new(&policy, env.layout(), &run_file.ppo, r.envs, r.seed);
    anyhow::ensure!(
        ck.ret_acc.len() == r.envs,
        "{}: holds {} envs, the run has {}",
        ck_path.display(),
        ck.ret_acc.len(),
        r.envs
    );
    let tracker = EnvTracker::load(&ck, r.envs, env.action_dim(), policy.obs_dim)
        .map_err(|e| anyhow::anyhow!("{}: {e}", ck_path.display()))?;
    let adaptive = run_file.ppo.schedule() == LrSchedule::Adaptive;
    state
        .restore(ck, adaptive)
        .map_err(|e| anyhow::anyhow!("{}: {e}", ck_path.display()))?;
    let start = PipelineFile::read(&dir).map_or(1, |p| p.start + 1);
    eprintln!(
        "resuming {} from {} (iteration {}, step {})",
        dir.display(),
        ck_path.display(),
        state.iteration,
        state.step
    );
    finish_setup(
        dir,
        lock,
        run_file,
        env_spec,
        policy,
        (state, tracker),
        (start, Some(ck_path)),
    )
}

fn finish_setup(
    dir: PathBuf,
    lock: run::Lock,
    run_file: RunFile,
    env_spec: EnvSpec,
    policy: Policy,
    (state, tracker): (LearnerState, EnvTracker),
    (start, resumed_from): (u32, Option<PathBuf>),
) -> anyhow::Result<Setup> {
    let config_text = run_file.to_toml();
    run::write_atomic(&dir.join("config.toml"), config_text.as_bytes())?;
    Ok(Setup {
        cfg: run_file.ppo.clone(),
        dir,
        _lock: lock,
        run_file,
        config_text,
        env_spec,
        policy,
        state,
        tracker,
        start,
        resumed_from,
    })
}

/// Steps per second, 0 before any time has passed (the summary's JSON has no NaN).
fn steps_per_s(steps: u64, wall_s: f64) -> f64 {
    if wall_s > 0.0 {
        steps as f64 / wall_s
    } else {
        0.0
    }
}

/// `x` rounded to a multiple of `1 / per_unit`, to keep metrics.csv readable.
fn round_to(x: f64, per_unit: f64) -> f64 {
    (x * per_unit).round() / per_unit
}

fn ckpt_name(iteration: u64) -> String {
    format!("ckpt-{iteration:06}.safetensors")
}

/// Writes the checkpoint of the state's iteration and returns its path.
fn save(s: &Setup) -> anyhow::Result<PathBuf> {
    let path = s.dir.join("checkpoints").join(ckpt_name(s.state.iteration));
    let run = &s.run_file.run;
    let meta = Meta {
        env: run.env.name().into(),
        policy: run.policy.name().into(),
        k: run.feature_dim,
        head: run.head.name().into(),
        step: s.state.step,
        iteration: s.state.iteration,
        version: ganglion_common::VERSION.into(),
        config: s.config_text.clone(),
    };
    let mut ck = s.state.to_checkpoint(meta);
    s.tracker.save(&mut ck);
    checkpoint::save(&path, &ck, &s.policy.layout)?;
    Ok(path)
}
