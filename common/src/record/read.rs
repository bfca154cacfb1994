//! Reading recordings back: episodes with their steps and poses, damage, and repair.
//!
//! A file is read in two passes over its bytes: a walk over the top-level records (the
//! metadata, and where the last complete record ends, which tells a truncated file), and the
//! `mcap` crate's message stream, which stops at an unclosed chunk.

use super::scene::poses_of;
use super::{EpisodeInfo, METADATA_NAME, Step, TOPIC_EPISODE, TOPIC_SCENE, TOPIC_STEP, TOPIC_TF};
use crate::robot::Pose3;
use mcap::records::{Record, op};
use prost::Message as _;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{0}: {1}")]
    Io(PathBuf, String),
    #[error("{0}: empty file")]
    Empty(PathBuf),
    #[error("{0}: not an MCAP file (no MCAP magic at the start)")]
    NotMcap(PathBuf),
    #[error("{0}: an MCAP file, but not a ganglion recording (no `ganglion` metadata)")]
    Foreign(PathBuf),
    #[error("{0}: {1}")]
    Malformed(PathBuf, String),
}

/// One complete episode.
#[derive(Clone, Debug)]
pub struct EpisodeRecord {
    pub info: EpisodeInfo,
    pub steps: Vec<Step>,
    /// Link poses before each step, from `/tf`.
    pub poses: Vec<Vec<Pose3>>,
}

/// What a file holds.
#[derive(Clone, Debug)]
pub struct FileScan {
    pub path: PathBuf,
    pub bytes: u64,
    pub metadata: BTreeMap<String, String>,
    pub episodes: Vec<EpisodeRecord>,
    /// Episodes with steps but no `/episode` message: in flight when the writer died.
    pub incomplete_episodes: usize,
    pub incomplete_steps: usize,
    /// Bytes after the last complete top-level record (0 for a finished file).
    pub lost_bytes: u64,
    /// Whether the file ends without its footer and magic.
    pub truncated: bool,
}

/// (end of the last complete top-level record, metadata, whether the footer was reached).
fn walk(path: &Path, bytes: &[u8]) -> Result<(u64, BTreeMap<String, String>, bool), ReadError> {
    let mut at = mcap::MAGIC.len();
    let mut meta = None;
    let mut footer = false;
    while at + 9 <= bytes.len() {
        let opcode = bytes[at];
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().expect("8 bytes"));
        let end = (at as u64 + 9)
            .checked_add(len)
            .filter(|e| *e <= bytes.len() as u64);
        let Some(end) = end else { break };
        let body = &bytes[at + 9..end as usize];
        if opcode == op::METADATA
            && let Ok(Record::Metadata(m)) = mcap::parse_record(opcode, body)
            && m.name == METADATA_NAME
        {
            meta = Some(m.metadata);
        }
        at = end as usize;
        if opcode == op::FOOTER {
            footer = bytes[at..] == *mcap::MAGIC;
            break;
        }
    }
    let meta = meta.ok_or_else(|| ReadError::Foreign(path.to_path_buf()))?;
    Ok((at as u64, meta, footer))
}

/// Reads every complete episode of `path`.
pub fn scan(path: &Path) -> Result<FileScan, ReadError> {
    let bytes =
        std::fs::read(path).map_err(|e| ReadError::Io(path.to_path_buf(), e.to_string()))?;
    if bytes.is_empty() {
        return Err(ReadError::Empty(path.to_path_buf()));
    }
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(ReadError::NotMcap(path.to_path_buf()));
    }
    let (good, metadata, finished) = walk(path, &bytes)?;
    let malformed = |m: String| ReadError::Malformed(path.to_path_buf(), m);
    // Steps with their log times per (env, episode seq); poses per (env, log time).
    let mut steps: BTreeMap<(u32, u32), Vec<(Step, u64)>> = BTreeMap::new();
    let mut tf: HashMap<(u32, u64), Vec<Pose3>> = HashMap::new();
    let mut infos = Vec::new();
    for_each_message(path, &bytes, finished, |m| {
        match m.channel.topic.as_str() {
            TOPIC_STEP => {
                let s = Step::decode(&m.data).map_err(|e| malformed(e.to_string()))?;
                steps
                    .entry((s.env, s.episode))
                    .or_default()
                    .push((s, m.log_time));
            }
            TOPIC_TF => {
                let t = foxglove::messages::FrameTransforms::decode(&m.data[..])
                    .map_err(|e| malformed(format!("/tf: {e}")))?;
                tf.insert((m.sequence, m.log_time), poses_of(&t, m.sequence));
            }
            TOPIC_EPISODE => {
                let info: EpisodeInfo = serde_json::from_slice(&m.data)
                    .map_err(|e| malformed(format!("/episode: {e}")))?;
                infos.push(info);
            }
            TOPIC_SCENE => {}
            other => return Err(malformed(format!("unexpected channel {other}"))),
        }
        Ok(())
    })?;
    let mut episodes = Vec::with_capacity(infos.len());
    for info in infos {
        let s = steps.remove(&(info.env, info.episode)).unwrap_or_default();
        if s.len() != info.length as usize {
            return Err(malformed(format!(
                "episode {} has {} steps, its /episode says {}",
                info.episode,
                s.len(),
                info.length
            )));
        }
        let mut poses = Vec::with_capacity(s.len());
        for (step, t) in &s {
            let p = tf.remove(&(info.env, *t)).ok_or_else(|| {
                malformed(format!(
                    "episode {} step {}: no /tf at its time",
                    info.episode, step.t
                ))
            })?;
            poses.push(p);
        }
        let steps = s.into_iter().map(|(step, _)| step).collect();
        episodes.push(EpisodeRecord { info, steps, poses });
    }
    Ok(FileScan {
        path: path.to_path_buf(),
        bytes: bytes.len() as u64,
        metadata,
        episodes,
        incomplete_episodes: steps.len(),
        incomplete_steps: steps.values().map(Vec::len).sum(),
        lost_bytes: if finished {
            0
        } else {
            bytes.len() as u64 - good
        },
        truncated: !finished,
    })
}

/// Writes the complete episodes of `path` (with its metadata) into a new, finished and indexed
/// file `out`; episodes in flight when the writer died are left out.
pub fn repair(path: &Path, out: &Path) -> Result<FileScan, ReadError> {
    let scan = scan(path)?;
    let bytes =
        std::fs::read(path).map_err(|e| ReadError::Io(path.to_path_buf(), e.to_string()))?;
    let io = |e: String| ReadError::Io(out.to_path_buf(), e);
    let file = std::fs::File::create_new(out).map_err(|e| io(e.to_string()))?;
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .create(std::io::BufWriter::new(file))
        .map_err(|e| io(e.to_string()))?;
    w.write_metadata(&mcap::records::Metadata {
        name: METADATA_NAME.into(),
        metadata: scan.metadata.clone(),
    })
    .map_err(|e| io(e.to_string()))?;
    // Per env, the time its first incomplete episode began: later messages of that env go.
    let mut complete_until: HashMap<u32, u64> = HashMap::new();
    for e in &scan.episodes {
        let t = complete_until.entry(e.info.env).or_insert(0);
        *t = (*t).max(e.info.end_ns);
    }
    for_each_message(path, &bytes, !scan.truncated, |m| {
        if complete_until
            .get(&m.sequence)
            .is_some_and(|t| m.log_time <= *t)
        {
            w.write(m).map_err(|e| io(e.to_string()))?;
        }
        Ok(())
    })?;
    w.finish().map_err(|e| io(e.to_string()))?;
    scan_checked(out)
}

/// Calls `f` on every message of `bytes` in file order. An unreadable record ends a truncated
/// file (its unclosed chunk); in a finished file it is an error.
fn for_each_message(
    path: &Path,
    bytes: &[u8],
    finished: bool,
    mut f: impl FnMut(&mcap::Message) -> Result<(), ReadError>,
) -> Result<(), ReadError> {
    let malformed = |m: String| ReadError::Malformed(path.to_path_buf(), m);
    let opts = enumset::EnumSet::only(mcap::read::Options::IgnoreEndMagic);
    let stream =
        mcap::MessageStream::new_with_options(bytes, opts).map_err(|e| malformed(e.to_string()))?;
    for m in stream {
        match m {
            Ok(m) => f(&m)?,
            Err(e) if finished => return Err(malformed(e.to_string())),
            Err(_) => break,
        }
    }
    Ok(())
}

fn scan_checked(path: &Path) -> Result<FileScan, ReadError> {
    let s = scan(path)?;
    if s.truncated || s.incomplete_episodes > 0 {
        return Err(ReadError::Malformed(
            path.to_path_buf(),
            "the repaired copy is not clean".into(),
        ));
    }
    Ok(s)
}
