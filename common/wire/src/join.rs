//! What only remote actors need: the join (how an actor on another host learns its run) and
//! the actors' status beats (liveness across hosts, and what each actor has sent).
//!
//! - [`JOIN`] (pub/sub `[u8]`, JSON [`JoinInfo`]): the learner's run id, `config.toml`, start,
//!   each slot's next incarnation and, for a resumed start, the env cursors. Re-sent every
//!   [`ANNOUNCE_EVERY`] by the learner's link thread, since the link forwards a sample once, to
//!   whoever is connected then.
//! - `ganglion/<run>/status` (pub/sub [`ActorStatus`]): every actor (local ones too, for lost
//!   rollouts) beats its slot,
//!   incarnation, rollouts sent and the version of the last one every [`TICK`] from a thread
//!   of its own. A slot silent for [`ACTOR_SILENCE`] is presumed dead; a rollout an actor says
//!   it sent that has not arrived is requested again.

use super::{Extra, Ipc, JOIN, Limits, TICK, WireError, iox};
use ganglion_rollout::episode::EnvCursor;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How often the learner re-sends its [`JoinInfo`].
pub const ANNOUNCE_EVERY: Duration = Duration::from_millis(300);
/// A remote actor whose status beats stop for this long is presumed dead.
pub const ACTOR_SILENCE: Duration = Duration::from_secs(2);
/// Processes of one host that may hold the join service at once.
const JOIN_PORTS: usize = 16;

/// What an actor joining over the link learns of its run.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct JoinInfo {
    pub run_id: String,
    /// The run folder's `config.toml`.
    pub config: String,
    /// The learner start (as `pipeline.toml`'s `start`).
    pub start: u32,
    /// Whether this start resumed from a checkpoint.
    pub resumed: bool,
    /// Per slot: the incarnation an actor that joins the slot now takes.
    pub incarnations: Vec<u32>,
    /// A resumed start's env cursors in global env order (empty for a fresh one), where its
    /// first actors' envs begin.
    pub cursors: Vec<EnvCursor>,
}

fn join_service(
    node: &Node<Ipc>,
) -> Result<publish_subscribe::PortFactory<Ipc, [u8], ()>, WireError> {
    node.service_builder(&ServiceName::new(JOIN).map_err(iox("service name"))?)
        .publish_subscribe::<[u8]>()
        .max_publishers(JOIN_PORTS)
        .max_subscribers(JOIN_PORTS)
        .max_nodes(2 * JOIN_PORTS + 2)
        .history_size(1)
        .subscriber_max_buffer_size(1)
        .subscriber_max_borrowed_samples(2)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(iox("join service"))
}

/// The learner's side of the join: the newest [`JoinInfo`], sent by the link thread.
#[derive(Clone)]
pub struct Announcement(Arc<Mutex<Vec<u8>>>);

impl Announcement {
    pub fn new(info: &JoinInfo) -> Self {
        let a = Announcement(Arc::new(Mutex::new(Vec::new())));
        a.update(info);
        a
    }

    pub fn update(&self, info: &JoinInfo) {
        let bytes = serde_json::to_vec(info).unwrap_or_default();
        if let Ok(mut b) = self.0.lock() {
            *b = bytes;
        }
    }

    /// The link thread's job: a publisher on its own node, re-sending the newest info.
    pub fn extra(&self, run: &str) -> Extra {
        let (bytes, name) = (self.0.clone(), format!("ganglion-join-{run}"));
        Box::new(move || {
            let node = super::node(&name)?;
            let publisher = join_service(&node)?
                .publisher_builder()
                .allocation_strategy(AllocationStrategy::PowerOfTwo)
                .initial_max_slice_len(4096)
                .create()
                .map_err(iox("join publisher"))?;
            let mut last = Instant::now() - ANNOUNCE_EVERY;
            Ok(Box::new(move || {
                if last.elapsed() < ANNOUNCE_EVERY {
                    return;
                }
                last = Instant::now();
                let Ok(b) = bytes.lock() else { return };
                if let Ok(s) = publisher.loan_slice_uninit(b.len()) {
                    let _ = s.write_from_slice(&b).send();
                }
                let _ = &node;
            }))
        })
    }
}

/// An actor's side of the join.
pub struct JoinListener {
    sub: Subscriber<Ipc, [u8], ()>,
    _node: Node<Ipc>,
}

impl JoinListener {
    /// Opens the join service; do so before the link starts, so it carries our QoS.
    pub fn open(name: &str) -> Result<Self, WireError> {
        let node = super::node(name)?;
        let sub = join_service(&node)?
            .subscriber_builder()
            .create()
            .map_err(iox("join subscriber"))?;
        Ok(JoinListener { sub, _node: node })
    }

    /// The newest [`JoinInfo`] received since the last call.
    pub fn newest(&self) -> Result<Option<JoinInfo>, WireError> {
        let mut newest = None;
        while let Some(s) = self.sub.receive().map_err(iox("join receive"))? {
            newest = Some(s);
        }
        let Some(s) = newest else { return Ok(None) };
        serde_json::from_slice(s.payload())
            .map(Some)
            .map_err(|e| WireError::Link {
                what: "join".into(),
                detail: format!("the learner's run announcement is malformed: {e}"),
            })
    }
}

/// A remote actor's status beat.
#[derive(Debug, Default, Clone, Copy, ZeroCopySend)]
#[repr(C)]
pub struct ActorStatus {
    pub run_tag: u64,
    pub actor: u32,
    pub incarnation: u32,
    /// Rollouts this incarnation sent.
    pub sent: u32,
    /// [`LAYOUT_VERSION`](super::LAYOUT_VERSION) of the actor that beats.
    pub layout_version: u32,
    /// Weights version of the last rollout sent (meaningless while `sent` is 0).
    pub version: u64,
}

pub type StatusService = publish_subscribe::PortFactory<Ipc, ActorStatus, ()>;

pub fn status(node: &Node<Ipc>, run: &str, limits: Limits) -> Result<StatusService, WireError> {
    let ports = 2 * limits.slots + 2 + limits.links;
    node.service_builder(&super::name(run, "status")?)
        .publish_subscribe::<ActorStatus>()
        .max_publishers(ports)
        .max_subscribers(1 + limits.links)
        .max_nodes(ports + 3)
        .history_size(0)
        .subscriber_max_buffer_size(4)
        .subscriber_max_borrowed_samples(2)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(iox("status service"))
}

/// What a remote actor's status thread beats; the actor's link updates it as it sends.
#[derive(Default)]
pub struct StatusCell {
    pub incarnation: AtomicU32,
    pub sent: AtomicU32,
    pub version: AtomicU64,
}

/// The thread that beats an actor's [`ActorStatus`] every [`TICK`].
pub struct StatusBeat {
    quit: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl StatusBeat {
    pub fn start(
        run: &str,
        slot: u32,
        limits: Limits,
        cell: Arc<StatusCell>,
    ) -> Result<Self, WireError> {
        let node = super::node(&format!(
            "ganglion-status-{run}-{slot}-{}",
            std::process::id()
        ))?;
        // The service exists (with our QoS) before this returns; the thread makes its port.
        drop(status(&node, run, limits)?);
        let quit = Arc::new(AtomicBool::new(false));
        let (q, run, tag) = (quit.clone(), run.to_string(), super::run_tag(run));
        let thread = std::thread::Builder::new()
            .name("status".into())
            .spawn(move || {
                let Ok(svc) = status(&node, &run, limits) else {
                    return;
                };
                let Ok(publisher): Result<Publisher<Ipc, ActorStatus, ()>, _> =
                    svc.publisher_builder().create()
                else {
                    return;
                };
                while !q.load(Ordering::SeqCst) {
                    let s = ActorStatus {
                        run_tag: tag,
                        actor: slot,
                        incarnation: cell.incarnation.load(Ordering::SeqCst),
                        sent: cell.sent.load(Ordering::SeqCst),
                        layout_version: super::LAYOUT_VERSION,
                        version: cell.version.load(Ordering::SeqCst),
                    };
                    let _ = publisher.send_copy(s);
                    std::thread::sleep(TICK);
                }
            })
            .map_err(|e| WireError::Link {
                what: "status thread".into(),
                detail: e.to_string(),
            })?;
        Ok(StatusBeat {
            quit,
            thread: Some(thread),
        })
    }
}

impl Drop for StatusBeat {
    fn drop(&mut self) {
        self.quit.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
