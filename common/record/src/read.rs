//! Reading recordings back: episodes with their steps and poses, damage, and repair.
//!
//! A file is read in two passes over its bytes: `layout` walks its top-level records (every
//! chunk decompressed and its CRC checked, damaged stretches skipped), then the messages of the
//! intact chunks are decoded and each episode is judged (`damage::judge`): recovered when all
//! its messages are there, else in flight when the writer stopped, or lost to a damaged
//! stretch. A file is either read so, saying exactly what was lost, or refused with one error.

use super::damage::{self, Damage, Fate, Seen};
use super::layout::Layout;
use super::scene::poses_of;
use super::{EpisodeInfo, METADATA_NAME, Step, TOPIC_EPISODE, TOPIC_SCENE, TOPIC_STEP, TOPIC_TF};
use ganglion_common::robot::Pose3;
use prost::Message as _;
use std::collections::{BTreeMap, BTreeSet, HashMap};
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
    /// Each step's log time (ns).
    pub log_times: Vec<u64>,
}

/// What a file holds.
#[derive(Clone, Debug)]
pub struct FileScan {
    pub path: PathBuf,
    pub bytes: u64,
    pub metadata: BTreeMap<String, String>,
    /// The complete episodes, in the order of their `/episode` messages.
    pub episodes: Vec<EpisodeRecord>,
    /// Episodes with steps but no `/episode` message: in flight when the writer finished or
    /// died.
    pub incomplete_episodes: usize,
    pub incomplete_steps: usize,
    /// Bytes after the last readable record of a file without footer (0 for a finished file).
    pub lost_bytes: u64,
    /// Whether the file ends without its footer and magic: its writer died.
    pub truncated: bool,
    /// Damaged stretches, each with the episodes lost in it (empty for an undamaged file).
    pub damage: Vec<Damage>,
    /// Chunks in the file, intact and lost.
    pub chunks: usize,
}

impl FileScan {
    /// Episodes lost to damage.
    pub fn episodes_lost(&self) -> usize {
        self.damage.iter().map(|d| d.lost.len()).sum()
    }

    /// What the damage cost, in one line without the file name, e.g. `damaged at byte 123456
    /// (chunk 7 of 40: chunk: CRC mismatch): 3 episodes lost (env 2 episode 14, …)`; `None`
    /// when the file is undamaged.
    pub fn damage_report(&self) -> Option<String> {
        let parts: Vec<String> = self
            .damage
            .iter()
            .map(|d| {
                let lost: Vec<String> = d.lost.iter().map(ToString::to_string).collect();
                let lost = match lost.len() {
                    0 => "no episode lost".to_string(),
                    1 => format!("1 episode lost ({})", lost[0]),
                    n => format!("{n} episodes lost ({})", lost.join(", ")),
                };
                format!("{}: {lost}", d.place(self.chunks))
            })
            .collect();
        (!parts.is_empty()).then(|| format!("damaged at {}", parts.join("; and at ")))
    }
}

/// Reads every complete episode of `path`.
pub fn scan(path: &Path) -> Result<FileScan, ReadError> {
    let bytes = read_bytes(path)?;
    let layout = open(path, &bytes)?;
    scan_layout(path, &bytes, layout)
}

fn read_bytes(path: &Path) -> Result<Vec<u8>, ReadError> {
    let bytes =
        std::fs::read(path).map_err(|e| ReadError::Io(path.to_path_buf(), e.to_string()))?;
    if bytes.is_empty() {
        return Err(ReadError::Empty(path.to_path_buf()));
    }
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(ReadError::NotMcap(path.to_path_buf()));
    }
    Ok(bytes)
}

/// The layout of a ganglion recording: refused without its metadata.
fn open(path: &Path, bytes: &[u8]) -> Result<Layout, ReadError> {
    let layout = Layout::walk(bytes).map_err(|m| ReadError::Malformed(path.to_path_buf(), m))?;
    if layout.metadata.is_none() {
        return Err(match layout.damage.first() {
            None => ReadError::Foreign(path.to_path_buf()),
            Some(d) => ReadError::Malformed(
                path.to_path_buf(),
                format!(
                    "no `ganglion` metadata in its readable part (damaged at {})",
                    d.place(layout.chunks)
                ),
            ),
        });
    }
    Ok(layout)
}

/// The messages of the readable part, by episode.
#[derive(Default)]
struct Collected {
    /// Steps with their log times, by episode sequence number.
    steps: BTreeMap<u32, Vec<(Step, u64)>>,
    /// `/episode` messages by sequence number, with their place among them in the file.
    infos: BTreeMap<u32, (usize, EpisodeInfo)>,
    /// Link poses by (env, log time).
    tf: HashMap<(u32, u64), Vec<Pose3>>,
}

impl Collected {
    fn add(&mut self, m: &mcap::Message) -> Result<(), String> {
        match m.channel.topic.as_str() {
            TOPIC_STEP => {
                let s = Step::decode(&m.data).map_err(|e| format!("/step: {e}"))?;
                self.steps
                    .entry(s.episode)
                    .or_default()
                    .push((s, m.log_time));
            }
            TOPIC_TF => {
                let t = foxglove::messages::FrameTransforms::decode(&m.data[..])
                    .map_err(|e| format!("/tf: {e}"))?;
                self.tf
                    .insert((m.sequence, m.log_time), poses_of(&t, m.sequence));
            }
            TOPIC_EPISODE => {
                let info: EpisodeInfo =
                    serde_json::from_slice(&m.data).map_err(|e| format!("/episode: {e}"))?;
                let order = self.infos.len();
                if self.infos.insert(info.episode, (order, info)).is_some() {
                    return Err("two /episode messages for one episode".into());
                }
            }
            TOPIC_SCENE => {}
            other => return Err(format!("unexpected channel {other}")),
        }
        Ok(())
    }

    /// What the readable part shows of each episode, or what contradicts itself.
    fn seen(&self) -> Result<BTreeMap<u32, Seen>, String> {
        let seqs: BTreeSet<u32> = self
            .steps
            .keys()
            .chain(self.infos.keys())
            .copied()
            .collect();
        let mut out = BTreeMap::new();
        for seq in seqs {
            let steps = self.steps.get(&seq).map_or(&[][..], Vec::as_slice);
            let info = self.infos.get(&seq).map(|(_, i)| i);
            let env = info.map_or_else(|| steps[0].0.env, |i| i.env);
            if steps.iter().any(|(s, _)| s.env != env) {
                return Err(format!("episode {seq} has steps of two envs"));
            }
            let contiguous = steps
                .iter()
                .enumerate()
                .all(|(n, (s, t))| s.t as usize == n && self.tf.contains_key(&(env, *t)));
            let s = Seen {
                env,
                info_span: info.map(|i| (i.start_ns, i.end_ns)),
                steps: steps.first().zip(steps.last()).map(|(a, b)| (a.1, b.1)),
                contiguous,
                complete: contiguous && info.is_some_and(|i| i.length as usize == steps.len()),
            };
            out.insert(seq, s);
        }
        Ok(out)
    }

    /// Why episode `seq` is incomplete although nothing explains it.
    fn unexplained(&self, seq: u32) -> String {
        let n = self.steps.get(&seq).map_or(0, Vec::len);
        match self.infos.get(&seq) {
            Some((_, i)) if i.length as usize != n => {
                format!(
                    "episode {seq} has {n} steps, its /episode says {}",
                    i.length
                )
            }
            _ => format!("episode {seq}: its steps are out of order or miss their /tf"),
        }
    }
}

fn scan_layout(path: &Path, bytes: &[u8], layout: Layout) -> Result<FileScan, ReadError> {
    let malformed = |m: String| ReadError::Malformed(path.to_path_buf(), m);
    let mut c = Collected::default();
    layout
        .for_each_message(bytes, |m| c.add(m))
        .map_err(malformed)?;
    let seen = c.seen().map_err(malformed)?;
    let mut damage = layout.damage;
    let fates = damage::judge(&seen, &mut damage);
    let mut episodes = Vec::new();
    let (mut incomplete_episodes, mut incomplete_steps) = (0, 0);
    for (&seq, fate) in &fates {
        match fate {
            Fate::Recovered => episodes.push(c.take_episode(seq)),
            Fate::InFlight => {
                incomplete_episodes += 1;
                incomplete_steps += c.steps.get(&seq).map_or(0, Vec::len);
            }
            Fate::Lost(_) => {}
            Fate::Unexplained => return Err(malformed(c.unexplained(seq))),
        }
    }
    episodes.sort_by_key(|(order, _)| *order);
    let metadata = layout.metadata.unwrap_or_default();
    Ok(FileScan {
        path: path.to_path_buf(),
        bytes: bytes.len() as u64,
        metadata,
        episodes: episodes.into_iter().map(|(_, e)| e).collect(),
        incomplete_episodes,
        incomplete_steps,
        lost_bytes: layout.tail.map_or(0, |t| bytes.len() as u64 - t),
        truncated: layout.tail.is_some(),
        damage,
        chunks: layout.chunks,
    })
}

impl Collected {
    /// Moves complete episode `seq` out, with its place among the `/episode` messages.
    fn take_episode(&mut self, seq: u32) -> (usize, EpisodeRecord) {
        let (order, info) = self
            .infos
            .remove(&seq)
            .expect("a complete episode has its info");
        let s = self.steps.remove(&seq).unwrap_or_default();
        let poses = s
            .iter()
            .map(|(_, t)| self.tf.remove(&(info.env, *t)).unwrap_or_default())
            .collect();
        let (steps, log_times) = s.into_iter().unzip();
        (
            order,
            EpisodeRecord {
                info,
                steps,
                poses,
                log_times,
            },
        )
    }
}

/// Writes exactly the complete episodes of `path` (with its metadata) into a new, finished and
/// indexed file `out`: episodes in flight when the writer stopped, and episodes lost to
/// damage, are left out. Returns the scan of `path`, once the copy reads back clean with the
/// same episodes.
pub fn repair(path: &Path, out: &Path) -> Result<FileScan, ReadError> {
    let bytes = read_bytes(path)?;
    let scan = scan_layout(path, &bytes, open(path, &bytes)?)?;
    let file = std::fs::File::create_new(out)
        .map_err(|e| ReadError::Io(out.to_path_buf(), e.to_string()))?;
    // A copy that failed half-way is removed, never left looking like a recording.
    let written = write_copy(path, &bytes, &scan, file, out)
        .and_then(|()| scan_checked(out, scan.episodes.len()));
    if let Err(e) = written {
        let _ = std::fs::remove_file(out);
        return Err(e);
    }
    Ok(scan)
}

/// Writes the complete episodes of `scan` (of `path`, whose bytes are `bytes`) into `file`.
fn write_copy(
    path: &Path,
    bytes: &[u8],
    scan: &FileScan,
    file: std::fs::File,
    out: &Path,
) -> Result<(), ReadError> {
    let io = |e: String| ReadError::Io(out.to_path_buf(), e);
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
    let keep = Keep::new(scan);
    // A second walk: the first one's messages are gone into `scan`.
    let layout = open(path, bytes)?;
    let mut failed = None;
    layout
        .for_each_message(bytes, |m| {
            if keep.wants(m) {
                w.write(m).map_err(|e| {
                    failed = Some(e.to_string());
                    String::new()
                })?;
            }
            Ok(())
        })
        .map_err(|m| match failed.take() {
            Some(e) => io(e),
            None => ReadError::Malformed(path.to_path_buf(), m),
        })?;
    w.finish().map_err(|e| io(e.to_string()))?;
    Ok(())
}

/// The messages of the complete episodes of a scan: by (env, log time) per topic.
struct Keep {
    steps: BTreeSet<(u32, u64)>,
    episodes: BTreeSet<(u32, u64)>,
    scenes: BTreeSet<(u32, u64)>,
}

impl Keep {
    fn new(scan: &FileScan) -> Keep {
        let mut k = Keep {
            steps: BTreeSet::new(),
            episodes: BTreeSet::new(),
            scenes: BTreeSet::new(),
        };
        for e in &scan.episodes {
            let env = e.info.env;
            k.steps.extend(e.log_times.iter().map(|t| (env, *t)));
            k.episodes.insert((env, e.info.end_ns));
            k.scenes.insert((env, e.info.start_ns));
        }
        k
    }

    fn wants(&self, m: &mcap::Message) -> bool {
        let key = (m.sequence, m.log_time);
        match m.channel.topic.as_str() {
            TOPIC_STEP | TOPIC_TF => self.steps.contains(&key),
            TOPIC_EPISODE => self.episodes.contains(&key),
            TOPIC_SCENE => self.scenes.contains(&key),
            _ => false,
        }
    }
}

fn scan_checked(path: &Path, episodes: usize) -> Result<(), ReadError> {
    let s = scan(path)?;
    if s.truncated
        || s.incomplete_episodes > 0
        || !s.damage.is_empty()
        || s.episodes.len() != episodes
    {
        return Err(ReadError::Malformed(
            path.to_path_buf(),
            "the repaired copy is not clean".into(),
        ));
    }
    Ok(())
}
