"""Stable-Baselines3 SAC learning curve on a Gymnasium task, beside `rewsac train --algo sac`.

Evaluates the deterministic policy every --eval-every env steps (--eval-episodes episodes on a
separate env) and prints one JSON line per evaluation, the same fields as rewsac's
metrics/eval.jsonl, its critic check included (mean min(Q1, Q2) over the visited states against
their discounted return-to-go; states whose return a time limit cut off by more than 1 % are left
out, as rewsac does). Hyper-parameters are SB3's defaults except --learning-starts.

usage: $HOME/.cache/rewsac-peers/bin/python deploy/peers/sb3_sac_curve.py \
           --env InvertedPendulum-v5 --steps 15000 --seed 1 --learning-starts 5000
(the venv comes from deploy/peers/setup_peers.sh)
"""
import argparse
import json
import os

import gymnasium as gym
import numpy as np
import torch
import stable_baselines3
from stable_baselines3 import SAC

from sb3_eval import Evaluate

p = argparse.ArgumentParser()
p.add_argument("--env", default="InvertedPendulum-v5")
p.add_argument("--steps", type=int, default=15000)
p.add_argument("--seed", type=int, default=1)
p.add_argument("--learning-starts", type=int, default=5000)
p.add_argument("--eval-every", type=int, default=1000)
p.add_argument("--eval-episodes", type=int, default=5)
p.add_argument("--threads", type=int, default=1)
p.add_argument("--train-log", help="also write SB3's update statistics here, one JSON line per "
               "1000 env steps (the fields of rewsac's metrics/train.jsonl that SB3 measures, and "
               "its training episodes)")
args = p.parse_args()
torch.set_num_threads(args.threads)


class TrainLog:
    """Means over 1000 env steps of what one SB3 update measures, as rewsac's train.jsonl."""

    def __init__(self, model, path):
        self.model, self.out, self.rows = model, open(path, "w"), []
        self.log_probs, self.q1_means, self.episodes_seen = [], [], 0
        critic = model.critic
        inner_critic = critic.forward

        def critic_forward(obs, actions):
            q = inner_critic(obs, actions)
            self.q1_means.append(q[0].detach().mean().item())
            return q

        critic.forward = critic_forward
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
            self.q1_means.clear()
            inner_train(gradient_steps, batch_size)
            v = model.logger.name_to_value
            # The first action_log_prob of an update is the actor's, on s (the second is on s');
            # the first critic call is Q(s, a) of the critic loss (the second is the actor's).
            self.rows.append((v["train/critic_loss"], v["train/actor_loss"], v["train/ent_coef"],
                              -self.log_probs[0], self.q1_means[0]))
            if model.num_timesteps % 1000 == 0:
                keys = ("critic_loss", "actor_loss", "alpha", "entropy", "q_mean")
                row = {"env_step": model.num_timesteps}
                row.update({k: float(np.mean([r[i] for r in self.rows])) for i, k in enumerate(keys)})
                # Training episodes finished since the last row (Monitor keeps the last 100).
                new = model._episode_num - self.episodes_seen
                self.episodes_seen = model._episode_num
                finished = list(model.ep_info_buffer)[-new:] if 0 < new <= 100 else []
                row["episodes"] = model._episode_num
                if finished:
                    row["episode_return_mean"] = float(np.mean([e["r"] for e in finished]))
                    row["episode_length_mean"] = float(np.mean([e["l"] for e in finished]))
                self.out.write(json.dumps(row) + "\n")
                self.out.flush()
                self.rows.clear()

        model.train = train


versions = {"stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__,
            "gymnasium": gym.__version__}
print(json.dumps({"load": os.getloadavg(), "args": vars(args), "versions": versions}), flush=True)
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
model.learn(total_timesteps=args.steps,
            callback=Evaluate(args.env, args.eval_every, args.eval_episodes, args.seed))
