//! ganglion-common: the core every ganglion process and the Python package share: tasks,
//! policies and the files of a run. It knows no transport and no recording format, so the
//! Python extension and the offline tools link only this and what it re-exports.
//!
//! - [`robot`] (the `ganglion-robot` crate): MJCF robots, their rapier multibody and graph;
//! - [`nn`] (`ganglion-nn`): flat parameters, layers with hand-written backward passes, Adam;
//! - [`rng`] (`ganglion-rng`): the deterministic random streams every seed goes through;
//! - [`env`]: the [`env::Env`] trait, the tasks and their observation sets;
//! - [`policy`]: the mlp, nervenet and individual policies with their value net;
//! - [`norm`]: running observation statistics and the frozen normaliser;
//! - [`checkpoint`]: safetensors checkpoints of the learner's whole state;
//! - [`trained`]: a trained policy read back from its checkpoint, ready to act;
//! - [`run`]: a run's `config.toml` (`[run]`, `[task]`, `[ppo]`), its folder and lock;
//! - [`names`]: [`named_enum!`], the one way a word in a flag or file becomes an enum;
//! - [`knob`]: the valid range of every numeric setting, and the error a bad value gives;
//! - [`metrics`]: what `train` and `eval` report: `metrics.csv` rows and JSON summaries;
//! - [`cpu`]: CPU time of a process tree and of the machine, for timed runs;
//! - [`bins`]: where the actor binary is;
//! - [`signals`]: Ctrl-C as a polled flag, and dying with the parent.
//!
//! Recordings are `ganglion-record`, rollout collection `ganglion-rollout`, and the iceoryx2
//! services and the Zenoh link `ganglion-wire`.

pub use ganglion_nn as nn;
pub use ganglion_rng as rng;
pub use ganglion_robot as robot;

pub mod bins;
pub mod checkpoint;
pub mod cpu;
pub mod env;
pub mod knob;
pub mod metrics;
pub mod names;
pub mod norm;
pub mod policy;
pub mod run;
pub mod signals;
pub mod trained;

/// The everyday types.
pub mod prelude {
    pub use crate::env::{Env, EnvError, EnvKind, EnvSpec, ObsSet, StepOutcome};
    pub use crate::robot::{JointGraph, NodeId, NodeType, Robot};
}

/// The ganglion version, recorded in run folders and files.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
/// The git revision this binary was built from (`<hash>`, `<hash>-dirty` or `unknown`).
pub const REVISION: &str = env!("GANGLION_REVISION");
