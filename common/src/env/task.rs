//! The `[task]` table of a run's `config.toml`: overrides of the generic tasks' settings.
//!
//! Every key is optional; an absent key keeps the robot's default ([`LocomotionConfig`]'s
//! Gymnasium v5 or NerveNet presets, or the generic defaults). The table holds only what the
//! user set, so a run's `config.toml` says which settings departed from the defaults. The
//! built-in `pr2` and `centipede` tasks take no table: they are fixed presets (run `reach` or
//! `locomotion` on their robot files to change them).

use super::{EnvKind, LocomotionConfig, ReachConfig};
use serde::{Deserialize, Serialize};
use std::sync::{Mutex, OnceLock};

/// `[task]`: what a run changes of its task's defaults.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskTable {
    /// locomotion: the body whose forward (x) velocity is rewarded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub main_body: Option<String>,
    /// locomotion: the weight of the forward velocity ([0, 100]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub forward_weight: Option<f32>,
    /// Both tasks: the weight of Σa² ([0, 100]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ctrl_cost: Option<f32>,
    /// locomotion: the weight of the clipped contact wrenches ([0, 100]; 0 also leaves them
    /// out of the observation).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contact_cost: Option<f32>,
    /// locomotion: the reward per healthy step ([0, 100]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub healthy_reward: Option<f32>,
    /// locomotion: end the episode when unhealthy.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub terminate_when_unhealthy: Option<bool>,
    /// locomotion: the bodies whose height must stay inside `healthy_z`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub health_bodies: Option<Vec<String>>,
    /// locomotion: [low, high] bounds of the health bodies' height, m (low < high).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub healthy_z: Option<[f32; 2]>,
    /// locomotion: [low, high] bounds of a planar root's hinge angle, radians.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub healthy_angle: Option<[f32; 2]>,
    /// locomotion: half-width of the initial-state noise ([0, 10]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reset_noise: Option<f64>,
    /// Both tasks: physics steps per env step ([1, 1000]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame_skip: Option<usize>,
    /// Both tasks: env steps per episode ([1, 100000]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_steps: Option<usize>,
}

fn weight(key: &str, v: Option<f32>) -> Result<(), String> {
    match v {
        Some(x) if !(0.0..=100.0).contains(&x) => {
            Err(format!("task.{key} = {x} is out of range [0, 100]"))
        }
        _ => Ok(()),
    }
}

fn count(key: &str, v: Option<usize>, max: usize) -> Result<(), String> {
    match v {
        Some(n) if !(1..=max).contains(&n) => {
            Err(format!("task.{key} = {n} is out of range [1, {max}]"))
        }
        _ => Ok(()),
    }
}

fn bounds(key: &str, v: Option<[f32; 2]>) -> Result<(), String> {
    match v {
        Some([lo, hi]) if lo.is_nan() || hi.is_nan() || lo >= hi => Err(format!(
            "task.{key} = [{lo}, {hi}] must be [low, high] with low < high"
        )),
        _ => Ok(()),
    }
}

/// Validated tables hold no NaN (every float key is range-checked), so equality is total.
impl Eq for TaskTable {}

impl TaskTable {
    pub fn is_empty(&self) -> bool {
        *self == TaskTable::default()
    }

    /// Checks the ranges, and that every key set applies to `kind`.
    pub fn validate(&self, kind: EnvKind) -> Result<(), String> {
        weight("forward_weight", self.forward_weight)?;
        weight("ctrl_cost", self.ctrl_cost)?;
        weight("contact_cost", self.contact_cost)?;
        weight("healthy_reward", self.healthy_reward)?;
        bounds("healthy_z", self.healthy_z)?;
        bounds("healthy_angle", self.healthy_angle)?;
        if let Some(x) = self.reset_noise.filter(|x| !(0.0..=10.0).contains(x)) {
            return Err(format!("task.reset_noise = {x} is out of range [0, 10]"));
        }
        count("frame_skip", self.frame_skip, 1000)?;
        count("max_steps", self.max_steps, 100_000)?;
        if self.health_bodies.as_ref().is_some_and(Vec::is_empty) {
            return Err("task.health_bodies is empty (name at least one body)".into());
        }
        let locomotion_only = [
            ("main_body", self.main_body.is_some()),
            ("forward_weight", self.forward_weight.is_some()),
            ("contact_cost", self.contact_cost.is_some()),
            ("healthy_reward", self.healthy_reward.is_some()),
            (
                "terminate_when_unhealthy",
                self.terminate_when_unhealthy.is_some(),
            ),
            ("health_bodies", self.health_bodies.is_some()),
            ("healthy_z", self.healthy_z.is_some()),
            ("healthy_angle", self.healthy_angle.is_some()),
            ("reset_noise", self.reset_noise.is_some()),
        ];
        match kind {
            EnvKind::Locomotion => Ok(()),
            EnvKind::Reach => match locomotion_only.iter().find(|(_, set)| *set) {
                Some((key, _)) => Err(format!(
                    "task.{key} is a locomotion setting; reach takes ctrl_cost, frame_skip and max_steps"
                )),
                None => Ok(()),
            },
            EnvKind::Pr2 | EnvKind::Centipede if !self.is_empty() => Err(format!(
                "{kind} is a fixed preset and takes no [task] table; run {} on its robot file to change its settings",
                if kind == EnvKind::Pr2 {
                    "--task reach"
                } else {
                    "--task locomotion"
                }
            )),
            EnvKind::Pr2 | EnvKind::Centipede => Ok(()),
        }
    }

    /// `cfg` with this table's keys applied.
    pub fn locomotion(&self, mut cfg: LocomotionConfig) -> LocomotionConfig {
        let set = |dst: &mut f32, v: Option<f32>| *dst = v.unwrap_or(*dst);
        set(&mut cfg.forward_weight, self.forward_weight);
        set(&mut cfg.ctrl_cost, self.ctrl_cost);
        set(&mut cfg.contact_cost, self.contact_cost);
        set(&mut cfg.healthy_reward, self.healthy_reward);
        if let Some(b) = &self.main_body {
            cfg.main_body = b.clone();
        }
        if let Some(b) = &self.health_bodies {
            cfg.health_bodies = b.clone();
        }
        if let Some([lo, hi]) = self.healthy_z {
            cfg.healthy_z = (lo, hi);
        }
        if let Some([lo, hi]) = self.healthy_angle {
            cfg.healthy_angle = Some((lo, hi));
        }
        cfg.terminate_when_unhealthy = self
            .terminate_when_unhealthy
            .unwrap_or(cfg.terminate_when_unhealthy);
        cfg.reset_noise = self.reset_noise.unwrap_or(cfg.reset_noise);
        cfg.frame_skip = self.frame_skip.unwrap_or(cfg.frame_skip);
        cfg.max_steps = self.max_steps.unwrap_or(cfg.max_steps);
        cfg
    }

    /// `cfg` with this table's keys applied (reach).
    pub fn reach(&self, cfg: ReachConfig) -> ReachConfig {
        ReachConfig {
            ctrl_cost_weight: self.ctrl_cost.unwrap_or(cfg.ctrl_cost_weight),
            max_steps: self.max_steps.unwrap_or(cfg.max_steps),
            frame_skip: self.frame_skip.or(cfg.frame_skip),
            ..cfg
        }
    }

    /// This table for the lifetime of the process, so an `EnvSpec` can refer to it and stay
    /// `Copy`; equal tables share one copy.
    pub fn intern(self) -> &'static TaskTable {
        static TABLES: OnceLock<Mutex<Vec<&'static TaskTable>>> = OnceLock::new();
        let mut tables = TABLES
            .get_or_init(Default::default)
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        if let Some(t) = tables.iter().find(|t| ***t == self) {
            return t;
        }
        let t: &'static TaskTable = Box::leak(Box::new(self));
        tables.push(t);
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<TaskTable, String> {
        toml::from_str(text).map_err(|e| e.to_string())
    }

    #[test]
    fn keys_are_checked_by_name_and_range() {
        assert!(parse("ctrl_cost = 0.2\nmax_steps = 500").is_ok());
        assert!(parse("ctrl_kost = 0.2").unwrap_err().contains("ctrl_kost"));
        let t = parse("ctrl_cost = 1e300").unwrap();
        assert!(t.validate(EnvKind::Locomotion).is_err());
        let t = parse("healthy_z = [1.0, 0.5]").unwrap();
        assert!(
            t.validate(EnvKind::Locomotion)
                .unwrap_err()
                .contains("healthy_z")
        );
        let t = parse("frame_skip = 0").unwrap();
        assert!(
            t.validate(EnvKind::Reach)
                .unwrap_err()
                .contains("frame_skip")
        );
    }

    #[test]
    fn keys_must_fit_the_task() {
        let t = parse("healthy_reward = 0.5").unwrap();
        assert!(t.validate(EnvKind::Locomotion).is_ok());
        assert!(
            t.validate(EnvKind::Reach)
                .unwrap_err()
                .contains("healthy_reward")
        );
        assert!(
            t.validate(EnvKind::Pr2)
                .unwrap_err()
                .contains("--task reach")
        );
        assert!(TaskTable::default().validate(EnvKind::Centipede).is_ok());
    }

    #[test]
    fn an_empty_table_changes_nothing() {
        let r = crate::robot::Robot::from_mjcf(super::super::robot_file::HOPPER_XML, "hopper.xml");
        let r = r.expect("hopper loads");
        let base = LocomotionConfig::for_robot(&r, super::super::Preset::Hopper);
        let same = TaskTable::default().locomotion(base.clone());
        assert_eq!(format!("{base:?}"), format!("{same:?}"));
        let t = parse("ctrl_cost = 0.25\nhealthy_z = [0.5, 3.0]\nmax_steps = 200").unwrap();
        let c = t.locomotion(base);
        assert_eq!(
            (c.ctrl_cost, c.healthy_z, c.max_steps),
            (0.25, (0.5, 3.0), 200)
        );
    }

    #[test]
    fn interned_tables_are_shared() {
        let a = parse("ctrl_cost = 0.3").unwrap().intern();
        let b = parse("ctrl_cost = 0.3").unwrap().intern();
        assert!(std::ptr::eq(a, b));
    }
}
