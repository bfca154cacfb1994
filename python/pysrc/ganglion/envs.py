"""``ganglion.make``: ganglion's tasks as Gymnasium envs."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from ganglion import _native

# The largest seed drawn when reset() is called without one (Rust seeds are u64).
_SEED_BOUND = 2**63


def env_id(env: str) -> str:
    """The Gymnasium id ganglion registers for task ``env``: ``ganglion/<env>-v0``."""
    return f"ganglion/{env}-v0"


def register_all() -> None:
    """Registers every task with Gymnasium, so ``gymnasium.make("ganglion/pr2-v0")`` works.
    No ``max_episode_steps``: the tasks truncate at their own time limit."""
    for name in _native.env_names():
        if env_id(name) not in gymnasium.registry:
            gymnasium.register(id=env_id(name), entry_point="ganglion.envs:GanglionEnv", kwargs={"env": name})


def make(env: str, obs: str | None = None, robot: str | None = None, render_mode: str | None = None,
         width: int = 480, height: int = 360, **task: Any) -> gymnasium.Env:
    """A ``gymnasium.Env`` of task ``env`` with observation set ``obs`` (the task's default when
    None; see ``ganglion.obs_sets(env)``). ``env`` is "pr2" or "centipede" (built-in robots), or
    the generic "locomotion" or "reach" on ``robot``: a shipped robot's name
    (``ganglion.robot_names()``: ant, half_cheetah, hopper, walker2d, centipede4, …) or an MJCF
    file's path (default: ant for locomotion, the PR2 arm for reach). Made through
    ``gymnasium.make`` (so it has a spec and Gymnasium's order and API checks;
    ``env.unwrapped`` is the :class:`GanglionEnv`).

    ``render_mode="rgb_array"`` draws frames with MuJoCo's own renderer (``width`` × ``height``;
    needs ``pip install './python[mujoco]'``; see :mod:`ganglion.render`), so Gymnasium's
    ``RecordVideo`` works unchanged. ``obs="gymnasium"`` (locomotion on half_cheetah, hopper,
    walker2d, ant) is Gymnasium v5's own observation, so a policy crosses between the two
    simulators with no adapter.

    The tasks take no further settings yet; any ``task`` keyword is refused by name.
    """
    if task:
        raise ValueError(f"{env}: unknown task setting(s) {', '.join(sorted(task))} (this task takes none)")
    if env not in _native.env_names():
        raise ValueError(f"unknown env {env!r} ({' or '.join(_native.env_names())})")
    register_all()
    return gymnasium.make(env_id(env), obs=obs, robot=robot, render_mode=render_mode, width=width, height=height)


class GanglionEnv(gymnasium.Env):
    """One ganglion env. ``reset(seed=S)`` gives exactly the episode Rust's ``reset(S)`` gives.

    Observations are raw (unnormalised) float32: the per-node slices of ``self.graph``
    concatenated in node order. Actions are clipped to the actuators' control range by the
    env itself. The time limit is the task's own (``truncated``); Gymnasium's ``TimeLimit`` is
    not needed. ``info`` carries ``diverged`` and the task's measures: pr2 ``distance`` (end to
    target, m; ``final_distance`` at the end), centipede ``x_position`` (m; ``forward_speed``,
    m/s over the episode, at the end); locomotion also each reward term by Gymnasium's names
    (``reward_forward``, ``reward_ctrl``, ``reward_contact``, ``reward_survive``).

    As Gymnasium's ``MujocoEnv``: ``set_state(qpos, qvel)`` puts the robot in a MuJoCo state,
    ``state()`` reads it back, and ``observation()`` is the current observation.
    """

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, env: str = "pr2", obs: str | None = None, robot: str | None = None,
                 render_mode: str | None = None, width: int = 480, height: int = 360):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r} is not offered (\"rgb_array\", or record MCAP files with eval --record)")
        self._env = _native.Env(env, obs, robot)
        self.render_mode = render_mode
        self._size = (int(width), int(height))
        self._view = None
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self._env.dt))}
        if render_mode == "rgb_array":
            from ganglion.render import MujocoView

            self._view = MujocoView(self._env, *self._size)
        self.observation_space = spaces.Box(-np.inf, np.inf, (self._env.obs_dim,), np.float32)
        self.action_space = spaces.Box(self._env.action_low, self._env.action_high, dtype=np.float32)
        self.spec_name = env
        self._x0 = 0.0

    @property
    def graph(self) -> dict:
        """The joint graph: ``nodes`` (each with name, type, actuator, joint, parent,
        ``obs_slice`` = (start, stop) of the flat observation, and ``obs_fields``),
        ``edges`` as (parent, child) node indices, ``node_types``, ``obs_dim``, ``action_dim``."""
        return self._env.graph

    @property
    def native(self) -> _native.Env:
        """The Rust env (link poses, target, obs description)."""
        return self._env

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(0, _SEED_BOUND))
        elif not 0 <= seed < 2**64:
            raise ValueError(f"seed = {seed} is not a u64")
        obs = self._env.reset(seed)
        self._x0 = self._env.task_metric
        return obs, self._info(done=False)

    def step(self, action):
        a = np.asarray(action, dtype=np.float32).reshape(-1)
        obs, reward, terminated, truncated, diverged = self._env.step(np.ascontiguousarray(a))
        info = self._info(done=terminated or truncated)
        info["diverged"] = diverged
        return obs, float(reward), bool(terminated), bool(truncated), info

    def set_state(self, qpos, qvel) -> None:
        """Puts the robot in MuJoCo's state (``qpos``, ``qvel``), as ``MujocoEnv.set_state``:
        a free root's position and quaternion (w, x, y, z), then its linear velocity (world)
        and angular velocity (body frame); hinges and slides in file order."""
        self._env.set_state(np.ascontiguousarray(qpos, dtype=np.float64),
                            np.ascontiguousarray(qvel, dtype=np.float64))

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """The current state as MuJoCo's (qpos, qvel)."""
        return self._env.mujoco_state()

    def observation(self) -> np.ndarray:
        """The current observation (what ``step`` would return now)."""
        return self._env.obs

    def render(self):
        """An RGB frame (height, width, 3) of the current state with ``render_mode="rgb_array"``."""
        if self._view is None:
            gymnasium.logger.warn('render() without render_mode="rgb_array" gives nothing')
            return None
        return self._view.frame()

    def close(self):
        if self._view is not None:
            self._view.close()
            self._view = None

    def _info(self, done: bool) -> dict:
        m = self._env.task_metric
        info: dict[str, Any] = {"diverged": False}
        if self._env.name in ("pr2", "reach"):
            info["distance"] = m
            if done:
                info["final_distance"] = m
        else:
            info["x_position"] = m
            info.update(self._env.reward_terms)
            if done and self._env.t > 0:
                info["forward_speed"] = (m - self._x0) / (self._env.t * self._env.dt)
        return info
