r"""Duration bounds from the joint limits (METHOD.md section 13).

The fastest motion of one joint over a distance ``d`` from rest to rest, with speed
limit ``v`` and acceleration limit ``a`` (bang-coast-bang), takes

.. math::

    T(d) = 2\sqrt{d / a}            \quad (d \le v^2 / a), \qquad
    T(d) = d / v + v / a            \quad (d > v^2 / a)

(``d / v`` without an acceleration limit). With a start velocity ``v_0`` the motion
can use it, so only the velocity bound ``d / v`` and the time to stop,
``|v_0| / a``, are kept. :func:`minimum_duration` is the largest of these over the
joints for the joint-space motion from the start to the IK configuration the plan is
initialized with: the planner refuses shorter durations
(:class:`~manip_planner.exceptions.InfeasibleDurationError`) and starts its search of
the shortest feasible duration there.
"""

from __future__ import annotations

from typing import Tuple

import numpy as np

__all__ = ["joint_motion_times", "minimum_duration"]


def joint_motion_times(q_start, qd_start, q_end, v_max, a_max) -> np.ndarray:
    """Per-joint lower bound of the motion time, shape (n,), s.

    Parameters
    ----------
    q_start, qd_start, q_end : array_like
        Shape (n,): start position (rad), start velocity (rad/s), end position (rad).
    v_max, a_max : array_like
        Shape (n,): speed (rad/s, > 0) and acceleration (rad/s^2, > 0 or inf) limits.
    """
    d = np.abs(np.asarray(q_end, dtype=float) - np.asarray(q_start, dtype=float))
    v = np.asarray(v_max, dtype=float)
    a = np.asarray(a_max, dtype=float)
    v0 = np.abs(np.asarray(qd_start, dtype=float))
    t_vel = d / v
    finite = np.isfinite(a)
    a_safe = np.where(finite, a, 1.0)
    t_acc = np.where(d <= v * v / a_safe, 2.0 * np.sqrt(d / a_safe), d / v + v / a_safe)
    rest = v0 <= 1e-12
    t_rest = np.where(finite, t_acc, t_vel)
    t_moving = np.maximum(t_vel, np.where(finite, v0 / a_safe, 0.0))
    return np.where(rest, t_rest, t_moving)


def minimum_duration(q_start, qd_start, q_end, v_max, a_max) -> Tuple[float, int]:
    """The largest of :func:`joint_motion_times` and the joint index that sets it."""
    t = joint_motion_times(q_start, qd_start, q_end, v_max, a_max)
    j = int(np.argmax(t))
    return float(t[j]), j
