//! The `#[repr(C)]` headers of the weights and rollout samples, and their validation.

use super::{LAYOUT_VERSION, ROLLOUT_MAGIC, WEIGHTS_MAGIC};
use ganglion_common::norm::Normaliser;
use ganglion_rollout::RolloutShape;
use iceoryx2::prelude::ZeroCopySend;
use std::mem::MaybeUninit;

/// Header of a weights sample. The payload is `n_params` parameters, then `n_norm` normaliser
/// means, then `n_norm` inverse standard deviations.
#[derive(Debug, Default, Clone, Copy, ZeroCopySend)]
#[repr(C)]
pub struct WeightsHeader {
    pub magic: u64,
    pub layout_version: u32,
    /// Observation clip of the normaliser.
    pub clip: f32,
    pub run_tag: u64,
    /// Policy version: the learner's iteration these weights start.
    pub version: u64,
    pub n_params: u64,
    pub n_norm: u64,
    /// [`checksum`] of the whole payload.
    pub checksum: u64,
}

/// Header of a rollout sample; the payload is a rollout buffer of the shape it names.
#[derive(Debug, Default, Clone, Copy, ZeroCopySend)]
#[repr(C)]
pub struct RolloutHeader {
    pub magic: u64,
    pub layout_version: u32,
    pub actor: u32,
    pub run_tag: u64,
    /// The weights version this rollout was collected with.
    pub version: u64,
    pub incarnation: u32,
    pub first_env: u32,
    pub n_envs: u32,
    pub n_steps: u32,
    pub obs_dim: u32,
    pub n_act: u32,
    /// Rollouts this incarnation sent before this one (0 for its first). The learner follows
    /// an actor's envs only through an unbroken run of them: a gap means the actor's envs are
    /// ahead of the learner's cursors.
    pub seq: u32,
    pub reserved: u32,
    /// Floats in the payload.
    pub len: u64,
}

/// Why a received sample was dropped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Reject {
    #[error("bad magic {0:#x}")]
    Magic(u64),
    #[error("layout version {0}, expected {LAYOUT_VERSION}")]
    Layout(u32),
    #[error("from another run (tag {0:#x})")]
    Run(u64),
    #[error("shape {got:?}, expected {expected:?}")]
    Shape {
        got: (u64, u64, u64, u64, u64, u64),
        expected: (u64, u64, u64, u64, u64, u64),
    },
    #[error("payload holds {got} floats, header says {header}")]
    Length { got: usize, header: u64 },
    #[error("version {got}, expected {expected}")]
    Version { got: u64, expected: u64 },
    #[error("actor {0} is not a slot of this run")]
    Actor(u32),
    #[error("stale incarnation {got} (slot is at {current})")]
    Incarnation { got: u32, current: u32 },
    #[error("duplicate rollout for version {0}")]
    Duplicate(u64),
    #[error("non-finite value at float {0}")]
    NonFinite(usize),
    #[error("checksum mismatch")]
    Checksum,
    #[error("rollout {got} of its incarnation, the learner has taken {expected} of them")]
    Gap { got: u32, expected: u32 },
    #[error("env {0} does not continue where its last rollout ended")]
    Discontinuity(usize),
}

/// A fast hash of the f32 bit patterns of `parts`, one after another: 8 independent
/// multiply-xor lanes over pairs of floats, so it runs near memory speed (about 14 µs for 100k
/// floats). Not cryptographic: it catches torn or corrupted payloads.
pub fn checksum(parts: &[&[f32]]) -> u64 {
    const P: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut h = 0xCBF2_9CE4_8422_2325u64;
    for part in parts {
        let mut lanes = [1u64, 2, 3, 4, 5, 6, 7, 8];
        let chunks = part.chunks_exact(16);
        let tail = chunks.remainder();
        for c in chunks {
            for (l, x) in lanes.iter_mut().zip(c.chunks_exact(2)) {
                let w = u64::from(x[0].to_bits()) | (u64::from(x[1].to_bits()) << 32);
                *l = (*l ^ w).wrapping_mul(P);
            }
        }
        for (l, x) in lanes.iter_mut().zip(tail) {
            *l = (*l ^ u64::from(x.to_bits())).wrapping_mul(P);
        }
        h = (h ^ part.len() as u64).wrapping_mul(P);
        for l in lanes {
            h = (h ^ l.rotate_left(29)).wrapping_mul(P);
        }
    }
    h
}

impl WeightsHeader {
    /// Writes `params` and `norm` into the (uninitialised) `payload`, every float of it, and
    /// returns the matching header.
    pub fn fill(
        run_tag: u64,
        version: u64,
        params: &[f32],
        norm: &Normaliser,
        payload: &mut [MaybeUninit<f32>],
    ) -> Self {
        let (p, d) = (params.len(), norm.mean.len());
        assert_eq!(
            payload.len(),
            Self::payload_len(p, d),
            "weights payload size"
        );
        let (dst_p, rest) = payload.split_at_mut(p);
        let (dst_m, dst_s) = rest.split_at_mut(d);
        for (dst, src) in [(dst_p, params), (dst_m, &norm.mean), (dst_s, &norm.inv_std)] {
            for (o, x) in dst.iter_mut().zip(src) {
                o.write(*x);
            }
        }
        WeightsHeader {
            magic: WEIGHTS_MAGIC,
            layout_version: LAYOUT_VERSION,
            clip: norm.clip,
            run_tag,
            version,
            n_params: p as u64,
            n_norm: d as u64,
            checksum: checksum(&[params, &norm.mean, &norm.inv_std]),
        }
    }

    pub fn payload_len(n_params: usize, n_norm: usize) -> usize {
        n_params + 2 * n_norm
    }

    /// Checks a received weights sample; on success returns (params, normaliser).
    pub fn open<'a>(
        &self,
        run_tag: u64,
        n_params: usize,
        n_norm: usize,
        payload: &'a [f32],
    ) -> Result<(&'a [f32], Normaliser), Reject> {
        self.check_common(run_tag)?;
        let want = (n_params as u64, n_norm as u64, 0, 0, 0, 0);
        let got = (self.n_params, self.n_norm, 0, 0, 0, 0);
        if got != want {
            return Err(Reject::Shape {
                got,
                expected: want,
            });
        }
        let len = Self::payload_len(n_params, n_norm);
        if payload.len() != len {
            return Err(Reject::Length {
                got: payload.len(),
                header: len as u64,
            });
        }
        let (params, rest) = payload.split_at(n_params);
        let (mean, inv_std) = rest.split_at(n_norm);
        if checksum(&[params, mean, inv_std]) != self.checksum {
            return Err(Reject::Checksum);
        }
        let norm = Normaliser {
            mean: mean.to_vec(),
            inv_std: inv_std.to_vec(),
            clip: self.clip,
        };
        Ok((params, norm))
    }

    fn check_common(&self, run_tag: u64) -> Result<(), Reject> {
        if self.magic != WEIGHTS_MAGIC {
            return Err(Reject::Magic(self.magic));
        }
        if self.layout_version != LAYOUT_VERSION {
            return Err(Reject::Layout(self.layout_version));
        }
        if self.run_tag != run_tag {
            return Err(Reject::Run(self.run_tag));
        }
        Ok(())
    }
}

impl RolloutHeader {
    pub fn new(
        run_tag: u64,
        actor: u32,
        (incarnation, seq): (u32, u32),
        version: u64,
        first_env: usize,
        shape: RolloutShape,
    ) -> Self {
        RolloutHeader {
            magic: ROLLOUT_MAGIC,
            layout_version: LAYOUT_VERSION,
            actor,
            run_tag,
            version,
            incarnation,
            first_env: first_env as u32,
            n_envs: shape.n_envs as u32,
            n_steps: shape.n_steps as u32,
            obs_dim: shape.obs_dim as u32,
            n_act: shape.n_act as u32,
            seq,
            reserved: 0,
            len: shape.len() as u64,
        }
    }

    pub fn shape(&self) -> RolloutShape {
        RolloutShape {
            n_envs: self.n_envs as usize,
            n_steps: self.n_steps as usize,
            obs_dim: self.obs_dim as usize,
            n_act: self.n_act as usize,
        }
    }

    /// Checks everything but the actor slot's bookkeeping: magic, layout, run, that the shape
    /// is `expected` starting at env `first_env`, the payload length, finiteness and version.
    pub fn check(
        &self,
        run_tag: u64,
        version: u64,
        first_env: usize,
        expected: RolloutShape,
        payload: &[f32],
    ) -> Result<(), Reject> {
        self.check_layout(run_tag, first_env, expected, payload.len())?;
        if let Some(i) = payload.iter().position(|x| !x.is_finite()) {
            return Err(Reject::NonFinite(i));
        }
        if self.version != version {
            return Err(Reject::Version {
                got: self.version,
                expected: version,
            });
        }
        Ok(())
    }

    /// The checks of [`Self::check`] that need no payload values: magic, layout, run, shape
    /// at `first_env`, and that the payload holds `floats` floats, as the header says.
    pub fn check_layout(
        &self,
        run_tag: u64,
        first_env: usize,
        expected: RolloutShape,
        floats: usize,
    ) -> Result<(), Reject> {
        if self.magic != ROLLOUT_MAGIC {
            return Err(Reject::Magic(self.magic));
        }
        if self.layout_version != LAYOUT_VERSION {
            return Err(Reject::Layout(self.layout_version));
        }
        if self.run_tag != run_tag {
            return Err(Reject::Run(self.run_tag));
        }
        let tuple = |f: u64, s: RolloutShape| {
            (
                f,
                s.n_envs as u64,
                s.n_steps as u64,
                s.obs_dim as u64,
                s.n_act as u64,
                s.len() as u64,
            )
        };
        let got = (
            self.first_env as u64,
            self.n_envs as u64,
            self.n_steps as u64,
            self.obs_dim as u64,
            self.n_act as u64,
            self.len,
        );
        let want = tuple(first_env as u64, expected);
        if got != want {
            return Err(Reject::Shape {
                got,
                expected: want,
            });
        }
        if floats as u64 != self.len {
            return Err(Reject::Length {
                got: floats,
                header: self.len,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TAG: u64 = 0xABCD;
    const SHAPE: RolloutShape = RolloutShape {
        n_envs: 2,
        n_steps: 3,
        obs_dim: 4,
        n_act: 2,
    };

    /// A valid header and payload of actor 1 (envs 2 and 3), version 7.
    fn valid() -> (RolloutHeader, Vec<f32>) {
        (
            RolloutHeader::new(TAG, 1, (0, 0), 7, 2, SHAPE),
            vec![0.5; SHAPE.len()],
        )
    }

    #[test]
    fn a_rollout_header_is_checked_field_by_field_in_order() {
        type Case = (
            &'static str,
            fn(&mut RolloutHeader, &mut Vec<f32>),
            Option<Reject>,
        );
        let shape = |first: u64, n_envs: u64| (first, n_envs, 3, 4, 2, SHAPE.len() as u64);
        let cases: [Case; 10] = [
            ("valid", |_, _| {}, None),
            ("magic", |h, _| h.magic = 1, Some(Reject::Magic(1))),
            (
                "layout",
                |h, _| h.layout_version = 99,
                Some(Reject::Layout(99)),
            ),
            ("run", |h, _| h.run_tag = 5, Some(Reject::Run(5))),
            (
                "first env",
                |h, _| h.first_env = 0,
                Some(Reject::Shape {
                    got: shape(0, 2),
                    expected: shape(2, 2),
                }),
            ),
            (
                "envs",
                |h, _| h.n_envs = 3,
                Some(Reject::Shape {
                    got: shape(2, 3),
                    expected: shape(2, 2),
                }),
            ),
            (
                "length",
                |_, p| p.truncate(5),
                Some(Reject::Length {
                    got: 5,
                    header: SHAPE.len() as u64,
                }),
            ),
            ("NaN", |_, p| p[3] = f32::NAN, Some(Reject::NonFinite(3))),
            (
                "infinity",
                |_, p| p[9] = f32::INFINITY,
                Some(Reject::NonFinite(9)),
            ),
            (
                "version",
                |h, _| h.version = 6,
                Some(Reject::Version {
                    got: 6,
                    expected: 7,
                }),
            ),
        ];
        for (what, spoil, want) in cases {
            let (mut h, mut payload) = valid();
            spoil(&mut h, &mut payload);
            let got = h.check(TAG, 7, 2, SHAPE, &payload).err();
            assert_eq!(got, want, "{what}");
        }
        // A malformed header is told before a bad payload: the magic comes first.
        let (mut h, mut payload) = valid();
        h.magic = 2;
        payload[0] = f32::NAN;
        assert_eq!(h.check(TAG, 7, 2, SHAPE, &payload), Err(Reject::Magic(2)));
    }
}
