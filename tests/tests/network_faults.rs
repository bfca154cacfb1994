//! Network faults between a learner and its remote actors, each survived with the bits of
//! `--actors 0`: a partition, the learner killed and resumed while its actors stay up, and an
//! actor host that "reboots". The actors reach the learner through `tests/py/delay_proxy.py`
//! on loopback, which can stop forwarding for 5 s (SIGUSR1).

use ganglion_tests::remote::{actor, delay_proxy, finish, reference_for, remote_args_for};
use ganglion_tests::{
    IoxPrefix, Lines, TRAIN, checkpoint, free_port, same_tensors, signal, tmp, wait_iterations,
};
use std::process::{Child, Stdio};
use std::time::Duration;

/// Long enough (32 iterations) for a fault in the middle.
const STEPS: &str = "65536";

/// The learner of `dir` listening at `at`, with `extra` flags.
fn learner(p: &IoxPrefix, dir: &std::path::Path, at: &str, extra: &[&str]) -> Child {
    p.learner()
        .args(TRAIN)
        .arg(dir)
        .args(remote_args_for(at, STEPS))
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("learner starts")
}

/// The learner at a free loopback port and a proxy in front of it: (learner's, actors') ends.
fn ends() -> (String, String, Child) {
    let (direct, proxied) = (free_port(), free_port());
    let proxy = delay_proxy(
        None,
        &format!("127.0.0.1:{proxied}"),
        &format!("127.0.0.1:{direct}"),
        0,
    );
    (
        format!("tcp/127.0.0.1:{direct}"),
        format!("tcp/127.0.0.1:{proxied}"),
        proxy,
    )
}

#[test]
fn a_five_second_partition_is_survived_with_the_same_bits() {
    let want = reference_for("partition-ref", STEPS);
    let (pl, pa) = (IoxPrefix::new("part-l"), IoxPrefix::new("part-a"));
    let (at, via, proxy) = ends();
    let dir = tmp("partition");
    let mut l = learner(&pl, &dir, &at, &[]);
    let lines = Lines::of_stderr(&mut l);
    let actors: Vec<Child> = (0..2).map(|k| actor(&pa, &[], &via, k, &[])).collect();
    wait_iterations(&dir, 4);
    signal(proxy.id(), libc::SIGUSR1);
    lines.wait_for("presumed dead", Duration::from_secs(30));
    let out = l.wait_with_output().expect("learner exits");
    let log = lines.text();
    assert!(out.status.success(), "{log}");
    let mut rejoined = 0;
    for (k, a) in actors.into_iter().enumerate() {
        let o = finish(a, &format!("remote actor {k}"));
        rejoined += usize::from(String::from_utf8_lossy(&o.stderr).contains("rejoining"));
    }
    signal(proxy.id(), libc::SIGTERM);
    let _ = proxy.wait_with_output();
    assert!(
        rejoined > 0,
        "no actor lost and rejoined the learner: {log}"
    );
    assert!(same_tensors(&want, &checkpoint(&out)), "{log}");
}

#[test]
fn a_learner_killed_and_resumed_takes_its_remote_actors_back_with_the_same_bits() {
    let want = reference_for("lkill-ref", STEPS);
    let (pl, pa) = (IoxPrefix::new("lkill-l"), IoxPrefix::new("lkill-a"));
    let at = format!("tcp/127.0.0.1:{}", free_port());
    let dir = tmp("lkill");
    let cfg = dir.with_extension("toml");
    std::fs::write(&cfg, "checkpoint_every = 2\n").expect("config");
    let cfg = cfg.display().to_string();
    let first = learner(&pl, &dir, &at, &["--config", &cfg]);
    let actors: Vec<Child> = (0..2).map(|k| actor(&pa, &[], &at, k, &[])).collect();
    wait_iterations(&dir, 6);
    signal(first.id(), libc::SIGKILL);
    let _ = first.wait_with_output();
    let mut resumed = learner(&pl, &dir, &at, &["--resume"]);
    let lines = Lines::of_stderr(&mut resumed);
    let out = resumed.wait_with_output().expect("learner exits");
    let log = lines.text();
    assert!(out.status.success(), "the resumed learner: {log}");
    for (k, a) in actors.into_iter().enumerate() {
        let o = finish(a, &format!("remote actor {k}"));
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(err.contains("rejoining"), "actor {k} did not rejoin: {err}");
    }
    assert!(same_tensors(&want, &checkpoint(&out)), "{log}");
}

#[test]
fn an_actor_host_rebooting_is_survived_with_the_same_bits() {
    let want = reference_for("reboot-ref", STEPS);
    let (pl, pa) = (IoxPrefix::new("reboot-l"), IoxPrefix::new("reboot-a"));
    let at = format!("tcp/127.0.0.1:{}", free_port());
    let dir = tmp("reboot");
    let mut l = learner(&pl, &dir, &at, &[]);
    let lines = Lines::of_stderr(&mut l);
    let actors: Vec<Child> = (0..2).map(|k| actor(&pa, &[], &at, k, &[])).collect();
    wait_iterations(&dir, 4);
    for a in &actors {
        signal(a.id(), libc::SIGKILL);
    }
    for a in actors {
        let _ = a.wait_with_output();
    }
    // The host is back once the learner has given both of its actors up.
    lines.wait_for("remote actor 0 (incarnation", Duration::from_secs(30));
    lines.wait_for("remote actor 1 (incarnation", Duration::from_secs(30));
    let actors: Vec<Child> = (0..2).map(|k| actor(&pa, &[], &at, k, &[])).collect();
    let out = l.wait_with_output().expect("learner exits");
    let log = lines.text();
    assert!(out.status.success(), "{log}");
    for (k, a) in actors.into_iter().enumerate() {
        finish(a, &format!("remote actor {k} after the reboot"));
    }
    assert!(same_tensors(&want, &checkpoint(&out)), "{log}");
}
