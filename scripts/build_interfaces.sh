#!/usr/bin/env bash
# Build an interfaces package (ament_cmake + rosidl) into a venv: manip_planner_msgs by default.
#
# Usage: bash scripts/build_interfaces.sh VENV [PACKAGE_DIR]
#   PACKAGE_DIR  default <repo>/manip_planner_msgs; scripts/setup_env.sh also passes
#                <repo>/third_party/control_msgs when no control_msgs is importable.
#
# The venv is the ament prefix (the PyPI ROS 2 wheels install into <venv>/share, <venv>/lib
# and site-packages), so the package is configured, built and installed with plain cmake:
#   cmake -S manip_planner_msgs -B build/manip_planner_msgs \
#         -DCMAKE_PREFIX_PATH=VENV -DCMAKE_INSTALL_PREFIX=VENV -DPython3_EXECUTABLE=VENV/bin/python
# The build packages (requirements-build.txt) must already be installed in the venv.
#
# Idempotent: skipped when the hash of srv/, msg/, action/, CMakeLists.txt and package.xml
# equals the one recorded at the last successful build (VENV/.msgs_stamp for
# manip_planner_msgs, VENV/.<package>_stamp for another) and the generated modules import.
#
# The wheels' CMake export files hard-code the paths of the machine that built them
# (/opt/python/cp311-cp311/include/python3.11 and .../lib/python3.11/site-packages, for
# Python.h and numpy's headers); they are rewritten to this venv's include dir and
# site-packages before configuring (also idempotent).
set -euo pipefail

if [ $# -lt 1 ] || [ $# -gt 2 ]; then
  echo "usage: $0 VENV [PACKAGE_DIR]" >&2
  exit 2
fi
VENV="$(cd "$1" && pwd)"
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PKG="$(cd "${2:-$ROOT/manip_planner_msgs}" && pwd)"
NAME="$(basename "$PKG")"
BUILD="$ROOT/build/$NAME"
PY="$VENV/bin/python"
if [ "$NAME" = manip_planner_msgs ]; then STAMP_FILE="$VENV/.msgs_stamp"; else STAMP_FILE="$VENV/.${NAME}_stamp"; fi

log() { echo "[build_interfaces] $*"; }
die() { echo "[build_interfaces] error: $*" >&2; exit 1; }

[ -x "$PY" ] || die "$PY not found: create the venv first (scripts/setup_env.sh)"
[ -f "$PKG/package.xml" ] || die "$PKG/package.xml not found"

# Hash of the interface sources, in a stable file order, plus the install prefix.
msgs_hash() {
  (
    cd "$PKG"
    { find srv msg action -type f \( -name '*.srv' -o -name '*.msg' -o -name '*.action' \) 2>/dev/null | LC_ALL=C sort
      echo CMakeLists.txt; echo package.xml; } | while read -r f; do
      printf '%s\n' "$f"; cat "$f"
    done
    echo "$VENV"
  ) | sha256sum | cut -c1-16
}

# The generated modules must import from outside the source tree (the source folder would
# otherwise shadow it as a namespace package), and one interface of each kind must be
# constructible (its type support loads).
module_imports() {
  local code="" kind file type
  for kind in msg srv action; do
    file="$(find "$PKG/$kind" -maxdepth 1 -name "*.$kind" 2>/dev/null | LC_ALL=C sort | head -n 1)"
    [ -n "$file" ] || continue
    type="$(basename "$file" ".$kind")"
    case "$kind" in
      msg) code="$code; from $NAME.msg import $type; $type()" ;;
      srv) code="$code; from $NAME.srv import $type; $type.Request()" ;;
      action) code="$code; from $NAME.action import $type; $type.Goal()" ;;
    esac
  done
  (cd / && "$PY" -c "${code#; }" >/dev/null 2>&1)
}

HASH="$(msgs_hash)"
if [ "$(cat "$STAMP_FILE" 2>/dev/null)" = "$HASH" ] && module_imports; then
  log "$NAME up to date ($HASH)"
  exit 0
fi

command -v cmake >/dev/null || die "cmake not found (Debian: apt-get install cmake g++)"
command -v c++ >/dev/null || command -v g++ >/dev/null || die "no C++ compiler (Debian: apt-get install g++)"
for pkg in ament_cmake rosidl_default_generators python_cmake_module; do
  [ -d "$VENV/share/$pkg/cmake" ] || \
    die "$VENV/share/$pkg missing: install requirements-build.txt into the venv first"
done
"$PY" -c "import catkin_pkg, ament_package" 2>/dev/null || \
  die "catkin_pkg / ament_package not importable: install requirements-build.txt into the venv first"

PY_INCLUDE="$("$PY" -c "import sysconfig; print(sysconfig.get_paths()['include'])")"
PY_SITE="$("$PY" -c "import sysconfig; print(sysconfig.get_paths()['purelib'])")"
[ -f "$PY_INCLUDE/Python.h" ] || die "Python.h not found in $PY_INCLUDE (install the Python development headers)"

# Rewrite the wheel-build paths in the CMake export files (only the files that contain them):
# /opt/python/cpXY-cpXY/include/pythonX.Y -> this venv's include dir,
# /opt/python/cpXY-cpXY/lib/pythonX.Y/site-packages -> this venv's site-packages.
WHEEL_ROOT='/opt/python/cp3[0-9]+-cp3[0-9]+'
mapfile -t CMAKE_FILES < <(grep -l -E "$WHEEL_ROOT" "$VENV"/share/*/cmake/*.cmake 2>/dev/null || true)
if [ "${#CMAKE_FILES[@]}" -gt 0 ]; then
  log "rewriting wheel build paths in ${#CMAKE_FILES[@]} CMake files"
  sed -i -E \
    -e "s#$WHEEL_ROOT/include/python3\.[0-9]+#$PY_INCLUDE#g" \
    -e "s#$WHEEL_ROOT/lib/python3\.[0-9]+/site-packages#$PY_SITE#g" "${CMAKE_FILES[@]}"
fi
if grep -l -E "$WHEEL_ROOT" "$VENV"/share/*/cmake/*.cmake >/dev/null 2>&1; then
  die "unexpected /opt/python/... paths remain in $VENV/share/*/cmake/*.cmake (grep -lE '$WHEEL_ROOT')"
fi

log "building $NAME into $VENV"
rm -rf "$BUILD"
mkdir -p "$BUILD"
BUILD_LOG="$BUILD/build.log"
export PATH="$VENV/bin:$PATH"
export AMENT_PREFIX_PATH="$VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$VENV"
JOBS="$(nproc 2>/dev/null || echo 2)"
if ! {
  cmake -S "$PKG" -B "$BUILD" \
    -DCMAKE_PREFIX_PATH="$VENV" -DCMAKE_INSTALL_PREFIX="$VENV" \
    -DPython3_EXECUTABLE="$PY" -DBUILD_TESTING=OFF -DCMAKE_BUILD_TYPE=Release &&
  cmake --build "$BUILD" -j "$JOBS" &&
  cmake --install "$BUILD"
} >"$BUILD_LOG" 2>&1; then
  tail -n 40 "$BUILD_LOG" >&2
  die "cmake build failed; full log: $BUILD_LOG"
fi

module_imports || die "$NAME was installed but does not import; see $BUILD_LOG"
echo "$HASH" > "$STAMP_FILE"
log "$NAME installed ($HASH)"
