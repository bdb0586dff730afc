"""Python Gymnasium 1.4.0 reference runs for rewsac's parity tests.

Every float is written as the uint64 of its IEEE-754 bits, so the Rust side compares with ==.

  episodes: gym.make(ENV) with default arguments; reset(seed); uniform f64 actions inside the
            actuators' ctrlrange; on terminated or truncated, reset() again. Records each
            episode's start state (qpos, qvel, obs) and every step's action, obs, reward, flags.
  physics:  the same XML and frame skip stepped by Gymnasium's MujocoEnv.do_simulation from a
            seeded reset, recording qpos and qvel after every step (no rewards, no resets).

usage: gym_reference.py episodes ENV SEED STEPS OUT
       gym_reference.py physics ENV XML FRAME_SKIP SEED STEPS OUT
"""
import json
import sys
import warnings

warnings.filterwarnings("ignore")
import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402


def bits(x):
    return np.asarray(x, dtype=np.float64).reshape(-1).view(np.uint64).tolist()


def start(env):
    u = env.unwrapped
    return {"qpos": bits(u.data.qpos), "qvel": bits(u.data.qvel)}


def episodes(env_id, seed, steps, out):
    env = gym.make(env_id)
    u = env.unwrapped
    low, high = u.model.actuator_ctrlrange.T.copy()
    rng = np.random.default_rng(seed + 1_000_003)
    obs, _ = env.reset(seed=seed)
    segments = [dict(start(env), obs=bits(obs), steps=[])]
    for _ in range(steps):
        a = rng.uniform(low, high)
        obs, r, term, trunc, _ = env.step(a)
        segments[-1]["steps"].append(
            {"a": bits(a), "obs": bits(obs), "r": bits(float(r))[0], "term": bool(term), "trunc": bool(trunc)}
        )
        if term or trunc:
            obs, _ = env.reset()
            segments.append(dict(start(env), obs=bits(obs), steps=[]))
    json.dump({"env": env_id, "segments": segments}, open(out, "w"))


def physics(env_id, xml, frame_skip, seed, steps, out):
    env = gym.make(env_id, xml_file=xml, frame_skip=frame_skip)
    u = env.unwrapped
    low, high = u.model.actuator_ctrlrange.T.copy()
    rng = np.random.default_rng(seed + 1_000_003)
    env.reset(seed=seed)
    record = dict(start(env), steps=[])
    for _ in range(steps):
        a = rng.uniform(low, high)
        u.do_simulation(a, frame_skip)
        record["steps"].append({"a": bits(a), "qpos": bits(u.data.qpos), "qvel": bits(u.data.qvel)})
    json.dump(record, open(out, "w"))


if __name__ == "__main__":
    mode, args = sys.argv[1], sys.argv[2:]
    if mode == "episodes":
        episodes(args[0], int(args[1]), int(args[2]), args[3])
    elif mode == "physics":
        physics(args[0], args[1], int(args[2]), int(args[3]), int(args[4]), args[5])
    else:
        sys.exit(f"unknown mode {mode!r}; use 'episodes' or 'physics'")
