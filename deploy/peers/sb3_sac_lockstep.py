"""Replays a rewsac SAC trace in Stable-Baselines3, in lockstep, and reports where the two part.

The trace (`cargo run --release -p rewsac-common --example sac_trace -- --out DIR`, see
common/src/train/trace.rs) holds every draw of a rewsac run: reset states, random actions, the
policy's exploration noise, minibatch indices, the updates' noise, and what rewsac computed. Here
SB3's own `SAC.learn()` runs the same task with the same draws, in float64:
- the env resets to the trace's states and rounds observations to float32 (rewsac's replay
  buffer holds float32);
- `action_space.sample()` returns the trace's random actions, the actor's exploration sample uses
  the trace's noise, and actions are rounded to float32 (SB3's `scale_action`/`unscale_action`
  are the identity on [-1, 1] up to rounding, so they are replaced by that rounding);
- the replay buffer's `sample` takes the trace's indices (SB3's own storage and done/timeout
  logic), `actor.action_log_prob` the trace's noise;
- SB3 updates from step `random_steps` on, as rewsac does (SB3's own rule starts one step later).
Everything else is SB3's: the loop, the buffer, the update, the optimisers.

It prints, every `record_every` updates, how far SB3's parameters are from rewsac's (largest
difference over the largest parameter), and the first env step whose stored transition differs.
With one algorithm on both sides and float64 arithmetic the differences stay at rounding level
and grow slowly; a jump marks a difference of method.

With --float32, SB3 runs in its usual float32 on the same draws instead: its distance from the f64
trace is then the yardstick for rewsac's own f32 run (`sac_trace --f32`, compared with
deploy/peers/trace_gap.py), since both part from the f64 run by float32 rounding alone.

usage: $HOME/.cache/rewsac-peers/bin/python deploy/peers/sb3_sac_lockstep.py DIR [--float32]

The fixture of common/tests/sac_sb3_lockstep.rs (which runs this comparison in CI without torch):
    cargo run --release -p rewsac-common --example sac_trace -- --steps 300 --seed 1 \
        --set sac.random_steps=100 --set "sac.hidden=[16,16]" --set sac.batch_size=32 \
        --set sac.threads=1 --set replay.capacity=1000 --record-every 1000 --out /tmp/trace-fx
    (cd deploy/peers && $HOME/.cache/rewsac-peers/bin/python sb3_sac_lockstep.py /tmp/trace-fx \
        --fixture ../../common/tests/reference/sb3_sac_lockstep.json)
"""
import argparse
import json

import gymnasium as gym
import numpy as np
import stable_baselines3.common.policies as policies_module
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.logger import configure
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from rewsac_layout import critic_flat, load_critic, load_policy, mlp_len, policy_flat
from rewsac_trace import relative, sample_with_noise
from rewsac_trace import values as trace_values
from sb3_eval import Evaluate

cli = argparse.ArgumentParser()
cli.add_argument("trace")
cli.add_argument("--float32", action="store_true", help="run SB3 in float32 (its default)")
cli.add_argument("--eval-every", type=int, default=0,
                 help="also evaluate, as sb3_sac_curve.py does, every this many env steps")
cli.add_argument("--eval-episodes", type=int, default=5)
cli.add_argument("--eval-seed", type=int, default=1, help="evaluation episode e resets with 10 000 * this + e")
cli.add_argument("--fixture", help="write SB3's final parameters and per-update losses here (JSON), for "
                 "common/tests/sac_sb3_lockstep.rs")
args = cli.parse_args()
trace = args.trace
DTYPE = th.float32 if args.float32 else th.float64
meta = json.load(open(f"{trace}/meta.json"))
assert meta["precision"] == 64 or args.float32, "SB3 in float64 needs an f64 trace (omit --f32)"
assert meta["updates_per_step"] == 1, "SB3's loop takes one update per env step here"
assert meta.get("target_entropy_scale", 1.0) == 1.0, "SB3's target entropy is -|A|"
assert meta.get("squash_epsilon", 1e-6) == 1e-6, "SB3's squashing correction uses epsilon 1e-6"
O, A, N = meta["obs_dim"], meta["act_dim"], meta["batch_size"]
NQ, NV, STEPS, R, HIDDEN = meta["nq"], meta["nv"], meta["steps"], meta["random_steps"], meta["hidden"]
th.set_num_threads(1)


def values(name, width):
    return trace_values(trace, name, width)


QLEN = 2 * mlp_len(O + A, HIDDEN, 1)
PLEN = mlp_len(O, HIDDEN, 2 * A)
init = values("init", QLEN + PLEN + 1)[0]
resets = values("resets", NQ + NV)
explore = values("explore", A)
stored = values("steps", 2 * O + A + 3)
updates = values("updates", N + 2 * A * N)
stats = values("stats", 5)
params = values("params", 2 * QLEN + PLEN + 1)


def f32(x):
    return np.asarray(x, dtype=np.float32).astype(np.float64)


class TraceResets(gym.Wrapper):
    """Starts episode e in the trace's state e; observations rounded to float32."""

    def __init__(self, env):
        super().__init__(env)
        self.episode = 0

    def reset(self, **kwargs):
        self.env.reset(seed=0)
        if self.episode == len(resets):
            raise SystemExit(f"SB3 started episode {self.episode}, the trace has only {len(resets)} resets: "
                             "the runs have parted (see the gaps above)")
        state = resets[self.episode]
        self.episode += 1
        self.env.unwrapped.set_state(state[:NQ], state[NQ:])
        return f32(self.env.unwrapped._get_obs()), {}

    def step(self, action):
        # float64 actions, as rewsac steps (its control cost is then computed in float64 too)
        obs, reward, terminated, truncated, info = self.env.step(np.asarray(action, np.float64))
        return f32(obs), reward, terminated, truncated, info


if not args.float32:
    policies_module.preprocess_obs = lambda obs, space, normalize_images=True: obs
model = SAC("MlpPolicy", TraceResets(gym.make(meta["task"])), learning_rate=meta.get("lr", 3e-4),
            batch_size=N, buffer_size=STEPS, gamma=meta.get("gamma", 0.99), tau=meta.get("tau", 0.005),
            ent_coef="auto", learning_starts=R - 1,
            policy_kwargs=dict(net_arch=HIDDEN), device="cpu", seed=0)
model.set_logger(configure(None, []))
model.policy.to(DTYPE)
actor, critic, critic_target, policy = model.actor, model.critic, model.critic_target, model.policy
load_critic(critic, init[:QLEN], O + A, HIDDEN)
load_critic(critic_target, init[:QLEN], O + A, HIDDEN)
load_policy(actor, init[QLEN:QLEN + PLEN], O, A, HIDDEN)
model.log_ent_coef = th.tensor([init[-1]], dtype=DTYPE, requires_grad=True)
model.ent_coef_optimizer = th.optim.Adam([model.log_ent_coef], lr=model.lr_schedule(1))

# Random actions and exploration noise of env step t = model.num_timesteps.
model.action_space.sample = lambda: explore[model.num_timesteps].astype(np.float32)
sample_action = model._sample_action
model._sample_action = lambda learning_starts, action_noise=None, n_envs=1: sample_action(R, action_noise, n_envs)
policy.scale_action = f32
policy.unscale_action = f32


def explore_forward(obs, deterministic=False):
    mean, log_std, _ = actor.get_action_dist_params(obs)
    if deterministic:
        return th.tanh(mean)
    eps = th.as_tensor(np.array(explore[model.num_timesteps]), dtype=DTYPE).reshape(1, A)
    return th.tanh(mean + eps * log_std.exp())


actor.forward = explore_forward

# Minibatches and update noise of update k = model._n_updates.
replay = model.replay_buffer
current = {}


def sample(batch_size, env=None):
    row = updates[model._n_updates]
    indices = row[:N].astype(np.int64)
    noise = row[N:].reshape(2, N, A)
    # eps on s, then eps' on s'
    current["noise"] = [th.as_tensor(np.array(noise[1]), dtype=DTYPE), th.as_tensor(np.array(noise[0]), dtype=DTYPE)]
    b = replay._get_samples(indices)
    return ReplayBufferSamples(*(None if x is None else x.to(DTYPE) for x in b))


replay.sample = sample


actor.action_log_prob = lambda obs: sample_with_noise(actor, obs, current["noise"].pop(0))


train = model.train
report = {"rows": 0, "worst_stat": 0.0}


losses = []


def train_and_compare(gradient_steps, batch_size=64):
    k = model._n_updates
    train(gradient_steps, batch_size)
    logged = model.logger.name_to_value
    sb3 = np.array([logged["train/critic_loss"], logged["train/actor_loss"], logged["train/ent_coef"]])
    losses.append(sb3.tolist())
    report["worst_stat"] = max(report["worst_stat"], relative(sb3, stats[k, :3]))
    if model._n_updates % meta["record_every"] == 0 or model._n_updates == len(stats):
        row = params[report["rows"]]
        report["rows"] += 1
        q, qt = row[:QLEN], row[QLEN:2 * QLEN]
        pi, log_alpha = row[2 * QLEN:2 * QLEN + PLEN], row[-1]
        print(json.dumps({
            "updates": model._n_updates, "env_step": model.num_timesteps,
            "critics": relative(critic_flat(critic), q), "targets": relative(critic_flat(critic_target), qt),
            "policy": relative(policy_flat(actor), pi),
            "log_alpha": abs(float(model.log_ent_coef.detach()) - log_alpha),
            "losses_and_alpha_worst_so_far": report["worst_stat"],
        }), flush=True)


model.train = train_and_compare
callback = Evaluate(meta["task"], args.eval_every, args.eval_episodes, args.eval_seed) if args.eval_every else None
model.learn(total_timesteps=STEPS, callback=callback)

# SB3's buffer against rewsac's stored transitions, step by step.
ours = np.concatenate([
    replay.observations[:STEPS, 0], replay.actions[:STEPS, 0].astype(np.float64),
    replay.rewards[:STEPS, 0:1].astype(np.float64), replay.next_observations[:STEPS, 0],
], axis=1)
theirs = stored[:STEPS, :2 * O + A + 1]
done = replay.dones[:STEPS, 0] * (1 - replay.timeouts[:STEPS, 0])
gap = np.max(np.abs(ours - theirs), axis=1) / np.maximum(np.max(np.abs(theirs), axis=1), 1e-300)
first = int(np.argmax(gap > 1e-6)) if np.any(gap > 1e-6) else None
print(json.dumps({
    "transitions": STEPS, "episodes": int(model.env.envs[0].get_wrapper_attr("episode")),
    "terminations_equal": bool(np.array_equal(done, stored[:STEPS, -2])),
    "worst_transition_gap": float(gap.max()), "first_step_over_1e-6": first,
    "gap_at_1k_steps": [float(gap[i:i + 1000].max()) for i in range(0, STEPS, 1000)],
}), flush=True)

if args.fixture:
    with open(args.fixture, "w") as f:
        json.dump({
            "about": "SB3's SAC.learn() in float64 on the draws of a rewsac trace; see deploy/peers/sb3_sac_lockstep.py",
            "meta": meta, "q": critic_flat(critic).tolist(), "q_target": critic_flat(critic_target).tolist(),
            "policy": policy_flat(actor).tolist(), "log_alpha": float(model.log_ent_coef.detach()),
            "losses": losses,
        }, f)
    print("wrote", args.fixture)
