"""``ganglion.VecEnv``: n envs stepped together in Rust, with Stable-Baselines3's vector-env
semantics. It needs only NumPy (and Gymnasium for its spaces); ``ganglion.sb3.VecEnv`` is
the same class registered as an SB3 ``VecEnv``.

Seeds: ``VecEnv(env, n, seed=S)`` starts env i at the episode of seed ``S + i``, exactly
``ganglion.make(env).reset(seed=S + i)``. A done env resets itself at once; its j-th later
episode has a seed derived in Rust from its first (``derive_seed(S + i, [AUTO_RESET, j])``),
so a run is a pure function of the seeds and the actions. ``seed(S)`` sets the seeds of the
next ``reset()`` the same way; a ``reset()`` without ``seed()`` draws fresh seeds from a
generator seeded by the constructor's seed.
"""

from __future__ import annotations

from typing import Any, Iterable, Sequence

import numpy as np

from ganglion import _native
from ganglion.envs import GanglionEnv

_SEED_BOUND = 2**63


class VecEnv:
    """``n_envs`` envs of task ``env`` stepped in Rust; ``threads`` > 1 steps them in
    parallel threads. Implements SB3's ``VecEnv`` protocol: ``reset``, ``step_async`` /
    ``step_wait`` (and ``step``), auto-reset with ``terminal_observation`` and
    ``TimeLimit.truncated`` in ``infos``, ``seed``, ``get_attr`` / ``set_attr`` /
    ``env_method`` / ``env_is_wrapped``, ``close``.
    """

    def __init__(self, env: str, n_envs: int, seed: int | None = None, obs: str | None = None, threads: int = 1,
                 robot: str | None = None):
        self._native = _native.VecEnv(env, n_envs, obs, threads, robot)
        # One Python-side env for what is the same in every env: spaces, graph, metadata.
        self._proto = GanglionEnv(env, obs=obs, robot=robot)
        self.env_name = env
        self.num_envs = n_envs
        self.observation_space = self._proto.observation_space
        self.action_space = self._proto.action_space
        self.render_mode = None
        self.metadata = {"render_modes": []}
        self.reset_infos: list[dict[str, Any]] = [{} for _ in range(n_envs)]
        self._options: list[dict[str, Any]] = [{} for _ in range(n_envs)]
        self._draw = np.random.default_rng(seed)
        self._seeds: list[int | None] = [None] * n_envs
        if seed is not None:
            self.seed(seed)
        self._actions: np.ndarray | None = None
        self._is_pr2 = env in ("pr2", "reach")
        self._closed = False

    # -- seeding ------------------------------------------------------------------------

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seeds of the next ``reset()``: env i gets ``seed + i``."""
        if seed is None:
            seed = int(self._draw.integers(0, 2**32))
        self._seeds = [seed + i for i in range(self.num_envs)]
        return self._seeds

    def _reset_seeds(self) -> None:
        self._seeds = [None] * self.num_envs

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        if options:
            raise ValueError(f"ganglion envs take no reset options (got {options})")

    # -- stepping -----------------------------------------------------------------------

    def reset(self) -> np.ndarray:
        seeds = [int(s) if s is not None else int(self._draw.integers(0, _SEED_BOUND)) for s in self._seeds]
        self._reset_seeds()
        obs = self._native.reset(seeds)
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.ascontiguousarray(np.asarray(actions, dtype=np.float32).reshape(self.num_envs, -1))

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        actions, self._actions = self._actions, None
        obs, rewards, term, trunc, diverged, final_obs, metric, length = self._native.step(actions)
        dones = term | trunc
        key = "distance" if self._is_pr2 else "x_position"
        infos: list[dict[str, Any]] = [{key: float(m)} for m in metric]
        for i in np.flatnonzero(dones):
            info = infos[i]
            info["terminal_observation"] = final_obs[i]
            info["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            info["diverged"] = bool(diverged[i])
            info["episode_length"] = int(length[i])
        return obs, rewards, dones, infos

    def step(self, actions: np.ndarray):
        self.step_async(actions)
        return self.step_wait()

    def close(self) -> None:
        self._closed = True

    # -- attributes -----------------------------------------------------------------------

    def _indices(self, indices: None | int | Iterable[int]) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        """An attribute of each env: ``render_mode``, ``metadata``, the spaces, ``graph``,
        ``spec_name``, or a property of the Rust env (``max_steps``, ``dt``, ``obs_set``…)."""
        n = len(self._indices(indices))
        if attr_name == "render_mode":
            return [None] * n
        for owner in (self._proto, self._proto.native):
            if hasattr(owner, attr_name):
                return [getattr(owner, attr_name)] * n
        raise AttributeError(f"ganglion envs have no attribute {attr_name!r}")

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError(f"ganglion envs have no settable attributes (asked to set {attr_name!r})")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        if method_name in ("get_wrapper_attr", "get_attr"):
            return self.get_attr(method_args[0], indices)
        raise AttributeError(f"ganglion envs have no method {method_name!r} callable through env_method")

    def env_is_wrapped(self, wrapper_class: type, indices=None) -> list[bool]:
        """Always False: the envs are Rust objects without Gymnasium wrappers."""
        return [False] * len(self._indices(indices))

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs

    def render(self, mode: str | None = None) -> None:
        raise NotImplementedError("ganglion envs do not render; record MCAP files with eval --record")

    @property
    def unwrapped(self) -> "VecEnv":
        return self

    def __repr__(self) -> str:
        return f"ganglion.VecEnv({self.env_name!r}, {self.num_envs}, obs={self._proto.native.obs_set!r})"
