//! Malformed frames on the learner's link: a rogue peer sends 10,000 mutated join,
//! announcement, status-beat and rollout frames while the learner waits for its actors; every
//! one is refused and counted by kind, and the run that follows has the bits of `--actors 0`.

use ganglion_common::metrics::RefusedFrames;
use ganglion_tests::fuzz::{Mutator, Rogue};
use ganglion_tests::remote::{actor, finish, reference, remote_args};
use ganglion_tests::{
    IoxPrefix, Lines, checkpoint, free_port, same_tensors, spawn_train, summary, tmp,
};
use std::time::{Duration, Instant};

/// Frames the rogue sends, at least.
const FRAMES: u64 = 10_000;
/// Frames per channel per window: below the 64 a carrier's inbox holds, so none is lost
/// before the guard sees it.
const PER_CHANNEL: usize = 60;
/// Offers per window.
const OFFERS: usize = 60;

/// The total of the learner's newest `refused N malformed frames` line.
fn refused_so_far(log: &Lines) -> u64 {
    log.lines()
        .iter()
        .rev()
        .find_map(|l| {
            let rest = l.split("refused ").nth(1)?;
            let (n, tail) = rest.split_once(' ')?;
            tail.starts_with("malformed frames")
                .then(|| n.parse().ok())
                .flatten()
        })
        .unwrap_or(0)
}

#[test]
fn ten_thousand_malformed_frames_are_refused_and_counted_by_kind_and_the_bits_hold() {
    let want = reference("fuzz-ref");
    let (pl, pa) = (IoxPrefix::new("fuzz-l"), IoxPrefix::new("fuzz-a"));
    let at = format!("tcp/127.0.0.1:{}", free_port());
    let dir = tmp("fuzz");
    let args = remote_args(&at);
    let mut learner = spawn_train(
        &pl,
        &dir,
        &args.iter().map(String::as_str).collect::<Vec<_>>(),
    );
    let log = Lines::of_stderr(&mut learner);
    log.wait_for("listening on", Duration::from_secs(60));
    let (mut rogue, target) = Rogue::connect(&at, Duration::from_secs(30));
    let seed = 0x6A7E_2026;
    let mut m = Mutator::new(seed);
    let mut sent = [0u64; 4];
    while sent.iter().sum::<u64>() < FRAMES {
        let w = rogue.send_window(&target, PER_CHANNEL, OFFERS, &mut m);
        for (s, n) in sent.iter_mut().zip(w) {
            *s += n;
        }
        let total = sent.iter().sum::<u64>();
        let t0 = Instant::now();
        while refused_so_far(&log) < total {
            assert!(
                t0.elapsed() < Duration::from_secs(60),
                "the learner did not count {total} refused frames {sent:?} (seed {seed:#x}) within 60 s: {}",
                log.lines().join("\n")
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    let actors: Vec<_> = (0..2).map(|k| actor(&pa, &[], &at, k, &[])).collect();
    let out = learner.wait_with_output().expect("the learner exits");
    let text = log.text();
    assert!(out.status.success(), "train failed: {text}");
    for (k, a) in actors.into_iter().enumerate() {
        finish(a, &format!("remote actor {k}"));
    }
    let [join, announcement, status, rollout] = sent;
    assert_eq!(
        summary(&out).refused_frames,
        RefusedFrames {
            join,
            announcement,
            status,
            rollout
        },
        "{text}"
    );
    for kind in ["join", "announcement", "status", "rollout"] {
        assert!(
            text.contains(&format!(" {kind} ")),
            "no {kind} count: {text}"
        );
    }
    assert!(
        same_tensors(&want, &checkpoint(&out)),
        "the fuzzed run gave other weights than --actors 0: {text}"
    );
    drop(rogue);
}
