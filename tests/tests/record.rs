//! Recordings through the real binaries, read back with the `mcap` crate and with Foxglove's
//! Python reader rather than our own recording code; replay, verify, repair and bad files.

use ganglion_tests::{
    IoxPrefix, assert_ok, bin, last_json, signal, tmp, wait_children, wait_iterations, wait_until,
};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn train(p: &IoxPrefix, dir: &Path, env: &str, args: &[&str]) -> Output {
    let out = p
        .learner()
        .args(["train", "--env", env, "--seed", "2", "--json", "--run-dir"])
        .arg(dir)
        .args(args)
        .output()
        .expect("learner starts");
    assert_ok(&out, format_args!("train --env {env}"));
    out
}

fn replay(args: &[&str]) -> Output {
    Command::new(bin("ganglion-learner"))
        .arg("replay")
        .args(args)
        .output()
        .expect("learner starts")
}

fn mcaps(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    v.retain(|p| p.extension().is_some_and(|x| x == "mcap"));
    v.sort();
    v
}

/// Topic → message count, read with the `mcap` crate alone.
fn counts(path: &Path) -> std::collections::BTreeMap<String, usize> {
    let bytes = std::fs::read(path).expect("recording");
    let mut n = std::collections::BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).expect("a complete MCAP file") {
        let m = m.expect("message");
        *n.entry(m.channel.topic.clone()).or_default() += 1;
    }
    n
}

#[test]
fn recordings_read_back_with_the_mcap_crate_and_foxglove_python() {
    use foxglove::messages::{FrameTransforms, SceneUpdate};
    use prost::Message;
    let p = IoxPrefix::new("rec_read");
    let dir = tmp("rec_read");
    train(&p, &dir, "pr2", &["--steps", "4096", "--actors", "2"]);
    let files = mcaps(&dir.join("episodes"));
    assert_eq!(files.len(), 2, "one file per actor: {files:?}");
    let bytes = std::fs::read(&files[0]).expect("recording");
    let summary = mcap::Summary::read(&bytes)
        .expect("summary")
        .expect("a finished file has one");
    let topics: std::collections::BTreeMap<&str, (&str, &str)> = summary
        .channels
        .values()
        .map(|c| {
            let schema = c.schema.as_ref().map_or("", |s| s.name.as_str());
            (c.topic.as_str(), (schema, c.message_encoding.as_str()))
        })
        .collect();
    assert_eq!(topics["/tf"], ("foxglove.FrameTransforms", "protobuf"));
    assert_eq!(topics["/scene"], ("foxglove.SceneUpdate", "protobuf"));
    assert_eq!(topics["/step"].1, "protobuf");
    assert_eq!(topics["/episode"].1, "json");
    // 2 iterations × 256 steps × 4 envs per actor: every step has a /step and a /tf.
    let n = counts(&files[0]);
    assert_eq!((n["/step"], n["/tf"]), (2048, 2048), "{n:?}");
    assert_eq!(
        n["/episode"], 20,
        "4 envs × 5 finished 100-step episodes: {n:?}"
    );
    let mut tf_frames = 0;
    for m in mcap::MessageStream::new(&bytes).expect("stream") {
        let m = m.expect("message");
        match m.channel.topic.as_str() {
            "/tf" => {
                tf_frames += FrameTransforms::decode(&m.data[..])
                    .expect("tf")
                    .transforms
                    .len()
            }
            "/scene" => assert!(
                !SceneUpdate::decode(&m.data[..])
                    .expect("scene")
                    .entities
                    .is_empty()
            ),
            "/episode" => {
                let e: serde_json::Value = serde_json::from_slice(&m.data).expect("json");
                assert_eq!(e["length"], 100);
            }
            _ => {}
        }
    }
    // Each /tf: the env frame plus the 7 arm links.
    assert_eq!(tf_frames, 2048 * 8);

    // Foxglove's Python reader agrees, and decodes /step with the schema in the file.
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("py/read_mcap.py");
    let py = Command::new("python3")
        .arg(&script)
        .arg(&files[0])
        .output()
        .expect("python3 runs");
    assert_ok(
        &py,
        "Foxglove's reader (install it: pip install -r tests/py/requirements.txt)",
    );
    let j: serde_json::Value = serde_json::from_slice(&py.stdout).expect("json");
    let r = &j[files[0].display().to_string()];
    assert_eq!(r["counts"]["/step"], 2048);
    assert_eq!(r["counts"]["/tf"], 2048);
    assert_eq!(r["tf_frames"], 2048 * 8);
    assert_eq!(r["metadata"][0], "ganglion");
    assert!(
        r["reward_sum"].as_f64().is_some_and(|x| x < 0.0),
        "pr2 rewards are negative: {r}"
    );

    // replay agrees on the counts.
    let s = last_json(&replay(&[
        &dir.join("episodes").display().to_string(),
        "--json",
    ]));
    assert_eq!(
        (
            s["files"].as_u64(),
            s["episodes"].as_u64(),
            s["steps"].as_u64()
        ),
        (Some(2), Some(40), Some(4000))
    );
    assert!(s["bytes_per_step"].as_f64().is_some_and(|b| b > 0.0));
}

#[test]
fn replay_verify_passes_on_both_robots_and_fails_on_an_altered_file() {
    let p = IoxPrefix::new("rec_verify");
    let mut dirs = Vec::new();
    for env in ["pr2", "centipede"] {
        let dir = tmp(&format!("rec_verify_{env}"));
        dirs.push(dir.clone());
        train(
            &p,
            &dir,
            env,
            &["--steps", "2048", "--actors", "1", "--envs-per-actor", "4"],
        );
        let eps = dir.join("episodes").display().to_string();
        let out = replay(&[&eps, "--verify", "--json"]);
        assert_ok(&out, format_args!("{env}"));
        let j = last_json(&out);
        assert!(
            j["episodes"].as_u64().is_some_and(|n| n > 0),
            "{env}: no complete episode: {j}"
        );
        assert_eq!(j["mismatches"].as_array().map(Vec::len), Some(0));
        let png = dir.join("episode.png");
        let out = replay(&[
            &eps,
            "--episode",
            "0",
            "--picture",
            &png.display().to_string(),
        ]);
        assert_ok(&out, format_args!("{env}"));
        let bytes = std::fs::read(&png).expect("picture");
        assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{env}: not a PNG");
    }
    // One observation float changed in one /step message, the file otherwise the same.
    let dir = &dirs[0];
    let file = &mcaps(&dir.join("episodes"))[0];
    let altered = dir.join("altered.mcap");
    alter_one_observation(file, &altered);
    let out = replay(&[&altered.display().to_string(), "--verify"]);
    assert!(!out.status.success(), "an altered recording verified");
    assert!(String::from_utf8_lossy(&out.stdout).contains("mismatch"));
}

/// Copies `src` to `dst` with the 10th /step message's first observation float nudged.
fn alter_one_observation(src: &Path, dst: &Path) {
    use ganglion_record::Step;
    let bytes = std::fs::read(src).expect("recording");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(dst).expect("create"),
    ))
    .expect("writer");
    let mut steps = 0;
    for r in mcap::read::LinearReader::new(&bytes).expect("reader") {
        if let Ok(mcap::records::Record::Metadata(m)) = r {
            w.write_metadata(&m).expect("metadata");
        }
    }
    for m in mcap::MessageStream::new(&bytes).expect("stream") {
        let mut m = m.expect("message");
        if m.channel.topic == "/step" {
            steps += 1;
            if steps == 10 {
                let mut s = Step::decode(&m.data).expect("step");
                s.obs[0] += 1e-3;
                m.data = s.to_bytes().into();
            }
        }
        w.write(&m).expect("write");
    }
    w.finish().expect("finish");
}

#[test]
fn a_killed_actor_leaves_every_earlier_episode_readable_and_repairable() {
    let p = IoxPrefix::new("rec_kill");
    let dir = tmp("rec_kill");
    let child = p
        .learner()
        .args([
            "train",
            "--env",
            "pr2",
            "--seed",
            "2",
            "--json",
            "--actors",
            "1",
            "--steps",
            "61440",
            "--run-dir",
        ])
        .arg(&dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("learner starts");
    let actor = wait_children(child.id(), 1)[0];
    wait_iterations(&dir, 3);
    // Mid-episode: the file grows when an episode is flushed, and the next one has begun.
    let file = dir.join("episodes/actor-0-0-0000.mcap");
    let size = || std::fs::metadata(&file).map_or(0, |m| m.len());
    let before = size();
    wait_until("an episode flushed", Duration::from_secs(60), || {
        size() > before
    });
    signal(actor, libc::SIGKILL);
    let out = child.wait_with_output().expect("learner exits");
    assert_ok(&out, "train with a killed actor");
    let killed = dir.join("episodes/actor-0-0-0000.mcap");
    assert!(
        mcaps(&dir.join("episodes")).len() >= 2,
        "the respawned actor writes its own file"
    );
    let r = replay(&[&killed.display().to_string(), "--json"]);
    assert_ok(&r, "replay of the killed recording");
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("truncated") && err.contains("bytes lost"),
        "{err}"
    );
    let j = last_json(&r);
    // At least the three iterations before the kill: 8 envs × 2 episodes each.
    assert!(j["episodes"].as_u64().is_some_and(|n| n >= 16), "{j}");
    // Reading goes on, but a file without its end fails verification, naming what it lost.
    let v = replay(&[&killed.display().to_string(), "--verify", "--json"]);
    assert_eq!(v.status.code(), Some(2), "--verify passed a truncated file");
    let cut = &last_json(&v)["truncated_files"];
    assert_eq!(cut.as_array().map(Vec::len), Some(1), "{cut}");
    assert_eq!(cut[0]["file"], killed.display().to_string());
    assert!(cut[0]["lost_bytes"].as_u64().is_some(), "{cut}");
    let err = String::from_utf8_lossy(&v.stderr);
    assert!(err.contains("cut short"), "{err}");
    let repaired = dir.join("repaired.mcap");
    let out = replay(&[
        &killed.display().to_string(),
        "--repair",
        &repaired.display().to_string(),
    ]);
    assert_ok(&out, "replay --repair");
    let clean = replay(&[&repaired.display().to_string(), "--verify", "--json"]);
    assert_ok(&clean, "replay --verify of the repaired file");
    assert!(!String::from_utf8_lossy(&clean.stderr).contains("warning"));
    assert_eq!(last_json(&clean)["episodes"], j["episodes"]);
    assert_eq!(last_json(&clean)["truncated_files"], serde_json::json!([]));
    let bytes = std::fs::read(&repaired).expect("copy");
    assert!(mcap::Summary::read(&bytes).expect("indexed").is_some());
    // A finished file copied only in part (its first 40 kB) fails too, even with no episode
    // read.
    let part = dir.join("part.mcap");
    let at = 40_000.min(bytes.len() - 1);
    std::fs::write(&part, &bytes[..at]).expect("cut copy");
    let v = replay(&[&part.display().to_string(), "--verify", "--json"]);
    assert_eq!(
        v.status.code(),
        Some(2),
        "--verify passed a file cut at {at} bytes"
    );
    assert!(last_json(&v)["truncated_files"][0]["lost_bytes"].is_u64());
    // Foxglove's reader recovers the same episodes from the truncated original.
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("py/read_mcap.py");
    let py = Command::new("python3")
        .arg(&script)
        .arg(&killed)
        .output()
        .expect("python3 runs");
    assert_ok(&py, "read_mcap.py on the killed recording");
    let pj: serde_json::Value = serde_json::from_slice(&py.stdout).expect("json");
    assert!(
        pj[killed.display().to_string()]["counts"]["/episode"].as_u64() >= j["episodes"].as_u64()
    );
}

#[test]
fn bad_files_are_one_line_errors() {
    let dir = tmp("rec_bad");
    std::fs::create_dir_all(&dir).expect("dir");
    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, b"").expect("write");
    let text = dir.join("notes.mcap");
    std::fs::write(&text, b"not an mcap file at all\n").expect("write");
    let foreign = dir.join("foreign.mcap");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(&foreign).expect("create"),
    ))
    .expect("writer");
    let ch = w
        .add_channel(0, "/chatter", "json", &Default::default())
        .expect("channel");
    let h = mcap::records::MessageHeader {
        channel_id: ch,
        sequence: 0,
        log_time: 1,
        publish_time: 1,
    };
    w.write_to_known_channel(&h, b"{}").expect("message");
    w.finish().expect("finish");
    drop(w);
    for (f, why) in [
        (&empty, "empty file"),
        (&text, "not an MCAP file"),
        (&foreign, "not a ganglion recording"),
    ] {
        let out = replay(&[&f.display().to_string()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(
            err.contains(why) && err.contains(&f.display().to_string()),
            "{err}"
        );
    }
    let t0 = Instant::now();
    let out = replay(&[&dir.join("missing.mcap").display().to_string()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(t0.elapsed() < Duration::from_secs(10));
}

/// A chunk of an undamaged file: where it and its compressed records are, and the episodes
/// (by sequence number) with a `/step`, `/tf` or `/episode` message in it, read through the
/// `mcap` crate's summary and chunk reader.
struct ChunkAt {
    at: usize,
    records_at: usize,
    records_len: usize,
    episodes: std::collections::BTreeSet<u64>,
}

fn chunk_episodes(bytes: &[u8]) -> Vec<ChunkAt> {
    use ganglion_record::Step;
    let summary = mcap::Summary::read(bytes)
        .expect("summary")
        .expect("a finished file");
    let mut step_of = std::collections::BTreeMap::new();
    for m in mcap::MessageStream::new(bytes).expect("stream") {
        let m = m.expect("message");
        if m.channel.topic == "/step" {
            let s = Step::decode(&m.data).expect("step");
            step_of.insert((s.env, m.log_time), s.episode as u64);
        }
    }
    let mut out = Vec::new();
    for idx in &summary.chunk_indexes {
        let mut episodes = std::collections::BTreeSet::new();
        for m in summary.stream_chunk(bytes, idx).expect("chunk") {
            let m = m.expect("message");
            let seq = match m.channel.topic.as_str() {
                "/step" => Step::decode(&m.data).expect("step").episode as u64,
                "/tf" => step_of[&(m.sequence, m.log_time)],
                "/episode" => {
                    let e: serde_json::Value = serde_json::from_slice(&m.data).expect("json");
                    e["episode"].as_u64().expect("episode")
                }
                _ => continue,
            };
            episodes.insert(seq);
        }
        let at = idx.chunk_start_offset as usize;
        out.push(ChunkAt {
            at,
            records_at: at + 9 + 28 + 4 + idx.compression.len() + 8,
            records_len: idx.compressed_size as usize,
            episodes,
        });
    }
    out
}

#[test]
fn a_damaged_middle_loses_only_its_chunk_and_says_so() {
    let p = IoxPrefix::new("rec_damage");
    let dir = tmp("rec_damage");
    train(
        &p,
        &dir,
        "pr2",
        &["--steps", "8192", "--actors", "0", "--envs", "4"],
    );
    let file = &mcaps(&dir.join("episodes"))[0];
    let bytes = std::fs::read(file).expect("recording");
    let clean = last_json(&replay(&[&file.display().to_string(), "--json"]));
    let n_clean = clean["episodes"].as_u64().expect("episodes");
    let chunks = chunk_episodes(&bytes);
    assert!(chunks.len() >= 20, "{} chunks", chunks.len());
    let near = |frac: f64| {
        (0..chunks.len())
            .min_by_key(|k| (chunks[*k].records_at as f64 - frac * bytes.len() as f64).abs() as u64)
            .expect("chunks")
    };
    // As the reliability check does: 64 bytes inserted into the chunk nearest 30 % of the
    // file, one bit flipped in the one nearest 50 %, each in the middle of its records.
    let (ki, kf) = (near(0.3), near(0.5));
    let mid = |k: usize| chunks[k].records_at + chunks[k].records_len / 2;
    let mut inserted = bytes.clone();
    inserted.splice(mid(ki)..mid(ki), 7u8..71);
    let mut flipped = bytes.clone();
    flipped[mid(kf)] ^= 0x10;
    for (name, damaged, k) in [("inserted", inserted, ki), ("flipped", flipped, kf)] {
        let path = dir.join(format!("{name}.mcap"));
        std::fs::write(&path, &damaged).expect("write");
        let f = path.display().to_string();
        let out = replay(&[&f, "--json"]);
        assert_ok(&out, format_args!("replay of the {name} file"));
        let err = String::from_utf8_lossy(&out.stderr);
        let c = &chunks[k];
        let place = format!(
            "{f}: damaged at byte {} (chunk {} of {}",
            c.at,
            k + 1,
            chunks.len()
        );
        assert!(err.contains(&place), "{name}: {err}");
        assert!(
            err.contains("episodes recovered") && err.contains("--repair"),
            "{err}"
        );
        assert!(
            !err.contains("writer died"),
            "{name}: a finished file: {err}"
        );
        let j = last_json(&out);
        assert_eq!(j["truncated_files"], 0);
        let lost: std::collections::BTreeSet<u64> = j["damage"][0]["episodes_lost"]
            .as_array()
            .expect("episodes_lost")
            .iter()
            .map(|e| e["episode"].as_u64().expect("seq"))
            .collect();
        assert_eq!(lost, c.episodes, "{name}: {j}");
        assert_eq!(j["damage"][0]["offset"], c.at);
        assert_eq!(j["damage"][0]["chunk"], k + 1);
        // Every episode the undamaged file holds is read, but those with a message there.
        let n = j["episodes"].as_u64().expect("episodes");
        assert_eq!(n + lost.len() as u64, n_clean, "{name}: {j}");
        assert!(n * 10 >= n_clean * 6, "{name}: {n} of {n_clean}");

        let v = replay(&[&f, "--verify"]);
        assert_eq!(
            v.status.code(),
            Some(2),
            "{name}: --verify passed a damaged file"
        );
        let verr = String::from_utf8_lossy(&v.stderr);
        assert!(
            verr.lines().last().is_some_and(|l| l.contains(&place)),
            "{verr}"
        );
        assert!(String::from_utf8_lossy(&v.stdout).contains("0 mismatching"));

        let repaired = dir.join(format!("{name}-repaired.mcap"));
        let r = replay(&[&f, "--repair", &repaired.display().to_string()]);
        assert_ok(&r, format_args!("replay --repair of the {name} file"));
        let clean = replay(&[&repaired.display().to_string(), "--verify", "--json"]);
        assert_ok(&clean, "replay --verify of the repaired file");
        assert!(!String::from_utf8_lossy(&clean.stderr).contains("warning"));
        assert_eq!(last_json(&clean)["episodes"], n);
    }
}
