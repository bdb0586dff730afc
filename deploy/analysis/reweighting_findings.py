"""The paper's reweighting findings from experiment directories, per seed: quick.toml's rows
and the one ablation of normalize-weights.toml.

usage: python3 deploy/analysis/reweighting_findings.py [--tasks TASK,...] [DIR...]
       (default --tasks Hopper,Swimmer; DIRs deploy/results/quick
       deploy/results/normalize-weights)

Prints, per task: each algorithm's evaluation return at 20k env steps per seed (a run not yet
finished: its last evaluation, marked) with mean ± std over finished seeds, and the same
averaged over the last 5000 env steps as the paper's Table 1 does; then ReW-PE-SAC's
weights against the paper's three findings: median weight by depth h, median weight of the
probe sets by λ_e, and the real-sample critic loss per episode against PE-SAC's; the critics'
largest q_mean against the discounted return to go (overestimation); a summary of each
finding per seed (how often it holds), so that the closing note can quote one line; and the
tests across seeds: exact permutation tests of ReW-PE-SAC against PE-SAC (final return, mean
real-sample critic loss) and exact sign-flip tests of the per-seed depth and λ_e statistics. The
ablation (rew-pe-sac-normalized) gets ReW-PE-SAC's rows wherever it has a run.
"""
import argparse
import itertools
import json
import pathlib
import statistics

from runs import finished, last_5000, permutation_p, rows, sign_flip_p, spearman

parser = argparse.ArgumentParser(description="The reweighting findings per seed.")
parser.add_argument("--tasks", default="Hopper,Swimmer", help="comma-separated task names")
parser.add_argument("dirs", nargs="*", type=pathlib.Path, default=[
    pathlib.Path("deploy/results/quick"), pathlib.Path("deploy/results/normalize-weights")])
args = parser.parse_args()
dirs = args.dirs
# rew-pe-sac-normalized: the ablation (Hopper, seed 1; docs/experiments.md).
ALGOS = ["rew-pe-sac", "pe-sac", "sac", "rew-pe-sac-normalized"]
# The runs that learn weights; the ablation's rows appear where it has a run (Hopper, seed 1).
REWEIGHTED = ["rew-pe-sac", "rew-pe-sac-normalized"]
TASKS = args.tasks.split(",")
SEEDS = [1, 2, 3]


def run(algo, task, seed):
    """The run's directory, as `rewsac experiment` names it, in the first DIR that has it."""
    name = (f"rew-pe-sac-{task}-normalized-seed{seed}" if algo == "rew-pe-sac-normalized"
            else f"{algo}-{task}-seed{seed}")
    return next((d / name for d in dirs if (d / name).exists()), dirs[0] / name)


def sampled(d, stream):
    """How a stream was thinned by `rewsac compact` ("" if it is whole)."""
    path = d / "metrics" / "compacted.json"
    record = json.loads(path.read_text()).get(stream) if path.exists() else None
    return f" (one every {record['every']} env steps)" if record else ""


def mean_std(xs):
    if not xs:
        return "–"
    if len(xs) == 1:
        return f"{xs[0]:.0f} (n = 1)"
    return f"{statistics.mean(xs):.0f} ± {statistics.stdev(xs):.0f} (n = {len(xs)})"


def at_20k(d):
    """The last evaluation, and its value if the run has finished (else the cell says when)."""
    ev = rows(d, "eval")
    if not ev:
        return "–", None
    last = ev[-1]["return_mean"]
    if finished(d):
        return f"{last:.0f}", last
    return f"({last:.0f} at {ev[-1]['env_step'] // 1000}k)", None


def returns_table(task, title, cell):
    print(f"\n## {task}: {title}")
    print("| algorithm | seed 1 | seed 2 | seed 3 | mean ± std |")
    print("|---|---|---|---|---|")
    for algo in ALGOS:
        cells = [cell(run(algo, task, seed)) for seed in SEEDS]
        finished = [value for _, value in cells if value is not None]
        print(f"| {algo} | " + " | ".join(text for text, _ in cells) + f" | {mean_std(finished)} |")


for task in TASKS:
    findings = []  # one line per seed and finding, printed at the end of the task
    seed_losses, seed_depth, seed_rhos = {}, [], []  # per-seed statistics for the tests across seeds
    returns_table(task, "evaluation return at 20k env steps", at_20k)
    returns_table(task, "evaluation return averaged over the last 5000 env steps (evaluations ≥ 15k)",
                  last_5000)

    print(f"\n## {task}: ReW-PE-SAC's weights (per seed; steps binned by 2.5k; medians of the "
          "rows kept, every row or one every N env steps after `rewsac compact`)")
    for algo, seed in itertools.product(REWEIGHTED, SEEDS):
        w = rows(run(algo, task, seed), "weights")
        if not w:
            continue
        print(f"{algo} seed {seed}: median weight by depth h = 0..H-1, and 25/50/75 % points")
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
        probes = rows(run(algo, task, seed), "probes")
        if probes:
            temps = probes[0]["temperatures"]
            print("  probes, median weight by λ_e " + " ".join(f"{t:g}" for t in temps))
            for p in probes[:: max(1, len(probes) // 8)]:
                print(f"    {p['env_step']:>6}: " + " ".join(f"{x:.3g}" for x in p["median_weight"]))

    print(f"\n## {task}: real-sample critic loss per episode (mean per 2.5k env steps)")
    for seed in SEEDS:
        losses = {algo: {e["env_step"]: e["real_critic_loss"]
                         for e in rows(run(algo, task, seed), "episodes")
                         if e.get("real_critic_loss") is not None}
                  for algo in ("rew-pe-sac", "pe-sac", "rew-pe-sac-normalized")}
        if not any(losses.values()):
            continue
        print(f"seed {seed}:")
        for algo, by_step in losses.items():
            if not by_step:
                continue
            bins = {}
            for step, loss in by_step.items():
                bins.setdefault((step - 1) // 2500, []).append(loss)
            cells = " ".join(f"{b * 2.5:g}k–: {statistics.mean(v):.3g}" for b, v in sorted(bins.items()))
            overall = f"mean {statistics.mean(by_step.values()):.3g} over {len(by_step)}"
            print(f"  {algo:<10} {overall}; {cells}")
        for algo in ("rew-pe-sac", "pe-sac"):
            if losses[algo]:
                seed_losses.setdefault(algo, []).append(statistics.mean(losses[algo].values()))
        for algo in REWEIGHTED:
            common = sorted(set(losses[algo]) & set(losses["pe-sac"]))
            if common:
                below = sum(losses[algo][s] < losses["pe-sac"][s] for s in common)
                findings.append((2, seed, f"{algo}'s real-sample critic loss below PE-SAC's in "
                                          f"{below} of {len(common)} episodes"))

    # The critics' overestimation: the training log's q_mean against the evaluations' return to go.
    print(f"\n## {task}: the critics' largest q_mean (training log, every 1000 env steps) and the "
          "evaluations' discounted return to go")
    for algo, seed in itertools.product(ALGOS, SEEDS):
        q = [(r["q_mean"], r["env_step"]) for r in rows(run(algo, task, seed), "train")
             if r.get("q_mean") is not None]
        go = [e["return_to_go_mean"] for e in rows(run(algo, task, seed), "eval")
              if e.get("return_to_go_mean") is not None]
        if q and go:
            top, at = max(q)
            print(f"{algo} seed {seed}: q_mean {top:.3g} at {at}, {q[-1][0]:.3g} at the end; "
                  f"return to go {min(go):.3g} to {max(go):.3g}")

    print(f"\n## {task}: the paper's findings, per seed")
    for algo, seed in itertools.product(REWEIGHTED, SEEDS):
        w = [r for r in rows(run(algo, task, seed), "weights")
             if None not in r["median_weight_by_depth"]]
        if w:
            # Compared, not differenced, as the weights span decades: deepest against shallowest.
            lower = sum(r["median_weight_by_depth"][-1] < r["median_weight_by_depth"][0] for r in w)
            if algo == "rew-pe-sac":
                seed_depth.append(lower / len(w) - 0.5)
            findings.append((0, seed, f"{algo}: median weight at depth H−1 below depth 0 in "
                                      f"{lower} of {len(w)} iterations"
                                      + sampled(run(algo, task, seed), "weights")))
        probes = rows(run(algo, task, seed), "probes")[1:]  # the first is at init
        if probes:
            rhos = [spearman(p["temperatures"], p["median_weight"]) for p in probes]
            negative = sum(rho < 0 for rho in rhos)
            if algo == "rew-pe-sac":
                seed_rhos.append(statistics.mean(rhos))
            findings.append((1, seed, f"{algo}: weights fall with λ_e (Spearman ρ < 0) in "
                                      f"{negative} of {len(rhos)} probes, mean ρ "
                                      f"{statistics.mean(rhos):+.2f}"))
    # By finding (depth, λ_e, critic loss), then by seed; ReW-PE-SAC before the ablation.
    for _, seed, text in sorted(findings, key=lambda f: f[:2]):
        print(f"seed {seed}: {text}")

    # With 3 seeds a side the smallest two-sided p is 0.1 (permutation) and 0.25 (sign flip).
    print(f"\n## {task}: across seeds (exact tests)")
    finals = {a: [v for seed in SEEDS if (v := last_5000(run(a, task, seed))[1]) is not None]
              for a in ("rew-pe-sac", "pe-sac")}
    pairs = [("final return, last 5000 env steps", finals),
             ("mean real-sample critic loss per episode", seed_losses)]
    for what, by_algo in pairs:
        rew, pe = by_algo.get("rew-pe-sac", []), by_algo.get("pe-sac", [])
        if len(rew) >= 2 and len(pe) >= 2:
            num = lambda x: f"{x:.0f}" if abs(x) >= 100 else f"{x:.3g}"
            spread = lambda v: f"{num(statistics.mean(v))} ± {num(statistics.stdev(v))}"
            print(f"{what}: ReW-PE-SAC {spread(rew)} vs PE-SAC {spread(pe)} (n = {len(rew)}, "
                  f"{len(pe)}), permutation p = {permutation_p(rew, pe):.2f}")
    if len(seed_depth) >= 2:
        print(f"weights fall with depth: share of iterations with w(H−1) < w(0), minus 1/2, per seed "
              f"{', '.join(f'{d:+.2f}' for d in seed_depth)}; sign-flip p = {sign_flip_p(seed_depth):.2f}")
    if len(seed_rhos) >= 2:
        print(f"weights fall with λ_e: mean Spearman ρ per seed {', '.join(f'{r:+.2f}' for r in seed_rhos)};"
              f" sign-flip p = {sign_flip_p(seed_rhos):.2f}")
