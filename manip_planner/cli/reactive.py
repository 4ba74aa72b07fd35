"""A reactive manipulability-maximizing controller, the greedy baseline of the experiments.

Resolved-rate control of the tool position along a straight Cartesian line that
arrives at time T, with the manipulability gradient projected into the null space of
the position task (Yoshikawa's gradient projection; like NEO it maximizes
manipulability step by step, without a QP). Joint speeds stay within the URDF
limits: the task velocity has priority, the null-space motion gets the largest
share that fits. It sees only the present state: no look-ahead.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..manipulability import ManipulabilityModel
from ..robot_model import RobotModel

__all__ = ["ReactiveResult", "run_reactive"]


@dataclass(frozen=True)
class ReactiveResult:
    """Trajectory of the reactive controller.

    Attributes
    ----------
    times : np.ndarray
        Shape (K,), s.
    positions, velocities : np.ndarray
        Shape (K, n), rad and rad/s.
    manipulability : np.ndarray
        Shape (K,).
    mean_manipulability : float
        Time-mean over [0, T].
    final_manipulability : float
    goal_error_m : float
        At the end of the run.
    arrival_time_s : float or None
        First time the goal error fell below 1 mm; None if never.
    max_speed_ratio : float
        Largest |qd_j| / limit_j.
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    manipulability: np.ndarray
    mean_manipulability: float
    final_manipulability: float
    goal_error_m: float
    arrival_time_s: Optional[float]
    max_speed_ratio: float


def _null_share(qd_task: np.ndarray, qd_null: np.ndarray, vlim: np.ndarray) -> float:
    """Largest a in [0, 1] with |qd_task + a qd_null| <= vlim element-wise (qd_task within vlim)."""
    a = 1.0
    for t, d, v in zip(qd_task, qd_null, vlim):
        if d > 1e-12:
            a = min(a, (v - t) / d)
        elif d < -1e-12:
            a = min(a, (-v - t) / d)
    return max(a, 0.0)


def run_reactive(
    robot: RobotModel,
    q0: np.ndarray,
    goal: np.ndarray,
    duration: float,
    lambda_max: float,
    dt: float = 0.01,
    position_gain: float = 5.0,
    null_gain: float = 20.0,
    damping: float = 1e-3,
    extra_time: float = 1.0,
) -> ReactiveResult:
    """Simulate the controller from ``q0`` to ``goal`` (base frame, m) for ``duration`` + ``extra_time`` s.

    Parameters
    ----------
    null_gain : float
        Gain on the normalized manipulability gradient d(lambda/lambda_max)/dq, rad/s.
    """
    manip = ManipulabilityModel(robot, lambda_max=lambda_max)
    data = robot.create_data()
    vlim = robot.limits.velocity
    q = np.array(q0, dtype=float)
    p0 = robot.tool_position(data, q)
    steps = int(round((duration + extra_time) / dt))
    times, Q, QD, lam = [], [], [], []
    arrival = None
    n = robot.n_dof
    for k in range(steps + 1):
        t = k * dt
        s = min(t / duration, 1.0)
        blend = 10 * s**3 - 15 * s**4 + 6 * s**5  # smooth 0 -> 1
        dblend = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration if t < duration else 0.0
        p_des = p0 + blend * (goal - p0)
        v_des = dblend * (goal - p0)
        J = robot.tool_jacobian(data, q)
        p = robot.tool_position(data, q)
        err = np.linalg.norm(goal - p)
        if arrival is None and err < 1e-3 and t >= 0.0:
            arrival = t
        Jv = J[:3]
        Jpinv = Jv.T @ np.linalg.inv(Jv @ Jv.T + damping * np.eye(3))
        h, dh = manip.cost_and_gradient(data, q)
        value = manip.value(data, q)
        grad = -value * dh / lambda_max  # d(lambda/lambda_max)/dq
        qd_task = Jpinv @ (v_des + position_gain * (p_des - p))
        Jexact = np.linalg.pinv(Jv, rcond=1e-6)
        qd_null = (np.eye(n) - Jexact @ Jv) @ (null_gain * grad)  # exact null space of the task
        ratio = np.max(np.abs(qd_task) / vlim)
        if ratio > 1.0:  # the task alone saturates: scale it, no null motion
            qd = qd_task / ratio
        else:  # largest share of the null motion within the limits
            qd = qd_task + _null_share(qd_task, qd_null, vlim) * qd_null
        times.append(t)
        Q.append(q.copy())
        QD.append(qd.copy())
        lam.append(value)
        q = np.clip(q + dt * qd, robot.limits.lower, robot.limits.upper)
    times, Q, QD, lam = map(np.asarray, (times, Q, QD, lam))
    within = times <= duration + 1e-9
    mean = float(np.trapezoid(lam[within], times[within]) / duration)
    final_err = float(np.linalg.norm(goal - robot.tool_position(data, Q[-1])))
    return ReactiveResult(
        times=times,
        positions=Q,
        velocities=QD,
        manipulability=lam,
        mean_manipulability=mean,
        final_manipulability=float(lam[-1]),
        goal_error_m=final_err,
        arrival_time_s=arrival,
        max_speed_ratio=float(np.max(np.abs(QD) / vlim)),
    )
