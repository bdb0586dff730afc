#!/usr/bin/env bash
# The main job: train in one process and write a run directory under runs/ (DESIGN.md §7).
#   deploy/launch.sh [rewsac train flags]
# Defaults: --algo rew-pe-sac --task HalfCheetah --preset fast (100 000 env steps), in one
# process until the multi-process pipeline lands. Ctrl-C checkpoints; `rewsac train --resume
# RUN_DIR` continues.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
deploy/setup.sh
cargo build --release --quiet -p rewsac-deploy
defaults=()
[[ " $* " == *" --algo "* || " $* " == *" --resume "* ]] || defaults+=(--algo rew-pe-sac)
[[ " $* " == *" --task "* || " $* " == *" --resume "* ]] || defaults+=(--task HalfCheetah)
exec target/release/rewsac train "${defaults[@]}" "$@"
