//! The recorder: a handle on the stepping thread and a writer thread behind a channel.

use super::scene::{self, set_poses, transforms_template};
use super::{
    EPISODE_SCHEMA, EpisodeInfo, Event, METADATA_NAME, Outcome, RecordMode, Step, TOPIC_EPISODE,
    TOPIC_SCENE, TOPIC_STEP, TOPIC_TF,
};
use crossbeam::channel::{Receiver, Sender, bounded};
use foxglove::Encode;
use ganglion_common::env::{Env, StepOutcome};
use ganglion_common::robot::Pose3;
use mcap::records::{MessageHeader, Metadata};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{path}: {message}")]
    File { path: PathBuf, message: String },
    #[error("the recording thread stopped")]
    Stopped,
}

/// Where and what a recorder writes.
#[derive(Clone, Debug)]
pub struct RecorderConfig {
    /// The `episodes/` folder.
    pub dir: PathBuf,
    /// File name prefix: `actor` for training collectors, `eval` for `eval --record`.
    pub prefix: &'static str,
    pub actor: u32,
    pub incarnation: u32,
    pub mode: RecordMode,
    pub rotate_bytes: u64,
    /// Written into every file's metadata with the ganglion version.
    pub run_config: String,
}

/// The stepping thread's side of a recording.
pub struct Recorder {
    tx: Option<Sender<Event>>,
    thread: Option<JoinHandle<Result<(), RecordError>>>,
    /// Why the writer thread stopped early, reported once when it happened and by `finish`.
    failure: Option<RecordError>,
    mode: RecordMode,
    started: u64,
    recording: Vec<bool>,
    clock_ns: u64,
    step_ns: u64,
}

impl Recorder {
    /// A recorder for `n_envs` envs like `env`; it writes nothing until an episode begins.
    pub fn new(cfg: RecorderConfig, env: &dyn Env, n_envs: usize) -> Result<Self, RecordError> {
        std::fs::create_dir_all(&cfg.dir).map_err(|e| RecordError::File {
            path: cfg.dir.clone(),
            message: e.to_string(),
        })?;
        let (tx, rx) = bounded(1 << 16);
        let mode = cfg.mode;
        let files = Files {
            cfg,
            env_kind: env.kind().name().to_string(),
            obs: env.obs_set().name().to_string(),
            link_names: env.link_names(),
            open: Vec::new(),
            next_seq: 0,
            in_flight: vec![None; n_envs],
            tf: vec![None; n_envs],
        };
        let thread = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || files.run(rx))
            .map_err(|_| RecordError::Stopped)?;
        Ok(Recorder {
            tx: Some(tx),
            thread: Some(thread),
            failure: None,
            mode,
            started: 0,
            recording: vec![false; n_envs],
            clock_ns: 0,
            step_ns: super::step_ns(env.dt() as f64),
        })
    }

    fn send(&mut self, ev: Event) {
        if let Some(tx) = &self.tx
            && tx.send(ev).is_err()
        {
            // The writer thread stopped: say why now, and record nothing more.
            self.tx = None;
            let why = match self.thread.take().map(|t| t.join()) {
                Some(Ok(Err(e))) => e,
                _ => RecordError::Stopped,
            };
            eprintln!("recording stopped: {why}");
            self.failure = Some(why);
        }
    }

    /// Env `local` (global index `env`) starts an episode with `seed`.
    pub fn begin(&mut self, local: usize, env: u32, seed: u64, version: u64, e: &dyn Env) {
        self.started += 1;
        let on = match self.mode {
            RecordMode::None => false,
            RecordMode::All => true,
            RecordMode::Every(n) => (self.started - 1).is_multiple_of(n),
        };
        self.recording[local] = on && self.tx.is_some();
        if self.recording[local] {
            let t_ns = self.clock_ns;
            let scene = scene::scene(e.robot(), env, e.target(), t_ns);
            self.send(Event::Begin {
                local,
                env,
                seed,
                weights_version: version,
                t_ns,
                scene,
            });
        }
    }

    /// What env `local` looks like before its step, if its episode is recorded.
    pub fn capture(&self, local: usize, e: &dyn Env) -> Option<(Vec<f32>, Vec<Pose3>)> {
        self.recording[local].then(|| {
            let mut poses = Vec::new();
            e.link_poses(&mut poses);
            (e.obs().to_vec(), poses)
        })
    }

    /// Env `local` took `action` from the captured state and got `out`; ends the episode if
    /// `out` does.
    pub fn step(
        &mut self,
        local: usize,
        pre: Option<(Vec<f32>, Vec<Pose3>)>,
        action: &[f32],
        out: &StepOutcome,
    ) {
        let Some((obs, poses)) = pre else { return };
        let t_ns = self.clock_ns;
        let flags = [out.terminated && !out.diverged, out.truncated, out.diverged];
        self.send(Event::Step {
            local,
            t_ns,
            obs,
            action: action.to_vec(),
            reward: out.reward,
            flags,
            poses,
        });
        if out.done() {
            self.send(Event::End { local, t_ns });
            self.recording[local] = false;
        }
    }

    /// All envs took one step: the clock moves on.
    pub fn tick(&mut self) {
        self.clock_ns += self.step_ns;
    }

    /// Finishes every file (episodes in flight are dropped) and reports a writer failure.
    pub fn finish(&mut self) -> Result<(), RecordError> {
        self.tx = None;
        if let Some(e) = self.failure.take() {
            return Err(e);
        }
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(RecordError::Stopped),
            None => Ok(()),
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        let _ = self.finish();
    }
}

/// An episode being written.
#[derive(Clone)]
struct InFlight {
    file: usize,
    info: EpisodeInfo,
    slot: usize,
}

struct OpenFile {
    path: PathBuf,
    w: mcap::Writer<BufWriter<File>>,
    channels: [u16; 4],
    episodes: u32,
    in_flight: usize,
    closing: bool,
}

/// The writer thread's state.
struct Files {
    cfg: RecorderConfig,
    env_kind: String,
    obs: String,
    link_names: Vec<String>,
    open: Vec<OpenFile>,
    next_seq: u32,
    in_flight: Vec<Option<InFlight>>,
    /// The `/tf` message of each local env, refilled every step.
    tf: Vec<Option<foxglove::messages::FrameTransforms>>,
}

fn io_err(path: &Path) -> impl Fn(mcap::McapError) -> RecordError + '_ {
    move |e| RecordError::File {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

impl Files {
    fn run(mut self, rx: Receiver<Event>) -> Result<(), RecordError> {
        let mut buf = Vec::with_capacity(4096);
        for ev in rx {
            self.handle(ev, &mut buf)?;
        }
        for f in &mut self.open {
            f.w.finish().map_err(io_err(&f.path))?;
        }
        Ok(())
    }

    fn handle(&mut self, ev: Event, buf: &mut Vec<u8>) -> Result<(), RecordError> {
        match ev {
            Event::Begin {
                local,
                env,
                seed,
                weights_version,
                t_ns,
                scene,
            } => {
                let file = self.file_for_new_episode()?;
                let f = &mut self.open[file];
                let info = EpisodeInfo {
                    episode: f.episodes,
                    env_kind: self.env_kind.clone(),
                    obs: Some(self.obs.clone()),
                    env,
                    seed,
                    actor: self.cfg.actor,
                    incarnation: self.cfg.incarnation,
                    weights_version,
                    ret: 0.0,
                    length: 0,
                    outcome: Outcome::Truncated,
                    start_ns: t_ns,
                    end_ns: t_ns,
                };
                f.episodes += 1;
                f.in_flight += 1;
                buf.clear();
                scene.encode(buf).map_err(|e| RecordError::File {
                    path: f.path.clone(),
                    message: e.to_string(),
                })?;
                write(f, 3, env, t_ns, buf)?;
                self.tf[local] = None; // a local env may stand for another global env now
                self.in_flight[local] = Some(InFlight {
                    file,
                    info,
                    slot: local,
                });
            }
            Event::Step {
                local,
                t_ns,
                obs,
                action,
                reward,
                flags,
                poses,
            } => {
                let Some(in_flight) = self.in_flight[local].as_mut() else {
                    return Ok(());
                };
                let f = &mut self.open[in_flight.file];
                let env = in_flight.info.env;
                buf.clear();
                let names = &self.link_names;
                let tf = self.tf[local]
                    .get_or_insert_with(|| transforms_template(env, in_flight.slot, names));
                set_poses(tf, &poses, t_ns);
                tf.encode(buf).map_err(|e| RecordError::File {
                    path: f.path.clone(),
                    message: e.to_string(),
                })?;
                write(f, 2, env, t_ns, buf)?;
                let step = Step {
                    env,
                    episode: in_flight.info.episode,
                    t: in_flight.info.length,
                    obs,
                    action,
                    reward,
                    terminated: flags[0],
                    truncated: flags[1],
                    diverged: flags[2],
                };
                write(f, 1, env, t_ns, &step.to_bytes())?;
                in_flight.info.ret += reward as f64;
                in_flight.info.length += 1;
                in_flight.info.end_ns = t_ns;
                // Until the last step, whose flags decide, the outcome is a placeholder.
                in_flight.info.outcome =
                    Outcome::of(flags[0], flags[1], flags[2]).unwrap_or(Outcome::Truncated);
            }
            Event::End { local, t_ns } => {
                let Some(in_flight) = self.in_flight[local].take() else {
                    return Ok(());
                };
                let f = &mut self.open[in_flight.file];
                let json = serde_json::to_vec(&in_flight.info).expect("episode info serialises");
                write(f, 0, in_flight.info.env, t_ns, &json)?;
                // At most the episodes in flight are lost if the process dies now.
                f.w.flush().map_err(io_err(&f.path))?;
                f.in_flight -= 1;
                let size = std::fs::metadata(&f.path).map_or(0, |m| m.len());
                if size >= self.cfg.rotate_bytes {
                    f.closing = true;
                }
                self.close_finished()?;
            }
        }
        Ok(())
    }

    /// Finishes closing files without episodes in flight. Indices of episodes in flight stay
    /// valid because finished files are kept (only their writers are finished).
    fn close_finished(&mut self) -> Result<(), RecordError> {
        for f in &mut self.open {
            if f.closing && f.in_flight == 0 && f.episodes != u32::MAX {
                f.w.finish().map_err(io_err(&f.path))?;
                f.episodes = u32::MAX;
            }
        }
        Ok(())
    }

    fn file_for_new_episode(&mut self) -> Result<usize, RecordError> {
        if let Some(i) = self.open.iter().rposition(|f| !f.closing) {
            return Ok(i);
        }
        let f = self.create()?;
        self.open.push(f);
        Ok(self.open.len() - 1)
    }

    /// A new file `<prefix>-<id>-<incarnation>-<seq>.mcap`, never one that exists.
    fn create(&mut self) -> Result<OpenFile, RecordError> {
        let c = &self.cfg;
        let (path, file) = loop {
            let path = c.dir.join(format!(
                "{}-{}-{}-{:04}.mcap",
                c.prefix, c.actor, c.incarnation, self.next_seq
            ));
            self.next_seq += 1;
            match File::create_new(&path) {
                Ok(f) => break (path, f),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => {
                    return Err(RecordError::File {
                        path,
                        message: e.to_string(),
                    });
                }
            }
        };
        let p2 = path.clone();
        let err = io_err(&p2);
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            // Level 1: the writer threads share the two cores with the stepping threads.
            .compression_level(1)
            .chunk_size(Some(256 * 1024))
            .compression_threads(0)
            .create(BufWriter::new(file))
            .map_err(&err)?;
        // Metadata first: written after channels it would leave an empty chunk.
        let metadata = BTreeMap::from([
            (
                "ganglion_version".to_string(),
                ganglion_common::VERSION.to_string(),
            ),
            ("env".to_string(), self.env_kind.clone()),
            ("obs".to_string(), self.obs.clone()),
            ("actor".to_string(), c.actor.to_string()),
            ("incarnation".to_string(), c.incarnation.to_string()),
            ("links".to_string(), self.link_names.join(",")),
            ("config".to_string(), c.run_config.clone()),
        ]);
        w.write_metadata(&Metadata {
            name: METADATA_NAME.into(),
            metadata,
        })
        .map_err(&err)?;
        let episode = w
            .add_schema("ganglion.Episode", "jsonschema", EPISODE_SCHEMA.as_bytes())
            .map_err(&err)?;
        let channel = |w: &mut mcap::Writer<_>,
                       schema: Option<foxglove::Schema>,
                       sid: Option<u16>,
                       topic: &str,
                       enc: &str| {
            let sid = match (sid, schema) {
                (Some(id), _) => id,
                (None, Some(s)) => w.add_schema(&s.name, &s.encoding, &s.data)?,
                (None, None) => 0,
            };
            w.add_channel(sid, topic, enc, &BTreeMap::new())
        };
        let ch_episode =
            channel(&mut w, None, Some(episode), TOPIC_EPISODE, "json").map_err(&err)?;
        let ch_step =
            channel(&mut w, Step::get_schema(), None, TOPIC_STEP, "protobuf").map_err(&err)?;
        let ch_tf = channel(
            &mut w,
            foxglove::messages::FrameTransforms::get_schema(),
            None,
            TOPIC_TF,
            "protobuf",
        )
        .map_err(&err)?;
        let ch_scene = channel(
            &mut w,
            foxglove::messages::SceneUpdate::get_schema(),
            None,
            TOPIC_SCENE,
            "protobuf",
        )
        .map_err(&err)?;
        Ok(OpenFile {
            path,
            w,
            channels: [ch_episode, ch_step, ch_tf, ch_scene],
            episodes: 0,
            in_flight: 0,
            closing: false,
        })
    }
}

/// Writes one message on channel `which` (episode, step, tf, scene); `sequence` holds the
/// global env index, so readers can tell the envs of a file apart without decoding.
fn write(
    f: &mut OpenFile,
    which: usize,
    env: u32,
    t_ns: u64,
    data: &[u8],
) -> Result<(), RecordError> {
    let header = MessageHeader {
        channel_id: f.channels[which],
        sequence: env,
        log_time: t_ns,
        publish_time: t_ns,
    };
    f.w.write_to_known_channel(&header, data)
        .map_err(io_err(&f.path))
}
