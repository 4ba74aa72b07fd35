r"""Linear factors of the trajectory graph: GP prior, state prior, end at rest.

Each factor here has an affine residual ``e(x) = sum_k A_k x_k - b`` with a Gaussian
covariance ``Sigma``. It is built pre-whitened, as a ``gtsam.JacobianFactor`` with
``A_k' = W A_k``, ``b' = W b`` (``W^T W = Sigma^-1``) and a unit noise model, and
wrapped in a ``gtsam.LinearContainerFactor`` so that it takes part in nonlinear
graphs (batch solvers and iSAM2) without a Python callback.

The container is given a linearization point of zero vectors. gtsam evaluates it at
``delta = x - 0 = x``, so at any ``Values`` holding the keys

* ``error(values) = 1/2 ||sum_k A_k' x_k - b'||^2`` (the exact, absolute error), and
* ``linearize(values)`` returns the Jacobian factor in ``dx`` with the same ``A_k'``
  and right-hand side ``b' - sum_k A_k' x_k``, i.e. the exact model around ``values``.

(Without a linearization point gtsam reports zero error and keeps the original
right-hand side, which is wrong as soon as the values move.)

States are ``x_i = [q_i; qd_i]``, shape (2n,), rad and rad/s (METHOD.md section 3, 5).
"""

from __future__ import annotations

from typing import Sequence, Tuple

import gtsam
import numpy as np

from manip_planner.exceptions import InvalidInputError
from manip_planner.factors._common import check_distinct_keys, check_key, check_n, check_sigmas
from manip_planner.trajectory.gp import check_qc, transition_matrix, whitening_matrix

__all__ = [
    "gp_prior_factor",
    "state_prior_factor",
    "end_velocity_factor",
    "linear_container_factor",
    "gp_prior_rows",
    "state_prior_rows",
    "end_velocity_rows",
]


def linear_container_factor(terms: Sequence[Tuple[int, np.ndarray]], b: np.ndarray) -> gtsam.LinearContainerFactor:
    """Wrap the whitened affine residual ``sum_k A_k x_k - b`` as a nonlinear factor.

    Parameters
    ----------
    terms : sequence of (key, A_k)
        One to three distinct keys with their already whitened blocks, each of shape
        (m, d_k) where d_k is the dimension of the vector value under the key.
    b : np.ndarray
        Shape (m,): the whitened right-hand side.

    Returns
    -------
    gtsam.LinearContainerFactor
        Error ``1/2 ||sum_k A_k x_k - b||^2`` at any values (zero linearization point).

    Raises
    ------
    InvalidInputError
        For zero or more than three terms, or blocks whose row count differs from b.
    """
    if not 1 <= len(terms) <= 3:
        raise InvalidInputError("terms", len(terms), "a linear factor takes one to three keys")
    b = np.asarray(b, dtype=float).reshape(-1)
    m = b.size
    args = []
    lin_point = gtsam.Values()
    for key, A in terms:
        A = np.asarray(A, dtype=float)
        if A.ndim != 2 or A.shape[0] != m:
            raise InvalidInputError("terms", A.shape, f"every block must have {m} rows")
        args += [key, A]
        lin_point.insert(key, np.zeros(A.shape[1]))
    jacobian = gtsam.JacobianFactor(*args, b, gtsam.noiseModel.Unit.Create(m))
    return gtsam.LinearContainerFactor(jacobian, lin_point)


def gp_prior_factor(key_i: int, key_j: int, dt: float, qc, n: int) -> gtsam.LinearContainerFactor:
    r"""Constant-velocity GP prior between consecutive supports (METHOD.md section 3).

    Residual ``e = Phi(dt) x_i - x_j``, shape (2n,), covariance ``Q(dt)``; whitened
    with ``W`` (``W^T W = Q^-1``), so the factor error is
    ``1/2 e^T Q(dt)^-1 e``.

    Parameters
    ----------
    key_i, key_j : int
        Keys of ``x_i`` and ``x_j``, each a vector of shape (2n,) [rad; rad/s].
    dt : float
        Time between the supports, s (> 0).
    qc : float or array_like
        ``Q_c`` as a scalar or its diagonal (n,), (rad/s^2)^2 s.
    n : int
        Number of joints.

    Returns
    -------
    gtsam.LinearContainerFactor
        Whitened Jacobians ``W Phi`` (2n x 2n) on ``x_i`` and ``-W`` (2n x 2n) on ``x_j``.
    """
    key_i, key_j = check_key("key_i", key_i), check_key("key_j", key_j)
    check_distinct_keys(key_i, key_j)
    A_i, A_j, b = gp_prior_rows(dt, qc, n)
    return linear_container_factor([(key_i, A_i), (key_j, A_j)], b)


def gp_prior_rows(dt: float, qc, n: int) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Whitened rows of :func:`gp_prior_factor`: ``(W Phi, -W, 0)``, shapes (2n, 2n), (2n, 2n), (2n,).

    The one definition of the GP prior's residual, shared by the gtsam factor and the
    batch solver's :class:`~manip_planner.solvers.chain_lm.LinearRows`.
    """
    n = check_n(n)
    check_qc(qc, n)
    W = whitening_matrix(dt, qc, n)
    Phi = transition_matrix(dt, n)
    return W @ Phi, -W, np.zeros(2 * n)


def state_prior_factor(key: int, x, sigma) -> gtsam.LinearContainerFactor:
    """Prior pinning a support state to a given state (start, or a measured state).

    Residual ``e = x_k - x``, shape (2n,), covariance ``diag(sigma^2)``.

    Parameters
    ----------
    key : int
        Key of ``x_k`` (vector of shape (2n,)).
    x : array_like
        Shape (2n,): the target state ``[q; qd]``, rad and rad/s.
    sigma : float or array_like
        Standard deviation, scalar or shape (2n,), rad and rad/s (tight, e.g. 1e-6).

    Returns
    -------
    gtsam.LinearContainerFactor
        Whitened Jacobian ``diag(1/sigma)`` (2n x 2n).
    """
    key = check_key("key", key)
    A, b = state_prior_rows(x, sigma)
    return linear_container_factor([(key, A)], b)


def state_prior_rows(x, sigma) -> Tuple[np.ndarray, np.ndarray]:
    """Whitened rows ``(diag(1/sigma), x / sigma)`` of :func:`state_prior_factor` (validated)."""
    try:
        target = np.asarray(x, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidInputError("x", x, "must be a numeric vector [q; qd]") from None
    if target.size < 2 or target.size % 2 or not np.all(np.isfinite(target)):
        raise InvalidInputError("x", x, "must be a finite vector [q; qd] of even length 2n >= 2")
    inv_sigma = 1.0 / check_sigmas("sigma", sigma, target.size)
    return np.diag(inv_sigma), inv_sigma * target


def end_velocity_factor(key: int, n: int, sigma) -> gtsam.LinearContainerFactor:
    """Prior bringing the arm to rest at a support state (METHOD.md section 5).

    Residual ``e = qd_k``, shape (n,), covariance ``diag(sigma^2)``.

    Parameters
    ----------
    key : int
        Key of ``x_k`` (vector of shape (2n,)).
    n : int
        Number of joints.
    sigma : float or array_like
        Standard deviation, scalar or shape (n,), rad/s.

    Returns
    -------
    gtsam.LinearContainerFactor
        Whitened Jacobian ``[0, diag(1/sigma)]`` (n x 2n).
    """
    key = check_key("key", key)
    A, b = end_velocity_rows(n, sigma)
    return linear_container_factor([(key, A)], b)


def end_velocity_rows(n: int, sigma) -> Tuple[np.ndarray, np.ndarray]:
    """Whitened rows ``([0, diag(1/sigma)], 0)`` of :func:`end_velocity_factor`, shapes (n, 2n), (n,)."""
    n = check_n(n)
    inv_sigma = 1.0 / check_sigmas("sigma", sigma, n)
    A = np.zeros((n, 2 * n))
    A[:, n:] = np.diag(inv_sigma)
    return A, np.zeros(n)
