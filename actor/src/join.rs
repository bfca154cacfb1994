//! `ganglion-actor --connect tls/HOST:PORT --tls DIR --actor-id K`: an actor on another host.
//!
//! It opens the join service, starts iceoryx2's Zenoh link towards the learner and waits up to
//! [`wire::JOIN_TIMEOUT`] for the learner's [`wire::JoinInfo`] (its run id, `config.toml`, the
//! slot's incarnation and a resumed start's cursors). Then it creates the run's services with
//! our QoS and only then admits them to the link. Told to restart (a rollout of it was refused
//! or lost for good), it starts over in-process as the next incarnation, whose envs the
//! learner hands over, since no learner on this host would start another.

use crate::{Actor, Exit, Restore};
use ganglion_common::run::RunFile;
use ganglion_common::signals;
use ganglion_wire::{
    self as wire, ActorLink, Bridge, Endpoint, JoinInfo, JoinListener, Reach, Side, TlsFiles,
};
use std::time::{Duration, Instant};

pub fn run(at: &Endpoint, tls: Option<&TlsFiles>, slot: u32) -> anyhow::Result<Exit> {
    // One link per iceoryx2 domain: actors of one host must not share theirs.
    wire::use_own_domain(&format!("slot{slot}_"));
    // What dead actors of this host left in shared memory (no learner here cleans it).
    let _ = wire::clean_stale();
    let listener = JoinListener::open(&format!("ganglion-joiner-{}", std::process::id()))?;
    eprintln!(
        "ganglion-actor {slot}: joining the learner at {at} (waiting up to {} s)",
        wire::JOIN_TIMEOUT.as_secs()
    );
    let bridge = Bridge::start(at, Side::Connect, tls, None, None, None)?;
    let mut last: Option<Joined> = None;
    // The ports on the last run's services: a rejoin of the same run keeps them, since the
    // link would mirror the learner's services (with other limits) the moment ours closed.
    let mut ports: Option<(String, ActorLink)> = None;
    loop {
        let Some(join) = wait_for_join(&listener, at)? else {
            return Ok(Exit::Done);
        };
        match serve_run(&bridge, &join, at, slot, last.as_ref(), &mut ports) {
            Ok((Ok(exit), _)) => return Ok(exit),
            // The learner fell silent (it died, or the network between us did): look for it,
            // or its next start, for another JOIN_TIMEOUT.
            Ok((Err(gone), joined)) => {
                eprintln!(
                    "ganglion-actor {slot}: lost the learner of run {} ({gone}); rejoining (waiting up to {} s)",
                    join.run_id,
                    wire::JOIN_TIMEOUT.as_secs()
                );
                // What the listener holds came before the loss: only a later announcement
                // says the learner (or its next start) is there.
                let _ = listener.newest();
                last = Some(joined);
            }
            Err(e) => return Err(e),
        }
    }
}

/// The run this actor last served, and its last incarnation in it.
struct Joined {
    run_id: String,
    incarnation: u32,
}

/// Serves the run `join` announced until it ends (`Ok(Ok(exit))`) or its learner falls
/// silent (`Ok(Err(why))`, with the incarnation this actor had).
fn serve_run(
    bridge: &Bridge,
    join: &JoinInfo,
    at: &Endpoint,
    slot: u32,
    last: Option<&Joined>,
    ports: &mut Option<(String, ActorLink)>,
) -> anyhow::Result<(Result<Exit, wire::WireError>, Joined)> {
    let label = format!("config.toml of the learner at {at}");
    let run = RunFile::from_toml(&join.config, &label)?.run;
    let announced = *join.incarnations.get(slot as usize).ok_or_else(|| {
        anyhow::anyhow!("--actor-id {slot}: this run has {} actor slots", run.actors)
    })?;
    // Back in a run it served: after its own last incarnation, whatever the learner thinks.
    let mut incarnation = match last {
        Some(l) if l.run_id == join.run_id => announced.max(l.incarnation + 1),
        _ => announced,
    };
    if run.record != ganglion_common::run::RecordMode::None && last.is_none() {
        eprintln!(
            "ganglion-actor {slot}: the run records episodes, but this actor has no run folder: it records nothing"
        );
    }
    let resume = join.resumed.then_some(Restore::Cursors(&join.cursors));
    let mut actor = Actor::new(&run, slot, incarnation, join.run_id.clone(), resume, None)?;
    let len = actor.rollout_len();
    if let Some((run_id, link)) = ports.as_mut()
        && *run_id == join.run_id
    {
        link.rejoined(incarnation);
    } else {
        *ports = None;
        let reach = Reach::Linked(bridge.waker());
        let link = bridge.admit(&join.run_id, || {
            ActorLink::open(&join.run_id, (slot, run.actors), len, incarnation, reach)
        })?;
        *ports = Some((join.run_id.clone(), link));
    }
    let Some((_, link)) = ports.as_mut() else {
        anyhow::bail!("no ports on the run's services");
    };
    eprintln!(
        "ganglion-actor {slot}: joined run {} as incarnation {incarnation}",
        join.run_id
    );
    let joined = |incarnation| Joined {
        run_id: join.run_id.clone(),
        incarnation,
    };
    loop {
        match actor.serve(link) {
            Ok(Exit::Restart) => {
                incarnation += 1;
                eprintln!(
                    "ganglion-actor {slot}: starting over as incarnation {incarnation}, from the learner's cursors"
                );
                actor = Actor::new(&run, slot, incarnation, join.run_id.clone(), None, None)?;
                link.restarted(incarnation);
            }
            Ok(done) => return Ok((Ok(done), joined(incarnation))),
            Err(e) => match e.downcast::<wire::WireError>() {
                Ok(gone @ wire::WireError::LearnerGone(_)) => {
                    return Ok((Err(gone), joined(incarnation)));
                }
                Ok(other) => return Err(other.into()),
                Err(other) => return Err(other),
            },
        }
    }
}

/// The learner's announcement, or `None` if a signal came first.
fn wait_for_join(listener: &JoinListener, at: &Endpoint) -> anyhow::Result<Option<JoinInfo>> {
    let t0 = Instant::now();
    loop {
        if let Some(j) = listener.newest()? {
            return Ok(Some(j));
        }
        if signals::stop_requested() {
            return Ok(None);
        }
        anyhow::ensure!(
            t0.elapsed() < wire::JOIN_TIMEOUT,
            "no learner answered at {at} within {} s (is `train --listen {at}` running?)",
            wire::JOIN_TIMEOUT.as_secs()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}
