//! What the tasks share: action checks, MuJoCo motor semantics, frame skip, divergence, and
//! the step of the walking tasks (centipede and locomotion).

use super::{EnvError, StepOutcome};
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

    /// Rebuilds the world in the state MuJoCo's `qpos` and `qvel` describe, keeping the step
    /// count; the episode can be stepped afterwards. Refused with the state unchanged.
    pub fn set_mujoco_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<(), EnvError> {
        let (nq, nv) = self.robot.mujoco_dims();
        for (what, v, n) in [("qpos", qpos, nq), ("qvel", qvel, nv)] {
            if v.len() != n {
                return Err(EnvError::StateLength {
                    what,
                    expected: n,
                    got: v.len(),
                });
            }
            if let Some((index, &value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                return Err(EnvError::StateNotFinite { what, index, value });
            }
        }
        let mut qpos = qpos.to_vec();
        if self.robot.articulation.free_base {
            let norm = qpos[3..7].iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm == 0.0 {
                return Err(EnvError::ZeroQuaternion);
            }
            qpos[3..7].iter_mut().for_each(|x| *x /= norm);
        }
        let t = self.t;
        self.rebuild(&self.robot.init_from_mujoco(&qpos, qvel));
        self.t = t;
        Ok(())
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

    /// The step both walking tasks take: checks `action`, advances the physics, writes the
    /// contact wrench of every link clipped to ±1 into `cfrc` (when the task observes it) and
    /// measures how fast `x` (a forward position, metres) moved. `Err(outcome)` is the end of
    /// a diverged episode; the task then writes its observation and reward from [`Walked`].
    pub fn walk(
        &mut self,
        action: &[f32],
        cfrc: Option<&mut [[f32; 6]]>,
        x: impl Fn(&Sim) -> f32,
    ) -> Result<Result<Walked, StepOutcome>, EnvError> {
        self.check(action)?;
        let x_before = x(&self.sim);
        if !self.advance(action) {
            self.done = true;
            return Ok(Err(StepOutcome::DIVERGED));
        }
        let mut contact = 0.0;
        if let Some(cfrc) = cfrc {
            self.sim.contact_wrenches(cfrc);
            for w in cfrc.iter_mut() {
                w.iter_mut().for_each(|c| *c = c.clamp(-1.0, 1.0));
            }
            contact = cfrc.iter().flatten().map(|c| c * c).sum::<f32>();
        }
        let dt = self.settings.dt * self.frame_skip as f32;
        Ok(Ok(Walked {
            forward: (x(&self.sim) - x_before) / dt,
            ctrl: self.clipped.iter().map(|a| a * a).sum(),
            contact,
        }))
    }

    /// Ends the step of a task that did not diverge: `terminated` by its rule, else truncated
    /// at `max_steps`.
    pub fn finish(&mut self, reward: f32, terminated: bool, max_steps: usize) -> StepOutcome {
        let truncated = !terminated && self.t >= max_steps;
        self.done = terminated || truncated;
        StepOutcome {
            reward,
            terminated,
            truncated,
            diverged: false,
        }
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

/// What one step of a walking task measured, for its reward.
pub(crate) struct Walked {
    /// Forward velocity over the step, m/s.
    pub forward: f32,
    /// Σ a² of the clipped action.
    pub ctrl: f32,
    /// Σ of the squared clipped contact wrenches (0 when the task does not observe them).
    pub contact: f32,
}

/// Writes `vals` at `out[*at..]` and advances `at`.
pub(crate) fn put(out: &mut [f32], at: &mut usize, vals: &[f32]) {
    out[*at..*at + vals.len()].copy_from_slice(vals);
    *at += vals.len();
}

/// The `Env` methods every task answers from their `core`, `cfg`, `layout` and `obs` fields.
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
        fn mujoco_state(&self) -> (Vec<f64>, Vec<f64>) {
            self.core.sim.mujoco_state(&self.core.robot)
        }
        fn set_mujoco_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<(), EnvError> {
            self.core.set_mujoco_state(qpos, qvel)?;
            self.state_was_set();
            Ok(())
        }
    };
}
pub(crate) use env_common;
