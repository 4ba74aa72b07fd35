"""Exit codes and the JSON output of ``manip-plan`` (shared by :mod:`manip_planner.cli.main` and the
subcommands, which import it instead of the entry module: ``python -m manip_planner.cli.main``
then compiles that module once)."""

from __future__ import annotations

import json
import math
import sys

__all__ = ["EXIT_OK", "EXIT_FAILURE", "EXIT_INVALID", "emit", "finite"]

EXIT_OK, EXIT_FAILURE, EXIT_INVALID = 0, 1, 2


def emit(obj: dict, want_json: bool) -> None:
    """Print ``obj`` as one JSON object on stdout (``want_json``), else ``status: message`` on stderr."""
    if want_json:
        try:  # the common case, all numbers finite: no walk over the payload
            text = json.dumps(obj, allow_nan=False)
        except ValueError:
            text = json.dumps(finite(obj))
        print(text)
    else:
        print(f"{obj.get('status')}: {obj.get('message')}", file=sys.stderr)


def finite(obj):
    """JSON has no NaN/inf: replace them by null."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v) for v in obj]
    return obj
