"""ganglion.VecEnv (SB3 semantics), the Gymnasium VectorEnv adapter and the SB3 subclass."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

import ganglion
from ganglion.vector import VectorEnv


def single_episode(name, seed, actions):
    env = ganglion.make(name).unwrapped
    obs = [env.reset(seed=seed)[0]]
    for a in actions:
        o, *_ = env.step(a)
        obs.append(o)
    return np.array(obs)


def test_auto_reset_gives_terminal_observation_and_the_next_seeded_episode():
    v = ganglion.VecEnv("pr2", 4, seed=10)
    first = v.reset()
    zero = np.zeros((4, 7), np.float32)
    seen = [first]
    for t in range(100):
        obs, rew, dones, infos = v.step(zero)
        seen.append(obs)
        assert rew.dtype == np.float32 and dones.dtype == bool
        if t < 99:
            assert not dones.any() and "terminal_observation" not in infos[0]
    assert dones.all()
    for i in range(4):
        ref = single_episode("pr2", 10 + i, [zero[i]] * 100)
        assert np.array_equal(np.array(seen[:100])[:, i], ref[:100])
        assert np.array_equal(infos[i]["terminal_observation"], ref[100])
        assert infos[i]["TimeLimit.truncated"] is True
        nxt = ganglion.make("pr2").unwrapped.reset(seed=ganglion.auto_reset_seed(10 + i, 1))[0]
        assert np.array_equal(obs[i], nxt)
    v.close()


def test_threads_give_the_same_bits_as_one_thread():
    rng = np.random.default_rng(0)
    actions = rng.uniform(-2, 2, (120, 6, 7)).astype(np.float32)
    outs = []
    for threads in (1, 2):
        v = ganglion.VecEnv("pr2", 6, seed=3, threads=threads)
        o = [v.reset()]
        for a in actions:
            o.append(v.step(a)[0])
        outs.append(np.array(o))
    assert np.array_equal(outs[0], outs[1])


def test_seed_get_attr_and_the_rest_of_the_protocol():
    v = ganglion.VecEnv("centipede", 3)
    assert v.seed(7) == [7, 8, 9]
    a = v.reset()
    assert np.array_equal(a[1], ganglion.make("centipede").unwrapped.reset(seed=8)[0])
    b = v.reset()  # no seed(): fresh episodes
    assert not np.array_equal(a, b)
    assert v.get_attr("render_mode") == [None] * 3
    assert v.get_attr("max_steps", indices=[0]) == [ganglion.make("centipede").unwrapped.native.max_steps]
    assert len(v.get_attr("graph")[0]["nodes"]) == 17
    assert v.env_is_wrapped(object) == [False] * 3
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        v.get_attr("nope")
    with pytest.raises(AttributeError):
        v.set_attr("dt", 1.0)
    with pytest.raises(RuntimeError, match="without step_async"):
        v.step_wait()


def test_a_bad_batch_is_refused_before_any_env_moves():
    v = ganglion.VecEnv("pr2", 2, seed=1)
    v.reset()
    bad = np.zeros((2, 7), np.float32)
    bad[1, 3] = np.inf
    with pytest.raises(ValueError, match=r"actions\[1, 3\] is inf"):
        v.step(bad)
    with pytest.raises(ValueError, match="expected \\(2, 7\\)"):
        v._native.step(np.zeros((3, 7), np.float32))
    obs, *_ = v.step(np.zeros((2, 7), np.float32))
    ref = single_episode("pr2", 1, [np.zeros(7, np.float32)])
    assert np.array_equal(obs[0], ref[1])
    with pytest.raises(ValueError, match="n_envs = 0"):
        ganglion.VecEnv("pr2", 0)


def test_the_gymnasium_vector_env_resets_in_the_same_step():
    v = VectorEnv("pr2", 3)
    assert v.metadata["autoreset_mode"].name == "SAME_STEP"
    obs, _ = v.reset(seed=20)
    assert np.array_equal(obs[2], ganglion.make("pr2").unwrapped.reset(seed=22)[0])
    for _ in range(100):
        obs, rew, term, trunc, infos = v.step(np.zeros((3, 7), np.float32))
    assert trunc.all() and not term.any()
    assert infos["_final_obs"].all() and infos["final_obs"][0].shape == (69,)
    assert np.array_equal(obs[0], ganglion.make("pr2").unwrapped.reset(seed=ganglion.auto_reset_seed(20, 1))[0])


@pytest.mark.skipif(importlib.util.find_spec("stable_baselines3") is None,
                    reason="Stable-Baselines3 is optional (not a test dependency)")
def test_the_sb3_subclass_is_an_sb3_vec_env():
    from stable_baselines3.common.vec_env import VecEnv as SB3VecEnv
    from stable_baselines3.common.vec_env import VecMonitor

    import ganglion.sb3

    v = ganglion.sb3.VecEnv("pr2", 4, seed=1)
    assert isinstance(v, SB3VecEnv)
    m = VecMonitor(v)
    m.reset()
    for _ in range(100):
        _, _, dones, infos = m.step(np.zeros((4, 7), np.float32))
    assert dones.all() and "episode" in infos[0]
