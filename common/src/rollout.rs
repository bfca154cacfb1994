//! Rollout collection: a group of envs stepped together with batched policy inference.
//!
//! Both the in-process learner and the actor processes collect through [`EnvGroup`], so a
//! rollout is the same bits wherever it is collected. Each env's episode seeds and action noise
//! come from streams derived from (run seed, global env index).

use crate::env::{Env, EnvKind};
use crate::norm::Normaliser;
use crate::policy::Policy;
use crate::rng::{Rng, derive_seed};

/// Stream keys for [`derive_seed`].
pub const STREAM_EPISODES: u64 = 1;
pub const STREAM_ACTIONS: u64 = 2;
pub const STREAM_LEARNER: u64 = 3;
pub const STREAM_INIT: u64 = 4;

/// One env step of every env in a group, env-major within the rollout.
#[derive(Clone, Debug, Default)]
pub struct Rollout {
    pub n_envs: usize,
    pub n_steps: usize,
    pub obs_dim: usize,
    pub n_act: usize,
    /// Raw observations `[env][t][obs_dim]`.
    pub obs: Vec<f32>,
    /// Unclipped sampled actions `[env][t][n_act]`.
    pub actions: Vec<f32>,
    pub logp: Vec<f32>,
    /// Raw rewards.
    pub rewards: Vec<f32>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    /// The final observation of a truncated step (zeros elsewhere), for bootstrapping.
    pub final_obs: Vec<f32>,
    /// The observation after the last step of each env, `[env][obs_dim]`.
    pub next_obs: Vec<f32>,
    /// Returns and lengths of the episodes that ended in this rollout.
    pub episodes: Vec<(f64, usize)>,
}

impl Rollout {
    pub fn idx(&self, env: usize, t: usize) -> usize {
        env * self.n_steps + t
    }
}

/// Envs with global indices, their streams and their in-progress episode stats.
pub struct EnvGroup {
    envs: Vec<Box<dyn Env>>,
    episode_rngs: Vec<Rng>,
    action_rngs: Vec<Rng>,
    ep_return: Vec<f64>,
    ep_len: Vec<usize>,
    obs_dim: usize,
    n_act: usize,
}

impl EnvGroup {
    /// Envs `first_global..first_global + n` of a run seeded `run_seed`, each reset.
    pub fn new(kind: EnvKind, run_seed: u64, first_global: usize, n: usize) -> Self {
        let mut envs: Vec<Box<dyn Env>> = (0..n).map(|_| kind.make()).collect();
        let mut episode_rngs: Vec<Rng> = (0..n)
            .map(|i| {
                Rng::new(derive_seed(
                    run_seed,
                    &[STREAM_EPISODES, (first_global + i) as u64],
                ))
            })
            .collect();
        let action_rngs = (0..n)
            .map(|i| {
                Rng::new(derive_seed(
                    run_seed,
                    &[STREAM_ACTIONS, (first_global + i) as u64],
                ))
            })
            .collect();
        for (e, r) in envs.iter_mut().zip(&mut episode_rngs) {
            e.reset(r.next_u64());
        }
        let (obs_dim, n_act) = (envs[0].layout().dim, envs[0].action_dim());
        EnvGroup {
            envs,
            episode_rngs,
            action_rngs,
            ep_return: vec![0.0; n],
            ep_len: vec![0; n],
            obs_dim,
            n_act,
        }
    }

    pub fn len(&self) -> usize {
        self.envs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Steps every env `n_steps` times with `params` under the frozen `norm`.
    pub fn collect(
        &mut self,
        policy: &Policy,
        params: &[f32],
        norm: &Normaliser,
        n_steps: usize,
    ) -> Rollout {
        let (n, d, a) = (self.envs.len(), self.obs_dim, self.n_act);
        let mut r = Rollout {
            n_envs: n,
            n_steps,
            obs_dim: d,
            n_act: a,
            obs: vec![0.0; n * n_steps * d],
            actions: vec![0.0; n * n_steps * a],
            logp: vec![0.0; n * n_steps],
            rewards: vec![0.0; n * n_steps],
            terminated: vec![false; n * n_steps],
            truncated: vec![false; n * n_steps],
            final_obs: vec![0.0; n * n_steps * d],
            next_obs: vec![0.0; n * d],
            episodes: Vec::new(),
        };
        let mut raw = vec![0.0f32; n * d];
        let mut normed = vec![0.0f32; n * d];
        for t in 0..n_steps {
            for (e, env) in self.envs.iter().enumerate() {
                raw[e * d..(e + 1) * d].copy_from_slice(env.obs());
            }
            norm.apply(&raw, &mut normed);
            let (actions, logp) = policy.sample(params, &normed, n, &mut self.action_rngs);
            for e in 0..n {
                let i = r.idx(e, t);
                r.obs[i * d..(i + 1) * d].copy_from_slice(&raw[e * d..(e + 1) * d]);
                r.actions[i * a..(i + 1) * a].copy_from_slice(&actions[e * a..(e + 1) * a]);
                r.logp[i] = logp[e];
                let out = self.envs[e]
                    .step(&actions[e * a..(e + 1) * a])
                    .expect("sampled actions are finite and sized");
                r.rewards[i] = out.reward;
                r.terminated[i] = out.terminated;
                r.truncated[i] = out.truncated;
                self.ep_return[e] += out.reward as f64;
                self.ep_len[e] += 1;
                if out.done() {
                    if out.truncated {
                        r.final_obs[i * d..(i + 1) * d].copy_from_slice(self.envs[e].obs());
                    }
                    r.episodes.push((self.ep_return[e], self.ep_len[e]));
                    self.ep_return[e] = 0.0;
                    self.ep_len[e] = 0;
                    let seed = self.episode_rngs[e].next_u64();
                    self.envs[e].reset(seed);
                }
            }
        }
        for (e, env) in self.envs.iter().enumerate() {
            r.next_obs[e * d..(e + 1) * d].copy_from_slice(env.obs());
        }
        r
    }
}

impl Rollout {
    /// Concatenates rollouts of consecutive env ranges into one, in env order.
    pub fn concat(parts: Vec<Rollout>) -> Rollout {
        let mut it = parts.into_iter();
        let mut out = it.next().expect("at least one rollout");
        for r in it {
            assert_eq!(
                (r.n_steps, r.obs_dim, r.n_act),
                (out.n_steps, out.obs_dim, out.n_act),
                "rollouts of one run"
            );
            out.n_envs += r.n_envs;
            out.obs.extend(r.obs);
            out.actions.extend(r.actions);
            out.logp.extend(r.logp);
            out.rewards.extend(r.rewards);
            out.terminated.extend(r.terminated);
            out.truncated.extend(r.truncated);
            out.final_obs.extend(r.final_obs);
            out.next_obs.extend(r.next_obs);
            out.episodes.extend(r.episodes);
        }
        out
    }
}

/// Envs `0..n_envs` of a run split into `parts` consecutive groups (for threads).
pub fn split_groups(kind: EnvKind, run_seed: u64, n_envs: usize, parts: usize) -> Vec<EnvGroup> {
    let parts = parts.clamp(1, n_envs.max(1));
    (0..parts)
        .map(|p| {
            let (lo, hi) = (p * n_envs / parts, (p + 1) * n_envs / parts);
            EnvGroup::new(kind, run_seed, lo, hi - lo)
        })
        .collect()
}

/// Collects every group on its own thread and concatenates the rollouts in env order. Since
/// inference is batch-invariant and every env has its own streams, the result is the same
/// bits as one group holding all the envs.
pub fn collect_all(
    groups: &mut [EnvGroup],
    policy: &Policy,
    params: &[f32],
    norm: &Normaliser,
    n_steps: usize,
) -> Rollout {
    if groups.len() == 1 {
        return groups[0].collect(policy, params, norm, n_steps);
    }
    let parts = std::thread::scope(|s| {
        let handles: Vec<_> = groups
            .iter_mut()
            .map(|g| s.spawn(move || g.collect(policy, params, norm, n_steps)))
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("collector thread"))
            .collect()
    });
    Rollout::concat(parts)
}
