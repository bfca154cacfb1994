//! `train`: the in-process training loop around `ppo::update`, with metrics, checkpoints and
//! progress.

use crate::config::PpoConfig;
use crate::ppo::{self, LearnerState, UpdateStats};
use crate::run::{self, RunFile, RunSection};
use anyhow::Context;
use ganglion_common::checkpoint::{self, Checkpoint, Meta};
use ganglion_common::env::EnvKind;
use ganglion_common::policy::{Policy, PolicySpec};
use ganglion_common::rollout::{collect_all, split_groups};
use std::collections::BTreeMap;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

pub struct TrainArgs {
    pub env: EnvKind,
    pub spec: PolicySpec,
    pub steps: u64,
    pub seed: u64,
    pub run_dir: Option<PathBuf>,
    pub actors: usize,
    pub envs: usize,
    pub config: Option<PathBuf>,
    pub json: bool,
}

const METRICS_HEADER: &str = "step,iteration,wall_s,steps_per_s,episodes,mean_return,mean_length,loss/policy,loss/value,loss/entropy,diag/approx_kl,diag/clip_frac,diag/explained_var,diag/grad_norm,diag/skipped_updates,lr,perf/collect_s,perf/update_s";

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.actors == 0,
        "--actors {}: separate actor processes are not built yet; use --actors 0 (in-process)",
        args.actors
    );
    anyhow::ensure!(args.envs >= 1, "--envs must be at least 1");
    anyhow::ensure!(args.steps >= 1, "--steps must be at least 1");
    let cfg = match &args.config {
        Some(p) => PpoConfig::from_file(p)?,
        None => PpoConfig::default(),
    };
    let env = args.env.make();
    let policy = Policy::new(args.spec, env.graph(), env.layout(), env.action_dim())
        .map_err(|e| anyhow::anyhow!("--feature-dim: {e}"))?;
    let dir = args
        .run_dir
        .clone()
        .unwrap_or_else(|| run::default_dir(args.env, &args.spec));
    run::create(&dir)?;
    let run_file = RunFile {
        run: RunSection {
            env: args.env.name().into(),
            policy: args.spec.kind.name().into(),
            feature_dim: args.spec.k,
            head: args.spec.head.name().into(),
            steps: args.steps,
            seed: args.seed,
            envs: args.envs,
        },
        ppo: cfg.clone(),
    };
    let config_text = run_file.to_toml();
    write_file(&dir.join("config.toml"), &config_text)?;

    let mut state = LearnerState::new(&policy, env.layout(), &cfg, args.envs, args.seed);
    let mut groups = split_groups(args.env, args.seed, args.envs, cfg.threads);
    let iterations = cfg.iterations_for(args.steps, args.envs);
    let steps_per_env = cfg.steps_per_env(args.envs);
    let metrics_path = dir.join("metrics.csv");
    let mut metrics = std::fs::File::create(&metrics_path)
        .with_context(|| format!("cannot write {}", metrics_path.display()))?;
    writeln!(metrics, "{METRICS_HEADER}")?;

    let progress = Progress::new(iterations);
    let start = Instant::now();
    let mut last_return = f64::NAN;
    let mut skipped = 0usize;
    let mut last_ckpt = PathBuf::new();
    for it in 1..=iterations {
        let lr = if cfg.anneal_lr {
            cfg.lr * (1.0 - (it - 1) as f64 / iterations as f64)
        } else {
            cfg.lr
        };
        let norm = cfg.normaliser(&state.obs_stats);
        let t0 = Instant::now();
        let rollout = collect_all(&mut groups, &policy, &state.params, &norm, steps_per_env);
        let t1 = Instant::now();
        let stats = ppo::update(&policy, &cfg, &mut state, &rollout, &norm, lr);
        let times = [(t1 - t0).as_secs_f64(), t1.elapsed().as_secs_f64()];
        skipped += stats.skipped;
        if stats.skipped > 0 {
            progress.println(&format!(
                "iteration {it}: skipped {} minibatch updates with a non-finite loss or gradient",
                stats.skipped
            ));
        }
        let n_ep = rollout.episodes.len();
        let (mean_ret, mean_len) = if n_ep > 0 {
            let r = rollout.episodes.iter().map(|e| e.0).sum::<f64>() / n_ep as f64;
            let l = rollout.episodes.iter().map(|e| e.1 as f64).sum::<f64>() / n_ep as f64;
            (r, l)
        } else {
            (f64::NAN, f64::NAN)
        };
        if n_ep > 0 {
            last_return = mean_ret;
        }
        let wall = start.elapsed().as_secs_f64();
        let sps = state.step as f64 / wall;
        write_metrics(
            &mut metrics,
            &state,
            wall,
            sps,
            n_ep,
            mean_ret,
            mean_len,
            &stats,
            lr,
            times,
        )?;
        if it.is_multiple_of(cfg.checkpoint_every as u64) || it == iterations {
            last_ckpt = dir
                .join("checkpoints")
                .join(format!("ckpt-{it:06}.safetensors"));
            save(&last_ckpt, &policy, &state, &run_file.run, &config_text)?;
        }
        progress.update(it, state.step, sps, last_return);
    }
    progress.finish();
    let wall = start.elapsed().as_secs_f64();
    let summary = serde_json::json!({
        "steps": state.step,
        "iterations": state.iteration,
        "wall_s": wall,
        "steps_per_s": state.step as f64 / wall,
        "mean_return": if last_return.is_finite() { serde_json::json!(last_return) } else { serde_json::Value::Null },
        "skipped_updates": skipped,
        "run_dir": dir.display().to_string(),
        "checkpoint": last_ckpt.display().to_string(),
    });
    if args.json {
        println!("{summary}");
    } else {
        println!(
            "trained {} steps in {wall:.1} s ({:.0} steps/s); last mean return {last_return:.3}\ncheckpoint: {}",
            state.step,
            state.step as f64 / wall,
            last_ckpt.display()
        );
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn write_metrics(
    f: &mut std::fs::File,
    s: &LearnerState,
    wall: f64,
    sps: f64,
    n_ep: usize,
    ret: f64,
    len: f64,
    u: &UpdateStats,
    lr: f64,
    times: [f64; 2],
) -> anyhow::Result<()> {
    writeln!(
        f,
        "{},{},{wall:.3},{sps:.1},{n_ep},{ret},{len},{},{},{},{},{},{},{},{},{lr},{:.4},{:.4}",
        s.step,
        s.iteration,
        u.policy_loss,
        u.value_loss,
        u.entropy,
        u.approx_kl,
        u.clip_frac,
        u.explained_var,
        u.grad_norm,
        u.skipped,
        times[0],
        times[1]
    )?;
    f.flush()?;
    Ok(())
}

fn write_file(path: &Path, text: &str) -> anyhow::Result<()> {
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

fn save(
    path: &Path,
    policy: &Policy,
    s: &LearnerState,
    run: &RunSection,
    config: &str,
) -> anyhow::Result<()> {
    let ck = Checkpoint {
        meta: Meta {
            env: run.env.clone(),
            policy: run.policy.clone(),
            k: run.feature_dim,
            head: run.head.clone(),
            step: s.step,
            iteration: s.iteration,
            version: ganglion_common::VERSION.into(),
            config: config.into(),
        },
        params: s.params.clone(),
        obs_stats: s.obs_stats.clone(),
        ret_stats: s.ret_stats.clone(),
        ret_acc: s.ret_acc.clone(),
        adam: s.adam.clone(),
        u64s: BTreeMap::from([("rng.learner".to_string(), s.rng.state().to_vec())]),
    };
    checkpoint::save(path, &ck, &policy.layout).map_err(anyhow::Error::from)
}

/// A progress bar on a terminal, plain lines otherwise.
struct Progress {
    bar: Option<indicatif::ProgressBar>,
    total: u64,
}

impl Progress {
    fn new(total: u64) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = indicatif::ProgressBar::new(total);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:30}] it {pos}/{len} {msg} (eta {eta})",
                )
                .expect("valid template")
                .progress_chars("=> "),
            );
            b
        });
        Progress { bar, total }
    }

    fn update(&self, it: u64, step: u64, sps: f64, ret: f64) {
        let msg = format!("step {step} | {sps:.0} steps/s | return {ret:.2}");
        match &self.bar {
            Some(b) => {
                b.set_position(it);
                b.set_message(msg);
            }
            None => {
                let every = (self.total / 20).max(1);
                if it.is_multiple_of(every) || it == self.total {
                    eprintln!("iteration {it}/{} {msg}", self.total);
                }
            }
        }
    }

    fn println(&self, line: &str) {
        match &self.bar {
            Some(b) => b.println(line),
            None => eprintln!("{line}"),
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish();
        }
    }
}
