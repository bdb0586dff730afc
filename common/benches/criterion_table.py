"""Prints criterion's results as a table: min and median time per iteration, GFLOP/s (throughput in FLOPs) and the
percentage of the `peak/fma` rate measured in the same run.

usage: python3 common/benches/criterion_table.py [TARGET_DIR]
"""
import json
import pathlib
import sys

root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "target") / "criterion"
rows = []
for bench in sorted(root.glob("*/*/new/benchmark.json")):
    meta = json.loads(bench.read_text())
    est = json.loads((bench.parent / "estimates.json").read_text())
    median_ns = est["median"]["point_estimate"]
    sample = json.loads((bench.parent / "sample.json").read_text())
    min_ns = min(t / i for t, i in zip(sample["times"], sample["iters"]))
    flops = (meta.get("throughput") or {}).get("Elements")
    rows.append((meta["group_id"], meta["function_id"] or meta["title"], min_ns, median_ns, flops))
# The peak is the fastest FMA sample: the core's limit, not its average under noise.
peak = next((f / t for g, n, t, _, f in rows if g == "peak" and f), None)


def duration(ns):
    return f"{ns / 1e3:.1f} µs" if ns < 1e6 else f"{ns / 1e6:.2f} ms"


print(f"{'benchmark':<52} {'min':>10} {'median':>10} {'GFLOP/s':>9} {'% peak':>7}")
for group, name, t_min, t_median, flops in rows:
    gflops = flops / t_median if flops else float("nan")
    pct = 100 * flops / t_median / peak if flops and peak else float("nan")
    print(
        f"{group + '/' + name:<52} {duration(t_min):>10} {duration(t_median):>10}"
        f" {gflops:>9.1f} {pct:>6.1f}%"
    )
