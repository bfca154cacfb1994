//! The learner's side of the actor pipeline: publish weights version v, take exactly one valid
//! rollout of v per actor slot, and assemble them in global env order.
//!
//! Every received sample is checked ([`RolloutHeader::check`] plus the slot's bookkeeping); a
//! sample that fails is dropped, counted and logged, and never enters a batch.

use crate::train::ledger::{Ledger, Refused};
use crate::train::supervisor::{self, Event, Launch, Supervisor};
use crate::train::verify::Verifier;
use crate::train::watch::{SlotView, Watch};
use ganglion_common::metrics;
use ganglion_common::norm::Normaliser;
use ganglion_common::signals;
use ganglion_rollout::episode::EnvTracker;
use ganglion_rollout::{Rollout, RolloutShape};
use ganglion_wire::{self as wire, LearnerLink, RolloutHeader, WeightsHeader};
use std::path::PathBuf;

/// Why collection stopped without a batch.
#[derive(Debug, thiserror::Error)]
pub enum Halt {
    #[error("interrupted")]
    Interrupted,
    #[error(transparent)]
    Failed(#[from] anyhow::Error),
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
    /// `--verify-rollouts`: re-simulates a sample of the actors' rollouts.
    pub verifier: Option<Verifier>,
}

pub struct Pipeline {
    // The supervisor (in `book`) stops its actors before the link's heartbeat ends.
    book: Book,
    /// The actors' status beats: lost rollouts, and remote actors' liveness.
    watch: Watch,
    link: LearnerLink,
}

/// The slots' ledger and the actor processes.
struct Book {
    supervisor: Supervisor,
    ledger: Ledger,
    dropped: u64,
    respawns: u64,
    /// Links refused at the TLS handshake (`tls/` only), logged per peer, rate-limited.
    refusals: wire::RefusalLog,
    /// The guard's counts when they were last logged, and when.
    frames_logged: ([u64; 4], std::time::Instant),
    verifier: Option<Verifier>,
    /// Per slot: rollouts refused by verification in a row (a new incarnation collects the
    /// same version from the same cursors, so a second refusal is no accident).
    strikes: Vec<u32>,
    /// Why the run cannot go on, found while taking a rollout.
    fatal: Option<String>,
}

/// Rollouts of one slot refused by verification in a row that fail the run.
const STRIKES: u32 = 3;

impl Pipeline {
    pub fn start(a: PipelineArgs, n_params: usize, obs_dim: usize) -> anyhow::Result<Self> {
        let cleaned = wire::clean_stale()?;
        if cleaned > 0 {
            eprintln!(
                "cleaned shared memory of {cleaned} dead iceoryx2 node(s) from an earlier run"
            );
        }
        let run = &a.run_id;
        let watch = Watch::new(a.slots, a.listen.as_ref().map(|l| l.join.clone()));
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
                ledger: Ledger::new(link.tag(), a.slots, a.envs_per_actor, a.first_incarnation),
                dropped: 0,
                respawns: 0,
                refusals: wire::RefusalLog::default(),
                frames_logged: ([0; 4], std::time::Instant::now()),
                verifier: a.verifier,
                strikes: vec![0; a.slots],
                fatal: None,
            },
            watch,
            link,
        })
    }

    /// Live actors, for the progress bar.
    pub fn live(&self) -> usize {
        self.book.ledger.live.iter().filter(|x| **x).count()
    }

    /// Samples dropped so far.
    pub fn dropped(&self) -> u64 {
        self.book.dropped
    }

    /// What `--verify-rollouts` did so far.
    pub fn verification(&self) -> ganglion_common::metrics::Verification {
        self.book
            .verifier
            .as_ref()
            .map_or_else(Default::default, |v| {
                ganglion_common::metrics::Verification {
                    checked: v.checked,
                    failed: v.failed,
                    seconds: v.spent.as_secs_f64(),
                }
            })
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
    ) -> Result<Rollout, Halt> {
        let (link, book, watch) = (&self.link, &mut self.book, &mut self.watch);
        link.publish_weights(version, params, norm)
            .map_err(anyhow::Error::from)?;
        let mut round = Round {
            version,
            shape: shape.with_envs(book.ledger.envs_per_actor),
            got: vec![false; book.ledger.slots],
            batch: Rollout::zeros(shape),
        };
        let mut waited = std::time::Instant::now();
        let mut republished = waited;
        let mut overtaken: Option<std::time::Instant> = None;
        while round.got.iter().any(|g| !g) {
            if waited.elapsed() > std::time::Duration::from_secs(10) {
                let missing: Vec<usize> =
                    (0..book.ledger.slots).filter(|k| !round.got[*k]).collect();
                log(&format!(
                    "still waiting for the rollouts of version {version} from actors {missing:?}"
                ));
                waited = std::time::Instant::now();
            }
            // A rollout whose event came without it is polled for (over the link they
            // travel apart), else the learner waits for the next event.
            let timeout = match overtaken {
                Some(t) if t.elapsed() < wire::OVERTAKEN_FOR => wire::OVERTAKEN_POLL,
                _ => wire::TICK,
            };
            let woke = link.wait(timeout).map_err(anyhow::Error::from)?;
            let rollout_event = woke.rollout;
            book.answer(
                link,
                woke,
                &round,
                (tracker, params, norm),
                &mut republished,
                log,
            )?;
            if signals::stop_requested() {
                return Err(Halt::Interrupted);
            }
            book.supervision(log)?;
            book.watch(watch, link, &round, log)?;
            book.log_link(link, log);
            let mut arrived = false;
            link.receive_rollouts(|h, payload| {
                arrived = true;
                book.take(link, &mut round, h, payload, (tracker, params, norm), log);
            })
            .map_err(anyhow::Error::from)?;
            if let Some(why) = book.fatal.take() {
                return Err(Halt::Failed(anyhow::anyhow!(why)));
            }
            overtaken = match (arrived, rollout_event) {
                (true, _) => None,
                (false, true) => Some(std::time::Instant::now()),
                (false, false) => overtaken,
            };
        }
        Ok(round.batch)
    }

    /// Stops the actors and releases the services.
    pub fn shutdown(&mut self) {
        self.book.supervisor.shutdown();
    }

    /// The frames the link's guard refused, as the summary gives them, with a last log line
    /// for any not logged yet.
    pub fn refused_frames(&mut self, log: &mut dyn FnMut(&str)) -> metrics::RefusedFrames {
        let far = std::time::Instant::now() + FRAME_LOG_EVERY;
        self.book.log_refused_frames(&self.link, far, log);
        let [join, announcement, status, rollout] = self.link.refused_frames().counts();
        metrics::RefusedFrames {
            join,
            announcement,
            status,
            rollout,
        }
    }
}

/// One version's collection: the batch so far and which slots it has.
struct Round {
    version: u64,
    /// One slot's rollout shape.
    shape: RolloutShape,
    got: Vec<bool>,
    batch: Rollout,
}

/// How often the guard's refused frames are logged, at most.
const FRAME_LOG_EVERY: std::time::Duration = std::time::Duration::from_secs(1);

impl Book {
    /// What the learner owes its actors after waking: their envs to actors that ask for their
    /// handover (slots this round still awaits; one it has gets its handover with the next
    /// version's weights), and the weights again to a remote actor that asks.
    fn answer(
        &self,
        link: &LearnerLink,
        woke: wire::Woke,
        round: &Round,
        (tracker, params, norm): (&EnvTracker, &[f32], &Normaliser),
        republished: &mut std::time::Instant,
        log: &mut dyn FnMut(&str),
    ) -> Result<(), Halt> {
        let (e, version) = (self.ledger.envs_per_actor, round.version);
        for k in woke.handovers.into_iter().filter(|k| !round.got[*k]) {
            let envs = k * e..(k + 1) * e;
            // The actor asks again in 200 ms: a failed send costs it that wait.
            if let Err(err) = link.hand_over(k, version, envs.start, &tracker.cursors[envs]) {
                log(&format!("could not hand actor {k} its envs: {err}"));
            }
        }
        if woke.want_weights && republished.elapsed() > wire::TICK {
            // A remote actor joined or lost the weights on the way: send them again.
            link.publish_weights(version, params, norm)
                .map_err(anyhow::Error::from)?;
            *republished = std::time::Instant::now();
        }
        Ok(())
    }

    /// Logs what the link refused: TLS handshakes, and the guard's frames.
    fn log_link(&mut self, link: &LearnerLink, log: &mut dyn FnMut(&str)) {
        let now = std::time::Instant::now();
        for line in self.refusals.lines(wire::Refusals::drain(), now) {
            log(&line);
        }
        self.log_refused_frames(link, now, log);
    }

    /// Logs the link guard's counts if they moved and the last line is [`FRAME_LOG_EVERY`] old.
    fn log_refused_frames(
        &mut self,
        link: &LearnerLink,
        now: std::time::Instant,
        log: &mut dyn FnMut(&str),
    ) {
        let (last, at) = self.frames_logged;
        if now.saturating_duration_since(at) < FRAME_LOG_EVERY {
            return;
        }
        let refused = link.refused_frames();
        if let Some(line) = refused.line(last) {
            log(&line);
            self.frames_logged = (refused.counts(), now);
        }
    }

    /// Places a received rollout into the round's batch, or drops it (and tells its actor to
    /// restart when its envs moved on without the learner).
    fn take(
        &mut self,
        link: &LearnerLink,
        round: &mut Round,
        h: &RolloutHeader,
        payload: &[f32],
        (tracker, params, norm): (&EnvTracker, &[f32], &Normaliser),
        log: &mut dyn FnMut(&str),
    ) {
        let version = round.version;
        match self
            .ledger
            .accept(h, version, round.shape, payload, &round.got, tracker)
        {
            Ok(slot) => {
                let first = slot * self.ledger.envs_per_actor;
                let envs = first..first + self.ledger.envs_per_actor;
                if let Some(v) = self.verifier.as_mut()
                    && v.draws(slot, version)
                    && let Err(m) = v.check(
                        &tracker.cursors[envs],
                        (round.shape, payload, first),
                        (params, norm, version),
                    )
                {
                    self.dropped += 1;
                    self.strikes[slot] += 1;
                    if self.strikes[slot] >= STRIKES {
                        self.fatal = Some(format!(
                            "actor {slot}'s rollouts of version {version} failed verification {STRIKES} times in a row from the same cursors (last: env {} step {}, {}): its host simulates differently, or an earlier unverified rollout was false",
                            m.env, m.step, m.what
                        ));
                    }
                    link.tell_restart(slot);
                    log(&format!(
                        "rollout {} of actor {slot} (incarnation {}, version {version}) failed verification at env {} step {} ({}): refused, and the actor is told to restart from the learner's cursors",
                        h.seq + 1,
                        h.incarnation,
                        m.env,
                        m.step,
                        m.what
                    ));
                    return;
                }
                if round.got[slot] {
                    log(&format!(
                        "actor {slot}'s new incarnation {} sent version {version} too: its rollout replaces its predecessor's",
                        h.incarnation
                    ));
                }
                self.strikes[slot] = 0;
                round.batch.place(first, round.shape, payload);
                self.ledger.follow(slot, h.incarnation);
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

    /// Remote actors: liveness from their beats, and lost rollouts asked for again.
    fn watch(
        &mut self,
        w: &mut Watch,
        link: &LearnerLink,
        round: &Round,
        log: &mut dyn FnMut(&str),
    ) -> anyhow::Result<()> {
        for (k, live) in w.look(link, log)?.live {
            self.ledger.live[k] = live;
        }
        let views: Vec<SlotView> = (0..self.ledger.slots)
            .map(|k| SlotView {
                got: round.got[k],
                used: self.ledger.used[k],
                taken: self.ledger.taken[k],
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
                    if incarnation > self.ledger.current[slot] {
                        self.respawns += 1;
                        log(&format!(
                            "respawned actor {slot} as incarnation {incarnation} (pid {pid})"
                        ));
                    }
                    self.ledger.current[slot] = incarnation;
                    self.ledger.live[slot] = true;
                }
                Event::Died { slot, status } => {
                    self.ledger.live[slot] = false;
                    log(&format!("actor {slot} died ({status})"));
                }
                Event::Failed(why) => anyhow::bail!(why),
            }
        }
        Ok(())
    }
}
