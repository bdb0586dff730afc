#!/usr/bin/env bash
# The actor benchmark: env steps/s of actor collection alone (SAC with every step random,
# so the learner only fills its replay buffer) with 1 and 2 actors, for frames of 1 and 10 env
# steps (`pipeline.steps_per_actor`), in alternating rounds. Rates are the learner's 10 000-step
# windows of train.jsonl after the first; the table gives min and median over all rounds.
#   deploy/benchmarks/actor_collection.sh [ROUNDS]      (stop other work on the machine first)
set -euo pipefail
cd "$(dirname "$0")/../.."
rounds=${1:-3}
bin=${BIN:-target/release/rewsac}
if [ -z "${BIN:-}" ]; then deploy/setup.sh && cargo build --release --quiet -p rewsac-deploy; fi
out=$(mktemp -d /tmp/rewsac-actors.XXXXXX)
trap 'rm -rf "$out"' EXIT
steps=300000
for round in $(seq "$rounds"); do
  for frame in 1 10; do
    for actors in 1 2; do
      "$bin" launch --algo sac --task HalfCheetah --steps $steps --actors "$actors" \
        --set sac.random_steps=$steps --set eval.every=$((steps * 10)) \
        --set checkpoint.every=$((steps * 10)) --set log.train_every=10000 \
        --set pipeline.steps_per_actor=$frame --run-dir "$out/$frame-$actors-$round" \
        > "$out/$frame-$actors-$round.log" 2>&1 || { tail "$out/$frame-$actors-$round.log"; exit 1; }
    done
  done
done
python3 - "$out" <<'EOF'
import json, pathlib, statistics, sys
rates = {}
for run in sorted(p for p in pathlib.Path(sys.argv[1]).iterdir() if p.is_dir()):
    frame, actors, _ = run.name.split("-")
    rows = [json.loads(l) for l in open(run / "metrics/train.jsonl")]
    rates.setdefault((int(frame), int(actors)), []).extend(r["env_steps_per_s"] for r in rows[1:])
print("| env steps per frame | 1 actor: min / median | 2 actors: min / median | ratio of medians |")
print("|---|---|---|---|")
for frame in sorted({f for f, _ in rates}):
    one, two = rates[(frame, 1)], rates[(frame, 2)]
    cell = lambda r: f"{min(r):,.0f} / {statistics.median(r):,.0f}"
    ratio = statistics.median(two) / statistics.median(one)
    print(f"| {frame} | {cell(one)} | {cell(two)} | {ratio:.2f}× |")
EOF
