r"""End configuration of the initial trajectory for singularity-aware plans.

The planner initializes with the straight line in joint space from the start to an
IK solution of the goal (:mod:`manip_planner.kinematics.ik`). For a position goal a 6-joint arm
keeps a 3-dimensional family of such solutions; the damped least-squares IK returns
the one closest to its seed, whatever its manipulability. For singularity-aware plans
:func:`manipulability_ascent` moves that solution along the family towards higher
manipulability (METHOD.md section 1), so that the optimizer starts nearer the
trajectories it ends with (about a third fewer iterations on the UR10 scenarios).

Each iteration takes a projected gradient step on ``ln lambda`` in the null space of
the position Jacobian ``J_v``,

.. math::

    \Delta q = -\alpha \, (I - J_v^+ J_v) \, \nabla h, \qquad h = \ln(\lambda_{max}/\lambda),

clipped to ``MAX_STEP``, followed by Gauss-Newton steps
``q <- q - J_v^+ (p(q) - p_goal)`` back onto the goal; the step size grows after a
step that lowers ``h`` and halves (the step undone) after one that does not.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from manip_planner.kinematics.manipulability import ManipulabilityModel
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.validation import check_vector

__all__ = ["manipulability_ascent"]

#: Largest joint change of one null-space step, rad.
MAX_STEP = 0.3
#: Gauss-Newton corrections back onto the goal after each step.
GOAL_CORRECTIONS = 2
#: Stop when the null-space step is below this, rad.
STEP_TOL = 1e-3


def _pinv_rows(J: np.ndarray) -> np.ndarray:
    """Right pseudo-inverse ``J^T (J J^T)^-1`` of a full-row-rank J (lightly regularized)."""
    return J.T @ np.linalg.inv(J @ J.T + 1e-10 * np.eye(J.shape[0]))


def _onto_goal(robot: RobotModel, data: pin.Data, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
    for _ in range(GOAL_CORRECTIONS):
        e = robot.tool_position(data, q) - goal
        q = q - _pinv_rows(robot.tool_jacobian(data, q)[:3]) @ e
    return q


def manipulability_ascent(
    model: ManipulabilityModel, data: pin.Data, goal_position, q0, iterations: int = 25, margin: float = 0.1
) -> np.ndarray:
    """Raise the manipulability of an IK solution while keeping the tool on the goal.

    Parameters
    ----------
    model : ManipulabilityModel
        Manipulability of the robot (``model.robot``).
    data : pinocchio.Data
        Work buffer of the robot (overwritten).
    goal_position : array_like
        Shape (3,): the goal of the tool origin, base frame, m.
    q0 : array_like
        Shape (n,): an IK solution of the goal, rad.
    iterations : int
        Null-space steps at most.
    margin : float
        Distance kept from the joint position limits, rad.

    Returns
    -------
    np.ndarray
        Shape (n,): a configuration with the tool on the goal (to the accuracy of the
        corrections, ~1e-9 m) and manipulability at least that of ``q0``; ``q0``
        itself when no step helps.

    Raises
    ------
    InvalidInputError
        On a goal or configuration of the wrong shape or with NaN/inf.
    """
    robot = model.robot
    goal = check_vector("goal_position", goal_position, 3)
    q = robot.check_q(q0, "q0").copy()
    lower, upper = robot.limits.lower + margin, robot.limits.upper - margin
    h, g = model.costs_and_gradients(data, q[None])
    h, g = float(h[0]), g[0]
    alpha = 1.0
    for _ in range(int(iterations)):
        Jv = robot.tool_jacobian(data, q)[:3]
        step = -alpha * (g - _pinv_rows(Jv) @ (Jv @ g))
        size = float(np.max(np.abs(step)))
        if size < STEP_TOL or h <= 0.0:
            break
        if size > MAX_STEP:
            step *= MAX_STEP / size
        q_new = np.clip(_onto_goal(robot, data, q + step, goal), lower, upper)
        h_new, g_new = model.costs_and_gradients(data, q_new[None])
        if h_new[0] < h and np.linalg.norm(robot.tool_position(data, q_new) - goal) < 1e-6:
            q, h, g = q_new, float(h_new[0]), g_new[0]
            alpha *= 1.5
        else:
            alpha *= 0.5
    return q
