"""Argument checks shared by the public constructors and functions of the core.

Each raises :class:`~manip_planner.exceptions.InvalidInputError` naming the field and
the value, never an ``assert``.
"""

from __future__ import annotations

import math

import numpy as np

from manip_planner.exceptions import InvalidInputError

__all__ = ["check_vector", "check_positive", "check_array"]


def check_vector(field: str, value, size: int) -> np.ndarray:
    """Return ``value`` as a finite float vector of length ``size`` or raise.

    Raises
    ------
    InvalidInputError
        Naming ``field`` when the length is wrong or an entry is NaN or inf.
    """
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(field, value, f"not a numeric vector ({exc})") from None
    if arr.size != size:
        raise InvalidInputError(field, value, f"expected {size} values, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(field, value, "contains NaN or inf")
    return arr


def check_positive(field: str, value, allow_zero: bool = False) -> float:
    """Return ``value`` as a finite float > 0 (>= 0 with ``allow_zero``) or raise.

    Booleans are rejected (``True`` is not a length or a standard deviation).
    """
    if isinstance(value, bool):
        raise InvalidInputError(field, value, "must be a number")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(field, value, "must be a number") from None
    if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        raise InvalidInputError(field, value, "must be finite and " + (">= 0" if allow_zero else "> 0"))
    return v


def check_array(field: str, value, ndim: int, read_only: bool = False) -> np.ndarray:
    """Return ``value`` as a finite float array (a copy) with ``ndim`` dimensions or raise.

    Parameters
    ----------
    read_only : bool
        Mark the returned copy read-only (for frozen dataclasses).
    """
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(field, value, f"not a numeric array ({exc})") from None
    if arr.ndim != ndim:
        raise InvalidInputError(field, value, f"expected a {ndim}-D array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(field, value, "contains NaN or inf")
    if read_only:
        arr.setflags(write=False)
    return arr
