"""Settings of trajectory execution: the parameter rows and their validation (no ROS).

Declared by the planner node beside its other parameters (:mod:`manip_planner.io.parameters`,
:mod:`manip_planner.msg_adapters.params`), validated on set the same way (a bad value is
refused with the reason); used by :class:`manip_planner.ros.trajectory_execution.TrajectoryExecution`:

``execution_mode`` (string, default ``auto``)
    ``auto``: through the controller's ``control_msgs/action/FollowJointTrajectory`` when
    its server is discovered at send time, else on ``trajectory_topic``; ``action``:
    always the action (nothing is sent while no server is discovered, reported as
    ``no_controller``); ``topic``: always the ``JointTrajectory`` topic.
``follow_joint_trajectory_action`` (string, read-only, default
``joint_trajectory_controller/follow_joint_trajectory``)
    The action name (relative: in the node's namespace), joint_trajectory_controller's
    ``<controller>/follow_joint_trajectory``.
``execution_path_tolerance`` (double, rad, default 0.1)
    Largest error of any joint from the trajectory while it runs; also sent to the
    controller as every joint's ``path_tolerance``.
``execution_latency_tolerance`` (double, s, default 0.1)
    How much later than the send the controller may start the trajectory (its delivery)
    before the delay counts as tracking error (:mod:`manip_planner.tracking`).
``execution_goal_tolerance`` (double, rad, default 0.01)
    Largest error of any joint from the last point at the end; sent as ``goal_tolerance``.
``execution_goal_time_tolerance`` (double, s, default 0.5)
    How late the goal may be reached after the trajectory's end time; sent as
    ``goal_time_tolerance``.
``execution_stall_window`` (double, s, default 0.5) and ``execution_stall_motion`` (double, rad,
default 0.001)
    The arm counts as not moving (``stalled``) when it moved less than the motion over
    the window while the trajectory moved ten times that.
``execution_feedback_timeout`` (double, s, default 0.5)
    Longest gap without joint states while a trajectory runs (``no_feedback``).
``execution_cancel_on_error`` (bool, default true)
    Cancel the action goal when the monitor finds a tracking error, a stall, a missed goal
    or missing feedback (the controller then holds position). On the topic nothing is
    sent back; the outcome is reported either way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Tuple

from manip_planner.exceptions import InvalidInputError
from manip_planner.io.param_spec import ParamSpec, ParamType
from manip_planner.tracking import TrackingTolerances

__all__ = [
    "EXECUTION_MODES",
    "DEFAULT_ACTION_NAME",
    "EXECUTION_PARAMETER_ROWS",
    "EXECUTION_PARAMETER_NAMES",
    "execution_param_specs",
    "ExecutionSettings",
    "execution_settings_from_values",
]

_T = ParamType
EXECUTION_MODES = ("auto", "action", "topic")
DEFAULT_ACTION_NAME = "joint_trajectory_controller/follow_joint_trajectory"

#: ``(name, default, type, description, range or choices, read_only)``.
EXECUTION_PARAMETER_ROWS = (
    (
        "execution_mode",
        "auto",
        _T.PARAMETER_STRING,
        "How trajectories reach the controller: auto (FollowJointTrajectory action when its server is "
        "discovered, else the trajectory topic), action (only the action) or topic (only the topic).",
        EXECUTION_MODES,
        False,
    ),
    (
        "follow_joint_trajectory_action",
        DEFAULT_ACTION_NAME,
        _T.PARAMETER_STRING,
        "control_msgs/action/FollowJointTrajectory action of the controller (relative = in the node's namespace).",
        None,
        True,
    ),
    (
        "execution_path_tolerance",
        0.1,
        _T.PARAMETER_DOUBLE,
        "Largest joint error from the trajectory while it runs, rad (monitor and the goal's path_tolerance).",
        (1e-6, 10.0),
        False,
    ),
    (
        "execution_latency_tolerance",
        0.1,
        _T.PARAMETER_DOUBLE,
        "How much later than the send the controller may start the trajectory before the delay counts as "
        "tracking error, s.",
        (0.0, 1.0),
        False,
    ),
    (
        "execution_goal_tolerance",
        0.01,
        _T.PARAMETER_DOUBLE,
        "Largest joint error from the last point at the end, rad (monitor and the goal's goal_tolerance).",
        (1e-6, 10.0),
        False,
    ),
    (
        "execution_goal_time_tolerance",
        0.5,
        _T.PARAMETER_DOUBLE,
        "How late the goal may be reached after the trajectory's end time, s (monitor and goal_time_tolerance).",
        (0.0, 60.0),
        False,
    ),
    (
        "execution_stall_window",
        0.5,
        _T.PARAMETER_DOUBLE,
        "Window over which a not-moving arm is detected, s.",
        (0.01, 60.0),
        False,
    ),
    (
        "execution_stall_motion",
        0.001,
        _T.PARAMETER_DOUBLE,
        "Motion over the stall window below which the arm counts as not moving, rad.",
        (1e-6, 1.0),
        False,
    ),
    (
        "execution_feedback_timeout",
        0.5,
        _T.PARAMETER_DOUBLE,
        "Longest gap without joint states while a trajectory runs, s.",
        (0.01, 60.0),
        False,
    ),
    (
        "execution_cancel_on_error",
        True,
        _T.PARAMETER_BOOL,
        "Cancel the FollowJointTrajectory goal when the monitor finds a tracking error, stall, missed goal "
        "or missing feedback.",
        None,
        False,
    ),
)
EXECUTION_PARAMETER_NAMES: Tuple[str, ...] = tuple(row[0] for row in EXECUTION_PARAMETER_ROWS)
_DEFAULTS = {row[0]: row[1] for row in EXECUTION_PARAMETER_ROWS}
_RANGES = {row[0]: row[4] for row in EXECUTION_PARAMETER_ROWS if row[2] == _T.PARAMETER_DOUBLE}


def execution_param_specs() -> tuple:
    """The execution parameters as :class:`~manip_planner.io.param_spec.ParamSpec` objects."""
    specs = []
    for name, default, ptype, text, extra, read_only in EXECUTION_PARAMETER_ROWS:
        if ptype == _T.PARAMETER_STRING and extra is not None:
            specs.append(ParamSpec(name, default, ptype, text, choices=extra, read_only=read_only))
        elif ptype == _T.PARAMETER_DOUBLE:
            specs.append(ParamSpec(name, default, ptype, text, range=extra, read_only=read_only))
        else:
            specs.append(ParamSpec(name, default, ptype, text, read_only=read_only))
    return tuple(specs)


@dataclass(frozen=True)
class ExecutionSettings:
    """Validated execution parameters.

    Attributes
    ----------
    mode : str
        ``auto``, ``action`` or ``topic``.
    action_name : str
        FollowJointTrajectory action name (as given; relative names resolve in the node's namespace).
    tolerances : TrackingTolerances
        Monitor thresholds (rad, s).
    cancel_on_error : bool
    """

    mode: str = "auto"
    action_name: str = DEFAULT_ACTION_NAME
    tolerances: TrackingTolerances = TrackingTolerances()
    cancel_on_error: bool = True


def execution_settings_from_values(values: Mapping[str, Any]) -> ExecutionSettings:
    """:class:`ExecutionSettings` from parameter values (missing names take their defaults).

    Raises
    ------
    InvalidInputError
        Naming the parameter and the value: an unknown mode, an empty or malformed action
        name, a tolerance that is not a finite number in its range, a non-bool flag.
    """
    merged = dict(_DEFAULTS)
    merged.update({k: v for k, v in values.items() if k in _DEFAULTS})
    mode = merged["execution_mode"]
    if mode not in EXECUTION_MODES:
        raise InvalidInputError("execution_mode", mode, f"must be one of {', '.join(EXECUTION_MODES)}")
    action = merged["follow_joint_trajectory_action"]
    if not isinstance(action, str) or not action.strip() or any(c.isspace() for c in action.strip()):
        raise InvalidInputError("follow_joint_trajectory_action", action, "must be an action name without spaces")
    numbers = {}
    for name, (low, high) in _RANGES.items():
        value = merged[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise InvalidInputError(name, value, "must be a finite number")
        if not low <= float(value) <= high:
            raise InvalidInputError(name, value, f"must be in [{low:g}, {high:g}]")
        numbers[name] = float(value)
    cancel = merged["execution_cancel_on_error"]
    if not isinstance(cancel, bool):
        raise InvalidInputError("execution_cancel_on_error", cancel, "must be true or false")
    tolerances = TrackingTolerances(
        path_tolerance=numbers["execution_path_tolerance"],
        latency_tolerance=numbers["execution_latency_tolerance"],
        goal_tolerance=numbers["execution_goal_tolerance"],
        goal_time_tolerance=numbers["execution_goal_time_tolerance"],
        stall_window=numbers["execution_stall_window"],
        stall_motion=numbers["execution_stall_motion"],
        feedback_timeout=numbers["execution_feedback_timeout"],
    )
    return ExecutionSettings(mode=mode, action_name=action.strip(), tolerances=tolerances, cancel_on_error=cancel)
