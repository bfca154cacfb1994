//! The actor/learner pipeline through the real binaries, each test under its own iceoryx2
//! prefix: split invariance, a killed actor, a killed learner, a rogue publisher, Ctrl-C and
//! resume.

use ganglion_rollout::RolloutShape;
use ganglion_tests::{
    IoxPrefix, alive, assert_ok, checkpoint, metrics, same_tensors, signal, spawn_train, summary,
    tmp, train, train_command, wait_children, wait_iterations, wait_until,
};
use ganglion_wire::{self as wire, RolloutHeader};
use std::path::Path;
use std::process::Output;
use std::time::{Duration, Instant};

fn mean_returns(dir: &Path) -> Vec<f64> {
    metrics(dir)
        .into_iter()
        .map(|m| m.mean_return)
        .filter(|x| x.is_finite())
        .collect()
}

#[test]
fn two_actors_learn_the_same_bits_as_in_process() {
    let p = IoxPrefix::new("split");
    let (d0, d2) = (tmp("split0"), tmp("split2"));
    // pr2 starts learning visibly after about 80k steps.
    let steps = ["--steps", "122880"];
    let a0 = train(
        &p,
        &d0,
        &[&steps[..], &["--actors", "0", "--envs", "8"]].concat(),
    );
    let a2 = train(
        &p,
        &d2,
        &[&steps[..], &["--actors", "2", "--envs-per-actor", "4"]].concat(),
    );
    assert!(
        same_tensors(&checkpoint(&a0), &checkpoint(&a2)),
        "--actors 0 --envs 8 and --actors 2 --envs-per-actor 4 gave different weights"
    );
    let r = mean_returns(&d2);
    let mean = |xs: &[f64]| xs.iter().sum::<f64>() / xs.len() as f64;
    let (first, last) = (mean(&r[..5]), mean(&r[r.len() - 5..]));
    assert!(
        last > first + 10.0,
        "no learning over 60 iterations: return {first} -> {last}"
    );
    assert!(
        p.shm_entries().is_empty(),
        "left in /dev/shm: {:?}",
        p.shm_entries()
    );
}

/// A killed actor's successor gets its envs from the learner's cursors (the handover), so the
/// run ends on the bits of an uninterrupted one.
#[test]
fn a_killed_actor_is_respawned_from_the_learners_cursors_and_the_bits_hold() {
    let p = IoxPrefix::new("kill_actor");
    let want = checkpoint(&train(
        &p,
        &tmp("kill_actor_ref"),
        &["--steps", "40960", "--actors", "0", "--envs", "8"],
    ));
    let dir = tmp("kill_actor");
    let child = spawn_train(&p, &dir, &["--steps", "40960", "--actors", "2"]);
    let actors = wait_children(child.id(), 2);
    wait_iterations(&dir, 2);
    signal(actors[0], libc::SIGKILL);
    let out = child.wait_with_output().expect("learner exits");
    assert_ok(&out, "train with a killed actor");
    let err = String::from_utf8_lossy(&out.stderr);
    let j = summary(&out);
    assert_eq!(j.steps, 40960);
    assert!(j.respawns >= 1, "{j:?}");
    assert!(
        err.contains("respawned actor"),
        "no respawn in the log: {err}"
    );
    assert!(
        same_tensors(&want, &j.checkpoint),
        "a killed actor changed the run's bits: {err}"
    );
    assert!(
        p.shm_entries().is_empty(),
        "left in /dev/shm: {:?}",
        p.shm_entries()
    );
}

/// The in-process reference of 16 384 steps, and the same run with 2 actors × 4 envs under
/// fault point `fault` (`GANGLION_FAULT_ACTOR`) plus `extra`: its output, asserted ok.
fn faulted_run(tag: &str, fault: &str, extra: &[&str]) -> (std::path::PathBuf, Output) {
    let p = IoxPrefix::new(tag);
    let steps = ["--steps", "16384"];
    let want = checkpoint(&train(
        &p,
        &tmp(&format!("{tag}_ref")),
        &[&steps[..], &["--actors", "0", "--envs", "8"]].concat(),
    ));
    let two = ["--record", "none", "--actors", "2", "--envs-per-actor", "4"];
    let mut c = train_command(&p, &tmp(tag), &[&steps[..], &two[..], extra].concat());
    c.env("GANGLION_FAULT_ACTOR", fault);
    let out = c.output().expect("learner runs");
    assert_ok(&out, format_args!("train with fault {fault} {extra:?}"));
    (want, out)
}

/// `--verify-rollouts 1` re-simulates every rollout: one whose reward is 1 ulp off is refused,
/// its actor restarts from the learner's cursors, and the run ends on a clean run's bits.
#[test]
fn a_reward_one_ulp_off_fails_verification_and_the_bits_hold() {
    let (want, out) = faulted_run("verify", "reward:1:3", &["--verify-rollouts", "1"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("rollout 3 of actor 1 (incarnation 0, version 3) failed verification at env 4 step 128 (reward differs)"),
        "the perturbed reward was not caught: {err}"
    );
    assert_eq!(err.matches("failed verification").count(), 1, "{err}");
    let j = summary(&out);
    assert_eq!((j.dropped_samples, j.respawns), (1, 1), "{j:?}");
    assert!(same_tensors(&want, &j.checkpoint), "{err}");
}

/// A local actor's rollout lost in shared memory (its actor counts it as sent) is asked for
/// again, as a remote one's is, and the run keeps its bits.
#[test]
fn a_rollout_lost_in_shared_memory_is_asked_for_again_and_the_bits_hold() {
    let (want, out) = faulted_run("lost", "lose:0:3", &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("re-requested rollout 2 of actor 0"),
        "the lost rollout was not asked for again: {err}"
    );
    assert!(same_tensors(&want, &checkpoint(&out)), "{err}");
}

#[test]
fn a_killed_learner_takes_its_actors_along() {
    let p = IoxPrefix::new("kill_learner");
    let dir = tmp("kill_learner");
    let mut child = spawn_train(&p, &dir, &["--steps", "1000000", "--actors", "2"]);
    let actors = wait_children(child.id(), 2);
    wait_iterations(&dir, 1);
    signal(child.id(), libc::SIGKILL);
    let _ = child.wait();
    let t0 = Instant::now();
    while actors.iter().any(|a| alive(*a)) {
        assert!(
            t0.elapsed() < Duration::from_secs(3),
            "actors outlived the learner by 3 s"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // The next start cleans what the dead learner left.
    let next = tmp("kill_learner_next");
    train(&p, &next, &["--steps", "2048", "--actors", "1"]);
    assert!(
        p.shm_entries().is_empty(),
        "left in /dev/shm: {:?}",
        p.shm_entries()
    );
}

/// Sends rollouts with a wrong shape, a wrong version and NaNs on a live run's service, and
/// keeps its publisher alive (samples of a dropped publisher may never be received) until
/// `meanwhile` returns.
fn rogue<T>(p: &IoxPrefix, dir: &Path, meanwhile: impl FnOnce() -> T) -> (usize, T) {
    let t0 = Instant::now();
    let pipe = loop {
        if let Ok(f) = ganglion_common::run::PipelineFile::read(dir) {
            break f;
        }
        assert!(t0.elapsed() < Duration::from_secs(30), "no pipeline.toml");
        std::thread::sleep(Duration::from_millis(20));
    };
    let cfg = wire::config_with_prefix(&p.0).expect("config");
    let node = wire::node_in("rogue", &cfg).expect("node");
    let publisher = wire::rollouts(&node, &pipe.run_id, 2)
        .expect("rollout service")
        .publisher_builder()
        .initial_max_slice_len(1 << 20)
        .allocation_strategy(iceoryx2::prelude::AllocationStrategy::PowerOfTwo)
        .create()
        .expect("rogue publisher");
    let notifier = wire::to_learner(&node, &pipe.run_id, 2)
        .expect("event service")
        .notifier_builder()
        .create()
        .expect("notifier");
    let tag = wire::run_tag(&pipe.run_id);
    let good = RolloutShape {
        n_envs: 4,
        n_steps: 256,
        obs_dim: 69,
        n_act: 7,
    };
    let bad_shape = RolloutShape { n_envs: 3, ..good };
    let cases: [(RolloutShape, u64, bool); 3] =
        [(bad_shape, 2, false), (good, 999, false), (good, 2, true)];
    for (shape, version, nan) in cases {
        let mut s = publisher.loan_slice(shape.len()).expect("loan");
        if nan {
            s.payload_mut()[17] = f32::NAN;
        }
        *s.user_header_mut() = RolloutHeader::new(tag, 0, (0, 0), version, 0, shape);
        s.send().expect("send");
        let _ = notifier.notify_with_custom_event_id(wire::EV_ROLLOUT);
    }
    (cases.len(), meanwhile())
}

#[test]
fn rogue_samples_are_dropped_and_training_is_unaffected() {
    let p = IoxPrefix::new("rogue");
    let (d0, d2) = (tmp("rogue0"), tmp("rogue2"));
    let child = spawn_train(&p, &d2, &["--steps", "20480", "--actors", "2"]);
    wait_iterations(&d2, 1);
    let (sent, out) = rogue(&p, &d2, || child.wait_with_output().expect("learner exits"));
    assert_ok(&out, "train beside a rogue publisher");
    let err = String::from_utf8_lossy(&out.stderr);
    let j = summary(&out);
    assert!(j.dropped_samples >= sent as u64, "{j:?}\n{err}");
    for why in ["shape (", "version 999, expected", "non-finite value"] {
        assert!(err.contains(why), "no `{why}` rejection logged: {err}");
    }
    let a0 = train(
        &p,
        &d0,
        &["--steps", "20480", "--actors", "0", "--envs", "8"],
    );
    assert!(
        same_tensors(&checkpoint(&a0), &checkpoint(&out)),
        "the rogue changed the weights"
    );
}

#[test]
fn ctrl_c_then_resume_ends_bit_identical_to_an_uninterrupted_run() {
    let p = IoxPrefix::new("resume");
    let (dir, whole) = (tmp("resume"), tmp("resume_whole"));
    let child = spawn_train(&p, &dir, &["--steps", "40960", "--actors", "2"]);
    let actors = wait_children(child.id(), 2);
    wait_iterations(&dir, 3);
    signal(child.id(), libc::SIGINT);
    let out = child.wait_with_output().expect("learner exits");
    assert_ok(&out, "train stopped by Ctrl-C (it must exit 0)");
    let j = summary(&out);
    assert!(j.interrupted, "{j:?}");
    assert!(
        actors.iter().all(|a| !alive(*a)),
        "actors outlived the learner"
    );
    let stopped_at = j.iterations;
    assert!(
        stopped_at < 20,
        "the run ended before Ctrl-C arrived: {j:?}"
    );
    assert!(checkpoint(&out).ends_with(format!("ckpt-{stopped_at:06}.safetensors")));

    // Resume continues to the run's own total, with the checkpointed weights, Adam state,
    // statistics, streams and every env's place in its episode.
    let resumed = train(&p, &dir, &["--resume"]);
    assert_eq!(summary(&resumed).steps, 40960);
    let uninterrupted = train(
        &p,
        &whole,
        &["--steps", "40960", "--actors", "0", "--envs", "8"],
    );
    assert!(
        same_tensors(&checkpoint(&resumed), &checkpoint(&uninterrupted)),
        "interrupted at iteration {stopped_at} and resumed, the run ends with other weights"
    );

    // A second learner on a live run folder is refused.
    let busy = spawn_train(&p, &dir, &["--resume", "--steps", "81920"]);
    // It holds the folder's lock once its start is in pipeline.toml.
    let started = |pid: u32| {
        std::fs::read_to_string(dir.join("pipeline.toml"))
            .is_ok_and(|t| t.contains(&format!("learner_pid = {pid}\n")))
    };
    wait_until("the second start", Duration::from_secs(60), || {
        started(busy.id())
    });
    let refused = p
        .learner()
        .args(["train", "--resume", "--run-dir", &dir.display().to_string()])
        .output()
        .expect("learner starts");
    signal(busy.id(), libc::SIGINT);
    let _ = busy.wait_with_output();
    let e = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "{e}");
    assert!(e.contains("another learner"), "{e}");
}

/// An actor that dies right after sending leaves its rollout taken; its successor, started
/// while the learner still waits for that version, gets its handover with the next version,
/// and must not leave the learner's cursors behind its envs, or a later `--resume` restores
/// them from the wrong state (which the learner detects: a restored env's first observation
/// must be the one its last rollout ended on).
#[test]
fn an_actor_dying_after_its_send_leaves_the_cursors_right_for_resume() {
    let p = IoxPrefix::new("after_send");
    let dir = tmp("after_send");
    std::fs::create_dir_all(&dir).expect("run folder parent");
    let cfg = dir.with_extension("toml");
    std::fs::write(&cfg, "checkpoint_every = 1\n").expect("config");
    let mut first = p.learner();
    first
        .args([
            "train", "--steps", "40960", "--actors", "2", "--record", "none",
        ])
        .args(["--seed", "5", "--config"])
        .arg(&cfg)
        .arg("--run-dir")
        .arg(&dir)
        // Actor 1 holds its third rollout back, so the learner still waits for version 3 when
        // actor 0's successor starts and asks for its envs.
        .env("GANGLION_FAULT_ACTOR", "exit:0:3,delay:1:3:3000")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped());
    std::fs::remove_dir_all(&dir).expect("fresh run folder");
    let child = first.spawn().expect("learner starts");
    // The fault fires at iteration 3; by iteration 8 the new actor's envs are in the cursors.
    wait_iterations(&dir, 8);
    signal(child.id(), libc::SIGKILL);
    let out = child.wait_with_output().expect("learner exits");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("respawned actor 0"), "no respawn: {err}");

    let resumed = train(&p, &dir, &["--resume"]);
    let resumed_err = String::from_utf8_lossy(&resumed.stderr);
    assert_eq!(summary(&resumed).steps, 40960, "{resumed_err}");
    assert!(
        !resumed_err.contains("does not continue") && !resumed_err.contains("dropped"),
        "the resumed envs are not where the checkpoint's cursors say:\n{err}\n{resumed_err}"
    );
}
