//! Holding rapier's collision filter to MuJoCo's ([`crate::collision`]).
//!
//! rapier already drops pairs on one rigid body, pairs of two fixed bodies, pairs of links
//! joined directly by a multibody joint (ours all have contacts disabled) and pairs whose
//! collision groups (contype/conaffinity, `Or`) do not meet. For every shipped robot that is
//! exactly MuJoCo's set, and the world steps with no hook. Where it is not (a body with several
//! joints below a parent with geoms, say), a [`PairFilter`] hook drops the pairs MuJoCo would not
//! check; MuJoCo's set is always a subset of rapier's, so a filter is enough.

use super::super::Robot;
use super::super::collision::may_touch;
use rapier3d::prelude::*;
use std::collections::HashSet;

/// A collider's `user_data`: its articulation link in the low 64 bits (`u64::MAX` for the
/// floor, which is on no link), its geom index in the high 64.
pub(super) fn user_data(link: Option<usize>, geom: usize) -> u128 {
    let link = link.map_or(u64::MAX, |l| l as u64);
    ((geom as u128) << 64) | link as u128
}

/// The link of a collider's `user_data` (`usize::MAX` for the floor).
pub(super) fn link_of(user_data: u128) -> usize {
    user_data as u64 as usize
}

fn geom_of(user_data: u128) -> usize {
    (user_data >> 64) as usize
}

/// Where each collider geom sits: its link (`None` for the floor, a world geom).
pub(super) struct ColliderGeoms(pub Vec<(usize, Option<usize>)>);

impl ColliderGeoms {
    /// Whether rapier's own filter would let geoms `a` and `b` touch.
    fn rapier_admits(robot: &Robot, a: (usize, Option<usize>), b: (usize, Option<usize>)) -> bool {
        let art = &robot.articulation;
        let fixed = |l: Option<usize>| l.is_none_or(|l| l == 0 && !art.free_base);
        if a.1 == b.1 || (fixed(a.1) && fixed(b.1)) {
            return false;
        }
        let (ga, gb) = (&robot.model.geoms[a.0], &robot.model.geoms[b.0]);
        if (ga.contype & gb.conaffinity) == 0 && (gb.contype & ga.conaffinity) == 0 {
            return false;
        }
        let joined = |x: Option<usize>, y: Option<usize>| matches!((x, y), (Some(x), Some(y)) if art.links[x].parent == Some(y));
        !(joined(a.1, b.1) || joined(b.1, a.1))
    }

    /// The hook that makes rapier's filter MuJoCo's, or `None` when they already agree.
    pub(super) fn filter(&self, robot: &Robot) -> Option<PairFilter> {
        let mut allowed = HashSet::new();
        let mut differ = false;
        for (i, &a) in self.0.iter().enumerate() {
            for &b in &self.0[i + 1..] {
                let mujoco = may_touch(&robot.model, a.0, b.0);
                differ |= mujoco != Self::rapier_admits(robot, a, b);
                if mujoco {
                    allowed.insert((a.0.min(b.0), a.0.max(b.0)));
                }
            }
        }
        differ.then_some(PairFilter { allowed })
    }
}

/// Admits exactly the geom pairs MuJoCo's filter checks (colliders carry
/// `ActiveHooks::FILTER_CONTACT_PAIRS` when the world has one).
pub(super) struct PairFilter {
    allowed: HashSet<(usize, usize)>,
}

impl PhysicsHooks for PairFilter {
    fn filter_contact_pair(&self, ctx: &PairFilterContext) -> Option<SolverFlags> {
        let g = |h: ColliderHandle| ctx.colliders.get(h).map(|c| geom_of(c.user_data));
        let (a, b) = (g(ctx.collider1)?, g(ctx.collider2)?);
        self.allowed
            .contains(&(a.min(b), a.max(b)))
            .then_some(SolverFlags::COMPUTE_RIGID_IMPULSES)
    }
}
