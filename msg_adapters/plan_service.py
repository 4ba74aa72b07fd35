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
``unknown_frame``          goal frame_id none of: the base frame (or empty), a link of the URDF,
                           ``world_frame``, a tf2 frame (the message lists the known ones)
``invalid_joint_state``    NaN or inf in a used joint position or velocity; empty or
                           repeated names
``joint_state_size_mismatch``  ``position`` / ``velocity`` length differs from ``name``
``missing_joints``         the joint state lacks some of the planned joints
``no_joint_state``         no ``/joint_states`` message received yet
``stale_joint_state``      the latest ``/joint_states`` is older than ``joint_state_timeout``
``invalid_duration``       duration NaN, inf, negative, outside the ``duration`` parameter's
                           range or giving more than ``MAX_TRAJECTORY_POINTS`` points
``invalid_request``        (also) ``allowed_planning_time`` NaN, negative or out of range
``timeout``                the plan did not finish within its ``allowed_planning_time``
``planner_crashed``        the planning worker died (a native crash); it was restarted
``duration_infeasible``    the requested duration is shorter than the joint limits allow (the
                           message names the joint and the minimum duration)
``self_collision``         the plan makes the arm collide with itself
``start_out_of_limits``    a start joint outside its position limits, or moving faster than
                           its velocity limit
``invalid_joint_state``    (also) a stamp further in the future than ``future_stamp_tolerance``
``goal_unreachable``       the goal is beyond the arm's reach
``start_in_collision``     the start configuration penetrates an obstacle
``start_in_self_collision``  two non-adjacent links of the start configuration touch
``diverged``, ``goal_not_reached``, ``in_collision``, ``limit_violation``
                           the optimization failed (the PlanStatus value)
``invalid_trajectory``     the result cannot be sent to a controller (e.g. it exceeds a joint
                           position or velocity limit of the URDF)
``planner_unavailable``    the robot model could not be built from the parameters
``invalid_request``        any other invalid input (the message names field and value)
``canceled``               (action) the client canceled the goal; ``preempted``: a newer goal
                           replaced it
``invalid_obstacle``       (obstacles topic, log only) an ObstacleArray entry that cannot be used
``internal_error``         an unexpected exception (a bug; the node keeps serving)
=========================  ================================================================
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from manip_planner.exceptions import (
    FutureStampError,
    InvalidInputError,
    ManipPlannerError,
    NoJointStateError,
    StaleJointStateError,
    StartOutOfLimitsError,
)
from manip_planner.execution import check_state_age as _check_state_age

from .goal import point_stamped_to_goal
from .joint_state import joint_state_to_arrays

__all__ = [
    "ServiceInputs",
    "PlanInputError",
    "request_inputs",
    "fill_response",
    "fill_error",
    "limit_violation",
    "published_violation",
    "executable_message",
    "error_code_for",
    "no_joint_state_error",
    "stale_joint_state_error",
    "future_stamp_error",
    "check_state_age",
    "check_start_state",
    "has_start",
    "make_plan_request",
    "RequestLimits",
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
    "timeout",
    "planner_crashed",
    "duration_infeasible",
    "self_collision",
    "canceled",
    "invalid_obstacle",
    "start_in_self_collision",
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


def no_joint_state_error(topic: str) -> NoJointStateError:
    """The ``no_joint_state`` error: nothing received on ``topic`` yet."""
    return NoJointStateError(topic)


def stale_joint_state_error(topic: str, age_s: float, timeout_s: float) -> StaleJointStateError:
    """The ``stale_joint_state`` error: the latest state is ``age_s`` old."""
    return StaleJointStateError(topic, age_s, timeout_s)


def future_stamp_error(topic: str, field: str, ahead_s: float, tolerance_s: float) -> FutureStampError:
    """A joint state stamped ``ahead_s`` in the future (``invalid_joint_state``)."""
    return FutureStampError(topic, field, ahead_s, tolerance_s)


def check_state_age(age_s: float, timeout_s: float, future_tolerance_s: float, topic: str, field: str) -> None:
    """The freshness rule of a start state (:func:`manip_planner.execution.check_state_age`)."""
    _check_state_age(age_s, timeout_s, future_tolerance_s, topic, field)


def check_start_state(robot, q, qd, field: str = "start") -> None:
    """Refuse a start moving faster than its joints' velocity limits.

    Positions are checked by the planner (``start_out_of_limits``); a start velocity
    over the limit (more than :data:`START_SPEED_TOLERANCE` relative) cannot begin a
    trajectory within the limits.

    Raises
    ------
    InvalidInputError
        Field ``<field>.velocity`` naming the joint, value and limit (code
        ``start_out_of_limits``).
    """
    qd = np.asarray(qd, dtype=float)
    vmax = np.asarray(robot.limits.velocity, dtype=float)
    fast = np.abs(qd) > vmax * (1.0 + START_SPEED_TOLERANCE)
    if np.any(fast):
        j = int(np.argmax(fast))
        raise StartOutOfLimitsError(
            f"{field}.velocity",
            [float(v) for v in qd],
            f"joint {robot.joint_names[j]!r} moves at {qd[j]:.4g} rad/s, over its velocity limit {vmax[j]:.4g} rad/s",
        )


#: Relative excess over a velocity limit accepted in a start state.
START_SPEED_TOLERANCE = 0.01


def has_start(msg) -> bool:
    """True when a service request's ``start`` carries anything (names, positions, velocities or efforts)."""
    return bool(len(msg.name) or len(msg.position) or len(msg.velocity) or len(msg.effort))


def make_plan_request(**fields):
    """A :class:`~manip_planner.problem.PlanRequest` from the fields it has (others dropped)."""
    import dataclasses

    from manip_planner.problem import PlanRequest

    known = {f.name for f in dataclasses.fields(PlanRequest)}
    return PlanRequest(**{k: v for k, v in fields.items() if k in known})


@dataclass(frozen=True)
class RequestLimits:
    """Bounds of a service request's numbers (from the node's parameters).

    Attributes
    ----------
    duration_range : tuple of float
        ``(low, high)`` s, the ``duration`` parameter's range.
    allowed_planning_time_range : tuple of float
        ``(low, high)`` s.
    sample_rate : float
        Hz, of the published trajectory.
    max_points : int
        Most trajectory points (duration x sample_rate + 1).
    """

    duration_range: Tuple[float, float] = (1e-3, 600.0)
    allowed_planning_time_range: Tuple[float, float] = (1e-3, 600.0)
    sample_rate: float = 100.0
    max_points: int = 20_000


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
    duration : float
        s; 0.0 = the shortest duration meeting every limit (auto).
    use_singularity : bool
    execute : bool
    allowed_planning_time : float or None
        s; None = the node's parameter.
    core_options : dict
        Further :class:`~manip_planner.problem.PlanRequest` fields of the request.
    """

    start: Optional[Tuple[np.ndarray, np.ndarray]]
    goal: np.ndarray
    duration: Optional[float]
    use_singularity: bool
    execute: bool
    allowed_planning_time: Optional[float] = None
    core_options: dict = None


def request_inputs(
    request, joint_names: Sequence[str], base_frame: str, limits: Optional[RequestLimits] = None
) -> ServiceInputs:
    """Convert a ``PlanTrajectory.Request``.

    Parameters
    ----------
    request : manip_planner_msgs.srv.PlanTrajectory.Request
    joint_names : sequence of str
        The planner's joints (order of the returned vectors).
    base_frame : str
        Accepted goal frame (besides an empty frame_id).
    limits : RequestLimits, optional
        Bounds of duration and allowed_planning_time (default :class:`RequestLimits`).

    Raises
    ------
    InvalidInputError
        Field ``goal.*``, ``start.*``, ``duration`` or ``allowed_planning_time``, with the
        value (see :func:`error_code_for` for the codes).
    """
    limits = limits or RequestLimits()
    goal = point_stamped_to_goal(request.goal, base_frame, field="goal")
    start = None
    if has_start(request.start):
        if not len(request.start.name) and not len(request.start.position):
            raise InvalidInputError(
                "start.name",
                [],
                "a start with velocities but no joint names and positions; leave start empty to plan "
                "from the latest joint state",
            )
        start = joint_state_to_arrays(request.start, joint_names, field="start")
    duration = _bounded("duration", request.duration, limits.duration_range, "the shortest feasible duration")
    if duration is not None and duration * limits.sample_rate + 1 > limits.max_points:
        raise InvalidInputError(
            "duration",
            duration,
            f"at sample_rate={limits.sample_rate:g} Hz gives {duration * limits.sample_rate + 1:.0f} "
            f"trajectory points, more than {limits.max_points}",
        )
    allowed = _bounded(
        "allowed_planning_time",
        getattr(request, "allowed_planning_time", 0.0),
        limits.allowed_planning_time_range,
        "the allowed_planning_time parameter",
    )
    options = {}
    for name, key in (
        ("velocity_scaling_factor", "velocity_scaling"),
        ("acceleration_scaling_factor", "acceleration_scaling"),
    ):
        v = float(getattr(request, name, 0.0))
        if not math.isfinite(v) or not 0.0 <= v <= 1.0:
            raise InvalidInputError(name, _short(v), "must be in (0, 1], or 0 for the joint_limits file's default")
        if v > 0.0:
            options[key] = v
    return ServiceInputs(
        start=start,
        goal=goal,
        duration=0.0 if duration is None else duration,
        use_singularity=bool(request.use_singularity_avoidance),
        execute=bool(request.execute),
        allowed_planning_time=allowed,
        core_options=options,
    )


def _bounded(name: str, value, bounds: Tuple[float, float], zero_means: str) -> Optional[float]:
    """A request number: 0 = None (the default), else finite within ``bounds``."""
    v = float(value)
    low, high = bounds
    if not math.isfinite(v) or v < 0.0:
        raise InvalidInputError(name, _short(v), f"must be finite and >= 0 s (0 = {zero_means})")
    if v == 0.0:
        return None
    if v == 0.0:
        return None
    if not low <= v <= high:
        raise InvalidInputError(name, _short(v), f"must be 0 ({zero_means}) or in [{low:g}, {high:g}] s")
    return v


def _short(v: float):
    """A float for messages: ``%.6g`` (no 300-digit numbers)."""
    return float(f"{v:.6g}") if math.isfinite(v) else v


def error_code_for(exc: BaseException) -> str:
    """The stable error code (:data:`ERROR_CODES`) of an exception raised while planning.

    The code is the one set where the error was raised (``exc.code``). Two kinds are
    reported under the service's names: robot-model errors (``invalid_robot_model``,
    ``unknown_joint``: the parameters cannot build a planner) as ``planner_unavailable``,
    and the core's generic ``invalid_input`` by the input it names (its ``field``
    attribute: ``goal...`` -> ``invalid_goal``, ``duration`` -> ``invalid_duration``, ...).
    Never by the message text.
    """
    code = getattr(exc, "code", None)
    if not isinstance(exc, ManipPlannerError):
        return "internal_error"
    if code in ERROR_CODES:
        return code
    if code in ("invalid_robot_model", "unknown_joint"):
        return "planner_unavailable"
    if code == InvalidInputError.code and isinstance(exc, InvalidInputError):
        field = str(exc.field)
        for prefix, field_code in _FIELD_CODES:
            if field.startswith(prefix):
                return field_code
    return "invalid_request"


#: The service code of a generic core ``invalid_input`` error by the input (field) it names.
_FIELD_CODES = (
    ("goal", "invalid_goal"),
    ("duration", "invalid_duration"),
    ("joint_limits", "planner_unavailable"),
    ("trajectory", "invalid_trajectory"),
    ("start_q", "invalid_joint_state"),
    ("start_qd", "invalid_joint_state"),
    ("start.", "invalid_joint_state"),
    ("joint_state.", "invalid_joint_state"),
)


def limit_violation(sampled, limits) -> Optional[str]:
    """Why ``sampled`` leaves a joint limit, or None: the core check
    :func:`manip_planner.trajectory.limit_check.check_limits` on its points and on the cubic Hermite
    curve a controller follows between them.

    Parameters
    ----------
    sampled : SampledTrajectory
        Times (K,) s, positions (K, n) rad, velocities (K, n) rad/s, accelerations (K, n)
        rad/s^2 when known.
    limits : JointLimits
        The limits the plan was made for (with its request's scaling factors).

    Returns
    -------
    str or None
        The worst violation, naming the joint, the time, the value and the limit.
    """
    from manip_planner.trajectory.limit_check import check_samples

    violation = check_samples(sampled, limits)
    return None if violation is None else violation.message


def published_violation(msg, limits) -> Optional[str]:
    """Why a ``JointTrajectory`` about to be published leaves a joint limit, or None.

    The core check (:func:`manip_planner.trajectory.limit_check.check_limits`) on exactly what the
    controller receives: the points' positions and velocities and the cubic Hermite curve
    between them.
    """
    from manip_planner.trajectory.limit_check import check_limits

    from .trajectory import joint_trajectory_to_arrays

    names = list(msg.joint_names)
    times, positions, velocities = joint_trajectory_to_arrays(msg, names, field="trajectory")
    if velocities is None:
        velocities = np.zeros_like(positions)
    violation = check_limits(limits, names, times, positions, velocities)
    return None if violation is None else violation.message


def executable_message(sampled, limits, checked=None, frame_id: str = ""):
    """The ``JointTrajectory`` of a plan and why it must not be sent to a controller ("" = it may).

    The points and their verdict come from the one check,
    :func:`manip_planner.trajectory.limit_check.check_executable` (the samples, then exactly
    the points the message carries, with the cubic Hermite curve between them); this only
    writes the arrays into the message. ``checked`` is that check as the planning worker
    ran it; it is used only when it checked the same ``limits`` (else the check runs here).

    Parameters
    ----------
    sampled : SampledTrajectory
        The plan's samples.
    limits : JointLimits or None
        The limits the plan was made for (with its request's scaling factors); None: a
        failed plan, converted for inspection only (no check, no at-rest requirement).
    checked : ExecutableCheck, optional
    frame_id : str

    Returns
    -------
    (trajectory_msgs.msg.JointTrajectory or None, str)
        The message (None when the samples cannot be converted) and the problem: a limit
        violation naming joint, kind, value, limit and time, or the conversion error.
    """
    from manip_planner.trajectory.limit_check import ExecutableCheck, check_executable, same_limits

    from .trajectory import points_to_joint_trajectory

    usable = isinstance(checked, ExecutableCheck) and (
        same_limits(checked.limits, limits) if limits is not None else checked.limits is None
    )
    if not usable:
        checked = check_executable(sampled, limits)
    msg = None if checked.points is None else points_to_joint_trajectory(checked.points, frame_id)
    return msg, checked.problem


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
        response.manipulability = array("d", np.asarray(lam, dtype=np.float64).tobytes()) if lam is not None else []
    response.mean_manipulability = float(result.mean_manipulability)
    response.final_manipulability = float(result.final_manipulability)
    response.goal_error = float(result.goal_error_m)
    response.planning_time = float(planning_time)
    response.duration = float(result.trajectory.duration)
    return response
