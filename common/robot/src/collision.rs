//! Which geoms may touch: MuJoCo's collision filter, on the model alone.
//!
//! MuJoCo (4.0.1, `mj_collision`'s broad phase) checks two geoms only if
//! - they sit on different bodies, and not both on bodies welded to the world;
//! - `(contype₁ & conaffinity₂) || (contype₂ & conaffinity₁)`;
//! - their *weld* bodies differ (a body without joints merges with its parent), and neither
//!   weld is the other's parent weld, unless that parent is the world (`filterparent`, on by
//!   default: `<option><flag>` is refused by the loader, as are `<contact>` pairs and
//!   exclusions).
//!
//! [`collision_pairs`] is that set; the simulator builds colliders from it and holds rapier's
//! own filter to it (`sim/build.rs`), and `describe --json` lists it as `collision_pairs`.

use super::model::Model;

/// The body a body is welded to: itself if it has joints, the world (0) if no body up to
/// the world has any, else the nearest ancestor with joints.
pub fn weld(model: &Model, mut body: usize) -> usize {
    while body != 0 && model.bodies[body].joints.is_empty() {
        body = model.bodies[body].parent.unwrap_or(0);
    }
    body
}

/// Whether MuJoCo's filter lets geoms `a` and `b` touch.
pub fn may_touch(model: &Model, a: usize, b: usize) -> bool {
    let (ga, gb) = (&model.geoms[a], &model.geoms[b]);
    if ga.body == gb.body {
        return false;
    }
    let (wa, wb) = (weld(model, ga.body), weld(model, gb.body));
    if wa == 0 && wb == 0 {
        return false;
    }
    if (ga.contype & gb.conaffinity) == 0 && (gb.contype & ga.conaffinity) == 0 {
        return false;
    }
    if wa == wb {
        return false;
    }
    let parent_weld = |w: usize| weld(model, model.bodies[w].parent.unwrap_or(0));
    let child_of = |c: usize, p: usize| p != 0 && parent_weld(c) == p;
    !(child_of(wa, wb) || child_of(wb, wa))
}

/// Every pair of geoms MuJoCo's filter lets touch, as (lower, higher) geom indices, sorted.
pub fn collision_pairs(model: &Model) -> Vec<(usize, usize)> {
    let n = model.geoms.len();
    (0..n)
        .flat_map(|a| (a + 1..n).map(move |b| (a, b)))
        .filter(|&(a, b)| may_touch(model, a, b))
        .collect()
}

/// A geom's name as MuJoCo's tools show it: its `name`, else `BODY#i`, the 0-based index among
/// all of its body's geoms in file order (the world body is `world`).
pub fn geom_label(model: &Model, g: usize) -> String {
    let geom = &model.geoms[g];
    if geom.named {
        return geom.name.clone();
    }
    let body = &model.bodies[geom.body];
    let i = body.geoms.iter().position(|&x| x == g).unwrap_or(0);
    let name = if geom.body == 0 { "world" } else { &body.name };
    format!("{name}#{i}")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::parse;

    fn labels(xml: &str) -> Vec<(String, String)> {
        let m = parse(xml, "test.xml").expect("parses");
        collision_pairs(&m)
            .into_iter()
            .map(|(a, b)| (geom_label(&m, a), geom_label(&m, b)))
            .collect()
    }

    #[test]
    fn welded_bodies_and_parents_do_not_touch_but_grandparents_do() {
        let xml = r#"<mujoco><worldbody>
            <geom name="floor" type="plane" size="5 5 1"/>
            <body name="a" pos="0 0 1"><joint type="hinge"/><geom type="sphere" size="0.1"/>
              <body name="a_weld"><geom type="sphere" size="0.1"/>
                <body name="b"><joint type="hinge"/><geom type="sphere" size="0.1"/>
                  <body name="c"><joint type="hinge"/><geom name="tip" type="sphere" size="0.1"/></body>
                </body>
              </body>
            </body>
          </worldbody></mujoco>"#;
        let got = labels(xml);
        let want: Vec<(String, String)> = [
            ("floor", "a#0"),
            ("floor", "a_weld#0"),
            ("floor", "b#0"),
            ("floor", "tip"),
            ("a#0", "tip"),
            ("a_weld#0", "tip"),
        ]
        .iter()
        .map(|(x, y)| (x.to_string(), y.to_string()))
        .collect();
        assert_eq!(got, want);
    }

    #[test]
    fn conaffinity_zero_leaves_robot_floor_pairs_only() {
        let xml = r#"<mujoco><worldbody>
            <geom name="floor" type="plane" size="5 5 1" conaffinity="1"/>
            <body name="a" pos="0 0 1"><joint type="hinge"/><geom conaffinity="0" type="sphere" size="0.1"/>
              <body name="b"><joint type="hinge"/>
                <body name="c"><joint type="hinge"/><geom conaffinity="0" type="sphere" size="0.1"/></body>
              </body>
            </body>
          </worldbody></mujoco>"#;
        let got = labels(xml);
        assert_eq!(got.len(), 2, "{got:?}");
        assert!(got.iter().all(|(f, _)| f == "floor"), "{got:?}");
    }
}
