//! The Zenoh carrier as the link thread uses it: with the learner's [`FrameGuard`] on what
//! arrives, and the test-only [`LinkFault`] that drops rollout frames.

use super::WireError;
use super::guard::{FrameGuard, FrameKind};
use iceoryx2_integrations_zenoh_link_carrier::ZenohCarrier;
use iceoryx2_link_backend::service_description::ServiceDescriptor;
use iceoryx2_link_backend::{Reactive, WakeHandle};
use iceoryx2_link_carrier::{Announcement, Carrier, Channel, Frame, Offer};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};

/// Test-only: `GANGLION_FAULT_LINK=drop:N[,N…]` makes this process's carrier drop the N-th
/// rollout frame it receives (1-based), as a full carrier inbox would.
#[derive(Clone, Default)]
pub(crate) struct LinkFault {
    drop: Arc<Vec<u64>>,
    seen: Arc<AtomicU64>,
}

impl LinkFault {
    const VAR: &str = "GANGLION_FAULT_LINK";

    pub(crate) fn from_env() -> Result<Self, WireError> {
        let Ok(v) = std::env::var(Self::VAR) else {
            return Ok(Self::default());
        };
        let bad = || WireError::Link {
            what: Self::VAR.into(),
            detail: format!("`{v}` is not drop:N[,N...]"),
        };
        let list = v.strip_prefix("drop:").ok_or_else(bad)?;
        let drop = list
            .split(',')
            .map(|n| n.parse::<u64>().map_err(|_| bad()))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(LinkFault {
            drop: Arc::new(drop),
            seen: Arc::default(),
        })
    }

    /// Whether this rollout frame is one to drop.
    fn drops_next(&self) -> bool {
        let n = self.seen.fetch_add(1, Ordering::SeqCst) + 1;
        let dropped = self.drop.contains(&n);
        if dropped {
            eprintln!("{}: dropped rollout frame {n}", Self::VAR);
        }
        dropped
    }
}

/// Wakes a process's link thread from any thread: after a local send, so the sample leaves
/// at once instead of at the link's next tick. A no-op until the link runs.
#[derive(Clone, Default)]
pub struct Waker(Arc<OnceLock<WakeHandle>>);

impl Waker {
    pub fn wake(&self) {
        if let Some(w) = self.0.get() {
            w.signal();
        }
    }
}

/// The Zenoh carrier with the guard (on a learner) and the fault (in tests).
pub(crate) struct LinkCarrier {
    pub(crate) inner: ZenohCarrier,
    pub(crate) fault: LinkFault,
    pub(crate) guard: Option<Arc<FrameGuard>>,
    /// Given the link's wake handle when the link attaches the carrier.
    pub(crate) waker: Waker,
}

impl Carrier for LinkCarrier {
    type AnnouncementError = <ZenohCarrier as Carrier>::AnnouncementError;
    type ListError = <ZenohCarrier as Carrier>::ListError;
    type ChannelError = <ZenohCarrier as Carrier>::ChannelError;
    type Channel = LinkChannel;

    fn announce(&mut self, a: Announcement) -> Result<(), Self::AnnouncementError> {
        if let (Some(g), Announcement::Offered { descriptor }) = (&self.guard, &a) {
            g.announced(descriptor);
        }
        self.inner.announce(a)
    }

    fn generation(&self) -> iceoryx2_bb_elementary::generation::Generation {
        self.inner.generation()
    }

    fn offers(&self, callback: &mut dyn FnMut(Offer)) -> Result<(), Self::ListError> {
        let Some(g) = &self.guard else {
            return self.inner.offers(callback);
        };
        self.inner.offers(&mut |o: Offer| {
            if g.admits_offer(o.peer.to_string(), &o.descriptor) {
                callback(o);
            }
        })
    }

    fn open_channel(&mut self, d: &ServiceDescriptor) -> Result<LinkChannel, Self::ChannelError> {
        let name = d.name.as_str();
        let rollouts = name.ends_with("/rollouts") && !self.fault.drop.is_empty();
        let guard = self
            .guard
            .as_ref()
            .and_then(|g| g.frames_of(name).map(|kind| (g.clone(), kind)));
        Ok(LinkChannel {
            inner: self.inner.open_channel(d)?,
            fault: rollouts.then(|| self.fault.clone()),
            guard,
        })
    }
}

impl Reactive for LinkCarrier {
    fn attach(&mut self, wake: WakeHandle) {
        let _ = self.waker.0.set(wake.clone());
        self.inner.attach(wake);
    }
}

pub(crate) struct LinkChannel {
    inner: <ZenohCarrier as Carrier>::Channel,
    fault: Option<LinkFault>,
    guard: Option<(Arc<FrameGuard>, FrameKind)>,
}

/// Whether a received frame goes on to the link: not one the fault drops, and one the guard
/// takes.
fn admits(
    fault: &Option<LinkFault>,
    guard: &Option<(Arc<FrameGuard>, FrameKind)>,
    bytes: &[u8],
) -> bool {
    if fault.as_ref().is_some_and(LinkFault::drops_next) {
        return false;
    }
    guard
        .as_ref()
        .is_none_or(|(g, kind)| g.admits_frame(*kind, bytes))
}

impl Channel for LinkChannel {
    type Error = <<ZenohCarrier as Carrier>::Channel as Channel>::Error;

    fn send(&mut self, frame: Frame<'_>) -> Result<(), Self::Error> {
        self.inner.send(frame)
    }

    /// The next frame that passes; the ones before it that do not are dropped.
    fn receive<R>(&mut self, on_frame: impl FnOnce(&[u8]) -> R) -> Result<Option<R>, Self::Error> {
        if self.fault.is_none() && self.guard.is_none() {
            return self.inner.receive(on_frame);
        }
        let mut on_frame = Some(on_frame);
        loop {
            let (fault, guard) = (&self.fault, &self.guard);
            let got = self
                .inner
                .receive(|bytes| match admits(fault, guard, bytes) {
                    true => on_frame.take().map(|f| f(bytes)),
                    false => None,
                })?;
            match got {
                None => return Ok(None),
                Some(Some(r)) => return Ok(Some(r)),
                Some(None) => continue,
            }
        }
    }
}
