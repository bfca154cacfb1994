//! Rust errors as Python exceptions: bad input is `ValueError`, a missing file
//! `FileNotFoundError`, and the rest `ganglion.Error` subclasses, each with the Rust message.

use ganglion_common::checkpoint::CheckpointError as CkError;
use ganglion_common::env::EnvError;
use ganglion_common::trained::TrainedError;
use numpy::AsSliceError;
use pyo3::exceptions::{PyException, PyFileNotFoundError, PyValueError};
use pyo3::{PyErr, PyResult, create_exception};

create_exception!(
    ganglion,
    Error,
    PyException,
    "Base class of ganglion's own errors."
);
create_exception!(
    ganglion,
    CheckpointError,
    Error,
    "A checkpoint that cannot be read, or that does not match its own config."
);
create_exception!(
    ganglion,
    EpisodeOverError,
    Error,
    "step() after the episode ended; call reset() first."
);

pub fn env_error(e: EnvError) -> PyErr {
    match e {
        EnvError::EpisodeOver => EpisodeOverError::new_err(e.to_string()),
        EnvError::ActionLength { .. }
        | EnvError::ActionNotFinite { .. }
        | EnvError::StateLength { .. }
        | EnvError::StateNotFinite { .. }
        | EnvError::ZeroQuaternion => PyValueError::new_err(e.to_string()),
    }
}

pub fn trained_error(e: TrainedError) -> PyErr {
    match &e {
        TrainedError::Checkpoint(CkError::Io { err, .. })
            if err.kind() == std::io::ErrorKind::NotFound =>
        {
            PyFileNotFoundError::new_err(e.to_string())
        }
        _ => CheckpointError::new_err(e.to_string()),
    }
}

pub fn value_error(message: impl Into<String>) -> PyErr {
    PyValueError::new_err(message.into())
}

/// An array's values (`cols` per row) when it is contiguous and every value is finite; else a
/// `ValueError` naming `what` and the first bad entry as `what[row, col]`.
pub fn finite_rows<'a>(
    values: Result<&'a [f32], AsSliceError>,
    cols: usize,
    what: &str,
) -> PyResult<&'a [f32]> {
    let v =
        values.map_err(|_| value_error(format!("{what} must be a contiguous float32 array")))?;
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(v),
        Some(i) => Err(value_error(format!(
            "{what}[{}, {}] is {}, not a finite number",
            i / cols.max(1),
            i % cols.max(1),
            v[i]
        ))),
    }
}
