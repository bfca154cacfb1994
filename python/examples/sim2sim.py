"""Policies that cross between ganglion (rapier) and Gymnasium's MuJoCo envs, both ways.

    # SB3 PPO, 1M steps in Gymnasium's <Robot>-v5 (VecNormalize), saved to OUT/sb3-ROBOT-sSEED/
    python python/examples/sim2sim.py train-sb3 --robot half_cheetah --seed 0 --out docs/results/sim2sim
    # ganglion's PPO, 1M steps on the `gymnasium` observation set with an mlp policy
    ganglion-learner train --env locomotion --robot common/assets/half_cheetah.xml --obs gymnasium \\
        --policy mlp --feature-dim 64 --steps 1000000 --seed 0 --run-dir recordings/s2s-half_cheetah-s0
    # both policies at home and across, 20 episodes each; prints one JSON line per robot
    python python/examples/sim2sim.py eval --robot half_cheetah \\
        --ganglion recordings/s2s-half_cheetah-s0/checkpoints/final.safetensors \\
        --sb3 docs/results/sim2sim/sb3-half_cheetah-s0

"Home" is the simulator a policy trained in, "across" the other one; the ratio is across / home
(mean returns over 20 episodes, deterministic actions). No adapter sits between them: ganglion's
`gymnasium` observation set is Gymnasium v5's vector (`ganglion.make("locomotion", robot=...,
obs="gymnasium")`), and the SB3 policy's VecNormalize statistics are applied to either side's
raw observation the same way. Ant is Ant-v5 with include_cfrc_ext_in_observation=False (27
wide), as ganglion's set. Needs stable-baselines3 (and torch) and `pip install './python[mujoco]'`.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import time

import numpy as np

GYM_IDS = {"half_cheetah": "HalfCheetah-v5", "hopper": "Hopper-v5", "walker2d": "Walker2d-v5", "ant": "Ant-v5"}


def gym_env(robot: str):
    import gymnasium

    kw = {"include_cfrc_ext_in_observation": False} if robot == "ant" else {}
    return gymnasium.make(GYM_IDS[robot], **kw)


def ganglion_env(robot: str):
    import ganglion

    return ganglion.make("locomotion", robot=robot, obs="gymnasium")


def episodes(env, act, n: int, seed: int) -> list[float]:
    """Returns of `n` episodes of `env` (seeds seed, seed+1, ...) under `act(obs) -> action`."""
    low, high = env.action_space.low, env.action_space.high
    out = []
    for i in range(n):
        obs, _ = env.reset(seed=seed + i)
        total, done = 0.0, False
        while not done:
            obs, r, term, trunc, _ = env.step(np.clip(act(obs), low, high).astype(np.float32))
            total += float(r)
            done = term or trunc
        out.append(total)
    return out


def train_sb3(args) -> None:
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    out = os.path.join(args.out, f"sb3-{args.robot}-s{args.seed}")
    os.makedirs(out, exist_ok=True)
    kw = {"include_cfrc_ext_in_observation": False} if args.robot == "ant" else {}
    venv = VecNormalize(make_vec_env(GYM_IDS[args.robot], n_envs=1, seed=args.seed, env_kwargs=kw))
    model = PPO("MlpPolicy", venv, seed=args.seed, verbose=0, device="cpu")
    t0 = time.time()
    model.learn(total_timesteps=args.steps, progress_bar=False)
    wall = time.time() - t0
    model.save(os.path.join(out, "model.zip"))
    venv.save(os.path.join(out, "vecnormalize.pkl"))
    info = {"robot": args.robot, "env": GYM_IDS[args.robot], "steps": args.steps, "seed": args.seed,
            "wall_s": round(wall, 1), "torch_threads": __import__("torch").get_num_threads(),
            "algo": "SB3 PPO, MlpPolicy, SB3 defaults, VecNormalize(obs, reward), 1 env"}
    with open(os.path.join(out, "train.json"), "w") as f:
        json.dump(info, f, indent=1)
    print(json.dumps(info))


def sb3_actor(folder: str):
    """The SB3 policy as `act(raw_obs)`, its VecNormalize observation statistics applied."""
    from stable_baselines3 import PPO

    model = PPO.load(os.path.join(folder, "model.zip"), device="cpu")
    with open(os.path.join(folder, "vecnormalize.pkl"), "rb") as f:
        norm = pickle.load(f)
    mean, var = norm.obs_rms.mean, norm.obs_rms.var
    eps, clip = norm.epsilon, norm.clip_obs

    def act(obs):
        x = np.clip((np.asarray(obs, np.float64) - mean) / np.sqrt(var + eps), -clip, clip)
        return model.predict(x.astype(np.float32), deterministic=True)[0]

    return act


def evaluate(args) -> None:
    import ganglion

    row = {"robot": args.robot, "episodes": args.episodes}
    if args.ganglion:
        pol = ganglion.Policy.load(args.ganglion)
        home = episodes(ganglion_env(args.robot), pol.act, args.episodes, args.seed)
        across = episodes(gym_env(args.robot), pol.act, args.episodes, args.seed)
        row["ganglion_to_mujoco"] = {"home": float(np.mean(home)), "home_std": float(np.std(home)),
                                     "across": float(np.mean(across)), "across_std": float(np.std(across)),
                                     "ratio": float(np.mean(across) / np.mean(home))}
    if args.sb3:
        act = sb3_actor(args.sb3)
        home = episodes(gym_env(args.robot), act, args.episodes, args.seed)
        across = episodes(ganglion_env(args.robot), act, args.episodes, args.seed)
        row["mujoco_to_ganglion"] = {"home": float(np.mean(home)), "home_std": float(np.std(home)),
                                     "across": float(np.mean(across)), "across_std": float(np.std(across)),
                                     "ratio": float(np.mean(across) / np.mean(home))}
    print(json.dumps(row))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    sub = p.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train-sb3", help="SB3 PPO in Gymnasium's <Robot>-v5 (MuJoCo)")
    t.add_argument("--robot", choices=sorted(GYM_IDS), required=True)
    t.add_argument("--steps", type=int, default=1_000_000)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--out", default="docs/results/sim2sim")
    e = sub.add_parser("eval", help="returns at home and across, and their ratio")
    e.add_argument("--robot", choices=sorted(GYM_IDS), required=True)
    e.add_argument("--ganglion", help="a ganglion checkpoint trained with --obs gymnasium --policy mlp")
    e.add_argument("--sb3", help="a folder train-sb3 wrote (model.zip, vecnormalize.pkl)")
    e.add_argument("--episodes", type=int, default=20)
    e.add_argument("--seed", type=int, default=1000, help="first episode seed")
    args = p.parse_args()
    if args.cmd == "train-sb3":
        train_sb3(args)
    else:
        evaluate(args)


if __name__ == "__main__":
    main()
