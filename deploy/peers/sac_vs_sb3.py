"""rewsac SAC against Stable-Baselines3 SAC: the record of every learning run, and its statistics.

Every run of either implementation goes into one CSV (deploy/results/sac-vs-sb3.csv), one row per
evaluation, so that the learning tables of docs/experiments.md can be recomputed and extended by anyone:

    python3 deploy/peers/sac_vs_sb3.py add runs/sac-Hopper-v5-seed3 /tmp/sb3-s3.jsonl
    python3 deploy/peers/sac_vs_sb3.py report --task Hopper-v5 --at 100000
    python3 deploy/peers/sac_vs_sb3.py report --task InvertedPendulum-v5 --at 15000 --reach 950

`add` takes rewsac run directories (`rewsac train --algo sac ...`) and the JSON-lines output
of `deploy/peers/sb3_sac_curve.py`; a run already recorded (same implementation, variant,
task, random steps and seed) is replaced. `report` groups runs by task and number of random
steps and gives, per implementation, the evaluation return at `--at` of every run that got
there (the best evaluation up to then in brackets where higher) and the mean; then the
difference of the means with a 95 % percentile-bootstrap interval and a two-sided permutation
test of it, and over all settings of a task a stratified permutation test (labels shuffled
within each setting). `--reach X` reports instead the first env step whose evaluation reached
X; `--mean-from S` the mean of each run's evaluations from S to `--at` (less noisy than one
evaluation; runs whose curve was not kept drop out). `training` compares what the updates
measure (critic and actor loss, α, entropy, Q, training episodes) at equal env steps, from
rewsac run directories and `sb3_sac_curve.py --train-log` files: these vary far less between
seeds than evaluation returns, so they show a difference in the algorithm sooner. Plain
Python 3.11, no packages.
"""
import argparse
import csv
import json
import math
import os
import random
import statistics
import sys
import tomllib

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_CSV = os.path.join(HERE, "..", "results", "sac-vs-sb3.csv")
FIELDS = ["impl", "variant", "task", "random_steps", "seed", "env_step", "return_mean", "build"]
KEY = ("impl", "variant", "task", "random_steps", "seed")


def rewsac_run(path, variant, build):
    """Rows of a rewsac run directory (`build` where its summary.json names none)."""
    with open(os.path.join(path, "config.toml"), "rb") as f:
        config = tomllib.load(f)
    if config["run"]["algo"] != "sac":
        sys.exit(f"{path}: algo {config['run']['algo']!r}, only SAC runs compare with SB3's SAC")
    summary = os.path.join(path, "summary.json")
    if os.path.exists(summary):
        with open(summary) as f:
            build = json.load(f).get("build") or build
    key = dict(impl="rewsac", variant=variant, task=config["run"]["task"],
               random_steps=config["sac"]["random_steps"], seed=config["run"]["seed"])
    with open(os.path.join(path, "metrics", "eval.jsonl")) as f:
        evals = [json.loads(line) for line in f if line.strip()]
    return [dict(key, env_step=e["env_step"], return_mean=e["return_mean"], build=build)
            for e in evals]


def sb3_run(path, variant):
    """Rows of an sb3_sac_curve.py output (its first line holds the arguments)."""
    with open(path) as f:
        lines = [json.loads(line) for line in f if line.strip()]
    if not lines or "args" not in lines[0]:
        sys.exit(f"{path}: not an sb3_sac_curve.py output (no header line with 'args')")
    args = lines[0]["args"]
    key = dict(impl="sb3", variant=variant, task=args["env"], random_steps=args["learning_starts"],
               seed=args["seed"])
    # Files from before the header named versions all came from the peers' venv: SB3 2.9.2.
    build = "stable-baselines3 " + lines[0].get("versions", {}).get("stable_baselines3", "2.9.2")
    return [dict(key, env_step=e["env_step"], return_mean=e["return_mean"], build=build)
            for e in lines[1:] if "return_mean" in e]


def read(path):
    if not os.path.exists(path):
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def add(args):
    rows = read(args.csv)
    for path in args.runs:
        if os.path.isdir(path):
            new = rewsac_run(path, args.variant, args.build)
        else:
            new = sb3_run(path, args.variant)
        if not new:
            sys.exit(f"{path}: no evaluation yet")
        key = tuple(str(new[0][k]) for k in KEY)
        rows = [r for r in rows if tuple(r[k] for k in KEY) != key]
        rows.extend({k: str(v) for k, v in r.items()} for r in new)
        print(f"{path}: {len(new)} evaluations of {' '.join(key)}")
    rows.sort(key=lambda r: (r["task"], int(r["random_steps"]), r["impl"], r["variant"],
                             int(r["seed"]), int(r["env_step"])))
    os.makedirs(os.path.dirname(os.path.abspath(args.csv)), exist_ok=True)
    with open(args.csv, "w", newline="") as f:
        w = csv.DictWriter(f, FIELDS, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)


def permutation_p(groups, rng, draws=100_000):
    """Two-sided p of the summed differences of means, labels shuffled within each group.

    `groups` is a list of (a, b) value lists; Monte Carlo over `draws` relabellings.
    """
    def stat(split):
        return sum(statistics.mean(a) - statistics.mean(b) for a, b in split)

    observed = abs(stat(groups))
    pooled = [(a + b, len(a)) for a, b in groups]
    hits = 0
    for _ in range(draws):
        split = []
        for values, n_a in pooled:
            shuffled = values[:]
            rng.shuffle(shuffled)
            split.append((shuffled[:n_a], shuffled[n_a:]))
        hits += abs(stat(split)) >= observed - 1e-9
    return hits / draws


def bootstrap_ci(a, b, rng, draws=20_000, level=0.95):
    """Percentile bootstrap interval of mean(a) − mean(b), each sample resampled on its own."""
    def resampled_mean(x):
        return statistics.mean(rng.choices(x, k=len(x)))

    diffs = sorted(resampled_mean(a) - resampled_mean(b) for _ in range(draws))
    lo, hi = int((1 - level) / 2 * draws), int((1 + level) / 2 * draws) - 1
    return diffs[lo], diffs[hi]


def runs_of(rows):
    """{(impl, variant, random_steps): {seed: [(env_step, return), ...]}} of one task."""
    out = {}
    for r in rows:
        curve = out.setdefault((r["impl"], r["variant"], int(r["random_steps"])), {})
        curve.setdefault(int(r["seed"]), []).append((int(r["env_step"]), float(r["return_mean"])))
    for curves in out.values():
        for curve in curves.values():
            curve.sort()
    return out


def report(args):
    if args.triples is not None and args.reach is None and math.isnan(args.triples):
        sys.exit("--triples needs a THRESHOLD for returns (it takes none with --reach)")
    rows = [r for r in read(args.csv) if r["task"] == args.task]
    if not rows:
        sys.exit(f"no runs of {args.task} in {args.csv}")
    runs = runs_of(rows)
    rng = random.Random(1)
    if args.reach is not None:
        what = f"first evaluation >= {args.reach:g} (by {args.at})"
    elif args.mean_from is not None:
        what = f"mean evaluation return from {args.mean_from} to {args.at} env steps"
    else:
        what = f"evaluation return at {args.at} env steps"
    print(f"{args.task}, {what}")
    print()
    print("| random steps | implementation | seeds: value | runs | mean | sd |")
    print("|---|---|---|---|---|---|")
    settings = sorted({rs for _, _, rs in runs})
    paired, triples = [], []
    for rs in settings:
        values = {}
        for (impl, variant, steps), curves in sorted(runs.items()):
            if steps != rs:
                continue
            cells, vals, by_seed = [], [], {}
            for seed, curve in sorted(curves.items()):
                upto = [(s, v) for s, v in curve if s <= args.at]
                if not upto or upto[-1][0] != args.at:
                    continue  # unfinished (or recorded at another budget)
                if args.reach is not None:
                    first = next((s for s, v in upto if v >= args.reach), None)
                    cells.append(f"{seed}: {first if first else 'never'}")
                    vals.append(1.0 if first else 0.0)
                elif args.mean_from is not None:
                    window = [v for s, v in upto if s >= args.mean_from]
                    if len(window) < 2:
                        continue  # only the final evaluation was kept
                    cells.append(f"{seed}: {statistics.mean(window):.0f}")
                    vals.append(statistics.mean(window))
                else:
                    last, best = upto[-1][1], max(v for _, v in upto)
                    extra = f" ({best:.0f})" if len(upto) > 1 and round(best) > round(last) else ""
                    cells.append(f"{seed}: {last:.0f}{extra}")
                    vals.append(last)
                by_seed[seed] = vals[-1]
            if not vals:
                continue
            name = impl + (f" ({variant})" if variant else "")
            triples.append((rs, name, by_seed))
            values[(impl, variant)] = vals
            if args.reach is not None:
                mean, sd = f"{sum(vals):.0f} reached", ""
            else:
                mean = f"{statistics.mean(vals):.0f}"
                sd = f"{statistics.stdev(vals):.0f}" if len(vals) > 1 else ""
            print(f"| {rs} | {name} | {' / '.join(cells)} | {len(vals)} | {mean} | {sd} |")
        a, b = values.get(("rewsac", "")), values.get(("sb3", ""))
        if a and b and args.reach is None:
            paired.append((rs, a, b))
    if args.triples is not None:
        print()
        print_triples(triples, args.triples, args.reach is not None)
    if paired:
        print()
        for rs, a, b in paired:
            p = permutation_p([(a, b)], rng)
            lo, hi = bootstrap_ci(a, b, rng)
            print(f"- {rs} random steps: rewsac {statistics.mean(a):.0f} over {len(a)}, SB3 "
                  f"{statistics.mean(b):.0f} over {len(b)}: difference "
                  f"{statistics.mean(a) - statistics.mean(b):+.0f}, 95 % bootstrap interval "
                  f"[{lo:+.0f}, {hi:+.0f}], permutation p = {p:.2f}")
        if len(paired) > 1:
            groups = [(a, b) for _, a, b in paired]
            all_a = [v for a, _ in groups for v in a]
            all_b = [v for _, b in groups for v in b]
            p = permutation_p(groups, rng)
            print(f"- all settings: rewsac {statistics.mean(all_a):.0f} over {len(all_a)}, SB3 "
                  f"{statistics.mean(all_b):.0f} over {len(all_b)}, stratified permutation "
                  f"p = {p:.2f}")


def print_triples(rows, threshold, reach):
    """Issue 4's test on every disjoint seed triple (1-3, 4-6, ...) recorded in full: a mean
    >= threshold, or (with --reach) all three seeds reaching."""
    for rs, name, by_seed in rows:
        cells, met = [], 0
        for first in range(1, max(by_seed) + 1, 3):
            seeds = range(first, first + 3)
            if not all(s in by_seed for s in seeds):
                continue
            vals = [by_seed[s] for s in seeds]
            if reach:
                ok = all(vals)
                cells.append(f"{first}-{first + 2}: {sum(vals):.0f} of 3")
            else:
                ok = statistics.mean(vals) >= threshold
                cells.append(f"{first}-{first + 2}: {statistics.mean(vals):.0f}")
            met += ok
        if cells:
            test = "all 3 reach" if reach else f"mean >= {threshold:g}"
            print(f"- {rs} random steps, {name}: seed triples {' / '.join(cells)}; "
                  f"{test} in {met} of {len(cells)}")


TRAIN_KEYS = ("critic_loss", "actor_loss", "alpha", "entropy", "q_mean", "episode_return_mean",
              "episode_length_mean")


def training(args):
    """Training metrics at equal env steps: rewsac's metrics/train.jsonl against SB3's
    --train-log files (the same fields, means over the same 1000-step windows)."""
    def load(path):
        with open(path) as f:
            return {d["env_step"]: d for d in map(json.loads, f) if "env_step" in d}

    sides = {"rewsac": [load(os.path.join(d, "metrics", "train.jsonl")) for d in args.rewsac],
             "sb3": [load(path) for path in args.sb3]}
    rng = random.Random(1)
    print(f"training metrics: rewsac {len(args.rewsac)} runs, SB3 {len(args.sb3)}; mean ± sd "
          "over runs, permutation p of the difference")
    print()
    print("| metric | env step | rewsac | SB3 | p |")
    print("|---|---|---|---|---|")
    for key in TRAIN_KEYS:
        for step in args.steps:
            values = {side: [r[step][key] for r in runs if step in r and key in r[step]]
                      for side, runs in sides.items()}
            a, b = values["rewsac"], values["sb3"]
            if len(a) < 2 or len(b) < 2:
                continue
            p = permutation_p([(a, b)], rng, draws=20_000)
            cell = lambda v: f"{statistics.mean(v):.3g} ± {statistics.stdev(v):.2g} ({len(v)})"
            print(f"| {key} | {step} | {cell(a)} | {cell(b)} | {p:.2f} |")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--csv", default=DEFAULT_CSV, help="the record (default: %(default)s)")
    sub = p.add_subparsers(dest="command", required=True)
    a = sub.add_parser("add", help="record runs")
    a.add_argument("runs", nargs="+", help="rewsac run directories or sb3_sac_curve.py outputs")
    a.add_argument("--variant", default="", help="a label for a modified build (default: none)")
    a.add_argument("--build", default="", help="the build of rewsac runs whose summary.json "
                   "does not name it (binaries from before it did)")
    r = sub.add_parser("report", help="tables and permutation tests")
    r.add_argument("--task", required=True)
    r.add_argument("--at", type=int, default=100_000, help="env step compared (default 100000)")
    r.add_argument("--reach", type=float, help="report the first env step reaching this return")
    r.add_argument("--triples", type=float, nargs="?", const=float("nan"), metavar="THRESHOLD",
                   help="test each disjoint seed triple (1-3, 4-6, ...) as issue 4 does: mean "
                        ">= THRESHOLD, or with --reach all three reaching (no THRESHOLD)")
    r.add_argument("--mean-from", type=int, metavar="STEP",
                   help="compare each run's mean evaluation from STEP to --at (runs with a curve)")
    t = sub.add_parser("training", help="training metrics at equal env steps")
    t.add_argument("--rewsac", nargs="+", required=True, help="rewsac run directories")
    t.add_argument("--sb3", nargs="+", required=True, help="sb3_sac_curve.py --train-log files")
    t.add_argument("--steps", type=int, nargs="+", default=[5000, 10000, 15000, 20000])
    args = p.parse_args()
    {"add": add, "report": report, "training": training}[args.command](args)


if __name__ == "__main__":
    main()
