#!/usr/bin/env bash
# The main job: train in one process and write a run directory under runs/ (DESIGN.md §7).
#   deploy/launch.sh [rewsac train flags]
# Defaults: --algo sac --task HalfCheetah --preset fast (100 000 env steps). SAC is the
# algorithm that runs today; the default becomes rew-pe-sac on the multi-process pipeline
# when its issues land. Ctrl-C checkpoints; `rewsac train --resume RUN_DIR` continues.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
deploy/setup.sh
cargo build --release --quiet -p rewsac-deploy
defaults=()
[[ " $* " == *" --algo "* || " $* " == *" --resume "* ]] || defaults+=(--algo sac)
[[ " $* " == *" --task "* || " $* " == *" --resume "* ]] || defaults+=(--task HalfCheetah)
exec target/release/rewsac train "${defaults[@]}" "$@"
