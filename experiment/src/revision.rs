//! The sweep's pinned binaries and their git revision: a sweep continued with binaries of
//! another revision refuses to mix them unless `--allow-revision`, and says how to build the
//! recorded one.

use anyhow::Context;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The learner and actor binaries a sweep runs, copied into `<out>/bin/`.
pub struct Pinned {
    pub learner: PathBuf,
    pub actor: PathBuf,
    /// Their revision, as the pinned learner's `--version` reports it.
    pub revision: String,
}

/// The binaries to continue the sweep in `out` with, whose finished runs and record name the
/// revisions `recorded` (with their run counts). The pinned `out/bin/` ones are kept when they
/// are of the recorded revision, so a rebuild never swaps them mid-sweep; otherwise the running
/// learner and its actor are pinned when they are. Binaries of another revision are refused
/// unless `allow`, with the commands that build the recorded one; with `allow` the running
/// ones are pinned. `command` is the sweep command as typed.
pub fn pin(
    out: &Path,
    recorded: &[(String, usize)],
    allow: bool,
    command: &[String],
) -> anyhow::Result<Pinned> {
    let bin = out.join("bin");
    let (learner, actor) = (bin.join("ganglion-learner"), bin.join("ganglion-actor"));
    let pinned = if learner.exists() && actor.exists() {
        Some(binary_revision(&learner)?)
    } else {
        None
    };
    let running = ganglion_common::REVISION;
    let keep = match &pinned {
        Some(r) if mismatched(recorded, r).is_empty() => true,
        _ if mismatched(recorded, running).is_empty() => false,
        _ if allow => {
            eprintln!(
                "--allow-revision: continuing {} with binaries of revision {running}",
                out.display()
            );
            false
        }
        _ => {
            let rev = pinned.as_deref().unwrap_or(running);
            return Err(refusal(out, &mismatched(recorded, rev), rev, command));
        }
    };
    if !keep {
        std::fs::create_dir_all(&bin)
            .with_context(|| format!("cannot create {}", bin.display()))?;
        let exe = std::env::current_exe()?;
        let actor_src = ganglion_common::bins::actor_bin().map_err(anyhow::Error::msg)?;
        for (src, dst) in [(&exe, &learner), (&actor_src, &actor)] {
            ganglion_common::run::copy_atomic(src, dst)?;
        }
    }
    let revision = binary_revision(&learner)?;
    Ok(Pinned {
        learner,
        actor,
        revision,
    })
}

/// The recorded revisions that are not `rev`.
fn mismatched<'a>(recorded: &'a [(String, usize)], rev: &str) -> Vec<&'a (String, usize)> {
    recorded.iter().filter(|(r, _)| r != rev).collect()
}

/// The revision a learner binary was built from, from its `--version` line
/// (`ganglion-learner 0.1.0 (revision <hash>)`); `unknown` for binaries that do not say.
pub fn binary_revision(learner: &Path) -> anyhow::Result<String> {
    let out = Command::new(learner)
        .arg("--version")
        .output()
        .with_context(|| format!("cannot run {} --version", learner.display()))?;
    anyhow::ensure!(
        out.status.success(),
        "{} --version failed ({})",
        learner.display(),
        out.status
    );
    Ok(parse_version(&String::from_utf8_lossy(&out.stdout)))
}

fn parse_version(line: &str) -> String {
    line.split_once("(revision ")
        .and_then(|(_, rest)| rest.split_once(')'))
        .map(|(rev, _)| rev.trim().to_string())
        .filter(|r| !r.is_empty())
        .unwrap_or_else(|| "unknown".into())
}

/// The refusal of binaries of revision `rev` for a sweep holding runs of `others`, after
/// printing the commands that build and run the most common of those.
fn refusal(
    out: &Path,
    others: &[&(String, usize)],
    rev: &str,
    command: &[String],
) -> anyhow::Error {
    let list: Vec<String> = others
        .iter()
        .map(|(r, n)| format!("{r} ({n} runs)"))
        .collect();
    if let Some((most, _)) = others.iter().max_by_key(|(_, n)| *n) {
        eprintln!("{}", worktree_command(most, command));
    }
    anyhow::anyhow!(
        "{} holds runs of revision {}, and the binaries to run are revision {rev}; build the recorded revision as above, or pass --allow-revision to mix them",
        out.display(),
        list.join(", "),
    )
}

/// How to continue with the binaries of `rev`: a `git worktree` of it, built, whose learner
/// runs the same sweep command from this checkout.
pub fn worktree_command(rev: &str, command: &[String]) -> String {
    let clean = rev.trim_end_matches("-dirty");
    let short: String = clean.chars().take(12).collect();
    let tree = format!("../ganglion-{short}");
    let args: Vec<&str> = command
        .iter()
        .skip(1)
        .map(String::as_str)
        .filter(|a| *a != "--allow-revision")
        .collect();
    let mut s = String::new();
    if clean != rev {
        s.push_str(&format!(
            "note: {rev} was built with uncommitted changes, which a worktree of {clean} does not have\n"
        ));
    }
    if clean == "unknown" {
        s.push_str("note: the recorded binaries did not report their revision; only --allow-revision continues this sweep\n");
        return s;
    }
    s.push_str(&format!(
        "to continue with the recorded binaries, from this checkout:\n  git worktree add {tree} {clean}\n  (cd {tree} && cargo build --release --workspace)\n  {tree}/target/release/ganglion-learner {}",
        args.join(" "),
    ));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_version_line_names_the_revision() {
        assert_eq!(
            parse_version("ganglion-learner 0.1.0 (revision 0a1b2c-dirty)\n"),
            "0a1b2c-dirty"
        );
        // Binaries from before the revision was in --version.
        assert_eq!(parse_version("ganglion-learner 0.1.0\n"), "unknown");
    }

    #[test]
    fn another_revision_is_refused_with_the_worktree_command() {
        let cmd: Vec<String> = [
            "ganglion-learner",
            "experiment",
            "--preset",
            "mini",
            "--allow-revision",
        ]
        .map(String::from)
        .to_vec();
        let recorded = [("abc".to_string(), 3), ("def".to_string(), 1)];
        assert!(mismatched(&recorded[..1], "abc").is_empty());
        let others = mismatched(&recorded, "abc");
        let err = refusal(Path::new("s"), &others, "abc", &cmd);
        assert!(err.to_string().contains("def (1 runs)"), "{err}");
        let how = worktree_command("def", &cmd);
        assert!(
            how.contains("git worktree add ../ganglion-def def"),
            "{how}"
        );
        assert!(
            how.ends_with("ganglion-def/target/release/ganglion-learner experiment --preset mini"),
            "{how}"
        );
        assert!(worktree_command("def-dirty", &cmd).contains("uncommitted changes"));
    }
}
