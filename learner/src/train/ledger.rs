//! The learner's ledger of actor slots: which incarnation of each slot's actor its cursors
//! follow, through how many of its rollouts, and the rule that accepts a rollout or refuses it.
//! Pure bookkeeping, so every branch of the rule is a unit test below.

use ganglion_rollout::RolloutShape;
use ganglion_rollout::episode::EnvTracker;
use ganglion_wire::{Reject, RolloutHeader};

/// Per-slot bookkeeping of the learner.
pub struct Ledger {
    /// The run's tag every header must carry.
    pub tag: u64,
    pub slots: usize,
    pub envs_per_actor: usize,
    /// Incarnation the learner expects per slot, and the one whose envs its cursors follow.
    pub current: Vec<u32>,
    pub used: Vec<u32>,
    /// Rollouts of `used` the cursors went through.
    pub taken: Vec<u32>,
    pub live: Vec<bool>,
}

/// A refused rollout: why, and whether its actor must restart (its envs moved on without the
/// learner).
#[derive(Debug, PartialEq)]
pub struct Refused {
    pub why: Reject,
    pub restart: bool,
}

impl Refused {
    fn dropped(why: Reject) -> Self {
        Refused {
            why,
            restart: false,
        }
    }

    fn restart(why: Reject) -> Self {
        Refused { why, restart: true }
    }
}

impl Ledger {
    /// `slots` slots of `envs_per_actor` envs, whose cursors describe the envs of each slot's
    /// first incarnation.
    pub fn new(tag: u64, slots: usize, envs_per_actor: usize, first_incarnation: u32) -> Self {
        Ledger {
            tag,
            slots,
            envs_per_actor,
            current: vec![first_incarnation; slots],
            used: vec![first_incarnation; slots],
            taken: vec![0; slots],
            live: vec![false; slots],
        }
    }

    /// The slot of a valid rollout of `version`, or why it is dropped.
    ///
    /// The learner's cursors follow one incarnation per slot (`used`) through an unbroken run
    /// of its rollouts (`taken` of them so far; the header's `seq` numbers them). When that run
    /// breaks (a rollout went missing, the next one is refused, or one does not start where the
    /// last ended), the actor's envs are ahead of the cursors: it is refused with `restart`,
    /// and a fresh actor takes the slot. A new incarnation's first rollout replaces one of an
    /// older incarnation already placed for this version.
    pub fn accept(
        &mut self,
        h: &RolloutHeader,
        version: u64,
        shape: RolloutShape,
        payload: &[f32],
        got: &[bool],
        tracker: &EnvTracker,
    ) -> Result<usize, Refused> {
        let slot = h.actor as usize;
        if slot >= self.slots {
            return Err(Refused::dropped(Reject::Actor(h.actor)));
        }
        let first = slot * self.envs_per_actor;
        // A malformed sample (magic, layout, run, shape, length) says nothing about any actor.
        let checked = h.check(self.tag, version, first, shape, payload);
        if let Err(why) = &checked
            && !matches!(why, Reject::NonFinite(_) | Reject::Version { .. })
        {
            return Err(Refused::dropped(why.clone()));
        }
        if h.incarnation < self.current[slot] {
            return Err(Refused::dropped(Reject::Incarnation {
                got: h.incarnation,
                current: self.current[slot],
            }));
        }
        let follows = h.incarnation == self.used[slot];
        let expected = if follows { self.taken[slot] } else { 0 };
        // A well-formed rollout numbered as the next one of the slot's actor: refusing it leaves
        // that actor's envs ahead of the cursors, since it never sends it again.
        if let Err(why) = checked {
            return Err(if h.seq == expected {
                Refused::restart(why)
            } else {
                Refused::dropped(why)
            });
        }
        if h.seq != expected {
            let gap = Reject::Gap {
                got: h.seq,
                expected,
            };
            // Below: an old or foreign sample. Above: rollouts of this actor went missing.
            return Err(if h.seq < expected {
                Refused::dropped(gap)
            } else {
                Refused::restart(gap)
            });
        }
        if follows && got[slot] {
            return Err(Refused::dropped(Reject::Duplicate(version)));
        }
        // A new incarnation's envs begin at the learner's cursors too (the handover).
        if let Some(env) = tracker.discontinuity(first, shape, payload) {
            return Err(Refused::restart(Reject::Discontinuity(env)));
        }
        // A newer incarnation than we spawned: an actor started by hand took the slot.
        self.current[slot] = h.incarnation;
        self.live[slot] = true;
        Ok(slot)
    }

    /// The cursors of `slot` now follow `incarnation`, through one more of its rollouts.
    pub fn follow(&mut self, slot: usize, incarnation: u32) {
        if self.used[slot] == incarnation {
            self.taken[slot] += 1;
        } else {
            self.used[slot] = incarnation;
            self.taken[slot] = 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TAG: u64 = 0x5EED;
    const SHAPE: RolloutShape = RolloutShape {
        n_envs: 2,
        n_steps: 1,
        obs_dim: 1,
        n_act: 1,
    };

    /// Two slots of two envs, first incarnation 0; version 1.
    fn ledger() -> Ledger {
        Ledger::new(TAG, 2, 2, 0)
    }

    fn header(actor: u32, incarnation: u32, seq: u32) -> RolloutHeader {
        RolloutHeader::new(TAG, actor, (incarnation, seq), 1, actor as usize * 2, SHAPE)
    }

    #[test]
    fn the_ledger_accepts_the_next_rollout_and_refuses_each_other_case_as_it_should() {
        let tracker = EnvTracker::new(4, 1);
        let good = vec![0.0f32; SHAPE.len()];
        let mut nan = good.clone();
        nan[0] = f32::NAN;
        let gap = |got, expected| Reject::Gap { got, expected };
        // (what, ledger state: slot 1's (used, taken, current), header (actor, incarnation,
        //  seq), version, payload, already got slot 1 this round, expected outcome)
        type Want = Result<usize, Refused>;
        type Case<'a> = (
            &'a str,
            (u32, u32, u32),
            (u32, u32, u32),
            u64,
            &'a [f32],
            bool,
            Want,
        );
        let refuse = |why, restart| Err(Refused { why, restart });
        let cases: Vec<Case> = vec![
            (
                "the first rollout",
                (0, 0, 0),
                (1, 0, 0),
                1,
                &good,
                false,
                Ok(1),
            ),
            ("the next one", (0, 3, 0), (1, 0, 3), 1, &good, false, Ok(1)),
            (
                "no such slot",
                (0, 0, 0),
                (2, 0, 0),
                1,
                &good,
                false,
                refuse(Reject::Actor(2), false),
            ),
            (
                "an old incarnation",
                (1, 0, 1),
                (1, 0, 0),
                1,
                &good,
                false,
                refuse(Reject::Incarnation { got: 0, current: 1 }, false),
            ),
            (
                "one seen before",
                (0, 3, 0),
                (1, 0, 2),
                1,
                &good,
                false,
                refuse(gap(2, 3), false),
            ),
            (
                "one went missing",
                (0, 3, 0),
                (1, 0, 4),
                1,
                &good,
                false,
                refuse(gap(4, 3), true),
            ),
            (
                "a second one this round",
                (0, 3, 0),
                (1, 0, 3),
                1,
                &good,
                true,
                refuse(Reject::Duplicate(1), false),
            ),
            (
                "the next one, non-finite",
                (0, 3, 0),
                (1, 0, 3),
                1,
                &nan,
                false,
                refuse(Reject::NonFinite(0), true),
            ),
            (
                "another one, non-finite",
                (0, 3, 0),
                (1, 0, 5),
                1,
                &nan,
                false,
                refuse(Reject::NonFinite(0), false),
            ),
            (
                "the next one, of a stale version",
                (0, 3, 0),
                (1, 0, 3),
                2,
                &good,
                false,
                refuse(
                    Reject::Version {
                        got: 1,
                        expected: 2,
                    },
                    true,
                ),
            ),
            (
                "a new incarnation's first",
                (0, 3, 0),
                (1, 1, 0),
                1,
                &good,
                true,
                Ok(1),
            ),
            (
                "a new incarnation's second",
                (0, 3, 0),
                (1, 1, 1),
                1,
                &good,
                false,
                refuse(gap(1, 0), true),
            ),
        ];
        for (what, (used, taken, current), (actor, inc, seq), version, payload, got, want) in cases
        {
            let mut l = ledger();
            (l.used[1], l.taken[1], l.current[1]) = (used, taken, current);
            let h = header(actor, inc, seq);
            let out = l.accept(&h, version, SHAPE, payload, &[false, got], &tracker);
            assert_eq!(out, want, "{what}");
            if out.is_ok() {
                assert!(
                    l.live[1] && l.current[1] == inc,
                    "{what}: the slot is live at {inc}"
                );
            }
        }
        // A malformed sample says nothing of any actor: dropped, never a restart.
        let mut l = ledger();
        let mut h = header(1, 0, 0);
        h.run_tag = 9;
        assert_eq!(
            l.accept(&h, 1, SHAPE, &good, &[false; 2], &tracker),
            refuse(Reject::Run(9), false)
        );
    }

    #[test]
    fn following_counts_an_incarnation_and_starts_over_for_a_new_one() {
        let mut l = ledger();
        l.follow(0, 0);
        l.follow(0, 0);
        assert_eq!((l.used[0], l.taken[0]), (0, 2));
        l.follow(0, 3);
        assert_eq!((l.used[0], l.taken[0]), (3, 1));
    }
}
