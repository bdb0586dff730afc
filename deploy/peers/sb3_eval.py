"""The deterministic evaluation of sb3_sac_curve.py and sb3_sac_lockstep.py: the fields of rewsac's
metrics/eval.jsonl, its critic check included (mean min(Q1, Q2) over the visited states against
their discounted return-to-go; states whose return a time limit cut off by more than 1 % are left
out, as rewsac does).
"""
import json
import math
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback


class Evaluate(BaseCallback):
    """Every `every` env steps, `episodes` episodes of the deterministic policy on a separate env
    (episode e resets with seed 10 000 * seed + e); one JSON line each time."""

    def __init__(self, env_id, every, episodes, seed):
        super().__init__()
        self.env = gym.make(env_id)
        self.every, self.episodes, self.seed = every, episodes, seed
        self.start = time.perf_counter()

    def _on_step(self):
        if self.num_timesteps % self.every == 0:
            print(json.dumps(self.evaluate()), flush=True)
        return True

    def evaluate(self):
        """The episodes of one evaluation, as a row of rewsac's eval.jsonl."""
        returns, q_values, to_go = [], [], []
        gamma = self.model.gamma
        dtype = next(self.model.critic.parameters()).dtype
        tail = math.ceil(math.log(0.01) / math.log(gamma)) if gamma < 1 else None
        for e in range(self.episodes):
            obs, _ = self.env.reset(seed=10_000 * self.seed + e)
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
                    o = torch.as_tensor(np.array(visited[:counted]), dtype=dtype)
                    a = torch.as_tensor(np.array(actions[:counted]), dtype=dtype)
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
        return row
