//! Environments: the [`Env`] trait, the per-node observation layout, and the two tasks.
//!
//! An episode depends only on its seed and its actions: [`Env::reset`] rebuilds the rapier world
//! from scratch, so nothing of an earlier episode survives into the next.

mod centipede;
mod core;
mod layout;
mod pr2;

pub use centipede::{Centipede, CentipedeConfig};
pub use layout::{NodeSlice, ObsLayout};
pub use pr2::{Pr2Config, Pr2Reach};

use crate::robot::{JointGraph, NodeId, Pose3};
use std::fmt;
use std::str::FromStr;

/// What one env step returned.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOutcome {
    /// Raw (unscaled) reward.
    pub reward: f32,
    /// The episode ended by the task's own rule (or by divergence).
    pub terminated: bool,
    /// The episode hit its time limit.
    pub truncated: bool,
    /// The physics produced a non-finite state; `terminated` is set too.
    pub diverged: bool,
}

impl StepOutcome {
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// An action or call the env refused; the state is unchanged.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EnvError {
    #[error("action has {got} values, expected {expected}")]
    ActionLength { expected: usize, got: usize },
    #[error("action[{index}] is {value}, not a finite number")]
    ActionNotFinite { index: usize, value: f32 },
    #[error("the episode is over; call reset first")]
    EpisodeOver,
}

/// The tasks ganglion knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EnvKind {
    Pr2,
    Centipede,
}

impl EnvKind {
    pub const ALL: [EnvKind; 2] = [EnvKind::Pr2, EnvKind::Centipede];

    pub fn name(self) -> &'static str {
        match self {
            EnvKind::Pr2 => "pr2",
            EnvKind::Centipede => "centipede",
        }
    }

    /// A new env of this kind with default settings (call [`Env::reset`] before stepping).
    pub fn make(self) -> Box<dyn Env> {
        match self {
            EnvKind::Pr2 => Box::new(Pr2Reach::new(Pr2Config::default())),
            EnvKind::Centipede => Box::new(Centipede::new(CentipedeConfig::default())),
        }
    }
}

impl fmt::Display for EnvKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for EnvKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "pr2" => Ok(EnvKind::Pr2),
            "centipede" => Ok(EnvKind::Centipede),
            other => Err(format!("unknown env '{other}' (pr2 or centipede)")),
        }
    }
}

/// A simulated task. Observations are raw (never normalised) and always finite.
pub trait Env: Send {
    fn kind(&self) -> EnvKind;
    fn graph(&self) -> &JointGraph;
    fn layout(&self) -> &ObsLayout;
    /// Lower and upper control bounds, in action order (the MJCF actuator order).
    fn action_low(&self) -> &[f32];
    fn action_high(&self) -> &[f32];
    /// Time limit in env steps.
    fn max_steps(&self) -> usize;
    /// Seconds of simulated time per env step.
    fn dt(&self) -> f32;
    /// Physics steps of 0.01 s per env step.
    fn frame_skip(&self) -> usize;
    /// Starts a fresh episode that depends only on `seed`.
    fn reset(&mut self, seed: u64);
    /// Applies `action` (clipped to the control range) for one env step.
    fn step(&mut self, action: &[f32]) -> Result<StepOutcome, EnvError>;
    /// The flat observation: the node slices concatenated in node order.
    fn obs(&self) -> &[f32];
    /// Steps taken in this episode.
    fn t(&self) -> usize;
    /// Names of the rigid links reported by [`Env::link_poses`].
    fn link_names(&self) -> Vec<String>;
    /// Every rigid link's pose, for recording.
    fn link_poses(&self, out: &mut Vec<Pose3>);
    /// The robot being simulated.
    fn robot(&self) -> &crate::robot::Robot;
    /// The physics settings its [`crate::robot::Sim`] is built with.
    fn sim_settings(&self) -> crate::robot::SimSettings;
    /// A point the task aims at, shown in recordings (the pr2 target).
    fn target(&self) -> Option<[f32; 3]> {
        None
    }
    /// The task's own progress measure: pr2, the end-to-target distance in metres;
    /// centipede, the front torso's x in metres.
    fn task_metric(&self) -> f32;

    /// Node `node`'s slice of the observation.
    fn node_obs(&self, node: NodeId) -> &[f32] {
        let s = &self.layout().nodes[node.index()];
        &self.obs()[s.offset..s.offset + s.width]
    }

    fn action_dim(&self) -> usize {
        self.action_low().len()
    }
}
