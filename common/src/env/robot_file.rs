//! Robots given by file (`--robot PATH`): loaded once per process and kept for its lifetime, so
//! an [`super::EnvSpec`] can refer to one by a `&'static` and stay `Copy`.
//!
//! A file is recognised as one of the shipped robots by its exact text, which picks that
//! robot's task defaults ([`Preset`]); any other file gets the documented generic defaults.

use crate::robot::{Robot, RobotError, centipede_xml};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Arc, Mutex, OnceLock};

/// Gymnasium v5's `ant.xml`, `half_cheetah.xml`, `hopper.xml` and `walker2d_v5.xml`, unchanged.
pub const ANT_XML: &str = include_str!("../../assets/ant.xml");
pub const HALF_CHEETAH_XML: &str = include_str!("../../assets/half_cheetah.xml");
pub const HOPPER_XML: &str = include_str!("../../assets/hopper.xml");
pub const WALKER2D_XML: &str = include_str!("../../assets/walker2d.xml");

/// Whose task defaults a robot file gets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Preset {
    Ant,
    HalfCheetah,
    Hopper,
    Walker2d,
    /// NerveNet's centipede with this many legs (our generator's text).
    Centipede(usize),
    /// The PR2 arm (`pr2.xml`).
    Pr2,
    Generic,
}

impl Preset {
    /// The preset of an MJCF text.
    pub fn of(text: &str) -> Preset {
        let shipped = [
            (ANT_XML, Preset::Ant),
            (HALF_CHEETAH_XML, Preset::HalfCheetah),
            (HOPPER_XML, Preset::Hopper),
            (WALKER2D_XML, Preset::Walker2d),
            (crate::robot::PR2_XML, Preset::Pr2),
            (crate::robot::CENTIPEDE_XML, Preset::Centipede(6)),
        ];
        if let Some((_, p)) = shipped.iter().find(|(t, _)| *t == text) {
            return *p;
        }
        let legs = text.matches("<body name=\"legbody_").count();
        if legs >= 2 && legs.is_multiple_of(2) && centipede_xml(legs) == text {
            return Preset::Centipede(legs);
        }
        Preset::Generic
    }

    pub fn name(self) -> String {
        match self {
            Preset::Ant => "ant".into(),
            Preset::HalfCheetah => "half_cheetah".into(),
            Preset::Hopper => "hopper".into(),
            Preset::Walker2d => "walker2d".into(),
            Preset::Centipede(n) => format!("centipede{n}"),
            Preset::Pr2 => "pr2".into(),
            Preset::Generic => "generic".into(),
        }
    }
}

/// A robot loaded from a file, with the preset its text selects.
#[derive(Debug)]
pub struct RobotFile {
    /// The path as given.
    pub path: String,
    /// The MJCF text it was loaded from (MuJoCo's renderer loads the same model).
    pub text: String,
    pub robot: Arc<Robot>,
    pub preset: Preset,
}

static LOADED: OnceLock<Mutex<BTreeMap<String, &'static RobotFile>>> = OnceLock::new();

/// Loads `path` (once per process; later calls return the same robot).
pub fn load(path: &Path) -> Result<&'static RobotFile, RobotError> {
    let key = path.display().to_string();
    let map = LOADED.get_or_init(Default::default);
    if let Some(r) = map.lock().unwrap_or_else(|e| e.into_inner()).get(&key) {
        return Ok(r);
    }
    let text = std::fs::read_to_string(path).map_err(|err| {
        RobotError::Mjcf(crate::robot::MjcfError::Read {
            path: key.clone(),
            err,
        })
    })?;
    let robot = Robot::from_mjcf(&text, &key)?;
    let preset = Preset::of(&text);
    Ok(intern(key, text, robot, preset))
}

/// The shipped ant, which `--task locomotion` runs without `--robot`.
pub fn default_locomotion() -> &'static RobotFile {
    builtin("common/assets/ant.xml", ANT_XML)
}

/// The PR2 arm, which `--task reach` runs without `--robot`.
pub fn default_reach() -> &'static RobotFile {
    builtin("common/assets/pr2.xml", crate::robot::PR2_XML)
}

/// Every robot shipped in `common/assets/` beyond pr2 and centipede (which have their own
/// tasks): Gymnasium's four and the centipedes with 4, 8 and 12 legs, from their embedded or
/// generated text (the same bytes as the files).
pub fn shipped() -> Vec<&'static RobotFile> {
    let mut out: Vec<&'static RobotFile> = [
        ("common/assets/ant.xml", ANT_XML),
        ("common/assets/half_cheetah.xml", HALF_CHEETAH_XML),
        ("common/assets/hopper.xml", HOPPER_XML),
        ("common/assets/walker2d.xml", WALKER2D_XML),
    ]
    .into_iter()
    .map(|(label, text)| builtin(label, text))
    .collect();
    for legs in [4, 8, 12] {
        let label = format!("common/assets/centipede{legs}.xml");
        out.push(builtin(&label, &centipede_xml(legs)));
    }
    out
}

fn builtin(label: &str, text: &str) -> &'static RobotFile {
    let map = LOADED.get_or_init(Default::default);
    if let Some(r) = map.lock().unwrap_or_else(|e| e.into_inner()).get(label) {
        return r;
    }
    let robot = Robot::from_mjcf(text, label).expect("the shipped robots are valid");
    intern(label.to_string(), text.to_string(), robot, Preset::of(text))
}

fn intern(key: String, text: String, robot: Robot, preset: Preset) -> &'static RobotFile {
    let map = LOADED.get_or_init(Default::default);
    let mut guard = map.lock().unwrap_or_else(|e| e.into_inner());
    guard.entry(key.clone()).or_insert_with(|| {
        Box::leak(Box::new(RobotFile {
            path: key,
            text,
            robot: Arc::new(robot),
            preset,
        }))
    })
}
