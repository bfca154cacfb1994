//! How a [`Model`]'s bodies become rapier multibody links.
//!
//! One rule, applied in document order:
//! - a body without joints is welded into its parent's link (its geoms and sites move with it);
//! - a body with a free joint becomes the dynamic root of the multibody;
//! - a body with n hinges becomes n links: n − 1 massless virtual links, then the body's own, so
//!   that the hinges compose in MJCF order (MuJoCo rotates a body by its joints in sequence);
//! - a fixed-base robot hangs from a fixed `world` link.

use super::model::{JointKind, Model};

/// One rapier multibody link.
#[derive(Clone, Debug)]
pub struct Link {
    /// The body name, or `body:joint` for a virtual link.
    pub name: String,
    /// The model body this link carries; `None` for a virtual link.
    pub body: Option<usize>,
    /// Parent link; `None` for the root.
    pub parent: Option<usize>,
    /// The hinge (model joint index) between this link and its parent.
    pub hinge: Option<usize>,
    /// Hinge anchor in the parent link frame and in this link's frame, metres.
    pub anchor_parent: [f64; 3],
    pub anchor_child: [f64; 3],
    /// Link frame origin in the world at q = 0 (no rotations: MJCF bodies here carry none).
    pub world_pos0: [f64; 3],
    /// Bodies welded into this link, each with its frame's offset in the link frame.
    pub frames: Vec<(usize, [f64; 3])>,
}

/// The link tree of a robot.
#[derive(Clone, Debug)]
pub struct Articulation {
    pub links: Vec<Link>,
    /// Whether the root link is a free (dynamic) base rather than a fixed `world` link.
    pub free_base: bool,
    /// For each model body, the link carrying it and the body frame's offset in that link.
    pub body_link: Vec<Option<(usize, [f64; 3])>>,
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

impl Articulation {
    /// The links with a body of their own, which recordings show: every real link but a fixed
    /// `world` root.
    pub fn shown_links(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.links.len())
            .filter(move |&i| self.links[i].body.is_some() && (i > 0 || self.free_base))
    }

    /// Derives the links of `model`. The caller has checked that at most one free body exists.
    pub fn new(model: &Model) -> Self {
        let free_root = model.bodies.iter().position(|b| {
            b.joints
                .first()
                .is_some_and(|&j| model.joints[j].kind == JointKind::Free)
        });
        let mut art = Articulation {
            links: vec![],
            free_base: free_root.is_some(),
            body_link: vec![None; model.bodies.len()],
        };
        match free_root {
            Some(root) => {
                let pos = model.bodies[root].pos;
                art.links.push(Link {
                    name: model.bodies[root].name.clone(),
                    body: Some(root),
                    parent: None,
                    hinge: None,
                    anchor_parent: [0.0; 3],
                    anchor_child: [0.0; 3],
                    world_pos0: pos,
                    frames: vec![(root, [0.0; 3])],
                });
                art.body_link[root] = Some((0, [0.0; 3]));
                art.children(model, root, 0, [0.0; 3]);
            }
            None => {
                art.links.push(Link {
                    name: "world".into(),
                    body: Some(0),
                    parent: None,
                    hinge: None,
                    anchor_parent: [0.0; 3],
                    anchor_child: [0.0; 3],
                    world_pos0: [0.0; 3],
                    frames: vec![(0, [0.0; 3])],
                });
                art.body_link[0] = Some((0, [0.0; 3]));
                art.children(model, 0, 0, [0.0; 3]);
            }
        }
        art
    }

    fn children(&mut self, model: &Model, body: usize, link: usize, offset: [f64; 3]) {
        for child in 1..model.bodies.len() {
            if model.bodies[child].parent == Some(body) {
                self.body(model, child, link, offset);
            }
        }
    }

    fn body(&mut self, model: &Model, body: usize, parent_link: usize, parent_offset: [f64; 3]) {
        let b = &model.bodies[body];
        let frame_in_parent = add(parent_offset, b.pos);
        let hinges: Vec<usize> = b
            .joints
            .iter()
            .copied()
            .filter(|&j| model.joints[j].kind == JointKind::Hinge)
            .collect();
        if hinges.is_empty() {
            self.links[parent_link].frames.push((body, frame_in_parent));
            self.body_link[body] = Some((parent_link, frame_in_parent));
            self.children(model, body, parent_link, frame_in_parent);
            return;
        }
        let mut parent = parent_link;
        for (i, &j) in hinges.iter().enumerate() {
            let last = i + 1 == hinges.len();
            let jpos = model.joints[j].pos;
            let anchor_parent = if i == 0 {
                add(frame_in_parent, jpos)
            } else {
                jpos
            };
            let world_pos0 = add(self.links[parent].world_pos0, sub(anchor_parent, jpos));
            self.links.push(Link {
                name: if last {
                    b.name.clone()
                } else {
                    format!("{}:{}", b.name, model.joints[j].name)
                },
                body: last.then_some(body),
                parent: Some(parent),
                hinge: Some(j),
                anchor_parent,
                anchor_child: jpos,
                world_pos0,
                frames: if last { vec![(body, [0.0; 3])] } else { vec![] },
            });
            parent = self.links.len() - 1;
        }
        self.body_link[body] = Some((parent, [0.0; 3]));
        self.children(model, body, parent, [0.0; 3]);
    }

    /// The link whose hinge is model joint `joint`.
    pub fn link_of_hinge(&self, joint: usize) -> Option<usize> {
        self.links.iter().position(|l| l.hinge == Some(joint))
    }
}
