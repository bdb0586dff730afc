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
    --set sac.threads=1 --set model.threads=1 --set eval.every=2500 --set checkpoint.every=500 --run-dir $dir > $dir.log 2>&1; fi
}
for seed in 1 2 3; do for task in Hopper Swimmer; do
  run rew-pe-sac $task $seed & run pe-sac $task $seed; wait
done; done
for seed in 1 2 3; do run sac Hopper $seed & run sac Swimmer $seed; wait; done
