#!/usr/bin/env bash
# Issue 6's acceptance runs: ReW-PE-SAC and PE-SAC side by side (one core each), then SAC,
# 3 seeds × the paper's Hopper and Swimmer, 20k env steps, deploy/configs/model-based.toml over
# the fast preset. Run directories go to ${RUNS:-runs/issue6}; a run with a checkpoint but no
# summary is resumed, so the script can be started again after an interruption.
#   deploy/acceptance/issue6-runs.sh            then   python3 deploy/acceptance/issue6-table.py
set -uo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${BIN:-}" ]; then deploy/setup.sh && cargo build --release --quiet -p rewsac-deploy; fi
bin=${BIN:-target/release/rewsac}
runs=${RUNS:-runs/issue6}
mkdir -p "$runs"
run() {
  local algo=$1 task=$2 seed=$3 dir=$runs/$1-$2-$3
  [ -f $dir/summary.json ] && return
  if [ -f $dir/checkpoints/latest.bin ]; then $bin train --resume $dir >> $dir.log 2>&1
  else rm -rf $dir; $bin train --algo $algo --task $task --seed $seed --steps 20000 --config deploy/configs/model-based.toml \
    --set sac.threads=1 --set model.threads=1 --set eval.every=2500 --set checkpoint.every=500 --run-dir $dir > $dir.log 2>&1; fi \
    || { echo "$dir failed: the end of $dir.log says why" >&2; return 1; }
}
# Two runs side by side; a failed one stops the script rather than leaving a hole in the table.
pair() {
  run "$@" & local first=$!
  shift 3; run "$@"; local second=$?
  wait $first && [ $second = 0 ] || exit 1
}
for seed in 1 2 3; do for task in Hopper Swimmer; do
  pair rew-pe-sac $task $seed pe-sac $task $seed
done; done
for seed in 1 2 3; do pair sac Hopper $seed sac Swimmer $seed; done
