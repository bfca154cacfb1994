//! An actor's end of the wire: its ports on the run's services, the WaitSet it waits in, the
//! learner's liveness, and the loan and send of its rollouts.

use super::{
    BACKPRESSURE_TIMEOUT, EV_ROLLOUT, EV_STOP, Ipc, LEARNER_SILENCE, RolloutHeader, TICK,
    WeightsHeader, WireError, ev_restart, iox,
};
use iceoryx2::port::event_id::EventId;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut::SampleMut;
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
    rollouts: Publisher<Ipc, [f32], RolloutHeader>,
    listener: Listener<Ipc>,
    notifier: Notifier<Ipc>,
    waitset: WaitSet<Ipc>,
    tag: u64,
    learner: String,
    restart_id: EventId,
    rollout_len: usize,
    last_heard: Instant,
    _node: Node<Ipc>,
}

impl ActorLink {
    /// Opens the services of run `run` (with `slots` actor slots) as the actor of `slot`,
    /// whose rollouts are `rollout_len` floats.
    pub fn open(run: &str, slot: u32, slots: usize, rollout_len: usize) -> Result<Self, WireError> {
        let node = super::node(&format!("ganglion-actor-{run}-{slot}"))?;
        let weights = super::weights(&node, run, slots)?
            .subscriber_builder()
            .create()
            .map_err(iox("weights subscriber"))?;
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
            rollouts,
            listener,
            notifier,
            waitset: super::waitset()?,
            tag: super::run_tag(run),
            learner: super::learner_node_name(run),
            restart_id: ev_restart(slot as usize),
            rollout_len,
            last_heard: Instant::now(),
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
        let (mut stop, mut restart, mut heard) = (false, false, false);
        let _ = self.waitset.wait_and_process_once_with_timeout(
            |_| {
                let _ = self.listener.try_wait(|ev| {
                    heard = true;
                    stop |= ev.id == EV_STOP;
                    restart |= ev.id == self.restart_id;
                });
                CallbackProgression::Continue
            },
            TICK,
        );
        drop(guard);
        if heard {
            self.last_heard = Instant::now();
        }
        if restart {
            return Ok(Heard::Restart);
        }
        if stop {
            return Ok(Heard::Stop);
        }
        let silent = self.last_heard.elapsed();
        if silent > LEARNER_SILENCE
            && (!super::node_alive(&self.learner)? || silent > 3 * LEARNER_SILENCE)
        {
            return Err(WireError::LearnerGone(silent.as_secs_f64()));
        }
        Ok(Heard::Nothing)
    }

    /// The newest weights received, if any arrived since the last call.
    pub fn newest_weights(&self) -> Result<Option<Weights>, WireError> {
        let mut newest = None;
        while let Some(s) = self.weights.receive().map_err(iox("weights receive"))? {
            newest = Some(s);
        }
        Ok(newest.map(Weights))
    }

    /// Loans a rollout sample of this actor's rollout length.
    pub fn loan_rollout(&self) -> Result<RolloutLoan, WireError> {
        let s = self
            .rollouts
            .loan_slice(self.rollout_len)
            .map_err(iox("rollout loan"))?;
        Ok(RolloutLoan(s))
    }

    /// Sends a filled rollout with its header and wakes the learner. Returns how many
    /// learners it reached (0: none, or a full learner buffer for [`BACKPRESSURE_TIMEOUT`]).
    pub fn send_rollout(
        &self,
        mut loan: RolloutLoan,
        header: RolloutHeader,
    ) -> Result<usize, WireError> {
        *loan.0.user_header_mut() = header;
        let reached = loan.0.send().map_err(iox("rollout send"))?;
        let _ = self.notifier.notify_with_custom_event_id(EV_ROLLOUT);
        Ok(reached)
    }
}
