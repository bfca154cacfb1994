//! The learner's guard on its link: every frame and service offer that arrives from another
//! host is checked here, in the link thread, before the link turns it into a sample in the
//! learner's shared memory. What fails is dropped and counted by kind ([`RefusedFrames`]), and
//! the learner logs the counts.
//!
//! What passes is only what an actor of this run writes, structurally: a rollout of the run's
//! magic, layout, tag and shape for a slot that exists, with a payload of the length its header
//! gives; a status beat of the right size, layout, tag and slot; and offers of exactly the
//! services the learner made. The learner alone announces its run, so no frame on [`JOIN`] is
//! taken. A frame that passes still goes through the learner's checks (version, incarnation,
//! continuity, finiteness, verification).

use super::{ActorStatus, JOIN, LAYOUT_VERSION, RolloutHeader};
use ganglion_rollout::RolloutShape;
use iceoryx2_link_backend::service_description::ServiceDescriptor;
use std::collections::{BTreeMap, BTreeSet};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

/// What a refused frame was.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameKind {
    /// A frame on [`JOIN`], where only the learner announces its run.
    Join,
    /// A service offer (the link's announcement of a service) that is not one of the run's.
    Announcement,
    /// A frame on the run's `status` service.
    Status,
    /// A frame on the run's `rollouts` service.
    Rollout,
}

impl FrameKind {
    pub const ALL: [FrameKind; 4] = [
        FrameKind::Join,
        FrameKind::Announcement,
        FrameKind::Status,
        FrameKind::Rollout,
    ];

    pub fn name(self) -> &'static str {
        match self {
            FrameKind::Join => "join",
            FrameKind::Announcement => "announcement",
            FrameKind::Status => "status",
            FrameKind::Rollout => "rollout",
        }
    }

    /// The kind of the frames of service `name`, if the guard checks them.
    fn of_service(name: &str) -> Option<FrameKind> {
        match name {
            JOIN => Some(FrameKind::Join),
            n if n.ends_with("/rollouts") => Some(FrameKind::Rollout),
            n if n.ends_with("/status") => Some(FrameKind::Status),
            _ => None,
        }
    }
}

/// What the learner's link admits: the frames the run's actors write.
#[derive(Clone, Copy, Debug)]
pub struct FrameRules {
    pub run_tag: u64,
    pub slots: usize,
    /// The shape of every slot's rollout; slot `k`'s first env is `k × shape.n_envs`.
    pub shape: RolloutShape,
}

impl FrameRules {
    /// Why `bytes`, a frame on the run's `rollouts`, is refused, if it is.
    pub fn check_rollout(&self, bytes: &[u8]) -> Result<(), String> {
        let h = read::<RolloutHeader>(bytes, "a rollout header")?;
        if h.actor as usize >= self.slots {
            return Err(format!("actor {} is not a slot of this run", h.actor));
        }
        let payload = bytes.len() - size_of::<RolloutHeader>();
        if !payload.is_multiple_of(4) {
            return Err(format!("a payload of {payload} bytes is not whole floats"));
        }
        let first_env = h.actor as usize * self.shape.n_envs;
        h.check_layout(self.run_tag, first_env, self.shape, payload / 4)
            .map_err(|e| e.to_string())
    }

    /// Why `bytes`, a frame on the run's `status`, is refused, if it is.
    pub fn check_status(&self, bytes: &[u8]) -> Result<(), String> {
        if bytes.len() != size_of::<ActorStatus>() {
            return Err(format!(
                "{} bytes, a status beat has {}",
                bytes.len(),
                size_of::<ActorStatus>()
            ));
        }
        let s = read::<ActorStatus>(bytes, "a status beat")?;
        layout(s.layout_version)?;
        self.slot(s.run_tag, s.actor)
    }

    fn slot(&self, run_tag: u64, actor: u32) -> Result<(), String> {
        if run_tag != self.run_tag {
            return Err(format!("from another run (tag {run_tag:#x})"));
        }
        if actor as usize >= self.slots {
            return Err(format!("actor {actor} is not a slot of this run"));
        }
        Ok(())
    }
}

fn layout(v: u32) -> Result<(), String> {
    match v {
        LAYOUT_VERSION => Ok(()),
        v => Err(format!("layout version {v}, expected {LAYOUT_VERSION}")),
    }
}

/// The `T` at the start of `bytes`, which hold at least one.
fn read<T: Copy + PlainOld>(bytes: &[u8], what: &str) -> Result<T, String> {
    if bytes.len() < size_of::<T>() {
        return Err(format!(
            "{} bytes cannot hold {what} of {}",
            bytes.len(),
            size_of::<T>()
        ));
    }
    // SAFETY: `bytes` holds `size_of::<T>()` bytes, read unaligned, and `T` is `PlainOld`:
    // every bit pattern is a valid value.
    Ok(unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<T>()) })
}

/// `#[repr(C)]` structs of integers only, without padding: any bytes are a valid value.
///
/// # Safety
/// Implement only for such types.
unsafe trait PlainOld {}
// SAFETY: both are `#[repr(C)]`, of u64 and u32 fields in pairs, without padding.
unsafe impl PlainOld for RolloutHeader {}
// SAFETY: as above.
unsafe impl PlainOld for ActorStatus {}

/// The refused frames of one learner start, by kind, with the reason of the newest of each.
#[derive(Default)]
pub struct RefusedFrames {
    counts: [AtomicU64; 4],
    newest: Mutex<[Option<String>; 4]>,
}

impl RefusedFrames {
    pub(crate) fn refuse(&self, kind: FrameKind, why: String) {
        self.counts[kind as usize].fetch_add(1, Ordering::SeqCst);
        if let Ok(mut n) = self.newest.lock() {
            n[kind as usize] = Some(why);
        }
    }

    /// Frames refused so far, in the order of [`FrameKind::ALL`].
    pub fn counts(&self) -> [u64; 4] {
        self.counts.each_ref().map(|c| c.load(Ordering::SeqCst))
    }

    /// The log line for counts that moved since `last`: each kind's count and newest reason.
    pub fn line(&self, last: [u64; 4]) -> Option<String> {
        let now = self.counts();
        if now == last {
            return None;
        }
        let newest = self.newest.lock().map(|n| n.clone()).unwrap_or_default();
        let parts: Vec<String> = FrameKind::ALL
            .iter()
            .zip(now.iter().zip(&newest))
            .filter(|(_, (n, _))| **n > 0)
            .map(|(k, (n, why))| match why {
                Some(w) => format!("{} {n} (newest: {w})", k.name()),
                None => format!("{} {n}", k.name()),
            })
            .collect();
        Some(format!(
            "refused {} malformed frames over the link: {}; none reached the run",
            now.iter().sum::<u64>(),
            parts.join(", ")
        ))
    }
}

/// Offers a peer may make that the learner has not announced yet (the link announces the
/// learner's services within its first discovery): held back, not refused.
const RUN_SERVICES: [&str; 6] = [
    "/weights",
    "/rollouts",
    "/to-actors",
    "/to-learner",
    "/status",
    "/handover",
];

/// The most refused offers remembered, so each is counted once.
const REMEMBERED_OFFERS: usize = 4096;

/// The guard of one learner's link.
pub struct FrameGuard {
    pub(crate) rules: FrameRules,
    pub(crate) refused: std::sync::Arc<RefusedFrames>,
    /// The learner's own services, as its link announced them.
    ours: Mutex<BTreeMap<String, ServiceDescriptor>>,
    counted_offers: Mutex<BTreeSet<(String, ServiceDescriptor)>>,
}

impl FrameGuard {
    pub fn new(rules: FrameRules, refused: std::sync::Arc<RefusedFrames>) -> Self {
        FrameGuard {
            rules,
            refused,
            ours: Mutex::default(),
            counted_offers: Mutex::default(),
        }
    }

    pub(crate) fn announced(&self, d: &ServiceDescriptor) {
        if let Ok(mut o) = self.ours.lock() {
            o.insert(d.name.as_str().to_string(), d.clone());
        }
    }

    /// Whether the link may act on `peer`'s offer of `d`; a refused one is counted once.
    pub(crate) fn admits_offer(&self, peer: String, d: &ServiceDescriptor) -> bool {
        let name = d.name.as_str();
        let why = match self.ours.lock().ok().and_then(|o| o.get(name).cloned()) {
            Some(ours) if ours == *d => return true,
            Some(_) => format!("{name} offered with other types or hash than the learner's"),
            None if name == JOIN || RUN_SERVICES.iter().any(|s| name.ends_with(s)) => {
                return false;
            }
            None => format!("{name} is not a service of this run"),
        };
        if let Ok(mut seen) = self.counted_offers.lock() {
            if seen.len() >= REMEMBERED_OFFERS {
                seen.clear();
            }
            if seen.insert((peer, d.clone())) {
                self.refused.refuse(FrameKind::Announcement, why);
            }
        }
        false
    }

    /// The check of the frames of service `name`, if it has one.
    pub(crate) fn frames_of(&self, name: &str) -> Option<FrameKind> {
        FrameKind::of_service(name)
    }

    /// Whether a frame of `kind` is taken; a refused one is counted.
    pub(crate) fn admits_frame(&self, kind: FrameKind, bytes: &[u8]) -> bool {
        let verdict = match kind {
            FrameKind::Join => Err("the learner alone announces its run".to_string()),
            FrameKind::Rollout => self.rules.check_rollout(bytes),
            FrameKind::Status => self.rules.check_status(bytes),
            FrameKind::Announcement => Ok(()),
        };
        match verdict {
            Ok(()) => true,
            Err(why) => {
                self.refused.refuse(kind, why);
                false
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SHAPE: RolloutShape = RolloutShape {
        n_envs: 2,
        n_steps: 3,
        obs_dim: 4,
        n_act: 2,
    };

    fn rules() -> FrameRules {
        FrameRules {
            run_tag: 77,
            slots: 2,
            shape: SHAPE,
        }
    }

    fn bytes_of<T>(t: &T) -> Vec<u8> {
        // SAFETY: reading the bytes of a plain-old-data value.
        unsafe { std::slice::from_raw_parts((t as *const T).cast::<u8>(), size_of::<T>()) }.to_vec()
    }

    fn rollout(h: RolloutHeader, floats: usize) -> Vec<u8> {
        let mut b = bytes_of(&h);
        b.extend(std::iter::repeat_n(0u8, 4 * floats));
        b
    }

    #[test]
    fn a_rollout_as_an_actor_writes_it_passes_and_each_structural_fault_is_refused() {
        let good = RolloutHeader::new(77, 1, (0, 0), 3, 2, SHAPE);
        let n = SHAPE.len();
        assert_eq!(rules().check_rollout(&rollout(good, n)), Ok(()));
        let faults: Vec<(Vec<u8>, &str)> = vec![
            (rollout(good, n)[..10].to_vec(), "cannot hold"),
            (rollout(good, n - 1), "payload holds"),
            (
                {
                    let mut b = rollout(good, n);
                    b.push(0);
                    b
                },
                "whole floats",
            ),
            (
                rollout(
                    RolloutHeader {
                        layout_version: LAYOUT_VERSION + 1,
                        ..good
                    },
                    n,
                ),
                "layout version",
            ),
            (rollout(RolloutHeader { magic: 1, ..good }, n), "magic"),
            (
                rollout(RolloutHeader { run_tag: 1, ..good }, n),
                "another run",
            ),
            (rollout(RolloutHeader { actor: 2, ..good }, n), "not a slot"),
            (
                rollout(
                    RolloutHeader {
                        first_env: 0,
                        ..good
                    },
                    n,
                ),
                "shape",
            ),
            (rollout(RolloutHeader { len: 1, ..good }, n), "shape"),
        ];
        for (bytes, why) in faults {
            let e = rules().check_rollout(&bytes).expect_err(why);
            assert!(e.contains(why), "{e} (wanted {why})");
        }
    }

    #[test]
    fn a_status_beat_needs_its_size_layout_run_and_slot() {
        let good = ActorStatus {
            run_tag: 77,
            actor: 1,
            layout_version: LAYOUT_VERSION,
            ..ActorStatus::default()
        };
        assert_eq!(rules().check_status(&bytes_of(&good)), Ok(()));
        let e = |s: ActorStatus| rules().check_status(&bytes_of(&s)).expect_err("refused");
        assert!(e(ActorStatus { actor: 5, ..good }).contains("not a slot"));
        assert!(e(ActorStatus { run_tag: 3, ..good }).contains("another run"));
        assert!(
            e(ActorStatus {
                layout_version: 0,
                ..good
            })
            .contains("layout version")
        );
        let mut long = bytes_of(&good);
        long.push(1);
        assert!(rules().check_status(&long).is_err());
        assert!(rules().check_status(&long[..7]).is_err());
    }

    #[test]
    fn the_log_line_counts_each_kind_with_its_newest_reason_and_is_silent_when_nothing_moved() {
        let r = RefusedFrames::default();
        assert_eq!(r.line([0; 4]), None);
        r.refuse(FrameKind::Rollout, "bad magic 0x1".into());
        r.refuse(FrameKind::Rollout, "layout version 9, expected 4".into());
        r.refuse(
            FrameKind::Join,
            "the learner alone announces its run".into(),
        );
        let line = r.line([0; 4]).expect("a line");
        assert!(line.starts_with("refused 3 malformed frames"), "{line}");
        assert!(line.contains("join 1 (newest: the learner alone"), "{line}");
        assert!(
            line.contains("rollout 2 (newest: layout version 9"),
            "{line}"
        );
        assert!(!line.contains("status"), "{line}");
        assert_eq!(r.line(r.counts()), None);
    }
}
