//! ganglion-common: everything the ganglion actor and learner processes share.
//!
//! - [`robot`]: MJCF robots, their rapier multibody and their joint graph;
//! - [`env`]: the [`env::Env`] trait and the PR2 reach and Centipede tasks;
//! - [`rng`]: the deterministic random streams every seed goes through.

pub mod env;
pub mod rng;
pub mod robot;

/// The everyday types.
pub mod prelude {
    pub use crate::env::{Env, EnvError, EnvKind, StepOutcome};
    pub use crate::robot::{JointGraph, NodeId, NodeType, Robot};
}

/// The ganglion version, recorded in run folders and files.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
