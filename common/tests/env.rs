//! Env contract: graph and layout sizes, determinism, bad actions refused.

use ganglion_common::env::{Env, EnvError, EnvKind};
use ganglion_common::rng::Rng;

fn random_actions(env: &dyn Env, seed: u64, n: usize) -> Vec<Vec<f32>> {
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|_| {
            (0..env.action_dim())
                .map(|i| {
                    rng.uniform(
                        env.action_low()[i] as f64 * 1.5,
                        env.action_high()[i] as f64 * 1.5,
                    ) as f32
                })
                .collect()
        })
        .collect()
}

/// Every observation bit of an episode from `seed` under `actions`.
fn trajectory(env: &mut dyn Env, seed: u64, actions: &[Vec<f32>]) -> Vec<u32> {
    env.reset(seed);
    let mut bits: Vec<u32> = env.obs().iter().map(|x| x.to_bits()).collect();
    let mut poses = Vec::new();
    for a in actions {
        let out = env.step(a).expect("valid action");
        bits.extend(env.obs().iter().map(|x| x.to_bits()));
        bits.push(out.reward.to_bits());
        env.link_poses(&mut poses);
        bits.extend(
            poses
                .iter()
                .flat_map(|p| p.pos.iter().chain(&p.rot))
                .map(|x| x.to_bits()),
        );
        if out.done() {
            break;
        }
    }
    bits
}

#[test]
fn reset_same_seed_same_bits_whatever_ran_before() {
    for kind in EnvKind::BUILT_IN {
        let mut env = kind.make();
        let actions = random_actions(env.as_ref(), 5, 60);
        let first = trajectory(env.as_mut(), 11, &actions);
        // Another episode in between must leave no trace.
        let other_actions = random_actions(env.as_ref(), 6, 60);
        let other = trajectory(env.as_mut(), 12, &other_actions);
        let again = trajectory(env.as_mut(), 11, &actions);
        let fresh = trajectory(kind.make().as_mut(), 11, &actions);
        assert_eq!(
            first, again,
            "{kind}: same seed and actions, different bits"
        );
        assert_eq!(first, fresh, "{kind}: a fresh env gives different bits");
        assert_ne!(
            first, other,
            "{kind}: different seeds gave identical episodes"
        );
    }
}

#[test]
fn graph_and_layout_sizes() {
    let pr2 = EnvKind::Pr2.make();
    let g = pr2.graph();
    assert_eq!(
        (g.num_nodes(), g.edges().len(), pr2.action_dim()),
        (8, 7, 7)
    );
    for (i, (p, c)) in g.edges().iter().enumerate() {
        assert_eq!((p.0 as usize, c.0 as usize), (i, i + 1), "pr2 is a chain");
    }
    assert_eq!(pr2.layout().dim, 6 + 7 * 9);

    let cen = EnvKind::Centipede.make();
    let g = cen.graph();
    assert_eq!(
        (g.num_nodes(), g.edges().len(), cen.action_dim()),
        (17, 16, 16)
    );
    let names: Vec<&str> = g.nodes().iter().map(|n| n.name.as_str()).collect();
    let edge = |a: &str, b: &str| {
        let ia = names.iter().position(|n| *n == a).expect("node");
        let ib = names.iter().position(|n| *n == b).expect("node");
        g.edges()
            .iter()
            .any(|(p, c)| (p.0 as usize, c.0 as usize) == (ia, ib))
    };
    // NerveNet's CentipedeSix graph (reference/robots.md §3.4).
    for (a, b) in [
        ("torso_0", "lefthip_0"),
        ("torso_0", "righthip_1"),
        ("torso_0", "body_1"),
        ("lefthip_0", "ankle_0"),
        ("righthip_5", "ankle_5"),
        ("body_1", "bodyupdown_1"),
        ("body_1", "lefthip_2"),
        ("body_1", "righthip_3"),
        ("body_1", "body_2"),
        ("body_2", "bodyupdown_2"),
        ("body_2", "lefthip_4"),
        ("body_2", "righthip_5"),
    ] {
        assert!(edge(a, b), "missing edge {a}–{b}");
    }
    assert_eq!(cen.layout().dim, 17 + 16 * 8);
    // The flat observation is the node slices concatenated.
    let mut at = 0;
    for s in &cen.layout().nodes {
        assert_eq!(s.offset, at);
        at += s.width;
    }
}

#[test]
fn bad_actions_are_refused_and_change_nothing() {
    for kind in EnvKind::BUILT_IN {
        let mut env = kind.make();
        env.reset(3);
        let n = env.action_dim();
        env.step(&vec![0.1; n]).expect("valid action");
        let (obs, t) = (env.obs().to_vec(), env.t());
        assert_eq!(
            env.step(&vec![0.0; n + 1]),
            Err(EnvError::ActionLength {
                expected: n,
                got: n + 1
            })
        );
        let mut nan = vec![0.0; n];
        nan[2] = f32::NAN;
        assert!(matches!(
            env.step(&nan),
            Err(EnvError::ActionNotFinite { index: 2, .. })
        ));
        let mut inf = vec![0.0; n];
        inf[0] = f32::INFINITY;
        assert!(matches!(
            env.step(&inf),
            Err(EnvError::ActionNotFinite { index: 0, .. })
        ));
        assert_eq!(
            env.obs(),
            &obs[..],
            "{kind}: a refused action changed the observation"
        );
        assert_eq!(env.t(), t);
        // And the next valid step is the same as if nothing had been refused.
        let mut twin = kind.make();
        twin.reset(3);
        twin.step(&vec![0.1; n]).expect("valid");
        assert_eq!(env.step(&vec![0.2; n]), twin.step(&vec![0.2; n]));
        assert_eq!(env.obs(), twin.obs());
    }
}

#[test]
fn observations_stay_finite_under_extreme_actions() {
    for kind in EnvKind::BUILT_IN {
        let mut env = kind.make();
        env.reset(0);
        let n = env.action_dim();
        for t in 0..300 {
            let a = vec![if t % 7 < 3 { 1e6 } else { -1e6 }; n];
            let out = env.step(&a).expect("huge but finite actions are clipped");
            assert!(
                env.obs().iter().all(|x| x.is_finite()),
                "{kind}: non-finite observation"
            );
            if out.done() {
                env.reset(t);
            }
        }
    }
}

#[test]
fn stepping_past_the_end_is_an_error() {
    let mut env = EnvKind::Pr2.make();
    env.reset(0);
    for _ in 0..env.max_steps() {
        env.step(&[0.0; 7]).expect("valid");
    }
    assert_eq!(env.step(&[0.0; 7]), Err(EnvError::EpisodeOver));
}

/// Each pr2 joint's reach signal is −∂(½‖target − end‖²)/∂q_u, checked by finite differences
/// of the real forward kinematics.
#[test]
fn pr2_reach_signal_is_the_descent_of_half_the_squared_distance() {
    use ganglion_common::env::{Reach, ReachConfig};
    let mut env = Reach::new(ReachConfig::default());
    let q = [0.3, -0.2, 0.5, -0.8, 0.4, -0.6, 0.2];
    let target = [0.55, -0.35, 0.15];
    env.reset_to(&q, target);
    let obs = env.obs().to_vec();
    let half_sq = |q: &[f64]| {
        let e = env.end_at(q);
        0.5 * (0..3)
            .map(|i| ((target[i] - e[i]) as f64).powi(2))
            .sum::<f64>()
    };
    let h = 1e-3;
    for u in 0..7 {
        let slice = &env.layout().nodes[u + 1];
        let descent = obs[slice.offset + 8] as f64;
        let (mut up, mut down) = (q, q);
        up[u] += h;
        down[u] -= h;
        let fd = -(half_sq(&up) - half_sq(&down)) / (2.0 * h);
        assert!(
            (descent - fd).abs() < 2e-3 * (1.0 + fd.abs()),
            "joint {u}: reach signal {descent} vs −∂(½d²)/∂q {fd}"
        );
    }
}

/// Issue 14: pr2's observation sets lay out the same numbers: every field of `nervenet` and
/// `broadcast` equals the field of the same name in `jacobian`, step by step, and each set has
/// the documented widths.
#[test]
fn pr2_observation_sets_share_their_numbers() {
    use ganglion_common::env::{EnvSpec, ObsSet};
    let make = |obs| {
        EnvSpec::new(EnvKind::Pr2, Some(obs))
            .expect("pr2 offers it")
            .make()
    };
    let mut full = make(ObsSet::Jacobian);
    let widths = [
        (ObsSet::NerveNet, 9 + 7 * 2),
        (ObsSet::Broadcast, 9 + 7 * 5),
    ];
    for (obs, dim) in widths {
        let mut env = make(obs);
        assert_eq!(env.layout().dim, dim, "{obs}");
        assert_eq!(env.obs_set(), obs);
        full.reset(21);
        env.reset(21);
        let action = [0.5f32, -0.3, 0.2, 0.1, -0.4, 0.3, 0.0];
        for _ in 0..20 {
            let (a, b) = (
                full.step(&action).expect("step"),
                env.step(&action).expect("step"),
            );
            assert_eq!(a, b, "{obs}: same dynamics and reward");
            for (s, f) in env.layout().nodes.iter().zip(&full.layout().nodes) {
                let field = |slice: &ganglion_common::env::NodeSlice, o: &[f32], name: &str| {
                    let mut at = slice.offset;
                    for (n, w) in &slice.fields {
                        if *n == name {
                            return o[at..at + w].to_vec();
                        }
                        at += w;
                    }
                    Vec::new()
                };
                for (name, _) in &s.fields {
                    let (mine, theirs) = (field(s, env.obs(), name), field(f, full.obs(), name));
                    if name == &"end_to_target" && theirs.is_empty() {
                        // jacobian's root has no end_to_target: it is target − end.
                        let e = field(f, full.obs(), "end_pos");
                        let t = field(f, full.obs(), "target_pos");
                        let want: Vec<f32> = (0..3).map(|i| t[i] - e[i]).collect();
                        assert_eq!(mine, want, "{obs} root end_to_target");
                    } else {
                        assert_eq!(mine, theirs, "{obs} node {} field {name}", s.node.0);
                    }
                }
            }
        }
    }
    assert!(EnvSpec::new(EnvKind::Centipede, Some(ObsSet::Broadcast)).is_err());
}

#[test]
fn gymnasium_set_is_flat_serves_mlp_and_graph_policies_refuse_it() {
    use ganglion_common::env::{EnvSpec, ObsSet, robot_file};
    use ganglion_common::policy::{Policy, PolicyKind, PolicySpec};
    let hopper = robot_file::shipped()
        .into_iter()
        .find(|f| f.path.ends_with("hopper.xml"))
        .expect("hopper is shipped");
    let spec = EnvSpec::with_robot(EnvKind::Locomotion, Some(ObsSet::Gymnasium), Some(hopper))
        .expect("locomotion offers gymnasium");
    let mut env = spec.make();
    env.reset(3);
    // Gymnasium's Hopper-v5: qpos[1:] (5) + qvel (6), all in the root's slice.
    assert_eq!(env.layout().dim, 11);
    assert!(env.layout().flat);
    assert_eq!(env.layout().nodes[0].width, 11);
    let (qpos, qvel) = env.mujoco_state();
    assert_eq!(
        &env.obs()[..5],
        &qpos[1..].iter().map(|&q| q as f32).collect::<Vec<_>>()[..]
    );
    assert_eq!(env.obs()[5..].len(), qvel.len());
    assert!(Policy::for_env(PolicySpec::of(PolicyKind::Mlp, 16), &*env).is_ok());
    for kind in [PolicyKind::NerveNet, PolicyKind::Individual] {
        let err = Policy::for_env(PolicySpec::of(kind, 16), &*env).expect_err("graph policy");
        assert!(err.contains("flat"), "{err}");
    }
    // A state set from MuJoCo's coordinates reads back, and a wrong length is refused.
    env.set_mujoco_state(&qpos, &qvel).expect("valid state");
    assert_eq!(env.mujoco_state().0.len(), qpos.len());
    assert!(matches!(
        env.set_mujoco_state(&qpos[1..], &qvel),
        Err(EnvError::StateLength { what: "qpos", .. })
    ));
}
