#!/usr/bin/env bash
# Full test suite: sets everything up (idempotent), then runs pytest.
# Extra arguments are passed to pytest. "No tests collected" (exit 5) is a failure.
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup_env.sh" || { echo "set-up failed" >&2; exit 1; }
cd "$ROOT"
export MPLBACKEND=Agg
.venv/bin/ruff check . || { echo "ruff check failed" >&2; exit 1; }
.venv/bin/ruff format --check . || { echo "ruff format --check failed (run .venv/bin/ruff format .)" >&2; exit 1; }
.venv/bin/python -m pytest -q -p no:cacheprovider "$@" test
rc=$?
if [ "$rc" -eq 5 ]; then
  echo "pytest collected no tests: failing" >&2
  exit 1
fi
exit "$rc"
