//! The learner's end of the wire: its ports on the run's services, the WaitSet it waits in,
//! and the heartbeat thread that keeps its actors alive while it trains.

use super::guard::{FrameGuard, FrameRules, RefusedFrames};
use super::{
    ActorStatus, Announcement, Bridge, EV_HEARTBEAT, EV_STOP, EV_WANT_WEIGHTS, EV_WEIGHTS,
    Endpoint, HandoverHeader, Ipc, JoinInfo, Limits, RolloutHeader, Side, TICK, WeightsHeader,
    WireError, ev_resend, ev_restart, iox,
};
use ganglion_common::norm::Normaliser;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

/// The learner's ports of one run. Built before any actor starts, so the services carry the
/// learner's QoS; the ports are dropped before their node.
pub struct LearnerLink {
    /// The link to other hosts (`--listen`), and what it announces to joining actors.
    remote: Option<(Bridge, Announcement)>,
    /// What the link's guard refused.
    refused: Arc<RefusedFrames>,
    /// Wakes the link thread after a send (a no-op without `--listen`).
    waker: super::Waker,
    /// Every actor's status beats (what it sent), local and remote.
    status: Subscriber<Ipc, ActorStatus, ()>,
    slots: usize,
    weights: Publisher<Ipc, [f32], WeightsHeader>,
    rollouts: Subscriber<Ipc, [f32], RolloutHeader>,
    handover: Publisher<Ipc, [u8], HandoverHeader>,
    wake: Listener<Ipc>,
    notifier: Notifier<Ipc>,
    waitset: WaitSet<Ipc>,
    heartbeat: Heartbeat,
    tag: u64,
    _node: Node<Ipc>,
}

impl LearnerLink {
    /// Opens the services of run `run` for `slots` actors and starts the heartbeat; with
    /// `listen`, also the link that lets actors on other hosts join. `n_weights` is the
    /// weights payload length in floats.
    pub fn open(
        run: &str,
        slots: usize,
        n_weights: usize,
        listen: Option<Listen>,
    ) -> Result<Self, WireError> {
        let limits = match listen {
            Some(_) => Limits::linked(slots),
            None => Limits::from(slots),
        };
        let node = super::node(&super::learner_node_name(run))?;
        let weights = super::weights(&node, run, limits)?
            .publisher_builder()
            .initial_max_slice_len(n_weights)
            .max_loaned_samples(1)
            .create()
            .map_err(iox("weights publisher"))?;
        let rollouts = super::rollouts(&node, run, limits)?
            .subscriber_builder()
            .create()
            .map_err(iox("rollout subscriber"))?;
        let handover = super::handover::service(&node, run, limits)?
            .publisher_builder()
            .initial_max_slice_len(4096)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .max_loaned_samples(1)
            .create()
            .map_err(iox("handover publisher"))?;
        let wake = super::to_learner(&node, run, limits)?
            .listener_builder()
            .create()
            .map_err(iox("event listener"))?;
        let notifier = super::to_actors(&node, run, limits)?
            .notifier_builder()
            .create()
            .map_err(iox("event notifier"))?;
        let waitset = super::waitset()?;
        let heartbeat = Heartbeat::start(run, limits)?;
        let status = super::join::status(&node, run, limits)?
            .subscriber_builder()
            .create()
            .map_err(iox("status subscriber"))?;
        let refused = Arc::new(RefusedFrames::default());
        let remote = match listen {
            None => None,
            Some(l) => {
                let announcement = Announcement::new(&l.join);
                let extra = announcement.extra(run);
                if l.endpoint.is_tls() {
                    super::Refusals::install();
                }
                let rules = FrameRules {
                    run_tag: super::run_tag(run),
                    slots,
                    shape: l.rollout,
                };
                let guard = FrameGuard::new(rules, refused.clone());
                let bridge = Bridge::start(
                    &l.endpoint,
                    Side::Listen,
                    l.tls.as_ref(),
                    Some(run),
                    Some(extra),
                    Some(guard),
                )?;
                Some((bridge, announcement))
            }
        };
        let waker = remote.as_ref().map(|(b, _)| b.waker()).unwrap_or_default();
        Ok(LearnerLink {
            remote,
            refused,
            waker,
            status,
            slots,
            weights,
            rollouts,
            handover,
            wake,
            notifier,
            waitset,
            heartbeat,
            tag: super::run_tag(run),
            _node: node,
        })
    }

    /// The frames and offers the link's guard refused so far.
    pub fn refused_frames(&self) -> &RefusedFrames {
        &self.refused
    }

    /// Whether actors on other hosts may join.
    pub fn is_remote(&self) -> bool {
        self.remote.is_some()
    }

    /// Hands every status beat of an actor received so far to `each`.
    pub fn receive_statuses(&self, mut each: impl FnMut(&ActorStatus)) -> Result<(), WireError> {
        while let Some(s) = self.status.receive().map_err(iox("status receive"))? {
            let p = s.payload();
            let ours = p.run_tag == self.tag && (p.actor as usize) < self.slots;
            if ours && p.layout_version == super::LAYOUT_VERSION {
                each(p);
            }
        }
        Ok(())
    }

    /// Asks the remote actor of `slot` to send its last rollout again.
    pub fn request_resend(&self, slot: usize) {
        self.notify(ev_resend(slot, self.slots));
    }

    /// What joining actors learn from now on.
    pub fn announce(&self, join: &JoinInfo) {
        if let Some((_, a)) = &self.remote {
            a.update(join);
        }
    }

    /// The run tag every header of this run carries.
    pub fn tag(&self) -> u64 {
        self.tag
    }

    /// Publishes weights `version` (the parameters and the frozen normaliser) and wakes the
    /// actors.
    pub fn publish_weights(
        &self,
        version: u64,
        params: &[f32],
        norm: &Normaliser,
    ) -> Result<(), WireError> {
        super::send_weights(&self.weights, self.tag, version, params, norm)?;
        self.notify(EV_WEIGHTS);
        Ok(())
    }

    /// Waits up to `timeout` for an actor's event, then hands the current weights to
    /// subscribers that connected since the last publish (late and respawned actors).
    pub fn wait(&self, timeout: Duration) -> Result<Woke, WireError> {
        let _guard = self
            .waitset
            .attach_notification(&self.wake)
            .map_err(iox("waitset"))?;
        let _ = self
            .waitset
            .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, timeout);
        let mut woke = Woke::default();
        let _ = self.wake.try_wait(|ev| {
            woke.want_weights |= ev.id == EV_WANT_WEIGHTS;
            woke.rollout |= ev.id == super::EV_ROLLOUT;
            if let Some(k) = super::handover_slot(ev.id, self.slots)
                && !woke.handovers.contains(&k)
            {
                woke.handovers.push(k);
            }
        });
        let _ = self.weights.update_connections();
        let _ = self.handover.update_connections();
        Ok(woke)
    }

    /// Hands the actor of `slot` the cursors of its envs (from `first_env`) at the start of
    /// weights `version`.
    pub fn hand_over(
        &self,
        slot: usize,
        version: u64,
        first_env: usize,
        cursors: &[ganglion_rollout::episode::EnvCursor],
    ) -> Result<(), WireError> {
        let bytes = super::handover::encode(cursors);
        let s = self
            .handover
            .loan_slice_uninit(bytes.len())
            .map_err(iox("handover loan"))?;
        let mut s = s.write_from_slice(&bytes);
        *s.user_header_mut() =
            HandoverHeader::new(self.tag, slot as u32, version, first_env, cursors.len());
        s.send().map_err(iox("handover send"))?;
        self.waker.wake();
        Ok(())
    }

    /// Hands every rollout received so far, header and payload, to `each`.
    pub fn receive_rollouts(
        &self,
        mut each: impl FnMut(&RolloutHeader, &[f32]),
    ) -> Result<(), WireError> {
        while let Some(s) = self.rollouts.receive().map_err(iox("rollout receive"))? {
            each(s.user_header(), s.payload());
        }
        Ok(())
    }

    /// Tells the actor of `slot` to restart (its envs are ahead of the learner's cursors).
    pub fn tell_restart(&self, slot: usize) {
        self.notify(ev_restart(slot));
    }

    /// Raises `ev` on `to-actors` and wakes the link, which carries it (and any sample sent
    /// before it) to remote actors at once.
    fn notify(&self, ev: iceoryx2::port::event_id::EventId) {
        let _ = self.notifier.notify_with_custom_event_id(ev);
        self.waker.wake();
    }

    /// A handle that stops the actors, for the thread that supervises them.
    pub fn control(&self) -> ActorControl {
        ActorControl(self.heartbeat.shared.clone())
    }
}

impl Drop for LearnerLink {
    /// Remote actors hear the stop only through the link: keep it up a few beats after the
    /// stop began, before the link thread ends.
    fn drop(&mut self) {
        if self.remote.is_some() {
            self.heartbeat.shared.stopping.store(true, Ordering::SeqCst);
            std::thread::sleep(3 * TICK);
        }
    }
}

/// What actors asked for while the learner waited.
#[derive(Debug, Default)]
pub struct Woke {
    /// A remote actor asked for the current weights again.
    pub want_weights: bool,
    /// An actor said it sent a rollout.
    pub rollout: bool,
    /// Slots whose new actor waits for its handover.
    pub handovers: Vec<usize>,
}

/// What `--listen` needs: where to listen, and what joining actors learn.
pub struct Listen {
    pub endpoint: Endpoint,
    /// The learner's certificate folder (`tls/` endpoints).
    pub tls: Option<super::TlsFiles>,
    pub join: JoinInfo,
    /// The shape of one slot's rollout, which the link's guard admits.
    pub rollout: ganglion_rollout::RolloutShape,
}

/// Stops the actors of a run from any thread: the heartbeat thread sends the stop event in
/// place of its beats from then on.
#[derive(Clone)]
pub struct ActorControl(Arc<Shared>);

impl ActorControl {
    /// Every actor of the run is told to stop, now and every [`STOP_REPEAT`] after.
    pub fn stop_actors(&self) {
        self.0.stopping.store(true, Ordering::SeqCst);
    }
}

struct Shared {
    stopping: AtomicBool,
    quit: AtomicBool,
}

/// How often the stop event is repeated once the actors are told to stop.
pub const STOP_REPEAT: Duration = Duration::from_millis(20);

/// A thread with its own node that beats [`EV_HEARTBEAT`] on `to-actors` every [`TICK`],
/// whatever the learner's main thread is busy with (an update takes seconds; an actor that
/// hears nothing for [`super::LEARNER_SILENCE`] exits).
struct Heartbeat {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl Heartbeat {
    fn start(run: &str, limits: Limits) -> Result<Self, WireError> {
        let shared = Arc::new(Shared {
            stopping: AtomicBool::new(false),
            quit: AtomicBool::new(false),
        });
        let (run, flags) = (run.to_string(), shared.clone());
        // Its node and notifier exist before any actor looks for them.
        let thread = super::spawn_when_ready(
            "heartbeat",
            |detail| WireError::Iox {
                what: "heartbeat thread".into(),
                detail,
            },
            move |ready| beat(&run, limits, &flags, ready),
        )?;
        Ok(Heartbeat {
            shared,
            thread: Some(thread),
        })
    }
}

impl Drop for Heartbeat {
    fn drop(&mut self) {
        self.shared.quit.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn beat(
    run: &str,
    limits: Limits,
    flags: &Shared,
    ready: std::sync::mpsc::Sender<Result<(), WireError>>,
) {
    let setup = || -> Result<_, WireError> {
        let node = super::node(&format!("ganglion-heartbeat-{run}"))?;
        let notifier = super::to_actors(&node, run, limits)?
            .notifier_builder()
            .create()
            .map_err(iox("heartbeat notifier"))?;
        Ok((node, notifier))
    };
    let (node, notifier) = match setup() {
        Ok(x) => {
            let _ = ready.send(Ok(()));
            x
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    let mut last = std::time::Instant::now() - TICK;
    while !flags.quit.load(Ordering::SeqCst) {
        if flags.stopping.load(Ordering::SeqCst) {
            let _ = notifier.notify_with_custom_event_id(EV_STOP);
        } else if last.elapsed() >= TICK {
            let _ = notifier.notify_with_custom_event_id(EV_HEARTBEAT);
            last = std::time::Instant::now();
        }
        std::thread::sleep(STOP_REPEAT);
    }
    drop(notifier);
    let _ = node.try_cleanup_dead_nodes();
}
