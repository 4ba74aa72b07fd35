"""Argument checks and noise models shared by the factor constructors (private)."""

from __future__ import annotations

import gtsam
import numpy as np

from manip_planner.exceptions import InvalidInputError
from manip_planner.trajectory.gp import GPInterpolator
from manip_planner.validation import check_positive  # noqa: F401  (re-exported for the factor modules)

_KEY_LIMIT = 2**64


def check_key(field: str, key) -> int:
    """A gtsam key: an integer in [0, 2^64)."""
    if isinstance(key, bool) or not isinstance(key, (int, np.integer)) or not 0 <= int(key) < _KEY_LIMIT:
        raise InvalidInputError(field, key, "must be a gtsam key (integer in [0, 2^64), e.g. gtsam.symbol('x', i))")
    return int(key)


def check_n(n) -> int:
    """Number of joints: an integer >= 1."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InvalidInputError("n", n, "number of joints must be an integer >= 1")
    return int(n)


def check_distinct_keys(key_i: int, key_j: int) -> None:
    if key_i == key_j:
        raise InvalidInputError("key_j", key_j, "must differ from key_i")


def check_sigmas(field: str, sigma, size: int) -> np.ndarray:
    """Standard deviations as a vector of shape (size,): a scalar is broadcast; each > 0, finite."""
    try:
        arr = np.asarray(sigma, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidInputError(field, sigma, "must be a positive number or vector") from None
    if arr.size == 1:
        arr = np.full(size, arr[0])
    elif arr.size != size:
        raise InvalidInputError(field, sigma, f"expected a scalar or {size} values, got {arr.size}")
    if not np.all(np.isfinite(arr)) or not np.all(arr > 0.0):
        raise InvalidInputError(field, sigma, "every entry must be finite and > 0")
    return arr


def check_callable(field: str, fn, optional: bool = False):
    if fn is None and optional:
        return None
    if not callable(fn):
        raise InvalidInputError(field, fn, "must be callable")
    return fn


def check_interpolator(interpolator) -> GPInterpolator:
    if not isinstance(interpolator, GPInterpolator):
        raise InvalidInputError("interpolator", interpolator, "must be a manip_planner.trajectory.gp.GPInterpolator")
    return interpolator


def noise_model(sigmas: np.ndarray) -> gtsam.noiseModel.Base:
    """Isotropic noise when every sigma is equal, else diagonal."""
    if np.all(sigmas == sigmas[0]):
        return gtsam.noiseModel.Isotropic.Sigma(int(sigmas.size), float(sigmas[0]))
    return gtsam.noiseModel.Diagonal.Sigmas(np.asarray(sigmas, dtype=float))
