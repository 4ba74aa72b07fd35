#!/usr/bin/env bash
# The main job: sets everything up (idempotent), then starts the simulated UR10 and the
# planner node as separate ROS 2 processes, plans from a nearly singular start to the
# default goal, waits for the arm to arrive, compares with plain GPMP2 and leaves the
# MCAP run log and a PNG plot in ./output (or the directory given with --output).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup_env.sh"
cd "$ROOT"
export MPLBACKEND=Agg
exec .venv/bin/python -m manip_planner.ros.demo "$@"
