//! What both tasks share: action checks, MuJoCo motor semantics, frame skip, divergence.

use super::EnvError;
use crate::robot::{Pose3, Robot, Sim, SimInit, SimSettings};
use std::sync::Arc;

pub(crate) struct Core {
    pub robot: Arc<Robot>,
    pub settings: SimSettings,
    pub frame_skip: usize,
    pub sim: Sim,
    pub low: Vec<f32>,
    pub high: Vec<f32>,
    /// Torque per hinge DoF (N·m), rebuilt every step.
    torques: Vec<f32>,
    /// The last action after clipping to the control range.
    pub clipped: Vec<f32>,
    pub t: usize,
    pub done: bool,
}

impl Core {
    pub fn new(robot: Arc<Robot>, settings: SimSettings, frame_skip: usize) -> Self {
        let low = robot
            .model
            .actuators
            .iter()
            .map(|a| a.ctrlrange[0] as f32)
            .collect();
        let high = robot
            .model
            .actuators
            .iter()
            .map(|a| a.ctrlrange[1] as f32)
            .collect();
        let sim = Sim::new(&robot, settings, &SimInit::default());
        Core {
            torques: vec![0.0; robot.hinges.len()],
            clipped: vec![0.0; robot.model.actuators.len()],
            robot,
            settings,
            frame_skip,
            sim,
            low,
            high,
            t: 0,
            done: true,
        }
    }

    /// Rebuilds the world in state `init`: nothing of the previous episode survives.
    pub fn rebuild(&mut self, init: &SimInit) {
        self.sim = Sim::new(&self.robot, self.settings, init);
        self.t = 0;
        self.done = false;
    }

    /// Refuses a wrong-length or non-finite action, or a step after the episode ended.
    pub fn check(&self, action: &[f32]) -> Result<(), EnvError> {
        if self.done {
            return Err(EnvError::EpisodeOver);
        }
        if action.len() != self.low.len() {
            return Err(EnvError::ActionLength {
                expected: self.low.len(),
                got: action.len(),
            });
        }
        if let Some((index, &value)) = action.iter().enumerate().find(|(_, a)| !a.is_finite()) {
            return Err(EnvError::ActionNotFinite { index, value });
        }
        Ok(())
    }

    /// Clips `action`, applies gear × control as joint torques and runs `frame_skip` physics
    /// steps. Returns false if the physics diverged.
    pub fn advance(&mut self, action: &[f32]) -> bool {
        for (i, a) in action.iter().enumerate() {
            self.clipped[i] = a.clamp(self.low[i], self.high[i]);
        }
        self.robot.motor_torques(&self.clipped, &mut self.torques);
        self.sim.set_torques(&self.torques);
        for _ in 0..self.frame_skip {
            self.sim.step();
        }
        self.t += 1;
        self.sim.is_finite()
    }

    /// The links a recording shows: every link carrying a body, except a fixed world.
    fn shown_links(&self) -> impl Iterator<Item = usize> + '_ {
        self.robot.articulation.shown_links()
    }

    pub fn link_names(&self) -> Vec<String> {
        self.shown_links()
            .map(|i| self.robot.articulation.links[i].name.clone())
            .collect()
    }

    pub fn link_poses(&self, out: &mut Vec<Pose3>) {
        out.clear();
        out.extend(self.shown_links().map(|i| self.sim.link_pose(i)));
    }

    /// A hinge's limits, or (−∞, ∞).
    pub fn hinge_range(&self, h: usize) -> [f64; 2] {
        self.robot.model.joints[self.robot.hinges[h]]
            .range
            .unwrap_or([f64::NEG_INFINITY, f64::INFINITY])
    }
}

/// Writes `vals` at `out[*at..]` and advances `at`.
pub(crate) fn put(out: &mut [f32], at: &mut usize, vals: &[f32]) {
    out[*at..*at + vals.len()].copy_from_slice(vals);
    *at += vals.len();
}

/// The `Env` methods both tasks answer from their `core`, `cfg`, `layout` and `obs` fields.
macro_rules! env_common {
    () => {
        fn graph(&self) -> &JointGraph {
            &self.core.robot.graph
        }
        fn layout(&self) -> &ObsLayout {
            &self.layout
        }
        fn action_low(&self) -> &[f32] {
            &self.core.low
        }
        fn action_high(&self) -> &[f32] {
            &self.core.high
        }
        fn max_steps(&self) -> usize {
            self.cfg.max_steps
        }
        fn dt(&self) -> f32 {
            self.core.settings.dt * self.core.frame_skip as f32
        }
        fn frame_skip(&self) -> usize {
            self.core.frame_skip
        }
        fn obs(&self) -> &[f32] {
            &self.obs
        }
        fn t(&self) -> usize {
            self.core.t
        }
        fn link_names(&self) -> Vec<String> {
            self.core.link_names()
        }
        fn link_poses(&self, out: &mut Vec<Pose3>) {
            self.core.link_poses(out)
        }
        fn robot(&self) -> &crate::robot::Robot {
            &self.core.robot
        }
        fn sim_settings(&self) -> crate::robot::SimSettings {
            self.core.settings
        }
    };
}
pub(crate) use env_common;
