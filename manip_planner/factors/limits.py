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
"""

from __future__ import annotations

from functools import partial
from typing import Tuple

import gtsam
import numpy as np

from ..exceptions import InvalidInputError
from ..gp import GPInterpolator
from ._common import check_distinct_keys, check_interpolator, check_key, check_sigmas, noise_model

__all__ = ["limit_factor", "interpolated_limit_factor"]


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
