//! The sweep command end to end: a miniature preset, its report, resuming after a kill, and
//! continuing a sweep from what a clone of its committed folder holds.

use ganglion_tests::{IoxPrefix, assert_ok, metrics, signal, tmp};
use std::path::Path;
use std::process::{Command, Stdio};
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
    assert!(before.len() < 16, "the sweep finished before it was killed");
    let again = sweep(&p).output().expect("starts");
    assert_ok(&again, "the resumed sweep");
    let after = finished(&out);
    assert_eq!(after.len(), 16, "2 dims × 4 policies × 2 seeds: {after:?}");
    not_rerun(&before, &after);
    assert!(out.join("bin/ganglion-learner").exists() && out.join("bin/ganglion-actor").exists());
    let report = std::fs::read_to_string(out.join("report.md")).expect("report.md");
    for section in [
        "## Verdict rule",
        "## Feature reduction",
        "## The paper's table",
        "## The paper's claims",
        "trained by binaries of revision",
        "machine",
        "95 % confidence interval",
        "inconclusive",
        "holds",
        "excluded as busy",
    ] {
        assert!(
            report.contains(section),
            "report lacks {section}:\n{report}"
        );
    }
    // The rule comes before any result, and every claim gets a verdict.
    assert!(report.find("## Verdict rule") < report.find("## Feature reduction"));
    for claim in ["**C1 ", "**C2 ", "**C3 ", "**C4 "] {
        assert!(report.contains(claim), "no verdict for {claim}:\n{report}");
    }
    // Two seeds give every (variant, k) an interval and both seeds' values.
    let summary = std::fs::read_to_string(out.join("summary.csv")).expect("summary.csv");
    let mut lines = summary.lines();
    let head: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |name: &str| head.iter().position(|c| *c == name).expect(name);
    for line in lines {
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(cells[col("n")], "2", "{line}");
        let (lo, hi): (f64, f64) = (
            cells[col("ci95_lo")].parse().expect("lo"),
            cells[col("ci95_hi")].parse().expect("hi"),
        );
        assert!(lo < hi, "{line}");
        assert_eq!(cells[col("seed_values")].split(' ').count(), 2, "{line}");
    }
    let results = std::fs::read_to_string(out.join("results.csv")).expect("results.csv");
    let header = results.lines().next().expect("header");
    for c in [
        "variant",
        "obs",
        "k",
        "seed",
        "steps",
        "revision",
        "others_share",
        "timed",
        "metric",
    ] {
        assert!(
            header.split(',').any(|h| h == c),
            "results.csv lacks {c}: {header}"
        );
    }
    for csv in ["results.csv", "curves.csv"] {
        let text = std::fs::read_to_string(out.join(csv)).expect(csv);
        assert!(text.lines().count() > 1, "{csv} is empty");
    }
    // Each finished run's small outputs are published; its checkpoints stay in work/.
    for file in [
        "result.json",
        "metrics.csv",
        "time.json",
        "describe.json",
        "config.toml",
    ] {
        assert!(out.join("runs/mlp-k2-s1").join(file).exists(), "{file}");
    }
    assert!(!out.join("runs/mlp-k2-s1/checkpoints").exists());
    assert!(out.join("work/mlp-k2-s1/checkpoints").exists());
    let time = std::fs::read_to_string(out.join("runs/mlp-k2-s1/time.json")).expect("time");
    assert!(time.contains("\"others_cpu_s\""), "{time}");
    for png in [
        "final-vs-k.png",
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
    assert_eq!(extended.len(), 18, "{extended:?}");
    not_rerun(&after, &extended);
    assert!(extended.iter().any(|(n, _)| n == "individual-k8-s2"));
    let report = std::fs::read_to_string(out.join("report.md")).expect("report.md");
    assert!(report.contains("--variants individual"), "{report}");
    assert!(report.contains("runs: all 18 finished"), "{report}");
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
    // `timing-exclusions.toml` takes a run's times out and says why; a name that is no
    // finished run is one clear error naming the file.
    let exclusions = out.join("timing-exclusions.toml");
    let report_with = |runs: &str| {
        let why = "why = \"a slower host\"";
        std::fs::write(
            &exclusions,
            format!("[[exclude]]\n{why}\nruns = [{runs}]\n"),
        )
        .expect("write");
        p.learner()
            .arg("report")
            .arg(&out)
            .output()
            .expect("starts")
    };
    assert_ok(&report_with("\"mlp-k2-s1\""), "report with an exclusion");
    let report = std::fs::read_to_string(out.join("report.md")).expect("report.md");
    assert!(
        report.contains("1 more listed in `timing-exclusions.toml`** (mlp-k2-s1: a slower host)"),
        "{report}"
    );
    let results = std::fs::read_to_string(out.join("results.csv")).expect("results.csv");
    let row = results
        .lines()
        .find(|l| l.starts_with("mlp-k2-s1,"))
        .expect("row");
    assert!(row.contains(",false,"), "{row}");
    let typo = report_with("\"mlp-k2-s9\"");
    assert!(!typo.status.success());
    let err = String::from_utf8_lossy(&typo.stderr);
    assert!(
        err.contains("timing-exclusions.toml: run `mlp-k2-s9`"),
        "{err}"
    );
}

fn git(dir: &Path, args: &[&str]) -> String {
    let out = Command::new("git")
        .arg("-C")
        .arg(dir)
        .args([
            "-c",
            "user.name=ganglion",
            "-c",
            "user.email=ganglion@example.org",
        ])
        .args(args)
        .output()
        .expect("git runs");
    assert_ok(&out, format!("git {args:?}"));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Replaces the revision a finished run's `result.json` records.
fn set_revision(run: &Path, revision: &str) {
    let path = run.join("result.json");
    let mut r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&path).expect("result.json")).expect("JSON");
    r["revision"] = revision.into();
    std::fs::write(&path, serde_json::to_vec_pretty(&r).expect("JSON")).expect("write");
}

#[test]
fn a_clone_of_a_committed_sweep_continues_it_and_refuses_another_revision() {
    let p = IoxPrefix::new("clone");
    let (base, repo, clone) = (tmp("sweep-base"), tmp("sweep-repo"), tmp("sweep-clone"));
    let sweep = |out: &Path, extra: &[&str]| {
        let mut c = p.learner();
        c.args([
            "experiment",
            "--preset",
            "mini",
            "--dims",
            "2",
            "--variants",
            "individual",
        ])
        .arg("--out")
        .arg(out)
        .args(extra);
        c.output().expect("starts")
    };
    let out = base.join("sweep");
    assert_ok(&sweep(&out, &[]), "the first sweep");
    // Commit the folder as it is: git must see no binary, work folder or checkpoint.
    std::fs::create_dir_all(&repo).expect("repo");
    git(&repo, &["init", "-q"]);
    let status = Command::new("cp")
        .arg("-r")
        .arg(&out)
        .arg(repo.join("sweep"))
        .status()
        .expect("cp");
    assert!(status.success());
    git(&repo, &["add", "-A"]);
    git(&repo, &["commit", "-qm", "sweep"]);
    let tracked = git(&repo, &["ls-files"]);
    assert!(
        tracked.contains("sweep/runs/individual-k2-s1/result.json"),
        "{tracked}"
    );
    for never in ["bin/", "work/", ".safetensors"] {
        assert!(!tracked.contains(never), "{never} is committed:\n{tracked}");
    }
    let status = Command::new("git")
        .args(["clone", "-q"])
        .arg(&repo)
        .arg(&clone)
        .status()
        .expect("git clone");
    assert!(status.success());
    let cloned = clone.join("sweep");
    // On the new machine seed 2 is unfinished: its work folder came without its checkpoints.
    std::fs::remove_dir_all(cloned.join("runs/individual-k2-s2")).expect("rm");
    let work = cloned.join("work/individual-k2-s2");
    std::fs::create_dir_all(&work).expect("work");
    for f in ["config.toml", "metrics.csv"] {
        std::fs::copy(out.join("work/individual-k2-s2").join(f), work.join(f)).expect("copy");
    }
    // A run trained by another revision's binaries: refused, with the commands to build it.
    let other = "0123456789abcdef0123456789abcdef01234567";
    set_revision(&cloned.join("runs/individual-k2-s1"), other);
    let record = std::fs::read(cloned.join("sweep.json")).expect("sweep.json");
    let refused = sweep(&cloned, &[]);
    assert!(!refused.status.success(), "another revision was mixed in");
    assert_eq!(
        std::fs::read(cloned.join("sweep.json")).expect("sweep.json"),
        record,
        "a refused sweep changed its record"
    );
    assert!(
        !cloned.join("bin").exists(),
        "a refused sweep pinned binaries"
    );
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(
        err.contains(&format!(
            "git worktree add ../ganglion-0123456789ab {other}"
        )),
        "{err}"
    );
    assert!(err.contains("--allow-revision"), "{err}");
    assert!(
        !cloned.join("runs/individual-k2-s2").exists(),
        "it ran anyway"
    );
    let before = std::fs::read(cloned.join("runs/individual-k2-s1/result.json")).expect("s1");
    // Allowed, the missing run starts again from scratch and repeats the original bit for bit.
    let allowed = sweep(&cloned, &["--allow-revision"]);
    assert_ok(&allowed, "the continued sweep");
    let result = |dir: &Path| -> serde_json::Value {
        let path = dir.join("runs/individual-k2-s2/result.json");
        serde_json::from_slice(&std::fs::read(path).expect("result.json")).expect("JSON")
    };
    for key in ["mean_return", "std_return", "mean_final_distance"] {
        assert_eq!(
            result(&cloned)["eval"][key],
            result(&out)["eval"][key],
            "{key}"
        );
    }
    assert_eq!(result(&cloned)["starts"], 1);
    let returns = |dir: &Path| -> Vec<f64> {
        metrics(&dir.join("runs/individual-k2-s2"))
            .iter()
            .map(|m| m.mean_return)
            .collect()
    };
    assert_eq!(
        format!("{:?}", returns(&cloned)),
        format!("{:?}", returns(&out))
    );
    assert_eq!(
        std::fs::read(cloned.join("runs/individual-k2-s1/result.json")).expect("s1"),
        before,
        "the finished run was run again"
    );
    let report = std::fs::read_to_string(cloned.join("report.md")).expect("report.md");
    assert!(report.contains("## Revisions"), "{report}");
    assert!(
        report.contains(&format!("| individual-k2-s1 | `{other}` |")),
        "{report}"
    );
    for d in [base, repo, clone] {
        let _ = std::fs::remove_dir_all(d);
    }
}

/// `results.csv` without the columns that measure time or name the binary: what two sweeps of
/// the same grid must share whatever ran them.
fn results_without_times(out: &Path) -> Vec<Vec<(String, String)>> {
    let text = std::fs::read_to_string(out.join("results.csv")).expect("results.csv");
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().expect("header").split(',').collect();
    let timing = ["wall_s", "cpu_s", "others_share", "timed", "revision"];
    let mut rows: Vec<Vec<(String, String)>> = lines
        .map(|l| {
            head.iter()
                .zip(l.split(','))
                .filter(|(h, _)| !timing.contains(h))
                .map(|(h, v)| (h.to_string(), v.to_string()))
                .collect()
        })
        .collect();
    rows.sort();
    rows
}

/// The verdict words of C1–C3 under each rule, in report order.
fn c1_to_c3(out: &Path) -> Vec<String> {
    let report = std::fs::read_to_string(out.join("report.md")).expect("report.md");
    report
        .lines()
        .filter(|l| {
            ["- **C1 ", "- **C2 ", "- **C3 "]
                .iter()
                .any(|c| l.starts_with(c))
        })
        .map(|l| l.split(". ").next().unwrap_or(l).to_string())
        .collect()
}

#[test]
fn a_planned_sweep_run_as_parallel_jobs_equals_the_one_process_sweep() {
    let p = IoxPrefix::new("plan");
    let (one, par) = (tmp("plan-one"), tmp("plan-par"));
    let whole = p
        .learner()
        .args(["experiment", "--preset", "mini", "--out"])
        .arg(&one)
        .output()
        .expect("starts");
    assert_ok(&whole, "the one-process mini sweep");
    let plan = p
        .learner()
        .args(["experiment", "--preset", "mini", "--plan", "--out"])
        .arg(&par)
        .output()
        .expect("starts");
    assert_ok(&plan, "experiment --plan");
    let lines = String::from_utf8_lossy(&plan.stdout).into_owned();
    assert_eq!(lines.lines().count(), 16, "one command per run:\n{lines}");
    assert!(lines.lines().all(|l| l.contains("--run ")), "{lines}");
    assert!(
        !par.join("runs").exists() || finished(&par).is_empty(),
        "--plan trains nothing"
    );
    // Two jobs at a time, as `xargs -P 2` runs them, in the prefix's environment.
    let mut xargs = Command::new("xargs")
        .args(["-P", "2", "-I{}", "sh", "-c", "{}"])
        .env("GANGLION_IOX_PREFIX", &p.0)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("xargs");
    use std::io::Write as _;
    xargs
        .stdin
        .take()
        .expect("stdin")
        .write_all(lines.as_bytes())
        .expect("feeds the plan");
    let jobs = xargs.wait_with_output().expect("xargs ends");
    assert_ok(&jobs, "the plan's jobs");
    assert_eq!(finished(&par).len(), 16);
    // A finished job run again leaves its run alone.
    let first = lines.lines().next().expect("a line");
    let before = finished(&par);
    let again = Command::new("sh")
        .args(["-c", first])
        .env("GANGLION_IOX_PREFIX", &p.0)
        .output()
        .expect("sh");
    assert_ok(&again, "a finished job again");
    not_rerun(&before, &finished(&par));
    let report = p
        .learner()
        .arg("report")
        .arg(&par)
        .output()
        .expect("starts");
    assert_ok(&report, "report of the planned sweep");
    assert_eq!(results_without_times(&par), results_without_times(&one));
    assert_eq!(c1_to_c3(&par), c1_to_c3(&one));
    assert_eq!(
        c1_to_c3(&one).len(),
        8,
        "C1, C2 and C3 twice, C3 by heads twice"
    );
    // A job for a run the sweep does not plan is one clear error.
    let stray = p
        .learner()
        .args(["experiment", "--run", "mlp-k99-s1", "--out"])
        .arg(&par)
        .output()
        .expect("starts");
    assert!(!stray.status.success());
    let err = String::from_utf8_lossy(&stray.stderr);
    assert!(
        err.contains("--run mlp-k99-s1: not a run of the sweep"),
        "{err}"
    );
}

#[test]
fn a_start_killed_with_its_sweep_is_counted_in_time_json() {
    let p = IoxPrefix::new("lost");
    let out = tmp("lost");
    let sweep = || {
        let mut c = p.learner();
        c.args([
            "experiment",
            "--preset",
            "mini",
            "--dims",
            "2",
            "--seeds",
            "1",
        ])
        .args(["--variants", "mlp", "--steps", "81920", "--out"])
        .arg(&out);
        c
    };
    let mut child = sweep()
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("starts");
    let work = out.join("work/mlp-k2-s1");
    let t0 = Instant::now();
    // The start is open in time.json before train writes anything.
    while !std::fs::read_to_string(work.join("time.json")).is_ok_and(|t| t.contains("\"open\"")) {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no open start in time.json"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    signal(child.id(), libc::SIGKILL);
    let _ = child.wait();
    let again = sweep().output().expect("starts");
    assert_ok(&again, "the sweep after the kill");
    let time: serde_json::Value = serde_json::from_slice(
        &std::fs::read(out.join("runs/mlp-k2-s1/time.json")).expect("time.json"),
    )
    .expect("JSON");
    assert_eq!(
        (time["starts"].as_u64(), time["lost_starts"].as_u64()),
        (Some(2), Some(1)),
        "{time}"
    );
    assert!(time.get("open").is_none(), "{time}");
    let result: serde_json::Value = serde_json::from_slice(
        &std::fs::read(out.join("runs/mlp-k2-s1/result.json")).expect("result.json"),
    )
    .expect("JSON");
    assert_eq!(result["starts"], 2, "{result}");
    assert_eq!(result["eval"]["seed"], 12345, "{result}");
}
