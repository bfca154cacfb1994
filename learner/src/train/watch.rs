//! The learner's watch over remote actors (`train --listen`), from their status beats:
//! liveness across hosts, each slot's next incarnation for actors that join, and rollouts an
//! actor says it sent that never arrived (the carrier drops frames when its inbox is full),
//! which are asked for again, and after [`RESEND_TRIES`] asks the actor is told to restart.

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
    join: JoinInfo,
    seen: Vec<Option<Seen>>,
    /// Per slot: when the missing rollout was last asked for, and how often.
    asked: Vec<Option<(Instant, u32)>>,
}

/// What the watch found in one look.
#[derive(Default)]
pub struct Findings {
    /// Slots that beat again (live) or fell silent (dead).
    pub live: Vec<(usize, bool)>,
}

impl Watch {
    pub fn new(join: JoinInfo) -> Self {
        let n = join.incarnations.len();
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
            if self.join.incarnations[k] < next {
                self.join.incarnations[k] = next;
                announce = true;
            }
        }
        if announce {
            link.announce(&self.join);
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
        for (k, v) in slots.iter().enumerate() {
            let Some(p) = self.seen[k] else { continue };
            let s = p.status;
            let expected = if s.incarnation == v.used { v.taken } else { 0 };
            let missing = !v.got && !p.silent && s.version == version && s.sent == expected + 1;
            if !missing {
                self.asked[k] = None;
                continue;
            }
            if p.since.elapsed() < RESEND_AFTER
                || self.asked[k].is_some_and(|(t, _)| t.elapsed() < RESEND_AFTER)
            {
                continue;
            }
            let tries = self.asked[k].map_or(0, |(_, n)| n) + 1;
            if tries > RESEND_TRIES {
                log(&format!(
                    "rollout {expected} of actor {k} (incarnation {}, version {version}) was asked for {RESEND_TRIES} times and never arrived: the actor is told to restart",
                    s.incarnation
                ));
                restart.push(k);
                self.asked[k] = None;
                continue;
            }
            log(&format!(
                "re-requested rollout {expected} of actor {k} (incarnation {}, version {version}): its actor sent it {:.1} s ago and it has not arrived",
                s.incarnation,
                p.since.elapsed().as_secs_f64()
            ));
            link.request_resend(k);
            self.asked[k] = Some((Instant::now(), tries));
        }
        restart
    }
}
