r"""The stacked configurations of a trajectory's batched factor groups (METHOD.md section 17).

A batched group (:class:`~manip_planner.factors.collision_batch.CollisionBatch`,
:class:`~manip_planner.factors.singularity.SingularityBatch`) evaluates its kernel on
the configurations of its support factors, ``q_i`` (rows of ``X[supports]``), then of
its interpolated factors, ``q(tau_k) = Lambda_q(tau_k) x_t + Psi_q(tau_k) x_{t+1}``
(intervals ``t``, rows ``(t, k)``), stacked into one (S + T m, n) array. Every group
computes the stack with :func:`stacked_positions` and the map of
:func:`interval_position_map`, so that two groups on the same states get the same
bytes (the shared forward kinematics of
:mod:`manip_planner.collision.capsule_batch` is remembered by them). The *trajectory
stack* of N + 1 support states, :func:`trajectory_rows`, is that of the collision
groups: supports 1..N, every interval.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from manip_planner.trajectory.gp import GPInterpolator

__all__ = ["interval_position_map", "stacked_positions", "trajectory_rows"]


def interval_position_map(interpolator: GPInterpolator) -> np.ndarray:
    """``[Lambda_q(tau_k), Psi_q(tau_k)]`` of every ``tau_k``, stacked: shape (m n, 2D), on ``[x_t; x_{t+1}]``."""
    m, n, D = interpolator.Lambdas_q.shape
    LP = np.concatenate((interpolator.Lambdas_q, interpolator.Psis_q), axis=2)  # (m, n, 2D)
    return LP.reshape(m * n, 2 * D)


def stacked_positions(
    X: np.ndarray, supports: np.ndarray, intervals: np.ndarray, position_map: Optional[np.ndarray]
) -> np.ndarray:
    """Stacked configurations (S + T m, n), rad: ``X[supports, :n]``, then each interval's m states.

    Parameters
    ----------
    X : np.ndarray
        Shape (N+1, 2n): support states ``[q; qd]``, rad and rad/s.
    supports, intervals : np.ndarray
        Integer indices (S,) and first supports (T,) of the intervals.
    position_map : np.ndarray or None
        :func:`interval_position_map` of the intervals' interpolator (None without intervals).
    """
    n = X.shape[1] // 2
    Q = X[supports, :n]
    if intervals.size:
        # rows (t, k) of Lambda_q(tau_k) x_t + Psi_q(tau_k) x_{t+1}, as one product
        XX = np.concatenate((X[intervals], X[intervals + 1]), axis=1)  # (T, 2D)
        Q = np.concatenate((Q, (XX @ position_map.T).reshape(-1, n)))
    return Q


def trajectory_rows(N: int, m: int, supports: np.ndarray, intervals: np.ndarray) -> Optional[np.ndarray]:
    """Rows of a group's stack (``supports``, then ``intervals`` with m states each) in the
    trajectory stack of N + 1 support states (supports 1..N, then intervals 0..N-1); None when
    a support or interval lies outside it."""
    if supports.size and (supports.min() < 1 or supports.max() > N):
        return None
    if intervals.size and (intervals.min() < 0 or intervals.max() > N - 1):
        return None
    inner = (N + intervals[:, None] * m + np.arange(m)[None, :]).reshape(-1)
    return np.concatenate((supports - 1, inner)).astype(np.int64)
