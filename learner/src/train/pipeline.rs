//! The learner's side of the actor pipeline: publish weights version v, take exactly one valid
//! rollout of v per actor slot, and assemble them in global env order.
//!
//! Every received sample is checked ([`RolloutHeader::check`] plus the slot's bookkeeping); a
//! sample that fails is dropped, counted and logged, and never enters a batch.

use crate::train::supervisor::{self, Event, Launch, Supervisor};
use crate::train::watch::{SlotView, Watch};
use ganglion_common::norm::Normaliser;
use ganglion_common::signals;
use ganglion_rollout::episode::EnvTracker;
use ganglion_rollout::{Rollout, RolloutShape};
use ganglion_wire::{self as wire, LearnerLink, Reject, RolloutHeader, WeightsHeader};
use std::ops::Range;
use std::path::PathBuf;

/// Why collection stopped without a batch.
#[derive(Debug, thiserror::Error)]
pub enum Halt {
    #[error("interrupted")]
    Interrupted,
    #[error(transparent)]
    Failed(#[from] anyhow::Error),
}

/// A batch, and the env ranges whose actor restarted since the last batch with the restart
/// count of the new actor.
pub struct Batch {
    pub rollout: Rollout,
    pub restarted: Vec<(Range<usize>, u32)>,
}

pub struct PipelineArgs {
    pub run_dir: PathBuf,
    pub run_id: String,
    pub slots: usize,
    pub envs_per_actor: usize,
    pub spawn: bool,
    pub first_incarnation: u32,
    /// `--listen`: where remote actors join, and what they learn.
    pub listen: Option<wire::Listen>,
}

pub struct Pipeline {
    // The supervisor (in `book`) stops its actors before the link's heartbeat ends.
    book: Book,
    /// Remote actors' status beats (with `--listen`).
    watch: Option<Watch>,
    link: LearnerLink,
}

/// Per-slot bookkeeping and the actor processes.
struct Book {
    supervisor: Supervisor,
    tag: u64,
    slots: usize,
    envs_per_actor: usize,
    /// Incarnation the learner expects per slot, and the one whose envs its cursors follow.
    current: Vec<u32>,
    used: Vec<u32>,
    /// Rollouts of `used` the cursors went through.
    taken: Vec<u32>,
    live: Vec<bool>,
    dropped: u64,
    respawns: u64,
}

/// A dropped rollout: why, and whether its actor must restart (its envs moved on without the
/// learner).
struct Refused {
    why: Reject,
    restart: bool,
}

impl Refused {
    fn drop(why: Reject) -> Self {
        Refused {
            why,
            restart: false,
        }
    }

    fn restart(why: Reject) -> Self {
        Refused { why, restart: true }
    }
}

impl Pipeline {
    pub fn start(a: PipelineArgs, n_params: usize, obs_dim: usize) -> anyhow::Result<Self> {
        let cleaned = wire::clean_stale()?;
        if cleaned > 0 {
            eprintln!(
                "cleaned shared memory of {cleaned} dead iceoryx2 node(s) from an earlier run"
            );
        }
        let run = &a.run_id;
        let watch = a.listen.as_ref().map(|l| Watch::new(l.join.clone()));
        let link = LearnerLink::open(
            run,
            a.slots,
            WeightsHeader::payload_len(n_params, obs_dim),
            a.listen,
        )?;
        let supervisor = Supervisor::start(Launch {
            bin: if a.spawn {
                supervisor::actor_bin()?
            } else {
                PathBuf::new()
            },
            run_dir: a.run_dir.clone(),
            slots: a.slots,
            spawn: a.spawn,
            first_incarnation: a.first_incarnation,
            control: link.control(),
        })?;
        Ok(Pipeline {
            book: Book {
                supervisor,
                tag: link.tag(),
                slots: a.slots,
                envs_per_actor: a.envs_per_actor,
                current: vec![a.first_incarnation; a.slots],
                // The learner's cursors describe the envs of each slot's first incarnation.
                used: vec![a.first_incarnation; a.slots],
                taken: vec![0; a.slots],
                live: vec![false; a.slots],
                dropped: 0,
                respawns: 0,
            },
            watch,
            link,
        })
    }

    /// Live actors, for the progress bar.
    pub fn live(&self) -> usize {
        self.book.live.iter().filter(|x| **x).count()
    }

    /// Samples dropped so far.
    pub fn dropped(&self) -> u64 {
        self.book.dropped
    }

    /// Actors respawned so far.
    pub fn respawns(&self) -> u64 {
        self.book.respawns
    }

    /// Publishes weights `version` and waits for one valid rollout of it from every slot.
    /// `log` receives one line per respawn and dropped sample.
    pub fn collect(
        &mut self,
        version: u64,
        params: &[f32],
        norm: &Normaliser,
        shape: RolloutShape,
        tracker: &EnvTracker,
        log: &mut dyn FnMut(&str),
    ) -> Result<Batch, Halt> {
        let (link, book, watch) = (&self.link, &mut self.book, &mut self.watch);
        link.publish_weights(version, params, norm)
            .map_err(anyhow::Error::from)?;
        let mut round = Round {
            version,
            shape: shape.with_envs(book.envs_per_actor),
            got: vec![false; book.slots],
            batch: Batch {
                rollout: Rollout::zeros(shape),
                restarted: Vec::new(),
            },
        };
        let mut waited = std::time::Instant::now();
        let mut republished = waited;
        while round.got.iter().any(|g| !g) {
            if waited.elapsed() > std::time::Duration::from_secs(10) {
                let missing: Vec<usize> = (0..book.slots).filter(|k| !round.got[*k]).collect();
                log(&format!(
                    "still waiting for the rollouts of version {version} from actors {missing:?}"
                ));
                waited = std::time::Instant::now();
            }
            let want = link.wait(wire::TICK).map_err(anyhow::Error::from)?;
            if want && republished.elapsed() > wire::TICK {
                // A remote actor joined or lost the weights on the way: send them again.
                link.publish_weights(version, params, norm)
                    .map_err(anyhow::Error::from)?;
                republished = std::time::Instant::now();
            }
            if signals::stop_requested() {
                return Err(Halt::Interrupted);
            }
            book.supervision(log)?;
            if let Some(w) = watch.as_mut() {
                book.watch(w, link, &round, log)?;
            }
            link.receive_rollouts(|h, payload| {
                book.take(link, &mut round, h, payload, tracker, log);
            })
            .map_err(anyhow::Error::from)?;
        }
        Ok(round.batch)
    }

    /// Stops the actors and releases the services.
    pub fn shutdown(&mut self) {
        self.book.supervisor.shutdown();
    }
}

/// One version's collection: the batch so far and which slots it has.
struct Round {
    version: u64,
    /// One slot's rollout shape.
    shape: RolloutShape,
    got: Vec<bool>,
    batch: Batch,
}

impl Book {
    /// Places a received rollout into the round's batch, or drops it (and tells its actor to
    /// restart when its envs moved on without the learner).
    fn take(
        &mut self,
        link: &LearnerLink,
        round: &mut Round,
        h: &RolloutHeader,
        payload: &[f32],
        tracker: &EnvTracker,
        log: &mut dyn FnMut(&str),
    ) {
        let version = round.version;
        match self.accept(h, version, round.shape, payload, &round.got, tracker) {
            Ok(slot) => {
                if round.got[slot] {
                    log(&format!(
                        "actor {slot}'s new incarnation {} sent version {version} too: its rollout replaces its predecessor's, whose envs are gone",
                        h.incarnation
                    ));
                }
                let first = slot * self.envs_per_actor;
                let batch = &mut round.batch;
                batch.rollout.place(first, round.shape, payload);
                let envs = first..first + self.envs_per_actor;
                // A rollout of a newer incarnation may replace one already placed.
                batch.restarted.retain(|(r, _)| *r != envs);
                if h.seq == 0 && self.used[slot] != h.incarnation {
                    // Another actor took the slot: its envs started as `env_start` says.
                    let restart = match wire::env_start(h.incarnation, false) {
                        wire::EnvStart::Fresh(r) => r,
                        wire::EnvStart::Restore => 0,
                    };
                    batch.restarted.push((envs, restart));
                }
                self.follow(slot, h.incarnation);
                round.got[slot] = true;
            }
            Err(Refused { why, restart }) => {
                self.dropped += 1;
                let then = if restart {
                    link.tell_restart(h.actor as usize);
                    "; its envs are now ahead of the learner's cursors, so it is told to restart"
                } else {
                    ""
                };
                log(&format!(
                    "dropped a rollout (actor {}, incarnation {}, rollout {}, version {}): {why}{then}",
                    h.actor, h.incarnation, h.seq, h.version
                ));
            }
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
    fn accept(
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
            return Err(Refused::drop(Reject::Actor(h.actor)));
        }
        let first = slot * self.envs_per_actor;
        // A malformed sample (magic, layout, run, shape, length) says nothing about any actor.
        let checked = h.check(self.tag, version, first, shape, payload);
        if let Err(why) = &checked
            && !matches!(why, Reject::NonFinite(_) | Reject::Version { .. })
        {
            return Err(Refused::drop(why.clone()));
        }
        if h.incarnation < self.current[slot] {
            return Err(Refused::drop(Reject::Incarnation {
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
                Refused::drop(why)
            });
        }
        if h.seq != expected {
            let gap = Reject::Gap {
                got: h.seq,
                expected,
            };
            // Below: an old or foreign sample. Above: rollouts of this actor went missing.
            return Err(if h.seq < expected {
                Refused::drop(gap)
            } else {
                Refused::restart(gap)
            });
        }
        if follows && got[slot] {
            return Err(Refused::drop(Reject::Duplicate(version)));
        }
        if follows && let Some(env) = tracker.discontinuity(first, shape, payload) {
            return Err(Refused::restart(Reject::Discontinuity(env)));
        }
        // A newer incarnation than we spawned: an actor started by hand took the slot.
        self.current[slot] = h.incarnation;
        self.live[slot] = true;
        Ok(slot)
    }

    /// The cursors of `slot` now follow `incarnation`, through one more of its rollouts.
    fn follow(&mut self, slot: usize, incarnation: u32) {
        if self.used[slot] == incarnation {
            self.taken[slot] += 1;
        } else {
            self.used[slot] = incarnation;
            self.taken[slot] = 1;
        }
    }

    /// Remote actors: liveness from their beats, and lost rollouts asked for again.
    fn watch(
        &mut self,
        w: &mut Watch,
        link: &LearnerLink,
        round: &Round,
        log: &mut dyn FnMut(&str),
    ) -> anyhow::Result<()> {
        for (k, live) in w.look(link, log)?.live {
            self.live[k] = live;
        }
        let views: Vec<SlotView> = (0..self.slots)
            .map(|k| SlotView {
                got: round.got[k],
                used: self.used[k],
                taken: self.taken[k],
            })
            .collect();
        for k in w.chase(link, round.version, &views, log) {
            link.tell_restart(k);
        }
        Ok(())
    }

    fn supervision(&mut self, log: &mut dyn FnMut(&str)) -> anyhow::Result<()> {
        while let Ok(ev) = self.supervisor.events.try_recv() {
            match ev {
                Event::Spawned {
                    slot,
                    incarnation,
                    pid,
                } => {
                    if incarnation > self.current[slot] {
                        self.respawns += 1;
                        log(&format!(
                            "respawned actor {slot} as incarnation {incarnation} (pid {pid})"
                        ));
                    }
                    self.current[slot] = incarnation;
                    self.live[slot] = true;
                }
                Event::Died { slot, status } => {
                    self.live[slot] = false;
                    log(&format!("actor {slot} died ({status})"));
                }
                Event::Failed(why) => anyhow::bail!(why),
            }
        }
        Ok(())
    }
}
