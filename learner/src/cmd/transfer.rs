//! `eval --robot OTHER`: a checkpoint's policy on another robot whose nodes have the same types
//! and observation widths (NerveNet's zero-shot transfer, e.g. 4 legs to 6 and 8).
//!
//! Parameters move by name. Those shared by all nodes of a type (encoders, propagation, a
//! shared head) keep their shape on any graph; a tensor whose shape depends on the joint count
//! or the flat observation (individual's per-joint A_u, mlp's layers) cannot move, and the
//! error names it. The log-std and the value MLP are not used by the mean action, so they keep
//! the target's initial values. Observation statistics are shared per node type and position
//! (`ObsLayout::stat_groups`), so each target node takes its type's statistics.

use ganglion_common::env::{Env, ObsLayout};
use ganglion_common::norm::RunningStats;
use ganglion_common::policy::Policy;
use ganglion_common::robot::NodeType;

/// The policy, parameters and observation statistics for the target robot.
pub struct Transferred {
    pub policy: Policy,
    pub params: Vec<f32>,
    pub stats: RunningStats,
}

/// Whether a tensor is unused by the deterministic mean action.
fn unused_by_mean(name: &str) -> bool {
    name == "log_std" || name.starts_with("value.")
}

/// How to train a policy that transfers, when there is a way.
fn hint(source: &Policy) -> &'static str {
    match source.spec.kind {
        ganglion_common::policy::PolicyKind::Individual => {
            " (train individual with --head-sharing per-type to share one head per node type)"
        }
        _ => "",
    }
}

pub fn transfer(
    source: &Policy,
    params: &[f32],
    stats: &RunningStats,
    source_layout: &ObsLayout,
    target: &dyn Env,
) -> anyhow::Result<Transferred> {
    let layout = target.layout();
    for ty in [NodeType::Root, NodeType::Joint] {
        let fields = |l: &ObsLayout| {
            l.nodes
                .iter()
                .find(|n| n.ty == ty)
                .map(|n| n.fields.clone())
        };
        anyhow::ensure!(
            fields(layout) == fields(source_layout),
            "the {} nodes observe {:?} on the target robot and {:?} on the checkpoint's: the policy cannot transfer",
            ty.name(),
            fields(layout).unwrap_or_default(),
            fields(source_layout).unwrap_or_default()
        );
    }
    let policy = Policy::new(source.spec, target.graph(), layout, target.action_dim())
        .map_err(anyhow::Error::msg)?;
    let mut out: Vec<f32> = policy.layout.init(&mut ganglion_common::rng::Rng::new(0));
    for e in policy.layout.entries() {
        let from = source.layout.entries().iter().find(|s| s.name == e.name);
        match from {
            Some(s) if s.shape == e.shape => {
                out[e.offset..e.offset + e.len()]
                    .copy_from_slice(&params[s.offset..s.offset + s.len()]);
            }
            _ if unused_by_mean(&e.name) => {}
            Some(s) => anyhow::bail!(
                "{} has per-joint or whole-observation parameters: '{}' is {:?} on the target robot and {:?} in the checkpoint, so it cannot run on a robot with another joint count{}",
                source.spec.kind,
                e.name,
                e.shape,
                s.shape,
                hint(source)
            ),
            None => anyhow::bail!(
                "{} has per-joint parameters: '{}' exists only for the target robot's joints, so it cannot run on a robot with another joint count{}",
                source.spec.kind,
                e.name,
                hint(source)
            ),
        }
    }
    let mut target_stats = RunningStats::new(layout.dim);
    target_stats.count = stats.count;
    for n in &layout.nodes {
        let src = source_layout
            .nodes
            .iter()
            .find(|s| s.ty == n.ty)
            .expect("node types checked above");
        for o in 0..n.width {
            target_stats.mean[n.offset + o] = stats.mean[src.offset + o];
            target_stats.var[n.offset + o] = stats.var[src.offset + o];
        }
    }
    Ok(Transferred {
        policy,
        params: out,
        stats: target_stats,
    })
}
