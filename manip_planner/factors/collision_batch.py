r"""All hinge factors of one distance kernel in one graph, evaluated in one kernel call (METHOD.md section 17).

:class:`CollisionBatch` is the batched form of the hinge factors of
:mod:`manip_planner.factors.collision` (same residual ``max(0, eps_p - d_p)``, same noise):
one group for the arm-obstacle pairs and one for the self-collision pairs of a graph.
The batch solver uses the group directly; its gtsam factors (iSAM2, gtsam's optimizers)
read the same evaluation.
"""

from __future__ import annotations

import math
from functools import partial
from typing import List, Tuple

import gtsam
import numpy as np

from manip_planner.exceptions import InvalidInputError
from manip_planner.factors._common import check_callable, check_interpolator, check_key, check_sigmas, noise_model
from manip_planner.factors.collision import _epsilons, _pair_count
from manip_planner.factors.stacked_states import interval_position_map, stacked_positions

__all__ = ["CollisionBatch"]


class CollisionBatch:
    r"""All hinge factors of one distance kernel in one graph, evaluated in one kernel call (METHOD.md section 17).

    One group per cost (arm-obstacle or self-collision): it stacks the configurations of
    every support factor (``q_i``, support indices ``supports``) and every interpolated
    factor (``q(tau_k) = Lambda_q(tau_k) x_t + Psi_q(tau_k) x_{t+1}``, intervals
    ``intervals``) into one (K, n) array, evaluates all K x P signed distances with one
    ``kernel.evaluate`` call, and the Jacobian rows of the active pairs only (``d_p <
    eps_p``) with one ``kernel.jacobian_rows`` call: the hinge is zero elsewhere. The
    batch solver (:func:`~manip_planner.solvers.chain_lm.optimize_chain`) uses
    :meth:`error` and :meth:`add_normal` in place of the factors; the gtsam factors of
    :meth:`factors` (for iSAM2 and gtsam's optimizers) read their rows from the same
    evaluation, so both are one implementation.

    Residual of pair p at a state: ``e_p = max(0, eps_p - d_p)``, m, noise ``sigma_p``;
    Jacobian ``-dd_p/dq`` where active, on the position part of the support state (and
    through ``Lambda_q``, ``Psi_q`` for interpolated states). Support factors have
    dimension P, interpolated ones n_interp * P (rows ``k P + p``).

    Parameters
    ----------
    keys : sequence of int
        gtsam keys of all support states ``x_0 .. x_N``, shape (2n,) each.
    supports : sequence of int
        Support index i (1..N) of each support factor.
    intervals : sequence of int
        First support t of each interpolated factor (interval (t, t+1)).
    interpolator : GPInterpolator or None
        Interpolation of the intervals (None when ``intervals`` is empty).
    kernel : object
        ``n_pairs`` (P), ``evaluate(Q (K, n), cutoff) -> geometry`` with ``geometry.d``
        (K, P) in m, exact where below ``cutoff`` (m; the largest ``eps_p``) and at least
        ``cutoff`` elsewhere, and ``jacobian_rows(geometry, states (R,), pairs (R,)) -> (R, n)`` in m/rad
        (:class:`~manip_planner.collision.arm.ArmCollisionChecker`,
        :class:`~manip_planner.collision.self_collision.SelfCollisionChecker`).
    epsilon : float or array_like
        Safety distance, m (>= 0), scalar or shape (P,).
    sigma : float or array_like
        Standard deviation, m (> 0), scalar or shape (P,).

    Attributes
    ----------
    indices : tuple of int
        Graph indices of the factors this group stands for (set by :meth:`set_indices`),
        support factors first, then the interpolated ones, in the order of :meth:`factors`.
    evaluations : int
        Kernel evaluations so far (diagnostics).

    Notes
    -----
    Holds the last evaluation (like a pinocchio ``data``): one instance per graph and thread.
    """

    def __init__(self, keys, supports, intervals, interpolator, kernel, epsilon, sigma):
        self.keys = tuple(check_key("keys", k) for k in keys)
        self.supports = np.asarray(supports, dtype=np.int64).reshape(-1)
        self.intervals = np.asarray(intervals, dtype=np.int64).reshape(-1)
        n_keys = len(self.keys)
        if self.supports.size and (self.supports.min() < 0 or self.supports.max() >= n_keys):
            raise InvalidInputError("supports", self.supports.tolist(), f"must lie in [0, {n_keys - 1}]")
        if self.intervals.size and (self.intervals.min() < 0 or self.intervals.max() >= n_keys - 1):
            raise InvalidInputError("intervals", self.intervals.tolist(), f"must lie in [0, {n_keys - 2}]")
        if self.intervals.size:
            check_interpolator(interpolator)
        for name in ("evaluate", "jacobian_rows"):
            check_callable(f"kernel.{name}", getattr(kernel, name, None))
        self.interpolator = interpolator
        if n_keys < 2:
            raise InvalidInputError("keys", n_keys, "a trajectory needs at least two support states")
        if self.intervals.size:
            m, n, D = interpolator.Lambdas_q.shape
            self._LP = interval_position_map(interpolator)  # (m n, 2D)
        self._LPq = self._LP.reshape(m, n, 2 * D) if self.intervals.size else None
        self._coef = self._pair_of = None
        self.kernel = kernel
        P = _pair_count(None, epsilon, sigma, getattr(kernel, "n_pairs", None))
        self.eps = _epsilons(epsilon, P)
        self.sigmas = check_sigmas("sigma", sigma, P)
        self.inv_sigma = 1.0 / self.sigmas
        self.n_pairs = P
        self._cutoff = float(self.eps.max()) if P else 0.0
        self.indices: Tuple[int, ...] = ()
        self.evaluations = 0
        self._X = None
        self._cache = None

    def set_indices(self, indices) -> None:
        """Graph indices of :meth:`factors`, in their order (support factors, then interpolated)."""
        indices = tuple(int(i) for i in indices)
        if len(indices) != self.supports.size + self.intervals.size:
            raise InvalidInputError("indices", len(indices), "needs one graph index per support and interval factor")
        self.indices = indices

    # ------------------------------------------------------------------ evaluation
    def _configurations(self, X: np.ndarray) -> np.ndarray:
        """Stacked configurations (S + T m, n): supports, then each interval's m states."""
        return stacked_positions(X, self.supports, self.intervals, self._LP if self.intervals.size else None)

    def _evaluate(self, X: np.ndarray, with_jacobian: bool):
        """(e (K, P), active rows (states, pairs, -D rows (R, n)) or None) at support states X, cached."""
        if self._X is None or self._X.shape != X.shape or not np.array_equal(self._X, X):
            Q = self._configurations(X)
            if Q.shape[0] and not np.all(np.isfinite(Q)):
                raise FloatingPointError("non-finite configuration in a collision batch")
            geometry = self.kernel.evaluate(Q, cutoff=self._cutoff)
            e = np.maximum(self.eps - geometry.d, 0.0)
            self._X = np.array(X, dtype=float)
            self._cache = [geometry, e, None]
            self.evaluations += 1
        geometry, e, rows = self._cache
        if with_jacobian and rows is None:
            states, pairs = np.nonzero(e > 0.0)
            rows = (states, pairs, -self.kernel.jacobian_rows(geometry, states, pairs))
            self._cache[2] = rows
        return e, rows

    def error(self, X: np.ndarray) -> float:
        """Sum of the factors' errors ``1/2 sum (e_p / sigma_p)^2`` at support states X (N+1, 2n); inf
        when a stacked configuration is not finite."""
        if not self.indices:
            return 0.0
        try:
            e, _ = self._evaluate(np.asarray(X, dtype=float), False)
        except FloatingPointError:  # a non-finite state: no finite error (the solver rejects the step)
            return math.inf
        w = e * self.inv_sigma
        return 0.5 * float(np.sum(w * w))

    def _pair_rows(self, D: int):
        """Per stacked state: its coefficients (K, n, 2D) on ``[x_t; x_{t+1}]`` and its interval t (K,)."""
        if self._coef is None or self._coef.shape[2] != 2 * D:
            n, S = D // 2, self.supports.size
            m = self.interpolator.n_interp if self.intervals.size else 0
            coef = np.zeros((S + self.intervals.size * m, n, 2 * D))
            pair = np.empty(coef.shape[0], dtype=np.int64)
            for row, i in enumerate(self.supports):
                pair[row] = max(int(i) - 1, 0)
                first = 0 if i == 0 else D  # x_i is the second state of interval i - 1 (the first of 0)
                coef[row, :, first : first + n] = np.eye(n)
            if m:
                pair[S:] = np.repeat(self.intervals, m)
                coef[S:] = np.tile(self._LPq, (self.intervals.size, 1, 1))
            self._coef, self._pair_of = coef, pair
        return self._coef, self._pair_of

    def add_normal(self, X: np.ndarray, Dg: np.ndarray, U: np.ndarray, Atb: np.ndarray) -> None:
        """Add the factors' whitened Gauss-Newton terms ``A^T A`` and ``A^T b`` at X in place.

        ``Dg`` (N+1, D, D), ``U`` (N, D, D), ``Atb`` (N+1, D) as in
        :func:`manip_planner.solvers.chain_lm._normal_blocks` (error ``1/2 |A dx - b|^2``,
        ``b = -whitened residual``). Only active rows contribute.

        Raises
        ------
        FloatingPointError
            When a residual or Jacobian is not finite.
        """
        if not self.indices:
            return
        X = np.asarray(X, dtype=float)
        D = X.shape[1]
        e, (states, pairs, H) = self._evaluate(X, True)
        if states.size == 0:
            return
        w = self.inv_sigma[pairs]
        A = H * w[:, None]  # (R, n): whitened rows on q
        b = -e[states, pairs] * w  # (R,)
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
            raise FloatingPointError("non-finite collision residual or Jacobian")
        coef, pair_of = self._pair_rows(D)
        t = pair_of[states]
        A2 = np.einsum("rn,rnj->rj", A, coef[states])  # rows on [x_t; x_{t+1}], (R, 2D)
        Ab = np.concatenate((A2, b[:, None]), axis=1)
        # per interval, the sum of its rows' outer products, as one product with the rows'
        # interval indicator: G[t] = Ab^T diag(t_r == t) Ab
        W = np.zeros((U.shape[0], t.size))
        W[t, np.arange(t.size)] = 1.0
        G = np.matmul(Ab.T[None, :, :] * W[:, None, :], Ab)  # (N, 2D+1, 2D+1)
        Dg[:-1] += G[:, :D, :D]
        Dg[1:] += G[:, D : 2 * D, D : 2 * D]
        U += G[:, :D, D : 2 * D]
        Atb[:-1] += G[:, :D, 2 * D]
        Atb[1:] += G[:, D : 2 * D, 2 * D]

    # ------------------------------------------------------------------ gtsam factors
    def factors(self) -> List[gtsam.CustomFactor]:
        """The gtsam factors of the group (support factors, then interpolated), reading this batch."""
        out = []
        noise = noise_model(self.sigmas)
        for slot, i in enumerate(self.supports):
            out.append(gtsam.CustomFactor(noise, [self.keys[int(i)]], partial(_batch_factor_error, self, slot)))
        if self.intervals.size:
            noise_i = noise_model(np.tile(self.sigmas, self.interpolator.n_interp))
            S = self.supports.size
            for slot, t in enumerate(self.intervals):
                keys = [self.keys[int(t)], self.keys[int(t) + 1]]
                out.append(gtsam.CustomFactor(noise_i, keys, partial(_batch_factor_error, self, S + slot)))
        return out

    def _slot(self, slot: int) -> Tuple[Tuple[int, ...], int, int]:
        """(own support indices, first stacked-state row, number of rows) of factor ``slot``."""
        S = self.supports.size
        if slot < S:
            return (int(self.supports[slot]),), slot, 1
        t = int(self.intervals[slot - S])
        m = self.interpolator.n_interp
        return (t, t + 1), S + (slot - S) * m, m

    def factor_error(self, slot: int, values: gtsam.Values, H) -> np.ndarray:
        """Residual of factor ``slot`` at ``values`` and, into ``H``, its Jacobian blocks (gtsam's protocol).

        Reads the batch evaluation of the whole trajectory when ``values`` holds every
        support (evaluated again only when this factor's own supports changed), else
        evaluates the kernel on the factor's own states.
        """
        own, base, count = self._slot(slot)
        states = [values.atVector(self.keys[i]) for i in own]
        X = self._X
        if X is None or not all(X[i].tobytes() == x.tobytes() for i, x in zip(own, states)):
            try:
                X = np.stack([values.atVector(k) for k in self.keys])
            except RuntimeError:  # not a whole trajectory: this factor's own states only
                return self._alone(slot, states, H)
        e, rows = self._evaluate(X, H is not None)
        if H is not None:
            st, pr, D = rows
            mine = (st >= base) & (st < base + count)
            self._fill(slot, st[mine] - base, pr[mine], D[mine], states[0].size, H)
        return e[base : base + count].reshape(-1)

    def _alone(self, slot: int, states, H) -> np.ndarray:
        n = states[0].size // 2
        S = self.supports.size
        if slot < S:
            Q = states[0][None, :n]
        else:
            Q = self.interpolator.interpolate_positions(states[0], states[1])
        geometry = self.kernel.evaluate(Q, cutoff=self._cutoff)
        e = np.maximum(self.eps - geometry.d, 0.0)
        if H is not None:
            st, pr = np.nonzero(e > 0.0)
            self._fill(slot, st, pr, -self.kernel.jacobian_rows(geometry, st, pr), 2 * n, H)
        return e.reshape(-1)

    def _fill(self, slot: int, local: np.ndarray, pairs: np.ndarray, D: np.ndarray, dim: int, H) -> None:
        """Jacobian blocks of factor ``slot`` from its active rows (local state, pair, -dd/dq)."""
        n, P = dim // 2, self.n_pairs
        if slot < self.supports.size:
            Hx = np.zeros((P, dim))
            Hx[pairs, :n] = D
            H[0] = Hx
            return
        ip = self.interpolator
        m = ip.n_interp
        H0, H1 = np.zeros((m * P, dim)), np.zeros((m * P, dim))
        r = local * P + pairs
        H0[r] = np.matmul(D[:, None, :], ip.Lambdas_q[local])[:, 0, :]
        H1[r] = np.matmul(D[:, None, :], ip.Psis_q[local])[:, 0, :]
        H[0], H[1] = H0, H1


def _batch_factor_error(batch: CollisionBatch, slot: int, this, values, H) -> np.ndarray:
    return batch.factor_error(slot, values, H)
