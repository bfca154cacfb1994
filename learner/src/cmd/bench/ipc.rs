//! `bench ipc`: the latency of one weights broadcast, from the learner's publish to an actor's
//! use, through the run's own services and QoS.
//!
//! Two threads with a node each stand in for the two processes; the path is the one between
//! processes (a shared-memory segment and a unix-datagram event). The time covers the loan,
//! writing the parameters and normaliser with their checksum, the send and the event on the
//! learner's side, and on the actor's the wake-up, the receive and the checksum verification
//! before the parameters are used.

use super::median;
use ganglion_common::norm::RunningStats;
use ganglion_wire::{self as wire, WeightsHeader};
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use serde_json::json;
use std::sync::mpsc;
use std::time::{Duration, Instant};

const OBS_DIM: usize = 69;

pub fn ipc(floats: usize, repeats: usize, as_json: bool) -> anyhow::Result<()> {
    let run = format!("bench-{}", wire::new_run_id());
    let norm = RunningStats::new(OBS_DIM).normaliser(10.0, 0.0);
    let params: Vec<f32> = (0..floats).map(|i| (i as f32).sin()).collect();
    let (ready_tx, ready_rx) = mpsc::channel();
    let (done_tx, done_rx) = mpsc::channel::<Instant>();
    let actor_run = run.clone();
    let actor =
        std::thread::spawn(move || actor_side(&actor_run, floats, repeats, ready_tx, done_tx));
    let node = wire::node(&format!("bench-learner-{run}"))?;
    let publisher = wire::weights(&node, &run, 1)?
        .publisher_builder()
        .initial_max_slice_len(WeightsHeader::payload_len(floats, OBS_DIM))
        .max_loaned_samples(1)
        .create()
        .map_err(|e| anyhow::anyhow!("weights publisher: {e:?}"))?;
    let notifier = wire::to_actors(&node, &run, 1)?
        .notifier_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("notifier: {e:?}"))?;
    ready_rx.recv()??;
    let _ = publisher.update_connections();
    let tag = wire::run_tag(&run);
    let mut lat = Vec::with_capacity(repeats);
    let mut publish = Vec::with_capacity(repeats);
    for v in 0..repeats as u64 {
        std::thread::sleep(Duration::from_millis(2));
        let t0 = Instant::now();
        wire::send_weights(&publisher, tag, v + 1, &params, &norm)?;
        notifier
            .notify_with_custom_event_id(wire::EV_WEIGHTS)
            .map_err(|e| anyhow::anyhow!("notify: {e:?}"))?;
        publish.push(t0.elapsed().as_secs_f64() * 1e6);
        let used = done_rx
            .recv_timeout(Duration::from_secs(5))
            .map_err(|_| anyhow::anyhow!("the actor side never used weights version {}", v + 1))?;
        lat.push((used - t0).as_secs_f64() * 1e6);
    }
    actor
        .join()
        .map_err(|_| anyhow::anyhow!("actor thread panicked"))??;
    let mut sorted = lat.clone();
    sorted.sort_by(f64::total_cmp);
    let out = json!({
        "floats": floats,
        "repeats": repeats,
        "weights_broadcast_us": median(lat),
        "weights_broadcast_p90_us": sorted[sorted.len() * 9 / 10],
        "publish_us": median(publish),
    });
    if as_json {
        println!("{out}");
    } else {
        println!(
            "weights broadcast of {floats} floats: median {:.1} µs, p90 {:.1} µs (publish side {:.1} µs)",
            out["weights_broadcast_us"].as_f64().unwrap_or(f64::NAN),
            out["weights_broadcast_p90_us"].as_f64().unwrap_or(f64::NAN),
            out["publish_us"].as_f64().unwrap_or(f64::NAN)
        );
    }
    Ok(())
}

/// The actor's side: wait for each version, verify it and stamp the moment it is usable.
fn actor_side(
    run: &str,
    floats: usize,
    repeats: usize,
    ready: mpsc::Sender<anyhow::Result<()>>,
    done: mpsc::Sender<Instant>,
) -> anyhow::Result<()> {
    let setup = || -> anyhow::Result<_> {
        let node = wire::node(&format!("bench-actor-{run}"))?;
        let sub = wire::weights(&node, run, 1)?
            .subscriber_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("subscriber: {e:?}"))?;
        let listener = wire::to_actors(&node, run, 1)?
            .listener_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("listener: {e:?}"))?;
        Ok((node, sub, listener))
    };
    let (_node, sub, listener) = match setup() {
        Ok(x) => {
            let _ = ready.send(Ok(()));
            x
        }
        Err(e) => {
            let _ = ready.send(Err(anyhow::anyhow!("{e:#}")));
            return Err(e);
        }
    };
    let waitset = wire::waitset()?;
    let _g = waitset
        .attach_notification(&listener)
        .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
    let tag = wire::run_tag(run);
    let mut seen = 0;
    while seen < repeats {
        let _ = waitset.wait_and_process_once_with_timeout(
            |_| CallbackProgression::Continue,
            Duration::from_secs(5),
        );
        let _ = listener.try_wait(|_| {});
        while let Some(s) = sub
            .receive()
            .map_err(|e| anyhow::anyhow!("receive: {e:?}"))?
        {
            let (params, _norm) = s
                .user_header()
                .open(tag, floats, OBS_DIM, s.payload())
                .map_err(|e| anyhow::anyhow!("bench weights rejected: {e}"))?;
            std::hint::black_box(params[floats - 1]);
            let _ = done.send(Instant::now());
            seen += 1;
        }
    }
    Ok(())
}
