#!/usr/bin/env bash
# One-time (idempotent) set-up of the workspace: a virtual environment with the
# pinned dependencies, then a colcon build. A second run checks two stamps and
# returns within seconds.
#
# The venv gets the runtime requirements (requirements.txt) and the
# development tools (requirements-dev.txt: pytest, fuzzing, linters).
# On a lab PC with the apt install of ROS 2 Jazzy (/opt/ros/jazzy exists) the
# venv is created with --system-site-packages on top of the sourced ROS, and
# only the pure-Python extras that apt does not ship (requirements-apt.txt)
# plus the development tools are installed into it.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
VENV="$ROOT/.venv"
ROS_APT=/opt/ros/jazzy

if [ -f "$ROS_APT/setup.bash" ]; then
  # shellcheck disable=SC1091
  set +u; . "$ROS_APT/setup.bash"; set -u
  REQS="$ROOT/requirements-apt.txt"
  VENV_FLAGS=--system-site-packages
else
  REQS="$ROOT/requirements.txt"
  VENV_FLAGS=
fi

DEV_REQS="$ROOT/requirements-dev.txt"
want_env=$(cat "$REQS" "$DEV_REQS" requirements.lock 2>/dev/null | sha256sum | cut -c1-16)
if [ ! -f "$VENV/.stamp-$want_env" ]; then
  echo "[setup] creating $VENV from $(basename "$REQS") and $(basename "$DEV_REQS")"
  rm -rf "$VENV"
  python3 -m venv $VENV_FLAGS "$VENV"
  if [ -z "$VENV_FLAGS" ] && [ -f requirements.lock ]; then
    "$VENV/bin/pip" install --quiet -r "$REQS" -r "$DEV_REQS" -c requirements.lock
  else
    "$VENV/bin/pip" install --quiet -r "$REQS" -r "$DEV_REQS"
  fi
  touch "$VENV/.stamp-$want_env"
fi

# The report test renders report.html in a real headless Chromium (Debian package
# chromium): installed here when missing and apt is usable (root), else the test
# names what is missing.
if ! command -v chromium >/dev/null 2>&1 && ! command -v chromium-browser >/dev/null 2>&1; then
  if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    echo "[setup] apt-get install chromium (the report's browser test)"
    apt-get update -qq >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
  else
    echo "[setup] chromium not found and apt not usable here: the report's browser test will fail until it is installed"
  fi
fi

# shellcheck disable=SC1091
. "$VENV/bin/activate"
# Rebuild when any package's metadata changes (setup.py, setup.cfg,
# package.xml, resources, shipped config); code edits need no rebuild because
# of --symlink-install.
want_build=$(find src -name setup.py -o -name setup.cfg -o -name package.xml \
               -o -path '*/resource/*' -o -path '*/config/*' | sort \
             | xargs cat | sha256sum | cut -c1-16)
if [ ! -f "$ROOT/install/.stamp-$want_build" ] || [ ! -f "$ROOT/install/setup.bash" ]; then
  echo "[setup] colcon build"
  rm -rf build install log
  colcon --log-base log build --symlink-install --base-paths src \
    --event-handlers console_cohesion- summary- >/dev/null
  touch "$ROOT/install/.stamp-$want_build"
fi

# Byte-compile the packages' sources (stale or missing .pyc only; a second run
# takes well under a second): with PYTHONDONTWRITEBYTECODE set, as on many CI
# machines, every process would otherwise compile them again at each start
# (0.3-0.4 s of a node's start-up, measured on gait_fusion_node).
python -m compileall -q -j 0 src bench tools test >/dev/null
