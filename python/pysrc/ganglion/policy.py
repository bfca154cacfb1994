"""``ganglion.Policy``: a policy trained by ``ganglion-learner train``, acting in Rust."""

from __future__ import annotations

import os

import numpy as np

from ganglion import _native


class Policy:
    """A trained policy: its checkpoint's parameters and frozen observation normaliser.

    ``act`` takes raw observations (what the envs return), a batch (B, obs_dim) or one
    (obs_dim,), and gives actions of the same batch shape: the means with
    ``deterministic=True`` (exactly what ``eval`` applies), else Gaussian samples whose noise
    is fixed by ``seed``.
    """

    def __init__(self, native: _native.Policy):
        self._native = native

    @classmethod
    def load(cls, checkpoint: str | os.PathLike, seed: int = 0) -> "Policy":
        return cls(_native.Policy.load(os.fspath(checkpoint), seed))

    def act(self, obs, deterministic: bool = True) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32)
        single = x.ndim == 1
        if single:
            x = x[None, :]
        a = self._native.act(np.ascontiguousarray(x), deterministic)
        return a[0] if single else a

    def describe(self) -> dict:
        """The run it came from and its exact parameter counts by component."""
        return self._native.describe()

    @property
    def env(self) -> str:
        return self._native.env

    @property
    def obs_set(self) -> str:
        return self._native.obs_set

    @property
    def robot(self) -> str | None:
        """The robot of a generic task as ``make(robot=)`` takes it (None for pr2 and centipede)."""
        return self._native.robot

    @property
    def obs_dim(self) -> int:
        return self._native.obs_dim

    @property
    def action_dim(self) -> int:
        return self._native.action_dim

    def __repr__(self) -> str:
        d = self.describe()
        return f"Policy({d['policy']} k={d['feature_dim']} on {d['env']}/{d['obs']}, step {d['step']})"
