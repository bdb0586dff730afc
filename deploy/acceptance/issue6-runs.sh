#!/usr/bin/env bash
# Issue 6's acceptance runs: ReW-PE-SAC, PE-SAC and SAC, 3 seeds × the paper's Hopper and
# Swimmer, 20k env steps, deploy/configs/model-based.toml over the fast preset, one core each,
# two at a time (a new run starts as soon as a core is free). Run directories go to
# ${RUNS:-runs/issue6}. A run with a checkpoint but no summary is resumed, a finished one
# skipped, and one that another invocation is running (its lock is held) left alone, so the
# script can be started again after an interruption, or beside itself. A run resumes with the
# executable `$dir.bin` if there is one (the binary that wrote its checkpoints), else `$BIN`.
#   deploy/acceptance/issue6-runs.sh            then   python3 deploy/acceptance/issue6-table.py
set -uo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${BIN:-}" ]; then deploy/setup.sh && cargo build --release --quiet -p rewsac-deploy; fi
export bin=${BIN:-target/release/rewsac} runs=${RUNS:-runs/issue6}
mkdir -p "$runs"

# run NAME ALGO TASK SEED [KEY=VALUE...]: the run directory is $runs/NAME-TASK-SEED.
run() {
  local algo=$2 task=$3 seed=$4 dir=$runs/$1-$3-$4 sets=()
  for kv in "${@:5}"; do sets+=(--set "$kv"); done
  exec {lock}>"$dir.lock"
  flock -n $lock || { echo "$dir: running elsewhere, left alone"; return 0; }
  [ -f $dir/summary.json ] && return 0
  local b=$bin
  [ -x "$dir.bin" ] && b=$dir.bin
  if [ -f $dir/checkpoints/latest.bin ]; then $b train --resume $dir >> $dir.log 2>&1
  else rm -rf $dir; $bin train --algo $algo --task $task --seed $seed --steps 20000 --config deploy/configs/model-based.toml \
    --set sac.threads=1 --set model.threads=1 --set eval.every=2500 --set checkpoint.every=500 "${sets[@]}" --run-dir $dir > $dir.log 2>&1; fi \
    && return 0
  echo "$dir failed: the end of $dir.log says why" >&2
  return 255 # xargs starts nothing more
}
export -f run

# Model-based pairs first (the long ones), then one ablation for the critic-loss finding
# (README, ReW-PE-SAC: each minibatch's weights divided by their mean), then SAC. A pipe, not
# a file: a second invocation must not rewrite the queue the first one's xargs is reading.
queue() {
  for seed in 1 2 3; do for task in Hopper Swimmer; do
    echo "rew-pe-sac rew-pe-sac $task $seed"; echo "pe-sac pe-sac $task $seed"
  done; done
  echo "rew-pe-sac-normalized rew-pe-sac Hopper 1 reweight.normalize_weights=true"
  for seed in 1 2 3; do echo "sac sac Hopper $seed"; echo "sac sac Swimmer $seed"; done
}
queue | xargs -P 2 -L 1 bash -c 'run "$@"' _
