//! Centipede: NerveNet's CentipedeSix walker, rewarded for forward speed of its front torso.

use super::core::{Core, env_common, put};
use super::{Env, EnvError, EnvKind, ObsLayout, ObsSet, StepOutcome};
use crate::rng::{Rng, derive_seed};
use crate::robot::{FrictionRule, JointGraph, NodeType, Pose3, Robot, SimInit, SimSettings};
use std::sync::Arc;

/// Settings of the walker task; the defaults are NerveNet's for six legs.
#[derive(Clone, Debug)]
pub struct CentipedeConfig {
    /// Control cost coefficient, 0.5·4/legs (default 1/3).
    pub ctrl_cost_coeff: f32,
    /// Contact cost coefficient, 0.5e-3·4/legs (default 3.333e-4).
    pub contact_cost_coeff: f32,
    /// Reward per step alive (default 1).
    pub survive_reward: f32,
    /// Env steps per episode (default 1000).
    pub max_steps: usize,
    /// rapier solver iterations per 0.01 s step (default 1, chosen by the speed target).
    pub solver_iterations: usize,
}

impl Default for CentipedeConfig {
    fn default() -> Self {
        CentipedeConfig {
            ctrl_cost_coeff: 0.5 * 4.0 / 6.0,
            contact_cost_coeff: 0.5e-3 * 4.0 / 6.0,
            survive_reward: 1.0,
            max_steps: 1000,
            solver_iterations: 1,
        }
    }
}

const FRAME_SKIP: usize = 5;
/// Torso heights outside this band end the episode (NerveNet).
const Z_BAND: (f32, f32) = (0.35, 1.15);
/// Neighbouring torsos further apart than this sideways end the episode (NerveNet).
const MAX_DY: f32 = 0.45;

pub struct Centipede {
    cfg: CentipedeConfig,
    core: Core,
    layout: ObsLayout,
    /// Articulation links of torso_0, torso_1, … (front torso last).
    torsos: Vec<usize>,
    /// For each joint node, the link of the body that contains its hinge.
    node_body_link: Vec<usize>,
    /// Contact wrenches per link from the last step, clipped to ±1.
    cfrc: Vec<[f32; 6]>,
    obs: Vec<f32>,
}

impl Centipede {
    pub fn new(cfg: CentipedeConfig) -> Self {
        let robot = Arc::new(Robot::centipede());
        let model = &robot.model;
        let torsos: Vec<usize> = (0..)
            .map_while(|k| model.body_by_name(&format!("torso_{k}")))
            .map(|b| robot.link_of_body(b).expect("torso on a link").0)
            .collect();
        let node_body_link = robot.graph.nodes()[1..]
            .iter()
            .map(|n| {
                let j = n.joint.expect("joint node");
                robot
                    .link_of_body(model.joints[j].body)
                    .expect("body on a link")
                    .0
            })
            .collect();
        let layout = ObsLayout::new(&robot.graph, |id| {
            match robot.graph.nodes()[id.index()].ty {
                NodeType::Root => vec![
                    ("z", 1),
                    ("quat_wxyz", 4),
                    ("linvel", 3),
                    ("angvel_local", 3),
                    ("cfrc", 6),
                ],
                NodeType::Joint => vec![("angle", 1), ("velocity", 1), ("cfrc", 6)],
            }
        });
        let settings = SimSettings {
            dt: model.timestep as f32,
            solver_iterations: cfg.solver_iterations,
            friction: FrictionRule::Average,
        };
        let n_links = robot.articulation.links.len();
        let obs = vec![0.0; layout.dim];
        let core = Core::new(robot, settings, FRAME_SKIP);
        let mut env = Centipede {
            cfg,
            core,
            layout,
            torsos,
            node_body_link,
            cfrc: vec![[0.0; 6]; n_links],
            obs,
        };
        env.write_obs();
        env
    }

    /// x of the front torso's centre of mass.
    pub fn front_x(&self) -> f32 {
        self.core.sim.link_com(*self.torsos.last().expect("torsos"))[0]
    }

    /// Torso centre positions, back to front.
    pub fn torso_positions(&self) -> Vec<[f32; 3]> {
        self.torsos
            .iter()
            .map(|&l| self.core.sim.link_pose(l).pos)
            .collect()
    }

    /// NerveNet's health check: torsos within the height band and roughly in line.
    pub fn healthy(&self) -> bool {
        let p = self.torso_positions();
        p.iter().all(|t| t[2] > Z_BAND.0 && t[2] < Z_BAND.1)
            && p.windows(2).all(|w| (w[1][1] - w[0][1]).abs() < MAX_DY)
    }

    /// Starts an episode from an explicit initial state (for tests).
    pub fn reset_to(&mut self, init: &SimInit) {
        self.core.rebuild(init);
        self.cfrc.iter_mut().for_each(|w| *w = [0.0; 6]);
        self.write_obs();
    }

    /// After [`Env::set_mujoco_state`]: no contact yet, and the observation of the new state.
    fn state_was_set(&mut self) {
        self.cfrc.iter_mut().for_each(|w| *w = [0.0; 6]);
        self.write_obs();
    }

    fn sample_init(&self, rng: &mut Rng) -> SimInit {
        let robot = &self.core.robot;
        let n = robot.hinges.len();
        let rest_q = robot.rest_q();
        let q = (0..n)
            .map(|h| {
                let r = self.core.hinge_range(h);
                let rest = rest_q[h];
                let name = &robot.model.joints[robot.hinges[h]].name;
                let noisy = if name.starts_with("bodyupdown") {
                    rng.uniform(-0.05, 0.05)
                } else {
                    rest + rng.uniform(-0.1, 0.1)
                };
                noisy.clamp(r[0], r[1])
            })
            .collect();
        let pos: [f64; 3] = std::array::from_fn(|_| rng.uniform(-0.1, 0.1));
        let mut quat = [1.0, 0.0, 0.0, 0.0].map(|c: f64| c + rng.uniform(-0.1, 0.1));
        quat[2] = rng.uniform(-0.05, 0.05);
        let root_vel = std::array::from_fn(|_| 0.1 * rng.normal());
        let qdot = (0..n).map(|_| 0.1 * rng.normal()).collect();
        SimInit {
            q,
            qdot,
            root_pos_offset: pos,
            root_rot: Some(quat),
            root_vel,
        }
    }

    fn write_obs(&mut self) {
        let robot = self.core.robot.clone();
        let sim = &self.core.sim;
        let root = sim.link_pose(0);
        let (lin, ang) = sim.root_velocity();
        let [x, y, z, w] = root.rot;
        // Angular velocity in the root frame, as MuJoCo's free-joint qvel.
        let ang_local = rotate_inv([x, y, z, w], ang);
        let mut at = 0;
        put(&mut self.obs, &mut at, &[root.pos[2], w, x, y, z]);
        put(&mut self.obs, &mut at, &lin);
        put(&mut self.obs, &mut at, &ang_local);
        put(&mut self.obs, &mut at, &self.cfrc[0]);
        for (i, node) in robot.graph.nodes()[1..].iter().enumerate() {
            let h = robot.actuator_hinge[node.actuator.expect("joint nodes are actuated")];
            put(&mut self.obs, &mut at, &[sim.q(h), sim.qdot(h)]);
            put(&mut self.obs, &mut at, &self.cfrc[self.node_body_link[i]]);
        }
    }
}

/// Rotates `v` by the inverse of unit quaternion `q` = (x, y, z, w).
pub(crate) fn rotate_inv(q: [f32; 4], v: [f32; 3]) -> [f32; 3] {
    let [x, y, z, w] = q;
    let (qx, qy, qz) = (-x, -y, -z);
    // v' = v + 2w(u × v) + 2u × (u × v), u = (qx, qy, qz)
    let c1 = [
        qy * v[2] - qz * v[1],
        qz * v[0] - qx * v[2],
        qx * v[1] - qy * v[0],
    ];
    let c2 = [
        qy * c1[2] - qz * c1[1],
        qz * c1[0] - qx * c1[2],
        qx * c1[1] - qy * c1[0],
    ];
    [
        v[0] + 2.0 * (w * c1[0] + c2[0]),
        v[1] + 2.0 * (w * c1[1] + c2[1]),
        v[2] + 2.0 * (w * c1[2] + c2[2]),
    ]
}

impl Env for Centipede {
    env_common!();

    fn kind(&self) -> EnvKind {
        EnvKind::Centipede
    }

    fn obs_set(&self) -> ObsSet {
        ObsSet::NerveNet
    }

    fn reset(&mut self, seed: u64) {
        let mut rng = Rng::new(derive_seed(seed, &[0x4345_4e54]));
        // NerveNet re-samples until the start passes the health check.
        for _ in 0..100 {
            let init = self.sample_init(&mut rng);
            self.reset_to(&init);
            if self.healthy() {
                return;
            }
        }
    }

    fn step(&mut self, action: &[f32]) -> Result<StepOutcome, EnvError> {
        let front = *self.torsos.last().expect("torsos");
        let walked = self
            .core
            .walk(action, Some(&mut self.cfrc), |sim| sim.link_com(front)[0])?;
        let w = match walked {
            Ok(w) => w,
            Err(diverged) => return Ok(diverged),
        };
        self.write_obs();
        let c = &self.cfg;
        // NerveNet pays the survive reward on every step, the last included.
        let reward = w.forward - c.ctrl_cost_coeff * w.ctrl - c.contact_cost_coeff * w.contact
            + c.survive_reward;
        let terminated = !self.healthy();
        Ok(self.core.finish(reward, terminated, self.cfg.max_steps))
    }

    fn task_metric(&self) -> f32 {
        self.front_x()
    }
}
