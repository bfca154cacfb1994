//! PPO, in the order it runs (after CleanRL's `ppo_continuous_action.py`).
//!
//! One iteration: the rollout was collected with θ and the frozen normaliser of this weights
//! version; then
//! 1. normalise the batch's raw observations with those same frozen statistics;
//! 2. compute V(s_t), V of each truncated episode's final observation and V(s_T);
//! 3. scale rewards by the frozen running std of the discounted return;
//! 4. GAE: δ_t = r_t + γ·V_next·(1 − terminated_t) − V(s_t), A_t = δ_t + γλ(1 − done_t)·A_{t+1},
//!    where V_next is V(s_{t+1}), or V(final obs) when the episode was truncated at t;
//! 5. for each epoch, for each shuffled minibatch: clipped surrogate + value loss, backward,
//!    a finite check, global-norm clipping, Adam;
//! 6. only then fold the batch's raw observations (statistics shared by the nodes of a type)
//!    and returns into the running statistics.

use ganglion_common::checkpoint::{Checkpoint, Meta};
use ganglion_common::env::ObsLayout;
use ganglion_common::nn::{Adam, Float, clip_scale, grad_norm};
use ganglion_common::norm::{Normaliser, RunningStats};
use ganglion_common::policy::{Forward, Policy, entropy, log_prob, log_prob_backward};
use ganglion_common::rng::{Rng, derive_seed};
use ganglion_common::run::ppo::LrSchedule;
use ganglion_common::run::ppo::PpoConfig;
use ganglion_rollout::Rollout;
use ganglion_rollout::{STREAM_INIT, STREAM_LEARNER};
use std::collections::BTreeMap;

/// Everything that evolves during training, and so goes into a checkpoint.
#[derive(Clone, Debug)]
pub struct LearnerState {
    /// θ: policy and value parameters.
    pub params: Vec<f32>,
    pub adam: Adam,
    /// Running statistics of raw observations, shared within each of `obs_groups`.
    pub obs_stats: RunningStats,
    /// Coordinates that share statistics (`ObsLayout::stat_groups`); derived, not saved.
    pub obs_groups: Vec<Vec<usize>>,
    /// Running statistics of the discounted return (reward scaling).
    pub ret_stats: RunningStats,
    /// Discounted return in progress, per global env.
    pub ret_acc: Vec<f64>,
    /// Minibatch shuffling.
    pub rng: Rng,
    /// Env steps so far.
    pub step: u64,
    /// Iterations completed.
    pub iteration: u64,
    /// The learning rate the `adaptive` schedule has reached (the next iteration's); starts
    /// at `lr` and is checkpointed. The other schedules derive theirs from the iteration.
    pub lr: f64,
}

impl LearnerState {
    /// The state a run starts from: θ from (run seed, init stream), fresh Adam and statistics,
    /// and the learner's own stream from (run seed, learner stream).
    pub fn new(
        policy: &Policy,
        obs: &ObsLayout,
        cfg: &PpoConfig,
        n_envs: usize,
        run_seed: u64,
    ) -> Self {
        LearnerState {
            params: policy.init_params(derive_seed(run_seed, &[STREAM_INIT])),
            adam: Adam::new(policy.num_params(), cfg.adam_eps as f32),
            obs_stats: RunningStats::new(policy.obs_dim),
            obs_groups: obs.stat_groups(),
            ret_stats: RunningStats::new(1),
            ret_acc: vec![0.0; n_envs],
            rng: Rng::new(derive_seed(run_seed, &[STREAM_LEARNER])),
            step: 0,
            iteration: 0,
            lr: cfg.lr,
        }
    }
}

/// The checkpoint entries of the learner's own stream and of the adaptive schedule's lr in
/// force (an f64's bits).
const RNG_KEY: &str = "rng.learner";
const LR_KEY: &str = "lr.adaptive";

impl LearnerState {
    /// The checkpoint of this state (the env cursors are the tracker's, added by the caller).
    pub fn to_checkpoint(&self, meta: Meta) -> Checkpoint {
        Checkpoint {
            meta,
            params: self.params.clone(),
            obs_stats: self.obs_stats.clone(),
            ret_stats: self.ret_stats.clone(),
            ret_acc: self.ret_acc.clone(),
            adam: self.adam.clone(),
            u64s: BTreeMap::from([
                (RNG_KEY.to_string(), self.rng.state().to_vec()),
                (LR_KEY.to_string(), vec![self.lr.to_bits()]),
            ]),
            f32s: BTreeMap::new(),
        }
    }

    /// Takes everything [`LearnerState::to_checkpoint`] wrote back from `ck`. A checkpoint from
    /// before the adaptive schedule has no lr, which only an `adaptive` run needs.
    pub fn restore(&mut self, ck: Checkpoint, adaptive: bool) -> Result<(), String> {
        let rng = ck.u64s.get(RNG_KEY).filter(|v| v.len() == 4);
        let rng = rng.ok_or_else(|| format!("no {RNG_KEY} state"))?;
        self.rng = Rng::from_state([rng[0], rng[1], rng[2], rng[3]]);
        match ck.u64s.get(LR_KEY).map(Vec::as_slice) {
            Some([bits]) => self.lr = f64::from_bits(*bits),
            None if !adaptive => {}
            _ => return Err(format!("no valid {LR_KEY} state for the adaptive schedule")),
        }
        self.params = ck.params;
        self.adam = ck.adam;
        self.obs_stats = ck.obs_stats;
        self.ret_stats = ck.ret_stats;
        self.ret_acc = ck.ret_acc;
        self.step = ck.meta.step;
        self.iteration = ck.meta.iteration;
        Ok(())
    }
}

/// Diagnostics of one update, averaged over its minibatches.
#[derive(Clone, Copy, Debug, Default)]
pub struct UpdateStats {
    pub policy_loss: f64,
    pub value_loss: f64,
    pub entropy: f64,
    pub approx_kl: f64,
    /// The analytic KL(old ‖ new) of the diagonal Gaussians, averaged over the whole batch
    /// after the last epoch (NerveNet's `gauss_KL`): what the `adaptive` schedule reads.
    /// Computed under that schedule alone (it costs two forward passes over the batch); NaN
    /// otherwise, and when every minibatch was skipped.
    pub kl_batch: f64,
    pub clip_frac: f64,
    pub explained_var: f64,
    pub grad_norm: f64,
    /// Minibatch updates skipped because the loss or a gradient was not finite.
    pub skipped: usize,
}

/// One minibatch, already normalised.
#[derive(Default)]
pub struct Minibatch<T> {
    pub obs: Vec<T>,
    pub actions: Vec<T>,
    pub old_logp: Vec<T>,
    pub adv: Vec<T>,
    pub returns: Vec<T>,
    pub rows: usize,
}

impl Minibatch<f32> {
    /// Empties the minibatch and fills its rows, observations and actions from the batch rows
    /// `idx`; the caller then extends the per-row columns.
    fn gather(&mut self, idx: &[usize], b_obs: &[f32], d: usize, b_act: &[f32], a: usize) {
        self.obs.clear();
        self.actions.clear();
        self.old_logp.clear();
        self.adv.clear();
        self.returns.clear();
        for &i in idx {
            self.obs.extend_from_slice(&b_obs[i * d..(i + 1) * d]);
            self.actions.extend_from_slice(&b_act[i * a..(i + 1) * a]);
        }
        self.rows = idx.len();
    }
}

/// Loss terms of one minibatch.
#[derive(Clone, Copy, Debug, Default)]
pub struct Losses {
    pub total: f64,
    pub pg_loss: f64,
    pub v_loss: f64,
    pub entropy: f64,
    pub approx_kl: f64,
    pub clip_frac: f64,
}

/// Generalised advantage estimates and returns for one env's sequence.
/// `next_values[t]` is the value of what follows step t (see the module docs).
pub fn gae(
    rewards: &[f64],
    values: &[f64],
    next_values: &[f64],
    terminated: &[bool],
    done: &[bool],
    gamma: f64,
    lambda: f64,
) -> (Vec<f64>, Vec<f64>) {
    let n = rewards.len();
    let mut adv = vec![0.0; n];
    let mut last = 0.0;
    for t in (0..n).rev() {
        let not_term = if terminated[t] { 0.0 } else { 1.0 };
        let not_done = if done[t] { 0.0 } else { 1.0 };
        let delta = rewards[t] + gamma * next_values[t] * not_term - values[t];
        last = delta + gamma * lambda * not_done * last;
        adv[t] = last;
    }
    let returns = adv.iter().zip(values).map(|(a, v)| a + v).collect();
    (adv, returns)
}

/// The buffers of one part of a minibatch (see [`minibatch_loss_in`]), kept across minibatches
/// so that the update allocates nothing per minibatch.
struct Part<T> {
    forward: Forward<T>,
    dmu: Vec<T>,
    dv: Vec<T>,
    dlog_std: Vec<T>,
    grad: Vec<T>,
    losses: Losses,
}

/// Scratch for [`minibatch_loss_in`]: one [`Part`] per thread.
pub struct Workspace<T> {
    parts: Vec<Part<T>>,
}

impl<T: Float> Workspace<T> {
    pub fn new(policy: &Policy, threads: usize) -> Self {
        let parts = (0..threads.max(1))
            .map(|_| Part {
                forward: policy.new_forward(),
                dmu: Vec::new(),
                dv: Vec::new(),
                dlog_std: Vec::new(),
                grad: vec![T::ZERO; policy.num_params()],
                losses: Losses::default(),
            })
            .collect();
        Workspace { parts }
    }

    /// The gradient of the last [`minibatch_loss_in`].
    pub fn grad(&mut self) -> &mut [T] {
        &mut self.parts[0].grad
    }
}

/// The PPO loss of a minibatch and its gradient with respect to θ:
/// L = mean(max(−A·ρ, −A·clip(ρ, 1 ± ε))) + c_v·½·mean((V − R)²) − c_e·H, ρ = exp(log π − log π_old).
#[cfg(test)]
pub fn minibatch_loss<T: Float>(
    policy: &Policy,
    theta: &[T],
    mb: &Minibatch<T>,
    cfg: &PpoConfig,
) -> (Losses, Vec<T>) {
    let mut ws = Workspace::new(policy, cfg.threads);
    let losses = minibatch_loss_in(policy, theta, mb, cfg, &mut ws);
    (losses, ws.grad().to_vec())
}

/// [`minibatch_loss`] into the buffers of `ws`; the gradient is `ws.grad()`.
///
/// The rows are split into `cfg.threads` fixed contiguous parts whose gradients are computed on
/// pool threads and summed in part order, so the result depends on `threads` but never on
/// timing.
pub fn minibatch_loss_in<T: Float>(
    policy: &Policy,
    theta: &[T],
    mb: &Minibatch<T>,
    cfg: &PpoConfig,
    ws: &mut Workspace<T>,
) -> Losses {
    let n = mb.rows;
    let n_parts = cfg.threads.clamp(1, n.max(1));
    if ws.parts.len() < n_parts {
        *ws = Workspace::new(policy, n_parts);
    }
    let parts = &mut ws.parts[..n_parts];
    let range = |p: usize| p * n / n_parts..(p + 1) * n / n_parts;
    if n_parts == 1 {
        partial_loss(policy, theta, mb, range(0), cfg, &mut parts[0]);
    } else {
        // rayon's pool threads persist: spawning two threads per minibatch cost 7 % of a
        // run in kernel time. Each part writes only its own buffers.
        use rayon::prelude::*;
        parts
            .par_iter_mut()
            .enumerate()
            .for_each(|(p, part)| partial_loss(policy, theta, mb, range(p), cfg, part));
    }
    let (first, rest) = parts.split_at_mut(1);
    let (losses, grad) = (&mut first[0].losses, &mut first[0].grad);
    for part in rest.iter() {
        sum_into(grad, &part.grad);
        losses.pg_loss += part.losses.pg_loss;
        losses.v_loss += part.losses.v_loss;
        losses.approx_kl += part.losses.approx_kl;
        losses.clip_frac += part.losses.clip_frac;
    }
    let log_std = policy.log_std(theta);
    let ent_c = T::from_f64(cfg.ent_coef);
    let off = policy.log_std_offset();
    for i in 0..policy.n_act {
        // −c_e·H, with ∂H/∂log σ_i = 1.
        grad[off + i] -= ent_c;
    }
    let mut losses = *losses;
    let nf = n as f64;
    losses.pg_loss /= nf;
    losses.v_loss /= nf;
    losses.approx_kl /= nf;
    losses.clip_frac /= nf;
    losses.entropy = entropy(log_std).to_f64();
    losses.total = losses.pg_loss + cfg.vf_coef * losses.v_loss - cfg.ent_coef * losses.entropy;
    losses
}

/// `a += b`, elementwise, in chunks the compiler vectorises.
fn sum_into<T: Float>(a: &mut [T], b: &[T]) {
    for (x, y) in a.chunks_mut(64).zip(b.chunks(64)) {
        for (x, y) in x.iter_mut().zip(y) {
            *x += *y;
        }
    }
}

/// Sums of the loss terms over `rows` of the minibatch, and their gradient, scaled by 1/n of
/// the whole minibatch, into `part`.
fn partial_loss<T: Float>(
    policy: &Policy,
    theta: &[T],
    mb: &Minibatch<T>,
    rows: std::ops::Range<usize>,
    cfg: &PpoConfig,
    part: &mut Part<T>,
) {
    let (a, d) = (policy.n_act, policy.obs_dim);
    let n = rows.len();
    let obs = &mb.obs[rows.start * d..rows.end * d];
    let f = &mut part.forward;
    policy.forward_into(theta, obs, n, f);
    let log_std = policy.log_std(theta);
    let inv_n = T::from_f64(1.0 / mb.rows as f64);
    let (lo, hi) = (T::from_f64(1.0 - cfg.clip), T::from_f64(1.0 + cfg.clip));
    part.dmu.clear();
    part.dmu.resize(n * a, T::ZERO);
    part.dlog_std.clear();
    part.dlog_std.resize(a, T::ZERO);
    let mut losses = Losses::default();
    for (b, row) in rows.clone().enumerate() {
        let (act, mu) = (
            &mb.actions[row * a..(row + 1) * a],
            &f.mu[b * a..(b + 1) * a],
        );
        let logp = log_prob(act, mu, log_std);
        let log_ratio = logp - mb.old_logp[row];
        let ratio = log_ratio.exp();
        let adv = mb.adv[row];
        let pg1 = -adv * ratio;
        let pg2 = -adv * ratio.max(lo).min(hi);
        let unclipped = pg1 >= pg2;
        losses.pg_loss += (if unclipped { pg1 } else { pg2 }).to_f64();
        losses.approx_kl += ((ratio - T::ONE) - log_ratio).to_f64();
        if ratio < lo || ratio > hi {
            losses.clip_frac += 1.0;
        }
        if unclipped {
            // ∂pg1/∂log π = −A·ρ.
            let w = -adv * ratio * inv_n;
            log_prob_backward(
                act,
                mu,
                log_std,
                w,
                &mut part.dmu[b * a..(b + 1) * a],
                &mut part.dlog_std,
            );
        }
    }
    let vf = T::from_f64(cfg.vf_coef);
    part.dv.clear();
    for (b, row) in rows.enumerate() {
        let diff = f.value[b] - mb.returns[row];
        losses.v_loss += 0.5 * (diff * diff).to_f64();
        part.dv.push(vf * diff * inv_n);
    }
    part.grad.fill(T::ZERO);
    policy.backward(theta, &mut part.grad, f, obs, &part.dmu, &part.dv);
    let off = policy.log_std_offset();
    for (i, g) in part.dlog_std.iter().enumerate() {
        part.grad[off + i] += *g;
    }
    part.losses = losses;
}

/// Runs steps 1–6 on `r`, collected with `state.params` under `norm`.
pub fn update(
    policy: &Policy,
    cfg: &PpoConfig,
    state: &mut LearnerState,
    r: &Rollout,
    norm: &Normaliser,
    lr: f64,
) -> UpdateStats {
    let sh = r.shape;
    let (n_envs, n_steps, d, a) = (sh.n_envs, sh.n_steps, sh.obs_dim, sh.n_act);
    let batch = n_envs * n_steps;

    // 1. Normalise with the frozen statistics the actors used.
    let b_obs = norm.apply_vec(r.obs());

    // 2. Values.
    let b_values: Vec<f64> = policy
        .values(&state.params, &b_obs, batch)
        .iter()
        .map(|v| *v as f64)
        .collect();
    let next_v: Vec<f64> = policy
        .values(&state.params, &norm.apply_vec(r.next_obs()), n_envs)
        .iter()
        .map(|v| *v as f64)
        .collect();
    let trunc_idx: Vec<usize> = (0..batch).filter(|&i| r.truncated(i)).collect();
    let trunc_obs: Vec<f32> = trunc_idx
        .iter()
        .flat_map(|&i| r.final_obs()[i * d..(i + 1) * d].iter().copied())
        .collect();
    let trunc_v = policy.values(&state.params, &norm.apply_vec(&trunc_obs), trunc_idx.len());

    // 3. Reward scaling by the frozen std of the discounted return.
    let scale = if cfg.scale_rewards {
        1.0 / (state.ret_stats.var[0] + 1e-8).sqrt()
    } else {
        1.0
    };

    // 4. GAE, per env.
    let mut b_adv = vec![0.0f64; batch];
    let mut b_returns = vec![0.0f64; batch];
    for (e, &bootstrap) in next_v.iter().enumerate() {
        let span = e * n_steps..(e + 1) * n_steps;
        let rewards: Vec<f64> = r.rewards()[span.clone()]
            .iter()
            .map(|x| *x as f64 * scale)
            .collect();
        let done: Vec<bool> = span
            .clone()
            .map(|i| r.terminated(i) || r.truncated(i))
            .collect();
        let next_values: Vec<f64> = span
            .clone()
            .map(|i| {
                if r.truncated(i) {
                    trunc_v[trunc_idx.binary_search(&i).expect("indexed")] as f64
                } else if i + 1 < span.end {
                    b_values[i + 1]
                } else {
                    bootstrap
                }
            })
            .collect();
        let (adv, ret) = gae(
            &rewards,
            &b_values[span.clone()],
            &next_values,
            &span.clone().map(|i| r.terminated(i)).collect::<Vec<bool>>(),
            &done,
            cfg.gamma,
            cfg.gae_lambda,
        );
        b_adv[span.clone()].copy_from_slice(&adv);
        b_returns[span].copy_from_slice(&ret);
    }

    // The policy before the update, for the batch KL the adaptive schedule reads.
    let adaptive = cfg.schedule() == LrSchedule::Adaptive;
    let old = adaptive.then(|| {
        let mu = batch_mean(policy, &state.params, &b_obs, batch, cfg.threads);
        (mu, policy.log_std(&state.params).to_vec())
    });

    // 5. Epochs of minibatch updates.
    let mb_len = batch.div_ceil(cfg.minibatches);
    let mut stats = UpdateStats::default();
    let mut n_updates = 0usize;
    let mut b_idx: Vec<usize> = (0..batch).collect();
    let mut ws = Workspace::new(policy, cfg.threads);
    let mut mb = Minibatch::default();
    for _epoch in 0..cfg.epochs {
        shuffle(&mut b_idx, &mut state.rng);
        for mb_idx in b_idx.chunks(mb_len) {
            mb.gather(mb_idx, &b_obs, d, r.actions(), a);
            mb.old_logp.extend(mb_idx.iter().map(|&i| r.logp()[i]));
            mb.adv.extend(mb_idx.iter().map(|&i| b_adv[i] as f32));
            if cfg.norm_adv && mb.adv.len() > 1 {
                normalise(&mut mb.adv);
            }
            mb.returns
                .extend(mb_idx.iter().map(|&i| b_returns[i] as f32));
            let losses = minibatch_loss_in(policy, &state.params, &mb, cfg, &mut ws);
            let grad = ws.grad();
            // The NaN guard: a non-finite loss or gradient never reaches θ. The f64 sum of
            // squares of finite f32 values cannot overflow, so the norm is finite exactly when
            // every gradient is.
            let norm = grad_norm(grad);
            if !losses.total.is_finite() || !norm.is_finite() {
                stats.skipped += 1;
                continue;
            }
            stats.grad_norm += norm;
            let scale = clip_scale(norm, cfg.max_grad_norm.bound());
            state
                .adam
                .step_scaled(&mut state.params, grad, scale, lr as f32);
            stats.policy_loss += losses.pg_loss;
            stats.value_loss += losses.v_loss;
            stats.entropy += losses.entropy;
            stats.approx_kl += losses.approx_kl;
            stats.clip_frac += losses.clip_frac;
            n_updates += 1;
        }
    }
    if n_updates > 0 {
        let k = n_updates as f64;
        stats.policy_loss /= k;
        stats.value_loss /= k;
        stats.entropy /= k;
        stats.approx_kl /= k;
        stats.clip_frac /= k;
        stats.grad_norm /= k;
    }
    stats.explained_var = explained_variance(&b_values, &b_returns);
    // NaN when nothing was learnt (every minibatch skipped), so the lr stays as it is.
    stats.kl_batch = match &old {
        Some((old_mu, old_log_std)) if n_updates > 0 => {
            let new_mu = batch_mean(policy, &state.params, &b_obs, batch, cfg.threads);
            let new = (new_mu.as_slice(), policy.log_std(&state.params));
            gauss_kl((old_mu, old_log_std), new, a)
        }
        _ => f64::NAN,
    };

    // 6. Fold the batch into the running statistics, in global env order.
    state
        .obs_stats
        .update_grouped(r.obs(), batch, &state.obs_groups);
    if cfg.scale_rewards {
        let mut rets = Vec::with_capacity(batch);
        for e in 0..n_envs {
            for t in 0..n_steps {
                let i = r.idx(e, t);
                state.ret_acc[e] = state.ret_acc[e] * cfg.gamma + r.rewards()[i] as f64;
                rets.push(state.ret_acc[e] as f32);
                if r.terminated(i) || r.truncated(i) {
                    state.ret_acc[e] = 0.0;
                }
            }
        }
        state.ret_stats.update(&rets, rets.len());
    }
    state.step += batch as u64;
    state.iteration += 1;
    stats
}

/// The action means of `rows` normalised observations, on `threads` pool threads. A row's
/// mean does not depend on the rows beside it (inference runs in fixed chunks), so the bits
/// are those of one `Policy::mean` over all rows.
fn batch_mean(
    policy: &Policy,
    params: &[f32],
    obs: &[f32],
    rows: usize,
    threads: usize,
) -> Vec<f32> {
    use rayon::prelude::*;
    let d = policy.obs_dim;
    let per = rows.div_ceil(threads.max(1)).max(1);
    obs.par_chunks(per * d)
        .map(|part| policy.mean(params, part, part.len() / d))
        .collect::<Vec<Vec<f32>>>()
        .concat()
}

/// The mean over rows of KL(old ‖ new) between diagonal Gaussians with state-independent
/// log-stds: Σ_i log σ'_i − log σ_i + (σ_i² + (μ_i − μ'_i)²) / (2σ'_i²) − ½, in f64.
pub fn gauss_kl(old: (&[f32], &[f32]), new: (&[f32], &[f32]), n_act: usize) -> f64 {
    let ((mu0, ls0), (mu1, ls1)) = (old, new);
    let rows = mu0.len() / n_act.max(1);
    if rows == 0 {
        return f64::NAN;
    }
    let mut sum = 0.0f64;
    for (r0, r1) in mu0.chunks(n_act).zip(mu1.chunks(n_act)) {
        for i in 0..n_act {
            let (l0, l1) = (ls0[i] as f64, ls1[i] as f64);
            let (v0, v1) = ((2.0 * l0).exp(), (2.0 * l1).exp());
            let dm = r0[i] as f64 - r1[i] as f64;
            sum += l1 - l0 + (v0 + dm * dm) / (2.0 * v1) - 0.5;
        }
    }
    sum / rows as f64
}

/// Fisher-Yates with the learner's stream.
fn shuffle(xs: &mut [usize], rng: &mut Rng) {
    for i in (1..xs.len()).rev() {
        xs.swap(i, rng.below(i + 1));
    }
}

fn normalise(xs: &mut [f32]) {
    let n = xs.len() as f64;
    let mean = xs.iter().map(|x| *x as f64).sum::<f64>() / n;
    let var = xs.iter().map(|x| (*x as f64 - mean).powi(2)).sum::<f64>() / (n - 1.0);
    let std = var.sqrt() + 1e-8;
    xs.iter_mut()
        .for_each(|x| *x = ((*x as f64 - mean) / std) as f32);
}

fn explained_variance(values: &[f64], returns: &[f64]) -> f64 {
    let n = returns.len() as f64;
    let var = |xs: &mut dyn Iterator<Item = f64>| {
        let v: Vec<f64> = xs.collect();
        let m = v.iter().sum::<f64>() / n;
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n
    };
    let var_r = var(&mut returns.iter().copied());
    if var_r == 0.0 {
        return f64::NAN;
    }
    1.0 - var(&mut returns.iter().zip(values).map(|(r, v)| r - v)) / var_r
}

#[cfg(test)]
mod tests;
