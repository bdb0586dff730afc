"""Issue 6's acceptance tables from the run directories of issue6-runs.sh.

usage: python3 deploy/acceptance/issue6-table.py [RUNS]   (default runs/issue6)

Prints, per task: each algorithm's evaluation return at 20k env steps per seed (a run not yet
finished: its last evaluation, marked) with mean ± std over finished seeds; then ReW-PE-SAC's
weights against the paper's three findings: median weight by depth h, median weight of the
probe sets by λ_e, and the real-sample critic loss per episode against PE-SAC's.
"""
import json
import pathlib
import statistics
import sys

runs = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "runs/issue6")
ALGOS = ["rew-pe-sac", "pe-sac", "sac"]
TASKS = ["Hopper", "Swimmer"]
SEEDS = [1, 2, 3]


def rows(d, stream):
    path = d / "metrics" / f"{stream}.jsonl"
    return [json.loads(l) for l in path.read_text().splitlines()] if path.exists() else []


def mean_std(xs):
    if not xs:
        return "–"
    if len(xs) == 1:
        return f"{xs[0]:.0f} (n = 1)"
    return f"{statistics.mean(xs):.0f} ± {statistics.stdev(xs):.0f} (n = {len(xs)})"


for task in TASKS:
    print(f"\n## {task}: evaluation return at 20k env steps")
    print("| algorithm | seed 1 | seed 2 | seed 3 | mean ± std |")
    print("|---|---|---|---|---|")
    for algo in ALGOS:
        cells, finished = [], []
        for seed in SEEDS:
            d = runs / f"{algo}-{task}-{seed}"
            ev = rows(d, "eval")
            if not ev:
                cells.append("–")
            elif (d / "summary.json").exists():
                cells.append(f"{ev[-1]['return_mean']:.0f}")
                finished.append(ev[-1]["return_mean"])
            else:
                cells.append(f"({ev[-1]['return_mean']:.0f} at {ev[-1]['env_step'] // 1000}k)")
        print(f"| {algo} | " + " | ".join(cells) + f" | {mean_std(finished)} |")

    print(f"\n## {task}: ReW-PE-SAC's weights (per seed; steps binned by 2.5k)")
    for seed in SEEDS:
        w = rows(runs / f"rew-pe-sac-{task}-{seed}", "weights")
        if not w:
            continue
        print(f"seed {seed}: median weight by depth h = 0..H-1, and 25/50/75 % points")
        bins = {}
        for r in w:
            bins.setdefault(r["env_step"] // 2500, []).append(r)
        for b, rs in sorted(bins.items()):
            depth = len(rs[0]["median_weight_by_depth"])
            by_h = [statistics.median([r["median_weight_by_depth"][h] for r in rs
                                       if r["median_weight_by_depth"][h] is not None] or [float("nan")])
                    for h in range(depth)]
            q = [statistics.median(r[k] for r in rs) for k in ("weight_q25", "weight_q50", "weight_q75")]
            print(f"  {b * 2.5:>5.1f}k–: by depth " + " ".join(f"{x:.3g}" for x in by_h)
                  + "   q25/50/75 " + " ".join(f"{x:.3g}" for x in q))
        probes = rows(runs / f"rew-pe-sac-{task}-{seed}", "probes")
        if probes:
            temps = probes[0]["temperatures"]
            print("  probes, median weight by λ_e " + " ".join(f"{t:g}" for t in temps))
            for p in probes[:: max(1, len(probes) // 8)]:
                print(f"    {p['env_step']:>6}: " + " ".join(f"{x:.3g}" for x in p["median_weight"]))

    print(f"\n## {task}: real-sample critic loss, mean over training episodes after the random steps")
    for seed in SEEDS:
        line = []
        for algo in ("rew-pe-sac", "pe-sac"):
            eps = [e["real_critic_loss"] for e in rows(runs / f"{algo}-{task}-{seed}", "episodes")
                   if e.get("real_critic_loss") is not None]
            line.append(f"{algo} {statistics.mean(eps):.3g} over {len(eps)}" if eps else f"{algo} –")
        print(f"seed {seed}: " + ", ".join(line))
