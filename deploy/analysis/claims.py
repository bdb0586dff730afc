"""The paper's claims, each measured on the finished runs in deploy/results: for each one the
runs it rests on (n), what they show (mean ± std or a count), an exact test and a verdict.

usage: python3 deploy/analysis/claims.py [--results deploy/results]

Reads the grids quick (Hopper, Swimmer, HalfCheetah), complex (Walker2d, SlimHumanoid, Ant),
model-depth (Ant with a 2-hidden-layer ensemble) and weight-optimizer (HalfCheetah with SGD
as the weight step). Runs of the same seed share their random steps (the first 5000 env steps
are identical), so seeds pair runs across algorithms.

Tests: two groups of runs (one task, or one setting against another) by Welch's t-test, as
`rewsac report` does, with the exact permutation p beside it; claims pooled over tasks by exact
sign, sign-flip or binomial tests over seeds. Three seeds a side cannot give a permutation p
below 0.1, so with n = 3 only Welch's test, which assumes normal returns, can reach 0.05.
Verdicts: "holds" if the test's two-sided p is below 0.05 with the effect in the paper's
direction, "does not hold" if p is below 0.05 against it, "inconclusive" otherwise.
"""
import argparse
import math
import pathlib
import statistics

from runs import (binomial_p, finished, last_5000, permutation_p, rows, sign_flip_p, spearman,
                  welch)

parser = argparse.ArgumentParser(description="The paper's claims, measured.")
parser.add_argument("--results", type=pathlib.Path, default=pathlib.Path("deploy/results"))
args = parser.parse_args()

GRIDS = {"quick": ["Hopper", "Swimmer", "HalfCheetah"],
         "complex": ["Walker2d", "SlimHumanoid", "Ant"]}
SEEDS = [1, 2, 3]
RANDOM_STEPS = 5000
# The learning phase of a 20 000-step run in thirds, as its early, middle and late stage (the
# paper's stages span its whole run, so these thirds all lie in its first tenth).
STAGES = [(5000, 10000), (10000, 15000), (15000, 20001)]
LEVEL = 0.05


def run(grid, algo, task, seed, variant=None):
    name = f"{algo}-{task}-{variant}-seed{seed}" if variant else f"{algo}-{task}-seed{seed}"
    d = args.results / grid / name
    return d if finished(d) else None


def tasks():
    return [(grid, task) for grid, ts in GRIDS.items() for task in ts]


def final(d):
    return last_5000(d)[1] if d else None


def spread(values, digits=0):
    if not values:
        return "–"
    fmt = (lambda x: f"{x:.{digits}f}") if digits else (lambda x: f"{x:.0f}")
    if len(values) == 1:
        return fmt(values[0])
    return f"{fmt(statistics.mean(values))} ± {fmt(statistics.stdev(values))}"


def verdict(p, effect):
    """`effect` > 0 is the paper's direction."""
    if p is None:
        return "pending"
    if p < LEVEL:
        return "holds" if effect > 0 else "does not hold"
    return "inconclusive"


CLAIMS = []


def claim(name, scope, n, measured, test, p, effect):
    """A row of the table; `test` names the test and its p, `effect` > 0 is the paper's way."""
    CLAIMS.append((name, scope, n, measured, test, verdict(p, effect)))


def pooled(name, scope, n, measured, test, p, effect):
    """A claim tested across seeds by an exact test called `test`."""
    claim(name, scope, n, measured, f"{test} p = {p:.2g}", p, effect)


def number(x):
    return f"{x:+.0f}" if abs(x) >= 100 else f"{x:+.3g}"


def compare(name, scope, a, b, measured):
    """A claim that group `a` is above group `b`: Welch's test, the permutation p beside it."""
    if len(a) < 2 or len(b) < 2 or statistics.variance(a) + statistics.variance(b) == 0:
        claim(name, scope, f"{len(a)}, {len(b)}", f"{measured} (too few runs to test)",
              "Welch", None, 0)
        return
    diff = statistics.mean(a) - statistics.mean(b)
    t, df, p = welch(a, b)
    claim(name, scope, f"{len(a)}, {len(b)}", f"{measured} ({number(diff)})",
          f"permutation p = {permutation_p(a, b):.2g}; Welch t = {t:.2f}, df = {df:.1f}, "
          f"p = {p:.2g}", p, diff)


# Table 1's ordering per task, and over all tasks by seed: ReW-PE-SAC > PE-SAC > SAC.
for better, worse in (("rew-pe-sac", "pe-sac"), ("pe-sac", "sac")):
    wins, pairs = 0, 0
    for grid, task in tasks():
        above = [final(run(grid, better, task, s)) for s in SEEDS]
        below = [final(run(grid, worse, task, s)) for s in SEEDS]
        a, b = [v for v in above if v is not None], [v for v in below if v is not None]
        if a or b:
            compare(f"Table 1: {better} above {worse}", task, a, b,
                    f"{spread(a)} vs {spread(b)}")
        for x, y in zip(above, below):
            if x is not None and y is not None:
                wins, pairs = wins + (x > y), pairs + 1
    if pairs:
        pooled(f"Table 1: {better} above {worse}", "all tasks, paired by seed", pairs,
               f"above in {wins} of {pairs} pairs", "sign test", binomial_p(wins, pairs, 0.5),
               wins - pairs / 2)

# Robustness to the model's depth (Ant): PE-SAC drops with a 2-hidden-layer ensemble,
# ReW-PE-SAC holds, so ReW-PE-SAC's lead over PE-SAC is larger there.
def ant_finals(algo, layers):
    return [v for s in SEEDS if (v := final(
        run("model-depth", algo, "Ant", s, "model-2-layers") if layers == 2
        else run("complex", algo, "Ant", s))) is not None]


pe2, pe4, rew2, rew4 = (ant_finals(a, l) for a in ("pe-sac", "rew-pe-sac") for l in (2, 4))
compare("model depth: PE-SAC drops with 2 hidden layers", "Ant", pe4, pe2,
        f"4 layers {spread(pe4)} vs 2 layers {spread(pe2)}")
# "Holds" is the absence of a drop, which three seeds cannot show: the verdict is "does not
# hold" on a significant drop and "inconclusive" otherwise (unless it rises).
compare("model depth: ReW-PE-SAC holds with 2 hidden layers", "Ant", rew2, rew4,
        f"2 layers {spread(rew2)} vs 4 layers {spread(rew4)}")
compare("model depth: ReW-PE-SAC above PE-SAC with 2 hidden layers", "Ant", rew2, pe2,
        f"{spread(rew2)} vs {spread(pe2)}")

def learning_weights(d):
    return [r for r in rows(d, "weights") if r["env_step"] > RANDOM_STEPS]


def stage_medians(d):
    w = learning_weights(d)
    return [statistics.median([r["weight_q50"] for r in w if lo <= r["env_step"] < hi]
                              or [math.nan])
            for lo, hi in STAGES]


reweighted = [(task, s, d) for grid, task in tasks() for s in SEEDS
              if (d := run(grid, "rew-pe-sac", task, s))]
n = len(reweighted)

# The weights' trend: low early, higher in the middle stage, lower late (the paper's Fig. 4).
shapes = [stage_medians(d) for _, _, d in reweighted]
highest = [sum(max(range(3), key=lambda i: m[i]) == i for m in shapes) for i in range(3)]
falling = sum(m[0] > m[1] > m[2] for m in shapes)
rising = sum(m[0] < m[1] < m[2] for m in shapes)
if n:
    pooled("weights: low early, higher in the middle, lower late (thirds of 5k–20k)",
           "all tasks, ReW-PE-SAC seeds", n,
           f"highest stage early / middle / late in {highest[0]} / {highest[1]} / {highest[2]} "
           f"(chance 1/3 each); falling throughout in {falling}, rising throughout in {rising}",
           "binomial vs 1/3 (middle highest)", binomial_p(highest[1], n, 1 / 3), highest[1] - n / 3)

# The weights fall with the depth h of an imagined transition set.
depth_share = []
for _, _, d in reweighted:
    w = [r for r in learning_weights(d) if None not in r["median_weight_by_depth"]]
    if w:
        below = sum(r["median_weight_by_depth"][-1] < r["median_weight_by_depth"][0] for r in w)
        depth_share.append(below / len(w))
if depth_share:
    d = [x - 0.5 for x in depth_share]
    pooled("weights fall with depth", "all tasks, ReW-PE-SAC seeds", len(d),
           f"share of learning iterations with w(H−1) < w(0): {spread(depth_share, 2)}; above "
           f"1/2 in {sum(x > 0 for x in d)} of {len(d)}", "sign-flip", sign_flip_p(d),
           statistics.mean(d))

# The weights fall with the exploration temperature λ_e of the probe rollouts.
rhos = []
for _, _, d in reweighted:
    probes = [p for p in rows(d, "probes") if p["env_step"] > RANDOM_STEPS]
    if probes:
        rhos.append(statistics.mean(spearman(p["temperatures"], p["median_weight"])
                                    for p in probes))
if rhos:
    pooled("weights fall with λ_e", "all tasks, ReW-PE-SAC seeds", len(rhos),
           f"mean Spearman ρ per seed {spread(rhos, 2)}; negative in {sum(r < 0 for r in rhos)} "
           f"of {len(rhos)}", "sign-flip", sign_flip_p(rhos), -statistics.mean(rhos))


def real_critic_loss(d):
    losses = [e["real_critic_loss"] for e in rows(d, "episodes")
              if e.get("real_critic_loss") is not None]
    return statistics.mean(losses) if losses else None


# Reweighting lowers the critic's loss on real transitions (the paper's Fig. 5).
ratios = []
for grid, task in tasks():
    for s in SEEDS:
        rew, pe = run(grid, "rew-pe-sac", task, s), run(grid, "pe-sac", task, s)
        if rew and pe and (a := real_critic_loss(rew)) and (b := real_critic_loss(pe)):
            ratios.append(math.log(a / b))
if ratios:
    pooled("real-sample critic loss below PE-SAC's", "all tasks, paired by seed", len(ratios),
           f"ReW/PE ratio of mean loss: geometric mean {math.exp(statistics.mean(ratios)):.2f}; "
           f"below in {sum(r < 0 for r in ratios)} of {len(ratios)}", "sign-flip on log ratio",
           sign_flip_p(ratios), -statistics.mean(ratios))

# Algorithm 1's plain weight step (SGD) against Adam, on HalfCheetah; no direction is the
# paper's, so "holds" reads "SGD is better".
sgd = [d for s in SEEDS if (d := run("weight-optimizer", "rew-pe-sac", "HalfCheetah", s, "sgd"))]
adam = [d for s in SEEDS if (d := run("quick", "rew-pe-sac", "HalfCheetah", s))]
a, b = [final(d) for d in sgd], [final(d) for d in adam]
compare("weight step: SGD above Adam (final return)", "HalfCheetah", a, b,
        f"{spread(a)} vs {spread(b)}")
a, b = [stage_medians(d)[2] for d in sgd], [stage_medians(d)[2] for d in adam]
compare("weight step: SGD's late weights above Adam's", "HalfCheetah", a, b,
        f"median weight 15k–20k {spread(a, 3)} vs {spread(b, 3)}")

print("| claim | runs | measured | test | verdict |")
print("|---|---|---|---|---|")
for name, scope, n, measured, test, verdict in CLAIMS:
    shown = f"**{verdict}**" if verdict in ("holds", "does not hold") else verdict
    print(f"| {name} ({scope}) | {n} | {measured} | {test} | {shown} |")
