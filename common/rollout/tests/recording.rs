//! Damaged recordings: a damaged stretch costs exactly the episodes with a message in it, each
//! named; everything after it is read; a truncated file is told apart. The recordings come
//! from the real collector (`EnvGroup` with a `Recorder`); which episodes a chunk holds is read
//! from the undamaged file through the `mcap` crate's own summary and chunk reader.

use ganglion_common::env::EnvKind;
use ganglion_common::norm::RunningStats;
use ganglion_common::policy::{Policy, PolicyKind, PolicySpec};
use ganglion_record::{
    self as record, DEFAULT_ROTATE_BYTES, FileScan, RecordMode, Recorder, RecorderConfig, Step,
};
use ganglion_rollout::{collect_all, split_groups};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ganglion-rec-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("tmp dir");
    d
}

/// A finished recording of 4 envs over 3 iterations of 256 steps (pr2: 7 rounds of 100-step
/// episodes, the last in flight when the recorder finishes; centipede: short episodes, many
/// wholly inside one chunk), made once per kind and test process.
fn recording_of(kind: EnvKind) -> &'static Path {
    static FILES: [OnceLock<PathBuf>; 2] = [OnceLock::new(), OnceLock::new()];
    let i = EnvKind::BUILT_IN
        .iter()
        .position(|k| *k == kind)
        .expect("a kind");
    FILES[i].get_or_init(|| {
        let dir = tmp(&format!("source-{kind}"));
        let env = kind.make();
        let spec = PolicySpec::of(PolicyKind::Mlp, 16);
        let policy = Policy::for_env(spec, &*env).expect("policy");
        let params = policy.init_params(1);
        let norm = RunningStats::new(policy.obs_dim).normaliser(10.0, 0.0);
        let mut groups = split_groups(kind, 9, 4, 1);
        let cfg = RecorderConfig {
            dir: dir.clone(),
            prefix: "actor",
            actor: 0,
            incarnation: 0,
            mode: RecordMode::All,
            rotate_bytes: DEFAULT_ROTATE_BYTES,
            run_config: "seed = 9".into(),
        };
        groups[0].set_recorder(Recorder::new(cfg, env.as_ref(), 4).expect("recorder"));
        for version in 1..=3 {
            collect_all(&mut groups, &policy, &params, &norm, version, 256);
        }
        groups[0].finish_recording().expect("recording finishes");
        dir.join("actor-0-0-0000.mcap")
    })
}

fn recording() -> &'static Path {
    recording_of(EnvKind::Pr2)
}

/// One chunk of the undamaged file: where it and its compressed records are, and the
/// episodes (by sequence number) with a `/step`, `/tf` or `/episode` message in it.
struct Chunk {
    at: usize,
    records_at: usize,
    records_len: usize,
    episodes: BTreeSet<u32>,
}

fn chunks(bytes: &[u8]) -> Vec<Chunk> {
    let summary = mcap::Summary::read(bytes)
        .expect("summary")
        .expect("a finished file");
    // Which episode each (env, log time) step belongs to, for the `/tf` messages.
    let mut step_of = BTreeMap::new();
    for m in mcap::MessageStream::new(bytes).expect("stream") {
        let m = m.expect("message");
        if m.channel.topic == "/step" {
            let s = Step::decode(&m.data).expect("step");
            step_of.insert((s.env, m.log_time), s.episode);
        }
    }
    let mut out = Vec::new();
    for idx in &summary.chunk_indexes {
        let mut episodes = BTreeSet::new();
        for m in summary.stream_chunk(bytes, idx).expect("chunk") {
            let m = m.expect("message");
            match m.channel.topic.as_str() {
                "/step" => episodes.insert(Step::decode(&m.data).expect("step").episode),
                "/tf" => episodes.insert(step_of[&(m.sequence, m.log_time)]),
                "/episode" => {
                    let e: serde_json::Value = serde_json::from_slice(&m.data).expect("json");
                    episodes.insert(e["episode"].as_u64().expect("episode") as u32)
                }
                _ => false,
            };
        }
        let at = idx.chunk_start_offset as usize;
        let name_len = idx.compression.len();
        let records_at = at + 9 + 28 + 4 + name_len + 8;
        out.push(Chunk {
            at,
            records_at,
            records_len: idx.compressed_size as usize,
            episodes,
        });
    }
    out
}

#[derive(Clone, Copy, Debug)]
enum Harm {
    /// 64 bytes inserted in the middle of the compressed records.
    Insert,
    /// 64 bytes removed there.
    Remove,
    /// One bit flipped there.
    Flip,
    /// The record length's top byte set: it runs past the file.
    Length,
}

fn harm(bytes: &[u8], c: &Chunk, how: Harm) -> Vec<u8> {
    let mid = c.records_at + c.records_len / 2;
    let mut b = bytes.to_vec();
    match how {
        Harm::Insert => {
            b.splice(mid..mid, 7u8..71);
        }
        Harm::Remove => {
            let n = 64.min(c.records_len / 2);
            b.drain(mid..mid + n);
        }
        Harm::Flip => b[mid] ^= 0x10,
        Harm::Length => b[c.at + 8] = 0x7f,
    }
    b
}

fn write(name: &str, bytes: &[u8]) -> PathBuf {
    let p = tmp(name).join("damaged.mcap");
    std::fs::write(&p, bytes).expect("write");
    p
}

fn seqs(s: &FileScan) -> BTreeSet<u32> {
    s.episodes.iter().map(|e| e.info.episode).collect()
}

fn lost(s: &FileScan) -> BTreeSet<u32> {
    s.damage
        .iter()
        .flat_map(|d| d.lost.iter().map(|l| l.episode))
        .collect()
}

/// Every episode read from the damaged file is bit for bit the undamaged file's.
fn same_episodes(clean: &FileScan, s: &FileScan) {
    let by_seq: BTreeMap<u32, &record::EpisodeRecord> =
        clean.episodes.iter().map(|e| (e.info.episode, e)).collect();
    for e in &s.episodes {
        let c = by_seq[&e.info.episode];
        assert_eq!(e.info, c.info);
        assert_eq!(e.steps, c.steps);
        assert_eq!(e.log_times, c.log_times);
        assert_eq!(e.poses.len(), c.poses.len());
    }
}

/// The damaged copy names one stretch at chunk `k` and loses exactly the episodes with a message
/// in it.
fn check(kind: EnvKind, name: &str, how: Harm, k: usize) {
    let src = recording_of(kind);
    let bytes = std::fs::read(src).expect("recording");
    let clean = record::scan(src).expect("clean scan");
    assert!(clean.damage.is_empty() && !clean.truncated);
    let all = chunks(&bytes);
    let c = &all[k];
    let path = write(name, &harm(&bytes, c, how));
    let s = record::scan(&path).unwrap_or_else(|e| panic!("{how:?} chunk {k}: {e}"));
    let what = format!(
        "{kind}: {how:?} in chunk {} of {}: {:?}",
        k + 1,
        all.len(),
        s.damage
    );
    assert!(!s.truncated, "{what}");
    assert_eq!(s.damage.len(), 1, "{what}");
    let d = &s.damage[0];
    assert_eq!(d.at, Some(c.at as u64), "{what}");
    assert_eq!(
        (d.first_chunk, d.chunks, s.chunks),
        (k + 1, 1, all.len()),
        "{what}"
    );
    // Episodes in flight at the end are never complete; the rest are read unless in the chunk.
    let expected: BTreeSet<u32> = seqs(&clean).difference(&c.episodes).copied().collect();
    assert_eq!(seqs(&s), expected, "{what}");
    // Named: every complete one with a message there; of those in flight at the end, the
    // ones with a message read (one wholly inside a lost last chunk leaves no trace).
    let complete_hit: BTreeSet<u32> = c.episodes.intersection(&seqs(&clean)).copied().collect();
    let named = lost(&s);
    assert!(named.is_superset(&complete_hit), "{what}");
    assert!(named.is_subset(&c.episodes), "{what}");
    same_episodes(&clean, &s);
    let report = s.damage_report().expect("a report");
    assert!(
        report.contains(&format!("byte {} (chunk {} of", c.at, k + 1)),
        "{report}"
    );
}

#[test]
fn a_damaged_chunk_loses_exactly_the_episodes_with_a_message_in_it() {
    for kind in EnvKind::BUILT_IN {
        let n = chunks(&std::fs::read(recording_of(kind)).expect("recording")).len();
        assert!(n >= 20, "{kind}: only {n} chunks");
        // Centipede's files have many more (small) chunks: every third, and the last ones.
        let step = if kind == EnvKind::Pr2 { 1 } else { 3 };
        for k in (0..n).filter(|k| k % step == 0 || *k + 3 >= n) {
            check(kind, "each_chunk_flip", Harm::Flip, k);
            check(kind, "each_chunk_insert", Harm::Insert, k);
        }
    }
}

#[test]
fn removed_bytes_and_a_broken_length_lose_only_their_chunk() {
    let n = chunks(&std::fs::read(recording()).expect("recording")).len();
    for k in [0, 1, n * 3 / 10, n / 2, n - 2, n - 1] {
        check(EnvKind::Pr2, "remove", Harm::Remove, k);
        check(EnvKind::Pr2, "length", Harm::Length, k);
    }
}

/// The chunk ordinal nearest `frac` of the file, as the reliability check picks it.
fn near(all: &[Chunk], len: usize, frac: f64) -> usize {
    (0..all.len())
        .min_by_key(|k| (all[*k].records_at as f64 - frac * len as f64).abs() as u64)
        .expect("chunks")
}

fn chunk_end(c: &Chunk) -> usize {
    c.records_at + c.records_len
}

#[test]
fn a_truncated_file_is_not_called_damaged_unless_it_also_is() {
    let bytes = std::fs::read(recording()).expect("recording");
    let clean = record::scan(recording()).expect("clean");
    let all = chunks(&bytes);
    let cut = bytes.len() * 7 / 10;
    // Episodes with a message in a chunk the cut reaches are in flight when the writer died.
    let cut_off: BTreeSet<u32> = all
        .iter()
        .filter(|c| chunk_end(c) > cut)
        .flat_map(|c| c.episodes.iter().copied())
        .collect();
    let s = record::scan(&write("truncated", &bytes[..cut])).expect("truncated scan");
    assert!(s.truncated && s.lost_bytes > 0);
    assert!(
        s.damage.is_empty() && s.damage_report().is_none(),
        "{:?}",
        s.damage
    );
    let expected: BTreeSet<u32> = seqs(&clean).difference(&cut_off).copied().collect();
    assert_eq!(seqs(&s), expected);

    // Damaged at 30 % as well: both are told, each for what it is.
    let k = near(&all, bytes.len(), 0.3);
    let damaged = harm(&bytes, &all[k], Harm::Flip);
    let s = record::scan(&write("truncated_damaged", &damaged[..cut])).expect("scan");
    assert!(s.truncated && s.lost_bytes > 0);
    assert_eq!(s.damage.len(), 1, "{:?}", s.damage);
    assert_eq!(lost(&s), all[k].episodes);
    let expected: BTreeSet<u32> = expected.difference(&all[k].episodes).copied().collect();
    assert_eq!(seqs(&s), expected);
    same_episodes(&clean, &s);
}

#[test]
fn two_damaged_chunks_in_a_row_are_one_stretch_of_two_chunks() {
    let bytes = std::fs::read(recording()).expect("recording");
    let clean = record::scan(recording()).expect("clean");
    let all = chunks(&bytes);
    // Two big chunks (the first half of a round of episodes and its second).
    let k = near(&all, bytes.len(), 0.5);
    let k = if all[k].records_len > 10_000 && all[k + 1].records_len > 10_000 {
        k
    } else {
        (k..all.len() - 1)
            .find(|k| all[*k].records_len > 10_000 && all[k + 1].records_len > 10_000)
            .expect("two big chunks in a row")
    };
    let twice = harm(&harm(&bytes, &all[k], Harm::Flip), &all[k + 1], Harm::Flip);
    let s = record::scan(&write("two_chunks", &twice)).expect("scan");
    assert_eq!(s.damage.len(), 1, "{:?}", s.damage);
    let d = &s.damage[0];
    assert_eq!(
        (d.at, d.first_chunk, d.chunks),
        (Some(all[k].at as u64), k + 1, 2)
    );
    let gone: BTreeSet<u32> = all[k]
        .episodes
        .union(&all[k + 1].episodes)
        .copied()
        .collect();
    assert_eq!(lost(&s), gone);
    assert_eq!(
        seqs(&s),
        seqs(&clean)
            .difference(&gone)
            .copied()
            .collect::<BTreeSet<_>>()
    );
    let report = s.damage_report().expect("report");
    assert!(
        report.contains(&format!("chunks {}-{} of", k + 1, k + 2)),
        "{report}"
    );
}

/// Where the footer says the summary starts, and where the footer starts, in a finished file.
fn summary_bounds(bytes: &[u8]) -> (usize, usize) {
    let footer = bytes.len() - 8 - 29;
    let start = u64::from_le_bytes(bytes[footer + 9..footer + 17].try_into().expect("8"));
    (start as usize, footer)
}

#[test]
fn damage_outside_the_chunks_contents_costs_nothing_but_is_reported() {
    let bytes = std::fs::read(recording()).expect("recording");
    let clean = record::scan(recording()).expect("clean");
    let all = chunks(&bytes);
    // A bit of a chunk header's start time: no chunk CRC covers it, the data section's does.
    let mut b = bytes.clone();
    b[all[3].at + 9 + 2] ^= 0x01;
    let s = record::scan(&write("chunk_header", &b)).expect("scan");
    assert_eq!(s.damage.len(), 1, "{:?}", s.damage);
    assert_eq!((s.damage[0].at, s.damage[0].in_summary), (None, false));
    assert!(s.damage[0].why.contains("data section"), "{:?}", s.damage);
    assert_eq!(seqs(&s), seqs(&clean));
    assert_eq!(s.episodes_lost(), 0);
    // Bytes after the closing magic: still a finished file, with a tail of junk.
    let mut b = bytes.clone();
    b.extend_from_slice(b"junk after the end");
    let s = record::scan(&write("appended", &b)).expect("scan");
    assert!(!s.truncated);
    assert_eq!(s.damage.len(), 1, "{:?}", s.damage);
    assert_eq!(
        (s.damage[0].at, s.damage[0].bytes),
        (Some(bytes.len() as u64), 18)
    );
    assert_eq!(seqs(&s), seqs(&clean));
    // The middle of the summary section: the indexes there are not needed.
    let (start, footer) = summary_bounds(&bytes);
    for at in [start + 1, (start + footer) / 2, footer - 3] {
        let mut b = bytes.clone();
        b[at] ^= 0x40;
        let s = record::scan(&write("summary", &b)).expect("scan");
        assert_eq!(s.damage.len(), 1, "byte {at}: {:?}", s.damage);
        assert!(s.damage[0].in_summary, "byte {at}: {:?}", s.damage);
        assert_eq!(seqs(&s), seqs(&clean), "byte {at}");
        same_episodes(&clean, &s);
        assert!(
            s.damage_report()
                .expect("report")
                .contains("no episode lost")
        );
    }
}

#[test]
fn repair_writes_exactly_the_recovered_episodes() {
    let bytes = std::fs::read(recording()).expect("recording");
    let clean = record::scan(recording()).expect("clean");
    let all = chunks(&bytes);
    let k = near(&all, bytes.len(), 0.3);
    let src = write("repair", &harm(&bytes, &all[k], Harm::Insert));
    let damaged = record::scan(&src).expect("scan");
    let out = src.with_file_name("repaired.mcap");
    let r = record::repair(&src, &out).expect("repair");
    assert_eq!(seqs(&r), seqs(&damaged));
    let s = record::scan(&out).expect("the repaired copy");
    assert!(!s.truncated && s.damage.is_empty() && s.incomplete_episodes == 0);
    assert_eq!(seqs(&s), seqs(&damaged));
    same_episodes(&clean, &s);
    assert_eq!(s.metadata, clean.metadata);
    let copy = std::fs::read(&out).expect("copy");
    assert!(mcap::Summary::read(&copy).expect("indexed").is_some());
    // Repair never overwrites, and leaves what was there.
    assert!(record::repair(&src, &out).is_err());
    assert_eq!(std::fs::read(&out).expect("still there"), copy);
}

#[test]
fn a_file_whose_definitions_or_metadata_are_lost_is_refused_in_one_line() {
    let bytes = std::fs::read(recording()).expect("recording");
    let all = chunks(&bytes);
    // The channels live in the first chunk and in the summary: both gone.
    let b = harm(&bytes, &all[0], Harm::Flip);
    let p = write("no_channels", &b[..bytes.len() / 2]);
    let e = record::scan(&p).expect_err("refused").to_string();
    assert!(
        e.contains(&p.display().to_string()) && e.contains("channel"),
        "{e}"
    );
    assert_eq!(e.lines().count(), 1, "{e}");
    // The header's length broken: reading resumes at the metadata.
    let clean = record::scan(recording()).expect("clean");
    let mut b = bytes.clone();
    b[9 + 7] = 0x7f;
    let s = record::scan(&write("header", &b)).expect("scan");
    assert_eq!(s.damage.len(), 1, "{:?}", s.damage);
    assert_eq!((s.damage[0].at, s.damage[0].chunks), (Some(8), 0));
    assert_eq!(seqs(&s), seqs(&clean));
    assert_eq!(s.metadata, clean.metadata);
    // The metadata record (right after the header) with a broken length.
    let meta_at = 8 + 9 + u64::from_le_bytes(bytes[9..17].try_into().expect("8")) as usize;
    assert_eq!(bytes[meta_at], 0x0c, "metadata follows the header");
    let mut b = bytes.clone();
    b[meta_at + 8] = 0x7f;
    let p = write("no_metadata", &b);
    let e = record::scan(&p).expect_err("refused").to_string();
    assert!(
        e.contains(&p.display().to_string()) && e.contains("metadata"),
        "{e}"
    );
    assert!(e.contains(&format!("byte {meta_at}")), "{e}");
    assert_eq!(e.lines().count(), 1, "{e}");
}

#[test]
fn damage_anywhere_never_panics_and_every_episode_read_is_intact() {
    let bytes = std::fs::read(recording()).expect("recording");
    let clean = record::scan(recording()).expect("clean");
    let mut rng = ganglion_common::rng::Rng::new(12);
    let dir = tmp("anywhere");
    let (mut read, mut refused) = (0, 0);
    for n in 0..300 {
        let at = (rng.next_u64() % bytes.len() as u64) as usize;
        let mut b = bytes.clone();
        match n % 3 {
            0 => b[at] ^= 1 << (rng.next_u64() % 8),
            1 => {
                let junk: Vec<u8> = (0..1 + rng.next_u64() % 100)
                    .map(|_| rng.next_u64() as u8)
                    .collect();
                b.splice(at..at, junk);
            }
            _ => {
                b.drain(at..(at + 1 + (rng.next_u64() % 100) as usize).min(bytes.len()));
            }
        }
        let p = dir.join("damaged.mcap");
        std::fs::write(&p, &b).expect("write");
        match record::scan(&p) {
            Ok(s) => {
                read += 1;
                same_episodes(&clean, &s);
                // What is neither read nor named lost was in flight at the end.
                let accounted: BTreeSet<u32> = seqs(&s).union(&lost(&s)).copied().collect();
                assert!(
                    accounted.is_superset(&seqs(&clean)),
                    "damage {n} at byte {at}: {:?}",
                    s.damage
                );
                assert!(
                    !s.damage.is_empty() || b == bytes || s.truncated,
                    "damage {n} at byte {at} went unnoticed"
                );
            }
            Err(e) => {
                refused += 1;
                assert_eq!(e.to_string().lines().count(), 1, "{e}");
            }
        }
    }
    assert!(read > 250, "{read} read, {refused} refused");
}
