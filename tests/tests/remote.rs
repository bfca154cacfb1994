//! Remote actors over iceoryx2's Zenoh link (`train --listen`, `ganglion-actor --connect`).
//!
//! The learner and its actors run under different iceoryx2 prefixes, so shared memory cannot
//! carry anything between them and the link must; one test puts them in two network
//! namespaces joined by a veth pair.

use ganglion_tests::remote::{
    NetNs, actor, actor_with, delay_proxy, finish, reference, remote_args, stderr,
};
use ganglion_tests::{
    IoxPrefix, Lines, TRAIN, assert_ok, bin, checkpoint, free_port, same_tensors, signal,
    spawn_train, tmp, wait_iterations,
};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

#[test]
fn remote_actors_in_another_domain_learn_the_same_bits_as_in_process() {
    let want = reference("remote-ref");
    let (pl, pa) = (IoxPrefix::new("remote-l"), IoxPrefix::new("remote-a"));
    let at = format!("tcp/127.0.0.1:{}", free_port());
    // The actors start first: they wait for the learner.
    let mut actors: Vec<Child> = (0..2).map(|k| actor(&pa, &[], &at, k, &[])).collect();
    // Each says so once it listens for the learner's join announcement.
    let said: Vec<Lines> = actors.iter_mut().map(Lines::of_stderr).collect();
    for l in &said {
        l.wait_for("joining the learner", Duration::from_secs(30));
    }
    let dir = tmp("remote");
    let args = remote_args(&at);
    let learner = spawn_train(
        &pl,
        &dir,
        &args.iter().map(String::as_str).collect::<Vec<_>>(),
    );
    let out = finish(learner, "train --listen");
    for (k, a) in actors.into_iter().enumerate() {
        finish(a, &format!("remote actor {k}"));
    }
    assert!(
        same_tensors(&want, &checkpoint(&out)),
        "remote actors gave other weights than --actors 0: {}",
        stderr(&out)
    );
}

#[test]
fn a_lost_rollout_frame_is_requested_again_and_the_bits_hold() {
    let want = reference("remote-lossref");
    let (pl, pa) = (IoxPrefix::new("loss-l"), IoxPrefix::new("loss-a"));
    let at = format!("tcp/127.0.0.1:{}", free_port());
    let dir = tmp("remote-loss");
    let args = remote_args(&at);
    let mut c = pl.learner();
    c.args(TRAIN)
        .arg(&dir)
        .args(&args)
        // The learner's carrier drops the 3rd and 6th rollout frames it receives.
        .env("GANGLION_FAULT_LINK", "drop:3,6")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let learner = c.spawn().expect("learner starts");
    let actors: Vec<Child> = (0..2).map(|k| actor(&pa, &[], &at, k, &[])).collect();
    let out = finish(learner, "train --listen with dropped frames");
    for (k, a) in actors.into_iter().enumerate() {
        finish(a, &format!("remote actor {k}"));
    }
    let log = stderr(&out);
    assert!(
        log.matches("re-requested rollout").count() >= 2,
        "two lost rollouts, each asked for again: {log}"
    );
    assert!(same_tensors(&want, &checkpoint(&out)), "{log}");
}

#[test]
fn a_killed_remote_actor_is_replaced_by_one_that_joins_and_the_run_finishes() {
    let (pl, pa) = (IoxPrefix::new("rkill-l"), IoxPrefix::new("rkill-a"));
    let at = format!("tcp/127.0.0.1:{}", free_port());
    let dir = tmp("remote-kill");
    let mut args = remote_args(&at);
    args[1] = "65536".into();
    let mut learner = spawn_train(
        &pl,
        &dir,
        &args.iter().map(String::as_str).collect::<Vec<_>>(),
    );
    let lines = Lines::of_stderr(&mut learner);
    let mut actors: Vec<Child> = (0..2).map(|k| actor(&pa, &[], &at, k, &[])).collect();
    wait_iterations(&dir, 2);
    signal(actors[0].id(), libc::SIGKILL);
    let _ = actors[0].wait();
    // Its replacement starts once the learner has presumed it dead.
    lines.wait_for("presumed dead", Duration::from_secs(60));
    actors[0] = actor(&pa, &[], &at, 0, &[]);
    let out = finish(learner, "train --listen with a killed actor");
    let log = lines.text();
    assert!(
        log.contains("remote actor 0") && log.contains("presumed dead"),
        "{log}"
    );
    let s = ganglion_tests::summary(&out);
    assert_eq!(s.steps, 65536, "{log}");
    for (k, a) in actors.into_iter().enumerate() {
        finish(a, &format!("remote actor {k}"));
    }
}

/// `ganglion-learner keys --out dir --actors 2` plus `args`.
fn keys(dir: &std::path::Path, args: &[&str]) {
    let out = Command::new(bin("ganglion-learner"))
        .args(["keys", "--actors", "2", "--out"])
        .arg(dir)
        .args(args)
        .output()
        .expect("keys runs");
    assert_ok(&out, "ganglion-learner keys");
}

/// A certificate folder that trusts the run's CA (`ca`) but presents `cert` and `key`.
fn rogue_folder(
    dir: &std::path::Path,
    ca: &std::path::Path,
    cert: &std::path::Path,
    key: &std::path::Path,
) {
    std::fs::create_dir_all(dir).expect("rogue folder");
    for (from, to) in [(ca, "ca.pem"), (cert, "cert.pem"), (key, "key.pem")] {
        std::fs::copy(from, dir.join(to)).expect("rogue file");
    }
}

/// The learner in one namespace, the actors in the other, reaching it over mutual TLS through
/// a proxy that delays every byte by 1 ms each way (a 2 ms round trip on top of the veth pair).
/// Plain tcp/ on the veth address is refused first; two rogue actors, one self-signed and one
/// with another run's certificate (both trusting the run's CA), try to join throughout and are
/// refused at the handshake.
#[test]
fn learner_and_actors_in_two_network_namespaces_over_tls_learn_the_same_bits() {
    let want = reference("netns-ref");
    let ns = NetNs::new();
    let (pl, pa) = (IoxPrefix::new("netns-l"), IoxPrefix::new("netns-a"));
    let dir = tmp("remote-netns");
    let certs = dir.with_extension("keys");
    let _ = std::fs::remove_dir_all(&certs);
    let (run, other) = (certs.join("run"), certs.join("other"));
    let other_ca_key = certs.join("other-ca.key");
    keys(&run, &[]);
    keys(
        &other,
        &["--ca-key", other_ca_key.to_str().expect("utf-8 path")],
    );
    let self_signed = certs.join("rogue-self");
    rogue_folder(
        &self_signed,
        &run.join("ca.pem"),
        &other.join("ca.pem"),
        &other_ca_key,
    );
    let foreign = certs.join("rogue-other");
    let other_actor = other.join("actor-0");
    rogue_folder(
        &foreign,
        &run.join("ca.pem"),
        &other_actor.join("cert.pem"),
        &other_actor.join("key.pem"),
    );
    let in_ns0 = |extra: &[&str]| {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &ns.names[0]])
            .arg(bin("ganglion-learner"))
            .args(TRAIN)
            .arg(&dir)
            .args(extra)
            .env("GANGLION_IOX_PREFIX", &pl.0)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        c
    };
    let plain = in_ns0(
        &remote_args("tcp/10.77.0.1:7447")
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    )
    .output()
    .expect("learner runs");
    assert_eq!(
        plain.status.code(),
        Some(2),
        "plain tcp/ off loopback: {}",
        stderr(&plain)
    );
    assert!(
        stderr(&plain).contains("--insecure-network"),
        "{}",
        stderr(&plain)
    );
    let proxy = delay_proxy(Some(&ns.names[1]), "127.0.0.1:7448", "10.77.0.1:7447", 1);
    let mut args = remote_args("tls/10.77.0.1:7447");
    args.extend(["--tls".into(), run.join("learner").display().to_string()]);
    let mut learner = in_ns0(&args.iter().map(String::as_str).collect::<Vec<_>>())
        .spawn()
        .expect("learner starts");
    let lines = Lines::of_stderr(&mut learner);
    let wrap = ["ip", "netns", "exec", &ns.names[1]];
    let via = "tls/127.0.0.1:7448";
    let tls_actor = |folder: &std::path::Path, slot: usize| {
        let f = folder.display().to_string();
        actor_with(&pa, &wrap, via, slot, &["--tls", &f])
    };
    let rogues = [tls_actor(&self_signed, 0), tls_actor(&foreign, 1)];
    lines.wait_for("refused a link from", Duration::from_secs(30));
    let actors: Vec<Child> = (0..2)
        .map(|k| tls_actor(&run.join(format!("actor-{k}")), k))
        .collect();
    let out = learner.wait_with_output().expect("learner exits");
    let log = lines.text();
    assert!(
        out.status.success(),
        "train --listen tls/ in a network namespace: {log}"
    );
    for (k, a) in actors.into_iter().enumerate() {
        finish(a, &format!("remote actor {k}"));
    }
    for (what, r) in ["self-signed", "another run's"].iter().zip(rogues) {
        let out = r.wait_with_output().expect("rogue exits");
        assert!(
            !out.status.success(),
            "the actor with a {what} certificate joined: {}",
            stderr(&out)
        );
    }
    signal(proxy.id(), libc::SIGTERM);
    let carried = proxy.wait_with_output().expect("proxy exits");
    let text = String::from_utf8_lossy(&carried.stdout);
    let totals: serde_json::Value = text
        .lines()
        .last()
        .and_then(|l| serde_json::from_str(l).ok())
        .unwrap_or_else(|| panic!("the proxy printed no totals: {text}"));
    let bytes = |k: &str| totals[k].as_u64().unwrap_or(0);
    assert!(
        bytes("up") > 0 && bytes("down") > 0,
        "nothing crossed the proxy: {totals}"
    );
    eprintln!("through the 1 ms proxy over tls/: {totals}");
    assert!(same_tensors(&want, &checkpoint(&out)), "{log}");
}

/// `bench ipc --link` runs its actor's end as a child in another iceoryx2 domain, so every
/// broadcast it times went through the link.
#[test]
fn bench_ipc_link_times_broadcasts_through_the_link() {
    let p = IoxPrefix::new("bench-link");
    let out = p
        .learner()
        .args([
            "bench",
            "ipc",
            "--link",
            "--repeats",
            "5",
            "--floats",
            "1000",
            "--json",
        ])
        .output()
        .expect("bench runs");
    assert_ok(&out, "bench ipc --link");
    let j = ganglion_tests::last_json(&out);
    let median = j["weights_broadcast_us"].as_f64().unwrap_or(f64::NAN);
    assert!(median > 0.0 && median.is_finite(), "{j}");
}
