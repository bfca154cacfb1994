//! `ganglion._native.VecEnv`: n envs stepped together in Rust, with the GIL released, in
//! parallel threads when asked. Done envs reset themselves (SB3's auto-reset): env i's first
//! episode after `reset` uses the seed given for it, and its j-th later episode the seed
//! `derive_seed(seed_i, [AUTO_RESET, j])`, so a run of the vector env is a pure function of its
//! seeds and actions.

use crate::env::spec;
use crate::errors::{finite_rows, value_error};
use ganglion_common::env::Env as RustEnv;
use ganglion_common::rng::derive_seed;
use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use rayon::prelude::*;
use std::sync::Mutex;
use std::time::Instant;

/// The stream key of auto-reset seeds.
const AUTO_RESET: u64 = 0x4155_544F;

struct Slot {
    /// Behind a mutex only so the class is `Sync`; reached with `get_mut`, never locked.
    env: Mutex<Box<dyn RustEnv>>,
    seed: u64,
    episodes: u64,
}

impl Slot {
    fn env(&mut self) -> &mut Box<dyn RustEnv> {
        self.env.get_mut().unwrap_or_else(|p| p.into_inner())
    }

    fn reset(&mut self, seed: u64) {
        self.seed = seed;
        self.episodes = 0;
        self.env().reset(seed);
    }

    /// Steps with `action` (already checked); on a finished episode writes the final
    /// observation to `final_obs` and starts the next episode.
    fn step(&mut self, action: &[f32], final_obs: &mut [f32]) -> Stepped {
        let (seed, episodes) = (self.seed, self.episodes + 1);
        let env = self.env();
        let out = env
            .step(action)
            .expect("actions are checked before any env steps");
        let s = Stepped {
            reward: out.reward,
            terminated: out.terminated,
            truncated: out.truncated,
            diverged: out.diverged,
            metric: env.task_metric(),
            len: env.t() as u32,
        };
        if out.done() {
            final_obs.copy_from_slice(env.obs());
            env.reset(auto_reset_seed(seed, episodes));
            self.episodes = episodes;
        }
        s
    }
}

/// The seed of env i's `episode`-th episode after a reset to `first_seed` (`episode` 0 is
/// `first_seed` itself): what `VecEnv` auto-resets with.
#[pyfunction]
pub fn auto_reset_seed(first_seed: u64, episode: u64) -> u64 {
    match episode {
        0 => first_seed,
        j => derive_seed(first_seed, &[AUTO_RESET, j]),
    }
}

#[derive(Clone, Copy, Default)]
struct Stepped {
    reward: f32,
    terminated: bool,
    truncated: bool,
    diverged: bool,
    metric: f32,
    len: u32,
}

/// What one `step` returns to Python.
type StepArrays<'py> = (
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<u32>>,
);

#[pyclass(module = "ganglion._native")]
pub struct VecEnv {
    slots: Vec<Slot>,
    pool: Option<rayon::ThreadPool>,
    obs_dim: usize,
    n_act: usize,
    started: bool,
}

#[pymethods]
impl VecEnv {
    #[new]
    #[pyo3(signature = (env, n_envs, obs=None, threads=1, robot=None))]
    fn new(
        env: &str,
        n_envs: usize,
        obs: Option<&str>,
        threads: usize,
        robot: Option<&str>,
    ) -> PyResult<Self> {
        if !(1..=4096).contains(&n_envs) {
            return Err(value_error(format!(
                "n_envs = {n_envs} is out of range [1, 4096]"
            )));
        }
        if !(1..=256).contains(&threads) {
            return Err(value_error(format!(
                "threads = {threads} is out of range [1, 256]"
            )));
        }
        let spec = spec(env, obs, robot)?;
        let mut slots: Vec<Slot> = (0..n_envs)
            .map(|_| Slot {
                env: Mutex::new(spec.make()),
                seed: 0,
                episodes: 0,
            })
            .collect();
        let pool = match threads {
            1 => None,
            t => Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(t)
                    .build()
                    .map_err(|e| value_error(format!("cannot start {t} threads: {e}")))?,
            ),
        };
        Ok(VecEnv {
            obs_dim: slots[0].env().layout().dim,
            n_act: slots[0].env().action_dim(),
            slots,
            pool,
            started: false,
        })
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.slots.len()
    }

    /// Episodes each env has finished since the last `reset`.
    #[getter]
    fn episodes(&self) -> Vec<u64> {
        self.slots.iter().map(|s| s.episodes).collect()
    }

    /// Resets env i to the episode of `seeds[i]`; returns the (n, obs_dim) observations.
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Vec<u64>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        if seeds.len() != self.slots.len() {
            return Err(value_error(format!(
                "{} seeds for {} envs",
                seeds.len(),
                self.slots.len()
            )));
        }
        let (slots, pool) = (&mut self.slots, &self.pool);
        py.detach(|| match pool {
            Some(p) => p.install(|| {
                slots
                    .par_iter_mut()
                    .zip(seeds.par_iter())
                    .for_each(|(s, &seed)| s.reset(seed))
            }),
            None => slots
                .iter_mut()
                .zip(&seeds)
                .for_each(|(s, &seed)| s.reset(seed)),
        });
        self.started = true;
        self.observations(py)
    }

    /// Steps every env with its row of `actions` (n, action_dim): (obs, rewards, terminated,
    /// truncated, diverged, final_obs, metric, length). Rows of done envs hold the reset
    /// observation in `obs` and the last one in `final_obs`; `metric` and `length` are the
    /// task measure and episode length after the step, before any reset. A wrong shape or a
    /// non-finite action raises `ValueError` before any env moves.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<StepArrays<'py>> {
        if !self.started {
            return Err(crate::errors::EpisodeOverError::new_err(
                "step() before reset(); call reset first",
            ));
        }
        let a = self.checked_actions(&actions)?;
        let (n, d, k) = (self.slots.len(), self.obs_dim, self.n_act);
        let mut final_obs = vec![0.0f32; n * d];
        let mut stepped = vec![Stepped::default(); n];
        let (slots, pool) = (&mut self.slots, &self.pool);
        py.detach(|| match pool {
            Some(p) => p.install(|| {
                slots
                    .par_iter_mut()
                    .zip(a.par_chunks(k))
                    .zip(final_obs.par_chunks_mut(d))
                    .zip(stepped.par_iter_mut())
                    .for_each(|(((s, act), fin), out)| *out = s.step(act, fin))
            }),
            None => slots
                .iter_mut()
                .zip(a.chunks(k))
                .zip(final_obs.chunks_mut(d))
                .zip(stepped.iter_mut())
                .for_each(|(((s, act), fin), out)| *out = s.step(act, fin)),
        });
        let col = |f: fn(&Stepped) -> bool| -> Vec<bool> { stepped.iter().map(f).collect() };
        Ok((
            self.observations(py)?,
            PyArray1::from_vec(py, stepped.iter().map(|s| s.reward).collect()),
            PyArray1::from_vec(py, col(|s| s.terminated)),
            PyArray1::from_vec(py, col(|s| s.truncated)),
            PyArray1::from_vec(py, col(|s| s.diverged)),
            PyArray1::from_vec(py, final_obs).reshape([n, d])?,
            PyArray1::from_vec(py, stepped.iter().map(|s| s.metric).collect()),
            PyArray1::from_vec(py, stepped.iter().map(|s| s.len).collect()),
        ))
    }

    /// Steps `actions` (T, n, action_dim) through the envs in one Rust loop on this thread,
    /// with auto-reset, and returns the seconds it took: the Rust side of `python/bench.py`.
    fn time_rust_loop(
        &mut self,
        py: Python<'_>,
        actions: PyReadonlyArray3<'_, f32>,
    ) -> PyResult<f64> {
        let shape = actions.shape().to_vec();
        let (n, d, k) = (self.slots.len(), self.obs_dim, self.n_act);
        if shape[1] != n || shape[2] != k {
            return Err(value_error(format!(
                "actions have shape {shape:?}, expected (T, {n}, {k})"
            )));
        }
        let a = finite_rows(actions.as_slice(), k, "actions")?;
        let slots = &mut self.slots;
        Ok(py.detach(|| {
            let mut fin = vec![0.0f32; d];
            let t0 = Instant::now();
            for step in a.chunks(n * k) {
                for (s, act) in slots.iter_mut().zip(step.chunks(k)) {
                    std::hint::black_box(s.step(act, &mut fin));
                }
            }
            t0.elapsed().as_secs_f64()
        }))
    }
}

impl VecEnv {
    fn observations<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let mut obs = Vec::with_capacity(self.slots.len() * self.obs_dim);
        for s in &mut self.slots {
            obs.extend_from_slice(s.env().obs());
        }
        PyArray1::from_vec(py, obs).reshape([self.slots.len(), self.obs_dim])
    }

    fn checked_actions<'a>(&self, actions: &'a PyReadonlyArray2<'_, f32>) -> PyResult<&'a [f32]> {
        let shape = actions.shape();
        let (n, k) = (self.slots.len(), self.n_act);
        if shape != [n, k] {
            return Err(value_error(format!(
                "actions have shape {shape:?}, expected ({n}, {k})"
            )));
        }
        finite_rows(actions.as_slice(), k, "actions")
    }
}
