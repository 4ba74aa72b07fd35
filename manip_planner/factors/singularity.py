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

The interpolated factor also accepts batched callables, which evaluate all its
interpolated configurations in one call (e.g.
:meth:`ManipulabilityModel.costs_and_gradients`, about three times faster than a loop):

* ``batch_cost_fn(Q) -> (h, dh_dq)``: ``Q`` shape (K, n), ``h`` shape (K,), ``dh_dq``
  shape (K, n);
* ``batch_cost_only_fn(Q) -> h`` (optional).

The callables must not keep references to the ``q`` they receive beyond the call.

:class:`SingularityBatch` evaluates all singularity factors of a graph in one batched
call (the batch solver uses it in their place; iSAM2 uses the factors), with the same
residuals, Jacobians and noise as the factors.
"""

from __future__ import annotations

from functools import partial
from typing import Callable, Optional, Tuple

import gtsam
import numpy as np

from manip_planner.exceptions import InvalidInputError
from manip_planner.factors._common import (
    check_callable,
    check_distinct_keys,
    check_interpolator,
    check_key,
    check_positive,
)
from manip_planner.factors.stacked_states import interval_position_map, stacked_positions, trajectory_rows
from manip_planner.trajectory.gp import GPInterpolator

__all__ = [
    "singularity_factor",
    "interpolated_singularity_factor",
    "SingularityBatch",
    "kernel_costs",
    "kernel_batch_costs",
]

CostFn = Callable[[np.ndarray], Tuple[float, np.ndarray]]
CostOnlyFn = Callable[[np.ndarray], float]
BatchCostFn = Callable[[np.ndarray], Tuple[np.ndarray, np.ndarray]]
BatchCostOnlyFn = Callable[[np.ndarray], np.ndarray]


def _support_error(
    key: int, cost_fn: CostFn, cost_only_fn: Optional[CostOnlyFn], this: gtsam.CustomFactor, values: gtsam.Values, H
) -> np.ndarray:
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


def singularity_factor(
    key: int, cost_fn: CostFn, sigma: float, cost_only_fn: Optional[CostOnlyFn] = None, huber_k: Optional[float] = None
) -> gtsam.CustomFactor:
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
    return gtsam.CustomFactor(
        singularity_noise(1, sigma, huber_k), [key], partial(_support_error, key, cost_fn, cost_only_fn)
    )


def _interpolated_error(
    key_i: int,
    key_j: int,
    interpolator: GPInterpolator,
    cost_fn: Optional[CostFn],
    cost_only_fn: Optional[CostOnlyFn],
    batch_cost_fn: Optional[BatchCostFn],
    batch_cost_only_fn: Optional[BatchCostOnlyFn],
    this: gtsam.CustomFactor,
    values: gtsam.Values,
    H,
) -> np.ndarray:
    x_i = values.atVector(key_i)
    x_j = values.atVector(key_j)
    Q = interpolator.interpolate_positions(x_i, x_j)
    m = Q.shape[0]
    if H is None:
        if batch_cost_only_fn is not None:
            return np.asarray(batch_cost_only_fn(Q), dtype=float)
        if batch_cost_fn is not None:
            return np.asarray(batch_cost_fn(Q)[0], dtype=float)
        e = np.empty(m)
        if cost_only_fn is not None:
            for k in range(m):
                e[k] = cost_only_fn(Q[k])
        else:
            for k in range(m):
                e[k] = cost_fn(Q[k])[0]
        return e
    if batch_cost_fn is not None:
        e, G = batch_cost_fn(Q)
        e = np.asarray(e, dtype=float)
    else:
        e = np.empty(m)
        G = np.empty((m, interpolator.n))
        for k in range(m):
            e[k], G[k] = cost_fn(Q[k])
    # de_k/dx_i = dh/dq(q_k) d q_k/dx_i = G[k] Lambda_q[k]; likewise with Psi for x_j.
    H[0] = np.matmul(G[:, None, :], interpolator.Lambdas_q)[:, 0, :]
    H[1] = np.matmul(G[:, None, :], interpolator.Psis_q)[:, 0, :]
    return e


def interpolated_singularity_factor(
    key_i: int,
    key_j: int,
    interpolator: GPInterpolator,
    cost_fn: Optional[CostFn],
    sigma: float,
    cost_only_fn: Optional[CostOnlyFn] = None,
    huber_k: Optional[float] = None,
    batch_cost_fn: Optional[BatchCostFn] = None,
    batch_cost_only_fn: Optional[BatchCostOnlyFn] = None,
) -> gtsam.CustomFactor:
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
        of the factor's residual vector). ``cost_fn`` may be None when
        ``batch_cost_fn`` is given.
    batch_cost_fn : callable, optional
        ``batch_cost_fn(Q) -> (h, dh_dq)`` on all interpolated configurations at once,
        ``Q`` shape (n_interp, n) rad, ``h`` shape (n_interp,), ``dh_dq`` shape
        (n_interp, n) (1/rad); used instead of ``cost_fn`` when given.
    batch_cost_only_fn : callable, optional
        ``batch_cost_only_fn(Q) -> h``, shape (n_interp,), for evaluations without
        Jacobians; used instead of ``cost_only_fn`` when given.

    Returns
    -------
    gtsam.CustomFactor
        Jacobians by the chain rule, shape (n_interp, 2n) each:
        ``H_i[k] = dh/dq(q_k) Lambda_q(tau_k)``, ``H_j[k] = dh/dq(q_k) Psi_q(tau_k)``.
    """
    key_i, key_j = check_key("key_i", key_i), check_key("key_j", key_j)
    check_distinct_keys(key_i, key_j)
    interpolator = check_interpolator(interpolator)
    check_callable("batch_cost_fn", batch_cost_fn, optional=True)
    check_callable("batch_cost_only_fn", batch_cost_only_fn, optional=True)
    check_callable("cost_fn", cost_fn, optional=batch_cost_fn is not None)
    check_callable("cost_only_fn", cost_only_fn, optional=True)
    sigma = check_positive("sigma", sigma)
    noise = singularity_noise(interpolator.n_interp, sigma, huber_k)
    return gtsam.CustomFactor(
        noise,
        [key_i, key_j],
        partial(
            _interpolated_error, key_i, key_j, interpolator, cost_fn, cost_only_fn, batch_cost_fn, batch_cost_only_fn
        ),
    )


def _lazy_buffer(model):
    """A callable returning one pinocchio work buffer of ``model.robot``, made on first use.

    The batch solver evaluates the singularity factors through :class:`SingularityBatch`
    and never calls the gtsam factors' own callbacks, so their buffers are only made
    when iSAM2 (or an error report) needs them.
    """
    robot, buf = model.robot, []

    def data():
        if not buf:
            buf.append(robot.create_data())
        return buf[0]

    return data


def kernel_costs(model) -> dict:
    """``cost_fn`` and ``cost_only_fn`` of :func:`singularity_factor` for a ``ManipulabilityModel``.

    Both call its batched kernel (``costs_and_gradients``, ``costs``) with one row, on a
    work buffer of their own, so that the gtsam factors and :class:`SingularityBatch`
    share one implementation of the cost.
    """
    data = _lazy_buffer(model)

    def cost_fn(q):
        h, G = model.costs_and_gradients(data(), q[None, :])
        return float(h[0]), G[0]

    def cost_only_fn(q):
        return float(model.costs(data(), q[None, :])[0])

    return {"cost_fn": cost_fn, "cost_only_fn": cost_only_fn}


class _BatchKernel:
    """The batched kernel of a ``ManipulabilityModel`` on a work buffer of its own.

    :meth:`costs` is ``batch_cost_only_fn``, :meth:`costs_and_gradients` ``batch_cost_fn``;
    the latter reuses the spatial Jacobians (:meth:`ManipulabilityModel.jacobians`) of the
    last :meth:`costs` call when called with the same configurations, as the batch solver
    does (the error of a trial step, then the Gauss-Newton terms at it once accepted). The
    memo is one ``(shape, bytes, J)`` tuple, replaced atomically.
    """

    def __init__(self, model):
        self.model = model
        self.data = _lazy_buffer(model)
        self._last = None

    def costs(self, Q, J: Optional[np.ndarray] = None) -> np.ndarray:
        """``h`` (K,) at ``Q`` (K, n); ``J`` the spatial Jacobians at ``Q`` when already computed."""
        model = self.model
        if J is None:
            J = model.jacobians(self.data(), Q)
            if J is None:
                return model.costs(self.data(), Q)
        Q = np.asarray(Q, dtype=float)
        self._last = (Q.shape, Q.tobytes(), J)
        return model.costs(self.data(), Q, J=J)

    def costs_and_gradients(self, Q) -> Tuple[np.ndarray, np.ndarray]:
        """``h`` (K,) and ``dh/dq`` (K, n) at ``Q`` (K, n)."""
        memo = self._last
        J = None
        if memo is not None:
            Q = np.asarray(Q, dtype=float)
            if memo[0] == Q.shape and memo[1] == Q.tobytes():
                J = memo[2]
        return self.model.costs_and_gradients(self.data(), Q, J=J)

    def chain(self):
        """``(placements, chain)`` of :func:`~manip_planner.collision.capsule_batch.shared_chain_kinematics`
        when the batched path uses spatial Jacobians and the robot's collision checkers share
        their forward kinematics; else None."""
        if self.model._ancestors is None:
            return None
        from manip_planner.collision.capsule_batch import shared_chain_kinematics

        return shared_chain_kinematics(self.model.robot)


def kernel_batch_costs(model) -> dict:
    """``cost_fn=None``, ``batch_cost_fn`` and ``batch_cost_only_fn`` for a ``ManipulabilityModel``'s
    batched kernel, on a work buffer of their own (for :func:`interpolated_singularity_factor`
    and :class:`SingularityBatch`): the methods of one :class:`_BatchKernel`, so that
    ``batch_cost_fn`` reuses the kinematics of a ``batch_cost_only_fn`` call at the same
    configurations."""
    kernel = _BatchKernel(model)
    return {"cost_fn": None, "batch_cost_fn": kernel.costs_and_gradients, "batch_cost_only_fn": kernel.costs}


def _rows(index: np.ndarray):
    """``index`` as a slice when it is a run of consecutive integers, else itself."""
    if index.size and np.array_equal(index, np.arange(index[0], index[0] + index.size)):
        return slice(int(index[0]), int(index[0]) + index.size)
    return index


class SingularityBatch:
    r"""All singularity factors of one graph, evaluated in one kernel call per linearization.

    The batch solver (:func:`manip_planner.solvers.chain_lm.optimize_chain`) uses this object
    in place of the gtsam factors it stands for (graph indices ``indices``): it stacks
    the configurations of every support factor (``q_i``, rows of ``X[supports]``) and of
    every interpolated factor (``q(tau_k) = Lambda_q(tau_k) x_t + Psi_q(tau_k) x_{t+1}``,
    intervals ``t`` of ``intervals``) into one (K, n) array and evaluates ``h`` and
    ``dh/dq`` with one call of ``batch_cost_fn`` (e.g.
    :meth:`ManipulabilityModel.costs_and_gradients`, the same kernel the gtsam factors
    call). The residuals, Jacobians and noise are those of :func:`singularity_factor`
    and :func:`interpolated_singularity_factor`: isotropic ``sigma``, optionally the
    Huber kernel of :func:`singularity_noise` acting on each factor's whitened norm
    ``r`` as gtsam does (error ``r^2/2`` for ``r <= k``, else ``k r - k^2/2``;
    linearization reweighted by ``sqrt(w)``, ``w = min(1, k / r)``).

    Parameters
    ----------
    indices : sequence of int
        Graph indices of the factors, support factors first (in the order of
        ``supports``), then the interpolated ones (in the order of ``intervals``).
    supports : sequence of int
        Support index i of each support factor.
    intervals : sequence of int
        First support t of each interpolated factor (interval (t, t+1)).
    interpolator : GPInterpolator or None
        Interpolation of the intervals (None when ``intervals`` is empty).
    batch_cost_fn : callable
        ``Q (K, n) -> (h (K,), dh/dq (K, n))``.
    batch_cost_only_fn : callable
        ``Q (K, n) -> h (K,)``.
    sigma : float
        Standard deviation of ``h`` (> 0).
    huber_k : float, optional
        Huber threshold on each factor's whitened residual norm; None = Gaussian.
    """

    kind = "singularity"

    def __init__(
        self,
        indices,
        supports,
        intervals,
        interpolator: Optional[GPInterpolator],
        batch_cost_fn: BatchCostFn,
        batch_cost_only_fn: BatchCostOnlyFn,
        sigma: float,
        huber_k: Optional[float] = None,
    ):
        self.supports = np.asarray(supports, dtype=np.int64)
        self.intervals = np.asarray(intervals, dtype=np.int64)
        self.indices = tuple(int(i) for i in indices)
        if len(self.indices) != self.supports.size + self.intervals.size:
            raise InvalidInputError(
                "indices", len(self.indices), "needs one graph index per support and interval factor"
            )
        if (
            len(set(self.supports.tolist())) != self.supports.size
            or len(set(self.intervals.tolist())) != self.intervals.size
        ):
            raise InvalidInputError("supports", (supports, intervals), "supports and intervals must not repeat")
        if self.intervals.size and interpolator is None:
            raise InvalidInputError("interpolator", None, "interpolated factors need an interpolator")
        check_callable("batch_cost_fn", batch_cost_fn)
        check_callable("batch_cost_only_fn", batch_cost_only_fn)
        self.interpolator = interpolator
        # rows of the normal blocks: slices when consecutive (cheaper than index arrays)
        self._support_rows = _rows(self.supports)
        self._interval_rows = (_rows(self.intervals), _rows(self.intervals + 1))
        self._LP = None
        if self.intervals.size:
            m, n, D = interpolator.Lambdas_q.shape
            # [Lambda_q(tau_k), Psi_q(tau_k)] of every tau_k, stacked (m n, 2D)
            self._LP = interval_position_map(interpolator)
            # the same per tau_k as a block-diagonal (m n, m 2D) map of the stacked gradients
            self._LP_blocks = np.zeros((m * n, m * 2 * D))
            for k in range(m):
                self._LP_blocks[k * n : (k + 1) * n, k * 2 * D : (k + 1) * 2 * D] = self._LP[k * n : (k + 1) * n]
        self._cost = batch_cost_fn
        self._cost_only = batch_cost_only_fn
        kernel = getattr(batch_cost_only_fn, "__self__", None)
        own = isinstance(kernel, _BatchKernel) and batch_cost_fn == kernel.costs_and_gradients
        self._kernel = kernel if own else None
        self._last = None  # (X bytes, Q, J) of the last evaluation through the shared kinematics
        self._rows_cache = None
        self.inv_sigma = 1.0 / check_positive("sigma", sigma)
        self.huber_k = None if huber_k is None else check_positive("huber_k", huber_k)

    def reweighted(self, sigma: float, huber_k: Optional[float]) -> SingularityBatch:
        """The same factors with another ``sigma`` and Huber threshold (a continuation stage)."""
        return SingularityBatch(
            self.indices,
            self.supports,
            self.intervals,
            self.interpolator,
            self._cost,
            self._cost_only,
            sigma,
            huber_k,
        )

    def _configurations(self, X: np.ndarray) -> np.ndarray:
        """Stacked configurations (S + T m, n): supports, then each interval's m states."""
        return stacked_positions(X, self.supports, self.intervals, self._LP)

    def _evaluation(self, X: np.ndarray, with_gradient: bool):
        """``h`` (K,) and, with ``with_gradient``, ``dh/dq`` (K, n) at the stacked configurations of X.

        When the robot's collision checkers share their forward kinematics
        (:meth:`_BatchKernel.chain`), the configurations are rows of the trajectory stack
        (:func:`~manip_planner.factors.stacked_states.trajectory_rows`, the collision groups'
        own) and the spatial Jacobians come from its joint placements, which the collision
        groups then reuse; the last ones are kept for the Gauss-Newton terms at the same X.
        """
        chain = self._kernel.chain() if self._kernel is not None else None
        rows = self._trajectory_rows(X.shape[0] - 1) if chain is not None else None
        if rows is None:
            Q = self._configurations(X)
            return self._cost(Q) if with_gradient else (self._cost_only(Q), None)
        key = X.tobytes()
        last = self._last
        if last is not None and last[0] == key:
            Q, J = last[1], last[2]
        else:
            N = X.shape[0] - 1
            every = np.arange(N if self._LP is not None else 0)  # the collision groups' intervals
            Q_all = stacked_positions(X, np.arange(1, N + 1), every, self._LP)
            placements, kin = chain
            J = kin.world_jacobians(placements(Q_all), X.shape[1] // 2, rows)
            Q = Q_all[rows]
            self._last = (key, Q, J)
        kernel = self._kernel
        if with_gradient:
            return kernel.model.costs_and_gradients(kernel.data(), Q, J=J)
        return kernel.model.costs(kernel.data(), Q, J=J), None

    def _trajectory_rows(self, N: int) -> Optional[np.ndarray]:
        cached = self._rows_cache
        if cached is None or cached[0] != N:
            m = self.interpolator.n_interp if self.intervals.size else 0
            cached = self._rows_cache = (N, trajectory_rows(N, m, self.supports, self.intervals))
        return cached[1]

    def _norms(self, h: np.ndarray) -> np.ndarray:
        """Whitened residual norm of each factor: supports, then intervals."""
        S = self.supports.size
        r = np.abs(h[:S]) * self.inv_sigma
        if self.intervals.size:
            hi = h[S:].reshape(self.intervals.size, -1)
            r = np.concatenate((r, np.sqrt(np.einsum("tm,tm->t", hi, hi)) * self.inv_sigma))
        return r

    def _loss(self, r: np.ndarray) -> float:
        k = self.huber_k
        if k is None:
            return 0.5 * float(r @ r)
        return float(np.sum(np.where(r <= k, 0.5 * r * r, k * r - 0.5 * k * k)))

    def error(self, X: np.ndarray) -> float:
        """Sum of the factors' errors at support states X (N+1, 2n), as gtsam's ``error``."""
        if not self.indices:
            return 0.0
        return self._loss(self._norms(np.asarray(self._evaluation(X, False)[0], dtype=float)))

    def add_normal(self, X: np.ndarray, Dg: np.ndarray, U: np.ndarray, Atb: np.ndarray) -> None:
        """Add the factors' whitened Gauss-Newton terms ``A^T A`` and ``A^T b`` at X in place.

        ``Dg`` (N+1, D, D), ``U`` (N, D, D), ``Atb`` (N+1, D) as in
        :func:`manip_planner.solvers.chain_lm._normal_blocks` (error ``1/2 |A dx - b|^2``,
        ``b = -whitened residual``).

        Raises
        ------
        FloatingPointError
            When a residual or Jacobian is not finite.
        """
        if not self.indices:
            return
        n = X.shape[1] // 2
        h, G = self._evaluation(X, True)
        h, G = np.asarray(h, dtype=float), np.asarray(G, dtype=float)
        if not (np.all(np.isfinite(h)) and np.all(np.isfinite(G))):
            raise FloatingPointError("non-finite singularity residual or Jacobian")
        w = np.full(self.supports.size + self.intervals.size, self.inv_sigma)
        if self.huber_k is not None:
            r = self._norms(h)
            big = r > self.huber_k
            w[big] *= np.sqrt(self.huber_k / r[big])
        S = self.supports.size
        # Support factors: A = w [G_i, 0], b = -w h_i. (Supports and intervals are distinct
        # indices, so plain fancy-index additions accumulate correctly.)
        ws2 = w[:S] ** 2
        Gs = G[:S]
        s = self._support_rows
        Dg[s, :n, :n] += Gs[:, :, None] * Gs[:, None, :] * ws2[:, None, None]
        Atb[s, :n] -= (ws2 * h[:S])[:, None] * Gs
        if not self.intervals.size:
            return
        T, m = self.intervals.size, self.interpolator.n_interp
        D = 2 * n
        # whitened rows on [x_t; x_{t+1}] with the right-hand side, (T, m, 2D + 1)
        Ab = np.empty((T, m, 2 * D + 1))
        Ab[:, :, : 2 * D] = (G[S:].reshape(T, m * n) @ self._LP_blocks).reshape(T, m, 2 * D)
        Ab[:, :, 2 * D] = -h[S:].reshape(T, m)
        Ab *= w[S:, None, None]
        M = np.matmul(Ab.transpose(0, 2, 1), Ab)  # (T, 2D + 1, 2D + 1)
        t, t1 = self._interval_rows
        Dg[t] += M[:, :D, :D]
        Dg[t1] += M[:, D : 2 * D, D : 2 * D]
        U[t] += M[:, :D, D : 2 * D]
        Atb[t] += M[:, :D, 2 * D]
        Atb[t1] += M[:, D : 2 * D, 2 * D]
