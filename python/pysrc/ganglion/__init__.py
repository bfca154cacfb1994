"""ganglion from Python: robot envs with their joint graphs, a batched vector env, and trained
graph policies, all running in Rust.

- ``ganglion.make(env, obs=None)``: a ``gymnasium.Env`` ("pr2", "centipede").
- ``ganglion.VecEnv(env, n_envs, seed=..., obs=None, threads=1)``: SB3's vector-env protocol,
  stepping every env in Rust with the GIL released; needs only NumPy.
- ``ganglion.sb3.VecEnv``: the same as a subclass of Stable-Baselines3's ``VecEnv``.
- ``ganglion.vector.VectorEnv``: the same as a Gymnasium 1.x ``VectorEnv`` (same-step autoreset).
- ``ganglion.Policy.load(checkpoint)``: a policy trained by ``ganglion-learner train``.

A seed gives the same episode here as in Rust: ``make("pr2").reset(seed=S)`` is
``ganglion-learner rollout --env pr2 --seed S``.
"""

from ganglion._native import (
    REVISION,
    CheckpointError,
    EpisodeOverError,
    Error,
    __version__,
    auto_reset_seed,
    env_names,
    obs_sets,
    robot_names,
)
from ganglion.envs import GanglionEnv, make, register_all
from ganglion.policy import Policy
from ganglion.vec_env import VecEnv

register_all()

__all__ = [
    "make",
    "GanglionEnv",
    "VecEnv",
    "Policy",
    "Error",
    "CheckpointError",
    "EpisodeOverError",
    "env_names",
    "auto_reset_seed",
    "obs_sets",
    "robot_names",
    "__version__",
    "REVISION",
]


def __getattr__(name):
    # ganglion.sb3 and ganglion.vector import their frameworks only when asked for.
    if name in ("sb3", "vector"):
        import importlib

        return importlib.import_module(f"ganglion.{name}")
    raise AttributeError(f"module 'ganglion' has no attribute {name!r}")
