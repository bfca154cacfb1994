//! Locomotion over any robot: NerveNet's and Gymnasium's forward reward on a named body.
//!
//! Observations follow NerveNet's `OB_MAP` rule, node by node: each joint node gets its joint's
//! qpos and qvel (and the clipped contact wrench of its link when the task has a contact
//! cost); the root gets the free root's height, orientation (w, x, y, z) and velocity (linear
//! in the world, angular in the root frame), or the planar root's joint positions except the
//! forward slide and its velocities, plus the root link's contact wrench likewise. The
//! `gymnasium` set is instead Gymnasium v5's flat vector: MuJoCo's qpos without the forward
//! coordinates, then qvel (see [`ObsSet::describe`]).

use super::core::{Core, env_common, put};
use super::locomotion_config::{LocomotionConfig, VelNoise, root_body_name};
use super::{Env, EnvError, EnvKind, ObsLayout, ObsSet, StepOutcome};
use crate::rng::{Rng, derive_seed};
use crate::robot::{
    Frame, FrictionRule, JointGraph, JointKind, NodeType, Pose3, Robot, SimInit, SimSettings,
};
use std::sync::Arc;

pub struct Locomotion {
    cfg: LocomotionConfig,
    core: Core,
    layout: ObsLayout,
    /// Link and body frame of the main body and of each health body.
    main: (usize, Frame),
    health: Vec<(usize, Frame)>,
    /// The root's own joints (`Robot::hinges` indices) that the root observes, and all of them.
    root_obs_q: Vec<usize>,
    root_dofs: Vec<usize>,
    /// The planar root's hinge, for the angle bound.
    root_hinge: Option<usize>,
    /// For each joint node, the link holding its joint's body.
    node_link: Vec<usize>,
    cfrc: Vec<[f32; 6]>,
    obs: Vec<f32>,
    obs_set: ObsSet,
    /// The `gymnasium` set: the qpos entries it leaves out (the forward coordinates).
    gym_skip: Vec<usize>,
    /// The last step's reward terms, by Gymnasium's names.
    terms: Vec<(&'static str, f32)>,
}

/// A body by name, as (link, frame in link); `what` names it in the error.
fn body_frame(robot: &Robot, name: &str, what: &str) -> Result<(usize, Frame), String> {
    robot
        .model
        .body_by_name(name)
        .and_then(|b| robot.link_of_body(b))
        .ok_or_else(|| format!("{what}: no body named '{name}'"))
}

impl Locomotion {
    pub fn new(robot: Arc<Robot>, cfg: LocomotionConfig, obs_set: ObsSet) -> Result<Self, String> {
        let main = body_frame(&robot, &cfg.main_body, "locomotion main body")?;
        let health = cfg
            .health_bodies
            .iter()
            .map(|b| body_frame(&robot, b, "locomotion health body"))
            .collect::<Result<_, _>>()?;
        let model = &robot.model;
        let root_body = model.body_by_name(&root_body_name(&robot));
        let root_dofs: Vec<usize> = (0..robot.hinges.len())
            .filter(|&h| {
                let j = &model.joints[robot.hinges[h]];
                Some(j.body) == root_body && model.actuator_of(robot.hinges[h]).is_none()
            })
            .collect();
        let is_forward = |h: &usize| {
            let j = &model.joints[robot.hinges[*h]];
            j.kind == JointKind::Slide && j.axis == [1.0, 0.0, 0.0]
        };
        let root_obs_q: Vec<usize> = root_dofs
            .iter()
            .copied()
            .filter(|h| !is_forward(h))
            .collect();
        let root_hinge = root_dofs
            .iter()
            .copied()
            .find(|&h| model.joints[robot.hinges[h]].kind == JointKind::Hinge);
        let node_link = robot.graph.nodes()[1..]
            .iter()
            .map(|n| {
                let j = n.joint.expect("joint node");
                robot.link_of_body(model.joints[j].body).map_or(0, |l| l.0)
            })
            .collect();
        let free = robot.articulation.free_base;
        let contact = cfg.contact_cost > 0.0;
        let gym_skip: Vec<usize> = if free {
            vec![0, 1]
        } else {
            root_dofs.iter().copied().filter(is_forward).collect()
        };
        let (nq, nv) = (root_obs_q.len(), root_dofs.len());
        let (mj_nq, mj_nv) = robot.mujoco_dims();
        let gym_fields = vec![("qpos", mj_nq - gym_skip.len()), ("qvel", mj_nv)];
        let layout = if obs_set == ObsSet::Gymnasium {
            ObsLayout::flat(&robot.graph, gym_fields)
        } else {
            ObsLayout::new(&robot.graph, |id| {
                let mut f = match robot.graph.nodes()[id.index()].ty {
                    NodeType::Root if free => vec![
                        ("z", 1),
                        ("quat_wxyz", 4),
                        ("linvel", 3),
                        ("angvel_local", 3),
                    ],
                    NodeType::Root => vec![("root_qpos", nq), ("root_qvel", nv)],
                    NodeType::Joint => vec![("qpos", 1), ("qvel", 1)],
                };
                f.retain(|x| x.1 > 0);
                if contact {
                    f.push(("cfrc", 6));
                }
                f
            })
        };
        let settings = SimSettings {
            dt: model.timestep as f32,
            solver_iterations: cfg.solver_iterations,
            friction: FrictionRule::MuJoCo,
        };
        let n_links = robot.articulation.links.len();
        let obs = vec![0.0; layout.dim];
        let core = Core::new(robot, settings, cfg.frame_skip);
        let mut env = Locomotion {
            cfg,
            core,
            layout,
            main,
            health,
            root_obs_q,
            root_dofs,
            root_hinge,
            node_link,
            cfrc: vec![[0.0; 6]; n_links],
            obs,
            obs_set,
            gym_skip,
            terms: Vec::new(),
        };
        env.write_obs();
        Ok(env)
    }

    fn body_pos(&self, (link, f): (usize, Frame)) -> [f32; 3] {
        self.core.sim.point_world(link, f.pos)
    }

    /// x of the main body's frame origin, metres.
    pub fn main_x(&self) -> f32 {
        self.body_pos(self.main)[0]
    }

    /// The health rule: heights in band, planar angle in bounds, state bounded, in line.
    pub fn healthy(&self) -> bool {
        let c = &self.cfg;
        let p: Vec<[f32; 3]> = self.health.iter().map(|&b| self.body_pos(b)).collect();
        let z_ok = p
            .iter()
            .all(|t| t[2] > c.healthy_z.0 && t[2] < c.healthy_z.1);
        let side_ok = c
            .max_side_step
            .is_none_or(|d| p.windows(2).all(|w| (w[1][1] - w[0][1]).abs() < d));
        let angle_ok = match (c.healthy_angle, self.root_hinge) {
            (Some((lo, hi)), Some(h)) => {
                let a = self.core.sim.q(h);
                a > lo && a < hi
            }
            _ => true,
        };
        let state_ok = c.healthy_state_max.is_none_or(|m| {
            let sim = &self.core.sim;
            (0..self.core.robot.hinges.len()).all(|h| {
                let pos_ok =
                    self.root_dofs.contains(&h) && self.root_hinge != Some(h) || sim.q(h).abs() < m;
                pos_ok && sim.qdot(h).abs() < m
            })
        });
        z_ok && side_ok && angle_ok && state_ok
    }

    fn sample_init(&self, rng: &mut Rng) -> SimInit {
        let robot = &self.core.robot;
        let noise = self.cfg.reset_noise;
        let rest = robot.rest_q();
        let vel = |rng: &mut Rng| match self.cfg.vel_noise {
            VelNoise::Normal => noise * rng.normal(),
            VelNoise::Uniform => rng.uniform(-noise, noise),
        };
        let q = (0..robot.hinges.len())
            .map(|h| {
                let r = self.core.hinge_range(h);
                (rest[h] + rng.uniform(-noise, noise)).clamp(r[0], r[1])
            })
            .collect();
        let qdot = (0..robot.hinges.len()).map(|_| vel(rng)).collect();
        let free = robot.articulation.free_base;
        let root_pos_offset = std::array::from_fn(|_| {
            if free {
                rng.uniform(-noise, noise)
            } else {
                0.0
            }
        });
        let root_rot = free.then(|| {
            let l = &robot.articulation.links[0];
            let q0 = l.world_rot0;
            std::array::from_fn(|i| q0[i] + rng.uniform(-noise, noise))
        });
        let root_vel = std::array::from_fn(|_| if free { vel(rng) } else { 0.0 });
        SimInit {
            q,
            qdot,
            root_pos_offset,
            root_rot,
            root_vel,
        }
    }

    /// After [`Env::set_mujoco_state`]: no contact yet, and the observation of the new state.
    fn state_was_set(&mut self) {
        self.cfrc.iter_mut().for_each(|w| *w = [0.0; 6]);
        self.write_obs();
    }

    /// Gymnasium v5's observation: qpos without the forward coordinates, then qvel (clipped
    /// where Gymnasium clips it).
    fn write_gymnasium_obs(&mut self) {
        let (qpos, qvel) = self.core.sim.mujoco_state(&self.core.robot);
        let clip = self.cfg.qvel_clip.unwrap_or(f32::INFINITY);
        let kept = qpos
            .iter()
            .enumerate()
            .filter(|(i, _)| !self.gym_skip.contains(i))
            .map(|(_, &q)| q as f32);
        let vel = qvel.iter().map(|&v| (v as f32).clamp(-clip, clip));
        for (o, x) in self.obs.iter_mut().zip(kept.chain(vel)) {
            *o = x;
        }
    }

    fn write_obs(&mut self) {
        if self.obs_set == ObsSet::Gymnasium {
            return self.write_gymnasium_obs();
        }
        let robot = self.core.robot.clone();
        let sim = &self.core.sim;
        let mut at = 0;
        if robot.articulation.free_base {
            let root = sim.link_pose(0);
            let (lin, ang) = sim.root_velocity();
            let [x, y, z, w] = root.rot;
            let ang_local = super::centipede::rotate_inv([x, y, z, w], ang);
            put(&mut self.obs, &mut at, &[root.pos[2], w, x, y, z]);
            put(&mut self.obs, &mut at, &lin);
            put(&mut self.obs, &mut at, &ang_local);
        } else {
            for &h in &self.root_obs_q {
                put(&mut self.obs, &mut at, &[sim.q(h)]);
            }
            for &h in &self.root_dofs {
                put(&mut self.obs, &mut at, &[sim.qdot(h)]);
            }
        }
        let contact = self.cfg.contact_cost > 0.0;
        if contact {
            put(&mut self.obs, &mut at, &self.cfrc[0]);
        }
        for (i, node) in robot.graph.nodes()[1..].iter().enumerate() {
            let h = robot.actuator_hinge[node.actuator.expect("joint nodes are actuated")];
            put(&mut self.obs, &mut at, &[sim.q(h), sim.qdot(h)]);
            if contact {
                put(&mut self.obs, &mut at, &self.cfrc[self.node_link[i]]);
            }
        }
        debug_assert_eq!(at, self.obs.len(), "locomotion observation layout");
    }
}

impl Env for Locomotion {
    env_common!();

    fn kind(&self) -> EnvKind {
        EnvKind::Locomotion
    }
    fn obs_set(&self) -> ObsSet {
        self.obs_set
    }

    fn reward_terms(&self) -> Vec<(&'static str, f32)> {
        self.terms.clone()
    }

    fn reset(&mut self, seed: u64) {
        let mut rng = Rng::new(derive_seed(seed, &[0x4c4f_434f]));
        // As NerveNet, re-sample until the start is healthy (bounded).
        for _ in 0..100 {
            let init = self.sample_init(&mut rng);
            self.core.rebuild(&init);
            self.cfrc.iter_mut().for_each(|w| *w = [0.0; 6]);
            self.write_obs();
            if self.healthy() {
                return;
            }
        }
    }

    fn step(&mut self, action: &[f32]) -> Result<StepOutcome, EnvError> {
        let (link, f) = self.main;
        let cfrc = (self.cfg.contact_cost > 0.0).then_some(&mut self.cfrc[..]);
        let walked = self
            .core
            .walk(action, cfrc, |sim| sim.point_world(link, f.pos)[0])?;
        let w = match walked {
            Ok(w) => w,
            Err(diverged) => return Ok(diverged),
        };
        self.write_obs();
        let healthy = self.healthy();
        let c = &self.cfg;
        let survive = if healthy { c.healthy_reward } else { 0.0 };
        let reward =
            c.forward_weight * w.forward - c.ctrl_cost * w.ctrl - c.contact_cost * w.contact
                + survive;
        self.terms = vec![
            ("reward_forward", c.forward_weight * w.forward),
            ("reward_ctrl", -c.ctrl_cost * w.ctrl),
            ("reward_contact", -c.contact_cost * w.contact),
            ("reward_survive", survive),
        ];
        let terminated = c.terminate_when_unhealthy && !healthy;
        Ok(self.core.finish(reward, terminated, c.max_steps))
    }

    fn task_metric(&self) -> f32 {
        self.main_x()
    }
}
