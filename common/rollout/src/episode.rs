//! Where every env of a run is in its episode, as the learner sees it from the rollouts.
//!
//! An episode depends only on its seed and its actions, and the seed of env g's j-th episode
//! is derived from (run seed, g, j). So an env's state at an iteration boundary is its
//! [`EnvCursor`]: which episode it is in and the actions taken in it so far. The learner keeps
//! one per global env, checkpoints them, and a resumed run replays them, which makes a resumed
//! run continue exactly where the interrupted one stopped.

use crate::{Rollout, RolloutShape};
use ganglion_common::checkpoint::Checkpoint;

/// One env's place in its episode.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EnvCursor {
    /// How often this env's actor was respawned (0 = never); respawned envs draw fresh
    /// episode streams.
    pub restart: u32,
    /// Index of the episode in progress within (env, restart).
    pub episode: u64,
    /// Unclipped actions of the episode in progress, `n_act` per step.
    pub actions: Vec<f32>,
}

impl EnvCursor {
    /// A fresh env of the given restart count, at the start of its first episode.
    pub fn fresh(restart: u32) -> Self {
        EnvCursor {
            restart,
            ..Self::default()
        }
    }
}

/// The cursors and episode returns of all envs of a run, in global env order.
#[derive(Clone, Debug)]
pub struct EnvTracker {
    pub cursors: Vec<EnvCursor>,
    /// Return of the episode in progress, per env.
    ret: Vec<f64>,
    /// The observation each env's last rollout ended on, where known: its next rollout must
    /// begin there, bit for bit (`None` before an env's first rollout).
    next_obs: Vec<Option<Vec<f32>>>,
    n_act: usize,
}

#[derive(Debug, thiserror::Error)]
#[error("checkpoint env state: {0}")]
pub struct CursorError(String);

impl EnvTracker {
    pub fn new(n_envs: usize, n_act: usize) -> Self {
        EnvTracker {
            cursors: vec![EnvCursor::fresh(0); n_envs],
            ret: vec![0.0; n_envs],
            next_obs: vec![None; n_envs],
            n_act,
        }
    }

    /// The first env of `first_env..` whose observation at the start of `payload` (a rollout
    /// buffer of `shape`) is not the one its last rollout ended on. Such an env is not where
    /// the cursors say, so the rollout must not be used.
    pub fn discontinuity(
        &self,
        first_env: usize,
        shape: RolloutShape,
        payload: &[f32],
    ) -> Option<usize> {
        let d = shape.obs_dim;
        (0..shape.n_envs).find_map(|e| {
            let prev = self.next_obs.get(first_env + e)?.as_ref()?;
            let first = payload.get(e * shape.n_steps * d..(e * shape.n_steps + 1) * d)?;
            let same = prev.len() == d
                && prev
                    .iter()
                    .zip(first)
                    .all(|(a, b)| a.to_bits() == b.to_bits());
            (!same).then_some(first_env + e)
        })
    }

    /// Advances every cursor through `r` and returns the (return, length) of every episode
    /// that ended in it.
    pub fn track(&mut self, r: &Rollout) -> Vec<(f64, usize)> {
        let (a, d) = (self.n_act, r.shape.obs_dim);
        let mut done = Vec::new();
        for e in 0..r.shape.n_envs {
            self.next_obs[e] = Some(r.next_obs()[e * d..(e + 1) * d].to_vec());
            let c = &mut self.cursors[e];
            for t in 0..r.shape.n_steps {
                let i = r.idx(e, t);
                self.ret[e] += r.rewards()[i] as f64;
                c.actions
                    .extend_from_slice(&r.actions()[i * a..(i + 1) * a]);
                if r.terminated(i) || r.truncated(i) {
                    done.push((self.ret[e], c.actions.len() / a));
                    self.ret[e] = 0.0;
                    c.actions.clear();
                    c.episode += 1;
                }
            }
        }
        done
    }

    /// Stores the tracker as `envs.*` tensors of a checkpoint.
    pub fn save(&self, ck: &mut Checkpoint) {
        let c = &self.cursors;
        let u = |f: &dyn Fn(&EnvCursor) -> u64| c.iter().map(f).collect::<Vec<u64>>();
        ck.u64s
            .insert("envs.restart".into(), u(&|c| c.restart as u64));
        ck.u64s.insert("envs.episode".into(), u(&|c| c.episode));
        ck.u64s.insert(
            "envs.steps".into(),
            u(&|c| (c.actions.len() / self.n_act) as u64),
        );
        ck.u64s.insert(
            "envs.return_bits".into(),
            self.ret.iter().map(|r| r.to_bits()).collect(),
        );
        ck.f32s.insert(
            "envs.actions".into(),
            c.iter().flat_map(|c| c.actions.iter().copied()).collect(),
        );
        let known = self
            .next_obs
            .iter()
            .map(|o| u64::from(o.is_some()))
            .collect();
        ck.u64s.insert("envs.next_obs_known".into(), known);
        ck.f32s.insert(
            "envs.next_obs".into(),
            self.next_obs.iter().flatten().flatten().copied().collect(),
        );
    }

    /// The tracker stored in `ck` for `n_envs` envs of `n_act` actions and `obs_dim`-wide
    /// observations.
    pub fn load(
        ck: &Checkpoint,
        n_envs: usize,
        n_act: usize,
        obs_dim: usize,
    ) -> Result<Self, CursorError> {
        let get = |name: &str| {
            ck.u64s
                .get(name)
                .filter(|v| v.len() == n_envs)
                .ok_or_else(|| CursorError(format!("{name}: missing or not {n_envs} envs")))
        };
        let (restart, episode, steps) = (
            get("envs.restart")?,
            get("envs.episode")?,
            get("envs.steps")?,
        );
        let ret: Vec<f64> = get("envs.return_bits")?
            .iter()
            .map(|b| f64::from_bits(*b))
            .collect();
        let actions = ck
            .f32s
            .get("envs.actions")
            .ok_or_else(|| CursorError("envs.actions: missing".into()))?;
        let floats = steps
            .iter()
            .try_fold(0u64, |acc, s| acc.checked_add(s.checked_mul(n_act as u64)?))
            .ok_or_else(|| CursorError("envs.steps is out of range".into()))?;
        if actions.len() as u64 != floats {
            return Err(CursorError(format!(
                "envs.actions holds {} floats, envs.steps says {floats}",
                actions.len()
            )));
        }
        let mut at = 0;
        let mut cursors = Vec::with_capacity(n_envs);
        for e in 0..n_envs {
            let n = steps[e] as usize * n_act;
            let restart = u32::try_from(restart[e])
                .map_err(|_| CursorError("envs.restart out of range".into()))?;
            cursors.push(EnvCursor {
                restart,
                episode: episode[e],
                actions: actions[at..at + n].to_vec(),
            });
            at += n;
        }
        Ok(EnvTracker {
            cursors,
            ret,
            next_obs: load_next_obs(ck, n_envs, obs_dim)?,
            n_act,
        })
    }
}

/// The `envs.next_obs*` tensors of `ck`: all unknown in checkpoints written before they existed.
fn load_next_obs(
    ck: &Checkpoint,
    n_envs: usize,
    obs_dim: usize,
) -> Result<Vec<Option<Vec<f32>>>, CursorError> {
    let (Some(known), Some(obs)) = (
        ck.u64s.get("envs.next_obs_known"),
        ck.f32s.get("envs.next_obs"),
    ) else {
        return Ok(vec![None; n_envs]);
    };
    if known.len() != n_envs || known.iter().any(|k| *k > 1) {
        return Err(CursorError(format!(
            "envs.next_obs_known: not {n_envs} flags of 0 or 1"
        )));
    }
    let n_known = known.iter().filter(|k| **k == 1).count();
    if obs.len() != n_known * obs_dim {
        return Err(CursorError(format!(
            "envs.next_obs holds {} floats, not {n_known} known envs × {obs_dim}",
            obs.len()
        )));
    }
    let mut rows = obs.chunks_exact(obs_dim.max(1));
    Ok(known
        .iter()
        .map(|k| {
            (*k == 1)
                .then(|| rows.next().map(<[f32]>::to_vec))
                .flatten()
        })
        .collect())
}
