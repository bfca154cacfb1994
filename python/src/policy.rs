//! `ganglion._native.Policy`: a trained policy from a `train` checkpoint, acting through the
//! same Rust forward pass and frozen normaliser that `eval` uses.

use crate::errors::{finite_rows, trained_error, value_error};
use ganglion_common::rng::{Rng, derive_seed};
use ganglion_common::trained::TrainedPolicy;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

/// The stream key of sampled actions.
const SAMPLE: u64 = 0x5341_4D50;

#[pyclass(module = "ganglion._native")]
pub struct Policy {
    trained: TrainedPolicy,
    path: PathBuf,
    /// Seed of the sampling stream, and calls of `act(deterministic=False)` so far.
    seed: u64,
    calls: u64,
}

#[pymethods]
impl Policy {
    /// Reads a safetensors checkpoint written by `train`, with its normaliser. `seed` fixes
    /// the noise of `act(deterministic=False)`.
    #[staticmethod]
    #[pyo3(signature = (checkpoint, seed=0))]
    fn load(py: Python<'_>, checkpoint: PathBuf, seed: u64) -> PyResult<Self> {
        let trained = py
            .detach(|| TrainedPolicy::load(&checkpoint))
            .map_err(trained_error)?;
        Ok(Policy {
            trained,
            path: checkpoint,
            seed,
            calls: 0,
        })
    }

    /// Actions for a (B, obs_dim) batch of raw observations: the means when `deterministic`
    /// (what `eval` applies), else one Gaussian sample per row (unclipped, as in training).
    #[pyo3(signature = (obs, deterministic=true))]
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
        deterministic: bool,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let (d, k) = (self.trained.policy.obs_dim, self.trained.policy.n_act);
        let shape = obs.shape();
        if shape.len() != 2 || shape[1] != d {
            return Err(value_error(format!(
                "obs has shape {shape:?}, expected (B, {d})"
            )));
        }
        let rows = shape[0];
        let x = finite_rows(obs.as_slice(), d, "obs")?;
        let call = self.calls;
        if !deterministic {
            self.calls += 1;
        }
        let (trained, seed) = (&self.trained, self.seed);
        let a = py.detach(|| {
            if deterministic {
                trained.mean(x, rows)
            } else {
                let mut rngs: Vec<Rng> = (0..rows as u64)
                    .map(|r| Rng::new(derive_seed(seed, &[SAMPLE, call, r])))
                    .collect();
                trained.sample(x, rows, &mut rngs)
            }
        });
        PyArray1::from_vec(py, a).reshape([rows, k])
    }

    /// The run it came from and its exact parameter counts by component.
    fn describe<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let t = &self.trained;
        let c = t.policy.counts();
        let d = PyDict::new(py);
        d.set_item("checkpoint", self.path.display().to_string())?;
        d.set_item("env", t.env.kind.name())?;
        d.set_item("obs", t.env.obs.name())?;
        d.set_item("policy", &t.meta.policy)?;
        d.set_item("feature_dim", t.meta.k)?;
        d.set_item("head", &t.meta.head)?;
        d.set_item("step", t.meta.step)?;
        d.set_item("iteration", t.meta.iteration)?;
        d.set_item("obs_dim", t.policy.obs_dim)?;
        d.set_item("action_dim", t.policy.n_act)?;
        let counts = PyDict::new(py);
        for (name, n) in [
            ("total", c.total),
            ("policy_total", c.policy_total),
            ("encoder", c.encoder),
            ("propagation", c.propagation),
            ("heads", c.heads),
            ("log_std", c.log_std),
            ("value", c.value),
        ] {
            counts.set_item(name, n)?;
        }
        d.set_item("params", counts)?;
        Ok(d)
    }

    #[getter]
    fn env(&self) -> &'static str {
        self.trained.env.kind.name()
    }
    #[getter]
    fn obs_set(&self) -> &'static str {
        self.trained.env.obs.name()
    }
    /// The robot of a generic task, as `ganglion.make(..., robot=)` takes it: a shipped
    /// robot's name, else the file's path (None for pr2 and centipede).
    #[getter]
    fn robot(&self) -> Option<String> {
        self.trained
            .env
            .robot_file()
            .map(|f| crate::env::robot_arg(&f.path))
    }
    #[getter]
    fn obs_dim(&self) -> usize {
        self.trained.policy.obs_dim
    }
    #[getter]
    fn action_dim(&self) -> usize {
        self.trained.policy.n_act
    }
}
