//! ganglion-common: everything the ganglion actor and learner processes share.
//!
//! - [`robot`]: MJCF robots, their rapier multibody and their joint graph;
//! - [`env`]: the [`env::Env`] trait and the PR2 reach and Centipede tasks;
//! - [`nn`]: flat parameters, layers with hand-written backward passes on faer, Adam;
//! - [`policy`]: the mlp, nervenet and individual policies with their value net;
//! - [`episode`]: each env's place in its episode, for metrics and exact resume;
//! - [`knob`]: the valid range of every numeric setting, and the error a bad value gives;
//! - [`metrics`]: what `train` reports: `metrics.csv` rows and the `--json` summary;
//! - [`record`]: MCAP recordings of every episode, and reading them back;
//! - [`rollout`]: collection into flat rollout buffers;
//! - [`run`]: the run folder's files every process of a run reads;
//! - [`trained`]: a trained policy read back from its checkpoint, ready to act;
//! - [`signals`]: Ctrl-C as a polled flag, and dying with the parent;
//! - [`wire`]: the iceoryx2 services, headers and checks between learner and actors;
//! - [`rng`]: the deterministic random streams every seed goes through.

pub mod checkpoint;
pub mod env;
pub mod episode;
pub mod knob;
pub mod metrics;
pub mod nn;
pub mod norm;
pub mod policy;
pub mod record;
pub mod rng;
pub mod robot;
pub mod rollout;
pub mod run;
pub mod signals;
pub mod trained;
pub mod wire;

/// The everyday types.
pub mod prelude {
    pub use crate::env::{Env, EnvError, EnvKind, EnvSpec, ObsSet, StepOutcome};
    pub use crate::robot::{JointGraph, NodeId, NodeType, Robot};
}

/// The ganglion version, recorded in run folders and files.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
/// The git revision this binary was built from (`<hash>`, `<hash>-dirty` or `unknown`).
pub const REVISION: &str = env!("GANGLION_REVISION");
