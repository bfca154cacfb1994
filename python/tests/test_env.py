"""ganglion.make: Gymnasium's env checker, the same episodes as Rust, the graph, and errors."""

from __future__ import annotations

import struct
import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ganglion
from conftest import last_json, run_learner

# What check_env says that ganglion cannot avoid without changing the task: raw observations
# are unbounded (as in Gymnasium's MuJoCo envs), and pr2's actuators take [-2, 2] (as
# Pusher-v5's do); rescaling them would break "same actions, same trajectory" with Rust.
UNAVOIDABLE = ("observation space minimum value is -infinity", "observation space maximum value is infinity",
               "symmetric and normalized space")


@pytest.mark.parametrize("name", ["pr2", "centipede"])
def test_check_env_passes_with_no_avoidable_warning(name):
    env = ganglion.make(name)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    other = [str(w.message) for w in caught if not any(u in str(w.message) for u in UNAVOIDABLE)]
    assert other == []


class BitHash:
    """FNV-1a over the bits of every f32, as `ganglion-learner rollout` computes it."""

    def __init__(self):
        self.h = 0xCBF29CE484222325

    def feed(self, xs) -> None:
        h = self.h
        for b in np.asarray(xs, dtype="<f4").tobytes():
            h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
        self.h = h


@pytest.mark.parametrize("name,obs,seed", [("pr2", None, 17), ("pr2", "broadcast", 5), ("pr2", "nervenet", 2),
                                           ("centipede", None, 3)])
def test_a_seed_gives_rusts_episode_bit_for_bit(name, obs, seed):
    args = ["rollout", "--env", name, "--seed", str(seed), "--actions", "zero", "--json"]
    if obs:
        args += ["--obs", obs]
    rust = last_json(run_learner(*args))
    env = ganglion.make(name, obs=obs).unwrapped
    o, _ = env.reset(seed=seed)
    h, total, steps, done = BitHash(), 0.0, 0, False
    h.feed(o)
    zero = np.zeros(env.action_space.shape, np.float32)
    while not done:
        o, r, term, trunc, _ = env.step(zero)
        total += struct.unpack("<f", struct.pack("<f", r))[0]
        h.feed(o)
        h.feed([r])
        h.feed(env.native.link_poses())
        steps += 1
        done = term or trunc
    assert steps == rust["steps"]
    assert f"{h.h:016x}" == rust["hash"]
    assert total == pytest.approx(rust["return"], rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("name,nodes,edges", [("pr2", 8, 7), ("centipede", 17, 16)])
def test_the_graph_gives_nodes_edges_and_observation_slices(name, nodes, edges):
    env = ganglion.make(name).unwrapped
    g = env.graph
    assert (len(g["nodes"]), len(g["edges"])) == (nodes, edges)
    # The slices tile the flat observation in node order.
    stop = 0
    for n in g["nodes"]:
        start, end = n["obs_slice"]
        assert start == stop and end > start
        assert sum(w for _, w in n["obs_fields"]) == end - start
        stop = end
    assert stop == g["obs_dim"] == env.observation_space.shape[0]
    acts = sorted(n["actuator"] for n in g["nodes"] if n["actuator"] is not None)
    assert acts == list(range(env.action_space.shape[0]))
    assert g["nodes"][0]["type"] == "root" and g["nodes"][0]["parent"] is None
    for parent, child in g["edges"]:
        assert g["nodes"][child]["parent"] == parent


def test_info_carries_the_task_measures():
    env = ganglion.make("pr2")
    env.reset(seed=1)
    *_, info = env.step(np.zeros(7, np.float32))
    assert info["diverged"] is False and info["distance"] > 0
    env = ganglion.make("centipede")
    env.reset(seed=1)
    done = False
    while not done:
        *_, term, trunc, info = env.step(np.zeros(env.action_space.shape, np.float32))
        done = term or trunc
    assert "forward_speed" in info and np.isfinite(info["forward_speed"])


def test_bad_actions_are_refused_and_leave_the_state_unchanged():
    env = ganglion.make("pr2").unwrapped
    env.reset(seed=4)
    with pytest.raises(ValueError, match="not a finite number"):
        env.step(np.full(7, np.nan, np.float32))
    with pytest.raises(ValueError, match="action has 6 values, expected 7"):
        env.step(np.zeros(6, np.float32))
    after, *_ = env.step(np.zeros(7, np.float32))
    fresh = ganglion.make("pr2").unwrapped
    fresh.reset(seed=4)
    expected, *_ = fresh.step(np.zeros(7, np.float32))
    assert np.array_equal(after, expected)


def test_errors_are_python_exceptions_with_the_rust_message():
    with pytest.raises(ValueError, match="unknown env 'walker'"):
        ganglion.make("walker")
    with pytest.raises(ValueError, match="centipede has no observation set 'jacobian'"):
        ganglion.make("centipede", obs="jacobian")
    with pytest.raises(ValueError, match="unknown task setting"):
        ganglion.make("pr2", gravity=3)
    env = ganglion.make("pr2").unwrapped
    with pytest.raises(ganglion.EpisodeOverError):
        env.step(np.zeros(7, np.float32))
    env.reset(seed=0)
    for _ in range(env.native.max_steps):
        env.step(np.zeros(7, np.float32))
    with pytest.raises(ganglion.EpisodeOverError, match="call reset first"):
        env.step(np.zeros(7, np.float32))
    assert issubclass(ganglion.EpisodeOverError, ganglion.Error)


@pytest.mark.parametrize("env,robot", [("locomotion", "hopper"), ("locomotion", "ant"), ("locomotion", "centipede4"),
                                       ("reach", None)])
def test_the_generic_tasks_on_shipped_robots_pass_check_env(env, robot):
    e = ganglion.make(env, robot=robot)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(e.unwrapped)
    other = [str(w.message) for w in caught if not any(u in str(w.message) for u in UNAVOIDABLE)]
    assert other == []
    assert robot is None or e.unwrapped.native.robot.endswith(f"{robot}.xml")


def test_a_robot_file_runs_and_a_bad_one_is_refused(tmp_path):
    assert {"ant", "half_cheetah", "hopper", "walker2d", "centipede4"} <= set(ganglion.robot_names())
    with pytest.raises(FileNotFoundError, match="no such robot file"):
        ganglion.make("locomotion", robot=str(tmp_path / "none.xml"))
    bad = tmp_path / "bad.xml"
    bad.write_text('<mujoco model="x">\n<worldbody>\n<body name="b">\n<joint name="j" type="hinge"/>\n'
                   '<geom type="sphere" size="0.1"/>\n</body>\n</worldbody>\n<equality><weld body1="b"/></equality>\n'
                   '</mujoco>\n')
    with pytest.raises(ValueError, match="bad.xml:8"):
        ganglion.make("locomotion", robot=str(bad))
    with pytest.raises(ValueError, match="generic tasks"):
        ganglion.make("pr2", robot="ant")
