#!/usr/bin/env python3
"""Where the link's time goes: one run with 2 local actors and one with 2 remote actors over
tls/ (or tcp/) loopback, the same run otherwise (pr2, individual k=4, 2 actors x 4 envs, no
recording). For each it prints the wall time, how long the first iteration's collection took
(start-up and join), the median collection and update time of the other iterations, and the
CPU seconds of every process's threads, grouped by name (sampled from /proc every 50 ms, so a
thread's last 50 ms may be missed).

    python3 docs/bench/link_profile.py [--steps 122880] [--proto tls|tcp] [--rounds 1]

Run from the repository root after a release build, on an idle machine.
"""
import argparse
import collections
import csv
import json
import os
import random
import statistics
import subprocess
import tempfile
import time

L = "target/release/ganglion-learner"
A = "target/release/ganglion-actor"
TICK = os.sysconf("SC_CLK_TCK")


def threads(pid):
    """{(tid, name): cpu seconds} of process `pid`'s threads."""
    out = {}
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for t in tids:
        try:
            with open(f"/proc/{pid}/task/{t}/stat") as f:
                s = f.read()
        except OSError:
            continue
        name = s[s.index("(") + 1 : s.rindex(")")]
        fields = s[s.rindex(")") + 2 :].split()
        out[(t, name)] = (int(fields[11]) + int(fields[12])) / TICK
    return out


def group(name):
    for prefix in ("rx-", "tx-", "net-", "acc-", "app-"):
        if name.startswith(prefix):
            return "zenoh " + prefix.rstrip("-")
    return name


def children(pid):
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            return [int(c) for c in f.read().split()]
    except OSError:
        return []


def watch(procs):
    """Samples the threads of `procs` ({role: Popen}) and of their children (the learner's
    spawned actors) until all have exited."""
    last = collections.defaultdict(dict)
    while any(p.poll() is None for p in procs.values()):
        for role, p in procs.items():
            if p.poll() is None:
                last[role].update(threads(p.pid))
                for c in children(p.pid):
                    last[f"{role}'s actors"].update(
                        {(f"{c}/{t}", n): v for (t, n), v in threads(c).items()})
        time.sleep(0.05)
    cpu = {}
    for role, ts in last.items():
        g = collections.Counter()
        for (_, name), s in ts.items():
            g[group(name)] += s
        cpu[role] = g
    return cpu


def metrics(run_dir):
    with open(os.path.join(run_dir, "metrics.csv")) as f:
        rows = list(csv.DictReader(f))
    collect = [float(r["perf/collect_s"]) for r in rows]
    update = [float(r["perf/update_s"]) for r in rows]
    return collect[0], statistics.median(collect[1:]), statistics.median(update[1:])


def run(mode, d, steps, tag):
    common = ["train", "--env", "pr2", "--policy", "individual", "--feature-dim", "4",
              "--steps", str(steps), "--seed", "1", "--record", "none", "--json",
              "--actors", "2", "--envs-per-actor", "4", "--run-dir", f"{d}/run-{tag}"]
    env = dict(os.environ)
    procs = {}
    t0 = time.time()
    if mode == "local":
        env["GANGLION_IOX_PREFIX"] = f"lp{os.getpid()}L_"
        procs["learner"] = subprocess.Popen([L] + common, env=env, stdout=subprocess.PIPE,
                                            stderr=subprocess.DEVNULL)
        cpu = watch(procs)
    else:
        port = 20000 + random.randrange(20000)
        at = f"{mode}/127.0.0.1:{port}"
        tls = ["--tls", f"{d}/keys/learner"] if mode == "tls" else []
        env["GANGLION_IOX_PREFIX"] = f"lp{os.getpid()}R_"
        procs["learner"] = subprocess.Popen(
            [L] + common + ["--spawn", "none", "--listen", at, "--verify-rollouts", "0"] + tls,
            env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
        for k in range(2):
            aenv = dict(os.environ, GANGLION_IOX_PREFIX=f"lp{os.getpid()}A{k}_")
            atls = ["--tls", f"{d}/keys/actor-{k}"] if mode == "tls" else []
            procs[f"actor {k}"] = subprocess.Popen(
                [A, "--connect", at, "--actor-id", str(k)] + atls, env=aenv,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        cpu = watch(procs)
    wall = time.time() - t0
    out = procs["learner"].stdout.read().decode()
    summary = json.loads(out.strip().splitlines()[-1])
    first, collect, update = metrics(f"{d}/run-{tag}")
    return summary["steps_per_s"], wall, first, collect, update, cpu


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=122880)
    ap.add_argument("--proto", choices=["tls", "tcp"], default="tls")
    ap.add_argument("--rounds", type=int, default=1)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        subprocess.run([L, "keys", "--out", f"{d}/keys", "--actors", "2"], check=True,
                       capture_output=True)
        for r in range(a.rounds):
            for mode in ("local", a.proto):
                sps, wall, first, collect, update, cpu = run(mode, d, a.steps, f"{mode}{r}")
                print(f"{mode}: {sps:.0f} steps/s, wall {wall:.1f} s, first collection "
                      f"{first:.2f} s, then per iteration collect {collect * 1e3:.0f} ms, "
                      f"update {update * 1e3:.0f} ms")
                for role, g in cpu.items():
                    parts = ", ".join(f"{n} {s:.2f}" for n, s in g.most_common() if s >= 0.05)
                    print(f"  {role} cpu s: {parts}")


if __name__ == "__main__":
    main()
