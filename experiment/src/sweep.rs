//! `sweep.json`, a sweep folder's record of its planned runs, of every command that added some
//! and of the revisions of the binaries that ran them.
//!
//! It stays an untyped JSON object: folders written by every earlier version must still read,
//! and each key below has its fallback for the folders that lack it.

use super::preset::{VARIANTS, runs};
use serde_json::{Value, json};
use std::path::Path;

/// The variant names a sweep record covers (all four for folders from before `--variants`).
pub fn sweep_variants(sweep: &Value) -> Vec<String> {
    match sweep["variants"].as_array() {
        Some(v) => v
            .iter()
            .filter_map(|v| v.as_str())
            .map(String::from)
            .collect(),
        None => VARIANTS.iter().map(|v| v.0.to_string()).collect(),
    }
}

/// The names of the runs a sweep record plans: its `runs`, or for folders from before that
/// list, every seed × k × variant.
pub fn planned_runs(sweep: &Value) -> Vec<String> {
    if let Some(r) = sweep["runs"].as_array() {
        return r
            .iter()
            .filter_map(|r| r.as_str())
            .map(String::from)
            .collect();
    }
    grid(sweep).into_iter().map(|r| r.name).collect()
}

/// Every run of a sweep record's grid: seeds × dims × variants.
pub fn grid(sweep: &Value) -> Vec<super::preset::Run> {
    let dims: Vec<usize> = sweep["dims"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|k| k.as_u64().map(|k| k as usize))
        .collect();
    let seeds = sweep["seeds"].as_u64().unwrap_or(1) as usize;
    let variants: Vec<usize> = sweep_variants(sweep)
        .iter()
        .filter_map(|n| VARIANTS.iter().position(|v| v.0 == n))
        .collect();
    runs(&dims, seeds, &variants)
}

/// The revisions of the binaries a sweep record says ran in it: `revisions`, or for folders
/// from before it, the source revision of the command that started the sweep.
pub fn sweep_revisions(sweep: &Value) -> Vec<String> {
    match sweep["revisions"].as_array() {
        Some(r) => r
            .iter()
            .filter_map(|r| r.as_str())
            .map(String::from)
            .collect(),
        None => sweep["git_revision"]
            .as_str()
            .map(|r| vec![r.to_string()])
            .unwrap_or_default(),
    }
}

/// The sweep record of a folder that already holds one: the same preset, observation set,
/// steps and actors are required (their runs would not be comparable); other dims, seeds and
/// variants add runs, and every command that ran in the folder is kept.
pub fn extend_sweep(out: &Path, mut old: Value, new: &Value) -> anyhow::Result<Value> {
    // Folders from before `--obs` ran each task's only observation, which no preset records.
    let obs = |v: &Value| v.get("obs").cloned().unwrap_or(Value::Null);
    anyhow::ensure!(
        old["preset"] == new["preset"] && old["steps"] == new["steps"] && obs(&old) == obs(new),
        "{} holds another sweep ({} with {} steps per run, obs {}); pick another --out",
        out.display(),
        old["preset"],
        old["steps"],
        match obs(&old) {
            Value::Null => "not recorded (train's default)".to_string(),
            o => o.to_string(),
        }
    );
    anyhow::ensure!(
        old["actors"] == new["actors"],
        "{} was swept with --actors {}; its times are only comparable with the same count",
        out.display(),
        old["actors"]
    );
    // Folders from before `--variants` ran all four over their dims, under one command.
    old["runs"] = json!(planned_runs(&old));
    old["variants"] = json!(sweep_variants(&old));
    old["revisions"] = json!(sweep_revisions(&old));
    if old["commands"].is_null() {
        old["commands"] = json!([old["command"].clone()]);
    }
    let mut union = |key: &str| {
        let mut v: Vec<Value> = old[key].as_array().cloned().unwrap_or_default();
        for x in new[key].as_array().into_iter().flatten() {
            if !v.contains(x) {
                v.push(x.clone());
            }
        }
        old[key] = Value::Array(v);
    };
    union("dims");
    union("variants");
    union("commands");
    union("runs");
    union("revisions");
    if new["seeds"].as_u64() > old["seeds"].as_u64() {
        old["seeds"] = new["seeds"].clone();
    }
    Ok(old)
}

/// "2 cores, AMD EPYC": the machine a sweep command ran on.
pub fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = ganglion_common::cpu::cores();
    format!("{cores} cores, {cpu}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn extending_an_old_sweep_keeps_its_planned_runs_and_refuses_other_steps() {
        // A sweep.json from before `--variants`: no runs, variants, commands, obs or revisions.
        let old = json!({"preset": "paper-pr2", "steps": 1000, "actors": 2, "seeds": 1,
            "dims": [64, 4], "command": "experiment --preset paper-pr2", "git_revision": "e28a"});
        let new = json!({"preset": "paper-pr2", "steps": 1000, "actors": 2, "seeds": 1,
            "dims": [2], "variants": ["individual"], "runs": ["individual-k2-s1"],
            "commands": ["experiment --preset paper-pr2 --dims 2 --variants individual"],
            "revisions": ["f00d"]});
        let out = Path::new("sweep");
        let merged = extend_sweep(out, old.clone(), &new).expect("same preset and steps");
        let planned = planned_runs(&merged);
        assert_eq!(planned.len(), 9, "{planned:?}");
        assert!(planned.contains(&"nervenet-k4-s1".to_string()));
        assert_eq!(planned.last().map(String::as_str), Some("individual-k2-s1"));
        assert_eq!(merged["commands"].as_array().map(Vec::len), Some(2));
        assert_eq!(merged["dims"], json!([64, 4, 2]));
        assert_eq!(sweep_revisions(&merged), ["e28a", "f00d"]);
        let mut other = new.clone();
        other["steps"] = json!(2000);
        assert!(extend_sweep(out, old.clone(), &other).is_err());
        other = new.clone();
        other["actors"] = json!(1);
        assert!(extend_sweep(out, old.clone(), &other).is_err());
        // The archived paper-pr2 folder ran the jacobian observation: a broadcast sweep of
        // the same preset does not continue it.
        other = new;
        other["obs"] = json!("broadcast");
        let err = extend_sweep(out, old, &other).expect_err("another observation");
        assert!(err.to_string().contains("holds another sweep"), "{err}");
    }
}
