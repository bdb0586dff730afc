#!/usr/bin/env bash
# Builds a Python venv with mbrl-lib 0.2.0 (Facebook Research's MBPO/PETS library), for
# deploy/peers/bench_mbrl_mbpo.py: the reference MBPO speed that rewsac's is compared against.
# Separate from deploy/peers/setup_peers.sh's venv because mbrl 0.2.0 needs Gymnasium 0.26.3
# and NumPy < 2. Same torch as there (2.15.0, CPU use; the PyPI wheel brings ~4 GB of CUDA
# libraries).
# Why these pins (every one is ==):
#   - mbrl==0.2.0 is installed with --no-deps: its metadata pins hydra-core==1.0.3 and
#     omegaconf<2.1, and hydra-core 1.0.x cannot be imported on Python 3.11 (its dataclasses have
#     mutable defaults, which 3.11 rejects); hydra-core 1.3 supports 3.11, so hydra-core 1.3.2 with
#     omegaconf 2.3.0 (the benchmark sets `_recursive_: false` on the configs mbrl instantiates,
#     which is hydra 1.0's behaviour). Its other requirements (jupyter, tensorboard, matplotlib, pytest,
#     sk-video) are not imported by MBPO and are left out, so `pip check` complains about them.
#   - gymnasium==0.26.3 is mbrl's own pin (HalfCheetah-v4 on the `mujoco` bindings; v2 needs
#     mujoco-py, v5 needs gymnasium >= 1.0); numpy==1.26.4 since gymnasium 0.26 uses np.bool8.
#   - mujoco==2.3.7: gymnasium 0.26.3 asks for mujoco==2.2, which has no Python 3.11 wheel; 2.3.7
#     is the last 2.x release and loads gymnasium 0.26.3's HalfCheetah XML.
# usage: setup_mbrl.sh [VENV_DIR]   (default: a folder outside the repo, $HOME/.cache/rewsac-mbrl)
# It needs a Python 3.11 as python3 (pyenv's 3.11.7 here): torch 2.15.0 has no 3.10 wheel.
set -euo pipefail
venv=${1:-$HOME/.cache/rewsac-mbrl}
if [ ! -x "$venv/bin/python" ]; then
  python3 -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' ||
    { echo "setup_mbrl.sh: python3 must be Python 3.11 (is $(python3 --version))" >&2; exit 1; }
  python3 -m venv "$venv"
fi
"$venv/bin/pip" install -q torch==2.15.0 setuptools==84.2.1
"$venv/bin/pip" install -q numpy==1.26.4 gymnasium==0.26.3 gymnasium-notices==0.0.1 \
  cloudpickle==3.1.3 mujoco==2.3.7 absl-py==2.5.1 glfw==2.11.1 PyOpenGL==4.0.0 \
  hydra-core==1.3.2 omegaconf==2.3.0 antlr4-python3-runtime==4.9.3 PyYAML==6.0.5 packaging==26.4 \
  termcolor==2.5.0 tqdm==4.67.1 imageio==2.37.0 pillow==13.0.0
"$venv/bin/pip" install -q --no-deps mbrl==0.2.0
"$venv/bin/python" -W ignore -c "
import gymnasium, mujoco, torch, hydra, omegaconf, importlib.metadata as md
import mbrl.algorithms.mbpo, mbrl.util.env
gymnasium.make('HalfCheetah-v4').reset(seed=0)
print('mbrl ready:', md.version('mbrl'), 'torch', torch.__version__, 'gymnasium', gymnasium.__version__,
      'mujoco', mujoco.__version__, 'hydra-core', hydra.__version__, 'omegaconf', omegaconf.__version__)"
echo "$venv/bin/python"
