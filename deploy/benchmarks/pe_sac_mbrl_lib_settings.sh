#!/usr/bin/env bash
# The end-to-end benchmark with mbrl-lib's default MBPO HalfCheetah settings
# (deploy/configs/mbrl-lib-halfcheetah.toml, with M = 2 and target entropy −|A| as docs/pipeline.md's
# table was measured): PE-SAC on HalfCheetah-v5, 5000 random steps,
# then 1000 learning steps, as `rewsac train` (2 actors' worth of env steps an iteration) and
# as `rewsac launch --mode async --max-staleness 2` with 2 actors, alternating for ROUNDS
# rounds. Env steps/s are the learner's 250-step windows of train.jsonl after the random
# steps (each holds one refit); the table gives min and median, and CPU use per process of
# the pipeline runs (metrics/pipeline.jsonl, mean over the learning part).
#   deploy/benchmarks/pe_sac_mbrl_lib_settings.sh [ROUNDS] [--set KEY=VALUE...]  (stop other work first)
set -euo pipefail
cd "$(dirname "$0")/../.."
rounds=${1:-1}
shift || true
bin=${BIN:-target/release/rewsac}
if [ -z "${BIN:-}" ]; then deploy/setup.sh && cargo build --release --quiet -p rewsac-deploy; fi
out=$(mktemp -d /tmp/rewsac-pe-sac.XXXXXX)
trap 'rm -rf "$out"' EXIT
common=(--algo pe-sac --task HalfCheetah-v5 --steps 6000 --config deploy/configs/mbrl-lib-halfcheetah.toml
  --set sac.random_steps=5000 --set sac.target_entropy_scale=1.0 --set imagine.samples_per_member=2
  --set log.train_every=250 --set eval.every=100000
  --set checkpoint.every=100000 "$@")
for round in $(seq "$rounds"); do
  "$bin" train "${common[@]}" --set pipeline.actors=2 --run-dir "$out/train-$round" \
    > "$out/train-$round.log" 2>&1 || { tail "$out/train-$round.log"; exit 1; }
  "$bin" launch "${common[@]}" --actors 2 --mode async --max-staleness 2 --run-dir "$out/async-$round" \
    > "$out/async-$round.log" 2>&1 || { tail "$out/async-$round.log"; exit 1; }
done
python3 - "$out" <<'EOF'
import json, pathlib, statistics, sys
rates, cpu = {}, {}
for run in sorted(p for p in pathlib.Path(sys.argv[1]).iterdir() if p.is_dir()):
    kind = run.name.split("-")[0]
    rows = [json.loads(l) for l in open(run / "metrics/train.jsonl")]
    rates.setdefault(kind, []).extend(r["env_steps_per_s"] for r in rows if r["env_step"] > 5000)
    pipeline = run / "metrics/pipeline.jsonl"
    if pipeline.exists():
        for row in map(json.loads, open(pipeline)):
            if row["env_steps"] <= 5000:
                continue
            for p in row["processes"]:
                if p["cpu_percent"] is not None:
                    cpu.setdefault(p["process"], []).append(p["cpu_percent"])
print("| run | env steps/s: min / median |")
print("|---|---|")
for kind, r in rates.items():
    print(f"| {kind} | {min(r):.2f} / {statistics.median(r):.2f} |")
print("CPU % (pipeline, learning part):", ", ".join(f"{p} {statistics.mean(c):.0f}" for p, c in sorted(cpu.items())))
EOF
