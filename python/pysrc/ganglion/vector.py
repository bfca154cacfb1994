"""``ganglion.vector.VectorEnv``: the Rust vector env as a Gymnasium 1.x ``VectorEnv``, with
``autoreset_mode`` ``SAME_STEP``: a done env's row of ``obs`` is already its next episode's
first observation, and ``infos["final_obs"]`` / ``infos["final_info"]`` (masked by
``infos["_final_obs"]``) hold how the episode ended, as ``SyncVectorEnv`` gives them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector import VectorEnv as _GymVectorEnv
from gymnasium.vector.utils import batch_space

from ganglion import _native
from ganglion.envs import GanglionEnv

_SEED_BOUND = 2**63


class VectorEnv(_GymVectorEnv):
    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, env: str, num_envs: int, obs: str | None = None, threads: int = 1, robot: str | None = None):
        self._native = _native.VecEnv(env, num_envs, obs, threads, robot)
        proto = GanglionEnv(env, obs=obs, robot=robot)
        self.num_envs = num_envs
        self.single_observation_space = proto.observation_space
        self.single_action_space = proto.action_space
        self.observation_space = batch_space(proto.observation_space, num_envs)
        self.action_space = batch_space(proto.action_space, num_envs)
        self.render_mode = None
        self._key = "distance" if env in ("pr2", "reach") else "x_position"

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        if options:
            raise ValueError(f"ganglion envs take no reset options (got {options})")
        super().reset(seed=seed if isinstance(seed, int) else None)
        if seed is None:
            seed = [None] * self.num_envs
        elif isinstance(seed, int):
            seed = [seed + i for i in range(self.num_envs)]
        if len(seed) != self.num_envs:
            raise ValueError(f"{len(seed)} seeds for num_envs={self.num_envs}")
        seeds = [int(s) if s is not None else int(self.np_random.integers(0, _SEED_BOUND)) for s in seed]
        return self._native.reset(seeds), {}

    def step(self, actions):
        a = np.ascontiguousarray(np.asarray(actions, dtype=np.float32).reshape(self.num_envs, -1))
        obs, rewards, term, trunc, diverged, final_obs, metric, _ = self._native.step(a)
        infos: dict[str, Any] = {self._key: metric.astype(np.float64), f"_{self._key}": np.ones(self.num_envs, bool)}
        done = term | trunc
        if done.any():
            fo = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                fo[i] = final_obs[i]
            infos["final_obs"] = fo
            infos["_final_obs"] = done.copy()
            infos["final_info"] = {
                "diverged": diverged.copy(),
                "_diverged": done.copy(),
                self._key: metric.astype(np.float64),
                f"_{self._key}": done.copy(),
            }
            infos["_final_info"] = done.copy()
        return obs, rewards.astype(np.float64), term, trunc, infos
