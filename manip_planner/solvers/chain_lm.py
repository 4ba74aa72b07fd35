r"""Levenberg-Marquardt for trajectory graphs, with exact steps through linear hinges.

The batch solver of :mod:`manip_planner.solvers.batch` (METHOD.md section 5). It optimizes a
:class:`~manip_planner.solvers.graph.TrajectoryGraph` on the support states ``X(0) .. X(N)``
(each a vector of dimension D = 2n) whose factors are unary or join consecutive
supports, so that every linear system is block tridiagonal. The steps are computed here.

Why not gtsam's own optimizer: on the singularity-aware problems it needs tens of
iterations, because two kinds of factor make the Gauss-Newton model of a long step
wrong (measured by comparing predicted and actual error changes factor by factor):

* the joint-limit hinges ``max(0, z - hi) + max(0, lo - z)`` of states that are
  linear in the support states (GP interpolation, METHOD.md section 4). A
  linearization only sees the rows that are violated *now*, so a step that drives
  other velocities through their limits is predicted to be free and turns out to
  cost thousands. Here these hinges are :class:`LinearHinge` rows evaluated exactly:
  each step minimizes the Gauss-Newton model of the other factors plus the exact
  piecewise-quadratic hinge cost, by a semismooth Newton (active-set) iteration
  (:func:`_damped_step`);
* the goal, a position residual with sigma 1e-4 m: its curvature over a step of a
  tenth of a radian is worth hundreds of sigmas. A second-order correction moves the
  final configuration by the minimum-norm change that cancels the residual the
  linear model did not predict (:func:`_goal_correction`).

The damping follows Nielsen's rule (shrink by ``max(1/3, 1 - (2 rho - 1)^3)`` after a
step with gain ratio ``rho``, grow by a doubling factor after a rejected one), on the
identity of the whitened system, like gtsam's default.

Cost of one iteration: the terms of a :class:`~manip_planner.solvers.chain_terms.ChainProblem`
add their Gauss-Newton terms directly (the linear factors' constant normal blocks, the goal
kernel, one batched kernel call for all singularity factors,
:class:`~manip_planner.factors.singularity.SingularityBatch`, METHOD.md section 18), one
error evaluation per trial step and a few banded LAPACK step solves
(:mod:`manip_planner.solvers.banded`, tens of microseconds each; the trials of one
linearization share their set-up, :mod:`manip_planner.solvers.hinge_step`, METHOD.md
section 23), so the time grows linearly with N. :func:`optimize_chain` runs the same
iteration on a gtsam graph, linearizing the factors without a direct kernel through gtsam.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass
from typing import Dict, Optional, Sequence

import gtsam
import numpy as np

from manip_planner.exceptions import InvalidInputError
from manip_planner.solvers import progress
from manip_planner.solvers.banded import solve_block_tridiagonal
from manip_planner.solvers.chain_terms import (
    ChainProblem,
    GtsamTerms,
    _GoalCorrection,
    _normal_blocks,  # noqa: F401  (re-exported: the chain normal equations)
    term_errors_by_type,
)
from manip_planner.solvers.hinge_step import DampedSteps, _quad  # noqa: F401  (_quad: re-exported)

__all__ = ["LinearHinge", "HingeRows", "LMSettings", "LMResult", "optimize_chain", "optimize_problem", "hinge_cost"]

#: Semismooth Newton solves per trial step at most (see ``_damped_step``).
MAX_ACTIVE_SET_ITERATIONS = 4
#: Gain ratio below which a step is rejected.
MIN_GAIN_RATIO = 1e-3
#: A run stops after this many consecutive accepted steps that each lower the error by
#: less than the tolerances (one such step is often a heavily damped one, not the end).
STOP_AFTER = 2


@dataclass(frozen=True)
class LinearHinge:
    """Hinge rows of a state that is linear in two consecutive supports (a limit factor).

    The factor at graph index ``index`` has the residual ``w * (max(0, z - upper) +
    max(0, lower - z))`` with ``z = A_first x_t + A_second x_{t+1}``, ``t = first``.

    Attributes
    ----------
    index : int
        Index of the factor in its :class:`~manip_planner.solvers.graph.TrajectoryGraph`.
    first : int
        Support index t of the first state (0 <= t < N).
    A_first, A_second : np.ndarray
        Shape (m, D) each: the rows of z on x_t and x_{t+1} (units of z per unit of x).
    lower, upper : np.ndarray
        Shape (m,): bounds of z (rad, rad/s); +-inf disables a side.
    inv_sigma : np.ndarray
        Shape (m,): 1 / sigma of each row.
    kind : str
        Factor type (``"limits"`` or ``"acceleration_limits"``), for reports and re-weighting.
    """

    index: int
    first: int
    A_first: np.ndarray
    A_second: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    inv_sigma: np.ndarray
    kind: str = "limits"


@dataclass(frozen=True)
class LMSettings:
    """Stopping and damping settings of :func:`optimize_chain`.

    Attributes
    ----------
    max_iterations : int
        Accepted steps at most.
    relative_error_tol : float
        Stop after an accepted step that lowers the error by less than this fraction.
    absolute_error_tol : float
        Stop after an accepted step that lowers the error by less than this.
    lambda_initial : float
        Initial damping (whitened units, like gtsam's ``lambdaInitial``).
    lambda_max : float
        Give up when the damping exceeds this.
    deadline : float, optional
        ``time.perf_counter()`` value after which no further iteration starts
        (METHOD.md section 14); None = no deadline.
    """

    max_iterations: int = 30
    relative_error_tol: float = 1e-2
    absolute_error_tol: float = 1e-3
    lambda_initial: float = 1e2
    lambda_max: float = 1e12
    deadline: Optional[float] = None


@dataclass(frozen=True)
class LMResult:
    """Outcome of :func:`optimize_chain`.

    Attributes
    ----------
    states : np.ndarray
        Shape (N+1, D): the optimized support states.
    iterations : int
        Accepted steps.
    hit_limit : bool
        True when ``max_iterations`` steps were taken without meeting a tolerance.
    lambda_final : float
        Damping at the end (a warm start for a following stage).
    error : float
        Graph error at ``states`` (inf when it is not finite).
    finite : bool
        False when the linearization or the error stopped being finite.
    timed_out : bool
        True when the deadline stopped the run (``states`` is the best so far).
    error_by_type : dict
        ``error`` split per factor type (empty when not finite).
    """

    states: np.ndarray
    iterations: int
    hit_limit: bool
    lambda_final: float
    error: float
    finite: bool
    timed_out: bool = False
    error_by_type: Dict[str, float] = None


class HingeRows:
    """All :class:`LinearHinge` rows of a graph, padded per interval for vectorized evaluation.

    Row r of interval t has coefficients ``M[t, r]`` (2D,) on ``[x_t; x_{t+1}]``;
    padding rows have zero coefficients and infinite bounds.
    """

    def __init__(self, hinges: Sequence[LinearHinge], n_blocks: int, D: int):
        self.empty = len(hinges) == 0
        self.kinds: Dict[str, np.ndarray] = {}  # factor type -> mask (N, rows)
        if self.empty:
            return
        n_int = max(n_blocks - 1, 1)
        per = [[] for _ in range(n_int)]
        for h in hinges:
            if not 0 <= h.first < n_int:
                raise InvalidInputError("hinges", h.first, f"interval index must lie in [0, {n_int - 1}]")
            per[h.first].append(h)
        size = max(sum(h.lower.size for h in group) for group in per)
        self.M = np.zeros((n_int, size, 2 * D))
        self.lo = np.full((n_int, size), -np.inf)
        self.hi = np.full((n_int, size), np.inf)
        self.w2 = np.zeros((n_int, size))
        for t, group in enumerate(per):
            r = 0
            for h in group:
                m = h.lower.size
                self.M[t, r : r + m, :D] = h.A_first
                self.M[t, r : r + m, D:] = h.A_second
                self.lo[t, r : r + m], self.hi[t, r : r + m] = h.lower, h.upper
                self.w2[t, r : r + m] = h.inv_sigma**2
                mask = self.kinds.setdefault(h.kind, np.zeros((n_int, size), dtype=bool))
                mask[t, r : r + m] = True
                r += m
        self.Mt = self.M.transpose(0, 2, 1)
        self.D = D
        self.size = size  # rows per interval
        # flat views (row t * size + r): what the damped steps gather their active rows from
        self.Mf = self.M.reshape(-1, 2 * D)
        self.lof, self.hif, self.w2f = self.lo.reshape(-1), self.hi.reshape(-1), self.w2.reshape(-1)

    def reweighted(self, weights: Dict[str, float]) -> HingeRows:
        """The same rows with the weights (1/sigma) of each factor type multiplied by ``weights[kind]``
        (types not named keep theirs; a weight 0 switches rows off)."""
        out = copy.copy(self)
        if self.empty:
            return out
        w2 = self.w2.copy()
        for kind, w in weights.items():
            mask = self.kinds.get(kind)
            if mask is not None and w != 1.0:
                w2[mask] *= float(w) ** 2
        out.w2, out.w2f = w2, w2.reshape(-1)
        return out

    def cost_by_type(self, z: np.ndarray) -> Dict[str, float]:
        """:meth:`cost` split per factor type (types whose rows are all switched off are left out)."""
        if self.empty:
            return {}
        e = self.excess(z)
        c = 0.5 * self.w2 * e * e
        return {kind: float(np.sum(c[mask])) for kind, mask in self.kinds.items() if np.any(self.w2[mask] > 0.0)}

    def z(self, X: np.ndarray) -> np.ndarray:
        """Hinge arguments at support states (or a step) X (N+1, D), shape (N, rows)."""
        pairs = np.concatenate((X[:-1], X[1:]), axis=1)
        return np.matmul(self.M, pairs[:, :, None])[..., 0]

    def excess(self, z: np.ndarray) -> np.ndarray:
        """Signed violation z - clip(z, lo, hi)."""
        return z - np.minimum(np.maximum(z, self.lo), self.hi)

    def cost(self, z: np.ndarray) -> float:
        """0.5 * sum w^2 hinge(z)^2."""
        e = self.excess(z)
        return 0.5 * float(np.sum(self.w2 * e * e))

    def gram(self, weight: np.ndarray, offset: np.ndarray, ts: Optional[np.ndarray] = None):
        """Normal-equation terms of the rows ``sqrt(weight) (M [d_t; d_{t+1}] + offset)``.

        Returns ``G`` (N, 2D, 2D), the Gram matrix of each interval's rows, and ``r``
        (N, 2D), ``M^T weight offset``: the rows add ``G`` to the matrix and subtract
        ``r`` from the right-hand side. With ``ts`` (k,), only those intervals: ``weight``
        and ``offset`` are then their rows, shape (k, rows), and G, r have k entries.
        """
        M = self.M if ts is None else self.M[ts]
        Mt = self.Mt if ts is None else M.transpose(0, 2, 1)
        G = Mt @ (M * weight[..., None])
        r = np.matmul(Mt, (weight * offset)[..., None])[..., 0]
        return G, r

    def active_terms(self, active: np.ndarray, offset: np.ndarray):
        """:meth:`gram` of the rows ``active`` (N, rows) only, with weights ``w2``: the intervals ``ts``
        (k,) that have such rows, their Gram matrices ``G`` (k, 2D, 2D) and ``r`` (k, 2D)."""
        ts = np.flatnonzero(active.any(axis=1))
        G, r = self.gram((self.w2 * active)[ts], np.where(active, offset, 0.0)[ts], ts)
        return ts, G, r

    def add_rows(self, Dg: np.ndarray, U: np.ndarray, rhs: np.ndarray, weight: np.ndarray, offset: np.ndarray) -> None:
        """Add the rows ``sqrt(weight) (M [d_t; d_{t+1}] + offset)`` to the normal equations in place."""
        D = self.D
        G, r = self.gram(weight, offset)
        Dg[:-1] += G[:, :D, :D]
        Dg[1:] += G[:, D:, D:]
        U += G[:, :D, D:]
        rhs[:-1] -= r[:, :D]
        rhs[1:] -= r[:, D:]


def hinge_cost(hinges: Sequence[LinearHinge], states: np.ndarray) -> float:
    """Error of the hinge factors at support states of shape (N+1, D) (as gtsam computes it)."""
    states = np.asarray(states, dtype=float)
    h = HingeRows(hinges, states.shape[0], states.shape[1])
    return 0.0 if h.empty else h.cost(h.z(states))


# ----------------------------------------------------------------------------- linear algebra
def _solve(Dg: np.ndarray, U: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve the symmetric positive definite block-tridiagonal system (Dg, U) d = rhs.

    Banded LAPACK Cholesky (:func:`manip_planner.solvers.banded.solve_block_tridiagonal`); the
    systems of :func:`_damped_step` are normal equations plus damping. Raises
    ``numpy.linalg.LinAlgError`` when the system is not numerically positive definite.
    """
    return solve_block_tridiagonal(Dg, U, rhs)


def _damped_step(Dg, U, Atb, hinges: HingeRows, z0: np.ndarray, mu: float):
    """Approximately minimize the Gauss-Newton model plus the exact hinge cost plus ``mu/2 |d|^2``.

    The objective ``phi(d) = -Atb.d + 1/2 d^T (H + mu I) d + hinge cost(z0 + M d)`` is a
    strictly convex piecewise quadratic. Semismooth Newton (an active-set iteration):
    with the rows violated at the current iterate, each against the bound it violates
    there, ``phi`` is quadratic; its minimizer is the next iterate. It stops when the
    active set repeats, or after ``MAX_ACTIVE_SET_ITERATIONS`` solves (the pure
    iteration can cycle when the damping is small); the iterate with the lowest
    ``phi`` is returned, and the acceptance test of the caller uses its exact model
    decrease, so an inexact step is only less efficient, never wrong. The trials of one
    linearization share their set-up (:class:`~manip_planner.solvers.hinge_step.DampedSteps`).

    Returns
    -------
    d : np.ndarray
        Shape (n_blocks, D): the step.
    predicted : float
        Decrease of the undamped model (smooth quadratic plus exact hinges) at d.
    """
    return DampedSteps(Dg, U, Atb, hinges, z0, MAX_ACTIVE_SET_ITERATIONS).step(mu)


# ----------------------------------------------------------------------------- the optimizer
def optimize_chain(
    graph: gtsam.NonlinearFactorGraph,
    hinges: Sequence[LinearHinge],
    initial: np.ndarray,
    settings: LMSettings = LMSettings(),
    goal_indices: Sequence[int] = (),
    keys: Optional[Sequence[int]] = None,
    batched: Sequence = (),
) -> LMResult:
    """Levenberg-Marquardt on a chain graph, hinge rows exact (see the module notes).

    Parameters
    ----------
    graph : gtsam.NonlinearFactorGraph
        All factors, including the hinge factors (skipped here: ``hinges`` stands in for
        them). Each factor is unary or joins consecutive supports.
    hinges : sequence of LinearHinge
        The hinge factors of ``graph`` (by index), evaluated exactly in numpy.
    initial : np.ndarray
        Shape (N+1, D): initial support states.
    settings : LMSettings
    goal_indices : sequence of int
        Indices of unary factors that get the second-order correction (the goal).
    keys : sequence of int, optional
        gtsam keys of the supports (default ``X(0) .. X(N)``).
    batched : sequence
        Batched evaluations of groups of nonlinear factors of ``graph`` (e.g.
        :class:`~manip_planner.factors.singularity.SingularityBatch`): each has
        ``indices`` (the factors it stands in for, skipped in ``graph``),
        ``error(states) -> float`` and ``add_normal(states, Dg, U, Atb)``, which adds
        its whitened Gauss-Newton terms in place (raising ``FloatingPointError`` when
        they are not finite). One kernel call per group and linearization instead of
        one Python callback per factor.

    Returns
    -------
    LMResult

    Raises
    ------
    InvalidInputError
        When a factor joins supports that are not consecutive, or the states do not
        match the graph.

    Notes
    -----
    The remaining factors of ``graph`` are linearized by gtsam at every iteration
    (:class:`~manip_planner.solvers.chain_terms.GtsamTerms`); the planner's batch solver
    uses :func:`optimize_problem` on a :class:`~manip_planner.solvers.chain_terms.ChainProblem`
    instead, which has direct kernels for them. Both run the same iteration.
    """
    X0 = np.array(initial, dtype=float)
    if X0.ndim != 2:
        raise InvalidInputError("initial", X0.shape, "must be support states of shape (N+1, D)")
    n_blocks, D = X0.shape
    if keys is None:
        keys = [gtsam.symbol("x", i) for i in range(n_blocks)]
    skipped = {h.index for h in hinges}
    for term in batched:
        skipped.update(term.indices)
    leftover = []
    corrections = []
    offset = 0
    goal_set = set(goal_indices)
    for i in range(graph.size()):
        factor = graph.at(i)
        if factor is None or i in skipped:
            continue
        leftover.append((factor, "factor"))
        dim = int(factor.dim())
        if i in goal_set and len(factor.keys()) == 1:
            corrections.append(_GoalCorrection(factor, slice(offset, offset + dim)))
        offset += dim
    smooth = GtsamTerms(leftover, keys)
    smooth.corrections = corrections
    problem = ChainProblem([smooth, *batched], HingeRows(hinges, n_blocks, D), n_blocks, D)
    return optimize_problem(problem, X0, settings)


def optimize_problem(problem, initial: np.ndarray, settings: LMSettings = LMSettings()) -> LMResult:
    """Levenberg-Marquardt on a :class:`~manip_planner.solvers.chain_terms.ChainProblem` (see the module notes).

    Each iteration adds every term's Gauss-Newton terms to the block-tridiagonal normal
    equations (``add_normal``), computes the damped step with the exact hinges
    (:func:`_damped_step`), applies the terms' second-order corrections (``correct``)
    and evaluates the error once per trial step; the error per factor type is kept from
    the evaluations of the accepted steps (no extra evaluation at the end).

    Parameters
    ----------
    problem : ChainProblem
    initial : np.ndarray
        Shape (N+1, D): initial support states.
    settings : LMSettings

    Returns
    -------
    LMResult
    """
    X0 = np.array(initial, dtype=float)
    if X0.ndim != 2 or X0.shape != (problem.n_blocks, problem.D):
        raise InvalidInputError("initial", X0.shape, f"must be support states of shape {(problem.n_blocks, problem.D)}")
    n_blocks, D = X0.shape
    terms = [t for t in problem.terms if not getattr(t, "empty", False)]
    rows = problem.hinges
    correcting = [t for t in terms if hasattr(t, "correct")]

    def total_error(states: np.ndarray):
        """(error, the terms' errors, the hinge arguments at ``states`` or None)."""
        parts = [term.error(states) for term in terms]
        e = float(sum(parts))
        z = None
        if not rows.empty:
            z = rows.z(states)
            e += rows.cost(z)
        return (e if math.isfinite(e) else math.inf), parts, z

    def by_type(states: np.ndarray, parts, z) -> Dict[str, float]:
        out: Dict[str, float] = {}
        for term, value in zip(terms, parts):
            for kind, v in term_errors_by_type(term, states, value).items():
                out[kind] = out.get(kind, 0.0) + v
        if not rows.empty:
            for kind, v in rows.cost_by_type(z).items():
                out[kind] = out.get(kind, 0.0) + v
        return out

    X = X0
    err, parts, zX = total_error(X)
    if not math.isfinite(err):
        return LMResult(X, 0, False, settings.lambda_initial, math.inf, False, error_by_type={})
    mu, nu = float(settings.lambda_initial), 2.0
    iterations = 0
    converged = False
    finite = True
    small_steps = 0
    timed_out = False

    def result(hit=False, timed=False) -> LMResult:
        return LMResult(
            X,
            iterations,
            hit,
            mu,
            err if finite else math.inf,
            finite,
            timed,
            error_by_type=by_type(X, parts, zX) if finite else {},
        )

    while iterations < settings.max_iterations and not converged:
        progress.check_stop("optimizer")
        if settings.deadline is not None and time.perf_counter() >= settings.deadline:
            timed_out = True
            break
        Dg = np.zeros((n_blocks, D, D))
        U = np.zeros((n_blocks - 1, D, D))
        Atb = np.zeros((n_blocks, D))
        try:
            for term in terms:
                term.add_normal(X, Dg, U, Atb)
        except (RuntimeError, FloatingPointError):
            finite = False
            break
        if not (np.all(np.isfinite(Dg)) and np.all(np.isfinite(Atb))):
            finite = False
            break
        steps = DampedSteps(Dg, U, Atb, rows, zX, MAX_ACTIVE_SET_ITERATIONS)
        while True:
            progress.check_stop("optimizer")
            try:
                d, predicted = steps.step(mu)
            except np.linalg.LinAlgError:
                d, predicted = None, -1.0
            gain = -math.inf
            if d is not None and predicted > 0.0 and np.all(np.isfinite(d)):
                trial = X + d
                for term in correcting:
                    term.correct(trial, d)
                trial_err, trial_parts, trial_z = total_error(trial)
                gain = (err - trial_err) / predicted
            if gain > MIN_GAIN_RATIO:
                mu *= max(1.0 / 3.0, 1.0 - (2.0 * gain - 1.0) ** 3)
                nu = 2.0
                break
            mu *= nu
            nu *= 2.0
            if mu > settings.lambda_max:
                # No step lowers the error: a (local) minimum within rounding.
                return result()
            if settings.deadline is not None and time.perf_counter() >= settings.deadline:
                return result(timed=True)
        iterations += 1
        decrease = err - trial_err
        small = decrease < settings.absolute_error_tol or decrease < settings.relative_error_tol * err
        small_steps = small_steps + 1 if small else 0
        converged = small_steps >= STOP_AFTER
        X, err, parts, zX = trial, trial_err, trial_parts, trial_z
        progress.iteration_done(err, X)
    hit = iterations >= settings.max_iterations and not converged and not timed_out
    return result(hit and finite, timed_out)
