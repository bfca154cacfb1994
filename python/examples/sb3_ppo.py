"""SB3 PPO (MlpPolicy, SB3's defaults) on ganglion's pr2 task, through ganglion.sb3.VecEnv.

    python python/examples/sb3_ppo.py [--steps 300000] [--seed 0]

Trains for --steps env steps on 8 envs (wrapped in VecMonitor), then evaluates the
deterministic policy on 100 fresh episodes and prints the final end-to-target distance.
Needs stable-baselines3 (and torch).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor

import ganglion.sb3


def evaluate(model: PPO, episodes: int, seed: int) -> dict:
    env = ganglion.sb3.VecEnv("pr2", episodes, seed=seed)
    obs = env.reset()
    final = np.full(episodes, np.nan)
    returns = np.zeros(episodes)
    done = np.zeros(episodes, bool)
    while not done.all():
        action, _ = model.predict(obs, deterministic=True)
        obs, rew, dones, infos = env.step(np.clip(action, env.action_space.low, env.action_space.high))
        returns += np.where(done, 0.0, rew)
        for i in np.flatnonzero(dones & ~done):
            final[i] = infos[i]["distance"]
        done |= dones
    return {"final_distance_m": float(np.mean(final)), "median_m": float(np.median(final)),
            "mean_return": float(np.mean(returns))}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=300_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--obs", default=None, help="observation set (default: the task's)")
    args = p.parse_args()
    env = VecMonitor(ganglion.sb3.VecEnv("pr2", 8, seed=args.seed, obs=args.obs))
    model = PPO("MlpPolicy", env, seed=args.seed, verbose=0, device="cpu")
    t0 = time.time()
    model.learn(total_timesteps=args.steps, progress_bar=False)
    wall = time.time() - t0
    result = evaluate(model, 100, seed=10_000 + args.seed)
    result.update(steps=args.steps, wall_s=round(wall, 1), steps_per_s=round(args.steps / wall, 1))
    print(json.dumps(result))


if __name__ == "__main__":
    main()
