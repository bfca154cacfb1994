//! `bench sim`: µs per 0.01 s physics substep and env steps/s on one thread.

use super::median;
use ganglion_common::env::{Env, EnvKind};
use ganglion_common::rng::Rng;
use serde_json::json;
use std::time::Instant;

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
