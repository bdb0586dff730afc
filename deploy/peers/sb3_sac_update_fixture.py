"""Writes common/tests/reference/sb3_sac_update.json: three SAC updates computed by
Stable-Baselines3's own `SAC.train()` in float64, for the parity test `common/tests/sac_sb3_parity.rs`.

Every input is a closed-form function of its index, exact in binary floating point, so the Rust test
rebuilds them without the fixture holding them:
    u(k, salt) = ((k * 7919 + salt * 104729) mod 2000) / 1000 - 1        in [-1, 1)
    initial weights and biases of a layer with fan-in f:  u(k, salt) / sqrt(f)   (PyTorch's range)
    observations u, actions u, rewards 2u, terminated  [u(k, salt) > 0.6]
    Gaussian noise  (u(k, s1) + u(k, s2) + u(k, s3)) * 1.2                   (a smooth bell)
The salts are listed below (SALTS); k runs over the tensor in rewsac's layout order (a Linear's
weight column-major, out x in, then its bias; the policy's last layer is [mean rows; log-std rows]).

Nothing of SB3's update is re-implemented: only the replay buffer's `sample` (returns the batch
above) and `actor.action_log_prob` (uses the noise above instead of drawing it; SB3 calls it on the
observations first, then on the next observations) are substituted, and SB3's `preprocess_obs` keeps
float64 observations (it would cast them to float32).

usage: $HOME/.cache/rewsac-peers/bin/python deploy/peers/sb3_sac_update_fixture.py [OUT.json]
"""
import json
import math
import sys

import gymnasium as gym
import numpy as np
import stable_baselines3.common.policies as policies_module
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.logger import configure
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from rewsac_layout import critic_flat, layer_dims, load_critic, load_policy, policy_flat
from rewsac_trace import sample_with_noise

OBS, ACT, HIDDEN, N, UPDATES = 11, 3, [16, 16], 32, 3
SALTS = {"critic1": 1, "critic2": 2, "policy": 3, "obs": 10, "actions": 11, "rewards": 12,
         "next_obs": 13, "terminated": 14, "eps": 20, "eps_next": 23}
th.set_num_threads(1)


def u(n, salt, start=0):
    k = np.arange(start, start + n, dtype=np.int64)
    return ((k * 7919 + salt * 104729) % 2000) / 1000.0 - 1.0


def noise(n, salt, start):
    return (u(n, salt, start) + u(n, salt + 1, start) + u(n, salt + 2, start)) * 1.2


def initial_flat(inp, out, salt):
    """rewsac's flat layout of an MLP: per layer W (out x in, column-major) then b."""
    parts, k = [], 0
    for fan_in, fan_out in layer_dims(inp, HIDDEN, out):
        n = fan_in * fan_out + fan_out
        parts.append(u(n, salt, k) / math.sqrt(fan_in))
        k += n
    return np.concatenate(parts)


class Dummy(gym.Env):
    observation_space = gym.spaces.Box(-np.inf, np.inf, (OBS,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (ACT,), np.float32)

    def reset(self, seed=None, options=None):
        return np.zeros(OBS, np.float32), {}

    def step(self, a):
        return np.zeros(OBS, np.float32), 0.0, False, False, {}


policies_module.preprocess_obs = lambda obs, space, normalize_images=True: obs
model = SAC("MlpPolicy", Dummy(), learning_rate=3e-4, batch_size=N, gamma=0.99, tau=0.005,
            ent_coef="auto", learning_starts=0, policy_kwargs=dict(net_arch=HIDDEN), device="cpu",
            seed=0)
model.set_logger(configure(None, []))
model.policy.to(th.float64)
model.log_ent_coef = th.zeros(1, dtype=th.float64, requires_grad=True)  # log α = 0: α = 1
model.ent_coef_optimizer = th.optim.Adam([model.log_ent_coef], lr=model.lr_schedule(1))
actor, critic, critic_target = model.actor, model.critic, model.critic_target


critic_init = np.concatenate([initial_flat(OBS + ACT, 1, SALTS[f"critic{i + 1}"]) for i in range(2)])
for net in (critic, critic_target):
    load_critic(net, critic_init, OBS + ACT, HIDDEN)
load_policy(actor, initial_flat(OBS, 2 * ACT, SALTS["policy"]), OBS, ACT, HIDDEN)


def t(x):
    return th.tensor(np.asarray(x, np.float64))


current = {}
model.replay_buffer.sample = lambda batch_size, env=None: current["batch"]


actor.action_log_prob = lambda obs: sample_with_noise(actor, obs, current["noise"].pop(0))
steps = []
for k in range(UPDATES):
    def col(name, width):
        return t(u(width * N, SALTS[name], k * width * N).reshape(N, width))

    current["batch"] = ReplayBufferSamples(
        observations=col("obs", OBS), actions=col("actions", ACT), next_observations=col("next_obs", OBS),
        dones=(col("terminated", 1) > 0.6).double(), rewards=2.0 * col("rewards", 1))
    current["noise"] = [t(noise(ACT * N, SALTS[name], k * ACT * N).reshape(N, ACT))
                        for name in ("eps", "eps_next")]
    model.train(gradient_steps=1, batch_size=N)
    assert not current["noise"], "action_log_prob was not called twice"
    logged = model.logger.name_to_value
    steps.append({"critic_loss": logged["train/critic_loss"], "actor_loss": logged["train/actor_loss"],
                  "alpha": logged["train/ent_coef"]})

out = sys.argv[1] if len(sys.argv) > 1 else "common/tests/reference/sb3_sac_update.json"
fixture = {
    "about": "3 SAC updates by Stable-Baselines3 SAC.train() in float64; see deploy/peers/sb3_sac_update_fixture.py",
    "obs_dim": OBS, "act_dim": ACT, "hidden": HIDDEN, "n": N, "salts": SALTS,
    "steps": steps,
    "q": critic_flat(critic).tolist(), "q_target": critic_flat(critic_target).tolist(),
    "policy": policy_flat(actor).tolist(), "log_alpha": float(model.log_ent_coef.detach()),
}
with open(out, "w") as f:
    json.dump(fixture, f)
print("wrote", out)
