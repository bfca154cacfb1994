"""ganglion beside MuJoCo from Python: the `gymnasium` observation set equals Gymnasium v5's at
the same states, the state-only reward terms are equal, set_state/state round-trip on every
MJCF robot, and render_mode="rgb_array" draws real frames through MuJoCo's renderer.

MuJoCo and Gymnasium's MuJoCo envs are required here (python/tests/requirements.txt; CI
installs them and the EGL libraries): nothing is skipped when they are missing.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import ganglion
import gymnasium

GYM = [("half_cheetah", "HalfCheetah-v5"), ("hopper", "Hopper-v5"), ("walker2d", "Walker2d-v5"), ("ant", "Ant-v5")]


def pair(robot: str, gid: str):
    ours = ganglion.make("locomotion", robot=robot, obs="gymnasium").unwrapped
    kw = {"include_cfrc_ext_in_observation": False} if robot == "ant" else {}
    theirs = gymnasium.make(gid, **kw).unwrapped
    theirs.reset(seed=0)
    return ours, theirs


def random_state(theirs, rng, fast: bool):
    m = theirs.model
    qpos = theirs.init_qpos + rng.uniform(-0.1, 0.1, m.nq)
    if m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE:
        q = rng.normal(size=4) * [1, 0.1, 0.1, 0.1]
        q[0] = abs(q[0]) + 1
        qpos[3:7] = q / np.linalg.norm(q)
    qvel = rng.uniform(-15, 15, m.nv) if fast else rng.uniform(-0.5, 0.5, m.nv)
    return qpos, qvel


@pytest.mark.parametrize("robot,gid", GYM)
def test_gymnasium_observation_equals_gymnasium_v5_at_20_states(robot, gid):
    ours, theirs = pair(robot, gid)
    assert ours.observation_space.shape == theirs.observation_space.shape
    rng = np.random.default_rng(7)
    clipped = False
    for i in range(20):
        qpos, qvel = random_state(theirs, rng, fast=i >= 15)
        theirs.set_state(qpos, qvel)
        want = theirs._get_obs()
        ours.set_state(qpos, qvel)
        got = np.asarray(ours.observation(), np.float64)
        rel = np.abs(got - want) / np.maximum(1.0, np.abs(want))
        assert rel.max() <= 1e-5, f"{robot} state {i}: entry {rel.argmax()} ours {got[rel.argmax()]}, Gymnasium {want[rel.argmax()]}"
        clipped |= bool(np.any(np.abs(want) == 10.0))
    if robot in ("hopper", "walker2d"):
        assert clipped, f"{robot}: no state reached Gymnasium's ±10 velocity clip"


@pytest.mark.parametrize("robot,gid", GYM)
def test_control_cost_and_healthy_reward_of_one_step_are_gymnasiums(robot, gid):
    ours, theirs = pair(robot, gid)
    rng = np.random.default_rng(3)
    for _ in range(5):
        qpos, qvel = random_state(theirs, rng, fast=False)
        action = rng.uniform(-0.9, 0.9, theirs.action_space.shape).astype(np.float32)
        theirs.set_state(qpos, qvel)
        _, _, _, _, want = theirs.step(action)
        ours.reset(seed=0)
        ours.set_state(qpos, qvel)
        _, _, _, _, got = ours.step(action)
        assert got["reward_ctrl"] == pytest.approx(want["reward_ctrl"], rel=1e-5), robot
        if "reward_survive" in want:
            assert got["reward_survive"] == pytest.approx(want["reward_survive"]), robot


@pytest.mark.parametrize("env,robot", [("pr2", None), ("centipede", None), ("locomotion", "hopper"),
                                       ("locomotion", "ant"), ("locomotion", "centipede8")])
def test_set_state_and_state_round_trip_on_every_kind_of_robot(env, robot):
    e = ganglion.make(env, robot=robot).unwrapped
    e.reset(seed=1)
    e.step(e.action_space.sample())
    qpos, qvel = e.state()
    model = mujoco.MjModel.from_xml_string(e.native.mjcf)
    assert (len(qpos), len(qvel)) == (model.nq, model.nv)
    e.set_state(qpos, qvel)
    q2, v2 = e.state()
    np.testing.assert_allclose(q2, qpos, atol=1e-6)
    np.testing.assert_allclose(v2, qvel, atol=1e-5)
    with pytest.raises(ValueError, match="qpos has"):
        e.set_state(qpos[:-1], qvel)
    with pytest.raises(ValueError, match="not a finite number"):
        e.set_state(qpos, np.full_like(qvel, np.nan))


def test_graph_tasks_refuse_gymnasium_on_other_envs():
    with pytest.raises(ValueError, match="observation set 'gymnasium'"):
        ganglion.make("pr2", obs="gymnasium")


def test_pr2_frames_through_mujocos_renderer_are_real_and_move():
    e = ganglion.make("pr2", render_mode="rgb_array")
    e.reset(seed=1)
    frames = []
    for _ in range(10):
        e.step(np.full(e.action_space.shape, 1.0, np.float32))
        f = e.render()
        assert isinstance(f, np.ndarray) and f.dtype == np.uint8 and f.shape == (360, 480, 3)
        assert f.std() > 1.0, "a blank frame"
        frames.append(f.astype(np.int32))
    diffs = [np.abs(a - b).mean() for a, b in zip(frames, frames[1:])]
    assert min(diffs) > 0.0, f"consecutive frames are equal: {diffs}"
    e.close()


def test_render_mode_other_than_rgb_array_is_refused():
    with pytest.raises(ValueError, match="rgb_array"):
        ganglion.make("pr2", render_mode="depth_array")
