//! ganglion-actor: the actor process, which simulates robots and runs policy inference.
//!
//! `ganglion-learner train --actors N` starts N of these, one per slot. Each steps its slot's
//! envs with the newest weights it receives over iceoryx2, writes the rollout straight into a
//! loaned shared-memory sample and sends it to the learner. It exits when the learner says
//! stop, when the learner's node dies or falls silent, or when its parent dies.
//!
//! With `train --spawn none` the learner starts no actors; start one per slot by hand with
//! `ganglion-actor --run-dir D --actor-id K`. On another host, `train --listen tls/ADDR:PORT`
//! and `ganglion-actor --connect tls/HOST:PORT --tls DIR/actor-K --actor-id K` (`join.rs`):
//! the actor needs no run folder, since it learns the run over iceoryx2's Zenoh link.

mod join;

use clap::Parser;
use ganglion_common::checkpoint;
use ganglion_common::env::EnvSpec;
use ganglion_common::policy::Policy;
use ganglion_common::run::{PipelineFile, RunFile, RunSection};
use ganglion_common::signals;
use ganglion_rollout::episode::{EnvCursor, EnvTracker};
use ganglion_rollout::{EnvGroup, RolloutMut, RolloutShape, Section};
use ganglion_wire::{self as wire, RolloutHeader};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "ganglion-actor",
    version,
    about = "Actor process of a ganglion training run: simulates its slot's envs and sends rollouts",
    long_about = "Actor process of a ganglion training run. `ganglion-learner train --actors N` \
starts these itself. With `train --spawn none` it starts none and waits: run \
`ganglion-actor --run-dir D --actor-id K` once per slot K in 0..N, in other terminals. A \
hand-started actor for a slot whose actor died takes its place. On another host, \
`ganglion-actor --connect tls/HOST:PORT --tls DIR/actor-K --actor-id K` joins a \
`train --listen tls/ADDR:PORT --tls DIR/learner`, with the certificates of \
`ganglion-learner keys --out DIR`."
)]
struct Cli {
    /// The run folder of a running `ganglion-learner train` on this host.
    #[arg(long, required_unless_present = "connect", conflicts_with = "connect")]
    run_dir: Option<PathBuf>,
    /// Join the learner of `train --listen` at tls/HOST:PORT (with --tls) or tcp/HOST:PORT
    /// over the network (retrying for 30 s, so it may start first); it sends the run's config
    /// and cursors.
    #[arg(long, value_name = "tls/HOST:PORT")]
    connect: Option<String>,
    /// This actor's certificate folder for a tls/ --connect: DIR/actor-K of
    /// `ganglion-learner keys --out DIR` (ca.pem, cert.pem, key.pem).
    #[arg(long, value_name = "DIR", requires = "connect")]
    tls: Option<PathBuf>,
    /// Allow a plain tcp/ --connect off loopback: unencrypted and unauthenticated.
    #[arg(long, requires = "connect")]
    insecure_network: bool,
    /// This actor's slot, 0..actors; it steps global envs slot·E .. (slot+1)·E.
    #[arg(long)]
    actor_id: u32,
    /// Which start of this slot this is (set by the learner; a hand-started actor takes a
    /// fresh one from the clock).
    #[arg(long)]
    incarnation: Option<u32>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    signals::install();
    match run(cli) {
        Ok(Exit::Done) => ExitCode::SUCCESS,
        // Recordings are finished (the actor was dropped) before the process exits.
        Ok(Exit::Restart) => ExitCode::from(wire::RESTART_EXIT_CODE),
        Err(e) => {
            eprintln!("ganglion-actor: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// How the actor ends when nothing went wrong.
pub enum Exit {
    /// The learner said stop, or a signal came.
    Done,
    /// The learner told this actor to restart.
    Restart,
}

fn run(cli: Cli) -> anyhow::Result<Exit> {
    if let Some(ppid) = std::env::var("GANGLION_PARENT_PID")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        anyhow::ensure!(
            signals::die_with_parent(ppid),
            "the learner exited before this actor started"
        );
    }
    match (&cli.connect, &cli.run_dir) {
        (Some(at), _) => {
            let (at, tls) =
                wire::TlsFiles::link("--connect", at, cli.tls.as_deref(), cli.insecure_network)?;
            join::run(&at, tls.as_ref(), cli.actor_id)
        }
        (None, Some(dir)) => local(dir, cli.actor_id, cli.incarnation),
        (None, None) => anyhow::bail!("give --run-dir D (this host) or --connect tls/HOST:PORT"),
    }
}

/// An actor of a learner on this host: the run folder says everything.
fn local(dir: &Path, slot: u32, incarnation: Option<u32>) -> anyhow::Result<Exit> {
    let run = RunFile::read(dir)?.run;
    let pipe = PipelineFile::read(dir)?;
    let incarnation = incarnation.unwrap_or_else(clock_incarnation);
    let resume = pipe.resume_from.as_deref().map(Restore::Checkpoint);
    let mut actor = Actor::new(&run, slot, incarnation, pipe.run_id, resume, Some(dir))?;
    let mut link = wire::ActorLink::open(
        &actor.run_id,
        (slot, run.actors),
        actor.rollout_len(),
        incarnation,
        wire::Reach::Local,
    )?;
    actor.serve(&mut link)
}

/// Where a resumed start's first actor finds its envs' cursors.
pub enum Restore<'a> {
    Checkpoint(&'a Path),
    /// The run's cursors in global env order (sent by the learner over the link).
    Cursors(&'a [EnvCursor]),
}

impl Actor {
    /// The actor of `slot` as `incarnation`; `resume` if the learner start resumed; it records
    /// into `record_dir`'s run folder if it has one and the run records.
    pub fn new(
        run: &RunSection,
        slot: u32,
        incarnation: u32,
        run_id: String,
        resume: Option<Restore>,
        record_dir: Option<&Path>,
    ) -> anyhow::Result<Self> {
        anyhow::ensure!(
            run.actors > 0 && (slot as usize) < run.actors,
            "--actor-id {slot}: this run has {} actor slots",
            run.actors
        );
        let kind: EnvSpec = run.env_spec().map_err(anyhow::Error::msg)?;
        let spec = run.spec();
        let env = kind.make();
        let policy =
            Policy::for_env(spec, &*env).map_err(|e| anyhow::anyhow!("config.toml: {e}"))?;
        let e = run.envs_per_actor();
        let first_env = slot as usize * e;
        let restore = |cursors: &[EnvCursor]| {
            EnvGroup::restore(kind, run.seed, first_env, cursors).map_err(anyhow::Error::msg)
        };
        let group = match (wire::env_start(incarnation, resume.is_some()), resume) {
            // The first actor of a resumed start puts its envs back where the checkpoint says.
            (wire::EnvStart::Restore, Some(Restore::Checkpoint(ck))) => {
                let ck = checkpoint::load(ck, &policy.layout, policy.obs_dim)?;
                let tracker = EnvTracker::load(&ck, run.envs, env.action_dim(), policy.obs_dim)?;
                Some(restore(&tracker.cursors[first_env..first_env + e])?)
            }
            (wire::EnvStart::Restore, Some(Restore::Cursors(all))) => {
                let cursors = all.get(first_env..first_env + e).ok_or_else(|| {
                    anyhow::anyhow!(
                        "the learner sent {} env cursors, this run has {}",
                        all.len(),
                        run.envs
                    )
                })?;
                Some(restore(cursors)?)
            }
            (wire::EnvStart::Fresh, _) => Some(EnvGroup::new(kind, run.seed, first_env, e)),
            // A later actor of the slot: its envs come with the learner's handover.
            (wire::EnvStart::Handover, _) => None,
            (wire::EnvStart::Restore, None) => anyhow::bail!("nothing to restore the envs from"),
        };
        let recorder = match record_dir {
            Some(dir) => ganglion_record::for_run(run, dir, slot, incarnation, env.as_ref(), e)?,
            None => None,
        };
        let mut envs = Envs {
            kind,
            seed: run.seed,
            n: e,
            n_act: env.action_dim(),
            group: None,
            recorder,
        };
        if let Some(g) = group {
            envs.set(g);
        }
        Ok(Actor {
            slot,
            incarnation,
            first_env,
            n_steps: run.steps_per_env,
            run_id,
            policy,
            envs,
        })
    }

    /// Floats in one of this actor's rollouts.
    pub fn rollout_len(&self) -> usize {
        self.shape().len()
    }

    fn shape(&self) -> RolloutShape {
        RolloutShape {
            n_envs: self.envs.n,
            n_steps: self.n_steps,
            obs_dim: self.policy.obs_dim,
            n_act: self.envs.n_act,
        }
    }
}

/// The actor's envs: built at once, or (a later actor of the slot) from the learner's
/// handover, with the recorder that waits for them.
struct Envs {
    kind: EnvSpec,
    seed: u64,
    n: usize,
    n_act: usize,
    group: Option<EnvGroup>,
    recorder: Option<ganglion_record::Recorder>,
}

impl Envs {
    fn set(&mut self, mut g: EnvGroup) {
        if let Some(rec) = self.recorder.take() {
            g.set_recorder(rec);
        }
        self.group = Some(g);
    }
}

impl Drop for Actor {
    fn drop(&mut self) {
        if let Some(g) = &mut self.envs.group
            && let Err(e) = g.finish_recording()
        {
            eprintln!("ganglion-actor {}: recording: {e}", self.slot);
        }
    }
}

/// Seconds since 2025 plus 2^20, above the learner-assigned incarnations of early starts, and
/// never the first incarnation of a start (those restore or replay the in-process streams).
fn clock_incarnation() -> u32 {
    let s = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let inc = (s.saturating_sub(1_735_689_600) as u32).saturating_add(1 << 20);
    if inc.is_multiple_of(wire::INCARNATIONS_PER_START) {
        inc + 1
    } else {
        inc
    }
}

pub struct Actor {
    slot: u32,
    incarnation: u32,
    first_env: usize,
    n_steps: usize,
    run_id: String,
    policy: Policy,
    envs: Envs,
}

impl Actor {
    /// Collects a rollout for every newer weights version the link brings, until the learner
    /// says stop or restart.
    pub fn serve(&mut self, link: &mut wire::ActorLink) -> anyhow::Result<Exit> {
        let shape = self.shape();
        let tag = link.tag();
        let mut done_version: Option<u64> = None;
        let fault = FaultPoint::from_env(self.slot, self.incarnation)?;
        let mut sent: u32 = 0;
        // Weights this actor cannot collect yet: it waits for its envs' handover.
        let mut held: Option<wire::Weights> = None;
        loop {
            match link.wait()? {
                wire::Heard::Restart => {
                    eprintln!(
                        "ganglion-actor {}: the learner refused a rollout of this actor (incarnation {}); exiting for a new actor to take the slot from the learner's cursors",
                        self.slot, self.incarnation
                    );
                    return Ok(Exit::Restart);
                }
                wire::Heard::Stop => return Ok(Exit::Done),
                wire::Heard::Nothing if signals::stop_requested() => return Ok(Exit::Done),
                wire::Heard::Nothing => {}
            }
            if let Some(w) = link.newest_weights()? {
                held = Some(w);
            }
            let Some(sample) = held.take() else {
                continue;
            };
            let h = *sample.header();
            if done_version.is_some_and(|v| h.version <= v) {
                continue;
            }
            if self.envs.group.is_none() && !self.take_handover(link, h.version)? {
                held = Some(sample);
                continue;
            }
            let Some(mut out) = self.collect(link, &sample, shape)? else {
                continue;
            };
            drop(sample);
            fault.perturb(sent + 1, shape, out.payload_mut());
            let header = RolloutHeader::new(
                tag,
                self.slot,
                (self.incarnation, sent),
                h.version,
                self.first_env,
                shape,
            );
            fault.before_send(sent + 1);
            let reached = if fault.loses(sent + 1) {
                link.lose_rollout(out, header);
                1
            } else {
                link.send_rollout(out, header)?
            };
            sent += 1;
            fault.after_send(sent);
            if reached == 0 {
                eprintln!(
                    "ganglion-actor {}: rollout for version {} reached no learner",
                    self.slot, h.version
                );
            }
            done_version = Some(h.version);
        }
    }

    /// Takes this actor's envs from the learner's handover for weights `version`; false while
    /// it has not come.
    fn take_handover(&mut self, link: &mut wire::ActorLink, version: u64) -> anyhow::Result<bool> {
        let (first, n, a) = (self.first_env, self.envs.n, self.envs.n_act);
        let Some(cursors) = link.handover(version, first, n, a)? else {
            return Ok(false);
        };
        let g = EnvGroup::restore(self.envs.kind, self.envs.seed, first, &cursors)
            .map_err(anyhow::Error::msg)?;
        self.envs.set(g);
        Ok(true)
    }

    /// One rollout of this actor's envs with `sample`'s weights, in a loaned rollout sample;
    /// none for weights that fail their checks (logged).
    fn collect(
        &mut self,
        link: &wire::ActorLink,
        sample: &wire::Weights,
        shape: RolloutShape,
    ) -> anyhow::Result<Option<wire::RolloutLoan>> {
        let h = *sample.header();
        let (n_params, n_norm) = (self.policy.num_params(), self.policy.obs_dim);
        let (params, norm) = match h.open(link.tag(), n_params, n_norm, sample.payload()) {
            Ok(x) => x,
            Err(e) => {
                eprintln!(
                    "ganglion-actor {}: dropped weights version {}: {e}",
                    self.slot, h.version
                );
                return Ok(None);
            }
        };
        let Some(group) = self.envs.group.as_mut() else {
            return Ok(None);
        };
        let mut out = link.loan_rollout()?;
        let view = RolloutMut::new(shape, out.payload_mut());
        group.collect_into(&self.policy, params, &norm, h.version, view);
        Ok(Some(out))
    }
}

/// Test-only faults, from `GANGLION_FAULT_ACTOR`: a comma-separated list of
/// - `exit:SLOT:N`: the actor of slot SLOT exits (code 86, as a crash would) right after
///   sending its N-th rollout;
/// - `delay:SLOT:N:MS`: the actor of slot SLOT waits MS milliseconds before sending its N-th;
/// - `reward:SLOT:N`: the actor of slot SLOT sends its N-th rollout with one reward (env 0's,
///   at the middle step) 1 ulp off, as a lying or broken actor would (`--verify-rollouts`);
/// - `lose:SLOT:N`: the actor of slot SLOT loses its N-th rollout in shared memory: it counts
///   it as sent (and keeps it) but never sends it.
///
/// Only the first actor of a slot at a learner start is affected, so its successor runs
/// normally. Together they let a test kill an actor after its send while the learner still
/// waits for the other slots of that version.
#[derive(Default)]
struct FaultPoint {
    exit_after: Option<u32>,
    delay_before: Option<(u32, std::time::Duration)>,
    reward_off: Option<u32>,
    lose: Option<u32>,
}

impl FaultPoint {
    const VAR: &str = "GANGLION_FAULT_ACTOR";

    fn from_env(slot: u32, incarnation: u32) -> anyhow::Result<Self> {
        let mut f = FaultPoint::default();
        let Ok(v) = std::env::var(Self::VAR) else {
            return Ok(f);
        };
        let first = incarnation.is_multiple_of(wire::INCARNATIONS_PER_START);
        for item in v.split(',') {
            let bad = || {
                anyhow::anyhow!(
                    "{}: `{item}` is not exit:SLOT:N, reward:SLOT:N, lose:SLOT:N or delay:SLOT:N:MS",
                    Self::VAR
                )
            };
            let parts: Vec<u32> = item
                .split(':')
                .skip(1)
                .map(str::parse)
                .collect::<Result<_, _>>()
                .map_err(|_| bad())?;
            let mine = first && parts.first() == Some(&slot);
            match (item.split(':').next(), parts.as_slice()) {
                (Some("exit"), [_, n]) => f.exit_after = f.exit_after.or(mine.then_some(*n)),
                (Some("reward"), [_, n]) => f.reward_off = f.reward_off.or(mine.then_some(*n)),
                (Some("lose"), [_, n]) => f.lose = f.lose.or(mine.then_some(*n)),
                (Some("delay"), [_, n, ms]) if mine => {
                    f.delay_before = Some((*n, std::time::Duration::from_millis(u64::from(*ms))));
                }
                (Some("delay"), [_, _, _]) => {}
                _ => return Err(bad()),
            }
        }
        Ok(f)
    }

    /// Rollout `n` (1-based), `payload` of `shape`, before it is sent.
    fn perturb(&self, n: u32, shape: RolloutShape, payload: &mut [f32]) {
        if self.reward_off == Some(n) {
            let i = shape.offset(Section::Rewards) + shape.n_steps / 2;
            payload[i] = f32::from_bits(payload[i].to_bits() ^ 1);
            eprintln!(
                "ganglion-actor: {} fault point: one reward of rollout {n} is 1 ulp off",
                Self::VAR
            );
        }
    }

    /// Whether rollout `n` (1-based) is lost instead of sent.
    fn loses(&self, n: u32) -> bool {
        let lost = self.lose == Some(n);
        if lost {
            eprintln!(
                "ganglion-actor: {} fault point: rollout {n} lost in shared memory",
                Self::VAR
            );
        }
        lost
    }

    /// Before rollout `n` (1-based) is sent.
    fn before_send(&self, n: u32) {
        if let Some((at, pause)) = self.delay_before
            && at == n
        {
            std::thread::sleep(pause);
        }
    }

    /// After rollout `n` was sent.
    fn after_send(&self, n: u32) {
        if self.exit_after == Some(n) {
            eprintln!(
                "ganglion-actor: {} fault point: exiting after rollout {n}",
                Self::VAR
            );
            std::process::exit(86);
        }
    }
}
