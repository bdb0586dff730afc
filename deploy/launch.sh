#!/usr/bin/env bash
# The main job: the multi-process pipeline (actors, model-trainer, weight-meta, learner over
# iceoryx2 shared memory) writing a run directory under runs/ (docs/design.md §7).
#   deploy/launch.sh [rewsac launch flags]          deploy/launch.sh --help
# Defaults: --algo rew-pe-sac --task HalfCheetah --steps 15000 on the `fast` preset (which gives
# PE-SAC and ReW-PE-SAC the model-based settings the Results use), one actor per core, sync
# mode. Ctrl-C stops every process cleanly; `deploy/launch.sh --resume DIR` continues.
# REWSAC_PROFILE=dev runs the debug build instead of the release one (the tests do).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
deploy/setup.sh
profile=${REWSAC_PROFILE:-release}
cargo build --profile "$profile" --quiet --workspace --bins
[[ $profile == dev ]] && out=debug || out=$profile
args=" $* "
defaults=()
if [[ $args != *" --resume "* && $args != *" --help "* && $args != *" -h "* ]]; then
    [[ $args == *" --algo "* ]] || defaults+=(--algo rew-pe-sac)
    [[ $args == *" --task "* ]] || defaults+=(--task HalfCheetah)
    [[ $args == *" --steps "* ]] || defaults+=(--steps 15000)
fi
if [[ $# -eq 0 ]]; then
    # Measured in docs/performance.md ("The main job").
    echo "launch: ReW-PE-SAC on HalfCheetah, 15 000 env steps: about 20 minutes on a 2-core machine, longer on slower CPUs"
fi
exec "target/$out/rewsac" launch "${defaults[@]}" "$@"
