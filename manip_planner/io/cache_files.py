"""Small JSON files in the user's cache directory: per-robot work kept across processes.

The caches of :mod:`manip_planner.io.lambda_cache` (lambda_max) and
:mod:`manip_planner.io.self_collision_cache` (the checked self-collision pairs) keep one
file per key in ``$XDG_CACHE_HOME/manip_planner`` (default ``~/.cache/manip_planner``).
Each entry holds its format version and its key; :func:`read_entry` returns it only when
both match. A missing, unreadable or corrupted file is never an error (the caller computes
the value again and rewrites the file); :func:`write_entry` writes atomically (a temporary
file renamed over the old one) and skips a directory that cannot be written.
``MANIP_PLANNER_NO_CACHE=1`` (:data:`NO_CACHE_ENV`) turns the file caches off.
"""

from __future__ import annotations

import json
import os
import pathlib
from typing import Optional

__all__ = ["cache_directory", "cache_disabled", "read_entry", "write_entry", "log_debug", "NO_CACHE_ENV"]

#: Environment variable that disables the file caches when set to 1/true/yes.
NO_CACHE_ENV = "MANIP_PLANNER_NO_CACHE"


def log_debug(logger: str, message: str, *args) -> None:
    """``logging.getLogger(logger).debug(message, *args)``; logging is imported only when a
    cache problem is logged (a one-shot command that hits its caches never imports it)."""
    import logging

    logging.getLogger(logger).debug(message, *args)


def cache_directory() -> pathlib.Path:
    """``$XDG_CACHE_HOME/manip_planner`` (an absolute XDG_CACHE_HOME only), else ``~/.cache/manip_planner``."""
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = pathlib.Path(xdg) if xdg and os.path.isabs(xdg) else pathlib.Path.home() / ".cache"
    return base / "manip_planner"


def cache_disabled() -> bool:
    """True when :data:`NO_CACHE_ENV` is set to 1, true or yes."""
    return os.environ.get(NO_CACHE_ENV, "").strip().lower() in ("1", "true", "yes")


def read_entry(path: pathlib.Path, key: str, format_version: int) -> Optional[dict]:
    """The JSON mapping in ``path`` when its ``format`` and ``key`` match, else None (never raises)."""
    try:
        with open(path, encoding="utf-8") as fh:
            entry = json.load(fh)
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as exc:
        log_debug(__name__, "cache file %s unreadable (%s): computing again", path, exc)
        return None
    if not isinstance(entry, dict) or entry.get("format") != format_version or entry.get("key") != key:
        log_debug(__name__, "cache file %s does not match (format or key): computing again", path)
        return None
    return entry


def write_entry(path: pathlib.Path, entry: dict) -> None:
    """Write ``entry`` as JSON to ``path`` atomically; errors are logged (debug) and skipped."""
    import tempfile  # only when writing (it imports random, hashlib, ...)

    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}-", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(entry, fh)
        os.replace(tmp, path)
        tmp = None
    except OSError as exc:
        log_debug(__name__, "cache file %s not written (%s)", path, exc)
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
