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
    self as wire, ActorLink, Bridge, Endpoint, JoinInfo, JoinListener, Side, TlsFiles,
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
    let bridge = Bridge::start(at, Side::Connect, tls, None, None)?;
    let Some(join) = wait_for_join(&listener, at)? else {
        return Ok(Exit::Done);
    };
    let label = format!("config.toml of the learner at {at}");
    let run = RunFile::from_toml(&join.config, &label)?.run;
    let mut incarnation = *join.incarnations.get(slot as usize).ok_or_else(|| {
        anyhow::anyhow!("--actor-id {slot}: this run has {} actor slots", run.actors)
    })?;
    if run.record != ganglion_common::run::RecordMode::None {
        eprintln!(
            "ganglion-actor {slot}: the run records episodes, but this actor has no run folder: it records nothing"
        );
    }
    let resume = join.resumed.then_some(Restore::Cursors(&join.cursors));
    let mut actor = Actor::new(&run, slot, incarnation, join.run_id.clone(), resume, None)?;
    let len = actor.rollout_len();
    let mut link = bridge.admit(&join.run_id, || {
        ActorLink::open_remote(&join.run_id, slot, run.actors, len, incarnation)
    })?;
    eprintln!(
        "ganglion-actor {slot}: joined run {} as incarnation {incarnation}",
        join.run_id
    );
    loop {
        match actor.serve(&mut link)? {
            Exit::Restart => {
                incarnation += 1;
                eprintln!(
                    "ganglion-actor {slot}: starting over as incarnation {incarnation}, from the learner's cursors"
                );
                actor = Actor::new(&run, slot, incarnation, join.run_id.clone(), None, None)?;
                link.restarted(incarnation);
            }
            done => return Ok(done),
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
