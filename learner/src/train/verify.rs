//! `train --verify-rollouts FRACTION`: the learner re-simulates a random sample of the actors'
//! rollouts from its own env cursors and the rollouts' actions, and refuses one whose
//! observations, rewards or done flags differ in any bit (`EnvGroup::verify`).
//!
//! The sample is drawn per (version, slot) from a stream of its own ([`STREAM_VERIFY`]), never
//! from a training stream, so a run with verification is bit-identical to one without.

use ganglion_common::env::EnvSpec;
use ganglion_common::rng::{Rng, derive_seed};
use ganglion_rollout::episode::EnvCursor;
use ganglion_rollout::{Differs, EnvGroup, Mismatch, Rollout, RolloutShape, STREAM_VERIFY};
use std::time::{Duration, Instant};

pub struct Verifier {
    spec: EnvSpec,
    seed: u64,
    fraction: f64,
    /// Rollouts re-simulated, refused, and the time it took.
    pub checked: u64,
    pub failed: u64,
    pub spent: Duration,
}

impl Verifier {
    /// Verifies `fraction` of the rollouts of a run seeded `seed` on `spec`; `None` for 0.
    pub fn new(spec: EnvSpec, seed: u64, fraction: f64) -> Option<Self> {
        (fraction > 0.0).then_some(Verifier {
            spec,
            seed,
            fraction,
            checked: 0,
            failed: 0,
            spent: Duration::ZERO,
        })
    }

    /// Whether the rollout of `slot` for weights `version` is re-simulated.
    pub fn draws(&self, slot: usize, version: u64) -> bool {
        let mut r = Rng::new(derive_seed(
            self.seed,
            &[STREAM_VERIFY, version, slot as u64],
        ));
        r.next_f64() < self.fraction
    }

    /// Re-simulates `payload` (a rollout of `shape`) from `cursors`, the learner's cursors of
    /// its envs.
    pub fn check(
        &mut self,
        cursors: &[EnvCursor],
        shape: RolloutShape,
        payload: &[f32],
        first_env: usize,
    ) -> Result<(), Mismatch> {
        let t0 = Instant::now();
        let mut claimed = Rollout::zeros(shape);
        claimed.place(0, shape, payload);
        let out = match EnvGroup::restore(self.spec, self.seed, first_env, cursors) {
            Ok(mut g) => g.verify(&claimed),
            // The cursors hold what earlier rollouts of these envs claimed; one that was not
            // verified and lied about an episode's end leaves cursors that do not replay.
            Err(_) => Err(Mismatch {
                env: first_env,
                step: 0,
                what: Differs::History,
            }),
        };
        self.checked += 1;
        self.failed += u64::from(out.is_err());
        self.spent += t0.elapsed();
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ganglion_common::env::EnvKind;

    #[test]
    fn the_sample_is_its_own_stream_and_about_the_fraction_asked_for() {
        let spec = EnvSpec::build(Some(EnvKind::Pr2), None, None).expect("pr2");
        let v = Verifier::new(spec, 1, 0.02).expect("a verifier");
        let n = (1..=5000u64).filter(|&it| v.draws(0, it)).count();
        assert!((60..=140).contains(&n), "{n} of 5000 drawn at 0.02");
        let all = Verifier::new(spec, 1, 1.0).expect("a verifier");
        assert!((1..=100u64).all(|it| all.draws(3, it)));
        assert!(Verifier::new(spec, 1, 0.0).is_none());
    }
}
