"""Stable-Baselines3 SAC learning curve on a Gymnasium task, beside `rewsac train --algo sac`.

Evaluates the deterministic policy every --eval-every env steps (--eval-episodes episodes on a
separate env) and prints one JSON line per evaluation, the same fields as rewsac's
metrics/eval.jsonl, its critic check included (mean min(Q1, Q2) over the visited states against
their discounted return-to-go; states whose return a time limit cut off by more than 1 % are left
out, as rewsac does). Hyper-parameters are SB3's defaults except --learning-starts.

usage: $HOME/.cache/rewsac-peers/bin/python deploy/peers/sb3_sac_curve.py \
           --env InvertedPendulum-v5 --steps 15000 --seed 1 --learning-starts 5000
(the venv comes from ../shared/tools/peers/setup.sh)
"""
import argparse
import json
import math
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
p.add_argument("--train-log", help="also write SB3's update statistics here, one JSON line per "
               "1000 env steps (the fields of rewsac's metrics/train.jsonl that SB3 measures)")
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
        returns, q_values, to_go = [], [], []
        gamma = self.model.gamma
        tail = math.ceil(math.log(0.01) / math.log(gamma)) if gamma < 1 else None
        for e in range(args.eval_episodes):
            obs, _ = self.env.reset(seed=10_000 * args.seed + e)
            done, term, visited, actions, rewards = False, False, [], [], []
            while not done:
                action, _ = self.model.predict(obs, deterministic=True)
                visited.append(obs)
                actions.append(self.model.policy.scale_action(action))
                obs, r, term, trunc, _ = self.env.step(action)
                rewards.append(r)
                done = term or trunc
            returns.append(sum(rewards))
            counted = len(rewards) if term or tail is None else max(0, len(rewards) - tail)
            g, g_all = 0.0, [0.0] * len(rewards)
            for t in reversed(range(len(rewards))):
                g = rewards[t] + gamma * g
                g_all[t] = g
            if counted:
                with torch.no_grad():
                    o = torch.as_tensor(np.array(visited[:counted]), dtype=torch.float32)
                    a = torch.as_tensor(np.array(actions[:counted]), dtype=torch.float32)
                    q1, q2 = self.model.critic(o, a)
                q_values.extend(torch.min(q1, q2).squeeze(1).tolist())
                to_go.extend(g_all[:counted])
        row = {
            "env_step": self.num_timesteps,
            "return_mean": float(np.mean(returns)),
            "return_std": float(np.std(returns)),
            "wall_s": time.perf_counter() - self.start,
        }
        if q_values:
            row.update(q_mean=float(np.mean(q_values)), return_to_go_mean=float(np.mean(to_go)),
                       states=len(q_values))
        print(json.dumps(row), flush=True)
        return True


class TrainLog:
    """Means over 1000 env steps of what one SB3 update measures, as rewsac's train.jsonl."""

    def __init__(self, model, path):
        self.model, self.out, self.rows = model, open(path, "w"), []
        self.log_probs = []
        actor = model.actor
        inner = actor.action_log_prob

        def action_log_prob(obs):
            actions, log_prob = inner(obs)
            self.log_probs.append(log_prob.detach().mean().item())
            return actions, log_prob

        actor.action_log_prob = action_log_prob
        inner_train = model.train

        def train(gradient_steps, batch_size=64):
            self.log_probs.clear()
            inner_train(gradient_steps, batch_size)
            v = model.logger.name_to_value
            # The first action_log_prob of an update is the actor's, on s (the second is on s').
            self.rows.append((v["train/critic_loss"], v["train/actor_loss"], v["train/ent_coef"],
                              -self.log_probs[0]))
            if model.num_timesteps % 1000 == 0:
                keys = ("critic_loss", "actor_loss", "alpha", "entropy")
                row = {"env_step": model.num_timesteps}
                row.update({k: float(np.mean([r[i] for r in self.rows])) for i, k in enumerate(keys)})
                self.out.write(json.dumps(row) + "\n")
                self.out.flush()
                self.rows.clear()

        model.train = train


print(json.dumps({"load": os.getloadavg(), "args": vars(args)}), flush=True)
model = SAC(
    "MlpPolicy",
    gym.make(args.env),
    device="cpu",
    seed=args.seed,
    learning_starts=args.learning_starts,
    verbose=0,
)
if args.train_log:
    TrainLog(model, args.train_log)
model.learn(total_timesteps=args.steps, callback=Evaluate())
