//! The settings of the generic locomotion task, and their defaults per robot: Gymnasium v5's
//! for its four robots, NerveNet's for the centipedes, documented generic ones otherwise.

use super::robot_file::Preset;
use crate::robot::{JointKind, Robot};

/// How the initial velocities are perturbed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum VelNoise {
    /// scale · N(0, 1) (Gymnasium's Ant and HalfCheetah, NerveNet).
    Normal,
    /// U(−scale, scale) (Gymnasium's Hopper and Walker2d).
    Uniform,
}

/// The locomotion task: reward = forward_weight · ẋ(main body) − ctrl_cost · Σa² −
/// contact_cost · Σ clip(cfrc, ±1)² + healthy_reward (while healthy).
#[derive(Clone, Debug)]
pub struct LocomotionConfig {
    /// The body whose x velocity is rewarded (its frame origin, MuJoCo's `xpos`).
    pub main_body: String,
    pub forward_weight: f32,
    pub ctrl_cost: f32,
    /// 0 leaves the contact wrenches out of the observation too.
    pub contact_cost: f32,
    pub healthy_reward: f32,
    /// End the episode when unhealthy (otherwise only the healthy reward stops).
    pub terminate_when_unhealthy: bool,
    /// Bodies whose frame height must stay inside `healthy_z` (default: the main body).
    pub health_bodies: Vec<String>,
    pub healthy_z: (f32, f32),
    /// Bounds of the planar root's hinge angle, radians (free roots: none).
    pub healthy_angle: Option<(f32, f32)>,
    /// Bound on |joint positions and velocities| beyond the root's position (Hopper).
    pub healthy_state_max: Option<f32>,
    /// Bound on the sideways step between consecutive health bodies (NerveNet's centipede).
    pub max_side_step: Option<f32>,
    /// Half-width of the uniform noise on the initial joint positions and free-root pose.
    pub reset_noise: f64,
    pub vel_noise: VelNoise,
    /// Physics steps per env step.
    pub frame_skip: usize,
    /// Env steps per episode (default 1000).
    pub max_steps: usize,
    /// rapier solver iterations per physics step (default 1, as the built-in tasks).
    pub solver_iterations: usize,
    /// The `gymnasium` observation clips qvel to ±this (Gymnasium's Hopper and Walker2d: 10).
    pub qvel_clip: Option<f32>,
}

impl LocomotionConfig {
    /// The defaults for `robot` under `preset`.
    pub fn for_robot(robot: &Robot, preset: Preset) -> Self {
        let main = root_body_name(robot);
        let gym = |ctrl: f32, frame_skip: usize| LocomotionConfig {
            main_body: "torso".into(),
            forward_weight: 1.0,
            ctrl_cost: ctrl,
            contact_cost: 0.0,
            healthy_reward: 1.0,
            terminate_when_unhealthy: true,
            health_bodies: vec!["torso".into()],
            healthy_z: (f32::NEG_INFINITY, f32::INFINITY),
            healthy_angle: None,
            healthy_state_max: None,
            max_side_step: None,
            reset_noise: 5e-3,
            vel_noise: VelNoise::Uniform,
            frame_skip,
            max_steps: 1000,
            solver_iterations: 1,
            qvel_clip: None,
        };
        match preset {
            // Gymnasium v5: ant_v5.py, half_cheetah_v5.py, hopper_v5.py, walker2d_v5.py.
            Preset::Ant => LocomotionConfig {
                contact_cost: 5e-4,
                healthy_z: (0.2, 1.0),
                reset_noise: 0.1,
                vel_noise: VelNoise::Normal,
                ..gym(0.5, 5)
            },
            Preset::HalfCheetah => LocomotionConfig {
                healthy_reward: 0.0,
                terminate_when_unhealthy: false,
                reset_noise: 0.1,
                vel_noise: VelNoise::Normal,
                ..gym(0.1, 5)
            },
            Preset::Hopper => LocomotionConfig {
                healthy_z: (0.7, f32::INFINITY),
                healthy_angle: Some((-0.2, 0.2)),
                healthy_state_max: Some(100.0),
                qvel_clip: Some(10.0),
                ..gym(1e-3, 4)
            },
            Preset::Walker2d => LocomotionConfig {
                healthy_z: (0.8, 2.0),
                healthy_angle: Some((-1.0, 1.0)),
                qvel_clip: Some(10.0),
                ..gym(1e-3, 4)
            },
            // NerveNet's centipede_env.py: coefficients scale with 4 / legs.
            Preset::Centipede(legs) => {
                let torsos = legs.div_ceil(2);
                let names: Vec<String> = (0..torsos).map(|k| format!("torso_{k}")).collect();
                LocomotionConfig {
                    main_body: names.last().cloned().unwrap_or(main),
                    ctrl_cost: 0.5 * 4.0 / legs as f32,
                    contact_cost: 0.5e-3 * 4.0 / legs as f32,
                    health_bodies: names,
                    healthy_z: (0.35, 1.15),
                    max_side_step: Some(0.45),
                    reset_noise: 0.1,
                    vel_noise: VelNoise::Normal,
                    ..gym(0.0, 5)
                }
            }
            Preset::Pr2 | Preset::Generic => Self::generic(robot, main),
        }
    }

    /// Generic defaults: the root body is the main body; ctrl cost 0.1; contact cost 5e-4
    /// on a free base (0 on a planar one); healthy reward 1 while the root's height stays in
    /// [0.5, 2] × its starting height; noise as Gymnasium's Ant; about 0.05 s per env step.
    fn generic(robot: &Robot, main: String) -> Self {
        let z0 = robot
            .model
            .body_by_name(&main)
            .and_then(|b| robot.link_of_body(b))
            .map_or(1.0, |(l, f)| {
                let link = &robot.articulation.links[l];
                crate::robot::Frame::new(link.world_pos0, link.world_rot0).point(f.pos)[2]
            }) as f32;
        let frame_skip = ((0.05 / robot.model.timestep).round() as usize).max(1);
        LocomotionConfig {
            health_bodies: vec![main.clone()],
            main_body: main,
            forward_weight: 1.0,
            ctrl_cost: 0.1,
            contact_cost: if robot.articulation.free_base {
                5e-4
            } else {
                0.0
            },
            healthy_reward: 1.0,
            terminate_when_unhealthy: z0 > 0.0,
            healthy_z: if z0 > 0.0 {
                (0.5 * z0, 2.0 * z0)
            } else {
                (f32::NEG_INFINITY, f32::INFINITY)
            },
            healthy_angle: None,
            healthy_state_max: None,
            max_side_step: None,
            reset_noise: 0.1,
            vel_noise: VelNoise::Normal,
            frame_skip,
            max_steps: 1000,
            solver_iterations: 1,
            qvel_clip: None,
        }
    }
}

/// The root body: the free body, else the first body of `<worldbody>` with joints.
pub fn root_body_name(robot: &Robot) -> String {
    let m = &robot.model;
    let free = m
        .joints
        .iter()
        .find(|j| j.kind == JointKind::Free)
        .map(|j| j.body);
    let planar = m
        .bodies
        .iter()
        .position(|b| b.parent == Some(0) && !b.joints.is_empty());
    free.or(planar)
        .map_or_else(|| "world".into(), |b| m.bodies[b].name.clone())
}
