"""``control_msgs/action/FollowJointTrajectory`` goals, feedback and results to and from numpy.

control_msgs comes from the ROS installation, or from ``third_party/control_msgs`` (the
upstream definitions, built into the venv by ``scripts/setup_env.sh`` when no control_msgs is
importable). When neither is there, :data:`FollowJointTrajectory` is None and
:func:`available` is false: the node then sends trajectories on the topic only.

Tolerances follow control_msgs/JointTolerance: per joint, by name; ``0`` = unspecified (the
server's default), ``-1`` = erased (not checked).
"""

from __future__ import annotations

from typing import Dict, Optional, Sequence, Tuple

import numpy as np
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from manip_planner.exceptions import InvalidInputError

from .trajectory import duration_to_seconds, seconds_to_duration

try:  # the ROS installation's, or the venv's (third_party/control_msgs)
    from control_msgs.action import FollowJointTrajectory
    from control_msgs.msg import JointTolerance
except ImportError:  # pragma: no cover - depends on the installation
    FollowJointTrajectory = None
    JointTolerance = None

__all__ = [
    "FollowJointTrajectory",
    "available",
    "RESULT_CODE_NAMES",
    "result_code_name",
    "make_goal",
    "goal_tolerances",
    "make_feedback",
    "make_result",
]

#: ``FollowJointTrajectory.Result.error_code`` values and their names.
RESULT_CODE_NAMES: Dict[int, str] = {
    0: "SUCCESSFUL",
    -1: "INVALID_GOAL",
    -2: "INVALID_JOINTS",
    -3: "OLD_HEADER_TIMESTAMP",
    -4: "PATH_TOLERANCE_VIOLATED",
    -5: "GOAL_TOLERANCE_VIOLATED",
}


def available() -> bool:
    """True when the FollowJointTrajectory type is importable."""
    return FollowJointTrajectory is not None


def result_code_name(code: int) -> str:
    """``PATH_TOLERANCE_VIOLATED`` for -4, ...; ``UNKNOWN(<code>)`` otherwise."""
    return RESULT_CODE_NAMES.get(int(code), f"UNKNOWN({int(code)})")


def _tolerances(names: Sequence[str], position: float):
    return [JointTolerance(name=str(n), position=float(position), velocity=0.0, acceleration=0.0) for n in names]


def make_goal(trajectory: JointTrajectory, path_tolerance: float, goal_tolerance: float, goal_time_tolerance: float):
    """A ``FollowJointTrajectory.Goal`` for ``trajectory`` with the same position tolerances
    for every joint (rad) and ``goal_time_tolerance`` (s)."""
    goal = FollowJointTrajectory.Goal()
    goal.trajectory = trajectory
    goal.path_tolerance = _tolerances(trajectory.joint_names, path_tolerance)
    goal.goal_tolerance = _tolerances(trajectory.joint_names, goal_tolerance)
    goal.goal_time_tolerance = seconds_to_duration(goal_time_tolerance)
    return goal


def goal_tolerances(goal, joint_names: Sequence[str]) -> Tuple[np.ndarray, np.ndarray, float]:
    """Position tolerances of a goal in the order of ``joint_names``.

    Returns
    -------
    path, goal : np.ndarray
        Shape (n,), rad; ``inf`` where unspecified (0) or erased (-1).
    goal_time : float
        s; 0 = unspecified (wait for the goal tolerance without a time limit, as
        joint_trajectory_controller without a default).

    Raises
    ------
    InvalidInputError
        A tolerance naming a joint that is not in ``joint_names``, a negative value other
        than -1, NaN, or a negative ``goal_time_tolerance``.
    """
    names = [str(n) for n in joint_names]
    out = []
    for field in ("path_tolerance", "goal_tolerance"):
        values = np.full(len(names), np.inf)
        for i, tol in enumerate(getattr(goal, field)):
            if tol.name not in names:
                raise InvalidInputError(f"goal.{field}[{i}].name", tol.name, f"not a joint of the trajectory {names}")
            value = float(tol.position)
            if not np.isfinite(value) or (value < 0 and value != -1.0):
                raise InvalidInputError(f"goal.{field}[{i}].position", value, "must be >= 0, or -1 (erased)")
            values[names.index(tol.name)] = value if value > 0 else np.inf
        out.append(values)
    goal_time = duration_to_seconds(goal.goal_time_tolerance)
    if not np.isfinite(goal_time) or goal_time < 0:
        raise InvalidInputError("goal.goal_time_tolerance", goal_time, "must be >= 0 s")
    return out[0], out[1], float(goal_time)


def _point(q, qd, t: float) -> JointTrajectoryPoint:
    return JointTrajectoryPoint(
        positions=[float(v) for v in q],
        velocities=[] if qd is None else [float(v) for v in qd],
        time_from_start=seconds_to_duration(max(0.0, float(t))),
    )


def make_feedback(
    stamp, joint_names: Sequence[str], t: float, desired_q, desired_qd, actual_q, actual_qd: Optional[np.ndarray]
):
    """A ``FollowJointTrajectory.Feedback`` at ``t`` s since the start: desired, actual and
    ``error = desired - actual`` (joint_trajectory_controller's convention), rad and rad/s."""
    fb = FollowJointTrajectory.Feedback()
    fb.header.stamp = stamp
    fb.joint_names = [str(n) for n in joint_names]
    fb.desired = _point(desired_q, desired_qd, t)
    fb.actual = _point(actual_q, actual_qd, t)
    error_qd = None if desired_qd is None or actual_qd is None else np.asarray(desired_qd) - np.asarray(actual_qd)
    fb.error = _point(np.asarray(desired_q) - np.asarray(actual_q), error_qd, t)
    return fb


def make_result(error_code: int, error_string: str = ""):
    """A ``FollowJointTrajectory.Result``."""
    return FollowJointTrajectory.Result(error_code=int(error_code), error_string=str(error_string))
