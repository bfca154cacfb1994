//! The actor processes of a run: spawning, heartbeat, noticing deaths and respawning.
//!
//! One thread owns the children. Every [`POLL`] it reaps exited children and respawns them in
//! the same slot with the next incarnation (the heartbeat is the learner link's own thread).
//! The main thread hears about spawns and deaths through a channel. The thread that spawns the
//! children outlives them, since `PR_SET_PDEATHSIG` fires when the parent *thread* exits.

use anyhow::Context;
use crossbeam::channel::{Receiver, Sender, unbounded};
use ganglion_wire as wire;
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

const POLL: Duration = Duration::from_millis(20);
/// A slot whose actor dies this soon after starting, this many times in a row, fails the run.
const QUICK_DEATH: Duration = Duration::from_secs(2);
const QUICK_DEATHS: u32 = 3;
/// A slot whose actor is told to restart this many times in a row, each within
/// [`TOLD_WINDOW`] of starting, fails the run.
const TOLD_RESTARTS: u32 = 5;
const TOLD_WINDOW: Duration = Duration::from_secs(10);
/// How long actors get to exit after the stop event before they are killed.
const STOP_GRACE: Duration = Duration::from_secs(3);

pub enum Event {
    Spawned {
        slot: usize,
        incarnation: u32,
        pid: u32,
    },
    Died {
        slot: usize,
        status: String,
    },
    Failed(String),
}

pub struct Supervisor {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    pub events: Receiver<Event>,
}

/// What the supervisor needs to start actors.
pub struct Launch {
    pub bin: PathBuf,
    pub run_dir: PathBuf,
    pub slots: usize,
    /// Whether to start actors at all (`--spawn none` does not).
    pub spawn: bool,
    /// First incarnation of each slot at this learner start.
    pub first_incarnation: u32,
    /// Stops the actors at the end.
    pub control: wire::ActorControl,
}

/// The actor binary: `GANGLION_ACTOR_BIN`, else `ganglion-actor` beside this executable.
pub fn actor_bin() -> anyhow::Result<PathBuf> {
    ganglion_common::bins::actor_bin().map_err(anyhow::Error::msg)
}

impl Supervisor {
    pub fn start(launch: Launch) -> anyhow::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = unbounded();
        let flag = stop.clone();
        let thread = std::thread::Builder::new()
            .name("supervisor".into())
            .spawn(move || supervise(launch, flag, tx))
            .context("cannot start the supervisor thread")?;
        Ok(Supervisor {
            stop,
            thread: Some(thread),
            events: rx,
        })
    }

    /// Stops every actor (stop event, then SIGKILL after a grace period) and joins the thread.
    pub fn shutdown(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        self.shutdown();
    }
}

struct Slot {
    child: Option<Child>,
    incarnation: u32,
    started: Instant,
    quick_deaths: u32,
    /// Restarts the learner asked for in a row, each soon after the actor started.
    told_restarts: u32,
}

impl Slot {
    /// Counts the death of slot `i`'s actor; the reason to fail the run, if it is one.
    ///
    /// An actor the learner told to restart did nothing wrong, so it is not a crash; but one
    /// whose rollouts keep being refused right after it starts would be respawned forever.
    fn count_death(&mut self, i: usize, status: ExitStatus) -> Option<String> {
        let lived = self.started.elapsed();
        if status.code() == Some(i32::from(wire::RESTART_EXIT_CODE)) {
            self.told_restarts = if lived < TOLD_WINDOW {
                self.told_restarts + 1
            } else {
                1
            };
            return (self.told_restarts >= TOLD_RESTARTS).then(|| {
                format!(
                    "actor {i} was told to restart {TOLD_RESTARTS} times in a row, each within {} s of starting: the learner keeps refusing its rollouts",
                    TOLD_WINDOW.as_secs()
                )
            });
        }
        self.quick_deaths = if lived < QUICK_DEATH {
            self.quick_deaths + 1
        } else {
            0
        };
        (self.quick_deaths >= QUICK_DEATHS).then(|| {
            format!(
                "actor {i} died {QUICK_DEATHS} times within {} s of starting (last: {})",
                QUICK_DEATH.as_secs(),
                describe(status)
            )
        })
    }
}

fn spawn(l: &Launch, slot: usize, incarnation: u32) -> std::io::Result<Child> {
    Command::new(&l.bin)
        .arg("--run-dir")
        .arg(&l.run_dir)
        .arg("--actor-id")
        .arg(slot.to_string())
        .arg("--incarnation")
        .arg(incarnation.to_string())
        .env("GANGLION_PARENT_PID", std::process::id().to_string())
        // Its own process group: the terminal's Ctrl-C reaches the learner alone.
        .process_group(0)
        .spawn()
}

fn describe(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (_, Some(s)) => format!("signal {s}"),
        _ => "unknown status".into(),
    }
}

fn supervise(l: Launch, stop: Arc<AtomicBool>, tx: Sender<Event>) {
    let mut slots: Vec<Slot> = (0..l.slots)
        .map(|_| Slot {
            child: None,
            incarnation: l.first_incarnation,
            started: Instant::now(),
            quick_deaths: 0,
            told_restarts: 0,
        })
        .collect();
    if l.spawn {
        for (i, s) in slots.iter_mut().enumerate() {
            if !start(&l, i, s, &tx) {
                return;
            }
        }
    }
    while !stop.load(Ordering::SeqCst) {
        for (i, s) in slots.iter_mut().enumerate() {
            let Some(status) = s.child.as_mut().and_then(|c| c.try_wait().ok().flatten()) else {
                continue;
            };
            s.child = None;
            let _ = tx.send(Event::Died {
                slot: i,
                status: describe(status),
            });
            // Dead-node detection: release what the dead actor held in shared memory.
            let _ = wire::clean_stale();
            if let Some(why) = s.count_death(i, status) {
                let _ = tx.send(Event::Failed(why));
                stop_all(&mut slots, &l.control);
                return;
            }
            s.incarnation += 1;
            if !start(&l, i, s, &tx) {
                stop_all(&mut slots, &l.control);
                return;
            }
        }
        std::thread::sleep(POLL);
    }
    stop_all(&mut slots, &l.control);
    let _ = wire::clean_stale();
}

fn start(l: &Launch, i: usize, s: &mut Slot, tx: &Sender<Event>) -> bool {
    match spawn(l, i, s.incarnation) {
        Ok(child) => {
            let _ = tx.send(Event::Spawned {
                slot: i,
                incarnation: s.incarnation,
                pid: child.id(),
            });
            s.child = Some(child);
            s.started = Instant::now();
            true
        }
        Err(e) => {
            let _ = tx.send(Event::Failed(format!(
                "cannot start {}: {e}",
                l.bin.display()
            )));
            false
        }
    }
}

/// The stop event (repeated by the heartbeat thread), then up to [`STOP_GRACE`] for the actors to exit, then SIGKILL.
fn stop_all(slots: &mut [Slot], control: &wire::ActorControl) {
    control.stop_actors();
    let t0 = Instant::now();
    loop {
        let mut alive = 0;
        for c in slots.iter_mut().filter_map(|s| s.child.as_mut()) {
            alive += usize::from(c.try_wait().ok().flatten().is_none());
        }
        if alive == 0 {
            return;
        }
        if t0.elapsed() > STOP_GRACE {
            for c in slots.iter_mut().filter_map(|s| s.child.as_mut()) {
                let _ = c.kill();
                let _ = c.wait();
            }
            return;
        }
        std::thread::sleep(POLL);
    }
}
