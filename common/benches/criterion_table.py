"""Prints criterion's results as a table: median time, GFLOP/s (throughput in FLOPs) and the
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
    flops = (meta.get("throughput") or {}).get("Elements")
    rows.append((meta["group_id"], meta["function_id"] or meta["title"], median_ns, flops))
peak = next((f / t for g, n, t, f in rows if g == "peak" and f), None)
print(f"{'benchmark':<52} {'median':>12} {'GFLOP/s':>9} {'% peak':>7}")
for group, name, t, flops in rows:
    gflops = flops / t if flops else float("nan")
    pct = 100 * flops / t / peak if flops and peak else float("nan")
    unit = f"{t / 1e3:.1f} µs" if t < 1e6 else f"{t / 1e6:.2f} ms"
    print(f"{group + '/' + name:<52} {unit:>12} {gflops:>9.1f} {pct:>6.1f}%")
