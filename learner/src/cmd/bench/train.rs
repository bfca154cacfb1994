//! `bench train`: end-to-end steps/s of the real `train` command, in-process and with one and
//! two actor processes, on the same work (pr2, individual k=4, 8 envs in total). Recording is
//! off, so the figures show what processes and IPC cost; `--record` costs are measured apart.

use anyhow::Context;
use ganglion_common::cpu::own_and_children_cpu_s;
use ganglion_common::metrics::TrainSummary;
use serde_json::json;
use std::process::Command;
use std::time::Instant;

/// One mode of collection: its JSON key, the `train` arguments that select it, and its
/// in-process collector threads. `in_process` has one collector, as one actor does, so the
/// two differ only by what processes and IPC cost; `in_process_2_collectors` is the default.
const MODES: [(&str, &[&str], usize); 4] = [
    ("in_process", &["--actors", "0", "--envs", "8"], 1),
    (
        "in_process_2_collectors",
        &["--actors", "0", "--envs", "8"],
        2,
    ),
    ("one_actor", &["--actors", "1", "--envs-per-actor", "8"], 1),
    ("two_actors", &["--actors", "2", "--envs-per-actor", "4"], 1),
];

pub fn train(iterations: usize, as_json: bool) -> anyhow::Result<()> {
    let exe = std::env::current_exe()?;
    let base = std::env::temp_dir().join(format!("ganglion-bench-train-{}", std::process::id()));
    let steps = (iterations * 2048).to_string();
    let mut out = json!({"env": "pr2", "policy": "individual", "k": 4, "envs": 8, "steps": iterations * 2048});
    let mut lines = Vec::new();
    std::fs::create_dir_all(&base)?;
    for (key, args, collectors) in MODES {
        eprintln!("bench train: {key} ({iterations} iterations)");
        let dir = base.join(key);
        let cfg = base.join(format!("{key}.toml"));
        std::fs::write(&cfg, format!("collect_threads = {collectors}\n"))?;
        let cpu0 = own_and_children_cpu_s();
        let t0 = Instant::now();
        let run = Command::new(&exe)
            .args([
                "train",
                "--env",
                "pr2",
                "--policy",
                "individual",
                "--feature-dim",
                "4",
            ])
            .args([
                "--steps",
                &steps,
                "--seed",
                "1",
                "--record",
                "none",
                "--json",
                "--run-dir",
            ])
            .arg(&dir)
            .arg("--config")
            .arg(&cfg)
            .args(args)
            .output()?;
        let wall = t0.elapsed().as_secs_f64();
        let cpu = own_and_children_cpu_s() - cpu0;
        let _ = std::fs::remove_dir_all(&dir);
        anyhow::ensure!(
            run.status.success(),
            "bench train {key}: {}",
            String::from_utf8_lossy(&run.stderr)
                .lines()
                .last()
                .unwrap_or("train failed")
        );
        let summary = TrainSummary::from_stdout(&String::from_utf8_lossy(&run.stdout))
            .with_context(|| format!("bench train {key}"))?;
        let sps = summary.steps_per_s;
        let util = cpu / (wall * ganglion_common::cpu::cores() as f64);
        out[format!("{key}_steps_per_s")] = json!(sps);
        out[format!("{key}_cpu_utilisation")] = json!(util);
        lines.push(format!(
            "{key:<11} {sps:>8.0} steps/s  cpu {:>5.1} % of {} cores  1M steps ≈ {:.1} min",
            100.0 * util,
            ganglion_common::cpu::cores() as f64,
            1e6 / sps / 60.0
        ));
    }
    let _ = std::fs::remove_dir_all(&base);
    let sps = |key: &str| {
        out[format!("{key}_steps_per_s")]
            .as_f64()
            .unwrap_or(f64::NAN)
    };
    let (inp, one, two) = (sps("in_process"), sps("one_actor"), sps("two_actors"));
    let inp2 = sps("in_process_2_collectors");
    out["one_actor_vs_in_process"] = json!(one / inp);
    out["two_actors_vs_in_process"] = json!(two / inp);
    out["two_actors_vs_in_process_2_collectors"] = json!(two / inp2);
    out["cpu_utilisation"] = out["two_actors_cpu_utilisation"].clone();
    out["one_million_steps_s_two_actors"] =
        json!(1e6 / out["two_actors_steps_per_s"].as_f64().unwrap_or(f64::NAN));
    if as_json {
        println!("{out}");
    } else {
        for l in lines {
            println!("{l}");
        }
        println!(
            "one actor / in-process: {:.3}; two actors / in-process: {:.3}",
            out["one_actor_vs_in_process"].as_f64().unwrap_or(f64::NAN),
            out["two_actors_vs_in_process"].as_f64().unwrap_or(f64::NAN)
        );
    }
    Ok(())
}
