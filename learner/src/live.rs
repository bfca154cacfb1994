//! `--live [ADDR:]PORT`: a Foxglove WebSocket server in the learner process that shows one env
//! of the run as it trains (`/tf`, `/scene`, `/episode`, `/step`, as the MCAP writer writes
//! them) and the run's progress (`/metrics`).
//!
//! How env G's frames reach the learner: they are simulated again. An episode depends only on
//! its seed and its actions, and each batch holds env G's actions, while the tracker's cursor
//! says where env G stood when the batch began. So the training thread hands the viewer
//! thread the cursor and env G's actions through a bounded channel (`try_send`: when the
//! viewer is behind, the batch is skipped and the viewer catches up from the next cursor), and
//! the viewer steps its own copy of env G at real time. Training never waits on the viewer,
//! and the view works with any number of actors and with recording off. A slow client loses
//! messages in the server's own bounded queue.

use crossbeam::channel::{Receiver, Sender, bounded};
use foxglove::messages::{FrameTransforms, SceneUpdate};
use foxglove::{Channel, Context, RawChannel, Schema, WebSocketServer, WebSocketServerHandle};
use ganglion_common::env::{Env, EnvSpec};
use ganglion_common::robot::Pose3;
use ganglion_record::{self as record, EpisodeInfo, Outcome, Step, scene};
use ganglion_rollout::episode::{EnvCursor, EnvTracker};
use ganglion_rollout::{Rollout, episode_seed};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// The live view's flags (train and eval).
#[derive(clap::Args, Clone, Debug, Default)]
pub struct LiveArgs {
    /// Serve a live Foxglove view on [ADDR:]PORT (ADDR defaults to 127.0.0.1): env
    /// --live-env's /tf, /scene, /episode and /step, and /metrics. Off by default.
    #[arg(long, value_name = "[ADDR:]PORT")]
    pub live: Option<String>,
    /// The env the live view shows (global index).
    #[arg(long, default_value_t = 0)]
    pub live_env: usize,
}

/// Whether `host` names this machine only: `localhost`, or a loopback IP address.
pub fn is_loopback(host: &str) -> bool {
    host == "localhost"
        || host
            .trim_matches(['[', ']'])
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

/// `[ADDR:]PORT` as host and port.
pub fn parse_addr(s: &str) -> anyhow::Result<(String, u16)> {
    let (host, port) = match s.rsplit_once(':') {
        Some((h, p)) => (h.trim_matches(['[', ']']).to_string(), p),
        None => ("127.0.0.1".to_string(), s),
    };
    let port = port
        .parse::<u16>()
        .map_err(|_| anyhow::anyhow!("--live {s}: `{port}` is not a port (0-65535)"))?;
    anyhow::ensure!(!host.is_empty(), "--live {s}: empty address");
    Ok((host, port))
}

/// Where a frame's actions start from.
enum Start {
    /// Env G's cursor when the batch began (its restart, episode and actions so far).
    Cursor(EnvCursor),
    /// A whole episode reset with `seed` (eval), numbered `episode`.
    Seed { seed: u64, episode: u64 },
}

/// One iteration (or one eval episode) as the viewer sees it.
pub struct Frame {
    start: Start,
    /// Env G's actions in the batch, `n_act` per step.
    actions: Vec<f32>,
    version: u64,
    metrics: Metrics,
}

/// The `/metrics` message.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Metrics {
    pub iteration: u64,
    pub step: u64,
    pub steps_per_s: f64,
    /// Mean return of the episodes that ended in the iteration (`null` if none did).
    pub mean_return: Option<f64>,
}

impl Metrics {
    pub fn of(row: &ganglion_common::metrics::MetricsRow) -> Self {
        Metrics {
            iteration: row.iteration,
            step: row.step,
            steps_per_s: row.steps_per_s,
            mean_return: row.mean_return.is_finite().then_some(row.mean_return),
        }
    }
}

const METRICS_SCHEMA: &str = r#"{"type":"object","properties":{"iteration":{"type":"integer"},"step":{"type":"integer"},"steps_per_s":{"type":"number"},"mean_return":{"type":["number","null"]}}}"#;

/// The running live view: the server and the viewer thread.
pub struct Live {
    tx: Option<Sender<Frame>>,
    thread: Option<JoinHandle<()>>,
    server: Option<WebSocketServerHandle>,
    /// The server and the channels hold the context weakly.
    _ctx: Arc<Context>,
    env: usize,
    n_act: usize,
}

impl Live {
    /// Starts the server on `addr` and the viewer of env `g` of a run of `n_envs` envs.
    pub fn start(
        args: &LiveArgs,
        spec: EnvSpec,
        run_seed: u64,
        n_envs: usize,
    ) -> anyhow::Result<Option<Self>> {
        let Some(addr) = &args.live else {
            return Ok(None);
        };
        let g = args.live_env;
        anyhow::ensure!(
            g < n_envs,
            "--live-env {g}: the run has {n_envs} envs (0..{n_envs})"
        );
        let (host, port) = parse_addr(addr)?;
        if !is_loopback(&host) {
            eprintln!(
                "warning: --live {addr}: the live view is unauthenticated and unencrypted; anyone who can reach {host}:{port} can watch the run (it accepts nothing from its clients)"
            );
        }
        let ctx = Context::new();
        let channels = Channels::new(&ctx)?;
        // Watch-only: no capability is advertised (no client publishing, parameters,
        // services or assets), so nothing a client sends reaches the run.
        let server = WebSocketServer::new()
            .name("ganglion")
            .capabilities(std::iter::empty::<foxglove::websocket::Capability>())
            .bind(host.clone(), port)
            .context(&ctx)
            .start_blocking()
            .map_err(|e| anyhow::anyhow!("--live {addr}: cannot serve on {host}:{port}: {e}"))?;
        eprintln!(
            "live view: ws://{host}:{} (Foxglove: open connection, Foxglove WebSocket)",
            server.port()
        );
        let (tx, rx) = bounded(1);
        let env = spec.make();
        let n_act = env.action_dim();
        let viewer = Viewer::new(env, run_seed, g, channels);
        let thread = std::thread::Builder::new()
            .name("live-view".into())
            .spawn(move || viewer.run(rx))
            .map_err(|e| anyhow::anyhow!("cannot start the live view thread: {e}"))?;
        Ok(Some(Live {
            tx: Some(tx),
            thread: Some(thread),
            server: Some(server),
            _ctx: ctx,
            env: g,
            n_act,
        }))
    }

    /// What the viewer needs of a batch: env G's cursor at the batch's start (call before the
    /// tracker moves through the batch) and its actions.
    pub fn frame(&self, tracker: &EnvTracker, rollout: &Rollout, version: u64) -> Frame {
        let (g, a) = (self.env, self.n_act);
        let n = rollout.shape.n_steps;
        let first = rollout.idx(g, 0) * a;
        Frame {
            start: Start::Cursor(tracker.cursors[g].clone()),
            actions: rollout.actions()[first..first + n * a].to_vec(),
            version,
            metrics: Metrics::default(),
        }
    }

    /// The env the view shows.
    pub fn env(&self) -> usize {
        self.env
    }

    /// An eval episode: reset with `seed`, then `actions`.
    pub fn episode(seed: u64, episode: u64, actions: Vec<f32>, version: u64) -> Frame {
        Frame {
            start: Start::Seed { seed, episode },
            actions,
            version,
            metrics: Metrics::default(),
        }
    }

    /// Hands the viewer a frame with the iteration's metrics; dropped if the viewer is busy.
    pub fn offer(&self, mut frame: Frame, metrics: Metrics) {
        frame.metrics = metrics;
        if let Some(tx) = &self.tx {
            let _ = tx.try_send(frame);
        }
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        if let Some(s) = self.server.take() {
            s.stop().wait_blocking();
        }
    }
}

struct Channels {
    tf: Channel<FrameTransforms>,
    scene: Channel<SceneUpdate>,
    step: Channel<Step>,
    episode: Arc<RawChannel>,
    metrics: Arc<RawChannel>,
}

impl Channels {
    fn new(ctx: &Arc<Context>) -> anyhow::Result<Self> {
        let json = |topic: &str, name: &str, schema: &'static str| {
            ctx.channel_builder(topic)
                .message_encoding("json")
                .schema(Schema::new(name, "jsonschema", schema.as_bytes()))
                .build_raw()
                .map_err(|e| anyhow::anyhow!("live view channel {topic}: {e}"))
        };
        Ok(Channels {
            tf: ctx.channel_builder(record::TOPIC_TF).build(),
            scene: ctx.channel_builder(record::TOPIC_SCENE).build(),
            step: ctx.channel_builder(record::TOPIC_STEP).build(),
            episode: json(
                record::TOPIC_EPISODE,
                "ganglion.Episode",
                record::EPISODE_SCHEMA,
            )?,
            metrics: json("/metrics", "ganglion.Metrics", METRICS_SCHEMA)?,
        })
    }
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// The viewer thread's copy of env G and where it stands.
struct Viewer {
    env: Box<dyn Env>,
    run_seed: u64,
    g: usize,
    out: Channels,
    /// Env G's place: restart, episode and steps taken in it (`None`: not in sync).
    at: Option<(u32, u64, usize)>,
    episode: EpisodeInfo,
    tf: FrameTransforms,
    poses: Vec<Pose3>,
    /// Time between the last two batches.
    interval: Duration,
    /// Playing a seeded (eval) episode, which ends the frame.
    seeded: bool,
}

impl Viewer {
    fn new(env: Box<dyn Env>, run_seed: u64, g: usize, out: Channels) -> Self {
        let tf = scene::transforms_template(g as u32, 0, &env.link_names());
        let episode = EpisodeInfo {
            episode: 0,
            env_kind: env.kind().name().to_string(),
            obs: Some(env.obs_set().name().to_string()),
            env: g as u32,
            seed: 0,
            actor: 0,
            incarnation: 0,
            weights_version: 0,
            ret: 0.0,
            length: 0,
            outcome: Outcome::Truncated,
            start_ns: 0,
            end_ns: 0,
        };
        Viewer {
            env,
            run_seed,
            g,
            out,
            at: None,
            episode,
            tf,
            poses: Vec::new(),
            interval: Duration::from_secs(1),
            seeded: false,
        }
    }

    fn run(mut self, rx: Receiver<Frame>) {
        lowest_priority();
        let mut last = Instant::now();
        while let Ok(frame) = rx.recv() {
            self.interval = last.elapsed();
            last = Instant::now();
            self.play(&frame, &rx);
        }
    }

    /// Brings env G to the frame's cursor (replaying its episode silently if the viewer is
    /// not there), then steps through the frame's actions at real time, publishing each step,
    /// until the frame ends or a newer one waits.
    fn play(&mut self, f: &Frame, rx: &Receiver<Frame>) {
        if let Ok(m) = serde_json::to_vec(&f.metrics) {
            self.out.metrics.log(&m);
        }
        let a = self.env.action_dim();
        match &f.start {
            Start::Cursor(c) => {
                let here = Some((c.restart, c.episode, c.actions.len() / a));
                if self.at != here && !self.sync(c, f.version) {
                    return;
                }
            }
            Start::Seed { seed, episode } => {
                self.begin_seeded(*seed, 0, *episode, f.version);
                // The next eval episode is not this env's to know.
                self.seeded = true;
            }
        }
        // Real time, or faster when batches come faster than env G's steps would play.
        let n = (f.actions.len() / a).max(1) as u32;
        let dt = Duration::from_secs_f64(f64::from(self.env.dt())).min(self.interval / n);
        for act in f.actions.chunks(a) {
            if !rx.is_empty() {
                // A newer batch waits: this one is old news.
                self.at = None;
                return;
            }
            if !self.step(act, f.version) {
                self.at = None;
                return;
            }
            std::thread::sleep(dt);
        }
    }

    /// Resets env G to the cursor's episode and replays its actions; false if they do not
    /// replay (the cursor is not env G's).
    fn sync(&mut self, c: &EnvCursor, version: u64) -> bool {
        self.seeded = false;
        self.begin(c.restart, c.episode, version);
        let a = self.env.action_dim();
        for act in c.actions.chunks(a) {
            match self.env.step(act) {
                Ok(out) if !out.done() => self.episode.ret += f64::from(out.reward),
                _ => return false,
            }
        }
        self.episode.length = (c.actions.len() / a) as u32;
        self.at = Some((c.restart, c.episode, c.actions.len() / a));
        true
    }

    fn begin(&mut self, restart: u32, episode: u64, version: u64) {
        let seed = episode_seed(self.run_seed, self.g, restart, episode);
        self.begin_seeded(seed, restart, episode, version);
    }

    fn begin_seeded(&mut self, seed: u64, restart: u32, episode: u64, version: u64) {
        self.env.reset(seed);
        let t = now_ns();
        self.episode.episode = episode as u32;
        self.episode.seed = seed;
        self.episode.incarnation = restart;
        self.episode.weights_version = version;
        self.episode.ret = 0.0;
        self.episode.length = 0;
        self.episode.start_ns = t;
        self.at = Some((restart, episode, 0));
        let s = scene::scene(self.env.robot(), self.g as u32, self.env.target(), t);
        self.out.scene.log(&s);
    }

    /// One step of env G, published; at an episode's end, `/episode` and the next episode.
    fn step(&mut self, act: &[f32], version: u64) -> bool {
        let Some((restart, episode, t)) = self.at else {
            return false;
        };
        let now = now_ns();
        self.env.link_poses(&mut self.poses);
        scene::set_poses(&mut self.tf, &self.poses, now);
        self.out.tf.log(&self.tf);
        let obs = self.env.obs().to_vec();
        let Ok(out) = self.env.step(act) else {
            return false;
        };
        self.out.step.log(&Step {
            env: self.g as u32,
            episode: episode as u32,
            t: t as u32,
            obs,
            action: act.to_vec(),
            reward: out.reward,
            terminated: out.terminated && !out.diverged,
            truncated: out.truncated,
            diverged: out.diverged,
        });
        self.episode.ret += f64::from(out.reward);
        self.episode.length += 1;
        self.at = Some((restart, episode, t + 1));
        if let Some(outcome) = out.ending() {
            self.episode.outcome = outcome;
            self.episode.end_ns = now;
            if let Ok(m) = serde_json::to_vec(&self.episode) {
                self.out.episode.log(&m);
            }
            if self.seeded {
                self.at = None;
                return false;
            }
            self.begin(restart, episode + 1, version);
        }
        true
    }
}

/// Gives the calling thread the lowest CPU priority (nice 19; on Linux, nice is per thread), so
/// the viewer runs on what training leaves idle and never takes a core from it.
fn lowest_priority() {
    // SAFETY: gettid and setpriority on this thread only; a failure leaves it as it was.
    unsafe {
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        libc::setpriority(libc::PRIO_PROCESS, tid, 19);
    }
}

#[cfg(test)]
mod tests {
    use super::is_loopback;

    #[test]
    fn only_loopback_hosts_count_as_this_machine() {
        for host in ["127.0.0.1", "127.1.2.3", "localhost", "::1", "[::1]"] {
            assert!(is_loopback(host), "{host}");
        }
        for host in ["0.0.0.0", "10.0.0.2", "::", "example.org", "192.168.1.1"] {
            assert!(!is_loopback(host), "{host}");
        }
    }
}
