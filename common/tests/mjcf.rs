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
        "<mujoco>\n  <worldbody>\n    <body name=\"a\">\n      <composite name=\"c\"/>\n    </body>\n  </worldbody>\n</mujoco>",
        &["bad.xml:4", "<composite>", "unsupported element"],
    );
}

#[test]
fn dynamics_we_do_not_simulate_are_refused_with_their_line() {
    let body = "<worldbody>\n<body name=\"b\"><joint name=\"j\"/><geom size=\"0.1\"/></body>\n</worldbody>";
    check(
        &format!("<mujoco>\n{body}\n<equality><weld body1=\"b\"/></equality>\n</mujoco>"),
        &["bad.xml:5", "<equality>", "equality constraints"],
    );
    check(
        &format!(
            "<mujoco>\n{body}\n<contact>\n<exclude body1=\"b\" body2=\"b\"/></contact>\n</mujoco>"
        ),
        &["bad.xml:5", "<contact>", "<exclude>", "not supported"],
    );
    check(
        &format!("<mujoco>\n<option density=\"1.2\"/>\n{body}\n</mujoco>"),
        &["bad.xml:2", "<option>", "fluid drag"],
    );
    check(
        &format!(
            "<mujoco>\n{body}\n<tendon><fixed name=\"t\" stiffness=\"3\"><joint joint=\"j\" coef=\"1\"/></fixed></tendon>\n</mujoco>"
        ),
        &["bad.xml:5", "<fixed>", "stiffness"],
    );
    check(
        &format!("<mujoco>\n{body}\n<actuator>\n<motor tendon=\"t\"/></actuator>\n</mujoco>"),
        &["bad.xml:6", "<motor>", "actuated tendons"],
    );
    check(
        "<mujoco>\n<worldbody>\n<body name=\"b\"><joint name=\"j\"/><geom type=\"ellipsoid\" size=\"0.1 0.2 0.3\"/></body>\n</worldbody>\n</mujoco>",
        &["bad.xml:3", "<geom>", "ellipsoid"],
    );
}

#[test]
fn visual_elements_and_inert_tendons_are_ignored() {
    let xml = "<mujoco>\n<asset><texture name=\"t\" builtin=\"flat\"/><material name=\"m\"/></asset>\n<visual><map znear=\"0.02\"/></visual>\n<worldbody>\n<light pos=\"0 0 1\"/>\n<body name=\"b\"><camera name=\"c\" xyaxes=\"1 0 0 0 0 1\"/><joint name=\"j\"/><geom size=\"0.1\" material=\"m\"/></body>\n</worldbody>\n<tendon><fixed name=\"t\"><joint joint=\"j\" coef=\"1\"/></fixed></tendon>\n<actuator><motor joint=\"j\"/></actuator>\n</mujoco>";
    let r = Robot::from_mjcf(xml, "ok.xml").expect("visual elements are ignored");
    assert_eq!(r.model.actuators.len(), 1);
}

#[test]
fn default_classes_apply_by_class_and_childclass() {
    let xml = r#"<mujoco>
<default>
  <joint damping="1"/>
  <default class="stiff"><joint stiffness="5" damping="2"/></default>
</default>
<worldbody>
  <body name="a" childclass="stiff"><joint name="ja"/><geom size="0.1"/>
    <body name="b"><joint name="jb" class="main"/><geom size="0.1"/></body>
  </body>
  <body name="c"><joint name="jc"/><geom size="0.1"/></body>
</worldbody>
<actuator><motor joint="ja"/></actuator>
</mujoco>"#;
    let m = Robot::from_mjcf(xml, "c.xml").expect("classes").model;
    let j = |n: &str| &m.joints[m.joint_by_name(n).expect("joint")];
    assert_eq!((j("ja").stiffness, j("ja").damping), (5.0, 2.0));
    assert_eq!((j("jb").stiffness, j("jb").damping), (0.0, 1.0));
    assert_eq!((j("jc").stiffness, j("jc").damping), (0.0, 1.0));
    check(
        "<mujoco><worldbody><body><joint class=\"nope\"/></body></worldbody></mujoco>",
        &["unknown default class 'nope'"],
    );
}

#[test]
fn the_five_orientation_forms_agree() {
    // A quarter turn about x, written five ways (degrees, MJCF's default).
    let forms = [
        "quat=\"0.7071067811865476 0.7071067811865476 0 0\"",
        "axisangle=\"1 0 0 90\"",
        "euler=\"90 0 0\"",
        "zaxis=\"0 -1 0\"",
        "xyaxes=\"1 0 0 0 0 1\"",
    ];
    for f in forms {
        let xml = format!(
            "<mujoco><worldbody><body name=\"a\" {f}><joint name=\"j\"/><geom size=\"0.1\"/><body name=\"b\" pos=\"0 0 1\"><geom size=\"0.1\"/></body></body></worldbody><actuator><motor joint=\"j\"/></actuator></mujoco>"
        );
        let r = Robot::from_mjcf(&xml, "o.xml").unwrap_or_else(|e| panic!("{f}: {e}"));
        let b = r.model.body_by_name("b").expect("b");
        let (link, frame) = r.link_of_body(b).expect("on a link");
        let l = &r.articulation.links[link];
        let p = ganglion_common::robot::Frame::new(l.world_pos0, l.world_rot0).point(frame.pos);
        // The child's +z offset turns onto −y.
        for (k, want) in [0.0, -1.0, 0.0].iter().enumerate() {
            assert!((p[k] - want).abs() < 1e-12, "{f}: {p:?}");
        }
    }
    check(
        "<mujoco><worldbody><body quat=\"1 0 0 0\" euler=\"0 0 0\"/></worldbody></mujoco>",
        &["more than one orientation"],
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
        "<mujoco>\n<worldbody><body><joint name=\"j\" springdamper=\"3 1\"/></body></worldbody>\n</mujoco>",
        &["bad.xml:2", "unsupported attribute 'springdamper'"],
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
