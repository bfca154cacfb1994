//! Re-simulating a rollout an actor claims: an episode depends only on its seed and its
//! actions, so envs put back where the learner's cursors say and driven by the rollout's own
//! actions must reproduce every observation, reward and done flag bit for bit.

use crate::{EnvGroup, Rollout, Section, episode_seed};

/// What differs first between a claimed rollout and its re-simulation.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mismatch {
    /// The global env.
    pub env: usize,
    /// The step within the rollout (0-based).
    pub step: usize,
    pub what: Differs,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Differs {
    Observation,
    Reward,
    DoneFlag,
    FinalObservation,
    NextObservation,
    /// The env refused the claimed action (wrong size or not finite).
    Action,
    /// The envs' episodes so far do not replay: an earlier, unverified rollout was false.
    History,
}

impl std::fmt::Display for Differs {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Differs::Observation => "observation differs",
            Differs::Reward => "reward differs",
            Differs::DoneFlag => "done flag differs",
            Differs::FinalObservation => "final observation differs",
            Differs::NextObservation => "next observation differs",
            Differs::Action => "its action cannot be stepped",
            Differs::History => "the steps before it do not replay: an earlier rollout was false",
        })
    }
}

fn same(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

impl EnvGroup {
    /// Steps this group's envs with `claimed`'s actions and compares each step's observation,
    /// reward, done flags and final observation, and the observation after the last step,
    /// with what `claimed` says, bit for bit. The group must be where `claimed` began (as
    /// [`EnvGroup::restore`] from the learner's cursors puts it), and its envs advance.
    pub fn verify(&mut self, claimed: &Rollout) -> Result<(), Mismatch> {
        let (d, a) = (self.obs_dim, self.n_act);
        let s = claimed.shape;
        assert_eq!(s, self.shape(s.n_steps), "rollout shape");
        let flags = claimed.section(Section::Flags);
        for e in 0..s.n_envs {
            let g = self.first_global + e;
            let miss = |step, what| Mismatch { env: g, step, what };
            for t in 0..s.n_steps {
                let i = claimed.idx(e, t);
                if !same(self.envs[e].obs(), &claimed.obs()[i * d..(i + 1) * d]) {
                    return Err(miss(t, Differs::Observation));
                }
                let step = self.envs[e]
                    .step(&claimed.actions()[i * a..(i + 1) * a])
                    .map_err(|_| miss(t, Differs::Action))?;
                if step.reward.to_bits() != claimed.rewards()[i].to_bits() {
                    return Err(miss(t, Differs::Reward));
                }
                let f = ((step.terminated as u32) * crate::FLAG_TERMINATED)
                    | ((step.truncated as u32) * crate::FLAG_TRUNCATED);
                if (f as f32).to_bits() != flags[i].to_bits() {
                    return Err(miss(t, Differs::DoneFlag));
                }
                let fin = &claimed.final_obs()[i * d..(i + 1) * d];
                let fin_ok = if step.truncated {
                    same(self.envs[e].obs(), fin)
                } else {
                    fin.iter().all(|x| x.to_bits() == 0)
                };
                if !fin_ok {
                    return Err(miss(t, Differs::FinalObservation));
                }
                if step.done() {
                    self.episode[e] += 1;
                    let seed = episode_seed(self.run_seed, g, self.restart[e], self.episode[e]);
                    self.envs[e].reset(seed);
                }
            }
            if !same(self.envs[e].obs(), &claimed.next_obs()[e * d..(e + 1) * d]) {
                return Err(miss(s.n_steps, Differs::NextObservation));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ganglion_common::env::{EnvKind, EnvSpec};
    use ganglion_common::norm::RunningStats;
    use ganglion_common::policy::{Policy, PolicyKind, PolicySpec};

    fn collected() -> (EnvSpec, Policy, Vec<f32>, Rollout) {
        let spec = EnvSpec::build(Some(EnvKind::Pr2), None, None).expect("pr2");
        let env = spec.make();
        let policy = Policy::for_env(PolicySpec::of(PolicyKind::Mlp, 4), &*env).expect("policy");
        let params = policy.init_params(7);
        let norm = RunningStats::new(policy.obs_dim).normaliser(10.0, 1e-8);
        // 120 steps: pr2 truncates its episodes at 100, so every env ends one and begins the next.
        let r = EnvGroup::new(spec, 3, 2, 2).collect(&policy, &params, &norm, 1, 120);
        (spec, policy, params, r)
    }

    #[test]
    fn an_honest_rollout_verifies_and_a_one_ulp_change_is_found_where_it_is() {
        let (spec, _, _, r) = collected();
        EnvGroup::new(spec, 3, 2, 2)
            .verify(&r)
            .expect("the honest rollout");
        let at = |e, t| r.idx(e, t);
        let cases = [
            (Section::Rewards, at(1, 17), 1, 17, Differs::Reward),
            (
                Section::Obs,
                at(0, 5) * r.shape.obs_dim + 3,
                0,
                5,
                Differs::Observation,
            ),
            (Section::Flags, at(1, 2), 1, 2, Differs::DoneFlag),
            (
                Section::FinalObs,
                at(0, 99) * r.shape.obs_dim,
                0,
                99,
                Differs::FinalObservation,
            ),
            (Section::NextObs, 0, 0, 120, Differs::NextObservation),
        ];
        for (section, i, env, step, what) in cases {
            let mut bad = r.clone();
            let x = &mut bad.section_mut(section)[i];
            *x = f32::from_bits(x.to_bits() + 1);
            let got = EnvGroup::new(spec, 3, 2, 2).verify(&bad);
            let want = Mismatch {
                env: 2 + env,
                step,
                what,
            };
            assert_eq!(got, Err(want), "{section:?}");
        }
    }

    #[test]
    fn a_rollout_of_other_envs_than_the_cursors_say_fails_at_its_first_observation() {
        let (spec, _, _, r) = collected();
        let got = EnvGroup::new(spec, 4, 2, 2).verify(&r);
        assert_eq!(
            got,
            Err(Mismatch {
                env: 2,
                step: 0,
                what: Differs::Observation
            })
        );
    }
}
