//! Collection gives the same bits however the envs are split into groups.

use ganglion_common::env::EnvKind;
use ganglion_common::norm::RunningStats;
use ganglion_common::policy::{Policy, PolicyKind, PolicySpec};
use ganglion_rollout::episode::EnvTracker;
use ganglion_rollout::{EnvGroup, Rollout, collect_all, split_groups};

#[test]
fn any_split_of_the_envs_collects_the_same_bits() {
    for kind in EnvKind::BUILT_IN {
        let env = kind.make();
        let spec = PolicySpec::of(PolicyKind::Individual, 4);
        let policy = Policy::for_env(spec, &*env).expect("policy");
        let params = policy.init_params(2);
        let norm = RunningStats::new(policy.obs_dim).normaliser(10.0, 0.0);
        let collect = |parts: usize| {
            let mut groups = split_groups(kind, 5, 6, parts);
            let a = collect_all(&mut groups, &policy, &params, &norm, 1, 40);
            let b = collect_all(&mut groups, &policy, &params, &norm, 2, 40);
            (a, b)
        };
        let (one_a, one_b) = collect(1);
        for parts in [2, 3, 6] {
            let (a, b) = collect(parts);
            for (x, y) in [(&one_a, &a), (&one_b, &b)] {
                let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
                assert_eq!(x.shape, y.shape);
                assert!(
                    bits(&x.data) == bits(&y.data),
                    "{kind}: {parts} groups: the rollouts differ"
                );
            }
            // Rollouts of the groups collected apart and placed side by side: the same bits.
            let mut groups = split_groups(kind, 5, 6, parts);
            let mut placed = Rollout::zeros(one_a.shape);
            let mut first = 0;
            for g in &mut groups {
                let part = g.collect(&policy, &params, &norm, 1, 40);
                placed.place(first, part.shape, &part.data);
                first += part.shape.n_envs;
            }
            assert!(placed.data == one_a.data, "{kind}: placed parts differ");
        }
    }
}

#[test]
fn node_type_statistics_groups_cover_each_coordinate_once() {
    for kind in EnvKind::BUILT_IN {
        let env = kind.make();
        let groups = env.layout().stat_groups();
        let mut seen: Vec<usize> = groups.concat();
        seen.sort();
        assert_eq!(seen, (0..env.layout().dim).collect::<Vec<_>>(), "{kind}");
    }
}

#[test]
fn envs_restored_from_their_cursors_continue_bit_for_bit() {
    for kind in EnvKind::BUILT_IN {
        let env = kind.make();
        let spec = PolicySpec::of(PolicyKind::Mlp, 8);
        let policy = Policy::for_env(spec, &*env).expect("policy");
        let params = policy.init_params(4);
        let norm = RunningStats::new(policy.obs_dim).normaliser(10.0, 0.0);
        // 3 envs, 3 iterations of 70 steps: pr2 episodes (100 steps) end mid-iteration.
        let mut group = split_groups(kind, 9, 3, 1).remove(0);
        let mut tracker = EnvTracker::new(3, env.action_dim());
        let mut ended = 0;
        for v in 1..=2 {
            let r = group.collect(&policy, &params, &norm, v, 70);
            ended += tracker.track(&r).len();
        }
        let original = group.collect(&policy, &params, &norm, 3, 70);
        let mut restored = EnvGroup::restore(kind, 9, 0, &tracker.cursors).expect("restore");
        let again = restored.collect(&policy, &params, &norm, 3, 70);
        assert!(
            original.data == again.data,
            "{kind}: the restored envs diverge"
        );
        if kind == EnvKind::Pr2 {
            assert!(ended > 0 && tracker.cursors.iter().all(|c| c.episode == 1));
        }
    }
}
