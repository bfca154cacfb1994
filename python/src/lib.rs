//! `ganglion._native`: the Rust half of the `ganglion` Python package. Envs, the batched vector
//! env and trained policies run here; `python/pysrc/ganglion` wraps them as Gymnasium and SB3
//! classes. Every error arrives as one Python exception carrying the Rust error's line.

mod env;
mod errors;
mod graph;
mod policy;
mod vec_env;

use pyo3::prelude::*;

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("Error", py.get_type::<errors::Error>())?;
    m.add("CheckpointError", py.get_type::<errors::CheckpointError>())?;
    m.add(
        "EpisodeOverError",
        py.get_type::<errors::EpisodeOverError>(),
    )?;
    m.add_class::<env::Env>()?;
    m.add_class::<vec_env::VecEnv>()?;
    m.add_class::<policy::Policy>()?;
    m.add_function(wrap_pyfunction!(env::env_names, m)?)?;
    m.add_function(wrap_pyfunction!(env::obs_sets, m)?)?;
    m.add_function(wrap_pyfunction!(env::robot_names, m)?)?;
    m.add_function(wrap_pyfunction!(vec_env::auto_reset_seed, m)?)?;
    m.add("__version__", ganglion_common::VERSION)?;
    m.add("REVISION", ganglion_common::REVISION)?;
    Ok(())
}
