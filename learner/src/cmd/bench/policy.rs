//! `bench policy`: inference and PPO-update speed per policy, against faer's matmul peak.

use super::median;
use crate::train::ppo::LearnerState;
use ganglion_common::env::EnvKind;
use ganglion_common::nn::{gemm, matmul_flops};
use ganglion_common::policy::{HeadKind, HeadSharing, Policy, PolicyKind, PolicySpec};
use ganglion_common::rng::Rng;
use ganglion_common::run::ppo::PpoConfig;
use ganglion_rollout::EnvGroup;
use serde_json::json;
use std::time::Instant;

/// Side of the square matmuls that measure the peak.
const PEAK_N: usize = 1024;

/// Timed updates per policy, after one warm-up update; the figure is their median.
const UPDATE_REPEATS: usize = 3;

/// GFLOP/s of `threads` concurrent 1024³ f32 matmuls on faer (each on its own thread, its own
/// operands), the best of three rounds: the peak a workload on that many cores can reach.
fn faer_peak_gflops(threads: usize) -> f64 {
    let n = PEAK_N;
    let a: Vec<f32> = (0..n * n).map(|i| (i % 7) as f32 * 0.1).collect();
    let mut cs: Vec<Vec<f32>> = (0..threads).map(|_| vec![0.0f32; n * n]).collect();
    let best = (0..3)
        .map(|_| {
            let t = Instant::now();
            std::thread::scope(|s| {
                for c in cs.iter_mut() {
                    let a = &a;
                    s.spawn(move || gemm(c, a, a, n, n, n, false));
                }
            });
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min);
    2.0 * (threads * n * n * n) as f64 / best / 1e9
}

/// Inference µs per call on 8 envs, and seconds and GFLOP/s of one PPO update of 2048 samples.
pub fn policy(as_json: bool) -> anyhow::Result<()> {
    let kind = EnvKind::Pr2;
    let cfg = PpoConfig::default();
    let n_envs = 8;
    let cores = ganglion_common::cpu::cores();
    let peak = faer_peak_gflops(1);
    let peak_all = faer_peak_gflops(cores);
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
                sharing: HeadSharing::PerJoint,
            };
            let pol = Policy::for_env(spec, &*env).map_err(anyhow::Error::msg)?;
            let mut state = LearnerState::new(&pol, env.layout(), &cfg, n_envs, 1);
            let norm = cfg.normaliser(&state.obs_stats);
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
            // Warm-up: the pool threads, the allocator and the caches, as in a running train.
            crate::train::ppo::update(&pol, &cfg, &mut state, &rollout, &norm, cfg.lr);
            let flops0 = matmul_flops();
            let times: Vec<f64> = (0..UPDATE_REPEATS)
                .map(|_| {
                    let t = Instant::now();
                    crate::train::ppo::update(&pol, &cfg, &mut state, &rollout, &norm, cfg.lr);
                    t.elapsed().as_secs_f64()
                })
                .collect();
            let flops_per_update = (matmul_flops() - flops0) as f64 / UPDATE_REPEATS as f64;
            let update_s = median(times);
            let gflops = flops_per_update / update_s / 1e9;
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
    let out = json!({
        "env": kind.name(), "faer_peak_gflops": peak, "faer_peak_gflops_all_cores": peak_all,
        "nervenet_k64_fraction_of_peak": nervenet64 / peak_all, "policies": rows,
    });
    if as_json {
        println!("{out}");
    } else {
        print_table(&out, peak, peak_all, cores, nervenet64);
    }
    Ok(())
}

fn print_table(out: &serde_json::Value, peak: f64, peak_all: f64, cores: usize, nervenet64: f64) {
    println!("faer f32 matmul {PEAK_N}³: {peak:.1} GFLOP/s on one core, {peak_all:.1} on {cores}");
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
        "nervenet k=64 update: {:.0} % of the faer peak on all {cores} cores",
        100.0 * nervenet64 / peak_all
    );
}
