//! Embeds the git revision the crate is built from as `GANGLION_REVISION` (`<hash>` or
//! `<hash>-dirty`; `unknown` outside a git checkout), so every run can record its binary's.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    let revision = match git(&["rev-parse", "HEAD"]) {
        Some(hash) => {
            // Tracked files changed since the commit make the binary not that revision.
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            if dirty { format!("{hash}-dirty") } else { hash }
        }
        None => "unknown".into(),
    };
    println!("cargo:rustc-env=GANGLION_REVISION={revision}");
    // Rerun when a source of the binaries changes (so `-dirty` stays true), or HEAD moves or
    // the index changes (a commit, a checkout, a staged edit).
    for dir in [
        "src",
        "assets",
        "../learner/src",
        "../actor/src",
        "../vendor/rapier3d/src",
        "../Cargo.toml",
        "../Cargo.lock",
    ] {
        println!("cargo:rerun-if-changed={dir}");
    }
    for p in ["HEAD", "index"] {
        if let Some(path) = git(&["rev-parse", "--git-path", p]) {
            println!("cargo:rerun-if-changed={path}");
        }
    }
    if let Some(head) = git(&["symbolic-ref", "-q", "HEAD"])
        && let Some(path) = git(&["rev-parse", "--git-path", &head])
    {
        println!("cargo:rerun-if-changed={path}");
    }
}
