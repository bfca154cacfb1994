//! The named sweeps (`--preset`), the four policy variants and the runs a sweep plans.

use anyhow::Context;
use ganglion_common::env::EnvKind;
use ganglion_common::run::ppo::LrSchedule;

/// The four policies of every k: (name, --policy, --head).
pub const VARIANTS: [(&str, &str, &str); 4] = [
    ("mlp", "mlp", "linear"),
    ("nervenet", "nervenet", "linear"),
    ("individual-mlp-head", "individual", "mlp"),
    ("individual", "individual", "linear"),
];

/// A named sweep: its task, observation set, grid, length and evaluation.
pub struct Preset {
    pub env: EnvKind,
    /// `train --obs` of every run; `None` passes no `--obs`, so runs get train's default.
    pub obs: Option<&'static str>,
    /// Indices into [`VARIANTS`].
    pub variants: Vec<usize>,
    pub dims: Vec<usize>,
    /// Seeds 1 to `seeds` of every (variant, k).
    pub seeds: usize,
    pub steps: u64,
    pub eval_episodes: usize,
    /// `train --lr-schedule` of every run; `None` passes none (train's default, linear).
    pub lr_schedule: Option<LrSchedule>,
}

/// Every preset's name, for the error of an unknown one.
const PRESETS: &str = "paper-pr2, paper-centipede, pr2-jacobian, paper-pr2-adaptive, paper-centipede-adaptive or mini";

pub fn preset(name: &str) -> anyhow::Result<Preset> {
    let all = (0..VARIANTS.len()).collect::<Vec<_>>();
    let paper = |env, obs| Preset {
        env,
        obs: Some(obs),
        variants: all.clone(),
        dims: vec![64, 16, 4, 2],
        seeds: 3,
        steps: 1_000_000,
        eval_episodes: 100,
        lr_schedule: None,
    };
    Ok(match name {
        "paper-pr2" => paper(EnvKind::Pr2, "broadcast"),
        "paper-centipede" => paper(EnvKind::Centipede, "nervenet"),
        // The ablation: what an informative observation does to the comparison.
        "pr2-jacobian" => Preset {
            variants: vec![1, 3],
            dims: vec![64, 4, 2],
            ..paper(EnvKind::Pr2, "jacobian")
        },
        // The paper's grids again under NerveNet's adaptive lr schedule (centipede at the
        // largest and smallest k, which decide its claims).
        "paper-pr2-adaptive" => Preset {
            lr_schedule: Some(LrSchedule::Adaptive),
            ..paper(EnvKind::Pr2, "broadcast")
        },
        "paper-centipede-adaptive" => Preset {
            dims: vec![64, 2],
            lr_schedule: Some(LrSchedule::Adaptive),
            ..paper(EnvKind::Centipede, "nervenet")
        },
        // A miniature for CI: two dims, two seeds, two iterations per run.
        "mini" => Preset {
            env: EnvKind::Pr2,
            obs: None,
            variants: all,
            dims: vec![4, 2],
            seeds: 2,
            steps: 4096,
            eval_episodes: 4,
            lr_schedule: None,
        },
        other => anyhow::bail!("--preset {other}: expected {PRESETS}"),
    })
}

/// The observation set a run of `env` used when its config.toml names none: the only one
/// there was before `--obs`.
pub fn default_obs(env: &str) -> &'static str {
    env.parse::<ganglion_common::env::EnvKind>()
        .map_or("jacobian", |k| k.default_obs().name())
}

/// One run of the sweep.
pub struct Run {
    pub name: String,
    pub variant: usize,
    pub k: usize,
    pub seed: u64,
}

/// The runs of a grid, seed by seed (so a sweep stopped early has whole grids of fewer seeds).
pub fn runs(dims: &[usize], seeds: usize, variants: &[usize]) -> Vec<Run> {
    let mut out = Vec::new();
    for seed in 1..=seeds as u64 {
        for &k in dims {
            for &variant in variants {
                let name = VARIANTS[variant].0;
                out.push(Run {
                    name: format!("{name}-k{k}-s{seed}"),
                    variant,
                    k,
                    seed,
                });
            }
        }
    }
    out
}

pub fn dedup_keep_order(v: &mut Vec<usize>) {
    let mut seen = std::collections::HashSet::new();
    v.retain(|x| seen.insert(*x));
}

/// Indices into `VARIANTS` of the names given to `--variants` (the preset's by default).
pub fn variant_indices(names: Option<&[String]>, preset: &[usize]) -> anyhow::Result<Vec<usize>> {
    let Some(names) = names else {
        return Ok(preset.to_vec());
    };
    anyhow::ensure!(
        !names.is_empty(),
        "--variants must name at least one variant"
    );
    names
        .iter()
        .map(|n| {
            VARIANTS
                .iter()
                .position(|(v, _, _)| v == n)
                .with_context(|| {
                    format!(
                        "--variants {n}: expected mlp, nervenet, individual-mlp-head or individual"
                    )
                })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_presets_are_the_issue_grids() {
        let names = |p: &Preset| {
            p.variants
                .iter()
                .map(|v| VARIANTS[*v].0)
                .collect::<Vec<_>>()
        };
        let pr2 = preset("paper-pr2").expect("preset");
        assert_eq!(
            (pr2.obs, pr2.dims.as_slice(), pr2.seeds, pr2.steps),
            (Some("broadcast"), &[64, 16, 4, 2][..], 3, 1_000_000)
        );
        assert_eq!(names(&pr2).len(), 4);
        let c = preset("paper-centipede").expect("preset");
        assert_eq!((c.env, c.obs), (EnvKind::Centipede, Some("nervenet")));
        let j = preset("pr2-jacobian").expect("preset");
        assert_eq!(names(&j), ["nervenet", "individual"]);
        assert_eq!(
            (j.obs, j.dims.as_slice()),
            (Some("jacobian"), &[64, 4, 2][..])
        );
        assert_eq!(runs(&j.dims, j.seeds, &j.variants).len(), 18);
        let a = preset("paper-centipede-adaptive").expect("preset");
        assert_eq!(
            (a.obs, a.dims.as_slice(), a.lr_schedule),
            (Some("nervenet"), &[64, 2][..], Some(LrSchedule::Adaptive))
        );
        assert_eq!(runs(&a.dims, a.seeds, &a.variants).len(), 24);
        let a = preset("paper-pr2-adaptive").expect("preset");
        assert_eq!(runs(&a.dims, a.seeds, &a.variants).len(), 48);
        assert!(preset("paper").is_err());
    }
}
