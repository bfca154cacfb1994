//! MJCF errors are one clear line naming the file and, where possible, the line and element.

use ganglion_common::robot::{Robot, RobotError};
use std::path::Path;

fn check(xml: &str, expected: &[&str]) {
    let err = Robot::from_mjcf(xml, "bad.xml")
        .expect_err("must be refused")
        .to_string();
    assert!(!err.contains('\n'), "error spans lines: {err}");
    assert!(
        err.starts_with("bad.xml"),
        "error does not name the file: {err}"
    );
    for e in expected {
        assert!(err.contains(e), "error '{err}' lacks '{e}'");
    }
}

#[test]
fn missing_file_names_the_path() {
    let err = Robot::load(Path::new("/nonexistent/robot.xml"))
        .expect_err("missing")
        .to_string();
    assert!(
        err.contains("/nonexistent/robot.xml") && err.contains("cannot read"),
        "{err}"
    );
}

#[test]
fn malformed_xml_names_the_position() {
    check(
        "<mujoco>\n  <worldbody>\n</mujoco>",
        &["malformed XML", "3:"],
    );
}

#[test]
fn unsupported_element_names_line_and_element() {
    check(
        "<mujoco>\n  <worldbody>\n    <body name=\"a\">\n      <camera name=\"c\"/>\n    </body>\n  </worldbody>\n</mujoco>",
        &["bad.xml:4", "<camera>", "unsupported element"],
    );
}

#[test]
fn joint_without_body_is_refused() {
    check(
        "<mujoco>\n  <worldbody>\n    <joint name=\"j\" type=\"hinge\"/>\n  </worldbody>\n</mujoco>",
        &["bad.xml:3", "<joint>", "inside a <body>"],
    );
}

#[test]
fn unsupported_attribute_and_bad_values_are_refused() {
    check(
        "<mujoco>\n<worldbody><body><joint name=\"j\" stiffness=\"3\"/></body></worldbody>\n</mujoco>",
        &["bad.xml:2", "unsupported attribute 'stiffness'"],
    );
    check(
        "<mujoco>\n<worldbody><body><joint name=\"j\" limited=\"true\" range=\"1 x\"/></body></worldbody>\n</mujoco>",
        &["attribute 'range'"],
    );
    check(
        "<mujoco><worldbody><body><joint name=\"j\"/><geom size=\"0.1\"/></body></worldbody>\n<actuator><motor joint=\"k\"/></actuator></mujoco>",
        &["bad.xml:2", "unknown joint 'k'"],
    );
}

#[test]
fn a_model_without_motors_is_refused() {
    let err = Robot::from_mjcf(
        "<mujoco><worldbody><body><joint/><geom size=\"0.1\"/></body></worldbody></mujoco>",
        "m.xml",
    )
    .expect_err("no motors");
    assert!(matches!(err, RobotError::Invalid { .. }), "{err}");
    assert!(err.to_string().starts_with("m.xml: no <motor>"), "{err}");
}

#[test]
fn the_shipped_assets_load_from_disk() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
    let pr2 = Robot::load(&dir.join("pr2.xml")).expect("pr2.xml loads");
    assert_eq!(pr2.model.actuators.len(), 7);
    assert_eq!(pr2.model.gravity, [0.0; 3]);
    let cen = Robot::load(&dir.join("centipede.xml")).expect("centipede.xml loads");
    assert_eq!(cen.model.actuators.len(), 16);
    assert!(
        cen.model
            .joints
            .iter()
            .all(|j| j.kind != ganglion_common::robot::JointKind::Hinge || j.armature == 1.0)
    );
}
