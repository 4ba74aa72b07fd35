"""``manip_planner_msgs/action/PlanTrajectory`` goal, feedback and result <-> planner inputs and outputs.

:func:`action_goal_inputs` converts a goal (start state or "use the latest joint
state", a ``PoseStamped`` goal in any frame with the orientation optional, duration,
scaling factors, planning time, options); :func:`fill_feedback` writes one progress
report; the result has the fields of the PlanTrajectory service response, so
:func:`~msg_adapters.plan_service.fill_response` and
:func:`~msg_adapters.plan_service.fill_error` fill it.

Zero means "not set" for every number of the goal: ``duration`` 0 is the automatic
duration (the shortest meeting every joint limit), the scaling factors 0 keep the
limits' defaults, ``allowed_planning_time`` 0 the configured one.

Result error codes besides those of the service: ``canceled`` (the client canceled the
goal) and ``preempted`` (a newer goal replaced it); see :data:`ACTION_ERROR_CODES`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from manip_planner.exceptions import InvalidInputError

from .joint_state import joint_state_to_arrays
from .pose_goal import PoseGoal, pose_stamped_to_goal

__all__ = ["ActionInputs", "action_goal_inputs", "fill_feedback", "ACTION_ERROR_CODES"]

#: Error codes of an action result that the service does not have.
ACTION_ERROR_CODES = ("canceled", "preempted")


@dataclass(frozen=True)
class ActionInputs:
    """A converted PlanTrajectory action goal.

    Attributes
    ----------
    start : tuple of np.ndarray or None
        ``(q, qd)``, shape (n,) each, rad and rad/s, in the planner's joint order; None
        = plan from the latest joint state.
    goal : PoseGoal
        In its own frame (resolve it with :meth:`PoseGoal.in_base` at the start
        configuration); ``rotation`` None for a position-only goal.
    duration : float
        s; 0.0 = automatic (the shortest duration meeting every limit).
    velocity_scaling, acceleration_scaling : float or None
        In (0, 1]; None = the limits' defaults.
    allowed_planning_time : float or None
        s; None = the configured one.
    use_singularity : bool
    execute : bool
    """

    start: Optional[Tuple[np.ndarray, np.ndarray]]
    goal: PoseGoal
    duration: float
    velocity_scaling: Optional[float]
    acceleration_scaling: Optional[float]
    allowed_planning_time: Optional[float]
    use_singularity: bool
    execute: bool


def _optional(field: str, value, upper: Optional[float] = None, what: str = "") -> Optional[float]:
    v = float(value)
    if not math.isfinite(v) or v < 0.0 or (upper is not None and v > upper):
        bound = f"in [0, {upper:g}]" if upper is not None else "finite and >= 0"
        raise InvalidInputError(field, v, f"must be {bound}{what} (0 = not set)")
    return v if v > 0.0 else None


def action_goal_inputs(goal, joint_names: Sequence[str]) -> ActionInputs:
    """Convert a ``PlanTrajectory.Goal``.

    Parameters
    ----------
    goal : manip_planner_msgs.action.PlanTrajectory.Goal
    joint_names : sequence of str
        The planner's joints (order of the start vectors).

    Raises
    ------
    InvalidInputError
        Fields ``goal.pose.*`` (NaN, zero-norm quaternion when ``use_orientation``),
        ``start.*``, ``duration``, ``max_velocity_scaling_factor``,
        ``max_acceleration_scaling_factor``, ``allowed_planning_time``, with the value.
    """
    pose_goal = pose_stamped_to_goal(goal.goal, use_orientation=bool(goal.use_orientation), field="goal")
    start = None
    if len(goal.start.name) or len(goal.start.position):
        start = joint_state_to_arrays(goal.start, joint_names, field="start")
    duration = _optional("duration", goal.duration, what=" s")
    return ActionInputs(
        start=start,
        goal=pose_goal,
        duration=0.0 if duration is None else duration,
        velocity_scaling=_optional("max_velocity_scaling_factor", goal.max_velocity_scaling_factor, 1.0),
        acceleration_scaling=_optional("max_acceleration_scaling_factor", goal.max_acceleration_scaling_factor, 1.0),
        allowed_planning_time=_optional("allowed_planning_time", goal.allowed_planning_time, what=" s"),
        use_singularity=bool(goal.use_singularity_avoidance),
        execute=bool(goal.execute),
    )


def fill_feedback(feedback, summary):
    """Fill a ``PlanTrajectory.Feedback`` from a :class:`~manip_planner.progress.ProgressSummary`; returns it."""
    feedback.stage = str(summary.stage)
    feedback.iteration = int(summary.iteration)
    feedback.cost = float(summary.cost)
    feedback.mean_manipulability = float(summary.mean_manipulability)
    feedback.min_manipulability = float(summary.min_manipulability)
    feedback.elapsed_time = float(summary.elapsed_s)
    return feedback
