"""Stable-Baselines3 SAC learning curve on a Gymnasium task, beside `rewsac train --algo sac`.

Evaluates the deterministic policy every --eval-every env steps (--eval-episodes episodes on a
separate env) and prints one JSON line per evaluation, the same fields as rewsac's
metrics/eval.jsonl. Hyper-parameters are SB3's defaults except --learning-starts.

usage: $HOME/.cache/rewsac-peers/bin/python deploy/peers/sb3_sac_curve.py \
           --env InvertedPendulum-v5 --steps 15000 --seed 1 --learning-starts 5000
(the venv comes from ../shared/tools/peers/setup.sh)
"""
import argparse
import json
import os
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback

p = argparse.ArgumentParser()
p.add_argument("--env", default="InvertedPendulum-v5")
p.add_argument("--steps", type=int, default=15000)
p.add_argument("--seed", type=int, default=1)
p.add_argument("--learning-starts", type=int, default=5000)
p.add_argument("--eval-every", type=int, default=1000)
p.add_argument("--eval-episodes", type=int, default=5)
p.add_argument("--threads", type=int, default=1)
args = p.parse_args()
torch.set_num_threads(args.threads)


class Evaluate(BaseCallback):
    def __init__(self):
        super().__init__()
        self.env = gym.make(args.env)
        self.start = time.perf_counter()

    def _on_step(self):
        if self.num_timesteps % args.eval_every:
            return True
        returns = []
        for e in range(args.eval_episodes):
            obs, _ = self.env.reset(seed=10_000 * args.seed + e)
            done, ret = False, 0.0
            while not done:
                action, _ = self.model.predict(obs, deterministic=True)
                obs, r, term, trunc, _ = self.env.step(action)
                ret += r
                done = term or trunc
            returns.append(ret)
        row = {
            "env_step": self.num_timesteps,
            "return_mean": float(np.mean(returns)),
            "return_std": float(np.std(returns)),
            "wall_s": time.perf_counter() - self.start,
        }
        print(json.dumps(row), flush=True)
        return True


print(json.dumps({"load": os.getloadavg(), "args": vars(args)}), flush=True)
model = SAC(
    "MlpPolicy",
    gym.make(args.env),
    device="cpu",
    seed=args.seed,
    learning_starts=args.learning_starts,
    verbose=0,
)
model.learn(total_timesteps=args.steps, callback=Evaluate())
