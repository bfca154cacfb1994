//! The wire between the learner and its actors: iceoryx2 service names, QoS, headers and the
//! checks every received sample goes through. Both sides build their services here, so their
//! QoS can never disagree.
//!
//! Services of one run, all named `ganglion/<run id>/…`:
//! - `weights` (pub/sub `[f32]` + [`WeightsHeader`]): the learner's flat parameters followed by
//!   the normaliser's mean and inverse std. History 1, safe overflow on: the newest weights only.
//! - `rollouts` (pub/sub `[f32]` + [`RolloutHeader`]): one publisher per actor, safe overflow
//!   off, so no rollout is ever overwritten unread.
//! - `to-actors` (event): [`EV_WEIGHTS`], [`EV_HEARTBEAT`], [`EV_STOP`], [`ev_restart`].
//! - `to-learner` (event): [`EV_ROLLOUT`]; a dead actor's notifier raises [`EV_ACTOR_DEAD`].
//!
//! The two ends are [`LearnerLink`] and [`ActorLink`]: they own the ports, the WaitSet, the
//! heartbeat and the loan and send of samples, so the binaries never touch iceoryx2.

mod actor;
mod carrier;
mod guard;
mod handover;
mod header;
mod join;
mod learner;
mod remote;
mod tls;

pub use actor::{ActorLink, Heard, Reach, RolloutLoan, Weights};
pub use carrier::Waker;
pub use guard::{FrameKind, FrameRules, RefusedFrames};
pub use handover::{HandoverHeader, ev_handover, handover_slot};
pub use header::{Reject, RolloutHeader, WeightsHeader, checksum};
pub use join::{ACTOR_SILENCE, ActorStatus, Announcement, JoinInfo, JoinListener};
pub use learner::{ActorControl, LearnerLink, Listen, STOP_REPEAT, Woke};
pub use remote::{Bridge, Endpoint, Extra, JOIN, JOIN_TIMEOUT, Limits, Side};
pub use tls::{Refusal, RefusalLog, Refusals, TlsFiles};

/// Loans a weights sample, writes `params` and `norm` into it and sends it.
pub fn send_weights(
    publisher: &iceoryx2::port::publisher::Publisher<Ipc, [f32], WeightsHeader>,
    run_tag: u64,
    version: u64,
    params: &[f32],
    norm: &ganglion_common::norm::Normaliser,
) -> Result<(), WireError> {
    let len = WeightsHeader::payload_len(params.len(), norm.mean.len());
    let mut s = publisher
        .loan_slice_uninit(len)
        .map_err(iox("weights loan"))?;
    let h = WeightsHeader::fill(run_tag, version, params, norm, s.payload_mut());
    // SAFETY: `fill` wrote every float of the payload.
    let mut s = unsafe { s.assume_init() };
    *s.user_header_mut() = h;
    s.send().map_err(iox("weights send"))?;
    Ok(())
}

use iceoryx2::port::event_id::EventId;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use std::time::Duration;

/// Each learner start's incarnations begin at `start × INCARNATIONS_PER_START`; the rest is
/// the slot's respawn count within that start.
pub const INCARNATIONS_PER_START: u32 = 1 << 16;

/// Where an actor's envs begin, by its incarnation. Actor and learner both decide it here, so
/// the learner's env cursors always describe the actor's envs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EnvStart {
    /// The first actor of a resumed start: the envs the checkpoint describes.
    Restore,
    /// The first actor of a fresh start: each env's first episode (the in-process streams).
    Fresh,
    /// Any later actor of the slot: the envs the learner's cursors describe, which it hands
    /// over when asked (`handover.rs`), so a restart changes no bit of the run.
    Handover,
}

pub fn env_start(incarnation: u32, resumed: bool) -> EnvStart {
    match (incarnation.is_multiple_of(INCARNATIONS_PER_START), resumed) {
        (true, true) => EnvStart::Restore,
        (true, false) => EnvStart::Fresh,
        (false, _) => EnvStart::Handover,
    }
}

/// Bumped whenever a header or payload layout changes.
pub const LAYOUT_VERSION: u32 = 4;
pub const WEIGHTS_MAGIC: u64 = u64::from_le_bytes(*b"GNGLWGT1");
pub const ROLLOUT_MAGIC: u64 = u64::from_le_bytes(*b"GNGLROL1");

pub const EV_WEIGHTS: EventId = EventId::new(1);
pub const EV_HEARTBEAT: EventId = EventId::new(2);
pub const EV_STOP: EventId = EventId::new(3);
pub const EV_ROLLOUT: EventId = EventId::new(4);
pub const EV_ACTOR_DEAD: EventId = EventId::new(5);
/// `EV_RESTART_BASE + slot` on `to-actors`: the learner refused a rollout of that slot's actor,
/// whose envs are therefore ahead of the learner's cursors; the actor exits with
/// [`RESTART_EXIT_CODE`] and a fresh one takes the slot.
const EV_RESTART_BASE: usize = 8;

/// The event that tells the actor of `slot` to restart.
pub fn ev_restart(slot: usize) -> EventId {
    EventId::new(EV_RESTART_BASE + slot)
}

/// The event that asks the remote actor of `slot` (of `slots`) to send its last rollout again:
/// its status says it sent it, and it never arrived.
pub fn ev_resend(slot: usize, slots: usize) -> EventId {
    EventId::new(EV_RESTART_BASE + slots + slot)
}

/// An actor asks for the current weights again (raised by a remote actor that waits for
/// weights: the link forwards a sample once, to whoever is connected then).
pub const EV_WANT_WEIGHTS: EventId = EventId::new(6);

/// Exit code of an actor that the learner told to restart; not counted as a crash.
pub const RESTART_EXIT_CODE: u8 = 75;

/// How often the learner beats and refreshes late subscribers.
pub const TICK: Duration = Duration::from_millis(100);
/// How often a process polls for a sample whose event came first: over the link, an event and
/// its sample travel separately, and the event often wins.
pub const OVERTAKEN_POLL: Duration = Duration::from_millis(1);
/// How long a process polls for such a sample before it waits for events again.
pub const OVERTAKEN_FOR: Duration = Duration::from_millis(200);
/// An actor that hears nothing from its learner for this long exits.
pub const LEARNER_SILENCE: Duration = Duration::from_secs(2);
/// A rollout send blocked this long by a full learner buffer is given up.
pub const BACKPRESSURE_TIMEOUT: Duration = Duration::from_secs(2);

pub type Ipc = ipc::Service;
pub type WeightsService = publish_subscribe::PortFactory<Ipc, [f32], WeightsHeader>;
pub type RolloutService = publish_subscribe::PortFactory<Ipc, [f32], RolloutHeader>;
pub type EventService = event::PortFactory<Ipc>;

#[derive(Debug, thiserror::Error)]
pub enum WireError {
    #[error("iceoryx2: {what}: {detail}")]
    Iox { what: String, detail: String },
    #[error("link: {what}: {detail}")]
    Link { what: String, detail: String },
    #[error("the learner is gone (no heartbeat for {0:.1} s)")]
    LearnerGone(f64),
    /// A link the security rules refuse (see [`TlsFiles::for_link`]), or an endpoint that is
    /// not one, as one line.
    #[error("{0}")]
    Insecure(String),
}

/// Starts thread `name` running `body`, and waits until `body` reports through its sender that
/// it is ready (or failed). `error` makes a [`WireError`] from a detail line.
fn spawn_when_ready(
    name: &str,
    error: impl Fn(String) -> WireError,
    body: impl FnOnce(std::sync::mpsc::Sender<Result<(), WireError>>) + Send + 'static,
) -> Result<std::thread::JoinHandle<()>, WireError> {
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let thread = std::thread::Builder::new()
        .name(name.into())
        .spawn(move || body(ready_tx))
        .map_err(|e| error(e.to_string()))?;
    match ready_rx.recv() {
        Ok(Ok(())) => Ok(thread),
        Ok(Err(e)) => Err(e),
        Err(_) => Err(error("died while starting".into())),
    }
}

fn iox<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> WireError + '_ {
    move |e| WireError::Iox {
        what: what.to_string(),
        detail: format!("{e:?}"),
    }
}

/// The iceoryx2 config: defaults, with the file prefix from `GANGLION_IOX_PREFIX` (default
/// `ganglion_`), so tests and parallel users get their own domain.
pub fn config() -> Result<Config, WireError> {
    let prefix = std::env::var("GANGLION_IOX_PREFIX").unwrap_or_else(|_| "ganglion_".into());
    match OWN_DOMAIN.get() {
        Some(own) => config_with_prefix(&format!("{prefix}{own}")),
        None => config_with_prefix(&prefix),
    }
}

static OWN_DOMAIN: std::sync::OnceLock<String> = std::sync::OnceLock::new();

/// Puts this process in an iceoryx2 domain of its own: the prefix with `suffix` appended. A
/// remote actor does so, so that its link is the only one in its domain: two links in one
/// domain would each forward the other's samples, and the learner would get every rollout
/// twice. Call before any node exists.
pub fn use_own_domain(suffix: &str) {
    let _ = OWN_DOMAIN.set(suffix.to_string());
}

/// The iceoryx2 config with file prefix `prefix`.
pub fn config_with_prefix(prefix: &str) -> Result<Config, WireError> {
    let mut cfg = Config::default();
    cfg.global.prefix = FileName::new(prefix.as_bytes()).map_err(iox("GANGLION_IOX_PREFIX"))?;
    Ok(cfg)
}

/// A node named `name` under our config. Signals are ours, not iceoryx2's.
pub fn node(name: &str) -> Result<Node<Ipc>, WireError> {
    node_in(name, &config()?)
}

/// A node named `name` under `cfg`.
pub fn node_in(name: &str, cfg: &Config) -> Result<Node<Ipc>, WireError> {
    set_log_level(LogLevel::Error);
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(iox("node name"))?)
        .config(cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(iox("create node"))
}

/// A WaitSet under our signal rules (signals are ours, not iceoryx2's).
pub fn waitset() -> Result<WaitSet<Ipc>, WireError> {
    WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(iox("waitset"))
}

/// The learner's node name for `run`; actors watch it for liveness.
pub fn learner_node_name(run: &str) -> String {
    format!("ganglion-learner-{run}")
}

fn name(run: &str, what: &str) -> Result<ServiceName, WireError> {
    ServiceName::new(&format!("ganglion/{run}/{what}")).map_err(iox("service name"))
}

/// Ports an actor slot may hold at once: its live actor plus a dead one not yet cleaned up.
fn ports(slots: usize) -> usize {
    2 * slots + 2
}

pub fn weights(
    node: &Node<Ipc>,
    run: &str,
    limits: impl Into<Limits>,
) -> Result<WeightsService, WireError> {
    let Limits { slots, links } = limits.into();
    node.service_builder(&name(run, "weights")?)
        .publish_subscribe::<[f32]>()
        .user_header::<WeightsHeader>()
        .max_publishers(1 + links)
        .max_subscribers(ports(slots) + links)
        .max_nodes(ports(slots) + 2 + links)
        .history_size(1)
        .subscriber_max_buffer_size(1)
        // Three: an actor waiting for its handover holds one, and draining to the newest it
        // holds another while it receives the next.
        .subscriber_max_borrowed_samples(3)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(iox("weights service"))
}

pub fn rollouts(
    node: &Node<Ipc>,
    run: &str,
    limits: impl Into<Limits>,
) -> Result<RolloutService, WireError> {
    let Limits { slots, links } = limits.into();
    node.service_builder(&name(run, "rollouts")?)
        .publish_subscribe::<[f32]>()
        .user_header::<RolloutHeader>()
        .max_publishers(ports(slots) + 1 + links)
        .max_subscribers(1 + links)
        .max_nodes(ports(slots) + 3 + links)
        .history_size(0)
        .subscriber_max_buffer_size(ports(slots))
        .subscriber_max_borrowed_samples(ports(slots))
        .enable_safe_overflow(false)
        .open_or_create()
        .map_err(iox("rollout service"))
}

fn events(
    node: &Node<Ipc>,
    run: &str,
    what: &str,
    limits: Limits,
) -> Result<EventService, WireError> {
    let Limits { slots, links } = limits;
    node.service_builder(&name(run, what)?)
        .event()
        .max_notifiers(ports(slots) + 1 + links)
        .max_listeners(ports(slots) + 1 + links)
        .max_nodes(ports(slots) + 3 + links)
        .event_id_max_value(EV_RESTART_BASE + 2 * slots)
        .notifier_dead_event(EV_ACTOR_DEAD)
        .open_or_create()
        .map_err(iox(what))
}

pub fn to_actors(
    node: &Node<Ipc>,
    run: &str,
    limits: impl Into<Limits>,
) -> Result<EventService, WireError> {
    events(node, run, "to-actors", limits.into())
}

pub fn to_learner(
    node: &Node<Ipc>,
    run: &str,
    limits: impl Into<Limits>,
) -> Result<EventService, WireError> {
    events(node, run, "to-learner", limits.into())
}

/// Removes what dead ganglion nodes (of any run, under our prefix) left in shared memory.
/// Returns how many dead nodes were cleaned.
pub fn clean_stale() -> Result<usize, WireError> {
    let cfg = config()?;
    let mut dead = Vec::new();
    Node::<Ipc>::list(&cfg, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    })
    .map_err(iox("list nodes"))?;
    let n = dead.len();
    for view in dead {
        let _ = view.try_remove_stale_resources();
    }
    Ok(n)
}

/// Whether a live node called `name` exists (dead-node detection of the learner by actors).
pub fn node_alive(name: &str) -> Result<bool, WireError> {
    let cfg = config()?;
    let mut alive = false;
    Node::<Ipc>::list(&cfg, |state| {
        if let NodeState::Alive(view) = &state {
            use iceoryx2::node::NodeView;
            if view
                .details()
                .as_ref()
                .is_some_and(|d| d.name().as_str() == name)
            {
                alive = true;
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    })
    .map_err(iox("list nodes"))?;
    Ok(alive)
}

/// A run id: 16 hex digits from the clock and the process id, unique per learner start.
pub fn new_run_id() -> String {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0);
    let h = ganglion_common::rng::derive_seed(t, &[std::process::id() as u64]);
    format!("{h:016x}")
}

/// The run tag carried in headers: a hash of the run id.
pub fn run_tag(run: &str) -> u64 {
    run.bytes().fold(0xCBF2_9CE4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01B3)
    })
}
