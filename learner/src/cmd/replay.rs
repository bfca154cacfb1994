//! `replay`: summaries, single episodes, bit-exact verification and repair of recordings.

use anyhow::Context;
use ganglion_common::env::{EnvKind, EnvSpec, RobotFile, robot_file};
use ganglion_record::{self as record, EpisodeRecord, FileScan};
use serde_json::json;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// `replay`'s command line.
#[derive(clap::Args)]
pub struct ReplayArgs {
    /// A recording (.mcap) or a folder of them (e.g. <run>/episodes).
    pub path: PathBuf,
    /// Print one JSON object on one line.
    #[arg(long)]
    pub json: bool,
    /// Also write the learning curve (return statistics per weights version) as CSV.
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// Print the N-th episode's steps (0-based, over the files in name order).
    #[arg(long)]
    pub episode: Option<usize>,
    /// With --episode: also draw the episode from above (every link's path) into this PNG.
    #[arg(long, value_name = "PNG", requires = "episode")]
    pub picture: Option<PathBuf>,
    /// Re-simulate every episode from its seed and actions and check every observation
    /// and pose bit for bit; exits non-zero on any mismatch.
    #[arg(long)]
    pub verify: bool,
    /// Write the complete episodes of a truncated or damaged FILE into a clean, indexed OUT.
    #[arg(long, value_name = "OUT")]
    pub repair: Option<PathBuf>,
}

/// The `.mcap` files under `path` (or `path` itself), sorted.
fn files(path: &Path) -> anyhow::Result<Vec<PathBuf>> {
    if !path.is_dir() {
        anyhow::ensure!(path.exists(), "{}: no such file or folder", path.display());
        return Ok(vec![path.to_path_buf()]);
    }
    let mut out = Vec::new();
    let mut stack = vec![path.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).with_context(|| format!("cannot read {}", d.display()))? {
            let p = e?.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "mcap") {
                out.push(p);
            }
        }
    }
    out.sort();
    anyhow::ensure!(!out.is_empty(), "{}: no .mcap files in it", path.display());
    Ok(out)
}

pub fn run(a: ReplayArgs) -> anyhow::Result<()> {
    if let Some(out) = &a.repair {
        anyhow::ensure!(!a.path.is_dir(), "--repair takes one file, not a folder");
        let s = record::repair(&a.path, out)?;
        let mut left_out = Vec::new();
        if s.incomplete_episodes > 0 {
            left_out.push(format!(
                "{} episode(s) in flight when the writer stopped",
                s.incomplete_episodes
            ));
        }
        left_out.extend(s.damage_report());
        println!(
            "{}: {} complete episodes written to {}{}",
            a.path.display(),
            s.episodes.len(),
            out.display(),
            if left_out.is_empty() {
                String::new()
            } else {
                format!("; left out: {}", left_out.join("; "))
            }
        );
        return Ok(());
    }
    let scans: Vec<FileScan> = files(&a.path)?
        .iter()
        .map(|f| record::scan(f))
        .collect::<Result<_, _>>()?;
    warn(&scans);
    let episodes: Vec<&EpisodeRecord> = scans.iter().flat_map(|s| &s.episodes).collect();
    if let Some(n) = a.episode {
        let e = episodes.get(n).with_context(|| {
            format!(
                "--episode {n}: the recordings hold {} episodes",
                episodes.len()
            )
        })?;
        if let Some(png) = &a.picture {
            // The link names of the file holding episode n.
            let mut before = 0;
            let scan = scans.iter().find(|s| {
                before += s.episodes.len();
                n < before
            });
            let names: Vec<String> = scan
                .and_then(|s| s.metadata.get("links"))
                .map(|l| l.split(',').map(String::from).collect())
                .unwrap_or_default();
            picture(e, &names, png)?;
        }
        return print_episode(e, a.json);
    }
    if a.verify {
        return verify(&scans, &episodes, a.json);
    }
    summary(&scans, &episodes, &a)
}

/// One warning line per truncated or damaged file: what was lost, and what was read.
fn warn(scans: &[FileScan]) {
    for s in scans.iter().filter(|s| s.truncated) {
        eprintln!(
            "warning: {} is truncated (its writer died): {} incomplete episode(s) with {} steps and {} bytes lost; read up to its last complete episode (`replay --repair OUT` writes a clean copy)",
            s.path.display(),
            s.incomplete_episodes,
            s.incomplete_steps,
            s.lost_bytes
        );
    }
    for s in scans {
        if let Some(report) = s.damage_report() {
            eprintln!(
                "warning: {}: {report}; {} episodes recovered; `replay --repair OUT` writes them to a clean file",
                s.path.display(),
                s.episodes.len()
            );
        }
    }
}

fn summary(scans: &[FileScan], episodes: &[&EpisodeRecord], a: &ReplayArgs) -> anyhow::Result<()> {
    let steps: usize = episodes.iter().map(|e| e.steps.len()).sum();
    let bytes: u64 = scans.iter().map(|s| s.bytes).sum();
    let mut by_version: BTreeMap<u64, Vec<(f64, u32)>> = BTreeMap::new();
    for e in episodes {
        by_version
            .entry(e.info.weights_version)
            .or_default()
            .push((e.info.ret, e.info.length));
    }
    let versions: Vec<serde_json::Value> = by_version
        .iter()
        .map(|(v, rs)| {
            let n = rs.len() as f64;
            let mean = rs.iter().map(|r| r.0).sum::<f64>() / n;
            let std = (rs.iter().map(|r| (r.0 - mean).powi(2)).sum::<f64>() / n).sqrt();
            let len = rs.iter().map(|r| r.1 as f64).sum::<f64>() / n;
            json!({"version": v, "episodes": rs.len(), "mean_return": mean, "std_return": std, "mean_length": len})
        })
        .collect();
    if let Some(csv) = &a.stats {
        let mut f = std::fs::File::create(csv)
            .with_context(|| format!("cannot write {}", csv.display()))?;
        writeln!(
            f,
            "weights_version,episodes,mean_return,std_return,mean_length"
        )?;
        for v in &versions {
            writeln!(
                f,
                "{},{},{},{},{}",
                v["version"], v["episodes"], v["mean_return"], v["std_return"], v["mean_length"]
            )?;
        }
    }
    let out = json!({
        "files": scans.len(),
        "episodes": episodes.len(),
        "steps": steps,
        "bytes": bytes,
        "bytes_per_step": if steps > 0 { bytes as f64 / steps as f64 } else { 0.0 },
        "incomplete_episodes": scans.iter().map(|s| s.incomplete_episodes).sum::<usize>(),
        "lost_bytes": scans.iter().map(|s| s.lost_bytes).sum::<u64>(),
        "truncated_files": scans.iter().filter(|s| s.truncated).count(),
        "damaged_files": scans.iter().filter(|s| !s.damage.is_empty()).count(),
        "episodes_lost": scans.iter().map(FileScan::episodes_lost).sum::<usize>(),
        "damage": damage_json(scans),
        "versions": versions,
    });
    if a.json {
        println!("{out}");
    } else {
        println!(
            "{} files, {} episodes, {} steps, {} bytes ({:.0} bytes/step)",
            scans.len(),
            episodes.len(),
            steps,
            bytes,
            out["bytes_per_step"].as_f64().unwrap_or(0.0)
        );
        println!(
            "{:>8} {:>9} {:>12} {:>10} {:>8}",
            "version", "episodes", "mean return", "std", "length"
        );
        for v in out["versions"].as_array().into_iter().flatten() {
            println!(
                "{:>8} {:>9} {:>12.3} {:>10.3} {:>8.1}",
                v["version"].as_u64().unwrap_or(0),
                v["episodes"].as_u64().unwrap_or(0),
                v["mean_return"].as_f64().unwrap_or(f64::NAN),
                v["std_return"].as_f64().unwrap_or(f64::NAN),
                v["mean_length"].as_f64().unwrap_or(f64::NAN)
            );
        }
    }
    Ok(())
}

/// Every damaged stretch of `scans`: file, offset, chunk and the episodes lost in it.
fn damage_json(scans: &[FileScan]) -> Vec<serde_json::Value> {
    scans
        .iter()
        .flat_map(|s| {
            s.damage.iter().map(|d| {
                json!({
                    "file": s.path.display().to_string(),
                    "offset": d.at,
                    "bytes": d.bytes,
                    "chunk": (d.chunks > 0).then_some(d.first_chunk),
                    "chunks_lost": d.chunks,
                    "chunks": s.chunks,
                    "in_summary": d.in_summary,
                    "why": d.why,
                    "episodes_lost": d.lost,
                })
            })
        })
        .collect()
}

fn print_episode(e: &EpisodeRecord, as_json: bool) -> anyhow::Result<()> {
    if as_json {
        let steps: Vec<_> = e
            .steps
            .iter()
            .map(|s| json!({"t": s.t, "reward": s.reward, "terminated": s.terminated, "truncated": s.truncated, "diverged": s.diverged, "action": s.action, "obs": s.obs}))
            .collect();
        println!("{}", json!({"episode": e.info, "steps": steps}));
        return Ok(());
    }
    let i = &e.info;
    println!(
        "{} env {} seed {} actor {} (incarnation {}) weights v{}: return {:.3}, {} steps, {:?}",
        i.env_kind,
        i.env,
        i.seed,
        i.actor,
        i.incarnation,
        i.weights_version,
        i.ret,
        i.length,
        i.outcome
    );
    for s in &e.steps {
        let act: Vec<String> = s.action.iter().map(|x| format!("{x:.3}")).collect();
        println!(
            "{:>5} reward {:>9.4} flags {}{}{} action [{}]",
            s.t,
            s.reward,
            s.terminated as u8,
            s.truncated as u8,
            s.diverged as u8,
            act.join(", ")
        );
    }
    Ok(())
}

/// The robot file of the generic tasks' recordings, from the run config in the files'
/// metadata; recordings of two different robot files must be verified one run at a time.
fn recorded_robot(scans: &[FileScan]) -> anyhow::Result<Option<&'static RobotFile>> {
    let mut robots = std::collections::BTreeSet::new();
    for s in scans {
        let Some(text) = s.metadata.get("config") else {
            continue;
        };
        let label = format!("{}: metadata 'config'", s.path.display());
        if let Some(r) = ganglion_common::run::RunFile::from_toml(text, &label)?
            .run
            .robot
        {
            robots.insert(r);
        }
    }
    anyhow::ensure!(
        robots.len() <= 1,
        "the recordings come from {} robot files: verify one run at a time",
        robots.len()
    );
    robots
        .into_iter()
        .next()
        .map(|r| robot_file::load(std::path::Path::new(&r)))
        .transpose()
        .map_err(|e| anyhow::anyhow!("{e}"))
}

/// Each file cut short (no footer: a copy that stopped, a full disk, a writer that died), with
/// what it lost.
fn truncated_json(scans: &[FileScan]) -> Vec<serde_json::Value> {
    scans
        .iter()
        .filter(|s| s.truncated)
        .map(|s| {
            json!({
                "file": s.path.display().to_string(),
                "lost_bytes": s.lost_bytes,
                "incomplete_episodes": s.incomplete_episodes,
                "incomplete_steps": s.incomplete_steps,
            })
        })
        .collect()
}

/// Re-simulates each episode from its seed and actions; every observation and pose must match
/// bit for bit, no file may be damaged and none may be cut short: as `gzip -t` and
/// `mcap doctor`, a file without its end fails.
fn verify(scans: &[FileScan], episodes: &[&EpisodeRecord], as_json: bool) -> anyhow::Result<()> {
    let mut mismatches = Vec::new();
    let mut poses = Vec::new();
    let robot = recorded_robot(scans)?;
    for (n, e) in episodes.iter().enumerate() {
        let kind: EnvKind = e.info.env_kind.parse().map_err(anyhow::Error::msg)?;
        let obs = e.info.obs.as_deref().map(str::parse).transpose();
        let spec = obs
            .and_then(|o| EnvSpec::with_robot(kind, o, robot.filter(|_| kind.is_generic())))
            .map_err(anyhow::Error::msg)?;
        let mut env = spec.make();
        env.reset(e.info.seed);
        for (s, recorded) in e.steps.iter().zip(&e.poses) {
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            env.link_poses(&mut poses);
            let same_obs = bits(env.obs()) == bits(&s.obs);
            let same_pose = poses.len() == recorded.len()
                && poses
                    .iter()
                    .zip(recorded)
                    .all(|(p, q)| bits(&p.pos) == bits(&q.pos) && bits(&p.rot) == bits(&q.rot));
            if !(same_obs && same_pose) {
                mismatches
                    .push(json!({"episode": n, "step": s.t, "obs": same_obs, "poses": same_pose}));
                break;
            }
            env.step(&s.action)
                .with_context(|| format!("episode {n} step {}: the recorded action", s.t))?;
        }
    }
    let steps: usize = episodes.iter().map(|e| e.steps.len()).sum();
    if as_json {
        println!(
            "{}",
            json!({"episodes": episodes.len(), "steps": steps, "mismatches": mismatches, "damage": damage_json(scans), "truncated_files": truncated_json(scans)})
        );
    } else {
        for m in &mismatches {
            println!(
                "mismatch: episode {} step {}: observation {} poses {}",
                m["episode"],
                m["step"],
                if m["obs"] == true {
                    "matches"
                } else {
                    "differs"
                },
                if m["poses"] == true {
                    "match"
                } else {
                    "differ"
                }
            );
        }
        println!(
            "verified {} episodes ({steps} steps): {} mismatching",
            episodes.len(),
            mismatches.len()
        );
    }
    anyhow::ensure!(
        mismatches.is_empty(),
        "{} of {} episodes do not re-simulate bit for bit",
        mismatches.len(),
        episodes.len()
    );
    if let Some(s) = scans.iter().find(|s| !s.damage.is_empty()) {
        let damaged = scans.iter().filter(|s| !s.damage.is_empty()).count();
        anyhow::bail!(
            "{}: {} (the {} episodes read verify, but {damaged} file(s) are damaged)",
            s.path.display(),
            s.damage_report().unwrap_or_default(),
            episodes.len()
        );
    }
    if let Some(s) = scans.iter().find(|s| s.truncated) {
        let cut = scans.iter().filter(|s| s.truncated).count();
        anyhow::bail!(
            "{}: cut short: it ends without its footer, {} bytes after its last complete record lost ({} incomplete episode(s)); the {} complete episodes read verify, but {cut} file(s) are truncated (`replay --repair OUT` writes a clean copy)",
            s.path.display(),
            s.lost_bytes,
            s.incomplete_episodes,
            episodes.len()
        );
    }
    Ok(())
}

/// The episode from above: each link's (x, y) path over its steps.
fn picture(e: &EpisodeRecord, names: &[String], png: &Path) -> anyhow::Result<()> {
    let links = e.poses.first().map_or(0, Vec::len);
    let series: Vec<ganglion_experiment::plot::Series> = (0..links)
        .map(|l| ganglion_experiment::plot::Series {
            label: names.get(l).cloned().unwrap_or_else(|| format!("link {l}")),
            points: e
                .poses
                .iter()
                .filter_map(|p| p.get(l))
                .map(|p| {
                    (
                        p.pos[0] as f64,
                        p.pos[1] as f64,
                        p.pos[1] as f64,
                        p.pos[1] as f64,
                    )
                })
                .collect(),
        })
        .collect();
    let title = format!(
        "{} env {} seed {}: return {:.2} over {} steps (top view)",
        e.info.env_kind, e.info.env, e.info.seed, e.info.ret, e.info.length
    );
    use ganglion_experiment::plot;
    plot::lines(
        png,
        &title,
        ("x (m)", &|x| plot::short(*x)),
        "y (m)",
        &series,
    )
}
