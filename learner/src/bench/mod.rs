//! `bench`: the speed figures the issues quote, as medians over repeats from one run.

use crate::config::PpoConfig;
use crate::ppo::LearnerState;
use ganglion_common::env::{Env, EnvKind};
use ganglion_common::nn::{gemm, matmul_flops};
use ganglion_common::policy::{HeadKind, Policy, PolicyKind, PolicySpec};
use ganglion_common::rng::Rng;
use ganglion_common::rollout::EnvGroup;
use serde_json::json;
use std::time::Instant;

mod ipc;
mod train;

pub use ipc::ipc;
pub use train::train;

/// One timed repeat: `steps` env steps with uniform random actions, resetting as episodes end.
/// Returns the seconds taken. Observations, rewards and resets are included in the time.
fn time_env(env: &mut dyn Env, steps: usize, seed: u64) -> f64 {
    let mut rng = Rng::new(seed);
    let (low, high) = (env.action_low().to_vec(), env.action_high().to_vec());
    let mut action = vec![0.0f32; low.len()];
    env.reset(seed);
    let start = Instant::now();
    for i in 0..steps {
        for (j, a) in action.iter_mut().enumerate() {
            *a = rng.uniform(low[j] as f64, high[j] as f64) as f32;
        }
        let out = env.step(&action).expect("bench actions are valid");
        if out.done() {
            env.reset(seed.wrapping_add(i as u64 + 1));
        }
    }
    start.elapsed().as_secs_f64()
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

pub fn sim(steps: usize, repeats: usize, as_json: bool) -> anyhow::Result<()> {
    anyhow::ensure!(steps > 0, "--steps must be at least 1");
    anyhow::ensure!(repeats > 0, "--repeats must be at least 1");
    let mut out = serde_json::Map::new();
    for kind in EnvKind::ALL {
        let mut env = kind.make();
        let substeps = (steps * env.frame_skip()) as f64;
        let times: Vec<f64> = (0..repeats)
            .map(|r| {
                eprint!("\rbench sim: {kind} repeat {}/{repeats}   ", r + 1);
                time_env(env.as_mut(), steps, r as u64)
            })
            .collect();
        let t = median(times);
        let us_per_substep = t * 1e6 / substeps;
        let steps_per_s = steps as f64 / t;
        out.insert(
            kind.name().into(),
            json!({
                "us_per_substep": us_per_substep,
                "steps_per_s": steps_per_s,
                "frame_skip": env.frame_skip(),
                "steps": steps,
                "repeats": repeats,
            }),
        );
        eprintln!();
        if !as_json {
            println!(
                "{kind:<10} {us_per_substep:8.2} µs per 0.01 s substep   {steps_per_s:9.0} env steps/s   (median of {repeats} × {steps} steps, one thread)"
            );
        }
    }
    if as_json {
        println!("{}", serde_json::Value::Object(out));
    }
    Ok(())
}

/// GFLOP/s of one large f32 matmul on faer (one thread), the best of three.
fn faer_peak_gflops() -> f64 {
    let n = 1024;
    let a: Vec<f32> = (0..n * n).map(|i| (i % 7) as f32 * 0.1).collect();
    let mut c = vec![0.0f32; n * n];
    let best = (0..3)
        .map(|_| {
            let t = Instant::now();
            gemm(&mut c, &a, &a, n, n, n, false);
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min);
    2.0 * (n * n * n) as f64 / best / 1e9
}

/// Inference µs per call on 8 envs, and seconds and GFLOP/s of one PPO update of 2048 samples.
pub fn policy(as_json: bool) -> anyhow::Result<()> {
    let kind = EnvKind::Pr2;
    let cfg = PpoConfig::default();
    let n_envs = 8;
    let peak = faer_peak_gflops();
    let mut rows = Vec::new();
    for pk in [
        PolicyKind::Mlp,
        PolicyKind::NerveNet,
        PolicyKind::Individual,
    ] {
        for k in [64, 4] {
            eprint!("\rbench policy: {pk} k={k}        ");
            let env = kind.make();
            let spec = PolicySpec {
                kind: pk,
                k,
                head: HeadKind::Linear,
            };
            let pol = Policy::new(spec, env.graph(), env.layout(), env.action_dim())
                .map_err(anyhow::Error::msg)?;
            let mut state = LearnerState::new(&pol, env.layout(), &cfg, n_envs, 1);
            let norm = state.obs_stats.normaliser(cfg.obs_clip as f32);
            let mut group = EnvGroup::new(kind, 1, 0, n_envs);
            let rollout = group.collect(&pol, &state.params, &norm, 1, cfg.steps_per_env(n_envs));
            let obs = norm.apply_vec(&rollout.obs()[..n_envs * pol.obs_dim]);
            let mut rngs: Vec<Rng> = (0..n_envs as u64).map(Rng::new).collect();
            let calls = 500;
            let t = Instant::now();
            for _ in 0..calls {
                std::hint::black_box(pol.sample(&state.params, &obs, n_envs, &mut rngs));
            }
            let infer_us = t.elapsed().as_secs_f64() * 1e6 / calls as f64;
            let flops0 = matmul_flops();
            let t = Instant::now();
            crate::ppo::update(&pol, &cfg, &mut state, &rollout, &norm, cfg.lr);
            let update_s = t.elapsed().as_secs_f64();
            let gflops = (matmul_flops() - flops0) as f64 / update_s / 1e9;
            rows.push(json!({
                "policy": pk.name(), "k": k, "params": pol.counts().policy_total,
                "infer_us_8_envs": infer_us, "infer_us_per_env": infer_us / n_envs as f64,
                "update_s_2048": update_s, "update_gflops": gflops,
            }));
        }
    }
    eprintln!();
    let nervenet64 = rows
        .iter()
        .find(|r| r["policy"] == "nervenet" && r["k"] == 64)
        .and_then(|r| r["update_gflops"].as_f64())
        .unwrap_or(f64::NAN);
    let out = json!({"env": kind.name(), "faer_peak_gflops": peak, "nervenet_k64_fraction_of_peak": nervenet64 / peak, "policies": rows});
    if as_json {
        println!("{out}");
    } else {
        println!("faer f32 matmul 1024³: {peak:.1} GFLOP/s (one thread)");
        println!(
            "{:<11} {:>3} {:>8} {:>14} {:>12} {:>10}",
            "policy", "k", "params", "infer µs/8env", "update s", "GFLOP/s"
        );
        for r in out["policies"].as_array().into_iter().flatten() {
            println!(
                "{:<11} {:>3} {:>8} {:>14.1} {:>12.3} {:>10.2}",
                r["policy"].as_str().unwrap_or(""),
                r["k"],
                r["params"],
                r["infer_us_8_envs"].as_f64().unwrap_or(f64::NAN),
                r["update_s_2048"].as_f64().unwrap_or(f64::NAN),
                r["update_gflops"].as_f64().unwrap_or(f64::NAN)
            );
        }
        println!(
            "nervenet k=64 update: {:.0} % of the faer peak",
            100.0 * nervenet64 / peak
        );
    }
    Ok(())
}
