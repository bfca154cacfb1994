"""ganglion from Python: robot envs with their joint graphs, a batched vector env, and trained
graph policies, all running in Rust.

- ``ganglion.make(env, obs=None)``: a ``gymnasium.Env`` ("pr2", "centipede").
- ``ganglion.VecEnv(env, n_envs, seed=..., obs=None, threads=1)``: SB3's vector-env protocol,
  stepping every env in Rust with the GIL released; needs only NumPy.
- ``ganglion.sb3.VecEnv``: the same as a subclass of Stable-Baselines3's ``VecEnv``.
- ``ganglion.vector.VectorEnv``: the same as a Gymnasium 1.x ``VectorEnv`` (same-step autoreset).
- ``ganglion.Policy.load(checkpoint)``: a policy trained by ``ganglion-learner train``.
- ``ganglion.render_episode(checkpoint, "episode.mp4", seed=0)``: one episode's frames, drawn
  by MuJoCo's renderer (``pip install './python[mujoco]'``; ``make(..., render_mode="rgb_array")``).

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
    "render_episode",
]


def __getattr__(name):
    # ganglion.sb3 and ganglion.vector import their frameworks only when asked for.
    if name == "render_episode":
        from ganglion.render import render_episode

        return render_episode
    if name in ("sb3", "vector", "render"):
        import importlib

        return importlib.import_module(f"ganglion.{name}")
    raise AttributeError(f"module 'ganglion' has no attribute {name!r}")
