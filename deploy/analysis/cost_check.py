"""A run's measured cost against `rewsac cost`'s prediction, every 5000 env steps.

usage: python3 deploy/analysis/cost_check.py RUN_DIR COST_MD [--every 5000]

RUN_DIR's metrics/resources.jsonl has a row per checkpoint (wall time so far, env steps/s since
the previous row, the fits' share of it, peak RSS, checkpoint size); COST_MD is the cost.md of
`rewsac cost --predict-steps …` for the same task and settings, measured on the same machine,
whose prediction table gives the elapsed time at each of its env steps for the run's algorithm.
Prints one row per mark: the run's elapsed wall time and CPU time, the predicted time and the
ratio of CPU time to it, and the resources at that mark. CPU time (rows' `cpu_s`, summed) does
not count while the run was paused with SIGSTOP or waited for a core, so it is the measure to
check against a prediction made with the machine to itself; rows written before `cpu_s`
existed leave it out and the ratio falls back to wall time. A run resumed from a checkpoint has
rows from each segment (a segment's rows after its last checkpoint are replaced by the resumed
one's); the wall time is the sum over segments, as `rewsac train` keeps it. The prediction
leaves out evaluations and checkpoints, whose time is in both measures.
"""
import argparse
import json
import pathlib
import tomllib

parser = argparse.ArgumentParser(description="Measured against predicted cost.")
parser.add_argument("run", type=pathlib.Path)
parser.add_argument("cost", type=pathlib.Path)
parser.add_argument("--every", type=int, default=5000)
args = parser.parse_args()

with open(args.run / "config.toml", "rb") as f:
    algo = tomllib.load(f)["run"]["algo"]
predicted = {}
for line in args.cost.read_text().splitlines():
    cells = [c.strip() for c in line.strip("|").split("|")]
    if len(cells) == 5 and cells[0] == algo and cells[2].endswith(" h"):
        predicted[int(cells[1])] = float(cells[2].removesuffix(" h"))
if not predicted:
    raise SystemExit(f"{args.cost} has no predictions for {algo}: run `rewsac cost --algos {algo}`")

rows = [json.loads(l) for l in (args.run / "metrics/resources.jsonl").read_text().splitlines()]
by_step = {r["env_step"]: r for r in rows}  # a resumed segment's rows replace the dead one's


def window(lo, hi):
    """The rows after `lo` up to `hi`: their env steps/s over the window and the fits' share."""
    rs = [r for s, r in sorted(by_step.items()) if lo < s <= hi]
    wall = sum((r["env_step"] - prev) / r["env_steps_per_s"] for prev, r in
               zip([lo] + [r["env_step"] for r in rs[:-1]], rs) if r["env_steps_per_s"] > 0)
    fits = sum(r["model_fit_s"] for r in rs)
    return (hi - lo) / wall if wall else float("nan"), fits / wall if wall else float("nan")


print(f"{args.run.name} against {args.cost} ({algo})\n")
print("| env steps | wall h | CPU h | predicted h | measured / predicted | env steps/s (last "
      f"{args.every}) | fits' share | peak RSS MiB | checkpoint MiB |")
print("|---|---|---|---|---|---|---|---|---|")
cpu = 0.0
has_cpu = all("cpu_s" in r for r in by_step.values())
for step, r in sorted(by_step.items()):
    cpu += r.get("cpu_s", 0.0)
    if step % args.every:
        continue
    rate, share = window(step - args.every, step)
    wall = r["wall_s"] / 3600
    measured = cpu / 3600 if has_cpu else wall
    p = predicted.get(step)
    ratio = f"{measured / p:.2f}" if p else "–"
    print(f"| {step} | {wall:.2f} | {f'{cpu / 3600:.2f}' if has_cpu else '–'} | "
          f"{p if p is not None else '–'} | {ratio} | {rate:.1f} | {share:.0%} | "
          f"{r['peak_rss_bytes'] / 2**20:.0f} | {r['checkpoint_bytes'] / 2**20:.0f} |")
