//! The simulation seen from the command line: describe, rollout determinism, bench sim, errors.

use ganglion_tests::{assert_ok, last_json, learner};

#[test]
fn describe_json_gives_graph_and_layout() {
    for (env, nodes, edges, acts, obs) in [("pr2", 8, 7, 7, 69), ("centipede", 17, 16, 16, 145)] {
        let out = learner(&["describe", "--env", env, "--json"]);
        assert_ok(&out, format_args!("{env}"));
        let j = last_json(&out);
        assert_eq!(j["nodes"].as_array().map(Vec::len), Some(nodes), "{env}");
        assert_eq!(j["edges"].as_array().map(Vec::len), Some(edges), "{env}");
        assert_eq!(j["actuators"], acts, "{env}");
        assert_eq!(j["obs_dim"], obs, "{env}");
        assert_eq!(j["action_low"].as_array().map(Vec::len), Some(acts));
        assert_eq!(j["action_high"].as_array().map(Vec::len), Some(acts));
        let widths: u64 = j["nodes"]
            .as_array()
            .into_iter()
            .flatten()
            .map(|n| n["obs_width"].as_u64().unwrap_or(0))
            .sum();
        assert_eq!(
            widths, obs as u64,
            "{env}: node widths do not add up to obs_dim"
        );
        assert_eq!(j["nodes"][0]["type"], "root");
    }
}

#[test]
fn same_seed_same_trajectory_in_two_processes() {
    for env in ["pr2", "centipede"] {
        let run = |seed: &str| {
            last_json(&learner(&[
                "rollout", "--env", env, "--seed", seed, "--json",
            ]))
        };
        let (a, b, c) = (run("7"), run("7"), run("8"));
        assert_eq!(a["hash"], b["hash"], "{env}: two processes disagree");
        assert_eq!(a["return"], b["return"]);
        assert_ne!(
            a["hash"], c["hash"],
            "{env}: seeds 7 and 8 gave the same episode"
        );
    }
}

#[test]
fn bench_sim_smoke() {
    let out = learner(&[
        "bench",
        "sim",
        "--steps",
        "50",
        "--repeats",
        "2",
        "--seconds",
        "0",
        "--substeps",
        "500",
        "--json",
    ]);
    assert_ok(&out, "bench sim");
    let j = last_json(&out);
    for env in ["pr2", "centipede"] {
        let positive = |key: &str| j[env][key].as_f64().is_some_and(|x| x > 0.0);
        for key in [
            "us_per_substep",
            "us_per_substep_min",
            "physics_us_per_substep",
            "physics_us_per_substep_median",
            "steps_per_s",
        ] {
            assert!(positive(key), "{env}.{key}: {j}");
        }
        let f = |key: &str| j[env][key].as_f64().unwrap_or(f64::NAN);
        assert!(f("us_per_substep_min") <= f("us_per_substep"), "{j}");
        assert!(
            f("physics_us_per_substep") <= f("physics_us_per_substep_median"),
            "{j}"
        );
        assert_eq!(j[env]["steps"], 50, "{j}");
        assert_eq!(j[env]["physics_substeps_per_rollout"], 500, "{j}");
    }
}

#[test]
fn unknown_env_is_a_one_line_error() {
    let out = learner(&["describe", "--env", "hopper"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    assert!(err.contains("unknown env 'hopper'"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn bad_bench_arguments_are_errors_not_panics() {
    // Each flag is parsed inside its range (`knob::cmd`): one line naming the flag, exit 2,
    // before any work.
    for (args, message) in [
        (
            "--steps=0",
            "error: --steps 0 is out of range [1, 100000000]",
        ),
        (
            "--substeps=0",
            "error: --substeps 0 is out of range [1, 1000000000]",
        ),
        (
            "--seconds=-1",
            "error: --seconds -1 is out of range [0, 3600]",
        ),
        (
            "--seconds=inf",
            "error: --seconds inf is out of range [0, 3600]",
        ),
        (
            "--seconds=nan",
            "error: --seconds NaN is out of range [0, 3600]",
        ),
        (
            "--repeats=1000000",
            "error: --repeats 1000000 is out of range [1, 100000]",
        ),
    ] {
        let out = learner(&["bench", "sim", args]);
        assert_eq!(out.status.code(), Some(2), "{args}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim(), message, "{args}");
    }
}
