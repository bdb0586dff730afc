#!/usr/bin/env bash
# Installs what rewsac needs that a fresh machine lacks, into git-ignored folders of this repo:
#   .deps/mujoco/lib/libmujoco.so.3.17.0 (+ libmujoco.so link)  from the PyPI wheel mujoco==3.17.0
#   .deps/run-deploy-setup.sh -> mujoco/lib                     the folder .cargo/config.toml names
#   .deps/mujoco/include/                                        MuJoCo headers from the same wheel
#   .deps/mujoco/assets/*.xml                                    Gymnasium 1.4.0's MJCF assets
#   .deps/venv/                                                  Python venv: gymnasium[mujoco]==1.4.0, mujoco==3.17.0
#                                                                (the reference for the parity tests),
#                                                                tensorboard==2.22.0 with protobuf==7.37.1
#                                                                (the reader of deploy/tests/tensorboard.rs)
#   .deps/fonts/DejaVuSans.ttf                                   the font of `rewsac report`'s figures
#                                                                (Debian's fonts-dejavu-core)
# Idempotent: prints nothing and exits 0 when everything is already in place.
# usage: deploy/setup.sh [--quiet]
set -euo pipefail

MUJOCO_VERSION=3.17.0
GYMNASIUM_VERSION=1.4.0
# TensorBoard's reader for the event-file test, and protobuf pinned beside it: tensorboard
# bounds protobuf only from below.
TENSORBOARD_VERSION=2.22.0
PROTOBUF_VERSION=7.37.1
root=$(cd "$(dirname "$0")/.." && pwd)
deps="$root/.deps"
mj="$deps/mujoco"
venv="$deps/venv"
stamp_mj="$mj/.installed-$MUJOCO_VERSION-gym-$GYMNASIUM_VERSION"
stamp_venv="$venv/.installed-$MUJOCO_VERSION-gym-$GYMNASIUM_VERSION-tb-$TENSORBOARD_VERSION-pb-$PROTOBUF_VERSION"
font="$deps/fonts/DejaVuSans.ttf"

say() { echo "setup: $*" >&2; }
need() { command -v "$1" >/dev/null 2>&1 || { say "'$1' is missing: $2"; exit 1; }; }

if [ -f "$stamp_mj" ] && [ -f "$stamp_venv" ] && [ -e "$deps/run-deploy-setup.sh/libmujoco.so" ] && [ -f "$font" ]; then
  exit 0
fi

need python3 "install Python 3 (Debian: apt-get install python3 python3-venv)"
if ! python3 -c 'import ensurepip, venv' >/dev/null 2>&1; then
  say "python3 has no venv/ensurepip module; installing python3-venv"
  need apt-get "install the python3-venv package by hand"
  apt-get update -qq && apt-get install -y -qq python3-venv >/dev/null
fi

mkdir -p "$deps"
wheels="$deps/wheels"

if [ ! -f "$stamp_mj" ]; then
  say "fetching the MuJoCo $MUJOCO_VERSION and Gymnasium $GYMNASIUM_VERSION wheels"
  mkdir -p "$wheels"
  python3 -m pip download -q --disable-pip-version-check --no-deps \
    "mujoco==$MUJOCO_VERSION" "gymnasium==$GYMNASIUM_VERSION" -d "$wheels"
  tmp=$(mktemp -d "$deps/unpack.XXXXXX")
  trap 'rm -rf "$tmp"' EXIT
  python3 - "$wheels" "$tmp" "$MUJOCO_VERSION" "$GYMNASIUM_VERSION" <<'PY'
import glob, sys, zipfile
wheels, out, mjv, gymv = sys.argv[1:]
for pattern, dest in ((f"mujoco-{mjv}-*.whl", "mj"), (f"gymnasium-{gymv}-*.whl", "gym")):
    found = glob.glob(f"{wheels}/{pattern}")
    if not found:
        sys.exit(f"setup: no wheel matching {pattern} in {wheels}")
    zipfile.ZipFile(found[0]).extractall(f"{out}/{dest}")
PY
  rm -rf "$mj"
  mkdir -p "$mj/lib" "$mj/assets"
  cp "$tmp/mj/mujoco/libmujoco.so.$MUJOCO_VERSION" "$mj/lib/"
  ln -sf "libmujoco.so.$MUJOCO_VERSION" "$mj/lib/libmujoco.so"
  if [ -d "$tmp/mj/mujoco/include" ]; then
    cp -r "$tmp/mj/mujoco/include" "$mj/include"
  fi
  cp "$tmp/gym/gymnasium/envs/mujoco/assets/"*.xml "$mj/assets/"
  rm -rf "$tmp"
  trap - EXIT
  touch "$stamp_mj"
  say "MuJoCo $MUJOCO_VERSION library and Gymnasium assets in $mj"
fi

ln -sfn mujoco/lib "$deps/run-deploy-setup.sh"

if [ ! -f "$stamp_venv" ]; then
  say "creating the venv in $venv (gymnasium[mujoco]==$GYMNASIUM_VERSION, mujoco==$MUJOCO_VERSION, tensorboard==$TENSORBOARD_VERSION)"
  rm -rf "$venv"
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q --disable-pip-version-check --find-links "$wheels" \
    "gymnasium[mujoco]==$GYMNASIUM_VERSION" "mujoco==$MUJOCO_VERSION" \
    "tensorboard==$TENSORBOARD_VERSION" "protobuf==$PROTOBUF_VERSION"
  "$venv/bin/python" -c "import gymnasium, mujoco; assert mujoco.__version__ == '$MUJOCO_VERSION', mujoco.__version__"
  "$venv/bin/python" -c "import tensorboard; from tensorboard.backend.event_processing import event_accumulator, event_file_loader; assert tensorboard.__version__ == '$TENSORBOARD_VERSION', tensorboard.__version__"
  touch "$stamp_venv"
  say "venv ready"
fi

if [ ! -f "$font" ]; then
  mkdir -p "$(dirname "$font")"
  system=/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf
  if [ -f "$system" ]; then
    cp "$system" "$font"
  else
    need apt-get "install Debian's fonts-dejavu-core by hand (the figures of rewsac report use DejaVu Sans)"
    need dpkg-deb "install Debian's fonts-dejavu-core by hand (the figures of rewsac report use DejaVu Sans)"
    tmp=$(mktemp -d "$deps/fonts.XXXXXX")
    trap 'rm -rf "$tmp"' EXIT
    (cd "$tmp" && { apt-get download fonts-dejavu-core >/dev/null 2>&1 ||
      { apt-get update -qq && apt-get download fonts-dejavu-core >/dev/null; }; })
    dpkg-deb -x "$tmp"/fonts-dejavu-core_*.deb "$tmp/unpacked"
    cp "$tmp/unpacked/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf" "$font"
    rm -rf "$tmp"
    trap - EXIT
  fi
  say "DejaVu Sans for the figures in $(dirname "$font")"
fi
