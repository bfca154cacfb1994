//! Checking a rollout an actor claims: an episode depends only on its seed and its actions,
//! and an action only on the weights, the observation and the action stream of (env, version).
//! So envs put back where the learner's cursors say, collecting again with the same weights,
//! must reproduce the claimed rollout bit for bit: every observation, action, log-probability,
//! reward, done flag and final observation, and the observation after the last step.

use crate::{Rollout, Section};

/// What differs first between a claimed rollout and its re-collection.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mismatch {
    /// The global env.
    pub env: usize,
    /// The step within the rollout (0-based; `n_steps` for the next observation).
    pub step: usize,
    pub what: Differs,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Differs {
    Observation,
    Action,
    LogProb,
    Reward,
    DoneFlag,
    FinalObservation,
    NextObservation,
    /// The envs' episodes so far do not replay: an earlier, unverified rollout was false.
    History,
}

impl std::fmt::Display for Differs {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Differs::Observation => "observation differs",
            Differs::Action => "action differs",
            Differs::LogProb => "log-probability differs",
            Differs::Reward => "reward differs",
            Differs::DoneFlag => "done flag differs",
            Differs::FinalObservation => "final observation differs",
            Differs::NextObservation => "next observation differs",
            Differs::History => "the steps before it do not replay: an earlier rollout was false",
        })
    }
}

/// The step sections in the order they are compared at each step.
const AT_A_STEP: [(Section, Differs); 6] = [
    (Section::Obs, Differs::Observation),
    (Section::Actions, Differs::Action),
    (Section::Logp, Differs::LogProb),
    (Section::Rewards, Differs::Reward),
    (Section::Flags, Differs::DoneFlag),
    (Section::FinalObs, Differs::FinalObservation),
];

/// Where `claimed` first differs from `truth` (same shape), env by env and step by step, with
/// envs numbered from `first_env`; `None` when every bit agrees.
pub fn first_difference(claimed: &Rollout, truth: &Rollout, first_env: usize) -> Option<Mismatch> {
    let s = claimed.shape;
    if s != truth.shape {
        return Some(Mismatch {
            env: first_env,
            step: 0,
            what: Differs::Observation,
        });
    }
    let same = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
    for e in 0..s.n_envs {
        for t in 0..s.n_steps {
            let i = claimed.idx(e, t);
            for (section, what) in AT_A_STEP {
                let w = s.per_env(section) / s.n_steps;
                let r = i * w..(i + 1) * w;
                if !same(
                    &claimed.section(section)[r.clone()],
                    &truth.section(section)[r],
                ) {
                    return Some(Mismatch {
                        env: first_env + e,
                        step: t,
                        what,
                    });
                }
            }
        }
        let d = s.obs_dim;
        let r = e * d..(e + 1) * d;
        if !same(&claimed.next_obs()[r.clone()], &truth.next_obs()[r]) {
            return Some(Mismatch {
                env: first_env + e,
                step: s.n_steps,
                what: Differs::NextObservation,
            });
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::EnvGroup;
    use ganglion_common::env::{EnvKind, EnvSpec};
    use ganglion_common::norm::RunningStats;
    use ganglion_common::policy::{Policy, PolicyKind, PolicySpec};

    fn collect(seed: u64) -> Rollout {
        let spec = EnvSpec::build(Some(EnvKind::Pr2), None, None).expect("pr2");
        let env = spec.make();
        let policy = Policy::for_env(PolicySpec::of(PolicyKind::Mlp, 4), &*env).expect("policy");
        let params = policy.init_params(7);
        let norm = RunningStats::new(policy.obs_dim).normaliser(10.0, 1e-8);
        // 120 steps: pr2 truncates its episodes at 100, so every env ends one and begins the next.
        EnvGroup::new(spec, seed, 2, 2).collect(&policy, &params, &norm, 1, 120)
    }

    #[test]
    fn a_recollection_agrees_and_a_one_ulp_change_is_found_where_it_is() {
        let (r, again) = (collect(3), collect(3));
        assert_eq!(
            first_difference(&r, &again, 2),
            None,
            "the same envs and weights"
        );
        let at = |e, t| r.idx(e, t);
        let (d, a) = (r.shape.obs_dim, r.shape.n_act);
        let cases = [
            (Section::Rewards, at(1, 17), 1, 17, Differs::Reward),
            (Section::Obs, at(0, 5) * d + 3, 0, 5, Differs::Observation),
            (Section::Actions, at(1, 9) * a + 2, 1, 9, Differs::Action),
            (Section::Logp, at(0, 30), 0, 30, Differs::LogProb),
            (Section::Flags, at(1, 2), 1, 2, Differs::DoneFlag),
            (
                Section::FinalObs,
                at(0, 99) * d,
                0,
                99,
                Differs::FinalObservation,
            ),
            (Section::NextObs, 0, 0, 120, Differs::NextObservation),
        ];
        for (section, i, env, step, what) in cases {
            let mut bad = r.clone();
            let x = &mut bad.section_mut(section)[i];
            *x = f32::from_bits(x.to_bits() ^ 1);
            let want = Mismatch {
                env: 2 + env,
                step,
                what,
            };
            assert_eq!(first_difference(&bad, &r, 2), Some(want), "{section:?}");
        }
    }

    #[test]
    fn a_rollout_of_other_envs_differs_at_its_first_observation() {
        let got = first_difference(&collect(3), &collect(4), 2);
        let want = Mismatch {
            env: 2,
            step: 0,
            what: Differs::Observation,
        };
        assert_eq!(got, Some(want));
    }
}
