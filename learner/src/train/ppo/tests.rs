//! GAE against a hand-computed case, and the PPO loss gradient against finite differences.

use super::*;
use ganglion_common::env::EnvKind;
use ganglion_common::policy::{HeadKind, HeadSharing, PolicyKind, PolicySpec};
use ganglion_rollout::Section;

#[test]
fn gae_matches_hand_computation_with_termination_and_truncation() {
    // t=1 terminates (no bootstrap); t=3 is truncated, bootstrapped from V(final obs) = 2.
    let rewards = [1.0, 2.0, 3.0, 4.0];
    let values = [0.5; 4];
    let next_values = [0.5, 123.0, 0.5, 2.0];
    let terminated = [false, true, false, false];
    let done = [false, true, false, true];
    let (adv, ret) = gae(
        &rewards,
        &values,
        &next_values,
        &terminated,
        &done,
        0.9,
        0.8,
    );
    let expected = [0.95 + 0.72 * 1.5, 1.5, 2.95 + 0.72 * 5.3, 5.3];
    for t in 0..4 {
        assert!(
            (adv[t] - expected[t]).abs() < 1e-12,
            "A[{t}] = {} vs {}",
            adv[t],
            expected[t]
        );
        assert!((ret[t] - expected[t] - 0.5).abs() < 1e-12);
    }
}

#[test]
fn ppo_loss_grad_matches_finite_difference_f64() {
    let env = EnvKind::Pr2.make();
    let cfg = PpoConfig {
        ent_coef: 0.01,
        ..PpoConfig::default()
    };
    for kind in [
        PolicyKind::Mlp,
        PolicyKind::NerveNet,
        PolicyKind::Individual,
    ] {
        let spec = PolicySpec {
            kind,
            k: 4,
            head: HeadKind::Linear,
            sharing: HeadSharing::PerJoint,
        };
        let policy = Policy::for_env(spec, &*env).expect("policy");
        let mut rng = Rng::new(31);
        let theta: Vec<f64> = policy
            .layout
            .init::<f64>(&mut rng)
            .iter()
            .map(|x| x + 0.05 * rng.normal())
            .collect();
        let rows = 6;
        let obs: Vec<f64> = (0..rows * policy.obs_dim).map(|_| rng.normal()).collect();
        let actions: Vec<f64> = (0..rows * policy.n_act).map(|_| rng.normal()).collect();
        // Old log-probs put half the rows well inside the clip range and half well outside,
        // away from the kinks where the loss is not differentiable.
        let f = policy.forward(&theta, &obs, rows);
        let ls = policy.log_std(&theta).to_vec();
        let old_logp: Vec<f64> = (0..rows)
            .map(|b| {
                let lp = log_prob(&actions[b * 7..(b + 1) * 7], &f.mu[b * 7..(b + 1) * 7], &ls);
                lp + if b % 2 == 0 { 0.05 } else { -0.6 }
            })
            .collect();
        let mb = Minibatch {
            obs,
            actions,
            old_logp,
            adv: (0..rows)
                .map(|b| if b % 3 == 0 { -1.0 } else { 0.7 } * (1.0 + b as f64 * 0.1))
                .collect(),
            returns: (0..rows).map(|_| rng.normal()).collect(),
            rows,
        };
        let (losses, grad) = minibatch_loss(&policy, &theta, &mb, &cfg);
        assert!(
            losses.clip_frac > 0.0 && losses.clip_frac < 1.0,
            "both branches are exercised"
        );
        let check = |q: &[f64]| minibatch_loss(&policy, q, &mb, &cfg).0.total;
        let mut t = theta.clone();
        let h = 1e-5;
        let mut sampler = Rng::new(kind as u64 + 40);
        for _ in 0..60 {
            let i = sampler.below(t.len());
            let orig = t[i];
            t[i] = orig + h;
            let up = check(&t);
            t[i] = orig - h;
            let down = check(&t);
            t[i] = orig;
            let fd = (up - down) / (2.0 * h);
            let err = (fd - grad[i]).abs() / (fd.abs() + grad[i].abs()).max(1e-3);
            assert!(
                err < 1e-5,
                "{kind}: θ[{i}]: finite difference {fd} vs backward {}",
                grad[i]
            );
        }
    }
}

#[test]
fn nan_guard_skips_updates_and_leaves_weights_untouched() {
    let kind = EnvKind::Pr2;
    let env = kind.make();
    let spec = PolicySpec::of(PolicyKind::Individual, 4);
    let policy = Policy::for_env(spec, &*env).expect("policy");
    let cfg = PpoConfig {
        steps_per_iter: 64,
        minibatches: 4,
        epochs: 2,
        ..PpoConfig::default()
    };
    let mut state = LearnerState::new(&policy, env.layout(), &cfg, 2, 1);
    let norm = state.obs_stats.normaliser(10.0, 0.0);
    let mut group = ganglion_rollout::EnvGroup::new(kind, 1, 0, 2);
    let mut rollout = group.collect(&policy, &state.params, &norm, 1, 32);
    rollout.section_mut(Section::Rewards)[5] = f32::NAN;
    let before = state.params.clone();
    let stats = update(&policy, &cfg, &mut state, &rollout, &norm, 3e-4);
    assert!(
        stats.skipped > 0,
        "a NaN reward must make minibatches non-finite"
    );
    // Minibatches that touch the poisoned GAE span are skipped; θ stays finite either way.
    assert!(state.params.iter().all(|p| p.is_finite()));
    let poisoned_everything = stats.skipped == cfg.epochs * cfg.minibatches;
    if poisoned_everything {
        assert_eq!(state.params, before);
    }
}

#[test]
fn batch_kl_is_the_closed_form_of_two_gaussians() {
    // Identical policies are 0 apart.
    let mu = [0.3f32, -1.0, 0.5, 2.0];
    let ls = [0.1f32, -0.4];
    assert_eq!(gauss_kl((&mu, &ls), (&mu, &ls), 2), 0.0);
    // N(0, 1) against N(1, 2²): ln 2 + (1 + 1) / 8 − ½.
    let two = 2f32.ln();
    let kl = gauss_kl((&[0.0], &[0.0]), (&[1.0], &[two]), 1);
    let want = 2f64.ln() + 0.25 - 0.5;
    assert!((kl - want).abs() < 1e-7, "{kl} vs {want}");
    // Averaged over rows, summed over action dims: two rows, one at 0 apart.
    let kl2 = gauss_kl((&[0.0, 0.0], &[0.0]), (&[1.0, 0.0], &[0.0]), 1);
    assert!((kl2 - 0.25).abs() < 1e-12, "{kl2}");
    // Not symmetric: KL(old ‖ new) is the direction NerveNet measures.
    let back = gauss_kl((&[1.0], &[two]), (&[0.0], &[0.0]), 1);
    assert!((back - (-(2f64.ln()) + 2.5 - 0.5)).abs() < 1e-6, "{back}");
}

#[test]
fn an_update_that_learnt_nothing_leaves_the_adaptive_lr_alone() {
    use ganglion_common::run::ppo::{LrSchedule, adapt_lr};
    let kind = EnvKind::Pr2;
    let env = kind.make();
    let spec = PolicySpec::of(PolicyKind::Mlp, 4);
    let policy = Policy::for_env(spec, &*env).expect("policy");
    let adaptive = PpoConfig {
        steps_per_iter: 64,
        minibatches: 4,
        epochs: 2,
        lr_schedule: Some(LrSchedule::Adaptive),
        ..PpoConfig::default()
    };
    for (cfg, poisoned, kl_is_nan) in [
        (adaptive.clone(), false, false),
        (adaptive.clone(), true, true),
        // The other schedules do not pay for the batch KL.
        (
            PpoConfig {
                lr_schedule: Some(LrSchedule::Linear),
                ..adaptive.clone()
            },
            false,
            true,
        ),
    ] {
        let mut state = LearnerState::new(&policy, env.layout(), &cfg, 2, 1);
        let norm = state.obs_stats.normaliser(10.0, 0.0);
        let mut group = ganglion_rollout::EnvGroup::new(kind, 1, 0, 2);
        let mut rollout = group.collect(&policy, &state.params, &norm, 1, 32);
        if poisoned {
            rollout.section_mut(Section::Rewards).fill(f32::NAN);
        }
        let stats = update(&policy, &cfg, &mut state, &rollout, &norm, 3e-4);
        assert_eq!(stats.kl_batch.is_nan(), kl_is_nan, "{stats:?}");
        if poisoned {
            assert_eq!(stats.skipped, cfg.epochs * cfg.minibatches);
            assert_eq!(adapt_lr(3e-4, stats.kl_batch, cfg.target_kl), 3e-4);
        } else if !kl_is_nan {
            assert!(stats.kl_batch > 0.0, "{stats:?}");
        }
    }
}
