//! Every episode to MCAP: what the actors (and `eval --record`) write, and how it is read back.
//!
//! An [`Recorder`] takes episodes from the stepping thread over a crossbeam channel and a
//! writer thread encodes, compresses (zstd chunks) and writes them, so recording costs the
//! stepping thread one copy per step. Files are
//! `<dir>/actor-<id>-<incarnation>-<seq>.mcap`, rotated by size, never overwritten, flushed at
//! every episode's end. Channels:
//! - `/episode` (JSON): env, seed, actor, weights version, return, length, outcome, start and
//!   end time;
//! - `/step` (protobuf, [`Step`]): raw observation, unclipped action, reward, flags;
//! - `/tf` (`foxglove.FrameTransforms`): every link's pose, frames `env<g>/<link>`;
//! - `/scene` (`foxglove.SceneUpdate`): the link shapes and the pr2 target, once per episode.
//!
//! Time is simulated time: the file's clock advances one env step per group step and runs on
//! across episodes and iterations, so log times are monotonic within a file.

mod damage;
mod layout;
mod parse;
mod read;
pub mod scene;
mod step;
mod writer;

pub use damage::{Damage, LostEpisode};
pub use read::{EpisodeRecord, FileScan, ReadError, repair, scan};
pub use step::Step;
pub use writer::{RecordError, Recorder, RecorderConfig};

use ganglion_common::robot::Pose3;
use serde::{Deserialize, Serialize};

pub const TOPIC_EPISODE: &str = "/episode";
pub const TOPIC_STEP: &str = "/step";
pub const TOPIC_TF: &str = "/tf";
pub const TOPIC_SCENE: &str = "/scene";
/// Metadata record name holding the run's config and the ganglion version.
pub const METADATA_NAME: &str = "ganglion";
pub use ganglion_common::run::{DEFAULT_ROTATE_BYTES, RecordMode};
use ganglion_common::run::{RunError, RunSection};
use std::path::Path;

pub use ganglion_common::env::Outcome;

/// The `/episode` message, written when an episode ends.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeInfo {
    /// Sequence number within the file; `/step` messages carry it.
    pub episode: u32,
    pub env_kind: String,
    /// The env's observation set; absent in recordings made before sets existed, which used
    /// the task's default.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub obs: Option<String>,
    /// Global env index.
    pub env: u32,
    pub seed: u64,
    pub actor: u32,
    pub incarnation: u32,
    pub weights_version: u64,
    /// Sum of the raw rewards.
    pub ret: f64,
    pub length: u32,
    pub outcome: Outcome,
    /// Log time of the first and the last step, ns.
    pub start_ns: u64,
    pub end_ns: u64,
}

pub const EPISODE_SCHEMA: &str = r#"{"type":"object","properties":{"episode":{"type":"integer"},"env_kind":{"type":"string"},"obs":{"type":"string"},"env":{"type":"integer"},"seed":{"type":"integer"},"actor":{"type":"integer"},"incarnation":{"type":"integer"},"weights_version":{"type":"integer"},"ret":{"type":"number"},"length":{"type":"integer"},"outcome":{"type":"string","enum":["terminated","truncated","diverged"]},"start_ns":{"type":"integer"},"end_ns":{"type":"integer"}}}"#;

/// What the stepping thread hands the writer thread.
pub(crate) enum Event {
    Begin {
        local: usize,
        env: u32,
        seed: u64,
        weights_version: u64,
        t_ns: u64,
        scene: foxglove::messages::SceneUpdate,
    },
    Step {
        local: usize,
        t_ns: u64,
        obs: Vec<f32>,
        action: Vec<f32>,
        reward: f32,
        flags: [bool; 3],
        poses: Vec<Pose3>,
    },
    End {
        local: usize,
        t_ns: u64,
    },
}

/// ns per env step (frame skip × physics dt).
pub fn step_ns(dt_env_s: f64) -> u64 {
    (dt_env_s * 1e9).round() as u64
}

/// The recorder of collector `actor` (incarnation `incarnation`) of the run in `dir`, or
/// `None` when the run records nothing.
pub fn for_run(
    run: &RunSection,
    dir: &Path,
    actor: u32,
    incarnation: u32,
    env: &dyn ganglion_common::env::Env,
    n_envs: usize,
) -> Result<Option<Recorder>, RunError> {
    let mode = run.record;
    if mode == RecordMode::None {
        return Ok(None);
    }
    let cfg = RecorderConfig {
        dir: dir.join("episodes"),
        prefix: "actor",
        actor,
        incarnation,
        mode,
        rotate_bytes: run.rotate_mib.max(1) << 20,
        run_config: std::fs::read_to_string(dir.join("config.toml")).unwrap_or_default(),
    };
    Recorder::new(cfg, env, n_envs)
        .map(Some)
        .map_err(|e| RunError::File {
            path: dir.join("episodes"),
            message: e.to_string(),
        })
}
