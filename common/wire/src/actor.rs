//! An actor's end of the wire: its ports on the run's services, the WaitSet it waits in, the
//! learner's liveness, and the loan and send of its rollouts.

use super::join::{StatusBeat, StatusCell};
use super::{
    BACKPRESSURE_TIMEOUT, EV_ROLLOUT, EV_STOP, EV_WANT_WEIGHTS, Ipc, JOIN_TIMEOUT, LEARNER_SILENCE,
    Limits, RolloutHeader, TICK, WeightsHeader, WireError, ev_resend, ev_restart, iox,
};
use iceoryx2::port::event_id::EventId;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut::SampleMut;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;
use std::time::Instant;

/// What the learner said since the last [`ActorLink::wait`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Heard {
    /// Beats or new weights, or nothing within a tick.
    Nothing,
    /// Stop: the run is over.
    Stop,
    /// This actor's envs are ahead of the learner's cursors: a fresh actor must take the slot.
    Restart,
}

/// The newest weights sample, borrowed from shared memory until dropped.
pub struct Weights(Sample<Ipc, [f32], WeightsHeader>);

impl Weights {
    pub fn header(&self) -> &WeightsHeader {
        self.0.user_header()
    }

    pub fn payload(&self) -> &[f32] {
        self.0.payload()
    }
}

/// A loaned rollout sample: the actor writes its rollout straight into it.
pub struct RolloutLoan(SampleMut<Ipc, [f32], RolloutHeader>);

impl RolloutLoan {
    pub fn payload_mut(&mut self) -> &mut [f32] {
        self.0.payload_mut()
    }
}

/// The ports of the actor of one slot.
pub struct ActorLink {
    weights: Subscriber<Ipc, [f32], WeightsHeader>,
    handover: Subscriber<Ipc, [u8], super::HandoverHeader>,
    slot: u32,
    /// When this actor last asked for its handover.
    asked_handover: Option<Instant>,
    rollouts: Publisher<Ipc, [f32], RolloutHeader>,
    listener: Listener<Ipc>,
    notifier: Notifier<Ipc>,
    waitset: WaitSet<Ipc>,
    tag: u64,
    learner: String,
    restart_id: EventId,
    rollout_len: usize,
    last_heard: Instant,
    heard_once: bool,
    /// Since when new weights were announced (their event) without the sample yet.
    overtaken: Option<Instant>,
    /// Reached over the link (an actor on another host).
    linked: bool,
    /// Wakes this host's link thread after a send.
    waker: super::Waker,
    beat: Beat,
    _node: Node<Ipc>,
}

/// Where an actor is, as its ports on the run's services see it.
#[derive(Clone)]
pub enum Reach {
    /// On the learner's host: shared memory only.
    Local,
    /// On another host, over the link: the services admit the links' ports, the actor asks
    /// for weights it waits for too long, and each send wakes the link (`Bridge::waker`).
    Linked(super::Waker),
}

/// An actor's status beat, its last rollout (sent again when the learner says it is lost),
/// and (on another host) when it last asked for weights.
struct Beat {
    cell: Arc<StatusCell>,
    _beat: StatusBeat,
    last: Option<(RolloutHeader, Vec<f32>)>,
    resend_id: EventId,
    /// The newest version this actor sent a rollout of.
    done: Option<u64>,
    waiting_since: Instant,
    asked: Instant,
}

/// A remote actor waiting this long for newer weights asks for them again.
const ASK_AFTER: Duration = Duration::from_millis(500);

impl Beat {
    /// Starts the status beat of the actor of `slot` as `incarnation`.
    fn start(run: &str, slot: u32, limits: Limits, incarnation: u32) -> Result<Self, WireError> {
        let cell = Arc::new(StatusCell::default());
        cell.incarnation.store(incarnation, Ordering::SeqCst);
        let beat = StatusBeat::start(run, slot, limits, cell.clone())?;
        Ok(Beat {
            cell,
            _beat: beat,
            last: None,
            resend_id: ev_resend(slot as usize, limits.slots),
            done: None,
            waiting_since: Instant::now(),
            asked: Instant::now() - ASK_AFTER,
        })
    }

    /// Rollout `header` went out (or, in a test, was lost on the way): the beat says so.
    fn sent(&mut self, header: &RolloutHeader) {
        self.done = Some(header.version);
        self.waiting_since = Instant::now();
        self.cell.version.store(header.version, Ordering::SeqCst);
        self.cell.sent.store(header.seq + 1, Ordering::SeqCst);
    }
}

impl ActorLink {
    /// Opens the services of run `run` (with `slots` actor slots) as the actor of `slot` at
    /// `reach`, whose rollouts are `rollout_len` floats, as `incarnation`; a thread beats its
    /// status, and the link keeps its last rollout to send again when the learner asks.
    pub fn open(
        run: &str,
        (slot, slots): (u32, usize),
        rollout_len: usize,
        incarnation: u32,
        reach: Reach,
    ) -> Result<Self, WireError> {
        let limits = match reach {
            Reach::Local => Limits::from(slots),
            Reach::Linked(_) => Limits::linked(slots),
        };
        let beat = Beat::start(run, slot, limits, incarnation)?;
        let mut link = Self::open_with(run, slot, limits, rollout_len, beat)?;
        if let Reach::Linked(waker) = reach {
            link.linked = true;
            link.waker = waker;
        }
        Ok(link)
    }

    /// A remote actor starts over as `incarnation` (told to restart): nothing sent yet.
    pub fn restarted(&mut self, incarnation: u32) {
        let b = &mut self.beat;
        b.cell.incarnation.store(incarnation, Ordering::SeqCst);
        b.cell.sent.store(0, Ordering::SeqCst);
        b.last = None;
        b.done = None;
    }

    /// A remote actor back in the run after losing its learner, as `incarnation`: nothing
    /// sent yet, and the learner's first beat may take as long as a join's.
    pub fn rejoined(&mut self, incarnation: u32) {
        self.restarted(incarnation);
        self.heard_once = false;
        self.last_heard = Instant::now();
        self.asked_handover = None;
    }

    fn open_with(
        run: &str,
        slot: u32,
        slots: Limits,
        rollout_len: usize,
        beat: Beat,
    ) -> Result<Self, WireError> {
        let node = super::node(&format!(
            "ganglion-actor-{run}-{slot}-{}",
            std::process::id()
        ))?;
        let weights = super::weights(&node, run, slots)?
            .subscriber_builder()
            .create()
            .map_err(iox("weights subscriber"))?;
        let handover = super::handover::service(&node, run, slots)?
            .subscriber_builder()
            .create()
            .map_err(iox("handover subscriber"))?;
        let deadline = BACKPRESSURE_TIMEOUT;
        let rollouts = super::rollouts(&node, run, slots)?
            .publisher_builder()
            .initial_max_slice_len(rollout_len)
            .max_loaned_samples(1)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .set_backpressure_handler(move |info: &iceoryx2::port::BackpressureInfo| {
                if info.elapsed_time > deadline {
                    iceoryx2::port::BackpressureAction::DiscardData
                } else {
                    iceoryx2::port::BackpressureAction::Retry
                }
            })
            .create()
            .map_err(iox("rollout publisher"))?;
        let listener = super::to_actors(&node, run, slots)?
            .listener_builder()
            .create()
            .map_err(iox("event listener"))?;
        let notifier = super::to_learner(&node, run, slots)?
            .notifier_builder()
            .create()
            .map_err(iox("event notifier"))?;
        Ok(ActorLink {
            weights,
            handover,
            slot,
            asked_handover: None,
            rollouts,
            listener,
            notifier,
            waitset: super::waitset()?,
            tag: super::run_tag(run),
            learner: super::learner_node_name(run),
            restart_id: ev_restart(slot as usize),
            rollout_len,
            last_heard: Instant::now(),
            heard_once: false,
            overtaken: None,
            linked: false,
            waker: super::Waker::default(),
            beat,
            _node: node,
        })
    }

    /// The run tag every header of this run carries.
    pub fn tag(&self) -> u64 {
        self.tag
    }

    /// Waits up to one [`TICK`] for the learner. Fails when the learner is gone: silent for
    /// [`LEARNER_SILENCE`] with its node dead, or silent for three times that.
    pub fn wait(&mut self) -> Result<Heard, WireError> {
        let guard = self
            .waitset
            .attach_notification(&self.listener)
            .map_err(iox("waitset"))?;
        let (mut stop, mut restart, mut heard, mut resend) = (false, false, false, false);
        let mut weights = false;
        let timeout = match self.overtaken {
            Some(t) if t.elapsed() < super::OVERTAKEN_FOR => super::OVERTAKEN_POLL,
            _ => TICK,
        };
        let resend_id = self.beat.resend_id;
        let _ = self.waitset.wait_and_process_once_with_timeout(
            |_| {
                let _ = self.listener.try_wait(|ev| {
                    heard = true;
                    stop |= ev.id == EV_STOP;
                    restart |= ev.id == self.restart_id;
                    weights |= ev.id == super::EV_WEIGHTS;
                    resend |= ev.id == resend_id;
                });
                CallbackProgression::Continue
            },
            timeout,
        );
        drop(guard);
        if weights
            && self
                .overtaken
                .is_none_or(|t| t.elapsed() >= super::OVERTAKEN_FOR)
        {
            self.overtaken = Some(Instant::now());
        }
        if heard {
            self.last_heard = Instant::now();
            self.heard_once = true;
        }
        if resend {
            self.resend()?;
        }
        self.ask_for_weights();
        if restart {
            return Ok(Heard::Restart);
        }
        if stop {
            return Ok(Heard::Stop);
        }
        let silent = self.last_heard.elapsed();
        // Over the link, the first beat comes once the link has found the learner's services.
        let limit = if self.linked && !self.heard_once {
            JOIN_TIMEOUT
        } else {
            LEARNER_SILENCE
        };
        if silent > limit && (!super::node_alive(&self.learner)? || silent > 3 * LEARNER_SILENCE) {
            return Err(WireError::LearnerGone(silent.as_secs_f64()));
        }
        Ok(Heard::Nothing)
    }

    /// The learner's cursors of this slot's `n_envs` envs (from `first_env`, `n_act` actions
    /// per step) at the start of weights `version`, once it has handed them over; until then
    /// it asks for them every [`super::handover::ASK_EVERY`].
    pub fn handover(
        &mut self,
        version: u64,
        first_env: usize,
        n_envs: usize,
        n_act: usize,
    ) -> Result<Option<Vec<ganglion_rollout::episode::EnvCursor>>, WireError> {
        let mut found = None;
        while let Some(s) = self.handover.receive().map_err(iox("handover receive"))? {
            let h = s.user_header();
            if h.is_for(self.tag, self.slot, version, first_env, n_envs) {
                match super::handover::decode(s.payload(), n_envs, n_act) {
                    Ok(c) => found = Some(c),
                    Err(e) => eprintln!(
                        "ganglion-actor {}: dropped a handover of version {version}: {e}",
                        self.slot
                    ),
                }
            }
        }
        if found.is_none()
            && self
                .asked_handover
                .is_none_or(|t| t.elapsed() >= super::handover::ASK_EVERY)
        {
            self.notify(super::ev_handover(self.slot as usize));
            self.asked_handover = Some(Instant::now());
        }
        Ok(found)
    }

    /// The newest weights received, if any arrived since the last call.
    pub fn newest_weights(&mut self) -> Result<Option<Weights>, WireError> {
        let mut newest = None;
        while let Some(s) = self.weights.receive().map_err(iox("weights receive"))? {
            newest = Some(s);
        }
        if newest.is_some() {
            self.overtaken = None;
        }
        if let Some(s) = &newest
            && self.beat.done.is_none_or(|d| s.user_header().version > d)
        {
            self.beat.waiting_since = Instant::now();
        }
        Ok(newest.map(Weights))
    }

    /// A remote actor that has waited [`ASK_AFTER`] for newer weights asks for them again.
    fn ask_for_weights(&mut self) {
        let b = &mut self.beat;
        if self.linked && b.waiting_since.elapsed() > ASK_AFTER && b.asked.elapsed() > ASK_AFTER {
            b.asked = Instant::now();
            self.notify(EV_WANT_WEIGHTS);
        }
    }

    /// Sends the last rollout again (the learner says it never arrived).
    fn resend(&mut self) -> Result<(), WireError> {
        let Some((h, payload)) = self.beat.last.as_ref() else {
            return Ok(());
        };
        let mut s = self
            .rollouts
            .loan_slice(payload.len())
            .map_err(iox("rollout loan"))?;
        s.payload_mut().copy_from_slice(payload);
        *s.user_header_mut() = *h;
        eprintln!(
            "ganglion-actor {}: the learner asked again for rollout {} (incarnation {}, version {}): sent again",
            h.actor, h.seq, h.incarnation, h.version
        );
        s.send().map_err(iox("rollout send"))?;
        self.notify(EV_ROLLOUT);
        Ok(())
    }

    /// Raises `ev` on `to-learner` and wakes the link, which carries it (and any sample sent
    /// before it) to the learner at once.
    fn notify(&self, ev: EventId) {
        let _ = self.notifier.notify_with_custom_event_id(ev);
        self.waker.wake();
    }

    /// Loans a rollout sample of this actor's rollout length.
    pub fn loan_rollout(&self) -> Result<RolloutLoan, WireError> {
        let s = self
            .rollouts
            .loan_slice(self.rollout_len)
            .map_err(iox("rollout loan"))?;
        Ok(RolloutLoan(s))
    }

    /// Test-only (`GANGLION_FAULT_ACTOR=lose:SLOT:N`): everything [`ActorLink::send_rollout`]
    /// does but the send, as if the sample were lost in shared memory.
    pub fn lose_rollout(&mut self, loan: RolloutLoan, header: RolloutHeader) {
        self.beat.last = Some((header, loan.0.payload().to_vec()));
        self.beat.sent(&header);
    }

    /// Sends a filled rollout with its header and wakes the learner. Returns how many
    /// learners it reached (0: none, or a full learner buffer for [`BACKPRESSURE_TIMEOUT`]).
    pub fn send_rollout(
        &mut self,
        mut loan: RolloutLoan,
        header: RolloutHeader,
    ) -> Result<usize, WireError> {
        *loan.0.user_header_mut() = header;
        self.beat.last = Some((header, loan.0.payload().to_vec()));
        let reached = loan.0.send().map_err(iox("rollout send"))?;
        self.beat.sent(&header);
        self.notify(EV_ROLLOUT);
        Ok(reached)
    }
}
