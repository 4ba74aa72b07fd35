"""``manip_planner_msgs/action/PlanTrajectory`` goal, feedback and result <-> planner inputs and outputs.

:func:`action_goal_inputs` converts a goal (start state or "use the latest joint
state", a ``PoseStamped`` goal in any frame with the orientation optional, duration,
scaling factors, planning time, options); :func:`fill_feedback` writes one progress
report; the result has the fields of the PlanTrajectory service response, so
:func:`~msg_adapters.plan_service.fill_response` and
:func:`~msg_adapters.plan_service.fill_error` fill it.

Zero means "not set" for every number of the goal, as in the service: ``duration`` 0
is the automatic duration (the shortest meeting every joint limit), the scaling
factors 0 keep the joint_limits file's defaults, ``allowed_planning_time`` 0 the
node's parameter.

Result error codes besides those of the service: ``canceled`` (the client canceled the
goal) and ``preempted`` (a newer goal replaced it); see :data:`ACTION_ERROR_CODES`.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace
from typing import Optional, Sequence, Tuple

import numpy as np
from geometry_msgs.msg import PointStamped

from .plan_service import RequestLimits, request_inputs
from .pose_goal import PoseGoal, point_stamped_to_pose_goal, pose_stamped_to_goal

__all__ = ["ActionInputs", "action_goal_inputs", "service_goal_inputs", "fill_feedback", "ACTION_ERROR_CODES"]

#: Error codes of an action result that the service does not have.
ACTION_ERROR_CODES = ("canceled", "preempted")


@dataclass(frozen=True)
class ActionInputs:
    """A converted PlanTrajectory action goal (the fields of ``ServiceInputs``, with a pose goal).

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
    use_singularity : bool
    execute : bool
    allowed_planning_time : float or None
        s; None = the node's parameter.
    core_options : dict
        Further :class:`~manip_planner.problem.PlanRequest` fields (``velocity_scaling``,
        ``acceleration_scaling``).
    """

    start: Optional[Tuple[np.ndarray, np.ndarray]]
    goal: PoseGoal
    duration: float
    use_singularity: bool
    execute: bool
    allowed_planning_time: Optional[float]
    core_options: dict


def action_goal_inputs(goal, joint_names: Sequence[str], limits: Optional[RequestLimits] = None) -> ActionInputs:
    """Convert a ``PlanTrajectory.Goal``.

    The start state and the numbers (duration, scaling factors, planning time) are
    checked by the service's own rules (:func:`~msg_adapters.plan_service.request_inputs`,
    with the same ``limits``), the goal pose by :func:`~msg_adapters.pose_goal.pose_stamped_to_goal`.

    Parameters
    ----------
    goal : manip_planner_msgs.action.PlanTrajectory.Goal
    joint_names : sequence of str
        The planner's joints (order of the start vectors).
    limits : RequestLimits, optional
        Bounds of duration and allowed_planning_time (the node's parameter ranges).

    Raises
    ------
    InvalidInputError
        Fields ``goal.pose.*`` (NaN, zero-norm quaternion when ``use_orientation``),
        ``start.*``, ``duration``, ``velocity_scaling_factor``,
        ``acceleration_scaling_factor``, ``allowed_planning_time``, with the value.
    """
    pose_goal = pose_stamped_to_goal(goal.goal, use_orientation=bool(goal.use_orientation), field="goal")
    return _with_goal(goal, pose_goal, joint_names, limits)


def service_goal_inputs(request, joint_names: Sequence[str], limits: Optional[RequestLimits] = None) -> ActionInputs:
    """Convert a ``PlanTrajectory`` service request with its point goal in any frame (position only).

    As :func:`~msg_adapters.plan_service.request_inputs`, except that ``goal.header.frame_id``
    may be any frame :class:`~manip_planner.kinematics.frames.GoalFrames` places (resolve the goal with
    :meth:`PoseGoal.in_base`).
    """
    return _with_goal(request, point_stamped_to_pose_goal(request.goal, field="goal"), joint_names, limits)


def _with_goal(request, pose_goal: PoseGoal, joint_names, limits) -> ActionInputs:
    point = PointStamped()  # the service's base-frame goal slot; the goal in its own frame replaces it below
    point.point.x, point.point.y, point.point.z = (float(v) for v in pose_goal.position)
    view = SimpleNamespace(
        start=request.start,
        goal=point,
        duration=request.duration,
        use_singularity_avoidance=request.use_singularity_avoidance,
        execute=request.execute,
        allowed_planning_time=request.allowed_planning_time,
        velocity_scaling_factor=request.velocity_scaling_factor,
        acceleration_scaling_factor=request.acceleration_scaling_factor,
    )
    inputs = request_inputs(view, joint_names, "", limits=limits)
    return ActionInputs(
        start=inputs.start,
        goal=pose_goal,
        duration=inputs.duration,
        use_singularity=inputs.use_singularity,
        execute=inputs.execute,
        allowed_planning_time=inputs.allowed_planning_time,
        core_options=dict(inputs.core_options or {}),
    )


def fill_feedback(feedback, summary):
    """Fill a ``PlanTrajectory.Feedback`` from a :class:`~manip_planner.solvers.progress.ProgressSummary`."""
    feedback.stage = str(summary.stage)
    feedback.iteration = int(summary.iteration)
    feedback.cost = float(summary.cost)
    feedback.mean_manipulability = float(summary.mean_manipulability)
    feedback.min_manipulability = float(summary.min_manipulability)
    feedback.elapsed_time = float(summary.elapsed_s)
    return feedback
