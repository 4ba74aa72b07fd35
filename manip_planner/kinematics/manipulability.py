r"""Yoshikawa manipulability, the singularity cost and its gradient (METHOD.md sections 1-2).

For the tool Jacobian ``J`` (``m x n``: the full 6 x n twist Jacobian, or its first 3
rows for ``kind="translation"``)

.. math::

    \lambda(q) = \sqrt{\det(J J^T)} = \sigma_1 \cdots \sigma_m .

The singularity residual of a configuration is

.. math::

    h(q) = \max\left(0,\ \ln\frac{\lambda_{max}}{\lambda_{eff}(q)}\right), \qquad
    \lambda_{eff} = \sqrt{\lambda^2 + \lambda_f^2},

where the smooth floor ``lambda_f`` keeps ``h`` finite at an exact singularity
(``lambda = 0``) and is negligible elsewhere (default 1e-6 against
``lambda_max ~ 0.35`` for the UR10). The ``max(0, .)`` makes the cost one-sided: the
factor minimizes ``h^2``, and without it configurations with ``lambda > lambda_max``
(possible because ``lambda_max`` is an estimate, METHOD.md section 8) would be pushed
back *down* towards ``lambda_max``.

Gradient
--------
Everything is computed from ``phi = lambda^2 = det(J J^T)`` and
``lambda dlambda/dq_k = (1/2) dphi/dq_k``, which stays finite at a singularity:

.. math::

    \frac{\partial h}{\partial q_k} = -\frac{\lambda}{\lambda^2 + \lambda_f^2}
        \frac{\partial \lambda}{\partial q_k}
    = -\frac{\tfrac12\,\partial\phi/\partial q_k}{\phi + \lambda_f^2} .

* ``kind="full"`` (square ``J``): ``(1/2) dphi/dq_k = phi tr(J^-1 dJ/dq_k)`` when ``J``
  is well conditioned (LU inverse; the relative error is below 1e-8 by the bound
  ``cond(J) <= |J|_F^m / lambda``); otherwise the SVD form
  ``dlambda/dq_k = sum_i (prod_{l != i} sigma_l) u_i^T (dJ/dq_k) v_i``, which has no
  division and is exact at ``sigma_m = 0``.
* ``kind="translation"`` (``A = J J^T`` is 3 x 3): Jacobi's formula with the
  adjugate, ``(1/2) dphi/dq_k = tr(adj(A) J (dJ/dq_k)^T)``; ``adj(A)`` is a polynomial
  in ``A``, finite everywhere.

``dJ/dq_k`` is the kinematic Hessian of :meth:`RobotModel.tool_jacobian_hessian`.
At an exact singularity ``phi >= 0`` has a minimum, so ``dh/dq = 0`` there (``h`` is
at its cap ``ln(lambda_max / lambda_f)``); next to it the gradient is large, peaking
at ``lambda = lambda_f``.

lambda_max
----------
:func:`estimate_lambda_max` samples configurations uniformly within the joint limits and
refines the best ones by quasi-Newton ascent on ``ln lambda``; a
:class:`ManipulabilityModel` built without ``lambda_max`` calls it once per robot model
and kind and keeps the result in an in-memory cache for the process. For the UR10 of
``example-robot-data`` (tool ``tool0``): 0.3577896 (full), 0.4678915 (translation,
m^3/rad^3), found in about 15 ms.
"""

from __future__ import annotations

import math
from typing import Optional, Tuple

import numpy as np
import pinocchio as pin

from manip_planner.exceptions import InvalidInputError
from manip_planner.kinematics.lambda_max_cache import (
    _ESTIMATE_SETTINGS,
    _LAMBDA_MAX_CACHE,
    KINDS,
    _kinematic_key,
    clear_lambda_max_cache,
    lambda_max_key,
    remember_lambda_max,
)
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.kinematics.spatial_jacobian import log_det_gradients, spatial_jacobians, strict_ancestor_mask
from manip_planner.validation import check_positive

__all__ = [
    "yoshikawa",
    "ManipulabilityModel",
    "estimate_lambda_max",
    "clear_lambda_max_cache",
    "lambda_max_key",
    "remember_lambda_max",
    "KINDS",
]

#: Use the LU inverse of a square J while the bound |J|_F^m / lambda on cond(J) is below this.
_INVERSE_COND_MAX = 1e8


def yoshikawa(J: np.ndarray) -> float:
    """Yoshikawa's manipulability ``sqrt(det(J J^T))`` (METHOD.md section 1).

    Parameters
    ----------
    J : np.ndarray
        Shape (m, n): a Jacobian (units of its rows, e.g. m/rad and rad/rad).

    Returns
    -------
    float
        The product of the singular values of ``J`` (>= 0); 0 when ``m > n``.

    Raises
    ------
    InvalidInputError
        When ``J`` is not a finite 2-D array.
    """
    try:
        J = np.asarray(J, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError("J", J, "not a numeric array") from None
    if J.ndim != 2 or J.size == 0:
        raise InvalidInputError("J", J.shape, "must be a non-empty 2-D array (m, n)")
    if not np.all(np.isfinite(J)):
        raise InvalidInputError("J", J, "contains NaN or inf")
    m, n = J.shape
    if m > n:
        return 0.0
    return float(np.prod(np.linalg.svd(J, compute_uv=False)))


def _cofactor3(A: np.ndarray):
    """Cofactor matrix (= adjugate, for symmetric A) and determinant of a 3 x 3 matrix."""
    (a, b, c), (d, e, f), (g, h, i) = A.tolist()
    c00, c01, c02 = e * i - f * h, f * g - d * i, d * h - e * g
    cof = np.array(
        [[c00, c01, c02], [c * h - b * i, a * i - c * g, b * g - a * h], [b * f - c * e, c * d - a * f, a * e - b * d]]
    )
    return cof, a * c00 + b * c01 + c * c02


class ManipulabilityModel:
    """Manipulability and singularity cost of one robot's tool (METHOD.md sections 1-2).

    Parameters
    ----------
    robot : RobotModel
        The arm.
    kind : str
        ``"full"`` (6 x n tool Jacobian) or ``"translation"`` (its first 3 rows).
    lambda_floor : float
        Floor ``lambda_f`` (> 0, dimensionless like lambda) of
        ``lambda_eff = sqrt(lambda^2 + lambda_f^2)``.
    lambda_max : float, optional
        Largest manipulability of the chain (> 0). When omitted it is estimated with
        :func:`estimate_lambda_max` and cached per robot model and kind for the process.

    Attributes
    ----------
    robot : RobotModel
    kind : str
    lambda_floor : float
    lambda_max : float
    lambda_max_configuration : np.ndarray or None
        Shape (n,): where the estimated ``lambda_max`` is attained, rad (None when
        ``lambda_max`` was given).

    Raises
    ------
    InvalidInputError
        On an unknown kind or a non-positive floor or lambda_max.

    Notes
    -----
    Every method takes an explicit pinocchio work buffer ``data`` from
    ``robot.create_data()`` and overwrites its kinematic quantities.
    """

    def __init__(
        self, robot: RobotModel, kind: str = "full", lambda_floor: float = 1e-6, lambda_max: Optional[float] = None
    ):
        if not isinstance(robot, RobotModel):
            raise InvalidInputError("robot", robot, "must be a RobotModel")
        if kind not in KINDS:
            raise InvalidInputError("kind", kind, f"must be one of {KINDS}")
        rows = 6 if kind == "full" else 3
        if robot.n_dof < rows:
            hint = "; set manipulability: translation" if rows == 6 else ""
            why = f"needs at least {rows} joints (the robot has {robot.n_dof}): lambda would vanish identically"
            raise InvalidInputError("kind", kind, why + hint)
        # The fast LU gradient needs a square J (6 joints for "full").
        self._square = kind == "full" and robot.n_dof == 6
        self.robot = robot
        self.kind = kind
        self.lambda_floor = check_positive("lambda_floor", lambda_floor)
        self._lf2 = self.lambda_floor**2
        self._n = robot.n_dof
        self._shape = (robot.n_dof,)
        self._rows = rows
        if lambda_max is None:
            key = _kinematic_key(robot, kind)
            if key not in _LAMBDA_MAX_CACHE:
                lam, q_star = estimate_lambda_max(robot, kind=kind, **_ESTIMATE_SETTINGS)
                q_star.setflags(write=False)
                _LAMBDA_MAX_CACHE[key] = (lam, q_star)
            self.lambda_max, self.lambda_max_configuration = _LAMBDA_MAX_CACHE[key]
        else:
            self.lambda_max = check_positive("lambda_max", lambda_max)
            self.lambda_max_configuration = None
        self._log_lambda_max = math.log(self.lambda_max)
        # Batched methods: Lie-bracket gradient (square J, fixed-axis joints) or a loop.
        self._ancestors = strict_ancestor_mask(robot) if self._square else None

    # ------------------------------------------------------------------ core
    def _check(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != self._shape or not math.isfinite(q @ q):
            q = self.robot.check_q(q)
        return q

    def _phi(self, J: np.ndarray) -> float:
        """phi = lambda^2 = det(J J^T) of the selected rows (>= 0)."""
        if self._square:
            det = np.linalg.det(J)
            return det * det
        Jr = J[: self._rows]
        if self._rows == 3:
            return max(_cofactor3(Jr @ Jr.T)[1], 0.0)
        return max(float(np.linalg.det(Jr @ Jr.T)), 0.0)

    def _phi_and_half_gradient(self, J: np.ndarray, H: np.ndarray):
        """phi = lambda^2 and (1/2) dphi/dq = lambda dlambda/dq, shape (n,); finite everywhere."""
        n = self._n
        if self._square:
            det = np.linalg.det(J)
            phi = det * det
            fro2 = float(J.ravel() @ J.ravel())
            if math.isfinite(det) and fro2**3 < _INVERSE_COND_MAX * abs(det):
                Jinv = np.linalg.inv(J)
                # tr(J^-1 H_k) = sum_{r,i} J^-1[i, r] H[k, r, i]
                return phi, phi * (H.reshape(n, -1) @ Jinv.T.ravel())
            if not math.isfinite(det):
                return math.nan, None
            lam, dlam = _svd_lambda_gradient(J, H)
            return phi, lam * dlam
        Jr = J[: self._rows]
        Hr = H[:, : self._rows, :]
        if self._rows == 3:
            adj, det = _cofactor3(Jr @ Jr.T)
            # (1/2) dphi/dq_k = tr(adj(A) J H_k^T) = sum_{r,i} (adj(A) J)[r, i] H[k, r, i]
            return max(det, 0.0), Hr.reshape(n, -1) @ (adj @ Jr).ravel()
        lam, dlam = _svd_lambda_gradient(Jr, Hr)
        return lam * lam, lam * dlam

    # ------------------------------------------------------------------ public
    def value(self, data: pin.Data, q: np.ndarray) -> float:
        """Manipulability ``lambda(q)`` (dimensionless product of singular values).

        Parameters
        ----------
        data : pinocchio.Data
            Work buffer from ``robot.create_data()``.
        q : np.ndarray
            Shape (n,): configuration, rad.

        Raises
        ------
        InvalidInputError
            When ``q`` has the wrong length or a non-finite entry.
        """
        q = self._check(q)
        phi = self._phi(self.robot.tool_jacobian(data, q))
        if not math.isfinite(phi):
            self.robot.check_q(q)
        return math.sqrt(phi)

    def values(self, data: pin.Data, Q: np.ndarray) -> np.ndarray:
        """Manipulability at many configurations.

        Parameters
        ----------
        data : pinocchio.Data
            Work buffer from ``robot.create_data()``.
        Q : np.ndarray
            Shape (K, n): configurations, rad.

        Returns
        -------
        np.ndarray
            Shape (K,): ``lambda`` at each row.

        Raises
        ------
        InvalidInputError
            When ``Q`` is not a finite (K, n) array.
        """
        Q = self._check_batch(Q)
        if self._ancestors is not None:  # |det| of the spatial Jacobian (spatial_jacobian module notes)
            det = np.linalg.det(spatial_jacobians(self.robot, data, Q))
            return np.sqrt(det * det)
        robot = self.robot
        out = np.empty(Q.shape[0])
        for k, q in enumerate(Q):
            out[k] = self._phi(robot.tool_jacobian(data, q))
        return np.sqrt(out)

    def cost(self, data: pin.Data, q: np.ndarray) -> float:
        """Singularity residual ``h = max(0, ln(lambda_max / sqrt(lambda^2 + lambda_f^2)))``.

        Parameters
        ----------
        data : pinocchio.Data
            Work buffer from ``robot.create_data()``.
        q : np.ndarray
            Shape (n,): configuration, rad.

        Returns
        -------
        float
            ``h >= 0`` (dimensionless), finite for every finite ``q``.

        Raises
        ------
        InvalidInputError
            When ``q`` has the wrong length or a non-finite entry.
        """
        q = self._check(q)
        phi = self._phi(self.robot.tool_jacobian(data, q))
        if not math.isfinite(phi):
            self.robot.check_q(q)
        h = self._log_lambda_max - 0.5 * math.log(phi + self._lf2)
        return h if h > 0.0 else 0.0

    def cost_and_gradient(self, data: pin.Data, q: np.ndarray) -> Tuple[float, np.ndarray]:
        """Singularity residual ``h`` and its gradient ``dh/dq`` (METHOD.md section 2).

        Parameters
        ----------
        data : pinocchio.Data
            Work buffer from ``robot.create_data()``.
        q : np.ndarray
            Shape (n,): configuration, rad.

        Returns
        -------
        h : float
            As :meth:`cost` (dimensionless, >= 0).
        dh_dq : np.ndarray
            Shape (n,): ``-(lambda dlambda/dq) / (lambda^2 + lambda_f^2)``, 1/rad; zero
            where ``h = 0``. Finite everywhere, including exact singularities.

        Raises
        ------
        InvalidInputError
            When ``q`` has the wrong length or a non-finite entry.
        """
        q = np.asarray(q, dtype=float)
        if q.shape != self._shape or not math.isfinite(q @ q):
            q = self.robot.check_q(q)
        J, H = self.robot.tool_jacobian_hessian(data, q)
        if self._square:
            # Fast path (inlined: this runs ~50 times per optimizer iteration).
            det = np.linalg.det(J)
            phi = det * det
            if phi > 0.0 and (J.ravel() @ J.ravel()) ** 3 < _INVERSE_COND_MAX * abs(det):
                denom = phi + self._lf2
                h = self._log_lambda_max - 0.5 * math.log(denom)
                if h <= 0.0:
                    return 0.0, np.zeros(self._n)
                # dh/dq_k = -(phi / denom) tr(J^-1 dJ/dq_k)
                g = H.reshape(self._n, -1) @ np.linalg.inv(J).T.ravel()
                g *= -phi / denom
                return h, g
            if math.isfinite(det):
                lam, dlam = _svd_lambda_gradient(J, H)
                phi, half_dphi = lam * lam, lam * dlam
            else:
                phi, half_dphi = math.nan, None
        else:
            phi, half_dphi = self._phi_and_half_gradient(J, H)
        if not math.isfinite(phi):
            self.robot.check_q(q)
        denom = phi + self._lf2
        h = self._log_lambda_max - 0.5 * math.log(denom)
        if h <= 0.0:
            return 0.0, np.zeros(self._n)
        return h, half_dphi * (-1.0 / denom)

    # ------------------------------------------------------------------ batched
    def _check_batch(self, Q) -> np.ndarray:
        try:
            Q = np.asarray(Q, dtype=float)
        except (TypeError, ValueError):
            raise InvalidInputError("Q", Q, "not a numeric array") from None
        if Q.ndim != 2 or Q.shape[1] != self._n or not math.isfinite(float(np.sum(Q * Q))):
            raise InvalidInputError("Q", Q, f"must be a finite array of shape (K, {self._n})")
        return Q

    def jacobians(self, data: pin.Data, Q) -> Optional[np.ndarray]:
        """The spatial Jacobians (K, 6, n) at the rows of ``Q`` (K, n), rad, that :meth:`costs` and
        :meth:`costs_and_gradients` take back as ``J`` (one kinematics pass for both); None when
        they evaluate row by row (non-square Jacobian). Raises :class:`InvalidInputError` as they do."""
        Q = self._check_batch(Q)
        if self._ancestors is None:
            return None
        return spatial_jacobians(self.robot, data, Q)

    def costs(self, data: pin.Data, Q, J: Optional[np.ndarray] = None) -> np.ndarray:
        """:meth:`cost` at every row of ``Q`` (shape (K, n), rad); returns shape (K,). ``J``: :meth:`jacobians`
        at ``Q`` if already computed (not checked). Raises :class:`InvalidInputError` when ``Q`` is not a
        finite (K, n) array."""
        Q = self._check_batch(Q)
        if self._ancestors is None:
            return np.array([self.cost(data, q) for q in Q])
        det = np.linalg.det(spatial_jacobians(self.robot, data, Q) if J is None else J)
        return np.maximum(self._log_lambda_max - 0.5 * np.log(det * det + self._lf2), 0.0)

    def costs_and_gradients(self, data: pin.Data, Q, J: Optional[np.ndarray] = None) -> Tuple[np.ndarray, np.ndarray]:
        """:meth:`cost_and_gradient` at every row of ``Q`` (shape (K, n), rad), vectorized.

        Returns ``h`` (K,) and ``dh/dq`` (K, n), 1/rad. A square Jacobian's gradient of
        ``ln|det J|`` comes from Lie brackets (:mod:`manip_planner.kinematics.spatial_jacobian`)
        for all rows at once; rows too ill-conditioned for the inverse (module notes)
        and non-square Jacobians use :meth:`cost_and_gradient`. ``J`` as in :meth:`costs`.
        Raises :class:`InvalidInputError` when ``Q`` is not a finite (K, n) array.
        """
        Q = self._check_batch(Q)
        K, n = Q.shape
        h, G = np.empty(K), np.zeros((K, n))
        if self._ancestors is None:
            for k in range(K):
                h[k], G[k] = self.cost_and_gradient(data, Q[k])
            return h, G
        if J is None:
            J = spatial_jacobians(self.robot, data, Q)
        det = np.linalg.det(J)
        phi = det * det
        good = np.einsum("kij,kij->k", J, J) ** 3 < _INVERSE_COND_MAX * np.abs(det)
        denom = phi + self._lf2
        h[:] = self._log_lambda_max - 0.5 * np.log(denom)
        if good.all():
            np.multiply(log_det_gradients(J, self._ancestors), (-phi / denom)[:, None], out=G)
        elif good.any():
            G[good] = log_det_gradients(J[good], self._ancestors) * (-phi[good] / denom[good])[:, None]
        for k in np.flatnonzero(~good):
            h[k], G[k] = self.cost_and_gradient(data, Q[k])
        inactive = h <= 0.0
        h[inactive], G[inactive] = 0.0, 0.0
        return h, G

    def log_lambda_and_gradient(self, data: pin.Data, q: np.ndarray) -> Tuple[float, np.ndarray]:
        """``ln(lambda_eff)`` and its gradient, shape (n,), 1/rad, without the one-sided clamp.

        For ascent on the manipulability itself (e.g. a reactive controller, or the
        refinement of :func:`estimate_lambda_max`); ``cost = max(0, ln(lambda_max) - this)``.

        Raises
        ------
        InvalidInputError
            When ``q`` has the wrong length or a non-finite entry.
        """
        q = self._check(q)
        J, H = self.robot.tool_jacobian_hessian(data, q)
        phi, half_dphi = self._phi_and_half_gradient(J, H)
        if not math.isfinite(phi):
            self.robot.check_q(q)
        denom = phi + self._lf2
        return 0.5 * math.log(denom), half_dphi / denom

    def __repr__(self) -> str:
        return (
            f"ManipulabilityModel(kind={self.kind!r}, lambda_max={self.lambda_max:.6g}, "
            f"lambda_floor={self.lambda_floor:g})"
        )


def _svd_lambda_gradient(J: np.ndarray, H: np.ndarray):
    """lambda = prod(sigma) and dlambda/dq (n,) by the division-free SVD form."""
    n = H.shape[0]
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    # c_i = prod_{l != i} sigma_l, from prefix and suffix products (no division).
    sigma = s.tolist()
    m = len(sigma)
    c = [1.0] * m
    acc = 1.0
    for i in range(m):
        c[i] = acc
        acc *= sigma[i]
    lam = acc
    acc = 1.0
    for i in range(m - 1, -1, -1):
        c[i] *= acc
        acc *= sigma[i]
    # dlambda/dq_k = sum_i c_i u_i^T H_k v_i = tr(C H_k), C = V diag(c) U^T (n x m).
    C = (Vt.T * c) @ U.T
    return lam, H.reshape(n, -1) @ C.T.ravel()


def estimate_lambda_max(
    robot: RobotModel, kind: str = "full", n_samples: int = 2000, seed: int = 0, n_starts: int = 6
) -> Tuple[float, np.ndarray]:
    """Largest manipulability of the chain within its joint limits.

    Samples ``n_samples`` configurations uniformly within the position limits, then
    refines the ``n_starts`` best by BFGS ascent on ``ln lambda`` (steps clipped to the
    limits, backtracking line search) until the gradient vanishes to 1e-10; random
    sampling alone lands about 1% below the maximum (METHOD.md section 8).

    Parameters
    ----------
    robot : RobotModel
        The arm.
    kind : str
        ``"full"`` or ``"translation"``.
    n_samples : int
        Random configurations drawn (>= 1).
    seed : int
        Seed of the sampler (the result is deterministic for a given seed).
    n_starts : int
        Samples refined by local ascent (>= 1).

    Returns
    -------
    lambda_max : float
        The largest manipulability found (dimensionless).
    q_max : np.ndarray
        Shape (n,): a configuration attaining it, rad.

    Raises
    ------
    InvalidInputError
        On an unknown kind or non-positive counts.
    """
    if kind not in KINDS:
        raise InvalidInputError("kind", kind, f"must be one of {KINDS}")
    for field, value in (("n_samples", n_samples), ("n_starts", n_starts)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise InvalidInputError(field, value, "must be an integer >= 1")
    model = ManipulabilityModel(robot, kind=kind, lambda_floor=1e-12, lambda_max=1.0)
    data = robot.create_data()
    rng = np.random.default_rng(seed)
    lower, upper = robot.limits.lower, robot.limits.upper
    Q = rng.uniform(lower, upper, size=(int(n_samples), robot.n_dof))
    lam = model.values(data, Q)
    order = np.argsort(lam)[::-1][: int(n_starts)]
    best_lam, best_q = float(lam[order[0]]), Q[order[0]].copy()
    for idx in order:
        q, value = _ascend(model, data, Q[idx], lower, upper)
        if value > best_lam:
            best_lam, best_q = value, q
    return best_lam, best_q


def _ascend(
    model: ManipulabilityModel,
    data,
    q0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    max_iterations: int = 200,
    gtol: float = 1e-10,
):
    """BFGS ascent on ln(lambda) from q0 within [lower, upper]; returns (q, lambda)."""
    n = q0.size
    q = np.clip(q0, lower, upper)
    f, g = model.log_lambda_and_gradient(data, q)
    Hinv = np.eye(n)
    for _ in range(max_iterations):
        # Projected gradient: ignore components pushing out of an active bound.
        free = ~(((q <= lower) & (g < 0)) | ((q >= upper) & (g > 0)))
        if np.max(np.abs(g[free]), initial=0.0) < gtol:
            break
        p = Hinv @ g
        if p @ g <= 0.0:
            Hinv = np.eye(n)
            p = g.copy()
        step = 1.0
        # Keep the first trial step moderate (rad).
        scale = np.max(np.abs(p))
        if scale > 0.5:
            step = 0.5 / scale
        accepted = False
        for _ in range(40):
            q_new = np.clip(q + step * p, lower, upper)
            f_new, g_new = model.log_lambda_and_gradient(data, q_new)
            if f_new >= f + 1e-4 * (g @ (q_new - q)):
                accepted = True
                break
            step *= 0.5
        if not accepted:
            break
        s, y = q_new - q, g - g_new  # curvature pair of the minimized -ln(lambda)
        sy = float(s @ y)
        if sy > 1e-16:
            rho = 1.0 / sy
            V = np.eye(n) - rho * np.outer(s, y)
            Hinv = V @ Hinv @ V.T + rho * np.outer(s, s)
        converged = f_new - f <= 1e-15 * max(1.0, abs(f))
        q, f, g = q_new, f_new, g_new
        if converged and np.max(np.abs(g)) < 1e-7:
            break
    return q, math.exp(f)
