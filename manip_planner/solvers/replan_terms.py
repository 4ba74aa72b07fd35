r"""The replanner's graph as batch-solver terms (METHOD.md sections 6 and 18).

:func:`replan_problem` turns the factors an iSAM2 replanner holds (a
:class:`~manip_planner.solvers.trajectory_graph.TrajectoryGraph` from
:func:`~manip_planner.solvers.replan_steps.active_graph`) into the
:class:`~manip_planner.solvers.chain_terms.ChainProblem` that
:func:`~manip_planner.solvers.chain_lm.optimize_problem` minimizes, with the kernels the batch
solver uses: the linear factors (start prior, GP priors, end at rest, a pinned state) as
constant normal blocks read once from gtsam (:class:`~manip_planner.solvers.chain_terms.LinearRows`,
exact: the factors are linear), the goal through its direct kernel
(:class:`~manip_planner.factors.goal.GoalTerm`), the limit hinges as exact rows and the
singularity and collision groups as their batched kernels. The problem is made once per
set of factors (a goal move or a pin makes a new one) and evaluates the same error as the
gtsam graph (``test/solvers/test_replan_terms.py``), without a Python callback per factor.
"""

from __future__ import annotations

import math
from typing import Dict, List, Optional, Sequence

import gtsam
import numpy as np

from manip_planner.exceptions import InvalidInputError
from manip_planner.factors.goal import GoalTerm
from manip_planner.solvers.chain_graph import _with_kind
from manip_planner.solvers.chain_lm import HingeRows
from manip_planner.solvers.chain_terms import ChainProblem, GtsamTerms, LinearRows, LinearSystem, term_errors_by_type
from manip_planner.solvers.trajectory_graph import TrajectoryGraph

__all__ = ["LINEAR_KINDS", "replan_problem", "problem_error", "problem_error_by_type"]

#: Factor types that are gtsam linear factors (``factors/linear.py``): constant rows.
LINEAR_KINDS = ("start", "gp_prior", "end_velocity", "fixed_state")


def _linear_rows(kind: str, factors: Sequence, keys: Sequence[int], D: int) -> List[LinearRows]:
    """The whitened rows of linear gtsam factors (unary or on consecutive supports) as :class:`LinearRows`.

    One group, ordered by interval; two when there are as many factors as intervals but not one
    on each (:class:`LinearSystem` reads a group of that size as one factor per interval, in order).
    """
    n_blocks = len(keys)
    position = {key: i for i, key in enumerate(keys)}
    ts, Ms, bs = [], [], []
    for factor in factors:
        fkeys = list(factor.keys())
        zero = gtsam.Values()
        for key in fkeys:
            zero.insert(key, np.zeros(D))
        # r(x) = A x - b exactly (the factors are linear): the linearization at 0 gives A and b
        A, b = factor.linearize(zero).jacobian()
        blocks = {position[key]: A[:, j * D : (j + 1) * D] for j, key in enumerate(fkeys)}
        t = min(min(blocks), n_blocks - 2)  # a factor on x_N alone: interval N-1, second block
        if max(blocks) > t + 1 or len(blocks) != len(fkeys):
            raise InvalidInputError("factors", fkeys, "a linear factor must be unary or join consecutive supports")
        M = np.zeros((A.shape[0], 2 * D))
        for i, block in blocks.items():
            M[:, (i - t) * D : (i - t + 1) * D] = block
        ts.append(t)
        Ms.append(M)
        bs.append(np.asarray(b, dtype=float))
    order = np.argsort(ts, kind="stable")
    ts = np.asarray(ts)[order]
    m = max(M.shape[0] for M in Ms)
    # pad to a common row count (zero rows add nothing)
    M = np.zeros((len(Ms), m, 2 * D))
    B = np.zeros((len(Ms), m))
    for row, i in enumerate(order):
        M[row, : Ms[i].shape[0]] = Ms[i]
        B[row, : bs[i].size] = bs[i]
    if ts.size == n_blocks - 1 and not np.array_equal(ts, np.arange(n_blocks - 1)):
        return [LinearRows(kind, ts[:-1], M[:-1], B[:-1]), LinearRows(kind, ts[-1:], M[-1:], B[-1:])]
    return [LinearRows(kind, ts, M, B)]


def replan_problem(
    tg: TrajectoryGraph,
    keys: Sequence[int],
    D: int,
    robot,
    goal_data,
    goal_position: np.ndarray,
    goal_rotation: Optional[np.ndarray],
) -> ChainProblem:
    """The terms of ``tg`` (the replanner's active factors) for :func:`optimize_problem`.

    Parameters
    ----------
    tg : TrajectoryGraph
        Factors on the supports ``keys``; its ``hinges`` and ``batched`` stand in for their
        factors, its ``goal_indices`` name the goal factor (at most one, on the last support).
    keys : sequence of int
        gtsam keys of X(0) .. X(N).
    D : int
        State dimension 2n.
    robot : RobotModel
    goal_data : callable
        Returns the goal term's work buffer.
    goal_position, goal_rotation : np.ndarray
        The goal of ``tg``'s goal factor (m; (3, 3) or None); its sigmas are read from the factor.
    """
    n_blocks = len(keys)
    skipped = {h.index for h in tg.hinges}
    for b in tg.batched:
        skipped.update(b.indices)
    linear: Dict[str, list] = {}
    leftover: List[tuple] = []
    goal_terms: List[GoalTerm] = []
    for i, kind in enumerate(tg.types):
        factor = tg.graph.at(i)
        if factor is None or i in skipped:
            continue
        if kind in LINEAR_KINDS:
            linear.setdefault(kind, []).append(factor)
        elif i in tg.goal_indices and list(factor.keys()) == [keys[-1]]:
            sigmas = np.asarray(factor.noiseModel().sigmas(), dtype=float)
            goal_terms.append(GoalTerm(robot, goal_data, n_blocks - 1, goal_position, goal_rotation, sigmas))
        else:
            leftover.append((factor, kind))
    groups = [rows for kind, factors in linear.items() for rows in _linear_rows(kind, factors, keys, D)]
    terms: list = [LinearSystem(groups, n_blocks)] if groups else []
    terms += goal_terms
    for b in tg.batched:
        terms.append(_with_kind(b, {tg.types[i] for i in b.indices}))
    if leftover:
        terms.append(GtsamTerms(leftover, keys))
    return ChainProblem(terms, HingeRows(tg.hinges, n_blocks, D), n_blocks, D)


def problem_error(problem: ChainProblem, X: np.ndarray) -> float:
    """Error of ``problem`` at support states X (N+1, D) (as ``optimize_problem`` evaluates it); inf when not finite."""
    e = float(sum(term.error(X) for term in problem.terms))
    rows = problem.hinges
    if not rows.empty:
        e += rows.cost(rows.z(X))
    return e if math.isfinite(e) else math.inf


def problem_error_by_type(problem: ChainProblem, X: np.ndarray) -> Dict[str, float]:
    """:func:`problem_error` summed per factor type."""
    out: Dict[str, float] = {}
    for term in problem.terms:
        for kind, v in term_errors_by_type(term, X, term.error(X)).items():
            out[kind] = out.get(kind, 0.0) + v
    rows = problem.hinges
    if not rows.empty:
        for kind, v in rows.cost_by_type(rows.z(X)).items():
            out[kind] = out.get(kind, 0.0) + v
    return out
