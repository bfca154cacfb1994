//! `train --verify-rollouts FRACTION`: the learner collects a random sample of the actors'
//! rollouts again, from its own env cursors with the same weights, and refuses one that
//! differs in any bit of any observation, action, log-probability, reward or done flag
//! (`rollout::first_difference`).
//!
//! The sample is drawn per (version, slot) from a stream of its own ([`STREAM_VERIFY`]), never
//! from a training stream, so a run with verification is bit-identical to one without. Its key
//! mixes in a secret the learner draws from the OS at each start and never sends: actors learn
//! the run seed from `config.toml`, and must not know which of their rollouts are checked.

use ganglion_common::env::EnvSpec;
use ganglion_common::norm::Normaliser;
use ganglion_common::policy::Policy;
use ganglion_common::rng::{Rng, derive_seed};
use ganglion_rollout::episode::EnvCursor;
use ganglion_rollout::{
    Differs, EnvGroup, Mismatch, Rollout, RolloutShape, STREAM_VERIFY, first_difference,
};
use std::time::{Duration, Instant};

pub struct Verifier {
    spec: EnvSpec,
    policy: Policy,
    seed: u64,
    /// This learner start's secret part of the sample's key.
    secret: u64,
    fraction: f64,
    /// Rollouts re-simulated, refused, and the time it took.
    pub checked: u64,
    pub failed: u64,
    pub spent: Duration,
}

impl Verifier {
    /// Verifies `fraction` of the rollouts of a run seeded `seed` on `spec`; `None` for 0.
    pub fn new(spec: EnvSpec, policy: &Policy, seed: u64, fraction: f64) -> Option<Self> {
        (fraction > 0.0).then(|| Verifier {
            spec,
            policy: policy.clone(),
            seed,
            secret: secret(),
            fraction,
            checked: 0,
            failed: 0,
            spent: Duration::ZERO,
        })
    }

    /// Whether the rollout of `slot` for weights `version` is collected again.
    pub fn draws(&self, slot: usize, version: u64) -> bool {
        let key = [STREAM_VERIFY, self.secret, version, slot as u64];
        let mut r = Rng::new(derive_seed(self.seed, &key));
        r.next_f64() < self.fraction
    }

    /// Collects `payload` (a rollout of `shape` of the envs from `first_env`) again from
    /// `cursors`, the learner's cursors of those envs, with the weights of `version`.
    pub fn check(
        &mut self,
        cursors: &[EnvCursor],
        (shape, payload, first_env): (RolloutShape, &[f32], usize),
        (params, norm, version): (&[f32], &Normaliser, u64),
    ) -> Result<(), Mismatch> {
        let t0 = Instant::now();
        let mut claimed = Rollout::zeros(shape);
        claimed.place(0, shape, payload);
        let out = match EnvGroup::restore(self.spec, self.seed, first_env, cursors) {
            Ok(mut g) => {
                let truth = g.collect(&self.policy, params, norm, version, shape.n_steps);
                match first_difference(&claimed, &truth, first_env) {
                    Some(m) => Err(m),
                    None => Ok(()),
                }
            }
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

/// 8 bytes of `/dev/urandom`, or (where it cannot be read) the clock and the process id.
fn secret() -> u64 {
    use std::io::Read;
    let mut b = [0u8; 8];
    match std::fs::File::open("/dev/urandom").and_then(|mut f| f.read_exact(&mut b)) {
        Ok(()) => u64::from_le_bytes(b),
        Err(_) => {
            let t = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos() as u64);
            derive_seed(t, &[u64::from(std::process::id())])
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ganglion_common::env::EnvKind;
    use ganglion_common::policy::{PolicyKind, PolicySpec};

    #[test]
    fn the_sample_is_its_own_stream_and_about_the_fraction_asked_for() {
        let spec = EnvSpec::build(Some(EnvKind::Pr2), None, None).expect("pr2");
        let policy =
            Policy::for_env(PolicySpec::of(PolicyKind::Mlp, 4), &*spec.make()).expect("policy");
        let v = Verifier::new(spec, &policy, 1, 0.02).expect("a verifier");
        let n = (1..=5000u64).filter(|&it| v.draws(0, it)).count();
        assert!((60..=140).contains(&n), "{n} of 5000 drawn at 0.02");
        let all = Verifier::new(spec, &policy, 1, 1.0).expect("a verifier");
        assert!((1..=100u64).all(|it| all.draws(3, it)));
        assert!(Verifier::new(spec, &policy, 1, 0.0).is_none());
    }
}
