r"""Steps of an incremental update that need no iSAM2 (METHOD.md sections 6 and 9).

Used by :class:`~manip_planner.solvers.replanner.Replanner`: the goal projection that
warm-starts an update, the constant-velocity extrapolation of the past before a pinned
support, the graph error with batched factors evaluated by their kernels, and the
batch kernels restricted to the factors a graph still holds.
"""

from __future__ import annotations

import math
from typing import Dict, List, Tuple

import gtsam
import numpy as np

from manip_planner.factors.collision_batch import CollisionBatch
from manip_planner.factors.singularity import SingularityBatch
from manip_planner.solvers.graph import TrajectoryGraph, states_to_values

__all__ = ["ErrorGraph", "active_graph", "blend_pin", "extrapolate_past", "project_goal", "batch_subset"]


def project_goal(robot, data, states: np.ndarray, times: np.ndarray, k0: int, goal: np.ndarray) -> np.ndarray:
    """Move q_N by the minimum-norm change dq that puts the tool on ``goal`` (Gauss-Newton, base
    frame, m), blended in over the supports after ``k0`` with the smoothstep of METHOD.md section 9
    (moving q_N alone puts 6 dq / dt^2 into the last interval's acceleration).

    Parameters
    ----------
    robot : RobotModel
    data : work buffer of ``robot``
    states : np.ndarray
        Shape (N+1, 2n): support states (rad, rad/s).
    times : np.ndarray
        Shape (N+1,): support times, s.
    k0 : int
        The last support that stays (the pinned one, 0 without a pin).
    goal : np.ndarray
        Shape (3,): goal position of the tool, m.

    Returns
    -------
    np.ndarray
        Shape (N+1, 2n): the blended states (a copy).
    """
    n = robot.n_dof
    out = states.copy()
    q = out[-1, :n].copy()
    for _ in range(2):
        e = robot.tool_position(data, q) - goal
        J = robot.tool_jacobian(data, q)[:3]
        q = q - J.T @ np.linalg.solve(J @ J.T + 1e-12 * np.eye(3), e)
    dq = q - out[-1, :n]
    t0, tN = times[k0], times[-1]
    span = max(tN - t0, 1e-12)
    for i in range(k0 + 1, len(times)):
        u = (times[i] - t0) / span
        out[i, :n] += (3 * u * u - 2 * u**3) * dq
        out[i, n:] += (6 * u - 6 * u * u) / span * dq
    out[-1, :n] = q
    return out


def blend_pin(states: np.ndarray, times: np.ndarray, k: int, target: np.ndarray) -> np.ndarray:
    """Move support k onto a pinned state ``target`` and blend the change out by the end.

    Each joint's change ``(dq, dqd)`` at t_k is carried by the cubic Hermite ``p(t)`` with
    ``p(t_k) = dq``, ``p'(t_k) = dqd`` and ``p(t_N) = p'(t_N) = 0``, added to the positions
    (``p``) and velocities (``p'``) of the supports after k; the end state is unchanged.
    The supports before k are left alone (:func:`extrapolate_past` sets them).

    Parameters
    ----------
    states : np.ndarray
        Shape (N+1, 2n): support states (rad, rad/s).
    times : np.ndarray
        Shape (N+1,): support times, s.
    k : int
        The pinned support, 0 <= k < N (k = N only sets that state).
    target : np.ndarray
        Shape (2n,): the pinned state ``[q; qd]``.

    Returns
    -------
    np.ndarray
        Shape (N+1, 2n): the blended states (a copy).
    """
    out = np.array(states, dtype=float)
    n = out.shape[1] // 2
    delta = np.asarray(target, dtype=float) - out[k]
    out[k] = target
    span = float(times[-1] - times[k])
    if span <= 0.0:
        return out
    dq, dqd = delta[:n], delta[n:]
    for i in range(k + 1, len(times)):
        u = (times[i] - times[k]) / span
        h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
        d00, d10 = (6 * u**2 - 6 * u) / span, 3 * u**2 - 4 * u + 1
        out[i, :n] += h00 * dq + h10 * span * dqd
        out[i, n:] += d00 * dq + d10 * dqd
    return out


def extrapolate_past(states: np.ndarray, times: np.ndarray, k: int, n: int) -> np.ndarray:
    """x_i = Phi(t_i - t_k) x_k for i < k: zeroes the GP priors, all that joins the past states
    (the exact minimizer over them, which the solvers approach slowly: the prior is weak).

    ``states`` (N+1, 2n) is returned unchanged when ``k`` <= 0 or it is not finite.
    """
    if k <= 0 or not np.all(np.isfinite(states)):
        return states
    out = states.copy()
    q_k, qd_k = states[k, :n], states[k, n:]
    for i in range(k):
        out[i, :n] = q_k + (times[i] - times[k]) * qd_k
        out[i, n:] = qd_k
    return out


def batch_subset(template, supports: List[Tuple[int, int]], intervals: List[Tuple[int, int]]):
    """``template``'s kernel, noise and interpolator for the factors ``supports`` and ``intervals``.

    ``template`` is a :class:`SingularityBatch` or a :class:`CollisionBatch`; each entry is
    ``(graph index, support)``: a unary factor on x_support, or an interpolated factor on
    the interval (support, support + 1). The result stands in for those graph factors in
    the batch solver.
    """
    indices = [i for i, _ in supports] + [i for i, _ in intervals]
    if isinstance(template, SingularityBatch):
        return SingularityBatch(
            indices,
            [k for _, k in supports],
            [k for _, k in intervals],
            template.interpolator,
            template._cost,
            template._cost_only,
            1.0 / template.inv_sigma,
            template.huber_k,
        )
    batch = CollisionBatch(
        template.keys,
        [k for _, k in supports],
        [k for _, k in intervals],
        template.interpolator,
        template.kernel,
        template.eps,
        template.sigmas,
    )
    batch.set_indices(indices)
    return batch


def active_graph(entries, templates: Dict[str, object]) -> TrajectoryGraph:
    """Factors kept for iSAM2 (applied or queued) as a batch :class:`TrajectoryGraph`.

    Parameters
    ----------
    entries : sequence of (factor, kind, hinge)
        The problem's factors with their type and hinge rows (None for a factor without).
    templates : dict
        Factor type -> the batch (:class:`SingularityBatch`, :class:`CollisionBatch`) of
        the graph its factors came from; the result's ``batched`` holds one per type for
        the factors left (one kernel call per linearization, as in the batch solve).
    """
    tg = TrajectoryGraph()
    groups: Dict[str, Tuple[list, list]] = {kind: ([], []) for kind in templates}
    for factor, kind, hinge in entries:
        if factor is None:
            continue
        index = tg.add(factor, kind, hinge)
        if kind == "goal":
            tg.goal_indices.append(index)
        elif kind in groups:
            keys = factor.keys()
            groups[kind][0 if len(keys) == 1 else 1].append((index, gtsam.Symbol(keys[0]).index()))
    for kind, (supports, intervals) in groups.items():
        if supports or intervals:
            tg.batched.append(batch_subset(templates[kind], supports, intervals))
    return tg


class ErrorGraph:
    """The error of a :class:`TrajectoryGraph` at support states, its batched factors by their kernels.

    Equal to ``tg.graph.error`` (the batched kernels compute the factors' own errors) at one
    kernel call per batch instead of one Python callback per factor.
    """

    def __init__(self, tg: TrajectoryGraph):
        skipped = {i for b in tg.batched for i in b.indices}
        self.smooth = gtsam.NonlinearFactorGraph()
        self.smooth_types: List[str] = []
        for i in range(tg.graph.size()):
            factor = tg.graph.at(i)
            if factor is not None and i not in skipped:
                self.smooth.add(factor)
                self.smooth_types.append(tg.types[i])
        self.batched = list(tg.batched)
        self.batched_types = [tg.types[b.indices[0]] if b.indices else "" for b in self.batched]

    def error(self, states: np.ndarray) -> float:
        """Graph error at ``states`` (N+1, 2n); inf when not finite."""
        e = float(self.smooth.error(states_to_values(states)))
        for b in self.batched:
            e += b.error(states)
        return e if math.isfinite(e) else math.inf

    def error_by_type(self, states: np.ndarray) -> Dict[str, float]:
        """Graph error summed per factor type at ``states``, as :meth:`TrajectoryGraph.error_by_type`."""
        values = states_to_values(states)
        out: Dict[str, float] = {}
        for i, kind in enumerate(self.smooth_types):
            out[kind] = out.get(kind, 0.0) + float(self.smooth.at(i).error(values))
        for b, kind in zip(self.batched, self.batched_types):
            if kind:
                out[kind] = out.get(kind, 0.0) + b.error(states)
        return out
