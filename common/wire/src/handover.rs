//! The handover: a new incarnation of a slot's actor puts its envs where the learner's
//! cursors are, so a restart (a crash, a refused rollout, a host that rebooted) changes no
//! bit of the run.
//!
//! - The actor asks with [`ev_handover`]`(slot)` on `to-learner` (again every [`ASK_EVERY`]
//!   while it waits), and collects nothing until it has the handover.
//! - The learner answers on `ganglion/<run>/handover` (pub/sub `[u8]`, [`HandoverHeader`]) with
//!   the slot's cursors at the start of the weights version it is collecting.
//! - The actor restores its envs from them ([`ganglion_rollout::EnvGroup::restore`]) and
//!   collects that version.

use super::{EV_RESTART_BASE, Ipc, LAYOUT_VERSION, Limits, WireError, iox};
use ganglion_rollout::episode::EnvCursor;
use iceoryx2::port::event_id::EventId;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe;
use std::time::Duration;

pub const HANDOVER_MAGIC: u64 = u64::from_le_bytes(*b"GNGLHND1");
/// How often an actor waiting for its handover asks again.
pub const ASK_EVERY: Duration = Duration::from_millis(200);

/// `to-learner` event: the actor of `slot` is a new incarnation and waits for its handover.
pub fn ev_handover(slot: usize) -> EventId {
    EventId::new(EV_RESTART_BASE + slot)
}

/// The slot an event on `to-learner` asks a handover for, if it is one.
pub fn handover_slot(id: EventId, slots: usize) -> Option<usize> {
    let v = id.as_value();
    (EV_RESTART_BASE..EV_RESTART_BASE + slots)
        .contains(&v)
        .then(|| v - EV_RESTART_BASE)
}

/// Header of a handover sample; the payload is [`encode`]d cursors of `n_envs` envs.
#[derive(Debug, Default, Clone, Copy, ZeroCopySend)]
#[repr(C)]
pub struct HandoverHeader {
    pub magic: u64,
    pub layout_version: u32,
    pub slot: u32,
    pub run_tag: u64,
    /// The weights version these cursors start.
    pub version: u64,
    pub first_env: u64,
    pub n_envs: u64,
}

pub type HandoverService = publish_subscribe::PortFactory<Ipc, [u8], HandoverHeader>;

pub fn service(
    node: &Node<Ipc>,
    run: &str,
    limits: impl Into<Limits>,
) -> Result<HandoverService, WireError> {
    let Limits { slots, links } = limits.into();
    let ports = super::ports(slots);
    node.service_builder(&super::name(run, "handover")?)
        .publish_subscribe::<[u8]>()
        .user_header::<HandoverHeader>()
        .max_publishers(1 + links)
        .max_subscribers(ports + links)
        .max_nodes(ports + 3 + links)
        .history_size(0)
        .subscriber_max_buffer_size(slots.max(1))
        .subscriber_max_borrowed_samples(1)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(iox("handover service"))
}

/// Cursors as bytes: per env its restart (u32), episode (u64), action count (u64) and actions
/// (f32), little-endian.
pub fn encode(cursors: &[EnvCursor]) -> Vec<u8> {
    let mut out = Vec::new();
    for c in cursors {
        out.extend_from_slice(&c.restart.to_le_bytes());
        out.extend_from_slice(&c.episode.to_le_bytes());
        out.extend_from_slice(&(c.actions.len() as u64).to_le_bytes());
        for a in &c.actions {
            out.extend_from_slice(&a.to_le_bytes());
        }
    }
    out
}

/// The cursors of `n_envs` envs from [`encode`]'s bytes, or why they are not.
pub fn decode(mut b: &[u8], n_envs: usize, n_act: usize) -> Result<Vec<EnvCursor>, String> {
    fn take<'a>(b: &mut &'a [u8], n: usize) -> Result<&'a [u8], String> {
        if b.len() < n {
            return Err(format!("cut short ({} bytes left, {n} wanted)", b.len()));
        }
        let (head, rest) = b.split_at(n);
        *b = rest;
        Ok(head)
    }
    let u64_of = |s: &[u8]| u64::from_le_bytes(s.try_into().unwrap_or_default());
    let mut out = Vec::with_capacity(n_envs);
    for e in 0..n_envs {
        let restart = u32::from_le_bytes(take(&mut b, 4)?.try_into().unwrap_or_default());
        let episode = u64_of(take(&mut b, 8)?);
        let n = u64_of(take(&mut b, 8)?) as usize;
        if n_act == 0 || !n.is_multiple_of(n_act) || n > b.len() / 4 {
            return Err(format!("env {e}: {n} actions do not fit"));
        }
        let actions = take(&mut b, 4 * n)?
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap_or_default()))
            .collect();
        out.push(EnvCursor {
            restart,
            episode,
            actions,
        });
    }
    if !b.is_empty() {
        return Err(format!("{} bytes after the last env", b.len()));
    }
    Ok(out)
}

impl HandoverHeader {
    pub fn new(run_tag: u64, slot: u32, version: u64, first_env: usize, n_envs: usize) -> Self {
        HandoverHeader {
            magic: HANDOVER_MAGIC,
            layout_version: LAYOUT_VERSION,
            slot,
            run_tag,
            version,
            first_env: first_env as u64,
            n_envs: n_envs as u64,
        }
    }

    /// Whether this is the handover of `slot` of the run tagged `tag` for `version`, with the
    /// slot's env range.
    pub fn is_for(&self, tag: u64, slot: u32, version: u64, first_env: usize, n: usize) -> bool {
        self.magic == HANDOVER_MAGIC
            && self.layout_version == LAYOUT_VERSION
            && self.run_tag == tag
            && self.slot == slot
            && self.version == version
            && self.first_env == first_env as u64
            && self.n_envs == n as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cursors_survive_their_encoding_and_a_damaged_encoding_is_refused() {
        let cursors = vec![
            EnvCursor {
                restart: 3,
                episode: 1 << 40,
                actions: vec![0.5, -1.25, f32::MIN_POSITIVE, 7.0],
            },
            EnvCursor::fresh(0),
        ];
        let b = encode(&cursors);
        assert_eq!(decode(&b, 2, 2), Ok(cursors));
        assert!(decode(&b[..b.len() - 1], 2, 2).is_err(), "cut short");
        assert!(decode(&b, 1, 2).is_err(), "bytes left over");
        assert!(decode(&b, 2, 3).is_err(), "4 actions are not steps of 3");
        let mut huge = b.clone();
        huge[12..20].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(decode(&huge, 2, 2).is_err(), "a count beyond the payload");
    }

    #[test]
    fn handover_requests_are_the_slots_event_ids_on_to_learner() {
        assert_eq!(handover_slot(ev_handover(3), 4), Some(3));
        assert_eq!(handover_slot(ev_handover(4), 4), None);
        assert_eq!(handover_slot(super::super::EV_WANT_WEIGHTS, 4), None);
    }
}
