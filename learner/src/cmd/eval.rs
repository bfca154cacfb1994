//! `eval`: offline evaluation of a checkpoint with the deterministic mean action.

use anyhow::Context;
use ganglion_common::env::{EnvKind, EnvSpec};
use ganglion_common::metrics::EvalSummary;
use ganglion_common::norm::RunningStats;
use ganglion_common::policy::Policy;
use ganglion_common::rng::derive_seed;
use ganglion_common::trained::TrainedPolicy;
use ganglion_record::{DEFAULT_ROTATE_BYTES, RecordMode, Recorder, RecorderConfig};
use std::path::Path;

/// Stream key of evaluation episode seeds, distinct from every training stream.
const STREAM_EVAL: u64 = 0xE7A1;
/// Success threshold of the reach task, metres.
const SUCCESS_M: f64 = 0.05;
/// Envs evaluated side by side (inference is batched across them).
const BATCH: usize = 16;

struct Episode {
    ret: f64,
    len: usize,
    /// pr2: final distance; centipede: forward speed.
    metric: f64,
}

/// What `eval` runs: a checkpoint, its episodes, and optionally another robot.
pub struct EvalArgs<'a> {
    pub checkpoint: &'a Path,
    /// At least 1 (`knob::cmd::EPISODES`, checked by the command line).
    pub episodes: usize,
    pub seed: u64,
    pub record: Option<&'a Path>,
    /// `--robot`: run the policy on this robot file instead (zero-shot transfer).
    pub robot: Option<&'a Path>,
    pub json: bool,
    /// `--live`: the Foxglove view of one env, if asked for.
    pub live: &'a crate::live::LiveArgs,
}

/// The task of the checkpoint's run on robot `path`: locomotion for walking tasks, reach for
/// reaching ones.
fn target_spec(source: EnvSpec, path: &Path) -> anyhow::Result<EnvSpec> {
    let kind = match source.kind {
        EnvKind::Pr2 | EnvKind::Reach => EnvKind::Reach,
        EnvKind::Centipede | EnvKind::Locomotion => EnvKind::Locomotion,
    };
    EnvSpec::build(Some(kind), Some(source.obs), Some(path))
        .map_err(|e| anyhow::anyhow!("--robot: {e}"))
}

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    let EvalArgs {
        checkpoint: path,
        episodes,
        seed,
        record,
        robot,
        json: as_json,
        live,
    } = args;
    let TrainedPolicy {
        meta,
        env: env_spec,
        policy,
        params,
        obs_stats,
        norm_settings,
        ..
    } = TrainedPolicy::load(path).with_context(|| "cannot evaluate")?;
    let probe = env_spec.make();
    let (env_spec, probe, policy, params, stats) = match robot {
        None => (env_spec, probe, policy, params, obs_stats),
        Some(r) => on_robot(
            path,
            env_spec,
            probe.as_ref(),
            &policy,
            (&params, &obs_stats),
            r,
        )?,
    };
    let kind = env_spec.kind;
    let norm = norm_settings.normaliser(&stats);
    let mut rec = match record {
        Some(dir) => Some(Recorder::new(
            RecorderConfig {
                dir: dir.to_path_buf(),
                prefix: "eval",
                actor: 0,
                incarnation: 0,
                mode: RecordMode::All,
                rotate_bytes: DEFAULT_ROTATE_BYTES,
                run_config: meta.config.clone(),
            },
            probe.as_ref(),
            BATCH,
        )?),
        None => None,
    };
    // The live view shows env G of every batch of BATCH episodes.
    let live = crate::live::Live::start(live, env_spec, seed, BATCH)?;
    let mut results = Vec::with_capacity(episodes);
    let mut next = 0usize;
    let version = meta.iteration;
    while next < episodes {
        let n = BATCH.min(episodes - next);
        let batch = Batch {
            seed,
            first: next,
            n,
            version,
        };
        let mut shown = live
            .as_ref()
            .filter(|l| l.env() < n)
            .map(|l| (l, Vec::new()));
        let watch = shown.as_mut().map(|(l, acts)| (l.env(), acts));
        results.extend(run_batch(
            env_spec,
            &policy,
            &params,
            &norm,
            batch,
            rec.as_mut(),
            watch,
        ));
        if let Some((l, acts)) = shown {
            let g = next + l.env();
            let s = derive_seed(seed, &[STREAM_EVAL, g as u64]);
            // The checkpoint's iteration, and the mean return of the episodes so far.
            let m = crate::live::Metrics {
                iteration: version,
                mean_return: Some(
                    results.iter().map(|e| e.ret).sum::<f64>() / results.len() as f64,
                ),
                ..Default::default()
            };
            l.offer(crate::live::Live::episode(s, g as u64, acts, version), m);
        }
        next += n;
    }
    if let Some(r) = rec.as_mut() {
        r.finish()?;
    }
    report(kind, &results, (path, seed), as_json);
    Ok(())
}

/// What is evaluated: the task, a probe env, the policy, its parameters and observation
/// statistics.
type Evaluated = (
    EnvSpec,
    Box<dyn ganglion_common::env::Env>,
    Policy,
    Vec<f32>,
    ganglion_common::norm::RunningStats,
);

/// The checkpoint's policy moved onto robot file `robot` (see `transfer`).
fn on_robot(
    path: &Path,
    source: EnvSpec,
    probe: &dyn ganglion_common::env::Env,
    policy: &Policy,
    (params, obs_stats): (&[f32], &RunningStats),
    robot: &Path,
) -> anyhow::Result<Evaluated> {
    let target = target_spec(source, robot)?;
    let env = target.make();
    let t = crate::cmd::transfer::transfer(policy, params, obs_stats, probe.layout(), env.as_ref())
        .with_context(|| format!("cannot run {} on {}", path.display(), robot.display()))?;
    Ok((target, env, t.policy, t.params, t.stats))
}

/// Episodes `first..first + n` of the evaluation seeded `seed`, with weights `version`.
struct Batch {
    seed: u64,
    first: usize,
    n: usize,
    version: u64,
}

fn run_batch(
    env_spec: EnvSpec,
    policy: &Policy,
    params: &[f32],
    norm: &ganglion_common::norm::Normaliser,
    b: Batch,
    mut rec: Option<&mut Recorder>,
    mut watch: Option<(usize, &mut Vec<f32>)>,
) -> Vec<Episode> {
    let (first, n) = (b.first, b.n);
    let kind = env_spec.kind;
    let mut envs: Vec<_> = (0..n).map(|_| env_spec.make()).collect();
    let mut start_metric = vec![0.0f64; n];
    for (i, e) in envs.iter_mut().enumerate() {
        let s = derive_seed(b.seed, &[STREAM_EVAL, (first + i) as u64]);
        e.reset(s);
        start_metric[i] = e.task_metric() as f64;
        if let Some(r) = rec.as_deref_mut() {
            r.begin(i, (first + i) as u32, s, b.version, e.as_ref());
        }
    }
    let a = policy.n_act;
    let mut out: Vec<Option<Episode>> = (0..n).map(|_| None).collect();
    let mut rets = vec![0.0f64; n];
    while out.iter().any(Option::is_none) {
        let live: Vec<usize> = (0..n).filter(|i| out[*i].is_none()).collect();
        let raw: Vec<f32> = live.iter().flat_map(|&i| envs[i].obs().to_vec()).collect();
        let mu = policy.mean(params, &norm.apply_vec(&raw), live.len());
        for (j, &i) in live.iter().enumerate() {
            let act = &mu[j * a..(j + 1) * a];
            let pre = rec.as_deref().and_then(|r| r.capture(i, envs[i].as_ref()));
            let o = envs[i].step(act).expect("policy means are finite");
            if let Some((_, acts)) = watch.as_mut().filter(|(g, _)| *g == i) {
                acts.extend_from_slice(act);
            }
            if let Some(r) = rec.as_deref_mut() {
                r.step(i, pre, act, &o);
            }
            rets[i] += o.reward as f64;
            if o.done() {
                let len = envs[i].t();
                let m = envs[i].task_metric() as f64;
                let metric = match kind {
                    EnvKind::Pr2 | EnvKind::Reach => m,
                    EnvKind::Centipede | EnvKind::Locomotion => {
                        (m - start_metric[i]) / (len as f64 * envs[i].dt() as f64)
                    }
                };
                out[i] = Some(Episode {
                    ret: rets[i],
                    len,
                    metric,
                });
            }
        }
        if let Some(r) = rec.as_deref_mut() {
            r.tick();
        }
    }
    out.into_iter().map(|e| e.expect("finished")).collect()
}

fn mean_std(xs: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let n = xs.clone().count() as f64;
    let m = xs.clone().sum::<f64>() / n;
    let v = xs.map(|x| (x - m).powi(2)).sum::<f64>() / n;
    (m, v.sqrt())
}

fn report(kind: EnvKind, eps: &[Episode], (path, seed): (&Path, u64), as_json: bool) {
    let (mr, sr) = mean_std(eps.iter().map(|e| e.ret));
    let (ml, _) = mean_std(eps.iter().map(|e| e.len as f64));
    let (mm, _) = mean_std(eps.iter().map(|e| e.metric));
    let success = eps.iter().filter(|e| e.metric < SUCCESS_M).count() as f64 / eps.len() as f64;
    let pr2 = matches!(kind, EnvKind::Pr2 | EnvKind::Reach);
    let j = EvalSummary {
        checkpoint: path.to_path_buf(),
        episodes: eps.len(),
        seed: Some(seed),
        mean_return: mr,
        std_return: sr,
        mean_length: ml,
        mean_final_distance: pr2.then_some(mm),
        success_rate: pr2.then_some(success),
        mean_forward_speed: (!pr2).then_some(mm),
    };
    if as_json {
        match serde_json::to_string(&j) {
            Ok(line) => println!("{line}"),
            Err(e) => eprintln!("error: eval summary: {e}"),
        }
        return;
    }
    println!(
        "{} episodes: return {mr:.3} ± {sr:.3}, length {ml:.1}",
        eps.len()
    );
    match kind {
        EnvKind::Pr2 | EnvKind::Reach => {
            println!("mean final distance {mm:.4} m, success rate (< {SUCCESS_M} m) {success:.2}")
        }
        EnvKind::Centipede | EnvKind::Locomotion => {
            println!("mean forward speed {mm:.3} m/s")
        }
    }
}
