r"""The terms of the batch solver: a trajectory graph as numpy kernels (METHOD.md section 18).

:func:`manip_planner.solvers.chain_lm.optimize_problem` minimizes a :class:`ChainProblem`:
a list of *terms*, each with ``error(X) -> float`` and ``add_normal(X, Dg, U, Atb)``
(its whitened Gauss-Newton terms added in place to the block-tridiagonal normal
equations, ``Dg`` (N+1, D, D), ``U`` (N, D, D), ``Atb`` (N+1, D), error
``1/2 |A dx - b|^2``), optionally ``correct(states, d)`` (a second-order correction after
a step, the goal's) and ``kind`` or ``error_by_type(X)`` (the report per factor type),
plus the exact hinge rows of the limits (:class:`~manip_planner.solvers.chain_lm.HingeRows`).

* :class:`LinearRows` / :class:`LinearSystem`: the pre-whitened linear factors (GP prior,
  start prior, end at rest). Their normal blocks ``A^T A`` are constant: formed once per
  graph, not relinearized; only ``A^T b`` and the error are evaluated at each state, in
  numpy. Rows are those of :mod:`manip_planner.factors.linear` (one definition each).
* :class:`~manip_planner.factors.goal.GoalTerm`: the goal through a direct kinematic
  kernel, with its second-order correction.
* :class:`~manip_planner.factors.singularity.SingularityBatch` and the batched collision
  groups of the graph: one kernel call per linearization.
* :class:`GtsamTerms`: any remaining gtsam factors, linearized by gtsam.

A problem is re-weighted (continuation stages, feasibility rounds) by making new terms
from the same cached structure (:func:`manip_planner.solvers.graph.FactorBuilder.chain_problem`),
never by rebuilding gtsam factors.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Sequence

import gtsam
import numpy as np

from manip_planner.exceptions import InvalidInputError

__all__ = ["LinearRows", "LinearSystem", "GtsamTerms", "ChainProblem", "term_errors_by_type"]


class LinearRows:
    """Pre-whitened affine residual rows ``r_t = M_t [x_t; x_{t+1}] - b_t`` on intervals ``ts``.

    Parameters
    ----------
    kind : str
        Factor type reported (``"gp_prior"``, ``"start"``, ``"end_velocity"``).
    ts : array_like of int
        Shape (k,): interval t of each factor (a unary factor on support 0 is on interval 0
        with zero columns for x_1; one on support N on interval N-1 with zero columns for x_{N-1}).
    M : np.ndarray
        Shape (k, m, 2D): whitened rows on ``[x_t; x_{t+1}]``.
    b : np.ndarray
        Shape (k, m): whitened right-hand sides.
    """

    def __init__(self, kind: str, ts, M: np.ndarray, b: np.ndarray):
        self.kind = kind
        self.ts = np.asarray(ts, dtype=np.int64)
        self.M = np.asarray(M, dtype=float)
        self.b = np.asarray(b, dtype=float)
        self.D = self.M.shape[2] // 2
        self.G = self.M.transpose(0, 2, 1) @ self.M  # (k, 2D, 2D), constant

    @classmethod
    def pair(cls, kind: str, ts, A_first: np.ndarray, A_second: np.ndarray, b: np.ndarray) -> LinearRows:
        """The same rows ``A_first x_t + A_second x_{t+1} - b`` on every interval of ``ts``."""
        ts = np.asarray(ts, dtype=np.int64)
        M = np.concatenate((A_first, A_second), axis=1)
        return cls(kind, ts, np.broadcast_to(M, (ts.size,) + M.shape), np.broadcast_to(b, (ts.size, b.size)))

    @classmethod
    def unary(cls, kind: str, block: int, n_blocks: int, A: np.ndarray, b: np.ndarray) -> LinearRows:
        """Rows ``A x_block - b`` of one support state."""
        Z = np.zeros_like(A)
        if block < n_blocks - 1:
            return cls(kind, [block], np.concatenate((A, Z), axis=1)[None], b[None])
        return cls(kind, [block - 1], np.concatenate((Z, A), axis=1)[None], b[None])

    def residual(self, X: np.ndarray) -> np.ndarray:
        """Whitened residuals at support states X (N+1, D), shape (k, m)."""
        pairs = np.concatenate((X[self.ts], X[self.ts + 1]), axis=1)
        return np.matmul(self.M, pairs[:, :, None])[..., 0] - self.b

    def error(self, X: np.ndarray) -> float:
        r = self.residual(X)
        return 0.5 * float(np.sum(r * r))


class LinearSystem:
    """Several :class:`LinearRows` with their constant normal blocks summed once.

    ``add_normal`` adds the constant ``A^T A`` and ``-A^T r(X)``; ``error`` is
    ``1/2 |r(X)|^2``. Exactly the Gauss-Newton model gtsam's linearization of the
    :mod:`~manip_planner.factors.linear` factors gives, without relinearizing them.
    """

    kind = None  # several factor types: see error_by_type
    indices = ()

    def __init__(self, groups: Sequence[LinearRows], n_blocks: int):
        self.groups = list(groups)
        D = self.groups[0].D if self.groups else 0
        self.D = D
        n_int = max(n_blocks - 1, 0)
        self.Dg = np.zeros((n_blocks, D, D))
        self.U = np.zeros((n_int, D, D))
        for g in self.groups:
            np.add.at(self.Dg, g.ts, g.G[:, :D, :D])
            np.add.at(self.Dg, g.ts + 1, g.G[:, D:, D:])
            np.add.at(self.U, g.ts, g.G[:, :D, D:])
        # All rows stacked per interval (zero-padded): the residual of every group in one product.
        fill = np.zeros(n_int, dtype=np.int64)
        for g in self.groups:
            np.add.at(fill, g.ts, g.M.shape[1])
        width = int(fill.max()) if n_int and self.groups else 0
        self.M = np.zeros((n_int, width, 2 * D))
        self.b = np.zeros((n_int, width))
        fill[:] = 0
        for g in self.groups:
            m = g.M.shape[1]
            ts, order = g.ts, np.arange(g.ts.size)
            while order.size:  # one pass per repetition of an interval within the group
                _, first = np.unique(ts[order], return_index=True)
                pick = order[first]  # distinct intervals: one fancy assignment
                t = ts[pick]
                cols = fill[t][:, None] + np.arange(m)
                self.M[t[:, None], cols] = g.M[pick]
                self.b[t[:, None], cols] = g.b[pick]
                fill[t] += m
                order = np.delete(order, first)
        self.Mt = self.M.transpose(0, 2, 1)

    def residual(self, X: np.ndarray) -> np.ndarray:
        """Whitened residuals of all rows at support states X (N+1, D), shape (N, rows); padding rows 0."""
        pairs = np.concatenate((X[:-1], X[1:]), axis=1)
        return np.matmul(self.M, pairs[:, :, None])[..., 0] - self.b

    def error(self, X: np.ndarray) -> float:
        if not self.groups:
            return 0.0
        r = self.residual(X).reshape(-1)
        return 0.5 * float(np.dot(r, r))

    def error_by_type(self, X: np.ndarray) -> Dict[str, float]:
        out: Dict[str, float] = {}
        for g in self.groups:
            out[g.kind] = out.get(g.kind, 0.0) + g.error(X)
        return out

    def add_normal(self, X: np.ndarray, Dg: np.ndarray, U: np.ndarray, Atb: np.ndarray) -> None:
        if not self.groups:
            return
        Dg += self.Dg
        U += self.U
        h = np.matmul(self.Mt, self.residual(X)[:, :, None])[..., 0]  # (N, 2D)
        D = self.D
        Atb[:-1] -= h[:, :D]
        Atb[1:] -= h[:, D:]


def _normal_blocks(lin: gtsam.GaussianFactorGraph, n_blocks: int, D: int):
    """Block-tridiagonal normal equations of a linearized chain graph.

    The linear graph's error is ``1/2 ||A dx - b||^2``. Returns the diagonal blocks
    ``Dg`` (n_blocks, D, D) and the super-diagonal blocks ``U`` (n_blocks-1, D, D) of
    ``A^T A``, the vector ``A^T b`` (n_blocks, D), and the row data ``(R, rhs, kmin)``
    (each row's coefficients on its first block and the next, its right-hand side and
    its first block), used to read single factors back.
    """
    S = lin.sparseJacobian_()
    nv = n_blocks * D
    rows = S[0].astype(np.int64) - 1
    cols = S[1].astype(np.int64) - 1
    vals = S[2]
    n_rows = int(rows.max()) + 1 if rows.size else 0
    if cols.size and int(cols.max()) > nv:
        raise InvalidInputError("graph", int(cols.max()), f"expects {n_blocks} vector values of dimension {D}")
    is_rhs = cols == nv
    rhs = np.zeros(n_rows)
    rhs[rows[is_rhs]] = vals[is_rhs]
    rows, cols, vals = rows[~is_rhs], cols[~is_rhs], vals[~is_rhs]
    block = cols // D
    kmin = np.full(n_rows, n_blocks - 1, dtype=np.int64)
    np.minimum.at(kmin, rows, block)
    local = cols - D * kmin[rows]
    if local.size and int(local.max()) >= 2 * D:
        raise InvalidInputError("graph", "factor keys", "a factor joins supports that are not consecutive")
    R = np.zeros((n_rows, 2 * D))
    R[rows, local] = vals
    # Pad the rows of each first block into one array and form R_k^T R_k for all k at once.
    order = np.argsort(kmin, kind="stable")
    counts = np.bincount(kmin, minlength=n_blocks)
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    ks = kmin[order]
    pos = np.arange(n_rows) - starts[ks]
    P = np.zeros((n_blocks, int(counts.max()) if n_rows else 1, 2 * D))
    P[ks, pos] = R[order]
    Pb = np.zeros(P.shape[:2])
    Pb[ks, pos] = rhs[order]
    Pt = P.transpose(0, 2, 1)
    G = Pt @ P  # (n_blocks, 2D, 2D)
    h = np.einsum("kij,kj->ki", Pt, Pb)  # (n_blocks, 2D)
    Dg = G[:, :D, :D].copy()
    Dg[1:] += G[:-1, D:, D:]
    U = G[:-1, :D, D:].copy()
    Atb = h[:, :D].copy()
    Atb[1:] += h[:-1, D:]
    return Dg, U, Atb, (R, rhs, kmin)


class _GoalCorrection:
    """Second-order correction of a unary equality-like factor (the goal).

    After a step ``d`` the factor's whitened residual differs from the linear
    prediction ``r + A d`` by ``delta``; the minimum-norm change of its state that
    removes ``delta`` to first order is ``-A^T (A A^T)^-1 delta``.
    """

    def __init__(self, factor, rows: slice):
        self.factor = factor
        self.rows = rows
        self.key_block = None
        self.A = None
        self.r = None

    def prepare(self, R: np.ndarray, rhs: np.ndarray, kmin: np.ndarray, D: int) -> None:
        self.key_block = int(kmin[self.rows.start])
        self.A = R[self.rows, :D]
        self.r = -rhs[self.rows]

    def apply(self, states: np.ndarray, d: np.ndarray, keys: Sequence[int]) -> None:
        """Correct ``states`` (= x + d, modified in place) at the factor's support."""
        k = self.key_block
        values = gtsam.Values()
        values.insert(keys[k], states[k])
        actual = np.asarray(self.factor.whitenedError(values), dtype=float)
        delta = actual - (self.r + self.A @ d[k])
        if not np.all(np.isfinite(delta)):
            return
        AAt = self.A @ self.A.T
        try:
            states[k] -= self.A.T @ np.linalg.solve(AAt, delta)
        except np.linalg.LinAlgError:
            states[k] -= self.A.T @ np.linalg.lstsq(AAt, delta, rcond=None)[0]


class GtsamTerms:
    """gtsam factors that have no direct kernel, linearized by gtsam (one call per linearization).

    Parameters
    ----------
    factors : sequence of (factor, kind)
        Unary factors or factors on consecutive supports of ``keys``.
    keys : sequence of int
        gtsam keys of the supports X(0) .. X(N).
    """

    indices = ()

    def __init__(self, factors, keys: Sequence[int]):
        self.graph = gtsam.NonlinearFactorGraph()
        self.kinds: List[str] = []
        for factor, kind in factors:
            self.graph.add(factor)
            self.kinds.append(kind)
        self.keys = list(keys)
        self.corrections: list = []

    @property
    def empty(self) -> bool:
        return not self.kinds

    @property
    def kind(self):
        """The factor type of every factor, or None when they have several (see :meth:`error_by_type`)."""
        kinds = set(self.kinds)
        return kinds.pop() if len(kinds) == 1 else None

    def values(self, X: np.ndarray) -> gtsam.Values:
        values = gtsam.Values()
        for key, x in zip(self.keys, X):
            values.insert(key, x)
        return values

    def error(self, X: np.ndarray) -> float:
        return float(self.graph.error(self.values(X))) if self.kinds else 0.0

    def error_by_type(self, X: np.ndarray) -> Dict[str, float]:
        values = self.values(X)
        out: Dict[str, float] = {}
        for i, kind in enumerate(self.kinds):
            out[kind] = out.get(kind, 0.0) + float(self.graph.at(i).error(values))
        return out

    def add_normal(self, X: np.ndarray, Dg: np.ndarray, U: np.ndarray, Atb: np.ndarray) -> None:
        if not self.kinds:
            return
        lin = self.graph.linearize(self.values(X))
        dg, u, atb, (R, rhs, kmin) = _normal_blocks(lin, X.shape[0], X.shape[1])
        Dg += dg
        U += u
        Atb += atb
        for c in self.corrections:
            c.prepare(R, rhs, kmin, X.shape[1])

    def correct(self, states: np.ndarray, d: np.ndarray) -> None:
        for c in self.corrections:
            c.apply(states, d, self.keys)


def term_errors_by_type(term, X: np.ndarray, value: float) -> Dict[str, float]:
    """A term's error per factor type: ``{term.kind: value}`` (``value`` = its error at X) when it
    has one type, else its ``error_by_type(X)``; a term with neither is reported under its class name."""
    kind = getattr(term, "kind", None)
    if kind is not None:
        return {kind: value}
    by_type = getattr(term, "error_by_type", None)
    if by_type is not None:
        return by_type(X)
    return {type(term).__name__: value}


@dataclass
class ChainProblem:
    """What :func:`~manip_planner.solvers.chain_lm.optimize_problem` minimizes.

    Attributes
    ----------
    terms : list
        Terms (see the module notes), evaluated in this order.
    hinges : HingeRows
        The exact limit hinge rows (per-row factor types in ``hinges.kinds``).
    n_blocks, D : int
        Number of support states N+1 and their dimension 2n.
    """

    terms: list
    hinges: object
    n_blocks: int
    D: int
    extras: dict = field(default_factory=dict)
