//! How a [`Model`]'s bodies become rapier multibody links.
//!
//! One rule, applied in document order:
//! - a body without joints is welded into its parent's link (its geoms and sites move with it);
//! - a body with a free joint becomes the dynamic root of the multibody;
//! - a body with n one-DoF joints (hinges and slides) becomes n links: n − 1 massless virtual
//!   links, then the body's own, so that the joints compose in MJCF order (MuJoCo moves a body
//!   by its joints in sequence). Every one of the n links has the body's frame at q = `ref`;
//! - a fixed-base robot hangs from a fixed `world` link.

use super::frame::{Frame, Quat, sub};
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
    /// The one-DoF joint (model joint index, hinge or slide) between this link and its parent.
    pub hinge: Option<usize>,
    /// Joint anchor in the parent link frame and in this link's frame, metres.
    pub anchor_parent: [f64; 3],
    pub anchor_child: [f64; 3],
    /// This link's frame relative to its parent's at q = `ref` (identity for most robots).
    pub rot_in_parent: Quat,
    /// Link frame in the world at q = `ref`.
    pub world_pos0: [f64; 3],
    pub world_rot0: Quat,
    /// Bodies welded into this link, each with its frame in the link frame.
    pub frames: Vec<(usize, Frame)>,
}

/// The link tree of a robot.
#[derive(Clone, Debug)]
pub struct Articulation {
    pub links: Vec<Link>,
    /// Whether the root link is a free (dynamic) base rather than a fixed `world` link.
    pub free_base: bool,
    /// For each model body, the link carrying it and the body frame in that link.
    pub body_link: Vec<Option<(usize, Frame)>>,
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
        let (root, name, world) = match free_root {
            Some(root) => {
                let b = &model.bodies[root];
                (root, b.name.clone(), Frame::new(b.pos, b.quat))
            }
            None => (0, "world".to_string(), Frame::IDENTITY),
        };
        art.links.push(Link {
            name,
            body: Some(root),
            parent: None,
            hinge: None,
            anchor_parent: [0.0; 3],
            anchor_child: [0.0; 3],
            rot_in_parent: world.rot,
            world_pos0: world.pos,
            world_rot0: world.rot,
            frames: vec![(root, Frame::IDENTITY)],
        });
        art.body_link[root] = Some((0, Frame::IDENTITY));
        art.children(model, root, 0, Frame::IDENTITY);
        art
    }

    fn children(&mut self, model: &Model, body: usize, link: usize, offset: Frame) {
        for child in 1..model.bodies.len() {
            if model.bodies[child].parent == Some(body) {
                self.body(model, child, link, offset);
            }
        }
    }

    fn body(&mut self, model: &Model, body: usize, parent_link: usize, parent_offset: Frame) {
        let b = &model.bodies[body];
        let frame_in_parent = parent_offset.compose(&Frame::new(b.pos, b.quat));
        let joints: Vec<usize> = b
            .joints
            .iter()
            .copied()
            .filter(|&j| model.joints[j].kind != JointKind::Free)
            .collect();
        if joints.is_empty() {
            self.links[parent_link].frames.push((body, frame_in_parent));
            self.body_link[body] = Some((parent_link, frame_in_parent));
            self.children(model, body, parent_link, frame_in_parent);
            return;
        }
        let mut parent = parent_link;
        for (i, &j) in joints.iter().enumerate() {
            let last = i + 1 == joints.len();
            let jpos = model.joints[j].pos;
            // The first link sits at the body frame in its parent; the later ones coincide
            // with it, so their anchors are the joint position in both frames.
            let (anchor_parent, rot) = if i == 0 {
                (frame_in_parent.point(jpos), frame_in_parent.rot)
            } else {
                (jpos, super::frame::IDENTITY)
            };
            let p = &self.links[parent];
            let pf = Frame::new(p.world_pos0, p.world_rot0);
            let origin_in_parent = sub(anchor_parent, Frame::new([0.0; 3], rot).vector(jpos));
            let world = pf.compose(&Frame::new(origin_in_parent, rot));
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
                rot_in_parent: rot,
                world_pos0: world.pos,
                world_rot0: world.rot,
                frames: if last {
                    vec![(body, Frame::IDENTITY)]
                } else {
                    vec![]
                },
            });
            parent = self.links.len() - 1;
        }
        self.body_link[body] = Some((parent, Frame::IDENTITY));
        self.children(model, body, parent, Frame::IDENTITY);
    }

    /// The link whose joint is model joint `joint`.
    pub fn link_of_hinge(&self, joint: usize) -> Option<usize> {
        self.links.iter().position(|l| l.hinge == Some(joint))
    }
}
