r"""Constant-velocity Gaussian-process prior and GP interpolation (METHOD.md sections 3-4).

The joint state on a support time is ``x = [q; qd]`` with shape ``(2n,)`` (rad, rad/s).
The prior is white noise on the joint accelerations with power-spectral density
``Q_c = diag(qc)`` ((rad/s^2)^2 s). Between two support times ``dt`` apart::

    Phi(dt) = [[I, dt I], [0, I]]
    Q(dt)   = [[dt^3/3 Q_c, dt^2/2 Q_c], [dt^2/2 Q_c, dt Q_c]]

and any state at ``tau`` in ``[0, dt]`` (measured from the first support) is the
linear combination ``x(tau) = Lambda(tau) x_i + Psi(tau) x_j`` with::

    Psi(tau)    = Q(tau) Phi(dt - tau)^T Q(dt)^-1
    Lambda(tau) = Phi(tau) - Psi(tau) Phi(dt)

Every matrix here is a 2 x 2 block matrix of scalar multiples of ``I_n`` or ``Q_c``,
i.e. a Kronecker product ``S (x) M`` of a 2 x 2 scalar matrix ``S`` with an n x n
matrix ``M``. The code works on the 2 x 2 scalar factors in closed form and expands
them at the end, so no n x n or 2n x 2n matrix is ever inverted. Because the ``Q_c``
factors cancel in ``Psi`` and ``Lambda``, the interpolation does not depend on
``Q_c``: it is the cubic Hermite interpolation of the positions with its derivative
for the velocities.
"""

from __future__ import annotations

import math
from typing import Tuple, Union

import numpy as np

from manip_planner.exceptions import InvalidInputError

__all__ = [
    "transition_matrix",
    "process_covariance",
    "process_precision",
    "whitening_matrix",
    "interpolation_coefficients",
    "interpolation_matrices",
    "GPInterpolator",
    "check_qc",
]

QcLike = Union[float, np.ndarray]


# ----------------------------------------------------------------------------- validation
def _check_n(n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InvalidInputError("n", n, "number of joints must be an integer >= 1")
    return int(n)


def _check_dt(dt, field: str = "dt", allow_zero: bool = False) -> float:
    try:
        value = float(dt)
    except (TypeError, ValueError):
        raise InvalidInputError(field, dt, "must be a number (s)") from None
    if not math.isfinite(value) or value < 0.0 or (value == 0.0 and not allow_zero):
        raise InvalidInputError(field, dt, "must be finite and " + (">= 0 (s)" if allow_zero else "> 0 (s)"))
    return value


def check_qc(qc, n: int) -> np.ndarray:
    """Return the diagonal of ``Q_c`` as a float vector of shape ``(n,)`` or raise.

    Parameters
    ----------
    qc : float or array_like
        A scalar (``Q_c = qc I``) or a length-n vector (``Q_c = diag(qc)``), every entry
        finite and > 0, (rad/s^2)^2 s.
    n : int
        Number of joints.

    Raises
    ------
    InvalidInputError
        When the size is neither 1 nor n, or an entry is not finite and positive.
    """
    n = _check_n(n)
    try:
        arr = np.asarray(qc, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidInputError("qc", qc, "must be a positive number or a vector of n positive numbers") from None
    if arr.size == 1:
        arr = np.full(n, arr[0])
    elif arr.size != n:
        raise InvalidInputError("qc", qc, f"expected a scalar or {n} values, got {arr.size}")
    if not np.all(np.isfinite(arr)) or not np.all(arr > 0.0):
        raise InvalidInputError("qc", qc, "every entry must be finite and > 0")
    return arr


def _expand(blocks: np.ndarray, diag: np.ndarray) -> np.ndarray:
    """Kronecker product of 2 x 2 scalar blocks with ``diag(d)``: shape (..., 2n, 2n)."""
    n = diag.size
    out = blocks[..., :, None, :, None] * np.diag(diag)[None, :, None, :]
    return out.reshape(blocks.shape[:-2] + (2 * n, 2 * n))


# ----------------------------------------------------------------------------- prior
def transition_matrix(dt: float, n: int) -> np.ndarray:
    """State transition ``Phi(dt) = [[I, dt I], [0, I]]`` of the constant-velocity prior.

    Parameters
    ----------
    dt : float
        Time step, s (>= 0).
    n : int
        Number of joints.

    Returns
    -------
    np.ndarray
        Shape (2n, 2n).
    """
    dt = _check_dt(dt, allow_zero=True)
    n = _check_n(n)
    phi = np.eye(2 * n)
    phi[:n, n:] = dt * np.eye(n)
    return phi


def process_covariance(dt: float, qc: QcLike, n: int) -> np.ndarray:
    """Covariance ``Q(dt)`` of the state after ``dt`` under white-noise acceleration.

    Parameters
    ----------
    dt : float
        Time step, s (> 0).
    qc : float or array_like
        ``Q_c`` as a scalar or its diagonal, shape (n,), (rad/s^2)^2 s.
    n : int
        Number of joints.

    Returns
    -------
    np.ndarray
        Shape (2n, 2n): ``[[dt^3/3 Q_c, dt^2/2 Q_c], [dt^2/2 Q_c, dt Q_c]]``.
    """
    dt = _check_dt(dt)
    d = check_qc(qc, n)
    s = np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])
    return _expand(s, d)


def process_precision(dt: float, qc: QcLike, n: int) -> np.ndarray:
    """Closed-form inverse ``Q(dt)^-1``, shape (2n, 2n).

    ``Q^-1 = [[12/dt^3 Q_c^-1, -6/dt^2 Q_c^-1], [-6/dt^2 Q_c^-1, 4/dt Q_c^-1]]``.
    """
    dt = _check_dt(dt)
    d = check_qc(qc, n)
    s = np.array([[12.0 / dt**3, -6.0 / dt**2], [-6.0 / dt**2, 4.0 / dt]])
    return _expand(s, 1.0 / d)


def whitening_matrix(dt: float, qc: QcLike, n: int) -> np.ndarray:
    """Whitening ``W`` of the GP prior, ``W^T W = Q(dt)^-1``, shape (2n, 2n).

    ``W = L^-1`` for the Cholesky factor ``Q = L L^T``, in closed form::

        W = [[sqrt(3) dt^-3/2 Q_c^-1/2,  0                 ],
             [-3 dt^-3/2 Q_c^-1/2,       2 dt^-1/2 Q_c^-1/2]]

    A residual ``e`` with covariance ``Q`` has the whitened form ``W e`` with unit
    covariance, and ``||W e||^2 = e^T Q^-1 e``.
    """
    dt = _check_dt(dt)
    d = check_qc(qc, n)
    s = np.array([[math.sqrt(3.0) * dt**-1.5, 0.0], [-3.0 * dt**-1.5, 2.0 * dt**-0.5]])
    return _expand(s, 1.0 / np.sqrt(d))


# ----------------------------------------------------------------------------- interpolation
def interpolation_coefficients(tau, dt: float) -> Tuple[np.ndarray, np.ndarray]:
    """Scalar 2 x 2 factors of ``Lambda(tau)`` and ``Psi(tau)`` (vectorized over ``tau``).

    ``Lambda(tau) = lam (x) I_n`` and ``Psi(tau) = psi (x) I_n``, with ``s = tau/dt``::

        lam = [[2s^3 - 3s^2 + 1,      dt (s^3 - 2s^2 + s)],
               [(6s^2 - 6s)/dt,       3s^2 - 4s + 1      ]]
        psi = [[-2s^3 + 3s^2,         dt (s^3 - s^2)     ],
               [(6s - 6s^2)/dt,       3s^2 - 2s          ]]

    which is ``Psi = Q(tau) Phi(dt - tau)^T Q(dt)^-1``, ``Lambda = Phi(tau) - Psi Phi(dt)``
    (METHOD.md section 4) multiplied out.

    Parameters
    ----------
    tau : float or array_like
        Time(s) since the first support, s; any shape, usually within [0, dt]. Not
        validated here (hot path); :func:`interpolation_matrices` validates.
    dt : float
        Support interval, s (> 0).

    Returns
    -------
    lam, psi : np.ndarray
        Shape ``tau.shape + (2, 2)``.
    """
    s = np.asarray(tau, dtype=float) / dt
    s2 = s * s
    s3 = s2 * s
    lam = np.empty(s.shape + (2, 2))
    psi = np.empty(s.shape + (2, 2))
    lam[..., 0, 0] = 2.0 * s3 - 3.0 * s2 + 1.0
    lam[..., 0, 1] = dt * (s3 - 2.0 * s2 + s)
    lam[..., 1, 0] = (6.0 * s2 - 6.0 * s) / dt
    lam[..., 1, 1] = 3.0 * s2 - 4.0 * s + 1.0
    psi[..., 0, 0] = -2.0 * s3 + 3.0 * s2
    psi[..., 0, 1] = dt * (s3 - s2)
    psi[..., 1, 0] = (6.0 * s - 6.0 * s2) / dt
    psi[..., 1, 1] = 3.0 * s2 - 2.0 * s
    return lam, psi


def interpolation_matrices(tau: float, dt: float, qc: QcLike, n: int) -> Tuple[np.ndarray, np.ndarray]:
    """GP interpolation matrices ``(Lambda(tau), Psi(tau))`` (METHOD.md section 4).

    Parameters
    ----------
    tau : float
        Time since the first support ``t_i``, s, in ``[0, dt]``.
    dt : float
        Support interval ``t_j - t_i``, s (> 0).
    qc : float or array_like
        ``Q_c`` (scalar or diagonal (n,)); validated, although the result does not
        depend on it (its factors cancel).
    n : int
        Number of joints.

    Returns
    -------
    Lambda, Psi : np.ndarray
        Shape (2n, 2n) each, with ``x(t_i + tau) = Lambda x_i + Psi x_j``;
        ``Lambda(0) = I``, ``Psi(0) = 0``, ``Lambda(dt) = 0``, ``Psi(dt) = I``.

    Raises
    ------
    InvalidInputError
        When ``tau`` is outside ``[0, dt]`` or any argument is invalid.
    """
    dt = _check_dt(dt)
    n = _check_n(n)
    check_qc(qc, n)
    try:
        tau_f = float(tau)
    except (TypeError, ValueError):
        raise InvalidInputError("tau", tau, "must be a number (s)") from None
    if not math.isfinite(tau_f) or tau_f < 0.0 or tau_f > dt:
        raise InvalidInputError("tau", tau, f"must lie in [0, dt] = [0, {dt}] s")
    lam, psi = interpolation_coefficients(tau_f, dt)
    ones = np.ones(n)
    return _expand(lam, ones), _expand(psi, ones)


class GPInterpolator:
    """Precomputed GP interpolation at evenly spaced interior points of one interval.

    Parameters
    ----------
    dt : float
        Support interval, s (> 0).
    qc : float or array_like
        ``Q_c`` as a scalar or its diagonal (n,), (rad/s^2)^2 s.
    n : int
        Number of joints.
    n_interp : int
        Number of interior points (>= 1).

    Attributes
    ----------
    taus : np.ndarray
        Shape (n_interp,): ``tau_k = k dt / (n_interp + 1)``, k = 1..n_interp, s.
    Lambdas, Psis : np.ndarray
        Shape (n_interp, 2n, 2n): ``Lambda(tau_k)``, ``Psi(tau_k)``.
    Lambdas_q, Psis_q : np.ndarray
        Shape (n_interp, n, 2n): the position rows ``[:n]`` of ``Lambdas``, ``Psis``
        (``q(tau_k) = Lambdas_q[k] x_i + Psis_q[k] x_j``), kept contiguous for factors.
    """

    def __init__(self, dt: float, qc: QcLike, n: int, n_interp: int):
        self.dt = _check_dt(dt)
        self.n = _check_n(n)
        self.qc = check_qc(qc, self.n)
        if isinstance(n_interp, bool) or not isinstance(n_interp, (int, np.integer)) or n_interp < 1:
            raise InvalidInputError("n_interp", n_interp, "must be an integer >= 1")
        self.n_interp = int(n_interp)
        self.taus = np.arange(1, self.n_interp + 1) * (self.dt / (self.n_interp + 1))
        lam, psi = interpolation_coefficients(self.taus, self.dt)
        ones = np.ones(self.n)
        self.Lambdas = _expand(lam, ones)
        self.Psis = _expand(psi, ones)
        self.Lambdas_q = np.ascontiguousarray(self.Lambdas[:, : self.n, :])
        self.Psis_q = np.ascontiguousarray(self.Psis[:, : self.n, :])
        for arr in (self.taus, self.Lambdas, self.Psis, self.Lambdas_q, self.Psis_q):
            arr.setflags(write=False)

    def interpolate(self, x_i: np.ndarray, x_j: np.ndarray) -> np.ndarray:
        """Interpolated states at :attr:`taus`.

        Parameters
        ----------
        x_i, x_j : np.ndarray
            Shape (2n,): support states at the start and end of the interval.

        Returns
        -------
        np.ndarray
            Shape (n_interp, 2n): row k is ``Lambda(tau_k) x_i + Psi(tau_k) x_j``.
        """
        return self.Lambdas @ x_i + self.Psis @ x_j

    def interpolate_positions(self, x_i: np.ndarray, x_j: np.ndarray) -> np.ndarray:
        """Interpolated positions only, shape (n_interp, n), rad."""
        return self.Lambdas_q @ x_i + self.Psis_q @ x_j

    def __repr__(self) -> str:
        return f"GPInterpolator(dt={self.dt}, n={self.n}, n_interp={self.n_interp})"
