//! Helpers of the remote-actor tests: actors that join over the link, the standard remote
//! run and its in-process reference, two network namespaces, and the delay proxy.

use crate::{IoxPrefix, assert_ok, bin, checkpoint, tmp, train};
use std::process::{Child, Command, Output, Stdio};

/// Steps of the remote tests' standard run.
pub const STEPS: &str = "16384";

/// `ganglion-actor --connect at --actor-id slot` under prefix `p`, wrapped in `wrap` (e.g.
/// `ip netns exec NS`).
pub fn actor(p: &IoxPrefix, wrap: &[&str], at: &str, slot: usize, env: &[(&str, &str)]) -> Child {
    actor_env(p, wrap, at, slot, &[], env)
}

/// As [`actor`], with more arguments (`--tls DIR`).
pub fn actor_with(p: &IoxPrefix, wrap: &[&str], at: &str, slot: usize, extra: &[&str]) -> Child {
    actor_env(p, wrap, at, slot, extra, &[])
}

pub fn actor_env(
    p: &IoxPrefix,
    wrap: &[&str],
    at: &str,
    slot: usize,
    extra: &[&str],
    env: &[(&str, &str)],
) -> Child {
    let bin = bin("ganglion-actor");
    let (prog, pre) = match wrap.split_first() {
        Some((w, rest)) => (w.to_string(), rest.to_vec()),
        None => (bin.display().to_string(), Vec::new()),
    };
    let mut c = Command::new(prog);
    c.args(pre);
    if !wrap.is_empty() {
        c.arg(&bin);
    }
    c.args(["--connect", at, "--actor-id", &slot.to_string()])
        .args(extra)
        .env("GANGLION_IOX_PREFIX", &p.0)
        .envs(env.iter().copied())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("actor starts")
}

pub fn remote_args(at: &str) -> Vec<String> {
    remote_args_for(at, STEPS)
}

/// As [`remote_args`] for `steps` steps.
pub fn remote_args_for(at: &str, steps: &str) -> Vec<String> {
    [
        "--steps",
        steps,
        "--actors",
        "2",
        "--envs-per-actor",
        "4",
        "--spawn",
        "none",
        "--record",
        "none",
        "--listen",
        at,
    ]
    .map(String::from)
    .to_vec()
}

/// The in-process reference: the same 8 envs, collected in the learner.
pub fn reference(tag: &str) -> std::path::PathBuf {
    reference_for(tag, STEPS)
}

/// As [`reference`] for `steps` steps.
pub fn reference_for(tag: &str, steps: &str) -> std::path::PathBuf {
    let p = IoxPrefix::new(tag);
    let out = train(
        &p,
        &tmp(tag),
        &[
            "--steps", steps, "--actors", "0", "--envs", "8", "--record", "none",
        ],
    );
    checkpoint(&out)
}

pub fn finish(child: Child, what: &str) -> Output {
    let out = child.wait_with_output().expect("process exits");
    assert_ok(&out, what);
    out
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Two network namespaces joined by a veth pair, removed on drop.
pub struct NetNs {
    pub names: [String; 2],
}

impl NetNs {
    pub fn new() -> Self {
        let id = std::process::id() % 10000;
        let names = [format!("gl{id}a"), format!("gl{id}b")];
        let (va, vb) = (format!("vgl{id}a"), format!("vgl{id}b"));
        let sh = |cmd: &str| {
            let st = Command::new("sh")
                .args(["-c", cmd])
                .status()
                .expect("sh runs");
            assert!(
                st.success(),
                "`{cmd}` failed: network namespaces need root and iproute2"
            );
        };
        for n in &names {
            let _ = Command::new("ip").args(["netns", "del", n]).status();
            sh(&format!("ip netns add {n} && ip -n {n} link set lo up"));
        }
        sh(&format!(
            "ip link add {va} netns {} type veth peer name {vb} netns {}",
            names[0], names[1]
        ));
        sh(&format!(
            "ip -n {0} addr add 10.77.0.1/24 dev {va} && ip -n {0} link set {va} up",
            names[0]
        ));
        sh(&format!(
            "ip -n {0} addr add 10.77.0.2/24 dev {vb} && ip -n {0} link set {vb} up",
            names[1]
        ));
        NetNs { names }
    }
}

impl Default for NetNs {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for NetNs {
    fn drop(&mut self) {
        for n in &self.names {
            let _ = Command::new("ip").args(["netns", "del", n]).status();
        }
    }
}

/// `tests/py/delay_proxy.py` (in namespace `ns`, if given): listens on `listen`, forwards to `target`,
/// delaying each direction by `ms`.
pub fn delay_proxy(ns: Option<&str>, listen: &str, target: &str, ms: u32) -> Child {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/py/delay_proxy.py");
    let mut c = match ns {
        Some(ns) => {
            let mut c = Command::new("ip");
            c.args(["netns", "exec", ns, "python3"]);
            c
        }
        None => Command::new("python3"),
    };
    let mut c = c
        .args([script, listen, target])
        .arg(ms.to_string())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3 runs the delay proxy");
    let mut line = String::new();
    let out = c.stdout.as_mut().expect("proxy stdout");
    std::io::BufRead::read_line(&mut std::io::BufReader::new(out), &mut line)
        .expect("proxy output");
    assert_eq!(line.trim(), "listening", "the delay proxy did not start");
    c
}
