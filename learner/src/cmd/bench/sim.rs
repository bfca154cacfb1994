//! `bench sim`: µs per physics substep (one model timestep: 0.01 s for pr2, centipede, ant and
//! half_cheetah, 0.002 s for hopper and walker2d) and per 0.01 s of simulated time, for the
//! whole env step and for the physics alone, on pr2, centipede and locomotion on every other
//! shipped robot.
//!
//! Two figures per robot, each over `repeats` repeats that last at least `seconds` each (one
//! thread), so a repeat is long enough for the scheduler's noise to average out:
//! - the env step (`us_per_substep`, median; `us_per_substep_min`): random actions through
//!   [`Env::step`] with observations, rewards and resets, ÷ the frame skip;
//! - the physics alone (`physics_us_per_substep`, minimum; `physics_us_per_substep_median`):
//!   [`Sim::step`] from the initial state for `substeps` substeps per rollout with uniform random
//!   controls held for 5 substeps, timed as the speed check times MuJoCo's `mujoco.rollout`
//!   (`shared/checks/lib/mujoco_step.py`: the same control schedule, the minimum over repeats).

use super::median;
use ganglion_common::env::{Env, EnvKind, EnvSpec, robot_file};
use ganglion_common::rng::Rng;
use ganglion_common::robot::{Sim, SimInit};
use serde_json::json;
use std::time::Instant;

/// Substeps a random control is held for in the physics rollout (as the MuJoCo check).
const CONTROL_HOLD: usize = 5;

/// What `bench sim` measures and for how long; the command line keeps each number in its
/// range (`knob::cmd`).
#[derive(Clone, Copy, Debug)]
pub struct SimBench {
    /// Env steps per repeat, at least.
    pub steps: usize,
    /// Repeats per figure.
    pub repeats: usize,
    /// Seconds per repeat, at least (default 1).
    pub seconds: f64,
    /// Physics substeps per rollout from the initial state (default 20 000).
    pub substeps: usize,
}

/// One timed repeat of the env: at least `steps` env steps and `seconds` seconds with uniform
/// random actions, resetting as episodes end. Returns (seconds, env steps).
fn time_env(env: &mut dyn Env, bench: &SimBench, seed: u64) -> (f64, usize) {
    let mut rng = Rng::new(seed);
    let (low, high) = (env.action_low().to_vec(), env.action_high().to_vec());
    let mut action = vec![0.0f32; low.len()];
    env.reset(seed);
    let start = Instant::now();
    let mut steps = 0;
    while steps < bench.steps || start.elapsed().as_secs_f64() < bench.seconds {
        for (j, a) in action.iter_mut().enumerate() {
            *a = rng.uniform(low[j] as f64, high[j] as f64) as f32;
        }
        let out = env.step(&action).expect("bench actions are valid");
        steps += 1;
        if out.done() {
            env.reset(seed.wrapping_add(steps as u64));
        }
    }
    (start.elapsed().as_secs_f64(), steps)
}

/// One timed repeat of the physics alone: rollouts of `substeps` substeps, each from the
/// initial state with the same controls, until `seconds` have been timed (at least one).
/// Building the world is not timed, as MuJoCo's rollout starts from a given state. Returns
/// (seconds, substeps), or an error if a rollout diverged.
fn time_physics(env: &dyn Env, bench: &SimBench) -> anyhow::Result<(f64, usize)> {
    let robot = env.robot();
    let (low, high) = (env.action_low(), env.action_high());
    let mut rng = Rng::new(0);
    let n_controls = bench.substeps.div_ceil(CONTROL_HOLD);
    let controls: Vec<Vec<f32>> = (0..n_controls)
        .map(|_| {
            low.iter()
                .zip(high)
                .map(|(&lo, &hi)| rng.uniform(lo as f64, hi as f64) as f32)
                .collect()
        })
        .collect();
    let torques: Vec<Vec<f32>> = controls
        .iter()
        .map(|ctrl| {
            let mut tau = vec![0.0; robot.hinges.len()];
            robot.motor_torques(ctrl, &mut tau);
            tau
        })
        .collect();
    let (mut seconds, mut substeps) = (0.0, 0);
    while substeps == 0 || seconds < bench.seconds {
        let mut sim = Sim::new(robot, env.sim_settings(), &SimInit::default());
        let start = Instant::now();
        for i in 0..bench.substeps {
            if i % CONTROL_HOLD == 0 {
                sim.set_torques(&torques[i / CONTROL_HOLD]);
            }
            sim.step();
        }
        seconds += start.elapsed().as_secs_f64();
        substeps += bench.substeps;
        anyhow::ensure!(
            sim.is_finite(),
            "{}: the physics rollout diverged within {} substeps",
            env.kind(),
            bench.substeps
        );
    }
    Ok((seconds, substeps))
}

/// µs per substep of each repeat, given (seconds, substeps) per repeat.
fn us_per_substep(times: &[(f64, usize)]) -> Vec<f64> {
    times.iter().map(|&(t, n)| t * 1e6 / n as f64).collect()
}

fn min(xs: &[f64]) -> f64 {
    xs.iter().copied().fold(f64::INFINITY, f64::min)
}

/// What `bench sim` runs: the built-in tasks, then locomotion on every other shipped robot.
fn benched() -> Vec<(String, EnvSpec)> {
    let mut out: Vec<(String, EnvSpec)> = EnvKind::BUILT_IN
        .iter()
        .map(|&k| (k.name().to_string(), EnvSpec::from(k)))
        .collect();
    for f in robot_file::shipped() {
        let spec = EnvSpec::with_robot(EnvKind::Locomotion, None, Some(f));
        out.push((
            f.preset.name(),
            spec.expect("the shipped robots run locomotion"),
        ));
    }
    out
}

pub fn sim(bench: SimBench, as_json: bool) -> anyhow::Result<()> {
    let repeats = bench.repeats;
    let mut out = serde_json::Map::new();
    for (kind, spec) in benched() {
        let mut env = spec.make();
        let frame_skip = env.frame_skip();
        // Model steps per 0.01 s of simulated time.
        let per_10ms = 0.01 / env.sim_settings().dt as f64;
        let env_times: Vec<(f64, usize)> = (0..repeats)
            .map(|r| {
                eprint!("\rbench sim: {kind} env repeat {}/{repeats}   ", r + 1);
                let (t, steps) = time_env(env.as_mut(), &bench, r as u64);
                (t, steps * frame_skip)
            })
            .collect();
        let mut physics_times = Vec::with_capacity(repeats);
        for r in 0..repeats {
            eprint!("\rbench sim: {kind} physics repeat {}/{repeats}", r + 1);
            physics_times.push(time_physics(env.as_ref(), &bench)?);
        }
        eprintln!();
        let env_us = us_per_substep(&env_times);
        let physics_us = us_per_substep(&physics_times);
        let us_median = median(env_us.clone());
        let us_min = min(&env_us);
        let physics_min = min(&physics_us);
        let physics_median = median(physics_us);
        let steps_per_s = 1e6 / (us_median * frame_skip as f64);
        let mean_steps = env_times
            .iter()
            .map(|&(_, n)| n / frame_skip)
            .sum::<usize>()
            / repeats;
        out.insert(
            kind.clone(),
            json!({
                "timestep": env.sim_settings().dt,
                "us_per_model_step": us_median,
                "us_per_10ms_simulated": us_median * per_10ms,
                "physics_us_per_10ms_simulated": physics_min * per_10ms,
                "us_per_substep": us_median,
                "us_per_substep_min": us_min,
                "physics_us_per_substep": physics_min,
                "physics_us_per_substep_median": physics_median,
                "steps_per_s": steps_per_s,
                "frame_skip": frame_skip,
                "steps": mean_steps,
                "repeats": repeats,
                "seconds_per_repeat": bench.seconds,
                "physics_substeps_per_rollout": bench.substeps,
            }),
        );
        if !as_json {
            println!(
                "{kind:<12} env step {us_median:8.2} µs per {} s model step (min {us_min:.2}), \
                 {:8.2} µs per 0.01 s simulated, {steps_per_s:8.0} env steps/s; physics alone \
                 {physics_min:8.2} µs (median {physics_median:.2})   ({repeats} repeats of ≥ {} s, \
                 one thread)",
                env.sim_settings().dt,
                us_median * per_10ms,
                bench.seconds
            );
        }
    }
    if as_json {
        println!("{}", serde_json::Value::Object(out));
    }
    Ok(())
}
