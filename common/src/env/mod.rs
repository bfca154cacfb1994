//! Environments: the [`Env`] trait, the per-node observation layout, and the tasks: `pr2` and
//! `centipede` (the built-in robots), and the generic `locomotion` and `reach` over any robot
//! file ([`robot_file`]).
//!
//! An episode depends only on its seed and its actions: [`Env::reset`] rebuilds the rapier world
//! from scratch, so nothing of an earlier episode survives into the next.

mod centipede;
mod core;
mod layout;
mod locomotion;
mod locomotion_config;
mod reach;
pub mod robot_file;
mod task;

pub use centipede::{Centipede, CentipedeConfig};
pub use layout::{NodeSlice, ObsLayout};
pub use locomotion::Locomotion;
pub use locomotion_config::{LocomotionConfig, VelNoise};
pub use reach::{Reach, ReachConfig};
pub use robot_file::{Preset, RobotFile};
pub use task::TaskTable;

use crate::robot::{JointGraph, NodeId, Pose3};
use std::path::Path;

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
    /// The last step of an episode whose physics produced a non-finite state.
    pub const DIVERGED: StepOutcome = StepOutcome {
        reward: 0.0,
        terminated: true,
        truncated: false,
        diverged: true,
    };

    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }

    /// How the episode ended at this step, if it did: divergence first (it also sets
    /// `terminated`), then the task's rule, then the time limit.
    pub fn ending(&self) -> Option<Outcome> {
        Outcome::of(self.terminated, self.truncated, self.diverged)
    }
}

crate::named_enum! {
    /// How an episode ended (`outcome` in recordings, `rollout --json` and the live view).
    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    pub enum Outcome("outcome") {
        /// By the task's own rule.
        Terminated = "terminated",
        /// At the time limit.
        Truncated = "truncated",
        /// The physics produced a non-finite state.
        Diverged = "diverged",
    }
}

impl Outcome {
    /// The ending a step's three flags mean (`None` while the episode goes on).
    pub fn of(terminated: bool, truncated: bool, diverged: bool) -> Option<Self> {
        match (terminated, truncated, diverged) {
            (_, _, true) => Some(Outcome::Diverged),
            (true, _, _) => Some(Outcome::Terminated),
            (_, true, _) => Some(Outcome::Truncated),
            _ => None,
        }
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
    #[error("{what} has {got} values; this robot's MuJoCo model has {expected}")]
    StateLength {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("{what}[{index}] is {value}, not a finite number")]
    StateNotFinite {
        what: &'static str,
        index: usize,
        value: f64,
    },
    #[error("qpos[3..7] is the free root's quaternion (w, x, y, z) and cannot be zero")]
    ZeroQuaternion,
}

crate::named_enum! {
    /// The tasks ganglion knows.
    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    pub enum EnvKind("env") {
        Pr2 = "pr2",
        Centipede = "centipede",
        /// Forward locomotion on any robot file (default: the shipped ant).
        Locomotion = "locomotion",
        /// Reaching with a site named `end` on any fixed-base robot file (default: the PR2
        /// arm).
        Reach = "reach",
    }
}

impl EnvKind {
    /// The built-in tasks, each on its own robot (the others take a robot file).
    pub const BUILT_IN: [EnvKind; 2] = [EnvKind::Pr2, EnvKind::Centipede];

    /// Whether the task runs on a robot file (`--robot`).
    pub fn is_generic(self) -> bool {
        matches!(self, EnvKind::Locomotion | EnvKind::Reach)
    }

    /// A new env of this kind with its default observation set and settings (call
    /// [`Env::reset`] before stepping).
    pub fn make(self) -> Box<dyn Env> {
        EnvSpec::from(self).make()
    }

    /// The observation sets this task offers, its default first.
    pub fn obs_sets(self) -> &'static [ObsSet] {
        match self {
            EnvKind::Pr2 | EnvKind::Reach => {
                &[ObsSet::Jacobian, ObsSet::Broadcast, ObsSet::NerveNet]
            }
            EnvKind::Centipede => &[ObsSet::NerveNet],
            EnvKind::Locomotion => &[ObsSet::NerveNet, ObsSet::Gymnasium],
        }
    }

    /// The default observation set: the one that learns best (pr2: `jacobian`). Runs and
    /// recordings written before observation sets existed used it.
    pub fn default_obs(self) -> ObsSet {
        self.obs_sets()[0]
    }
}

crate::named_enum! {
    /// What each node of a task observes (`--obs`); see [`ObsSet::describe`].
    #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
    pub enum ObsSet("observation set") {
        /// NerveNet's convention: each joint observes its own joint, the root the task.
        NerveNet = "nervenet",
        /// `nervenet`, and every joint also observes the task error (pr2: target − end).
        Broadcast = "broadcast",
        /// `broadcast`, and every joint also observes how it moves the end point (pr2: J_u
        /// and J_u · (target − end)).
        Jacobian = "jacobian",
        /// Gymnasium v5's flat observation (locomotion): MuJoCo's qpos without the forward
        /// coordinates, then qvel. For `mlp` policies that cross between the simulators.
        Gymnasium = "gymnasium",
    }
}

impl ObsSet {
    /// One paragraph on what the set gives each node of `kind`, and what it means for learning.
    pub fn describe(self, kind: EnvKind) -> &'static str {
        match (kind, self) {
            // Offered by locomotion only (`EnvKind::obs_sets`).
            (_, ObsSet::Gymnasium) => {
                "Gymnasium v5's flat observation, in MuJoCo's order: qpos without the root's forward coordinates (x; and y on a free root), then qvel (clipped to ±10 on hopper and walker2d); ant without cfrc_ext (Ant-v5 with include_cfrc_ext_in_observation=False, 27 wide). Flat, not sliced per node: for mlp policies, and the same vector a policy trained in Gymnasium's MuJoCo env takes."
            }
            (EnvKind::Pr2, ObsSet::NerveNet) => {
                "joints: angle, velocity; root: end point, target, target − end (NerveNet's convention). With T = 4 propagation steps on the 8-node chain the root's information never reaches the wrist joints, so this set is offered but not used in the grids."
            }
            (EnvKind::Pr2, ObsSet::Broadcast) => {
                "joints: angle, velocity, target − end; root: end point, target, target − end. Each joint knows the task error but not how it moves the end point; the paper-faithful setting of the paper-pr2 grid."
            }
            (EnvKind::Pr2, ObsSet::Jacobian) => {
                "joints: angle, velocity, target − end, J_u = axis × (end − anchor) and J_u · (target − end); root: end point, target. The Jacobian-transpose direction handed to each joint; learns best, the default of train."
            }
            (EnvKind::Reach, _) => {
                "as pr2's set of the same name, with the robot's 'end' site as the end point."
            }
            (EnvKind::Locomotion, _) => {
                "NerveNet's OB_MAP rule: joints: qpos, qvel (and the clipped contact wrench of their link if the task has a contact cost); root: the free root's height, orientation, linear and angular velocity, or the planar root's joint positions except the forward slide and its velocities (and the root link's contact wrench likewise)."
            }
            (EnvKind::Centipede, _) => {
                "root: torso height, orientation, linear and angular velocity, clipped contact wrench; joints: angle, velocity, clipped contact wrench of the link holding the hinge (NerveNet's OB_MAP for CentipedeSix, node by node)."
            }
        }
    }
}

/// A task and the observation set its nodes get, and for the generic tasks the robot file:
/// everything needed to build its envs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EnvSpec {
    pub kind: EnvKind,
    pub obs: ObsSet,
    /// The robot of `locomotion` and `reach` (`None`: their default robot; unused by the
    /// built-in tasks).
    pub robot: Option<&'static RobotFile>,
    /// The `[task]` table's overrides of the generic task's settings (`None`: the defaults).
    pub task: Option<&'static TaskTable>,
}

impl PartialEq for RobotFile {
    fn eq(&self, other: &Self) -> bool {
        self.path == other.path
    }
}

impl Eq for RobotFile {}

impl EnvSpec {
    /// `kind` with `obs` (its default when `None`); an error names the sets it offers.
    pub fn new(kind: EnvKind, obs: Option<ObsSet>) -> Result<Self, String> {
        let obs = obs.unwrap_or(kind.default_obs());
        if !kind.obs_sets().contains(&obs) {
            let offered: Vec<&str> = kind.obs_sets().iter().map(|o| o.name()).collect();
            return Err(format!(
                "{kind} has no observation set '{obs}' (it offers {})",
                offered.join(", ")
            ));
        }
        Ok(EnvSpec {
            kind,
            obs,
            robot: None,
            task: None,
        })
    }

    /// A generic task on `robot` (checked: the task can run on it), or a built-in one
    /// (`robot` must be `None`).
    pub fn with_robot(
        kind: EnvKind,
        obs: Option<ObsSet>,
        robot: Option<&'static RobotFile>,
    ) -> Result<Self, String> {
        let mut spec = Self::new(kind, obs)?;
        if robot.is_some() && !kind.is_generic() {
            return Err(format!(
                "--robot runs the generic tasks (locomotion, reach), not {kind}"
            ));
        }
        spec.robot = robot;
        if kind.is_generic() {
            spec.try_make()?;
        }
        Ok(spec)
    }

    /// The one way from names to a task: `kind` (locomotion when `None`, as a robot file runs
    /// a generic task), `obs` (the task's default when `None`) and the robot file at `robot`
    /// (loaded once per process). Every command line and every `config.toml` comes here.
    pub fn build(
        kind: Option<EnvKind>,
        obs: Option<ObsSet>,
        robot: Option<&Path>,
    ) -> Result<Self, String> {
        let file = robot
            .map(robot_file::load)
            .transpose()
            .map_err(|e| e.to_string())?;
        Self::with_robot(kind.unwrap_or(EnvKind::Locomotion), obs, file)
    }

    /// This spec with the `[task]` table `task` (checked against the task and its robot).
    pub fn with_task(mut self, task: &TaskTable) -> Result<Self, String> {
        task.validate(self.kind)?;
        self.task = (!task.is_empty()).then(|| task.clone().intern());
        if self.kind.is_generic() {
            self.try_make()?;
        }
        Ok(self)
    }

    /// The robot file a generic task runs on.
    pub fn robot_file(self) -> Option<&'static RobotFile> {
        match self.kind {
            EnvKind::Locomotion => Some(self.robot.unwrap_or_else(robot_file::default_locomotion)),
            EnvKind::Reach => Some(self.robot.unwrap_or_else(robot_file::default_reach)),
            _ => None,
        }
    }

    fn try_make(self) -> Result<Box<dyn Env>, String> {
        let file = self.robot_file();
        let err = |e: String| match file {
            Some(f) => format!("{}: {e}", f.path),
            None => e,
        };
        Ok(match (self.kind, file) {
            (EnvKind::Locomotion, Some(f)) => {
                let mut cfg = LocomotionConfig::for_robot(&f.robot, f.preset);
                if let Some(t) = self.task {
                    cfg = t.locomotion(cfg);
                }
                Box::new(Locomotion::new(f.robot.clone(), cfg, self.obs).map_err(err)?)
            }
            (EnvKind::Reach, Some(f)) => {
                let mut cfg = ReachConfig {
                    obs: self.obs,
                    ..ReachConfig::default()
                };
                if let Some(t) = self.task {
                    cfg = t.reach(cfg);
                }
                Box::new(Reach::with_robot(f.robot.clone(), EnvKind::Reach, cfg).map_err(err)?)
            }
            (EnvKind::Pr2, _) => Box::new(Reach::new(ReachConfig {
                obs: self.obs,
                ..ReachConfig::default()
            })),
            _ => Box::new(Centipede::new(CentipedeConfig::default())),
        })
    }

    /// A new env (call [`Env::reset`] before stepping).
    pub fn make(self) -> Box<dyn Env> {
        self.try_make()
            .expect("the task was checked on its robot by EnvSpec::with_robot")
    }
}

impl From<EnvKind> for EnvSpec {
    fn from(kind: EnvKind) -> Self {
        EnvSpec {
            kind,
            obs: kind.default_obs(),
            robot: None,
            task: None,
        }
    }
}

/// A simulated task. Observations are raw (never normalised) and always finite.
pub trait Env: Send {
    fn kind(&self) -> EnvKind;
    /// What the nodes observe.
    fn obs_set(&self) -> ObsSet;
    fn graph(&self) -> &JointGraph;
    fn layout(&self) -> &ObsLayout;
    /// Lower and upper control bounds, in action order (the MJCF actuator order).
    fn action_low(&self) -> &[f32];
    fn action_high(&self) -> &[f32];
    /// Time limit in env steps.
    fn max_steps(&self) -> usize;
    /// Seconds of simulated time per env step.
    fn dt(&self) -> f32;
    /// Physics steps (of the model's timestep, [`Env::sim_settings`]) per env step.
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

    /// The state as MuJoCo's `qpos` and `qvel` (see [`crate::robot::Sim::mujoco_state`]).
    fn mujoco_state(&self) -> (Vec<f64>, Vec<f64>);
    /// Puts the robot in the state MuJoCo's `qpos` and `qvel` describe, as Gymnasium's
    /// `MujocoEnv.set_state`: the episode goes on from there with its step count kept, and the
    /// observation is that state's. Refused (state unchanged) for a wrong length or a
    /// non-finite value.
    fn set_mujoco_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<(), EnvError>;
    /// The terms of the last step's reward, by Gymnasium's names (`reward_forward`,
    /// `reward_ctrl`, …; costs negative); empty where the task does not split its reward.
    fn reward_terms(&self) -> Vec<(&'static str, f32)> {
        Vec::new()
    }

    /// Node `node`'s slice of the observation.
    fn node_obs(&self, node: NodeId) -> &[f32] {
        let s = &self.layout().nodes[node.index()];
        &self.obs()[s.offset..s.offset + s.width]
    }

    fn action_dim(&self) -> usize {
        self.action_low().len()
    }
}
