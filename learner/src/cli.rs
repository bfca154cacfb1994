//! The flags several subcommands share, declared once: which task ([`EnvArgs`]), which policy
//! ([`PolicyArgs`]), and numbers parsed inside their ranges ([`ranged`]).

use ganglion_common::env::{EnvKind, EnvSpec, ObsSet};
use ganglion_common::knob::{Range, Shown};
use ganglion_common::policy::{HeadKind, HeadSharing, PolicyKind, PolicySpec};
use std::path::PathBuf;
use std::str::FromStr;

/// The task: `--env` (or `--task`), `--robot` and `--obs`, for `train`, `describe` and
/// `rollout`.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct EnvArgs {
    /// The task: pr2, centipede, or on a robot file locomotion or reach (`--task` is the same
    /// flag) [default: pr2; with --robot, locomotion].
    #[arg(long, alias = "task", value_parser = parse_name::<EnvKind>)]
    pub env: Option<EnvKind>,
    /// An MJCF robot file for the generic tasks (the task defaults to locomotion).
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// What the nodes observe: pr2 jacobian (default), broadcast or nervenet; centipede
    /// nervenet. `describe --env E --obs O` shows each set's fields.
    #[arg(long, value_parser = parse_name::<ObsSet>)]
    pub obs: Option<ObsSet>,
}

impl EnvArgs {
    /// The task these flags name: `--env` when given, else locomotion on a `--robot` file,
    /// else pr2.
    pub fn kind(&self) -> EnvKind {
        match (self.env, &self.robot) {
            (Some(kind), _) => kind,
            (None, Some(_)) => EnvKind::Locomotion,
            (None, None) => EnvKind::Pr2,
        }
    }

    /// The task with its observation set and robot file, checked.
    pub fn spec(&self) -> anyhow::Result<EnvSpec> {
        EnvSpec::build(Some(self.kind()), self.obs, self.robot.as_deref())
            .map_err(|e| anyhow::anyhow!("--env/--obs/--robot: {e}"))
    }
}

/// The policy architecture: `--policy`, `--feature-dim`, `--head` and `--head-sharing`, for
/// `train` and `describe`. A flag left out is `None`, so `train` can tell a typed flag from a
/// run config's value; [`PolicyArgs::spec`] fills in the defaults.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct PolicyArgs {
    /// Policy: individual (the paper's method), nervenet or mlp [default: individual; describe
    /// counts parameters only when it is given].
    #[arg(long, value_parser = parse_name::<PolicyKind>)]
    pub policy: Option<PolicyKind>,
    /// Feature dimension k [default: 4].
    #[arg(long, value_parser = ranged("--feature-dim", ganglion_common::knob::run::FEATURE_DIM))]
    pub feature_dim: Option<usize>,
    /// Per-joint head of `individual`: linear (A_u, the default) or mlp.
    #[arg(long, value_parser = parse_name::<HeadKind>)]
    pub head: Option<HeadKind>,
    /// Heads of `individual`: per-joint (the paper's A_u, the default) or per-type (one per
    /// node type, shared by its joints, so the policy can run on other robots with
    /// `eval --robot`).
    #[arg(long, value_parser = parse_name::<HeadSharing>)]
    pub head_sharing: Option<HeadSharing>,
}

impl PolicyArgs {
    /// `train`'s default feature dimension, the paper's k = 4 on pr2.
    pub const DEFAULT_K: usize = 4;

    /// The architecture these flags name, each left-out flag at its default.
    pub fn spec(&self) -> PolicySpec {
        PolicySpec {
            kind: self.policy.unwrap_or(PolicyKind::Individual),
            k: self.feature_dim.unwrap_or(Self::DEFAULT_K),
            head: self.head.unwrap_or_default(),
            sharing: self.head_sharing.unwrap_or_default(),
        }
    }
}

/// clap's parser for a name that `T` spells (the string enums' `FromStr`).
pub fn parse_name<T: FromStr<Err = String>>(s: &str) -> Result<T, String> {
    s.parse()
}

/// clap's parser for the number of flag `flag` inside `range`: a value outside it (or NaN) is
/// refused as a config knob is, `--flag 0 is out of range [1, 1024]`.
pub fn ranged<T>(
    flag: &'static str,
    range: Range<T>,
) -> impl Fn(&str) -> Result<T, String> + Clone + Send + Sync
where
    T: Shown + FromStr + Send + Sync + 'static,
    T::Err: std::fmt::Display,
{
    move |s: &str| {
        let v: T = s.trim().parse().map_err(|e| format!("{flag} {s:?}: {e}"))?;
        range.check(flag, v).map(|()| v).map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ganglion_common::knob::cmd;

    #[test]
    fn a_number_outside_its_range_or_not_a_number_is_refused() {
        let seconds = ranged("--seconds", cmd::SECONDS);
        assert_eq!(seconds("1.5"), Ok(1.5));
        assert_eq!(seconds("0"), Ok(0.0));
        for bad in ["nan", "inf", "-1", "1e9", "soon"] {
            let e = seconds(bad).expect_err(bad);
            assert!(e.starts_with("--seconds "), "{e}");
        }
        let episodes = ranged("--episodes", cmd::EPISODES);
        assert_eq!(
            episodes("0"),
            Err("--episodes 0 is out of range [1, 1000000]".to_string())
        );
        assert!(episodes("-3").is_err());
    }

    #[test]
    fn the_task_defaults_to_pr2_and_to_locomotion_on_a_robot_file() {
        let mut a = EnvArgs::default();
        assert_eq!(a.kind(), EnvKind::Pr2);
        a.robot = Some("r.xml".into());
        assert_eq!(a.kind(), EnvKind::Locomotion);
        a.env = Some(EnvKind::Reach);
        assert_eq!(a.kind(), EnvKind::Reach);
    }

    #[test]
    fn left_out_policy_flags_take_the_papers_defaults() {
        let s = PolicyArgs::default().spec();
        assert_eq!(
            (s.kind, s.k, s.head, s.sharing),
            (
                PolicyKind::Individual,
                4,
                HeadKind::Linear,
                HeadSharing::PerJoint
            )
        );
    }
}
