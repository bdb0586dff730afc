#!/usr/bin/env bash
# The pipeline speed table of docs/pipeline.md and the transport's share of wall time: ReW-PE-SAC, `fast`
# preset with the paper's ratios (deploy/configs/paper-ratios.toml), the paper's HalfCheetah, 2 actors, one thread a process, 1600 env steps (1000
# random, then a refit every 250), as `rewsac train`, `rewsac launch` (`sync`) and `rewsac
# launch --mode async --max-staleness 2`. Prints each run's wall time and env steps/s while
# learning, and per pipeline process its time in `send` and receiving (the transport's cost),
# blocked in `send` on a full buffer and waiting for a frame (stalls), as % of wall time.
#   deploy/benchmarks/ipc_share.sh [--set KEY=VALUE...]  (stop other work first)
set -euo pipefail
cd "$(dirname "$0")/../.."
bin=${BIN:-target/release/rewsac}
if [ -z "${BIN:-}" ]; then deploy/setup.sh && cargo build --release --quiet -p rewsac-deploy; fi
out=$(mktemp -d /tmp/rewsac-ipc-share.XXXXXX)
trap 'rm -rf "$out"' EXIT
common=(--algo rew-pe-sac --task HalfCheetah --preset fast --steps 1600 --seed 1
  --config deploy/configs/paper-ratios.toml
  --set sac.threads=1 --set model.threads=1 --set log.train_every=200
  --set eval.every=100000 --set checkpoint.every=100000 "$@")
run() {
  local name=$1
  shift
  local started=$SECONDS
  "$bin" "$@" "${common[@]}" --run-dir "$out/$name" > "$out/$name.log" 2>&1 \
    || { tail "$out/$name.log"; exit 1; }
  echo "$((SECONDS - started))" > "$out/$name/wall_s"
}
run 1-train train --set pipeline.actors=2
run 2-sync launch --actors 2
run 3-async launch --actors 2 --mode async --max-staleness 2
python3 - "$out" <<'EOF'
import json, pathlib, sys
print("| run | wall s | env steps/s while learning (rows at 1200, 1400, 1600) |")
print("|---|---|---|")
runs = sorted(p for p in pathlib.Path(sys.argv[1]).iterdir() if p.is_dir())
for run in runs:
    rows = [json.loads(l) for l in open(run / "metrics/train.jsonl")]
    rates = ", ".join(f"{r['env_steps_per_s']:.2f}" for r in rows if r["env_step"] > 1000)
    print(f"| {run.name[2:]} | {(run / 'wall_s').read_text().strip()} | {rates} |")
print()
print("% of wall time in the transport, from each run's last pipeline.jsonl row:")
print()
print("| run | process | send + receive | blocked in send | waiting |")
print("|---|---|---|---|---|")
for run in runs:
    pipeline = run / "metrics/pipeline.jsonl"
    if not pipeline.exists():
        continue
    last = [json.loads(l) for l in open(pipeline)][-1]
    wall = last["wall_s"]
    for p in last["processes"]:
        ipc = p["ipc"]
        if ipc is None:
            continue
        share = lambda s: f"{100 * s / wall:.2f} %"
        print(f"| {run.name[2:]} | {p['process']} | {share(ipc['send_s'] + ipc['receive_s'])} "
              f"| {share(ipc['blocked_s'])} | {share(ipc['wait_s'])} |")
EOF
