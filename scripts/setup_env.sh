#!/usr/bin/env bash
# Idempotent set-up: creates .venv, installs the pinned wheels from PyPI, builds the
# manip_planner_msgs interfaces (and, when no control_msgs is importable, the
# FollowJointTrajectory subset of control_msgs in third_party/) into the venv and the ROS
# packages with colcon.
# Re-running is cheap: each step is skipped when its inputs have not changed.
#
# Usage: bash scripts/setup_env.sh [--colcon-only]
#   --colcon-only   run only the colcon step (used by the ROS test fixtures; the venv
#                   must already be set up).
# Environment: MANIP_PLANNER_VENV (default <repo>/.venv), PYTHON (default python3).
#
# The colcon step builds the ament_python package manip_planner into <repo>/build,
# <repo>/install and <repo>/log with AMENT_PREFIX_PATH=<venv>, giving
# install/manip_planner/lib/manip_planner/<exe> and the ament index marker: what
# `ros2 run manip_planner <exe>` looks up (with AMENT_PREFIX_PATH=install/manip_planner:<venv>).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${MANIP_PLANNER_VENV:-$ROOT/.venv}"
PY="${PYTHON:-python3}"
ONLY_COLCON=0
case "${1:-}" in
  "") ;;
  --colcon-only) ONLY_COLCON=1 ;;
  *) echo "usage: $0 [--colcon-only]" >&2; exit 2 ;;
esac
cd "$ROOT"

stamp() { cat "$@" 2>/dev/null | sha256sum | cut -c1-16; }

if [ "$ONLY_COLCON" = 0 ]; then
if [ ! -x "$VENV/bin/python" ]; then
  echo "[setup] creating $VENV"
  "$PY" -m venv "$VENV"
fi
REQ_STAMP="$(stamp requirements.txt requirements-dev.txt requirements-build.txt)"
if [ "$(cat "$VENV/.req_stamp" 2>/dev/null)" != "$REQ_STAMP" ]; then
  echo "[setup] installing pinned requirements"
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check \
    -r requirements.txt -r requirements-dev.txt -r requirements-build.txt
  echo "$REQ_STAMP" > "$VENV/.req_stamp"
fi

if [ -x scripts/build_interfaces.sh ]; then
  bash scripts/build_interfaces.sh "$VENV"
  # control_msgs (FollowJointTrajectory) is not a wheel: build the upstream definitions of
  # third_party/control_msgs into the venv, unless a control_msgs (e.g. a ROS installation's)
  # is importable already. Ours is recognised by the README it installs.
  if [ -f "$VENV/share/control_msgs/README.md" ] \
     || ! (cd / && "$VENV/bin/python" -c "import control_msgs.action" >/dev/null 2>&1); then
    bash scripts/build_interfaces.sh "$VENV" third_party/control_msgs
  else
    echo "[setup] control_msgs importable: third_party/control_msgs not built"
  fi
fi

PKG_STAMP="$(stamp setup.py setup.cfg package.xml)"
if [ "$(cat "$VENV/.pkg_stamp" 2>/dev/null)" != "$PKG_STAMP" ]; then
  echo "[setup] installing manip_planner (editable) into $VENV"
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
  echo "$PKG_STAMP" > "$VENV/.pkg_stamp"
fi
# Bytecode for the editable source tree, as an installed package has it (the environment may
# set PYTHONDONTWRITEBYTECODE, and then every process would compile the sources again);
# compileall skips what is up to date.
"$VENV/bin/python" -m compileall -q -j 0 "$ROOT/manip_planner" "$ROOT/msg_adapters" > /dev/null
# setup.cfg puts the console scripts under lib/manip_planner (where ros2 run looks);
# link the command-line tool onto the venv's PATH as well.
ln -sf "$VENV/lib/manip_planner/manip-plan" "$VENV/bin/manip-plan"
fi

# colcon build of the ament_python package. Only the repo root is a base path: colcon does
# not descend into a package's folder, so manip_planner_msgs (built above) is not rebuilt.
# Skipped when the sources, the venv and the installed executables are unchanged.
colcon_stamp() {
  {
    find manip_planner msg_adapters resource config launch -type f \
      ! -path '*/__pycache__/*' ! -name '*.pyc' 2>/dev/null | LC_ALL=C sort | while read -r f; do
      printf '%s\n' "$f"; cat "$f"
    done
    cat setup.py setup.cfg package.xml
    echo "$VENV"
  } | sha256sum | cut -c1-16
}
COLCON_STAMP="$(colcon_stamp)"
COLCON_STAMP_FILE="$ROOT/build/.manip_planner_colcon_stamp"
if [ "$(cat "$COLCON_STAMP_FILE" 2>/dev/null)" != "$COLCON_STAMP" ] \
   || [ ! -f install/manip_planner/share/ament_index/resource_index/packages/manip_planner ] \
   || [ ! -x install/manip_planner/lib/manip_planner/sim_arm ]; then
  echo "[setup] colcon build of manip_planner into $ROOT/install"
  if [ ! -x "$VENV/bin/colcon" ]; then
    echo "[setup] error: $VENV/bin/colcon missing (run scripts/setup_env.sh without --colcon-only)" >&2
    exit 1
  fi
  rm -f "$COLCON_STAMP_FILE"
  # a fresh build and install of the package: colcon never removes installed modules whose
  # source moved or was deleted (they would stay importable from install/)
  rm -rf "$ROOT/build/manip_planner" "$ROOT/install/manip_planner"
  mkdir -p "$ROOT/log"
  if ! AMENT_PREFIX_PATH="$VENV" PATH="$VENV/bin:$PATH" "$VENV/bin/colcon" --log-base "$ROOT/log" build \
      --base-paths "$ROOT" --build-base "$ROOT/build" --install-base "$ROOT/install" \
      --packages-select manip_planner --event-handlers console_cohesion- summary- \
      > "$ROOT/log/colcon_build.out" 2>&1; then
    cat "$ROOT/log/colcon_build.out" >&2
    echo "[setup] error: colcon build failed" >&2
    exit 1
  fi
  echo "$COLCON_STAMP" > "$COLCON_STAMP_FILE"
fi
echo "[setup] ready: $VENV"
