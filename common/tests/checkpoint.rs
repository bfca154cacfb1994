//! Checkpoint round trip, and the errors of corrupt, truncated and mismatched files.

use ganglion_common::checkpoint::{self, Checkpoint, CheckpointError, Meta};
use ganglion_common::env::EnvKind;
use ganglion_common::nn::Adam;
use ganglion_common::norm::RunningStats;
use ganglion_common::policy::{HeadKind, HeadSharing, Policy, PolicyKind, PolicySpec};
use std::collections::BTreeMap;
use std::path::PathBuf;

fn policy(kind: PolicyKind, k: usize) -> Policy {
    let env = EnvKind::Pr2.make();
    Policy::new(
        PolicySpec {
            kind,
            k,
            head: HeadKind::Linear,
            sharing: HeadSharing::PerJoint,
        },
        env.graph(),
        env.layout(),
        env.action_dim(),
    )
    .expect("policy")
}

fn sample(p: &Policy) -> Checkpoint {
    let params = p.init_params(3);
    let mut adam = Adam::new(params.len(), 1e-5);
    adam.step(&mut params.clone(), &vec![0.1; params.len()], 1e-3);
    let mut obs_stats = RunningStats::new(p.obs_dim);
    obs_stats.update(&vec![0.5; p.obs_dim * 2], 2);
    Checkpoint {
        meta: Meta {
            env: "pr2".into(),
            policy: p.spec.kind.name().into(),
            k: p.spec.k,
            head: "linear".into(),
            step: 4096,
            iteration: 2,
            version: "test".into(),
            config: "[run]\n".into(),
        },
        params,
        obs_stats,
        ret_stats: RunningStats::new(1),
        ret_acc: vec![0.25, -1.0],
        adam,
        u64s: BTreeMap::from([
            ("rng.learner".to_string(), vec![1, 2, 3, 4]),
            ("envs.episode".to_string(), vec![7, 0]),
        ]),
        f32s: BTreeMap::from([("envs.actions".to_string(), vec![0.5, -1.5, 2.0])]),
    }
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ganglion-ckpt-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp dir");
    dir.join("ckpt.safetensors")
}

#[test]
fn checkpoint_round_trip_restores_everything() {
    let p = policy(PolicyKind::Individual, 4);
    let ck = sample(&p);
    let path = tmp("roundtrip");
    checkpoint::save(&path, &ck, &p.layout).expect("save");
    let back = checkpoint::load(&path, &p.layout, p.obs_dim).expect("load");
    assert_eq!(back, ck);
    assert_eq!(checkpoint::read_meta(&path).expect("meta"), ck.meta);
    assert!(
        !path.with_extension("safetensors.tmp").exists(),
        "temporary file left behind"
    );
}

#[test]
fn flipped_bit_in_tensor_data_is_a_checksum_error() {
    let p = policy(PolicyKind::Mlp, 8);
    let path = tmp("flip");
    checkpoint::save(&path, &sample(&p), &p.layout).expect("save");
    let mut bytes = std::fs::read(&path).expect("read");
    let last = bytes.len() - 3;
    bytes[last] ^= 0x10;
    std::fs::write(&path, &bytes).expect("write");
    let err = checkpoint::load(&path, &p.layout, p.obs_dim).expect_err("corrupt");
    assert!(matches!(err, CheckpointError::Checksum { .. }), "{err}");
    assert!(err.to_string().contains("checksum mismatch"), "{err}");
}

#[test]
fn truncated_and_foreign_files_are_format_errors() {
    let p = policy(PolicyKind::Mlp, 8);
    let path = tmp("trunc");
    checkpoint::save(&path, &sample(&p), &p.layout).expect("save");
    let bytes = std::fs::read(&path).expect("read");
    std::fs::write(&path, &bytes[..bytes.len() / 2]).expect("write");
    let err = checkpoint::load(&path, &p.layout, p.obs_dim).expect_err("truncated");
    assert!(matches!(err, CheckpointError::Format { .. }), "{err}");
    std::fs::write(&path, b"not a checkpoint").expect("write");
    let err = checkpoint::load(&path, &p.layout, p.obs_dim).expect_err("foreign");
    assert!(
        err.to_string().contains("not a valid safetensors file"),
        "{err}"
    );
    let missing = checkpoint::load(
        &PathBuf::from("/nonexistent/x.safetensors"),
        &p.layout,
        p.obs_dim,
    )
    .expect_err("missing");
    assert!(
        missing
            .to_string()
            .starts_with("/nonexistent/x.safetensors:"),
        "{missing}"
    );
}

#[test]
fn mismatched_policy_is_a_clear_error() {
    let p = policy(PolicyKind::Individual, 4);
    let path = tmp("mismatch");
    checkpoint::save(&path, &sample(&p), &p.layout).expect("save");
    let other = policy(PolicyKind::Individual, 8);
    let err = checkpoint::load(&path, &other.layout, other.obs_dim).expect_err("k differs");
    assert!(matches!(err, CheckpointError::Shape { .. }), "{err}");
    let mlp = policy(PolicyKind::Mlp, 4);
    let err = checkpoint::load(&path, &mlp.layout, mlp.obs_dim).expect_err("kind differs");
    assert!(
        matches!(
            err,
            CheckpointError::MissingTensor { .. } | CheckpointError::Shape { .. }
        ),
        "{err}"
    );
    assert!(!err.to_string().contains('\n'));
}
