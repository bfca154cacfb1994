//! `bench ipc --link`: the latency of one weights broadcast through iceoryx2's Zenoh link, as
//! remote actors get their weights.
//!
//! This process is the learner's end: it opens the run's weights service with the linked
//! limits, then its link listening on a loopback TCP port. A child process (this binary again,
//! with the hidden `--link-peer`) is the actor's end, in an iceoryx2 domain of its own, so that
//! shared memory cannot carry anything and the link must. The child prints each version it
//! received and verified on stdout. A broadcast's time runs from the publish to the parent
//! reading that line, so it includes one pipe write and read (a few µs) on top of the link:
//! loan, send, the learner's link thread, Zenoh over TCP, the actor's link thread, receive and
//! checksum.

use super::median;
use ganglion_common::norm::RunningStats;
use ganglion_wire::{self as wire, Bridge, Endpoint, Limits, Side, WeightsHeader};
use iceoryx2::port::update_connections::UpdateConnections;
use serde_json::json;
use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

const OBS_DIM: usize = 69;
/// How long one version may take to arrive before the bench gives up.
const PATIENCE: Duration = Duration::from_secs(10);

/// The learner's end; spawns the actor's end and times `repeats` broadcasts.
pub fn ipc_link(floats: usize, repeats: usize, as_json: bool) -> anyhow::Result<()> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let endpoint: Endpoint = format!("tcp/127.0.0.1:{port}")
        .parse()
        .map_err(anyhow::Error::msg)?;
    let run = format!("bench-link-{}", wire::new_run_id());
    let norm = RunningStats::new(OBS_DIM).normaliser(10.0, 0.0);
    let params: Vec<f32> = (0..floats).map(|i| (i as f32).sin()).collect();
    let node = wire::node(&format!("bench-learner-{run}"))?;
    let publisher = wire::weights(&node, &run, Limits::linked(1))?
        .publisher_builder()
        .initial_max_slice_len(WeightsHeader::payload_len(floats, OBS_DIM))
        .max_loaned_samples(1)
        .create()
        .map_err(|e| anyhow::anyhow!("weights publisher: {e:?}"))?;
    let _bridge = Bridge::start(&endpoint, Side::Listen, None, Some(&run), None, None)?;
    let mut child = Command::new(std::env::current_exe()?)
        .args(["bench", "ipc", "--link-peer", &endpoint.to_string()])
        .args(["--link-run", &run, "--floats", &floats.to_string()])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .map_err(|e| anyhow::anyhow!("cannot start the actor's end: {e}"))?;
    let stdout = child
        .stdout
        .take()
        .ok_or_else(|| anyhow::anyhow!("no stdout"))?;
    let (tx, rx) = mpsc::channel::<(u64, Instant)>();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if let Ok(v) = line.trim().parse::<u64>() {
                let _ = tx.send((v, Instant::now()));
            }
        }
    });
    let tag = wire::run_tag(&run);
    let result = (|| -> anyhow::Result<Vec<f64>> {
        // Version 1 goes out until the actor's end has it: the link forwards a sample only to
        // whoever is connected when it is sent.
        let start = Instant::now();
        'warm: loop {
            anyhow::ensure!(
                start.elapsed() < PATIENCE,
                "the actor's end never received weights through the link"
            );
            let _ = publisher.update_connections();
            wire::send_weights(&publisher, tag, 1, &params, &norm)?;
            while let Ok((v, _)) = rx.recv_timeout(Duration::from_millis(200)) {
                if v == 1 {
                    break 'warm;
                }
            }
        }
        let mut lat = Vec::with_capacity(repeats);
        for v in 2..repeats as u64 + 2 {
            std::thread::sleep(Duration::from_millis(20));
            let t0 = Instant::now();
            wire::send_weights(&publisher, tag, v, &params, &norm)?;
            let used = loop {
                let (got, at) = rx.recv_timeout(PATIENCE).map_err(|_| {
                    anyhow::anyhow!("weights version {v} never arrived through the link")
                })?;
                if got == v {
                    break at;
                }
            };
            lat.push((used - t0).as_secs_f64() * 1e6);
            eprint!("\rbench ipc --link: {}/{repeats}", v - 1);
        }
        eprintln!();
        Ok(lat)
    })();
    let _ = child.kill();
    let _ = child.wait();
    let lat = result?;
    let mut sorted = lat.clone();
    sorted.sort_by(f64::total_cmp);
    let out = json!({
        "floats": floats,
        "repeats": repeats,
        "link": "zenoh tcp loopback",
        "weights_broadcast_us": median(lat),
        "weights_broadcast_p90_us": sorted[sorted.len() * 9 / 10],
    });
    if as_json {
        println!("{out}");
    } else {
        println!(
            "weights broadcast of {floats} floats through the Zenoh link (TCP loopback): median {:.1} µs, p90 {:.1} µs",
            out["weights_broadcast_us"].as_f64().unwrap_or(f64::NAN),
            out["weights_broadcast_p90_us"].as_f64().unwrap_or(f64::NAN),
        );
    }
    Ok(())
}

/// The actor's end (`--link-peer`): its own iceoryx2 domain, its link connected to `endpoint`,
/// and each verified version printed on stdout.
pub fn ipc_link_peer(endpoint: &str, run: &str, floats: usize) -> anyhow::Result<()> {
    wire::use_own_domain("bench_peer_");
    let endpoint: Endpoint = endpoint.parse().map_err(anyhow::Error::msg)?;
    let node = wire::node(&format!("bench-actor-{run}"))?;
    let bridge = Bridge::start(&endpoint, Side::Connect, None, None, None, None)?;
    let sub = bridge.admit(run, || -> anyhow::Result<_> {
        wire::weights(&node, run, Limits::linked(1))?
            .subscriber_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("subscriber: {e:?}"))
    })?;
    let tag = wire::run_tag(run);
    let mut out = std::io::stdout().lock();
    let start = Instant::now();
    loop {
        match sub
            .receive()
            .map_err(|e| anyhow::anyhow!("receive: {e:?}"))?
        {
            Some(s) => {
                let (params, _norm) = s
                    .user_header()
                    .open(tag, floats, OBS_DIM, s.payload())
                    .map_err(|e| anyhow::anyhow!("bench weights rejected: {e}"))?;
                std::hint::black_box(params[floats - 1]);
                writeln!(out, "{}", s.user_header().version)?;
                out.flush()?;
            }
            None => std::thread::sleep(Duration::from_micros(20)),
        }
        // The parent kills this process when it is done; this is the bound if it cannot.
        if start.elapsed() > Duration::from_secs(600) {
            return Ok(());
        }
    }
}
