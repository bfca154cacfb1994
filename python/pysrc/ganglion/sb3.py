"""``ganglion.sb3.VecEnv``: ``ganglion.VecEnv`` as a subclass of Stable-Baselines3's ``VecEnv``.

SB3 wraps anything that is not an instance of its own ``VecEnv`` in a ``DummyVecEnv``, so the
class must really derive from it; SB3 is imported here, and only here.
"""

from __future__ import annotations

try:
    from stable_baselines3.common.vec_env import VecEnv as _SB3VecEnv
except ImportError as e:  # pragma: no cover - depends on the environment
    raise ImportError(
        "ganglion.sb3 needs Stable-Baselines3: pip install stable-baselines3 (or pip install './python[sb3]')"
    ) from e

from ganglion.vec_env import VecEnv as _VecEnv


class VecEnv(_VecEnv, _SB3VecEnv):
    """``ganglion.VecEnv(env, n_envs, seed=None, obs=None, threads=1)``, usable wherever SB3
    takes a ``VecEnv`` (``PPO("MlpPolicy", ganglion.sb3.VecEnv("pr2", 8))``, ``VecMonitor``,
    ``VecNormalize``)."""

    def __init__(self, env: str, n_envs: int, seed: int | None = None, obs: str | None = None, threads: int = 1,
                 robot: str | None = None):
        _VecEnv.__init__(self, env, n_envs, seed=seed, obs=obs, threads=threads, robot=robot)
        seeds = self._seeds
        _SB3VecEnv.__init__(self, n_envs, self.observation_space, self.action_space)
        self._seeds = seeds
