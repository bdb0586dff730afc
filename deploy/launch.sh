#!/usr/bin/env bash
# The main job. Today: seeded random-policy episodes on a task, printing return and env steps/s
# (the training pipeline replaces this as its issues land).
#   deploy/launch.sh [--task NAME] [--seed S] [--episodes N]     defaults: HalfCheetah, seed 1, 1 episode
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
deploy/setup.sh
cargo build --release --quiet -p rewsac-deploy
exec target/release/rewsac rollout "$@"
