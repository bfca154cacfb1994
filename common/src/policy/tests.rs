//! Each policy's full loss against finite differences in f64, on both robots' graphs, and the
//! batch-split invariance of inference.

use super::*;
use crate::env::EnvKind;
use crate::nn::Float;

fn specs() -> Vec<PolicySpec> {
    let s = |kind, k, head| PolicySpec {
        kind,
        k,
        head,
        sharing: HeadSharing::PerJoint,
    };
    vec![
        s(PolicyKind::Mlp, 6, HeadKind::Linear),
        s(PolicyKind::NerveNet, 5, HeadKind::Linear),
        s(PolicyKind::Individual, 3, HeadKind::Linear),
        s(PolicyKind::Individual, 3, HeadKind::Mlp),
        PolicySpec {
            sharing: HeadSharing::PerType,
            ..s(PolicyKind::Individual, 3, HeadKind::Linear)
        },
        PolicySpec {
            sharing: HeadSharing::PerType,
            ..s(PolicyKind::Individual, 2, HeadKind::Mlp)
        },
    ]
}

fn policy_for(env: EnvKind, spec: PolicySpec) -> Policy {
    let e = env.make();
    Policy::for_env(spec, &*e).expect("valid spec")
}

/// A scalar loss touching μ, log σ and V: Σ_b wₗ·log π(a_b) + (V_b − R_b)² + c·H.
fn loss<T: Float>(pol: &Policy, p: &[T], obs: &[T], act: &[T], ret: &[T], rows: usize) -> T {
    let f = pol.forward(p, obs, rows);
    let ls = pol.log_std(p);
    let n = pol.n_act;
    let mut l = T::from_f64(0.3) * entropy(ls);
    for b in 0..rows {
        let w = T::from_f64(1.0 + b as f64 * 0.5);
        l += w * log_prob(&act[b * n..(b + 1) * n], &f.mu[b * n..(b + 1) * n], ls);
        let d = f.value[b] - ret[b];
        l += d * d;
    }
    l
}

fn loss_grad(
    pol: &Policy,
    p: &[f64],
    obs: &[f64],
    act: &[f64],
    ret: &[f64],
    rows: usize,
) -> Vec<f64> {
    let mut f = pol.forward(p, obs, rows);
    let n = pol.n_act;
    let ls = pol.log_std(p).to_vec();
    let mut dmu = vec![0.0; rows * n];
    let mut dls = vec![0.3; n];
    for b in 0..rows {
        let w = 1.0 + b as f64 * 0.5;
        log_prob_backward(
            &act[b * n..(b + 1) * n],
            &f.mu[b * n..(b + 1) * n],
            &ls,
            w,
            &mut dmu[b * n..(b + 1) * n],
            &mut dls,
        );
    }
    let dv: Vec<f64> = (0..rows).map(|b| 2.0 * (f.value[b] - ret[b])).collect();
    let mut g = vec![0.0; p.len()];
    pol.backward(p, &mut g, &mut f, obs, &dmu, &dv);
    let off = pol.log_std_offset();
    for (i, d) in dls.iter().enumerate() {
        g[off + i] += d;
    }
    g
}

#[test]
fn policy_loss_grad_matches_finite_difference_f64() {
    for env in EnvKind::BUILT_IN {
        for spec in specs() {
            let pol = policy_for(env, spec);
            let mut rng = Rng::new(17);
            // Perturbed weights and biases, so no gradient is trivially zero.
            let p: Vec<f64> = pol
                .layout
                .init::<f64>(&mut rng)
                .iter()
                .map(|x| x + 0.1 * rng.normal())
                .collect();
            let rows = 3;
            let obs: Vec<f64> = (0..rows * pol.obs_dim).map(|_| rng.normal()).collect();
            let act: Vec<f64> = (0..rows * pol.n_act).map(|_| rng.normal()).collect();
            let ret: Vec<f64> = (0..rows).map(|_| rng.normal()).collect();
            let g = loss_grad(&pol, &p, &obs, &act, &ret, rows);
            let name = format!("{env} {} k={} head={}", spec.kind, spec.k, spec.head.name());
            crate::nn::gradcheck::check_grad(
                &name,
                &mut p.clone(),
                &g,
                &mut |q| loss(&pol, q, &obs, &act, &ret, rows),
                80,
                21,
            );
            // Every component receives gradient somewhere.
            for e in pol.layout.entries() {
                let any = g[e.offset..e.offset + e.len()].iter().any(|x| *x != 0.0);
                assert!(any, "{name}: no gradient reaches {}", e.name);
            }
        }
    }
}

#[test]
fn forward_8_rows_equals_4_then_4_and_any_split() {
    for env in EnvKind::BUILT_IN {
        for spec in specs() {
            let pol = policy_for(env, spec);
            let p = pol.init_params(5);
            let mut rng = Rng::new(3);
            let rows = 11;
            let obs: Vec<f32> = (0..rows * pol.obs_dim)
                .map(|_| rng.normal() as f32)
                .collect();
            let all = pol.mean(&p, &obs, rows);
            for split in [1, 3, 4, 8] {
                let mut parts = Vec::new();
                for start in (0..rows).step_by(split) {
                    let n = split.min(rows - start);
                    parts.extend(pol.mean(
                        &p,
                        &obs[start * pol.obs_dim..(start + n) * pol.obs_dim],
                        n,
                    ));
                }
                let same = all
                    .iter()
                    .zip(&parts)
                    .all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(
                    same,
                    "{env} {}: batches of {split} differ from one batch",
                    spec.kind
                );
            }
        }
    }
}

#[test]
fn parameter_counts_add_up_and_match_nervenet_blocks() {
    for env in EnvKind::BUILT_IN {
        for spec in specs() {
            let c = policy_for(env, spec).counts();
            assert_eq!(c.total, c.policy_total + c.value);
            assert_eq!(
                c.policy_total,
                c.encoder + c.propagation + c.heads + c.log_std
            );
        }
    }
    // A per-type head is one k → 1 map shared by every joint (all joints are of one type).
    for env in [EnvKind::Pr2, EnvKind::Centipede] {
        let spec = PolicySpec {
            sharing: HeadSharing::PerType,
            ..specs()[2]
        };
        assert_eq!(policy_for(env, spec).counts().heads, spec.k + 1);
    }
    // NerveNet's blocks at k = 64 (reference/nervenet.md §4): one message MLP is 3 layers there
    // (12,480); ours is k → k → k per type (2 × 8,320); one GRU is 6·64² + 3·64 = 24,768.
    let c = policy_for(EnvKind::Centipede, PolicySpec::of(PolicyKind::NerveNet, 64)).counts();
    assert_eq!(c.propagation, 2 * 8_320 + 2 * 24_768);
    assert_eq!(c.heads, 64 * 64 + 64 + 64 * 64 + 64 + 64 + 1);
    assert_eq!(c.log_std, 16);
    assert_eq!(c.value, 145 * 64 + 64 + 64 * 64 + 64 + 65);
}
