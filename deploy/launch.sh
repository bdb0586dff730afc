#!/usr/bin/env bash
# The main job: the multi-process pipeline (actors, model-trainer, weight-meta, learner over
# iceoryx2 shared memory) writing a run directory under runs/ (docs/design.md §7).
#   deploy/launch.sh [rewsac launch flags]
# Defaults: --algo rew-pe-sac --task HalfCheetah --preset fast (100 000 env steps), one actor
# per core, sync mode. Ctrl-C stops every process cleanly.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
deploy/setup.sh
cargo build --release --quiet --workspace --bins
defaults=()
[[ " $* " == *" --algo "* ]] || defaults+=(--algo rew-pe-sac)
[[ " $* " == *" --task "* ]] || defaults+=(--task HalfCheetah)
exec target/release/rewsac launch "${defaults[@]}" "$@"
