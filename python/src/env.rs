//! `ganglion._native.Env`: one env, stepped from Python. `reset(seed)` is Rust's
//! `Env::reset(seed)`, so a seed gives the same episode in both languages.

use crate::errors::{env_error, value_error};
use crate::graph::graph_dict;
use ganglion_common::env::{Env as RustEnv, EnvKind, EnvSpec, ObsSet, RobotFile, robot_file};
use ganglion_common::robot::Pose3;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1};
use pyo3::exceptions::PyFileNotFoundError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::Path;
use std::str::FromStr;
use std::sync::{Mutex, MutexGuard};

/// The env names this build offers: the built-in tasks, then the generic ones that take a
/// `robot`.
#[pyfunction]
pub fn env_names() -> Vec<&'static str> {
    EnvKind::ALL.iter().map(|k| k.name()).collect()
}

/// The robots shipped in the package for the generic tasks, by name (`ant`, `hopper`,
/// `centipede4`, …).
#[pyfunction]
pub fn robot_names() -> Vec<String> {
    robot_file::shipped()
        .iter()
        .map(|f| stem(&f.path))
        .collect()
}

fn stem(path: &str) -> String {
    let name = path.rsplit('/').next().unwrap_or(path);
    name.trim_end_matches(".xml").to_string()
}

/// How `make(robot=)` names the robot file labelled `path`: a shipped robot's name, else the
/// path.
pub fn robot_arg(path: &str) -> String {
    let shipped = robot_file::shipped().iter().any(|f| f.path == path);
    if shipped {
        stem(path)
    } else {
        path.to_string()
    }
}

/// `robot` as a shipped robot's name, else as an MJCF file's path.
fn robot(name_or_path: &str) -> PyResult<&'static RobotFile> {
    if let Some(f) = robot_file::shipped()
        .into_iter()
        .find(|f| stem(&f.path) == name_or_path)
    {
        return Ok(f);
    }
    let path = Path::new(name_or_path);
    if !path.exists() {
        return Err(PyFileNotFoundError::new_err(format!(
            "{name_or_path}: no such robot file, and not a shipped robot ({})",
            robot_names().join(", ")
        )));
    }
    robot_file::load(path).map_err(|e| value_error(e.to_string()))
}

/// The observation sets `env` offers, its default first.
#[pyfunction]
pub fn obs_sets(env: &str) -> PyResult<Vec<&'static str>> {
    let kind = EnvKind::from_str(env).map_err(value_error)?;
    Ok(kind.obs_sets().iter().map(|o| o.name()).collect())
}

/// The task `env` with observation set `obs` (its default when `None`) on `robot` (the
/// generic tasks only; their default robot when `None`).
pub fn spec(env: &str, obs: Option<&str>, robot_name: Option<&str>) -> PyResult<EnvSpec> {
    let kind = EnvKind::from_str(env).map_err(value_error)?;
    let obs = obs.map(ObsSet::from_str).transpose().map_err(value_error)?;
    let file = robot_name.map(robot).transpose()?;
    EnvSpec::with_robot(kind, obs, file).map_err(value_error)
}

/// The bits of `action` as a slice, refused unless it has `n` values.
pub fn action_slice<'a>(action: &'a PyReadonlyArray1<'_, f32>, n: usize) -> PyResult<&'a [f32]> {
    let a = action
        .as_slice()
        .map_err(|_| value_error("action must be a contiguous float32 array"))?;
    if a.len() != n {
        return Err(value_error(format!(
            "action has {} values, expected {n}",
            a.len()
        )));
    }
    Ok(a)
}

/// Poses as an (n, 7) array: position x, y, z, then the quaternion x, y, z, w.
pub fn poses_array<'py>(py: Python<'py>, poses: &[Pose3]) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let flat: Vec<f32> = poses
        .iter()
        .flat_map(|p| p.pos.iter().chain(p.rot.iter()).copied())
        .collect();
    PyArray1::from_vec(py, flat).reshape([poses.len(), 7])
}

/// What one `step` returns: (obs, reward, terminated, truncated, diverged).
type Stepped<'py> = (Bound<'py, PyArray1<f32>>, f32, bool, bool, bool);

#[pyclass(module = "ganglion._native")]
pub struct Env {
    /// Behind a mutex only so the class is `Sync`: `&mut self` methods reach it with
    /// `get_mut`, without locking.
    env: Mutex<Box<dyn RustEnv>>,
    spec: EnvSpec,
    started: bool,
}

impl Env {
    fn env(&self) -> MutexGuard<'_, Box<dyn RustEnv>> {
        self.env.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn env_mut(&mut self) -> &mut Box<dyn RustEnv> {
        self.env.get_mut().unwrap_or_else(|p| p.into_inner())
    }
}

#[pymethods]
impl Env {
    #[new]
    #[pyo3(signature = (env, obs=None, robot=None))]
    fn new(env: &str, obs: Option<&str>, robot: Option<&str>) -> PyResult<Self> {
        let spec = spec(env, obs, robot)?;
        Ok(Env {
            env: Mutex::new(spec.make()),
            spec,
            started: false,
        })
    }

    /// Starts the episode of `seed`; returns its first observation.
    fn reset<'py>(&mut self, py: Python<'py>, seed: u64) -> Bound<'py, PyArray1<f32>> {
        self.started = true;
        let env = self.env_mut();
        py.detach(|| env.reset(seed));
        PyArray1::from_slice(py, env.obs())
    }

    /// One env step: (obs, reward, terminated, truncated, diverged). A refused action
    /// (wrong length, not finite) raises `ValueError` and leaves the state as it was.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<Stepped<'py>> {
        if !self.started {
            return Err(crate::errors::EpisodeOverError::new_err(
                "step() before reset(); call reset(seed) first",
            ));
        }
        let env = self.env_mut();
        let a = action_slice(&action, env.action_dim())?;
        let out = py.detach(|| env.step(a)).map_err(env_error)?;
        Ok((
            PyArray1::from_slice(py, env.obs()),
            out.reward,
            out.terminated,
            out.truncated,
            out.diverged,
        ))
    }

    #[getter]
    fn name(&self) -> &'static str {
        self.env().kind().name()
    }
    /// The robot file of a generic task (None for pr2 and centipede).
    #[getter]
    fn robot(&self) -> Option<String> {
        self.spec.robot_file().map(|f| f.path.clone())
    }
    #[getter]
    fn obs_set(&self) -> &'static str {
        self.env().obs_set().name()
    }
    /// One paragraph on what each node observes.
    #[getter]
    fn obs_description(&self) -> &'static str {
        self.env().obs_set().describe(self.env().kind())
    }
    #[getter]
    fn obs_dim(&self) -> usize {
        self.env().layout().dim
    }
    #[getter]
    fn action_dim(&self) -> usize {
        self.env().action_dim()
    }
    #[getter]
    fn action_low<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, self.env().action_low())
    }
    #[getter]
    fn action_high<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, self.env().action_high())
    }
    /// The time limit, in env steps.
    #[getter]
    fn max_steps(&self) -> usize {
        self.env().max_steps()
    }
    /// Simulated seconds per env step.
    #[getter]
    fn dt(&self) -> f32 {
        self.env().dt()
    }
    /// Steps taken in this episode.
    #[getter]
    fn t(&self) -> usize {
        self.env().t()
    }
    /// pr2: the end-to-target distance (m); centipede: the front torso's x (m).
    #[getter]
    fn task_metric(&self) -> f32 {
        self.env().task_metric()
    }
    /// The pr2 target point, or None.
    #[getter]
    fn target(&self) -> Option<[f32; 3]> {
        self.env().target()
    }
    /// The current observation (a copy).
    #[getter]
    fn obs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, self.env().obs())
    }
    #[getter]
    fn link_names(&self) -> Vec<String> {
        self.env().link_names()
    }
    /// Every rigid link's world pose as an (n, 7) array (x, y, z, qx, qy, qz, qw).
    fn link_poses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let mut poses = Vec::new();
        self.env().link_poses(&mut poses);
        poses_array(py, &poses)
    }
    /// The MJCF text of the robot (what MuJoCo's renderer loads).
    #[getter]
    fn mjcf(&self) -> String {
        match self.spec.robot_file() {
            Some(f) => f.text.clone(),
            None if self.spec.kind == EnvKind::Pr2 => ganglion_common::robot::PR2_XML.into(),
            None => ganglion_common::robot::CENTIPEDE_XML.into(),
        }
    }

    /// The state as MuJoCo's (qpos, qvel), float64: a free root's position and quaternion
    /// (w, x, y, z), its linear velocity in the world and angular velocity in the body frame,
    /// then every hinge and slide in file order.
    fn mujoco_state<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>) {
        let (qpos, qvel) = self.env().mujoco_state();
        (PyArray1::from_vec(py, qpos), PyArray1::from_vec(py, qvel))
    }

    /// Puts the robot in MuJoCo's state (qpos, qvel), as Gymnasium's `MujocoEnv.set_state`;
    /// the episode goes on from there. `ValueError` for a wrong length or a non-finite value.
    fn set_state(
        &mut self,
        qpos: PyReadonlyArray1<'_, f64>,
        qvel: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<()> {
        let contiguous = |a: &PyReadonlyArray1<'_, f64>, what: &str| {
            a.as_slice()
                .map(<[f64]>::to_vec)
                .map_err(|_| value_error(format!("{what} must be a contiguous float64 array")))
        };
        let (qpos, qvel) = (contiguous(&qpos, "qpos")?, contiguous(&qvel, "qvel")?);
        self.env_mut()
            .set_mujoco_state(&qpos, &qvel)
            .map_err(env_error)?;
        self.started = true;
        Ok(())
    }

    /// The last step's reward terms by Gymnasium's names (`reward_forward`, `reward_ctrl`,
    /// …; costs negative); empty for tasks that do not split their reward.
    #[getter]
    fn reward_terms(&self) -> Vec<(&'static str, f32)> {
        self.env().reward_terms()
    }

    /// The joint graph: nodes (name, type, actuator, joint, parent, observation slice and
    /// fields), edges as (parent, child), and the node types.
    #[getter]
    fn graph<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        graph_dict(py, self.env().as_ref())
    }
}
