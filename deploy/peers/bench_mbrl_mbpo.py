"""Reference speed of mbrl-lib's own MBPO (mbrl 0.2.0, `mbrl.algorithms.mbpo.train`) on HalfCheetah.

What runs: mbrl-lib's MBPO, unmodified, with the package's default HalfCheetah configuration,
composed from the yaml files the package ships (mbrl/examples/conf: main.yaml + algorithm/mbpo.yaml
+ dynamics_model/gaussian_mlp_ensemble.yaml + overrides/mbpo_halfcheetah.yaml, i.e. what
`python -m mbrl.examples.main algorithm=mbpo overrides=mbpo_halfcheetah` composes). Every
hyper-parameter stays at its default (10 SAC updates per env step, SAC hidden 512, 400 model
rollouts per env step, model refit every 250 env steps, 7-member 4x200 SiLU ensemble, ...).
What this script changes, and why:
  - env: `gym___HalfCheetah-v2` -> `gym___HalfCheetah-v4`. v2 needs mujoco-py and the MuJoCo 2.1
    binary, which cannot be fetched here; mbrl 0.2.0 pins gymnasium 0.26.3, which has v4 (same
    model and observation, run by the `mujoco` bindings) but no v5.
  - device cpu; torch.set_num_threads(--threads) (the BLAS/OpenMP pools get the same count).
  - seed: --seed.
  - `_recursive_: false` on the two configs that mbrl-lib instantiates with hydra (the SAC agent
    and the dynamics model). mbrl 0.2.0 was written for hydra-core 1.0.3, whose instantiate does not
    recurse into nested configs; hydra-core 1.0.3 cannot be imported on Python 3.11, and the hydra
    1.3 used here recurses by default. This key restores the 1.0 behaviour; no code is patched.
  - algorithm.dataset_size = the default overrides.num_steps (400000): mbrl-lib sizes the real-data
    buffer from num_steps, which this script shortens.
  - overrides.num_steps = --steps minus the initial exploration steps (in mbrl-lib num_steps counts
    the steps after the initial exploration only). mbrl-lib leaves its loop only at an epoch's end,
    so the run is stopped at exactly --steps real env steps by the timing wrapper (it raises a
    private exception at the entry of step --steps + 1, which this script catches).
  - optionally algorithm.initial_exploration_steps = --initial-exploration-steps (default: the
    package's 5000); the JSON says when it was changed.

What is measured: env steps per second of the learning phase only. The training env is wrapped in
a gymnasium.Wrapper that stamps time.perf_counter() at each step() entry, and
mbrl.util.common.train_model_and_save_model_and_data (the model refit) and mbrl.algorithms.mbpo.
evaluate (the 1-episode evaluation every epoch_length = 1000 steps) are wrapped by timers that call
the originals. Timing starts at the first env step after the first model fit (so the initial
exploration and the first fit are left out) and is cut into windows, one per refit period: a window
runs from the first step after fit k to the first step after fit k+1, so it holds freq_train_model
(250) env steps with their SAC updates and exactly one refit (model training until its early stop,
the 400x250 one-step model rollouts, mbrl-lib's saving of the model and the replay buffer to the
work dir). `env_steps_per_s` = steps in complete windows / (their time - time spent in evaluate()
inside them); `env_steps_per_s_incl_eval` keeps evaluation in. A trailing incomplete window is
reported apart (`partial_window`) and not in the headline, since it lacks its refit (only when
there is no complete window, as in a short smoke run, is the headline taken from it, and
`headline_basis` says so). So --steps
should be initial_exploration + 250 * (windows + 1) (e.g. 5000 + 250 * 5 = 6250 for 4 windows).

usage (venv from deploy/peers/setup_mbrl.sh; keep the CPU to one core and low priority when other
runs are going):
  nice -n 19 taskset -c 1 $HOME/.cache/rewsac-mbrl/bin/python deploy/peers/bench_mbrl_mbpo.py \
      --steps 6250 --threads 1 --seed 0
  quick check: ... --steps 1500 --initial-exploration-steps 1000  (1 window)
mbrl-lib's own console logging goes to stderr; stdout gets one JSON line at the end. The work dir
(model + replay buffer saved at each refit, a few MB) is a temporary dir, removed at the end unless
--keep-work-dir.
"""
import argparse
import contextlib
import json
import os
import pathlib
import platform
import sys
import tempfile
import time

p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
p.add_argument("--steps", type=int, default=6250,
               help="real env steps in total, the initial exploration included (default 6250: "
                    "5000 exploration + the first refit period + 4 timed windows)")
p.add_argument("--threads", type=int, default=1)
p.add_argument("--seed", type=int, default=0)
p.add_argument("--initial-exploration-steps", type=int, default=None,
               help="override algorithm.initial_exploration_steps (package default 5000)")
p.add_argument("--env", default="HalfCheetah-v4", help="Gymnasium id used instead of the "
               "override's HalfCheetah-v2")
p.add_argument("--keep-work-dir", action="store_true")
args = p.parse_args()

for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ[var] = str(args.threads)

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import omegaconf  # noqa: E402
import torch  # noqa: E402

import mbrl  # noqa: E402
import mbrl.algorithms.mbpo as mbpo  # noqa: E402
import mbrl.util  # noqa: E402
import mbrl.util.common  # noqa: E402
import mbrl.util.env  # noqa: E402

torch.set_num_threads(args.threads)

# ------------------------- the package's default config -------------------------
conf = pathlib.Path(mbrl.__file__).parent / "examples" / "conf"
OC = omegaconf.OmegaConf
main_cfg = OC.load(conf / "main.yaml")
for key in ("defaults", "hydra"):  # hydra's own keys (defaults list, run dir)
    main_cfg.pop(key, None)
cfg = OC.merge(main_cfg, {
    "algorithm": OC.load(conf / "algorithm" / "mbpo.yaml"),
    "dynamics_model": OC.load(conf / "dynamics_model" / "gaussian_mlp_ensemble.yaml"),
    "overrides": OC.load(conf / "overrides" / "mbpo_halfcheetah.yaml"),
})
default_env = cfg.overrides.env
default_num_steps = int(cfg.overrides.num_steps)
default_explore = int(cfg.algorithm.initial_exploration_steps)

explore = default_explore if args.initial_exploration_steps is None else args.initial_exploration_steps
if args.steps <= explore:
    sys.exit(f"--steps {args.steps} must exceed the initial exploration ({explore})")
cfg.overrides.env = "gym___" + args.env
cfg.device = "cpu"
cfg.seed = args.seed
cfg.algorithm.initial_exploration_steps = explore
cfg.algorithm.dataset_size = default_num_steps
cfg.overrides.num_steps = args.steps - explore
cfg.algorithm.agent._recursive_ = False
cfg.dynamics_model._recursive_ = False


# ------------------------------ instrumentation ------------------------------
class StopBenchmark(Exception):
    pass


class Clock:
    def __init__(self):
        self.step_entries = []      # perf_counter at each env.step() entry
        self.fit_ends = []          # (steps done when the fit ran, perf_counter at its end)
        self.fit_durations = []
        self.evals = []             # (start, end)


clock = Clock()


class TimedEnv(gym.Wrapper):
    def __init__(self, env, limit):
        super().__init__(env)
        self.limit = limit

    def step(self, action):
        clock.step_entries.append(time.perf_counter())
        if len(clock.step_entries) > self.limit:
            raise StopBenchmark
        return self.env.step(action)


_train_model = mbrl.util.common.train_model_and_save_model_and_data


def timed_train_model(*a, **kw):
    t = time.perf_counter()
    out = _train_model(*a, **kw)
    end = time.perf_counter()
    clock.fit_durations.append(end - t)
    clock.fit_ends.append((len(clock.step_entries), end))
    return out


mbrl.util.common.train_model_and_save_model_and_data = timed_train_model
_evaluate = mbpo.evaluate


def timed_evaluate(*a, **kw):
    t = time.perf_counter()
    out = _evaluate(*a, **kw)
    clock.evals.append((t, time.perf_counter()))
    return out


mbpo.evaluate = timed_evaluate


# ----------------------------------- run -----------------------------------
def versions():
    import importlib.metadata as md
    out = {"python": platform.python_version()}
    for name in ("mbrl", "torch", "numpy", "gymnasium", "mujoco", "hydra-core", "omegaconf"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = None
    return out


work_dir = tempfile.mkdtemp(prefix="mbrl-mbpo-bench-")
np.random.seed(cfg.seed)  # as mbrl/examples/main.py does
torch.manual_seed(cfg.seed)
env, term_fn, _ = mbrl.util.env.EnvHandler.make_env(cfg)
test_env, *_ = mbrl.util.env.EnvHandler.make_env(cfg)
env = TimedEnv(env, args.steps)
t_start = time.perf_counter()
stopped = False
with contextlib.redirect_stdout(sys.stderr):
    try:
        mbpo.train(env, test_env, term_fn, cfg, silent=False, work_dir=work_dir)
    except StopBenchmark:
        stopped = True
t_end = time.perf_counter()
if not stopped:  # mbrl-lib left its loop at an epoch's end: close the last window there
    clock.step_entries.append(t_end)
if not args.keep_work_dir:
    import shutil
    shutil.rmtree(work_dir, ignore_errors=True)

# ----------------------------------- report -----------------------------------
steps_done = min(len(clock.step_entries), args.steps)
entries = clock.step_entries[: args.steps + 1]
# window boundaries: the first step entry after each fit ended
bounds = []
for steps_at_fit, _ in clock.fit_ends:
    if steps_at_fit < len(entries):
        bounds.append(steps_at_fit)  # index of the entry of the next step
windows, partial = [], None


def eval_time(t0, t1):
    return sum(max(0.0, min(b, t1) - max(a, t0)) for a, b in clock.evals)


for a, b in zip(bounds, bounds[1:]):
    t0, t1 = entries[a], entries[b]
    windows.append({"steps": b - a, "s": t1 - t0, "eval_s": eval_time(t0, t1)})
if bounds and bounds[-1] < len(entries) - 1:
    a, b = bounds[-1], len(entries) - 1
    t0, t1 = entries[a], entries[b]
    partial = {"steps": b - a, "s": t1 - t0, "eval_s": eval_time(t0, t1)}
n = sum(w["steps"] for w in windows)
secs = sum(w["s"] for w in windows)
ev = sum(w["eval_s"] for w in windows)
basis = "complete windows"
if not windows and partial:  # a short smoke run: fall back, and say so
    basis = "partial window only: no refit inside it, so it overstates the speed"
    n, secs, ev = partial["steps"], partial["s"], partial["eval_s"]
o = cfg.overrides
dm = cfg.dynamics_model
result = {
    "impl": "mbrl-lib MBPO",
    "env": args.env,
    "env_in_default_override": default_env,
    "threads": args.threads,
    "seed": args.seed,
    "steps_total": steps_done,
    "initial_exploration_steps": explore,
    "initial_exploration_changed": explore != default_explore,
    "steps_timed": n,
    "headline_basis": basis,
    "complete_windows": len(windows),
    "env_steps_per_s": round(n / (secs - ev), 3) if n else None,
    "env_steps_per_s_incl_eval": round(n / secs, 3) if n else None,
    "windows": [round(w["steps"] / (w["s"] - w["eval_s"]), 3) for w in windows],
    "window_s": [round(w["s"], 3) for w in windows],
    "eval_s_in_timed": round(ev, 3),
    "partial_window": partial and {
        "steps": partial["steps"], "s": round(partial["s"], 3),
        "eval_s": round(partial["eval_s"], 3),
        "env_steps_per_s": round(partial["steps"] / (partial["s"] - partial["eval_s"]), 3)},
    "model_fits": len(clock.fit_durations),
    "model_fit_s": [round(d, 3) for d in clock.fit_durations],
    "wall_s": round(t_end - t_start, 3),
    "stopped_at_steps": stopped,
    "config": {
        "num_sac_updates_per_step": o.num_sac_updates_per_step,
        "sac_updates_every_steps": o.sac_updates_every_steps,
        "sac_hidden_size": o.sac_hidden_size,
        "sac_batch_size": o.sac_batch_size,
        "sac_target_entropy": o.sac_target_entropy,
        "effective_model_rollouts_per_step": o.effective_model_rollouts_per_step,
        "freq_train_model": o.freq_train_model,
        "rollout_schedule": list(o.rollout_schedule),
        "epoch_length": o.epoch_length,
        "real_data_ratio": cfg.algorithm.real_data_ratio,
        "patience": o.patience,
        "model_batch_size": o.model_batch_size,
        "ensemble_size": dm.ensemble_size,
        "num_layers": dm.num_layers,
        "hid_size": dm.hid_size,
        "activation": dm.activation_fn_cfg._target_,
        "num_elites": o.num_elites,
        "num_eval_episodes": cfg.algorithm.num_eval_episodes,
    },
    "versions": versions(),
}
print(json.dumps(result), flush=True)
