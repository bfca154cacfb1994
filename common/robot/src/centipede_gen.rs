//! NerveNet's centipede family as MJCF, following NerveNet's `centipede_generator.py`.
//!
//! `legs` legs on `ceil(legs / 2)` sphere torsos in a chain along +x; leg 2k is on torso k's
//! left (−y), leg 2k + 1 on its right. Each torso after the first hangs from the previous one by
//! a yaw hinge `body_k` and a pitch hinge `bodyupdown_k` at its back. Every number (densities,
//! friction, armature, damping, gears, ranges) and the actuator order are NerveNet's: each leg's
//! hip and ankle in leg order, and after every odd leg i > 1 the body joints of torso
//! (i − 1) / 2. So an even-legged centipede has 3·legs − 2 actuators (CentipedeSix: 16), and
//! CentipedeSix generated here is `centipede.xml` element for element (checked by a test).

use std::fmt::Write;

/// The MJCF text of NerveNet's centipede with `legs` legs (even, at least 2).
pub fn centipede_xml(legs: usize) -> String {
    let torsos = legs.div_ceil(2);
    let mut x = String::new();
    let _ = writeln!(
        x,
        "<!-- NerveNet's centipede with {legs} legs, written by ganglion's generator\n     \
         (common/src/robot/centipede_gen.rs), which follows NerveNet's\n     \
         environments/centipede_generator.py. -->"
    );
    let _ = writeln!(x, "<mujoco model=\"centipede_{legs}\">");
    x.push_str(HEADER);
    let _ = writeln!(x, "  <worldbody>");
    x.push_str("    <geom name=\"floor\" type=\"plane\" pos=\"0 0 0\" size=\"40 40 40\" conaffinity=\"1\" condim=\"3\" rgba=\"0.8 0.9 0.8 1\"/>\n");
    for k in 0..torsos {
        torso(&mut x, k, legs);
    }
    for k in (0..torsos).rev() {
        let _ = writeln!(x, "{}</body>", indent(k));
    }
    let _ = writeln!(x, "  </worldbody>\n\n  <actuator>");
    for i in 0..legs {
        let hip = if i.is_multiple_of(2) {
            "lefthip"
        } else {
            "righthip"
        };
        motor(&mut x, &format!("{hip}_{i}"), 150);
        motor(&mut x, &format!("ankle_{i}"), 150);
        if i % 2 == 1 && i > 1 {
            let k = (i - 1) / 2;
            motor(&mut x, &format!("body_{k}"), 100);
            motor(&mut x, &format!("bodyupdown_{k}"), 100);
        }
    }
    let _ = writeln!(x, "  </actuator>\n</mujoco>");
    x
}

const HEADER: &str = r#"  <compiler angle="degree" coordinate="local" inertiafromgeom="true"/>
  <option integrator="RK4" timestep="0.01"/>

  <default>
    <joint armature="1" damping="1" limited="true"/>
    <geom conaffinity="0" condim="3" density="25.0" friction="1.5 0.1 0.1" margin="0.01" rgba="0.8 0.6 0.4 1"/>
  </default>

"#;

fn indent(k: usize) -> String {
    " ".repeat(4 + 2 * k)
}

/// Opens torso `k` (left open: the next torso nests inside it) with its joints and legs.
fn torso(x: &mut String, k: usize, legs: usize) {
    let pad = indent(k);
    let pos = if k == 0 { "0 0 0.75" } else { "0.5 0 0" };
    let _ = writeln!(x, "{pad}<body name=\"torso_{k}\" pos=\"{pos}\">");
    let _ = writeln!(
        x,
        "{pad}  <geom name=\"torsoGeom_{k}\" type=\"sphere\" pos=\"0 0 0\" size=\"0.25\" density=\"100\"/>"
    );
    if k == 0 {
        let _ = writeln!(
            x,
            "{pad}  <joint name=\"root\" type=\"free\" pos=\"0 0 0\" armature=\"0\" damping=\"0\" limited=\"false\"/>"
        );
    } else {
        let _ = writeln!(
            x,
            "{pad}  <joint name=\"body_{k}\" type=\"hinge\" axis=\"0 0 1\" pos=\"-0.25 0 0\" range=\"-20 20\"/>"
        );
        let _ = writeln!(
            x,
            "{pad}  <joint name=\"bodyupdown_{k}\" type=\"hinge\" axis=\"0 1 0\" pos=\"-0.25 0 0\" range=\"-10 30\"/>"
        );
    }
    for i in [2 * k, 2 * k + 1].into_iter().filter(|&i| i < legs) {
        leg(x, &pad, i);
    }
}

fn leg(x: &mut String, pad: &str, i: usize) {
    let left = i.is_multiple_of(2);
    let (y, hip, ankle_axis) = if left {
        ("-", "lefthip", "1 0 0")
    } else {
        ("", "righthip", "-1 0 0")
    };
    let _ = writeln!(x, "{pad}  <body name=\"legbody_{i}\" pos=\"0 {y}0.28 0\">");
    let _ = writeln!(
        x,
        "{pad}    <joint name=\"{hip}_{i}\" type=\"hinge\" axis=\"0 0 1\" pos=\"0 0 0\" range=\"-40 40\"/>"
    );
    let _ = writeln!(
        x,
        "{pad}    <geom name=\"legGeom_{i}\" type=\"capsule\" fromto=\"0 0 0 0 {y}0.28 0\" size=\"0.08\" rgba=\".08 .5 .3 1\"/>"
    );
    let _ = writeln!(
        x,
        "{pad}    <body name=\"frontFoot_{i}\" pos=\"0 {y}0.28 0\">"
    );
    let _ = writeln!(
        x,
        "{pad}      <joint name=\"ankle_{i}\" type=\"hinge\" axis=\"{ankle_axis}\" pos=\"0 0 0\" range=\"30 100\"/>"
    );
    let _ = writeln!(
        x,
        "{pad}      <geom name=\"ankleGeom_{i}\" type=\"capsule\" fromto=\"0 0 0 0 {y}0.6 0\" size=\"0.08\" rgba=\".08 .5 .3 1\"/>"
    );
    let _ = writeln!(x, "{pad}    </body>");
    let _ = writeln!(x, "{pad}  </body>");
}

fn motor(x: &mut String, joint: &str, gear: u32) {
    let _ = writeln!(
        x,
        "    <motor joint=\"{joint}\" gear=\"{gear}\" ctrlrange=\"-1 1\" ctrllimited=\"true\"/>"
    );
}
