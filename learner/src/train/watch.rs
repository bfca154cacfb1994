//! The learner's watch over its actors, from their status beats: rollouts an actor says it
//! sent that never arrived (the carrier drops frames when its inbox is full; a sample can be
//! lost in shared memory), which are asked for again, and after [`RESEND_TRIES`] asks the
//! actor is told to restart. For remote actors (`train --listen`) also liveness across hosts
//! and each slot's next incarnation for actors that join.

use ganglion_wire::{ACTOR_SILENCE, ActorStatus, JoinInfo, LearnerLink};
use std::time::{Duration, Instant};

/// A rollout an actor sent this long ago without it arriving is asked for again.
const RESEND_AFTER: Duration = Duration::from_secs(1);
/// Asks for one rollout before its actor is told to restart.
const RESEND_TRIES: u32 = 5;

/// What the learner follows of one slot, for [`Watch::chase`].
pub struct SlotView {
    pub got: bool,
    /// The incarnation the cursors follow and how many of its rollouts they took.
    pub used: u32,
    pub taken: u32,
}

#[derive(Clone, Copy)]
struct Seen {
    status: ActorStatus,
    /// When the last beat came.
    beat: Instant,
    /// When this (incarnation, sent) was first beaten.
    since: Instant,
    silent: bool,
}

pub struct Watch {
    /// What joining actors learn (remote actors only).
    join: Option<JoinInfo>,
    seen: Vec<Option<Seen>>,
    /// Per slot: when the missing rollout was last asked for, and how often.
    asked: Vec<Option<(Instant, u32)>>,
}

/// What [`Watch::chase`] does for one slot.
#[derive(Clone, Debug, PartialEq)]
enum Chase {
    /// Ask the actor of `slot` to send its rollout `rollout` again.
    Resend {
        slot: usize,
        rollout: u32,
        incarnation: u32,
        ago_s: f64,
    },
    /// It was asked for [`RESEND_TRIES`] times: the actor starts over.
    Restart {
        slot: usize,
        rollout: u32,
        incarnation: u32,
    },
}

/// What the watch found in one look.
#[derive(Default)]
pub struct Findings {
    /// Slots that beat again (live) or fell silent (dead).
    pub live: Vec<(usize, bool)>,
}

impl Watch {
    /// The watch over `slots` actors; `join` for remote ones.
    pub fn new(slots: usize, join: Option<JoinInfo>) -> Self {
        let n = slots;
        Watch {
            join,
            seen: vec![None; n],
            asked: vec![None; n],
        }
    }

    /// Reads the status beats, updates what joining actors learn, and reports liveness.
    pub fn look(
        &mut self,
        link: &LearnerLink,
        log: &mut dyn FnMut(&str),
    ) -> anyhow::Result<Findings> {
        let mut found = Findings::default();
        let mut beats = Vec::new();
        link.receive_statuses(|s| beats.push(*s))?;
        let now = Instant::now();
        let mut announce = false;
        for s in beats {
            let k = s.actor as usize;
            let Some(seen) = self.seen.get_mut(k) else {
                continue;
            };
            let since = match seen {
                Some(p) if (p.status.incarnation, p.status.sent) == (s.incarnation, s.sent) => {
                    p.since
                }
                _ => now,
            };
            if seen.is_none_or(|p| p.silent) {
                found.live.push((k, true));
            }
            *seen = Some(Seen {
                status: s,
                beat: now,
                since,
                silent: false,
            });
            let next = s.incarnation.saturating_add(1);
            if let Some(j) = self.join.as_mut()
                && j.incarnations.get(k).is_some_and(|&i| i < next)
            {
                j.incarnations[k] = next;
                announce = true;
            }
        }
        let Some(join) = &self.join else {
            // Local actors: the supervisor sees them die.
            return Ok(found);
        };
        if announce {
            link.announce(join);
        }
        for (k, seen) in self.seen.iter_mut().enumerate() {
            if let Some(p) = seen
                && !p.silent
                && p.beat.elapsed() > ACTOR_SILENCE
            {
                p.silent = true;
                found.live.push((k, false));
                log(&format!(
                    "remote actor {k} (incarnation {}) fell silent for {} s: presumed dead; its slot waits for a new actor",
                    p.status.incarnation,
                    ACTOR_SILENCE.as_secs()
                ));
            }
        }
        Ok(found)
    }

    /// Asks again for each slot's rollout of `version` that its actor says it sent more than
    /// [`RESEND_AFTER`] ago and that has not arrived; returns the slots to restart.
    pub fn chase(
        &mut self,
        link: &LearnerLink,
        version: u64,
        slots: &[SlotView],
        log: &mut dyn FnMut(&str),
    ) -> Vec<usize> {
        let mut restart = Vec::new();
        for c in self.decide(version, slots, Instant::now()) {
            match c {
                Chase::Resend {
                    slot,
                    rollout,
                    incarnation,
                    ago_s,
                } => {
                    log(&format!(
                        "re-requested rollout {rollout} of actor {slot} (incarnation {incarnation}, version {version}): its actor sent it {ago_s:.1} s ago and it has not arrived"
                    ));
                    link.request_resend(slot);
                }
                Chase::Restart {
                    slot,
                    rollout,
                    incarnation,
                } => {
                    log(&format!(
                        "rollout {rollout} of actor {slot} (incarnation {incarnation}, version {version}) was asked for {RESEND_TRIES} times and never arrived: the actor is told to restart"
                    ));
                    restart.push(slot);
                }
            }
        }
        restart
    }

    /// What [`Watch::chase`] does at `now`, decided from the beats alone.
    fn decide(&mut self, version: u64, slots: &[SlotView], now: Instant) -> Vec<Chase> {
        let mut out = Vec::new();
        for (k, v) in slots.iter().enumerate() {
            let Some(p) = self.seen.get(k).copied().flatten() else {
                continue;
            };
            let s = p.status;
            let expected = if s.incarnation == v.used { v.taken } else { 0 };
            let missing = !v.got && !p.silent && s.version == version && s.sent == expected + 1;
            if !missing {
                self.asked[k] = None;
                continue;
            }
            let ago = now.saturating_duration_since(p.since);
            let asked_recently =
                self.asked[k].is_some_and(|(t, _)| now.saturating_duration_since(t) < RESEND_AFTER);
            if ago < RESEND_AFTER || asked_recently {
                continue;
            }
            let tries = self.asked[k].map_or(0, |(_, n)| n) + 1;
            let (slot, rollout, incarnation) = (k, expected, s.incarnation);
            if tries > RESEND_TRIES {
                out.push(Chase::Restart {
                    slot,
                    rollout,
                    incarnation,
                });
                self.asked[k] = None;
                continue;
            }
            out.push(Chase::Resend {
                slot,
                rollout,
                incarnation,
                ago_s: ago.as_secs_f64(),
            });
            self.asked[k] = Some((now, tries));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn watch(slots: usize) -> Watch {
        let join = JoinInfo {
            run_id: "r".into(),
            config: String::new(),
            start: 0,
            resumed: false,
            incarnations: vec![0; slots],
            cursors: Vec::new(),
        };
        Watch::new(slots, Some(join))
    }

    /// Slot 0's actor (incarnation 2) says it sent `sent` rollouts, the last of version 7,
    /// first beaten `ago` before `now`.
    fn beaten(w: &mut Watch, now: Instant, sent: u32, ago: Duration, silent: bool) {
        w.seen[0] = Some(Seen {
            status: ActorStatus {
                run_tag: 1,
                actor: 0,
                incarnation: 2,
                sent,
                layout_version: ganglion_wire::LAYOUT_VERSION,
                version: 7,
            },
            beat: now,
            since: now - ago,
            silent,
        });
    }

    const FOLLOWING: SlotView = SlotView {
        got: false,
        used: 2,
        taken: 4,
    };

    #[test]
    fn a_lost_rollout_is_asked_for_again_and_then_its_actor_restarts() {
        let t0 = Instant::now() + Duration::from_secs(100);
        let long = Duration::from_secs(2);
        let resend = |ago_s| Chase::Resend {
            slot: 0,
            rollout: 4,
            incarnation: 2,
            ago_s,
        };
        // (what, sent, first beaten ago, silent, the view, chased)
        type Case = (&'static str, u32, Duration, bool, SlotView, Vec<Chase>);
        let cases: [Case; 7] = [
            (
                "sent the next one long ago",
                5,
                long,
                false,
                FOLLOWING,
                vec![resend(2.0)],
            ),
            (
                "sent it just now",
                5,
                Duration::from_millis(100),
                false,
                FOLLOWING,
                vec![],
            ),
            (
                "it arrived",
                5,
                long,
                false,
                SlotView {
                    got: true,
                    ..FOLLOWING
                },
                vec![],
            ),
            (
                "sent none beyond what was taken",
                4,
                long,
                false,
                FOLLOWING,
                vec![],
            ),
            (
                "sent two beyond: the gap is the ledger's",
                6,
                long,
                false,
                FOLLOWING,
                vec![],
            ),
            ("fell silent", 5, long, true, FOLLOWING, vec![]),
            (
                "another incarnation, its first",
                1,
                long,
                false,
                SlotView {
                    used: 1,
                    ..FOLLOWING
                },
                vec![Chase::Resend {
                    slot: 0,
                    rollout: 0,
                    incarnation: 2,
                    ago_s: 2.0,
                }],
            ),
        ];
        for (what, sent, ago, silent, view, want) in cases {
            let mut w = watch(1);
            beaten(&mut w, t0, sent, ago, silent);
            assert_eq!(w.decide(7, &[view], t0), want, "{what}");
        }
        // Asked again at most once per RESEND_AFTER, then a restart after RESEND_TRIES asks.
        let mut w = watch(1);
        beaten(&mut w, t0, 5, long, false);
        let mut now = t0;
        for ask in 1..=RESEND_TRIES {
            assert_eq!(w.decide(7, &[FOLLOWING], now).len(), 1, "ask {ask}");
            assert!(
                w.decide(7, &[FOLLOWING], now + RESEND_AFTER / 2).is_empty(),
                "too soon"
            );
            now += RESEND_AFTER;
        }
        assert_eq!(
            w.decide(7, &[FOLLOWING], now),
            [Chase::Restart {
                slot: 0,
                rollout: 4,
                incarnation: 2
            }]
        );
        // Another version's beat asks nothing, and forgets the asks.
        assert!(w.decide(8, &[FOLLOWING], now).is_empty());
        assert!(w.asked[0].is_none());
    }
}
