"""Side-by-side speed on one machine in one run (python/bench.py --help).

1. Raw env steps/s: ganglion.VecEnv("pr2", 8) against Gymnasium's MuJoCo Pusher-v5 in a
   SyncVectorEnv of 8, the same random actions for both (pr2 is Pusher's arm).
2. The Python overhead: the same 8 envs and actions stepped by a Rust loop on one thread
   (target: ganglion.VecEnv reaches >= 80 % of it, goal 95 %).
3. SB3 PPO (MlpPolicy, defaults) steps/s on each env (needs stable-baselines3).
4. ganglion's own `ganglion-learner train` steps/s.

Prints one JSON object. Do not run it beside a build or a training run.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import pathlib
import platform
import subprocess
import tempfile
import time

import numpy as np

import ganglion

ROOT = pathlib.Path(__file__).resolve().parents[1]


def ganglion_env_rate(actions: np.ndarray, repeats: int) -> tuple[float, float]:
    """(Python VecEnv steps/s, Rust loop steps/s), best of `repeats`, env steps = T × 8."""
    n_steps = actions.shape[0] * actions.shape[1]
    py, rust = [], []
    for _ in range(repeats):
        v = ganglion.VecEnv("pr2", actions.shape[1], seed=1)
        v.reset()
        t0 = time.perf_counter()
        for a in actions:
            v.step_async(a)
            v.step_wait()
        py.append(n_steps / (time.perf_counter() - t0))
        v = ganglion.VecEnv("pr2", actions.shape[1], seed=1)
        v.reset()
        rust.append(n_steps / v._native.time_rust_loop(actions))
    return max(py), max(rust)


def pusher_rate(actions: np.ndarray, repeats: int) -> float | None:
    if importlib.util.find_spec("mujoco") is None:
        return None
    import gymnasium

    best = 0.0
    for _ in range(repeats):
        env = gymnasium.vector.SyncVectorEnv([lambda: gymnasium.make("Pusher-v5") for _ in range(actions.shape[1])])
        env.reset(seed=1)
        t0 = time.perf_counter()
        for a in actions:
            env.step(a)
        best = max(best, actions.shape[0] * actions.shape[1] / (time.perf_counter() - t0))
        env.close()
    return best


def sb3_rate(make_env, steps: int) -> float | None:
    if importlib.util.find_spec("stable_baselines3") is None:
        return None
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    model = PPO("MlpPolicy", VecMonitor(make_env()), verbose=0, device="cpu", seed=0)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    return steps / (time.perf_counter() - t0)


def ganglion_train_rate(steps: int) -> float:
    learner = os.environ.get("GANGLION_LEARNER", ROOT / "target" / "release" / "ganglion-learner")
    with tempfile.TemporaryDirectory() as d:
        out = subprocess.run([str(learner), "train", "--steps", str(steps), "--record", "none", "--run-dir",
                              f"{d}/run", "--json"], capture_output=True, text=True, check=True)
    return json.loads([l for l in out.stdout.splitlines() if l.startswith("{")][-1])["steps_per_s"]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env-steps", type=int, default=2000, help="vector steps of the raw-env comparison")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--sb3-steps", type=int, default=20480, help="SB3 PPO steps per env (0: skip)")
    p.add_argument("--train-steps", type=int, default=102400, help="ganglion train steps (0: skip)")
    args = p.parse_args()
    n = 8
    actions = np.random.default_rng(0).uniform(-2, 2, (args.env_steps, n, 7)).astype(np.float32)
    py, rust = ganglion_env_rate(actions, args.repeats)
    out = {
        "machine": f"{os.cpu_count()} cores, {platform.processor() or platform.machine()}",
        "ganglion_vecenv_steps_per_s": round(py),
        "rust_loop_steps_per_s": round(rust),
        "python_over_rust": round(py / rust, 3),
        "pusher_v5_sync_steps_per_s": None,
    }
    pusher = pusher_rate(actions, args.repeats)
    if pusher:
        out["pusher_v5_sync_steps_per_s"] = round(pusher)
        out["ganglion_over_pusher"] = round(py / pusher, 2)
    if args.sb3_steps:
        import gymnasium

        out["sb3_ppo_ganglion_steps_per_s"] = sb3_rate(lambda: ganglion.sb3.VecEnv("pr2", n, seed=0), args.sb3_steps)
        if pusher:
            from stable_baselines3.common.vec_env import DummyVecEnv

            out["sb3_ppo_pusher_steps_per_s"] = sb3_rate(
                lambda: DummyVecEnv([lambda: gymnasium.make("Pusher-v5") for _ in range(n)]), args.sb3_steps)
    if args.train_steps:
        out["ganglion_train_steps_per_s"] = ganglion_train_rate(args.train_steps)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
