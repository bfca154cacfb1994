//! The reach task: an arm moves its end point to a reachable target. `pr2` is this task on
//! the 7-DoF PR2 (Pusher) arm; `reach` is it on any fixed-base robot file with an `end` site.

use super::core::{Core, env_common, put};
use super::{Env, EnvError, EnvKind, ObsLayout, ObsSet, StepOutcome};
use crate::rng::{Rng, derive_seed};
use crate::robot::{
    FrictionRule, JointGraph, NodeId, NodeType, Pose3, Robot, Sim, SimInit, SimSettings,
};
use std::sync::Arc;

/// Settings of the reach task.
#[derive(Clone, Debug)]
pub struct ReachConfig {
    /// Weight of the control cost ‖a‖² in the reward (default 0, as in the paper).
    pub ctrl_cost_weight: f32,
    /// Env steps per episode (default 100).
    pub max_steps: usize,
    /// rapier solver iterations per 0.01 s step (default 1, chosen by the accuracy tests).
    pub solver_iterations: usize,
    /// What the nodes observe (default `jacobian`, which learns best).
    pub obs: ObsSet,
    /// Physics steps per env step (default: 5 on pr2, about 0.05 s on other arms).
    pub frame_skip: Option<usize>,
}

impl Default for ReachConfig {
    fn default() -> Self {
        ReachConfig {
            ctrl_cost_weight: 0.0,
            max_steps: 100,
            solver_iterations: 1,
            obs: ObsSet::Jacobian,
            frame_skip: None,
        }
    }
}

/// The reach task. What the nodes observe depends on the [`ObsSet`] ([`fields`]):
/// - `nervenet`: root: end point, target, target − end; joint: angle, velocity.
/// - `broadcast`: as `nervenet`, and each joint also observes target − end.
/// - `jacobian`: root: end point, target; joint: angle, velocity, target − end, how the end
///   point moves per radian of this joint (axis × (end − anchor)), and J_u · (target − end).
///
/// The jacobian fields are ours, beyond NerveNet's convention: the graph policies share one
/// encoder over all joints, so without them a joint node cannot tell which way it moves the end
/// point, and `individual` at small k did not learn (0.59 m final distance after 300k steps).
pub struct Reach {
    /// `pr2`, or `reach` on another robot.
    kind: EnvKind,
    cfg: ReachConfig,
    core: Core,
    layout: ObsLayout,
    /// Link and local position of the `end` site.
    end_site: (usize, [f64; 3]),
    target: [f32; 3],
    obs: Vec<f32>,
}

/// Initial-angle noise half-width, radians.
const INIT_NOISE: f64 = 0.1;
const FRAME_SKIP: usize = 5;

impl Reach {
    pub fn new(cfg: ReachConfig) -> Self {
        Self::with_robot(Arc::new(Robot::pr2()), EnvKind::Pr2, cfg)
            .expect("pr2.xml has an 'end' site on a fixed base")
    }

    /// The reach task on any fixed-base robot with a site named `end`, the end point (the
    /// generic `reach`; `pr2` is this on `pr2.xml`). One env step is about 0.05 s.
    pub fn with_robot(robot: Arc<Robot>, kind: EnvKind, cfg: ReachConfig) -> Result<Self, String> {
        let model = &robot.model;
        if robot.articulation.free_base {
            return Err("reach needs a fixed-base robot (this one has a free joint)".into());
        }
        let site = model
            .site_by_name("end")
            .ok_or("reach needs a site named 'end' (the end point)")?;
        let (link, off) = robot
            .link_of_body(model.sites[site].body)
            .ok_or("the 'end' site's body is on no link")?;
        let p = model.sites[site].pos;
        let end_site = (link, off.point(p));
        let layout = ObsLayout::new(&robot.graph, |id| {
            fields(cfg.obs, robot.graph.nodes()[id.index()].ty)
        });
        let settings = SimSettings {
            dt: model.timestep as f32,
            solver_iterations: cfg.solver_iterations,
            friction: FrictionRule::Average,
        };
        let obs = vec![0.0; layout.dim];
        let frame_skip = if let Some(n) = cfg.frame_skip {
            n
        } else if kind == EnvKind::Pr2 {
            FRAME_SKIP
        } else {
            ((0.05 / model.timestep).round() as usize).max(1)
        };
        let core = Core::new(robot, settings, frame_skip);
        let mut env = Reach {
            kind,
            cfg,
            core,
            layout,
            end_site,
            target: [0.0; 3],
            obs,
        };
        env.write_obs();
        Ok(env)
    }

    /// Where a target joint position is drawn from: the joint's range, or ±π for an
    /// unlimited hinge and its `ref` for an unlimited slide.
    fn sample_range(&self, h: usize) -> [f64; 2] {
        let j = &self.core.robot.model.joints[self.core.robot.hinges[h]];
        match j.range {
            Some(r) => r,
            None if j.kind == crate::robot::JointKind::Slide => [j.reference, j.reference],
            None => [-std::f64::consts::PI, std::f64::consts::PI],
        }
    }

    /// The fingertip centre in the world.
    pub fn end_pos(&self) -> [f32; 3] {
        self.core.sim.point_world(self.end_site.0, self.end_site.1)
    }

    pub fn target(&self) -> [f32; 3] {
        self.target
    }

    /// Distance from the end point to the target, metres.
    pub fn distance(&self) -> f32 {
        dist(self.end_pos(), self.target)
    }

    /// Starts an episode from explicit joint angles and target (for tests and replays).
    pub fn reset_to(&mut self, q: &[f64], target: [f32; 3]) {
        let init = SimInit {
            q: q.to_vec(),
            ..SimInit::default()
        };
        self.core.rebuild(&init);
        self.target = target;
        self.write_obs();
    }

    /// After [`Env::set_mujoco_state`]: the observation of the new state.
    fn state_was_set(&mut self) {
        self.write_obs();
    }

    /// Where the end point is at joint angles `q`.
    pub fn end_at(&self, q: &[f64]) -> [f32; 3] {
        let init = SimInit {
            q: q.to_vec(),
            ..SimInit::default()
        };
        let sim = Sim::new(&self.core.robot, self.core.settings, &init);
        sim.point_world(self.end_site.0, self.end_site.1)
    }

    pub fn hinge_angles(&self) -> Vec<f32> {
        (0..self.core.robot.hinges.len())
            .map(|h| self.core.sim.q(h))
            .collect()
    }

    fn write_obs(&mut self) {
        let end = self.end_pos();
        let to_target = [
            self.target[0] - end[0],
            self.target[1] - end[1],
            self.target[2] - end[2],
        ];
        let obs = self.cfg.obs;
        let mut at = 0;
        put(&mut self.obs, &mut at, &end);
        put(&mut self.obs, &mut at, &self.target);
        if obs != ObsSet::Jacobian {
            put(&mut self.obs, &mut at, &to_target);
        }
        for node in &self.core.robot.graph.nodes()[1..] {
            let h =
                self.core.robot.actuator_hinge[node.actuator.expect("joint nodes are actuated")];
            put(
                &mut self.obs,
                &mut at,
                &[self.core.sim.q(h), self.core.sim.qdot(h)],
            );
            if obs == ObsSet::NerveNet {
                continue;
            }
            put(&mut self.obs, &mut at, &to_target);
            if obs == ObsSet::Broadcast {
                continue;
            }
            let col = self.core.sim.hinge_point_jacobian(h, end);
            put(&mut self.obs, &mut at, &col);
            // J_u · (target − end): how fast turning this joint at +1 rad/s shrinks
            // ½‖target − end‖², the joint's own share of the reach.
            let descent = col[0] * to_target[0] + col[1] * to_target[1] + col[2] * to_target[2];
            put(&mut self.obs, &mut at, &[descent]);
        }
        debug_assert_eq!(at, self.obs.len(), "pr2 observation layout");
    }
}

/// The fields of a node of type `ty` under observation set `obs`, in the order written.
fn fields(obs: ObsSet, ty: NodeType) -> Vec<(&'static str, usize)> {
    let root_task = [("end_pos", 3), ("target_pos", 3)];
    match (ty, obs) {
        (NodeType::Root, ObsSet::Jacobian) => root_task.to_vec(),
        (NodeType::Root, _) => [&root_task[..], &[("end_to_target", 3)]].concat(),
        // `gymnasium` is locomotion's only (`EnvKind::obs_sets`); it never reaches a reach task.
        (NodeType::Joint, ObsSet::NerveNet | ObsSet::Gymnasium) => {
            vec![("angle", 1), ("velocity", 1)]
        }
        (NodeType::Joint, ObsSet::Broadcast) => {
            vec![("angle", 1), ("velocity", 1), ("end_to_target", 3)]
        }
        (NodeType::Joint, ObsSet::Jacobian) => vec![
            ("angle", 1),
            ("velocity", 1),
            ("end_to_target", 3),
            ("end_per_rad", 3),
            ("descent", 1),
        ],
    }
}

fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

impl Env for Reach {
    env_common!();

    fn target(&self) -> Option<[f32; 3]> {
        Some(self.target)
    }

    fn kind(&self) -> EnvKind {
        self.kind
    }

    fn obs_set(&self) -> ObsSet {
        self.cfg.obs
    }

    fn reset(&mut self, seed: u64) {
        let mut rng = Rng::new(derive_seed(seed, &[0x5052_3252]));
        let n = self.core.robot.hinges.len();
        let ranges: Vec<[f64; 2]> = (0..n).map(|h| self.sample_range(h)).collect();
        let q_target: Vec<f64> = ranges.iter().map(|r| rng.uniform(r[0], r[1])).collect();
        let q0: Vec<f64> = ranges
            .iter()
            .map(|r| rng.uniform(-INIT_NOISE, INIT_NOISE).clamp(r[0], r[1]))
            .collect();
        let target = self.end_at(&q_target);
        self.reset_to(&q0, target);
    }

    fn step(&mut self, action: &[f32]) -> Result<StepOutcome, EnvError> {
        self.core.check(action)?;
        if !self.core.advance(action) {
            self.core.done = true;
            return Ok(StepOutcome::DIVERGED);
        }
        self.write_obs();
        let ctrl: f32 = self.core.clipped.iter().map(|a| a * a).sum();
        let reward = -self.distance() - self.cfg.ctrl_cost_weight * ctrl;
        // Reaching never terminates; it ends at the time limit.
        Ok(self.core.finish(reward, false, self.cfg.max_steps))
    }

    fn task_metric(&self) -> f32 {
        self.distance()
    }
}

impl Reach {
    /// Node of actuated hinge `h`, for tests.
    pub fn node_of_hinge(&self, h: usize) -> Option<NodeId> {
        let g = &self.core.robot.graph;
        (1..g.num_nodes()).map(|i| NodeId(i as u16)).find(|id| {
            g.nodes()[id.index()]
                .actuator
                .map(|a| self.core.robot.actuator_hinge[a])
                == Some(h)
        })
    }
}
