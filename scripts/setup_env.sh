#!/usr/bin/env bash
# Idempotent set-up: creates .venv, installs the pinned wheels from PyPI, builds the
# manip_planner_msgs interfaces into the venv and the ROS packages with colcon.
# Re-running is cheap: each step is skipped when its inputs have not changed.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${MANIP_PLANNER_VENV:-$ROOT/.venv}"
PY="${PYTHON:-python3}"
cd "$ROOT"

stamp() { cat "$@" 2>/dev/null | sha256sum | cut -c1-16; }

if [ ! -x "$VENV/bin/python" ]; then
  echo "[setup] creating $VENV"
  "$PY" -m venv "$VENV"
fi
REQ_STAMP="$(stamp requirements.txt requirements-dev.txt)"
if [ "$(cat "$VENV/.req_stamp" 2>/dev/null)" != "$REQ_STAMP" ]; then
  echo "[setup] installing pinned requirements"
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r requirements.txt -r requirements-dev.txt
  echo "$REQ_STAMP" > "$VENV/.req_stamp"
fi

if [ -x scripts/build_interfaces.sh ]; then
  bash scripts/build_interfaces.sh "$VENV"
fi

PKG_STAMP="$(stamp setup.py setup.cfg package.xml)"
if [ "$(cat "$VENV/.pkg_stamp" 2>/dev/null)" != "$PKG_STAMP" ]; then
  echo "[setup] installing manip_planner (editable) into $VENV"
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
  echo "$PKG_STAMP" > "$VENV/.pkg_stamp"
fi
echo "[setup] ready: $VENV"
