//! The sweep command end to end: a miniature preset, its report, and resuming after a kill.

use ganglion_tests::{IoxPrefix, assert_ok, signal, tmp};
use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant, SystemTime};

fn finished(out: &Path) -> Vec<(String, SystemTime)> {
    let mut v: Vec<(String, SystemTime)> = std::fs::read_dir(out.join("runs"))
        .map(|d| {
            d.filter_map(|e| e.ok())
                .filter_map(|e| {
                    let m = std::fs::metadata(e.path().join("result.json")).ok()?;
                    Some((
                        e.file_name().to_string_lossy().into_owned(),
                        m.modified().ok()?,
                    ))
                })
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// Every run finished in `before` is still there with the same `result.json` time.
fn not_rerun(before: &[(String, SystemTime)], after: &[(String, SystemTime)]) {
    for (name, t) in before {
        let now = after.iter().find(|(n, _)| n == name).expect("still there");
        assert_eq!(&now.1, t, "{name} was run again");
    }
}

#[test]
fn a_killed_mini_sweep_resumes_without_repeating_finished_runs_and_reports() {
    let p = IoxPrefix::new("sweep");
    let out = tmp("sweep");
    let sweep = |p: &IoxPrefix| {
        let mut c = p.learner();
        c.args(["experiment", "--preset", "mini", "--out"])
            .arg(&out);
        c
    };
    let mut child = sweep(&p)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("starts");
    let t0 = Instant::now();
    while finished(&out).len() < 2 {
        assert!(t0.elapsed() < Duration::from_secs(120), "no run finished");
        std::thread::sleep(Duration::from_millis(50));
    }
    signal(child.id(), libc::SIGKILL);
    let _ = child.wait();
    let before = finished(&out);
    assert!(before.len() < 8, "the sweep finished before it was killed");
    let again = sweep(&p).output().expect("starts");
    assert_ok(&again, "the resumed sweep");
    let after = finished(&out);
    assert_eq!(after.len(), 8, "2 dims × 4 policies: {after:?}");
    not_rerun(&before, &after);
    assert!(out.join("bin/ganglion-learner").exists() && out.join("bin/ganglion-actor").exists());
    let report = std::fs::read_to_string(out.join("report.md")).expect("report.md");
    for section in [
        "## Feature reduction",
        "## The paper's table",
        "## The paper's claims",
        "git revision",
        "machine",
    ] {
        assert!(
            report.contains(section),
            "report lacks {section}:\n{report}"
        );
    }
    for csv in ["results.csv", "curves.csv"] {
        let text = std::fs::read_to_string(out.join(csv)).expect(csv);
        assert!(text.lines().count() > 1, "{csv} is empty");
    }
    for png in [
        "curves-mlp.png",
        "curves-nervenet.png",
        "curves-individual.png",
        "curves-individual-mlp-head.png",
        "heads.png",
    ] {
        let bytes = std::fs::read(out.join(png)).expect(png);
        assert!(
            bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.len() > 10_000,
            "{png} is not a real PNG"
        );
        assert!(report.contains(png), "report.md does not show {png}");
    }
    // Another command in the same folder adds runs (here one variant at a third k) and keeps
    // the finished ones; a different step count is refused.
    let more = sweep(&p)
        .args(["--dims", "8", "--variants", "individual"])
        .output()
        .expect("starts");
    assert_ok(&more, "the extended sweep");
    let extended = finished(&out);
    assert_eq!(extended.len(), 9, "{extended:?}");
    not_rerun(&after, &extended);
    assert!(extended.iter().any(|(n, _)| n == "individual-k8-s1"));
    let report = std::fs::read_to_string(out.join("report.md")).expect("report.md");
    assert!(report.contains("--variants individual"), "{report}");
    assert!(report.contains("runs: all 9 finished"), "{report}");
    let refused = sweep(&p)
        .args(["--steps", "2048"])
        .output()
        .expect("starts");
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("holds another sweep"));
    // `report` rebuilds the same report from the folder.
    std::fs::remove_file(out.join("report.md")).expect("rm");
    let r = p
        .learner()
        .arg("report")
        .arg(&out)
        .output()
        .expect("starts");
    assert_ok(&r, "report");
    assert_eq!(
        std::fs::read_to_string(out.join("report.md")).expect("rebuilt"),
        report
    );
}
