"""Evaluates the parameters a rewsac SAC trace recorded (`params.f64`, every `--record-every`
updates) as SB3 evaluates its own runs: the rows go into an SB3 SAC's actor and critics, and
sb3_eval.py's `Evaluate` runs the deterministic episodes in Gymnasium. One JSON line per row, the
fields of rewsac's metrics/eval.jsonl plus `updates`.

This is how an f64 trace (`sac_trace` without `--f32`), which has no evaluation of its own, is
scored on the same footing as `rewsac train` and SB3. A trace still being written is read up to
its last whole row.

usage: $HOME/.cache/rewsac-peers/bin/python deploy/peers/trace_eval.py TRACE_DIR [--episodes 5]
       [--seed S] [--from-row K]
"""
import argparse
import json

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import SAC

from rewsac_layout import load_critic, load_policy, mlp_len
from rewsac_trace import values
from sb3_eval import Evaluate

cli = argparse.ArgumentParser()
cli.add_argument("trace")
cli.add_argument("--episodes", type=int, default=5)
cli.add_argument("--seed", type=int, default=1, help="evaluation episode e resets with 10 000 * this + e")
cli.add_argument("--from-row", type=int, default=0, help="skip the rows before this one")
args = cli.parse_args()
th.set_num_threads(1)
meta = json.load(open(f"{args.trace}/meta.json"))
O, A, H = meta["obs_dim"], meta["act_dim"], meta["hidden"]
QLEN, PLEN = 2 * mlp_len(O + A, H, 1), mlp_len(O, H, 2 * A)
rows = values(args.trace, "params", 2 * QLEN + PLEN + 1, partial=True)
total_updates = meta["steps"] - meta["random_steps"] + 1

model = SAC("MlpPolicy", gym.make(meta["task"]), policy_kwargs=dict(net_arch=list(H)),
            gamma=meta.get("gamma", 0.99), device="cpu")
evaluate = Evaluate(meta["task"], 1, args.episodes, args.seed)
evaluate.init_callback(model)
for k in range(args.from_row, len(rows)):
    row = np.array(rows[k])
    load_critic(model.critic, row[:QLEN], O + A, H)
    load_policy(model.actor, row[2 * QLEN:2 * QLEN + PLEN], O, A, H)
    updates = min((k + 1) * meta["record_every"], total_updates)
    # Update u is taken at env step random_steps - 1 + u (the first at the last random step).
    evaluate.num_timesteps = meta["random_steps"] - 1 + updates
    print(json.dumps({"updates": updates, **evaluate.evaluate()}), flush=True)
