"""``manip_planner_msgs/srv/PlanTrajectory`` <-> planner inputs and results.

:func:`request_inputs` turns a service request into the pieces of a
:class:`~manip_planner.problem.PlanRequest` (start state or "use /joint_states", goal,
duration, options); :func:`fill_response` and :func:`fill_error` write the response.
:func:`error_code_for` maps every error to a stable, machine-readable code, used as the
response's ``error_code``, in log lines and in the diagnostics record:

=========================  ================================================================
error_code                 cause
=========================  ================================================================
``invalid_goal``           NaN or inf in the goal point
``unknown_frame``          goal frame_id neither the base frame nor empty
``invalid_joint_state``    NaN or inf in a used joint position or velocity; empty or
                           repeated names
``joint_state_size_mismatch``  ``position`` / ``velocity`` length differs from ``name``
``missing_joints``         the joint state lacks some of the planned joints
``no_joint_state``         no ``/joint_states`` message received yet
``stale_joint_state``      the latest ``/joint_states`` is older than ``joint_state_timeout``
``invalid_duration``       duration NaN, inf or negative
``start_out_of_limits``    a start joint outside its position limits
``goal_unreachable``       the goal is beyond the arm's reach
``start_in_collision``     the start configuration penetrates an obstacle
``diverged``, ``goal_not_reached``, ``in_collision``, ``limit_violation``
                           the optimization failed (the PlanStatus value)
``invalid_trajectory``     the result cannot be sent to a controller (e.g. it exceeds a joint
                           position or velocity limit of the URDF)
``planner_unavailable``    the robot model could not be built from the parameters
``invalid_request``        any other invalid input (the message names field and value)
``internal_error``         an unexpected exception (a bug; the node keeps serving)
=========================  ================================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from manip_planner.exceptions import InvalidInputError, ManipPlannerError

from .goal import point_stamped_to_goal
from .joint_state import joint_state_to_arrays

__all__ = [
    "ServiceInputs",
    "PlanInputError",
    "request_inputs",
    "fill_response",
    "fill_error",
    "limit_violation",
    "error_code_for",
    "no_joint_state_error",
    "stale_joint_state_error",
    "ERROR_CODES",
]

ERROR_CODES = (
    "invalid_goal",
    "unknown_frame",
    "invalid_joint_state",
    "joint_state_size_mismatch",
    "missing_joints",
    "no_joint_state",
    "stale_joint_state",
    "invalid_duration",
    "start_out_of_limits",
    "goal_unreachable",
    "start_in_collision",
    "diverged",
    "goal_not_reached",
    "in_collision",
    "limit_violation",
    "invalid_trajectory",
    "planner_unavailable",
    "invalid_request",
    "internal_error",
)


class PlanInputError(ManipPlannerError):
    """An input problem detected by the node itself (no or stale joint state, ...).

    Parameters
    ----------
    code : str
        One of :data:`ERROR_CODES`.
    message : str
        Human-readable, with the values involved.
    """

    def __init__(self, code: str, message: str):
        self.code = code
        super().__init__(message)


def no_joint_state_error(topic: str) -> PlanInputError:
    """The ``no_joint_state`` error: nothing received on ``topic`` yet."""
    return PlanInputError(
        "no_joint_state",
        f"no sensor_msgs/JointState received on {topic} yet; cannot plan from the current "
        f"state (publish joint states or give the service request a start state)",
    )


def stale_joint_state_error(topic: str, age_s: float, timeout_s: float) -> PlanInputError:
    """The ``stale_joint_state`` error: the latest state is ``age_s`` old."""
    return PlanInputError(
        "stale_joint_state",
        f"the latest joint state on {topic} is {age_s:.3f} s old, older than "
        f"joint_state_timeout={timeout_s} s; not planning from it",
    )


@dataclass(frozen=True)
class ServiceInputs:
    """A converted service request.

    Attributes
    ----------
    start : tuple of np.ndarray or None
        ``(q, qd)``, shape (n,) each, rad and rad/s, in the planner's joint order; None
        when the request's start is empty (= use the latest ``/joint_states``).
    goal : np.ndarray
        Shape (3,), base frame, m.
    duration : float or None
        s; None = the configured default.
    use_singularity : bool
    execute : bool
    """

    start: Optional[Tuple[np.ndarray, np.ndarray]]
    goal: np.ndarray
    duration: Optional[float]
    use_singularity: bool
    execute: bool


def request_inputs(request, joint_names: Sequence[str], base_frame: str) -> ServiceInputs:
    """Convert a ``PlanTrajectory.Request``.

    Parameters
    ----------
    request : manip_planner_msgs.srv.PlanTrajectory.Request
    joint_names : sequence of str
        The planner's joints (order of the returned vectors).
    base_frame : str
        Accepted goal frame (besides an empty frame_id).

    Raises
    ------
    InvalidInputError
        Field ``goal.*``, ``start.*`` or ``duration``, with the value (see
        :func:`error_code_for` for the codes).
    """
    goal = point_stamped_to_goal(request.goal, base_frame, field="goal")
    start = None
    if len(request.start.name) or len(request.start.position):
        start = joint_state_to_arrays(request.start, joint_names, field="start")
    duration = float(request.duration)
    if not math.isfinite(duration) or duration < 0.0:
        raise InvalidInputError("duration", duration, "must be finite and >= 0 s (0 = the configured default)")
    return ServiceInputs(
        start=start,
        goal=goal,
        duration=duration if duration > 0.0 else None,
        use_singularity=bool(request.use_singularity_avoidance),
        execute=bool(request.execute),
    )


def error_code_for(exc: BaseException) -> str:
    """The stable error code (:data:`ERROR_CODES`) of an exception raised while planning."""
    code = getattr(exc, "code", None)
    if isinstance(exc, PlanInputError):
        return exc.code
    if code in ("goal_unreachable", "start_in_collision", "unknown_frame"):
        return code
    if code in ("invalid_robot_model", "unknown_joint"):
        return "planner_unavailable"
    if isinstance(exc, InvalidInputError):
        field = str(exc.field)
        reason = str(exc.reason)
        if field.endswith("header.frame_id"):
            return "unknown_frame"
        if field.startswith("goal"):
            return "invalid_goal"
        if field == "duration":
            return "invalid_duration"
        if field.startswith("trajectory"):
            return "invalid_trajectory"
        if field == "start_q" and "limits" in reason:
            return "start_out_of_limits"
        if field.endswith(".name") and "missing joints" in reason:
            return "missing_joints"
        if (field.endswith(".position") or field.endswith(".velocity")) and "entries" in reason:
            return "joint_state_size_mismatch"
        if "." in field and field.split(".")[0] in ("start", "joint_state"):
            return "invalid_joint_state"
        if field in ("start_q", "start_qd"):
            return "invalid_joint_state"
        return "invalid_request"
    if isinstance(exc, ManipPlannerError):
        return "invalid_request"
    return "internal_error"


def limit_violation(sampled, limits, speed_tolerance: float = 0.01) -> Optional[str]:
    """Why a controller enforcing the URDF limits would refuse ``sampled``, or None.

    Parameters
    ----------
    sampled : SampledTrajectory
        Positions (K, n) rad and velocities (K, n) rad/s.
    limits : JointLimits
        ``lower``, ``upper`` (n,) rad and ``velocity`` (n,) rad/s of the planned joints.
    speed_tolerance : float
        Relative excess over a velocity limit still accepted (as the simulated arm does).

    Returns
    -------
    str or None
        The first violation, naming the joint, the sample time and the value.
    """
    q = np.asarray(sampled.positions, dtype=float)
    qd = np.asarray(sampled.velocities, dtype=float)
    names = list(sampled.joint_names)
    low = q < np.asarray(limits.lower)[None, :] - 1e-6
    high = q > np.asarray(limits.upper)[None, :] + 1e-6
    fast = np.abs(qd) > np.asarray(limits.velocity)[None, :] * (1.0 + speed_tolerance)
    for mask, what in ((low | high, "position"), (fast, "speed")):
        if np.any(mask):
            k, j = (int(v) for v in np.argwhere(mask)[0])
            t = float(sampled.times[k])
            if what == "position":
                return (
                    f"joint {names[j]!r} at t={t:.3f} s is at {q[k, j]:.4f} rad, outside its limits "
                    f"[{limits.lower[j]:.4f}, {limits.upper[j]:.4f}]"
                )
            return (
                f"joint {names[j]!r} at t={t:.3f} s moves at {abs(qd[k, j]):.4f} rad/s, above its limit "
                f"{limits.velocity[j]:.4f} rad/s"
            )
    return None


def fill_error(response, error_code: str, message: str, planning_time: float = 0.0):
    """Fill ``response`` for a failed request and return it."""
    response.success = False
    response.error_code = str(error_code)
    response.message = str(message)
    response.planning_time = float(planning_time)
    return response


def fill_response(response, result, trajectory_msg, planning_time: float):
    """Fill ``response`` from a :class:`~manip_planner.results.PlanResult`.

    Parameters
    ----------
    response : PlanTrajectory.Response
    result : PlanResult
        A failed status gives ``success=False`` and the status value as ``error_code``;
        the trajectory is still returned for inspection.
    trajectory_msg : trajectory_msgs.msg.JointTrajectory or None
        ``result.sampled`` as a message (None when it could not be converted).
    planning_time : float
        Wall time the node spent in the planner, s.

    Returns
    -------
    PlanTrajectory.Response
    """
    response.success = bool(result.success)
    response.error_code = "" if result.success else result.status.value
    response.message = str(result.message)
    if trajectory_msg is not None:
        response.trajectory = trajectory_msg
        lam = result.sampled.manipulability
        response.manipulability = [float(v) for v in lam] if lam is not None else []
    response.mean_manipulability = float(result.mean_manipulability)
    response.final_manipulability = float(result.final_manipulability)
    response.goal_error = float(result.goal_error_m)
    response.planning_time = float(planning_time)
    return response
