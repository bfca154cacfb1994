//! Rollout collection: a group of envs stepped together with batched policy inference.
//!
//! Both the in-process learner and the actor processes collect through [`EnvGroup`], so a
//! rollout is the same bits wherever it is collected. Each env's episode seeds and action noise
//! come from streams derived from (run seed, global env index).
//!
//! A rollout is one flat `[f32]` buffer of sections (see [`RolloutShape`]), so an actor can
//! write it straight into a loaned shared-memory sample and the learner can read it in place.

pub mod episode;
mod verify;
pub use verify::{Differs, Mismatch, first_difference};

use crate::episode::EnvCursor;
use ganglion_common::env::{Env, EnvSpec};
use ganglion_common::norm::Normaliser;
use ganglion_common::policy::Policy;
use ganglion_common::rng::{Rng, derive_seed};
use ganglion_record::{RecordError, Recorder};

/// Stream keys for [`derive_seed`].
pub const STREAM_EPISODES: u64 = 1;
pub const STREAM_ACTIONS: u64 = 2;
pub const STREAM_LEARNER: u64 = 3;
pub const STREAM_INIT: u64 = 4;
/// Which rollouts the learner re-simulates (`--verify-rollouts`); no training stream.
pub const STREAM_VERIFY: u64 = 5;

/// Step flags, stored as small integers in the `flags` section (exact in f32).
pub const FLAG_TERMINATED: u32 = 1;
pub const FLAG_TRUNCATED: u32 = 2;

/// The sections of a rollout buffer, in order. Every section is env-major:
/// `[env][t][width]`, so the envs of consecutive groups concatenate section by section.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Section {
    /// Raw observations, `obs_dim` per step.
    Obs,
    /// Unclipped sampled actions, `n_act` per step.
    Actions,
    /// Log-probability of each sampled action.
    Logp,
    /// Raw rewards.
    Rewards,
    /// [`FLAG_TERMINATED`] | [`FLAG_TRUNCATED`] per step.
    Flags,
    /// The final observation of a truncated step (zeros elsewhere), for bootstrapping.
    FinalObs,
    /// The observation after each env's last step, `obs_dim` per env.
    NextObs,
}

pub const SECTIONS: [Section; 7] = [
    Section::Obs,
    Section::Actions,
    Section::Logp,
    Section::Rewards,
    Section::Flags,
    Section::FinalObs,
    Section::NextObs,
];

/// The sizes of one rollout: `n_envs` envs stepped `n_steps` times.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RolloutShape {
    pub n_envs: usize,
    pub n_steps: usize,
    pub obs_dim: usize,
    pub n_act: usize,
}

impl RolloutShape {
    /// Floats one env contributes to `s`.
    pub fn per_env(&self, s: Section) -> usize {
        let (t, d, a) = (self.n_steps, self.obs_dim, self.n_act);
        match s {
            Section::Obs | Section::FinalObs => t * d,
            Section::Actions => t * a,
            Section::Logp | Section::Rewards | Section::Flags => t,
            Section::NextObs => d,
        }
    }

    /// Start of section `s` in the flat buffer.
    pub fn offset(&self, s: Section) -> usize {
        SECTIONS
            .iter()
            .take_while(|x| **x != s)
            .map(|x| self.n_envs * self.per_env(*x))
            .sum()
    }

    /// Total floats of the flat buffer.
    pub fn len(&self) -> usize {
        SECTIONS
            .iter()
            .map(|s| self.n_envs * self.per_env(*s))
            .sum()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn with_envs(&self, n_envs: usize) -> Self {
        RolloutShape { n_envs, ..*self }
    }
}

/// A collected rollout: its shape and the flat buffer.
#[derive(Clone, Debug)]
pub struct Rollout {
    pub shape: RolloutShape,
    pub data: Vec<f32>,
}

impl Rollout {
    pub fn zeros(shape: RolloutShape) -> Self {
        Rollout {
            shape,
            data: vec![0.0; shape.len()],
        }
    }

    /// Section `s` over all envs.
    pub fn section(&self, s: Section) -> &[f32] {
        let o = self.shape.offset(s);
        &self.data[o..o + self.shape.n_envs * self.shape.per_env(s)]
    }

    pub fn section_mut(&mut self, s: Section) -> &mut [f32] {
        let o = self.shape.offset(s);
        let n = self.shape.n_envs * self.shape.per_env(s);
        &mut self.data[o..o + n]
    }

    /// Flat step index of env `env` at time `t`.
    pub fn idx(&self, env: usize, t: usize) -> usize {
        env * self.shape.n_steps + t
    }

    pub fn obs(&self) -> &[f32] {
        self.section(Section::Obs)
    }

    pub fn actions(&self) -> &[f32] {
        self.section(Section::Actions)
    }

    pub fn logp(&self) -> &[f32] {
        self.section(Section::Logp)
    }

    pub fn rewards(&self) -> &[f32] {
        self.section(Section::Rewards)
    }

    pub fn final_obs(&self) -> &[f32] {
        self.section(Section::FinalObs)
    }

    pub fn next_obs(&self) -> &[f32] {
        self.section(Section::NextObs)
    }

    pub fn terminated(&self, i: usize) -> bool {
        self.section(Section::Flags)[i] as u32 & FLAG_TERMINATED != 0
    }

    pub fn truncated(&self, i: usize) -> bool {
        self.section(Section::Flags)[i] as u32 & FLAG_TRUNCATED != 0
    }

    /// Copies the rollout of envs `first_env..` held in `part` (laid out as `shape`) into
    /// place. This is the learner's batch assembly, the one copy on a rollout's way.
    pub fn place(&mut self, first_env: usize, shape: RolloutShape, part: &[f32]) {
        debug_assert_eq!(part.len(), shape.len());
        for s in SECTIONS {
            let w = shape.per_env(s);
            let src = &part[shape.offset(s)..shape.offset(s) + shape.n_envs * w];
            let dst = self.shape.offset(s) + first_env * w;
            self.data[dst..dst + src.len()].copy_from_slice(src);
        }
    }

    /// A writable view of the whole buffer.
    pub fn view_mut(&mut self) -> RolloutMut<'_> {
        RolloutMut::new(self.shape, &mut self.data)
    }
}

/// A writable rollout over a borrowed buffer: an owned [`Rollout`] or a loaned sample.
pub struct RolloutMut<'a> {
    shape: RolloutShape,
    /// One slice per [`SECTIONS`] entry.
    parts: Vec<&'a mut [f32]>,
}

impl<'a> RolloutMut<'a> {
    /// Splits `buf` (of `shape.len()` floats) into its sections.
    pub fn new(shape: RolloutShape, mut buf: &'a mut [f32]) -> Self {
        assert_eq!(buf.len(), shape.len(), "rollout buffer size");
        let mut parts = Vec::with_capacity(SECTIONS.len());
        for s in SECTIONS {
            let (head, rest) = buf.split_at_mut(shape.n_envs * shape.per_env(s));
            parts.push(head);
            buf = rest;
        }
        RolloutMut { shape, parts }
    }

    /// Splits into views of consecutive env ranges of `counts` envs each (for threads).
    pub fn split_envs(self, counts: &[usize]) -> Vec<RolloutMut<'a>> {
        assert_eq!(counts.iter().sum::<usize>(), self.shape.n_envs);
        let mut out: Vec<RolloutMut<'a>> = counts
            .iter()
            .map(|&n| RolloutMut {
                shape: self.shape.with_envs(n),
                parts: Vec::new(),
            })
            .collect();
        for (s, part) in SECTIONS.iter().zip(self.parts) {
            let w = self.shape.per_env(*s);
            let mut rest = part;
            for (view, &n) in out.iter_mut().zip(counts) {
                let (head, tail) = rest.split_at_mut(n * w);
                view.parts.push(head);
                rest = tail;
            }
        }
        out
    }

    fn part(&mut self, s: Section) -> &mut [f32] {
        let i = SECTIONS
            .iter()
            .position(|x| *x == s)
            .expect("known section");
        self.parts[i]
    }

    /// The `width` floats of step (env, t) in section `s`.
    fn at(&mut self, s: Section, env: usize, t: usize, width: usize) -> &mut [f32] {
        let i = env * self.shape.n_steps + t;
        &mut self.part(s)[i * width..(i + 1) * width]
    }
}

/// Envs with global indices and their streams.
pub struct EnvGroup {
    envs: Vec<Box<dyn Env>>,
    run_seed: u64,
    first_global: usize,
    /// Per env: its restart count and the index of its episode in progress.
    restart: Vec<u32>,
    episode: Vec<u64>,
    action_rngs: Vec<Rng>,
    /// Envs whose episode began since their last step: the recorder hears of it at the
    /// episode's first step, when its weights version is known.
    fresh: Vec<bool>,
    recorder: Option<Recorder>,
    obs_dim: usize,
    n_act: usize,
}

/// The reset seed of global env `g`'s `episode`-th episode after `restart` respawns.
pub fn episode_seed(run_seed: u64, g: usize, restart: u32, episode: u64) -> u64 {
    match restart {
        0 => derive_seed(run_seed, &[STREAM_EPISODES, g as u64, episode]),
        r => derive_seed(run_seed, &[STREAM_EPISODES, g as u64, episode, r as u64]),
    }
}

/// The action-noise stream of global env `g` while collecting with weights `version`.
pub fn action_stream(run_seed: u64, g: usize, version: u64) -> Rng {
    Rng::new(derive_seed(run_seed, &[STREAM_ACTIONS, g as u64, version]))
}

impl EnvGroup {
    /// Envs `first_global..first_global + n` of a run seeded `run_seed`, each at the start of
    /// its first episode.
    pub fn new(spec: impl Into<EnvSpec>, run_seed: u64, first_global: usize, n: usize) -> Self {
        Self::fresh(spec, run_seed, first_global, n, 0)
    }

    /// As [`EnvGroup::new`] after `restart` respawns of these envs' actor: a respawned actor's
    /// envs draw fresh episodes instead of replaying its predecessor's.
    pub fn fresh(
        spec: impl Into<EnvSpec>,
        run_seed: u64,
        first_global: usize,
        n: usize,
        restart: u32,
    ) -> Self {
        let cursors = vec![EnvCursor::fresh(restart); n];
        Self::restore(spec, run_seed, first_global, &cursors).expect("fresh cursors replay")
    }

    /// Envs `first_global..` put back where `cursors` say: each is reset to its episode's seed
    /// and replays the episode's actions, bit for bit what the original run did.
    pub fn restore(
        spec: impl Into<EnvSpec>,
        run_seed: u64,
        first_global: usize,
        cursors: &[EnvCursor],
    ) -> Result<Self, String> {
        let spec = spec.into();
        let mut envs: Vec<Box<dyn Env>> = Vec::with_capacity(cursors.len());
        for (i, c) in cursors.iter().enumerate() {
            let g = first_global + i;
            let mut env = spec.make();
            env.reset(episode_seed(run_seed, g, c.restart, c.episode));
            let a = env.action_dim();
            for (t, act) in c.actions.chunks(a).enumerate() {
                let step = env
                    .step(act)
                    .map_err(|e| format!("env {g}: replay step {t}: {e}"))?;
                if step.done() {
                    return Err(format!(
                        "env {g}: its episode ends during replay at step {t}"
                    ));
                }
            }
            envs.push(env);
        }
        let (obs_dim, n_act) = (envs[0].layout().dim, envs[0].action_dim());
        Ok(EnvGroup {
            envs,
            run_seed,
            first_global,
            restart: cursors.iter().map(|c| c.restart).collect(),
            episode: cursors.iter().map(|c| c.episode).collect(),
            action_rngs: Vec::new(),
            // An env restored mid-episode is recorded from its next episode on.
            fresh: cursors.iter().map(|c| c.actions.is_empty()).collect(),
            recorder: None,
            obs_dim,
            n_act,
        })
    }

    pub fn len(&self) -> usize {
        self.envs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Records this group's episodes with `recorder` from now on.
    pub fn set_recorder(&mut self, recorder: Recorder) {
        self.recorder = Some(recorder);
    }

    /// Stops recording: finishes the files, reporting a writer failure.
    pub fn finish_recording(&mut self) -> Result<(), RecordError> {
        self.recorder.take().map_or(Ok(()), |mut r| r.finish())
    }

    /// The shape of a rollout of `n_steps` steps of this group.
    pub fn shape(&self, n_steps: usize) -> RolloutShape {
        RolloutShape {
            n_envs: self.envs.len(),
            n_steps,
            obs_dim: self.obs_dim,
            n_act: self.n_act,
        }
    }

    /// Steps every env `n_steps` times with weights `version` (`params` under the frozen
    /// `norm`).
    pub fn collect(
        &mut self,
        policy: &Policy,
        params: &[f32],
        norm: &Normaliser,
        version: u64,
        n_steps: usize,
    ) -> Rollout {
        let mut r = Rollout::zeros(self.shape(n_steps));
        self.collect_into(policy, params, norm, version, r.view_mut());
        r
    }

    /// Steps every env `out`'s `n_steps` times, writing straight into `out`, which may be
    /// uninitialised garbage: every float of it is written.
    pub fn collect_into(
        &mut self,
        policy: &Policy,
        params: &[f32],
        norm: &Normaliser,
        version: u64,
        mut out: RolloutMut<'_>,
    ) {
        let (n, d, a) = (self.envs.len(), self.obs_dim, self.n_act);
        assert_eq!(out.shape, self.shape(out.shape.n_steps), "rollout shape");
        self.action_rngs = (0..n)
            .map(|e| action_stream(self.run_seed, self.first_global + e, version))
            .collect();
        let mut raw = vec![0.0f32; n * d];
        let mut normed = vec![0.0f32; n * d];
        for t in 0..out.shape.n_steps {
            for (e, env) in self.envs.iter().enumerate() {
                raw[e * d..(e + 1) * d].copy_from_slice(env.obs());
            }
            norm.apply(&raw, &mut normed);
            let (actions, logp) = policy.sample(params, &normed, n, &mut self.action_rngs);
            for e in 0..n {
                out.at(Section::Obs, e, t, d)
                    .copy_from_slice(&raw[e * d..(e + 1) * d]);
                let act = &actions[e * a..(e + 1) * a];
                out.at(Section::Actions, e, t, a).copy_from_slice(act);
                out.at(Section::Logp, e, t, 1)[0] = logp[e];
                let g = self.first_global + e;
                let pre = match self.recorder.as_mut() {
                    Some(rec) => {
                        if std::mem::take(&mut self.fresh[e]) {
                            let seed =
                                episode_seed(self.run_seed, g, self.restart[e], self.episode[e]);
                            rec.begin(e, g as u32, seed, version, self.envs[e].as_ref());
                        }
                        rec.capture(e, self.envs[e].as_ref())
                    }
                    None => None,
                };
                let step = self.envs[e]
                    .step(act)
                    .expect("sampled actions are finite and sized");
                if let Some(rec) = self.recorder.as_mut() {
                    rec.step(e, pre, act, &step);
                }
                out.at(Section::Rewards, e, t, 1)[0] = step.reward;
                let flags = ((step.terminated as u32) * FLAG_TERMINATED)
                    | ((step.truncated as u32) * FLAG_TRUNCATED);
                out.at(Section::Flags, e, t, 1)[0] = flags as f32;
                let fin = out.at(Section::FinalObs, e, t, d);
                if step.truncated {
                    fin.copy_from_slice(self.envs[e].obs());
                } else {
                    fin.fill(0.0);
                }
                if step.done() {
                    self.episode[e] += 1;
                    let seed = episode_seed(self.run_seed, g, self.restart[e], self.episode[e]);
                    self.envs[e].reset(seed);
                    self.fresh[e] = true;
                }
            }
            if let Some(rec) = self.recorder.as_mut() {
                rec.tick();
            }
        }
        for (e, env) in self.envs.iter().enumerate() {
            out.part(Section::NextObs)[e * d..(e + 1) * d].copy_from_slice(env.obs());
        }
    }
}

/// Envs `0..n_envs` of a run split into `parts` consecutive groups (for threads).
pub fn split_groups(
    spec: impl Into<EnvSpec>,
    run_seed: u64,
    n_envs: usize,
    parts: usize,
) -> Vec<EnvGroup> {
    let spec = spec.into();
    let parts = parts.clamp(1, n_envs.max(1));
    (0..parts)
        .map(|p| {
            let (lo, hi) = (p * n_envs / parts, (p + 1) * n_envs / parts);
            EnvGroup::new(spec, run_seed, lo, hi - lo)
        })
        .collect()
}

/// Collects every group on its own thread into one rollout, in env order. Since inference is
/// batch-invariant and every env has its own streams, the result is the same bits as one group
/// holding all the envs.
pub fn collect_all(
    groups: &mut [EnvGroup],
    policy: &Policy,
    params: &[f32],
    norm: &Normaliser,
    version: u64,
    n_steps: usize,
) -> Rollout {
    let counts: Vec<usize> = groups.iter().map(|g| g.len()).collect();
    let shape = groups[0].shape(n_steps).with_envs(counts.iter().sum());
    let mut r = Rollout::zeros(shape);
    let views = r.view_mut().split_envs(&counts);
    std::thread::scope(|s| {
        for (g, v) in groups.iter_mut().zip(views) {
            s.spawn(move || g.collect_into(policy, params, norm, version, v));
        }
    });
    r
}
