r"""Joint position and velocity limit factors: GPMP2-style hinges (METHOD.md section 5).

For the state ``x = [q; qd]`` (rad, rad/s) and the bounds
``lo = [lower; -vmax]``, ``hi = [upper; vmax]`` (shape (2n,)) the residual is, entry
by entry::

    e = max(0, x - hi) + max(0, lo - x)

zero inside ``[lo, hi]``, the distance to the violated bound outside, continuous, and
never negative. Its Jacobian is ``diag(g)`` with ``g = +1`` above ``hi``, ``-1``
below ``lo`` and 0 inside (0 on the bound itself).

The caller passes bounds already shrunk by its safety margin. An infinite bound
(``np.inf`` in ``upper`` or ``vmax``, ``-np.inf`` in ``lower``) disables that side.

Acceleration limits (METHOD.md section 9): within an interval of the constant-velocity
GP the mean is a cubic, so its acceleration is *linear* in time and in the two support
states; its extreme values over the interval are at the two ends, ``s = 0`` and ``s = 1``::

    a_start = (6 (q_j - q_i) - 4 dt qd_i - 2 dt qd_j) / dt^2
    a_end   = (6 (q_i - q_j) + 2 dt qd_i + 4 dt qd_j) / dt^2

:func:`acceleration_limit_factor` is the hinge of ``[a_start; a_end]`` against
``+-amax``: zero exactly when the acceleration of the whole continuous interval is within
the limits.
"""

from __future__ import annotations

from functools import lru_cache, partial
from typing import Tuple

import gtsam
import numpy as np

from manip_planner.exceptions import InvalidInputError
from manip_planner.factors._common import check_distinct_keys, check_interpolator, check_key, check_sigmas, noise_model
from manip_planner.trajectory.gp import GPInterpolator

__all__ = ["limit_factor", "interpolated_limit_factor", "acceleration_rows", "acceleration_limit_factor"]


def _bounds(lower, upper, vmax) -> Tuple[np.ndarray, np.ndarray]:
    """Validated ``(lo, hi)``, shape (2n,) each."""
    arrays = []
    for field, value in (("lower", lower), ("upper", upper)):
        try:
            arr = np.asarray(value, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise InvalidInputError(field, value, "must be a numeric vector (rad)") from None
        if arr.size < 1 or np.any(np.isnan(arr)):
            raise InvalidInputError(field, value, "must be a non-empty vector without NaN (rad)")
        arrays.append(arr)
    lo_q, hi_q = arrays
    n = lo_q.size
    if hi_q.size != n:
        raise InvalidInputError("upper", upper, f"expected {n} values like lower, got {hi_q.size}")
    if not np.all(lo_q < hi_q):
        raise InvalidInputError("upper", upper, "every entry must exceed the matching lower bound")
    try:
        v = np.asarray(vmax, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidInputError("vmax", vmax, "must be a positive number or vector (rad/s)") from None
    if v.size == 1:
        v = np.full(n, v[0])
    if v.size != n or np.any(np.isnan(v)) or not np.all(v > 0.0):
        raise InvalidInputError("vmax", vmax, f"must be a positive scalar or {n} positive values (rad/s)")
    lo = np.concatenate([lo_q, -v])
    hi = np.concatenate([hi_q, v])
    lo.setflags(write=False)
    hi.setflags(write=False)
    return lo, hi


def _hinge(x: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """Hinge ``e`` and its slope ``g`` (same shape as x); the excess over the bounds is x - clip(x)."""
    excess = x - np.clip(x, lo, hi)
    return np.abs(excess), np.sign(excess)


def _support_error(
    key: int, lo: np.ndarray, hi: np.ndarray, this: gtsam.CustomFactor, values: gtsam.Values, H
) -> np.ndarray:
    e, g = _hinge(values.atVector(key), lo, hi)
    if H is not None:
        H[0] = np.diag(g)
    return e


def limit_factor(key: int, lower, upper, vmax, sigma) -> gtsam.CustomFactor:
    r"""Position and velocity limits at one support state.

    Residual ``e = max(0, x_i - hi) + max(0, lo - x_i)``, shape (2n,) (rad; rad/s),
    with ``lo = [lower; -vmax]``, ``hi = [upper; vmax]``.

    Parameters
    ----------
    key : int
        Key of ``x_i = [q_i; qd_i]``, shape (2n,).
    lower, upper : array_like
        Shape (n,): position bounds, rad, ``lower < upper`` (already shrunk by the margin).
    vmax : float or array_like
        Speed bound, rad/s, scalar or shape (n,), > 0.
    sigma : float or array_like
        Standard deviation, scalar or shape (2n,) (rad for the first n entries, rad/s
        for the last n).

    Returns
    -------
    gtsam.CustomFactor
        Jacobian ``diag(g)``, shape (2n, 2n), ``g`` in {-1, 0, +1}.
    """
    key = check_key("key", key)
    lo, hi = _bounds(lower, upper, vmax)
    noise = noise_model(check_sigmas("sigma", sigma, lo.size))
    return gtsam.CustomFactor(noise, [key], partial(_support_error, key, lo, hi))


def _interpolated_error(
    key_i: int,
    key_j: int,
    interpolator: GPInterpolator,
    lo: np.ndarray,
    hi: np.ndarray,
    this: gtsam.CustomFactor,
    values: gtsam.Values,
    H,
) -> np.ndarray:
    X = interpolator.interpolate(values.atVector(key_i), values.atVector(key_j))
    E, G = _hinge(X, lo, hi)
    if H is not None:
        m, d = X.shape
        # de_k/dx_i = diag(g_k) Lambda(tau_k): scale the rows of each Lambda_k.
        H[0] = (G[:, :, None] * interpolator.Lambdas).reshape(m * d, d)
        H[1] = (G[:, :, None] * interpolator.Psis).reshape(m * d, d)
    return E.reshape(-1)


def interpolated_limit_factor(
    key_i: int, key_j: int, interpolator: GPInterpolator, lower, upper, vmax, sigma
) -> gtsam.CustomFactor:
    r"""Position and velocity limits at the GP-interpolated states of one interval.

    Residual: the hinge of :func:`limit_factor` at every ``x(tau_k) = Lambda_k x_i +
    Psi_k x_j``, stacked state by state, shape (n_interp * 2n,).

    Parameters
    ----------
    key_i, key_j : int
        Keys of the interval's support states, shape (2n,) each.
    interpolator : GPInterpolator
        Interpolation of the interval; ``interpolator.n`` must equal len(lower).
    lower, upper, vmax, sigma
        As in :func:`limit_factor` (``sigma`` scalar or shape (2n,), repeated for
        every interpolated state).

    Returns
    -------
    gtsam.CustomFactor
        Jacobians, shape (n_interp * 2n, 2n) each: block k is ``diag(g_k) Lambda_k``
        for ``x_i`` and ``diag(g_k) Psi_k`` for ``x_j``.
    """
    key_i, key_j = check_key("key_i", key_i), check_key("key_j", key_j)
    check_distinct_keys(key_i, key_j)
    interpolator = check_interpolator(interpolator)
    lo, hi = _bounds(lower, upper, vmax)
    if lo.size != 2 * interpolator.n:
        raise InvalidInputError("lower", lower, f"expected {interpolator.n} values (the interpolator's n)")
    sigmas = np.tile(check_sigmas("sigma", sigma, lo.size), interpolator.n_interp)
    return gtsam.CustomFactor(
        noise_model(sigmas), [key_i, key_j], partial(_interpolated_error, key_i, key_j, interpolator, lo, hi)
    )


@lru_cache(maxsize=64)
def _acceleration_rows_cached(dt: float, n: int) -> Tuple[np.ndarray, np.ndarray]:
    eye = np.eye(n)
    a_first = np.kron(np.array([[-6.0 / dt**2, -4.0 / dt], [6.0 / dt**2, 2.0 / dt]]), eye)
    a_second = np.kron(np.array([[6.0 / dt**2, -2.0 / dt], [-6.0 / dt**2, 4.0 / dt]]), eye)
    a_first.setflags(write=False)
    a_second.setflags(write=False)
    return a_first, a_second


def acceleration_rows(dt: float, n: int) -> Tuple[np.ndarray, np.ndarray]:
    r"""Rows of the interval-end accelerations on the two support states.

    ``[a_start; a_end] = A_first x_i + A_second x_j`` with, in blocks of ``I_n``::

        A_first  = [[-6/dt^2, -4/dt], [ 6/dt^2, 2/dt]]
        A_second = [[ 6/dt^2, -2/dt], [-6/dt^2, 4/dt]]

    Parameters
    ----------
    dt : float
        Support interval, s (> 0).
    n : int
        Number of joints.

    Returns
    -------
    A_first, A_second : np.ndarray
        Shape (2n, 2n) each, rad/s^2 per rad and per rad/s (read-only, shared).
    """
    dt = float(dt)
    if not np.isfinite(dt) or dt <= 0.0:
        raise InvalidInputError("dt", dt, "must be finite and > 0 (s)")
    return _acceleration_rows_cached(dt, int(n))


def _acceleration_error(key_i, key_j, A_i, A_j, lo, hi, this, values, H) -> np.ndarray:
    z = A_i @ values.atVector(key_i) + A_j @ values.atVector(key_j)
    e, g = _hinge(z, lo, hi)
    if H is not None:
        H[0] = g[:, None] * A_i
        H[1] = g[:, None] * A_j
    return e


def acceleration_limit_factor(key_i: int, key_j: int, dt: float, amax, sigma) -> gtsam.CustomFactor:
    r"""Acceleration limits of the continuous GP mean over one interval (METHOD.md section 9).

    Residual ``e = max(0, z - amax) + max(0, -amax - z)``, ``z = [a_start; a_end]`` of
    :func:`acceleration_rows`, shape (2n,), rad/s^2.

    Parameters
    ----------
    key_i, key_j : int
        Keys of the interval's support states ``x_i``, ``x_j``, shape (2n,) each.
    dt : float
        Support interval, s.
    amax : array_like
        Shape (n,) (or scalar): acceleration bound, rad/s^2, > 0 (already shrunk by the
        margin); ``np.inf`` disables a joint.
    sigma : float or array_like
        Standard deviation, scalar or shape (2n,), rad/s^2.

    Returns
    -------
    gtsam.CustomFactor
        Jacobians ``diag(g) A_first`` and ``diag(g) A_second``, shape (2n, 2n) each.
    """
    key_i, key_j = check_key("key_i", key_i), check_key("key_j", key_j)
    check_distinct_keys(key_i, key_j)
    try:
        a = np.asarray(amax, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidInputError("amax", amax, "must be a positive number or vector (rad/s^2)") from None
    if a.size < 1 or np.any(np.isnan(a)) or not np.all(a > 0.0):
        raise InvalidInputError("amax", amax, "must be positive (rad/s^2; inf = no limit)")
    n = a.size
    A_i, A_j = acceleration_rows(dt, n)
    hi = np.concatenate([a, a])
    lo = -hi
    noise = noise_model(check_sigmas("sigma", sigma, 2 * n))
    return gtsam.CustomFactor(noise, [key_i, key_j], partial(_acceleration_error, key_i, key_j, A_i, A_j, lo, hi))
