"""Shared fixtures: the workspace's release binaries (built by the README's test command
before pytest runs) and a small trained checkpoint with an eval recording."""

from __future__ import annotations

import json
import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def learner() -> pathlib.Path:
    path = pathlib.Path(os.environ.get("GANGLION_LEARNER", ROOT / "target" / "release" / "ganglion-learner"))
    if not path.exists():
        raise RuntimeError(f"{path} is missing: build it first (cargo build --workspace --release)")
    return path


def run_learner(*args: str, timeout: int = 600) -> str:
    out = subprocess.run([str(learner()), *args], capture_output=True, text=True, timeout=timeout)
    if out.returncode != 0:
        raise RuntimeError(f"ganglion-learner {' '.join(args)} failed: {out.stderr.strip().splitlines()[-1:]}")
    return out.stdout


def last_json(stdout: str) -> dict:
    lines = [line for line in stdout.splitlines() if line.strip().startswith("{")]
    return json.loads(lines[-1])


@pytest.fixture(scope="session")
def trained(tmp_path_factory):
    """A 4096-step pr2 individual run, its last checkpoint, and an eval recording of it."""
    d = tmp_path_factory.mktemp("trained")
    run_learner("train", "--steps", "4096", "--actors", "0", "--envs", "8", "--record", "none",
                "--policy", "individual", "--feature-dim", "4", "--run-dir", str(d / "run"))
    ck = sorted((d / "run" / "checkpoints").glob("*.safetensors"))[-1]
    run_learner("eval", "--checkpoint", str(ck), "--episodes", "3", "--seed", "99", "--record", str(d / "eval"))
    return ck, d / "eval"
