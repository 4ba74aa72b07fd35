r"""Singularity-avoidance factors on support and GP-interpolated states (METHOD.md sections 2, 4, 5).

The likelihood of a configuration being far from singular is
``exp(-1/2 h(q)^2 / sigma^2)`` with ``h(q) = ln(lambda_max / lambda(q))``
(dimensionless). These factors take the cost as plain callables, so that the caller
binds the robot model, its work buffer and ``lambda_max`` (e.g. with
``functools.partial``):

* ``cost_fn(q) -> (h, dh_dq)``: ``h`` a float, ``dh_dq`` shape (n,), per rad;
* ``cost_only_fn(q) -> h`` (optional): the value alone, used when gtsam evaluates the
  error without Jacobians (``NonlinearFactor.error``, e.g. inside the
  Levenberg-Marquardt step acceptance test). gtsam 4.3's Python ``CustomFactor``
  calls the error function with ``H=None`` for ``error()`` / ``unwhitenedError()``
  and with a list for ``linearize()``; without ``cost_only_fn`` the gradient is
  computed and discarded in the first case.

The callables must not keep references to the ``q`` they receive beyond the call.
"""

from __future__ import annotations

from functools import partial
from typing import Callable, Optional, Tuple

import gtsam
import numpy as np

from ..gp import GPInterpolator
from ._common import check_callable, check_distinct_keys, check_interpolator, check_key, check_positive

__all__ = ["singularity_factor", "interpolated_singularity_factor"]

CostFn = Callable[[np.ndarray], Tuple[float, np.ndarray]]
CostOnlyFn = Callable[[np.ndarray], float]


def _support_error(key: int, cost_fn: CostFn, cost_only_fn: Optional[CostOnlyFn],
                   this: gtsam.CustomFactor, values: gtsam.Values, H) -> np.ndarray:
    x = values.atVector(key)
    n = x.size // 2
    q = x[:n]
    if H is None:
        h = cost_only_fn(q) if cost_only_fn is not None else cost_fn(q)[0]
        return np.array([h], dtype=float)
    h, dh_dq = cost_fn(q)
    Hx = np.zeros((1, 2 * n))
    Hx[0, :n] = dh_dq
    H[0] = Hx
    return np.array([h], dtype=float)


def singularity_noise(dim: int, sigma: float, huber_k: Optional[float] = None):
    """Noise model of a singularity factor: isotropic ``sigma``, optionally Huber-robust.

    Parameters
    ----------
    dim : int
        Residual dimension.
    sigma : float
        Standard deviation of ``h`` (dimensionless).
    huber_k : float, optional
        Huber threshold on the whitened residual norm (> 0); None for plain Gaussian.
    """
    base = gtsam.noiseModel.Isotropic.Sigma(dim, sigma)
    if huber_k is None:
        return base
    k = check_positive("huber_k", huber_k)
    return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(k), base)


def singularity_factor(key: int, cost_fn: CostFn, sigma: float,
                       cost_only_fn: Optional[CostOnlyFn] = None,
                       huber_k: Optional[float] = None) -> gtsam.CustomFactor:
    r"""Singularity cost at one support state (METHOD.md section 2).

    Residual ``e = h(q_i)``, shape (1,), noise ``Isotropic.Sigma(1, sigma)``.

    Parameters
    ----------
    key : int
        Key of ``x_i = [q_i; qd_i]``, a vector of shape (2n,), rad and rad/s.
    cost_fn : callable
        ``cost_fn(q) -> (h, dh_dq)`` with ``q`` shape (n,) rad, ``h`` float
        (dimensionless), ``dh_dq`` shape (n,) (1/rad).
    sigma : float
        Standard deviation of ``h`` (> 0; ``Sigma_S = sigma^2``).
    cost_only_fn : callable, optional
        ``cost_only_fn(q) -> h``, used when gtsam needs the error without Jacobians.
    huber_k : float, optional
        When given, the Gaussian noise is wrapped in a Huber m-estimator with this
        threshold on the whitened residual ``h / sigma``: residuals beyond it cost
        linearly instead of quadratically (see :func:`singularity_noise`).

    Returns
    -------
    gtsam.CustomFactor
        Jacobian ``H = [dh/dq, 0]``, shape (1, 2n).
    """
    key = check_key("key", key)
    check_callable("cost_fn", cost_fn)
    check_callable("cost_only_fn", cost_only_fn, optional=True)
    sigma = check_positive("sigma", sigma)
    return gtsam.CustomFactor(singularity_noise(1, sigma, huber_k), [key],
                              partial(_support_error, key, cost_fn, cost_only_fn))


def _interpolated_error(key_i: int, key_j: int, interpolator: GPInterpolator, cost_fn: CostFn,
                        cost_only_fn: Optional[CostOnlyFn],
                        this: gtsam.CustomFactor, values: gtsam.Values, H) -> np.ndarray:
    x_i = values.atVector(key_i)
    x_j = values.atVector(key_j)
    Q = interpolator.interpolate_positions(x_i, x_j)
    m = Q.shape[0]
    e = np.empty(m)
    if H is None:
        if cost_only_fn is not None:
            for k in range(m):
                e[k] = cost_only_fn(Q[k])
        else:
            for k in range(m):
                e[k] = cost_fn(Q[k])[0]
        return e
    G = np.empty((m, interpolator.n))
    for k in range(m):
        e[k], G[k] = cost_fn(Q[k])
    # de_k/dx_i = dh/dq(q_k) d q_k/dx_i = G[k] Lambda_q[k]; likewise with Psi for x_j.
    H[0] = np.matmul(G[:, None, :], interpolator.Lambdas_q)[:, 0, :]
    H[1] = np.matmul(G[:, None, :], interpolator.Psis_q)[:, 0, :]
    return e


def interpolated_singularity_factor(key_i: int, key_j: int, interpolator: GPInterpolator,
                                    cost_fn: CostFn, sigma: float,
                                    cost_only_fn: Optional[CostOnlyFn] = None,
                                    huber_k: Optional[float] = None) -> gtsam.CustomFactor:
    r"""Singularity cost at the GP-interpolated states of one interval (METHOD.md sections 2, 4).

    Residual ``e_k = h(q(tau_k))`` for every ``tau_k`` of ``interpolator``, shape
    (n_interp,), noise ``Isotropic.Sigma(n_interp, sigma)``, where
    ``q(tau_k) = Lambda_q(tau_k) x_i + Psi_q(tau_k) x_j`` (position rows).

    Parameters
    ----------
    key_i, key_j : int
        Keys of the interval's support states, vectors of shape (2n,).
    interpolator : GPInterpolator
        Interpolation of the interval (its ``dt`` and ``n`` must match the graph).
    cost_fn, cost_only_fn, sigma, huber_k
        As in :func:`singularity_factor` (the Huber kernel acts on the whitened norm
        of the factor's residual vector).

    Returns
    -------
    gtsam.CustomFactor
        Jacobians by the chain rule, shape (n_interp, 2n) each:
        ``H_i[k] = dh/dq(q_k) Lambda_q(tau_k)``, ``H_j[k] = dh/dq(q_k) Psi_q(tau_k)``.
    """
    key_i, key_j = check_key("key_i", key_i), check_key("key_j", key_j)
    check_distinct_keys(key_i, key_j)
    interpolator = check_interpolator(interpolator)
    check_callable("cost_fn", cost_fn)
    check_callable("cost_only_fn", cost_only_fn, optional=True)
    sigma = check_positive("sigma", sigma)
    noise = singularity_noise(interpolator.n_interp, sigma, huber_k)
    return gtsam.CustomFactor(noise, [key_i, key_j],
                              partial(_interpolated_error, key_i, key_j, interpolator, cost_fn, cost_only_fn))
