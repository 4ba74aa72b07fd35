"""Plan records as ``diagnostic_msgs/DiagnosticArray`` (published and logged per plan).

One :class:`~diagnostic_msgs.msg.DiagnosticStatus` per plan, named
``<node name>: plan``, with the outcome in ``level``/``message`` and every figure as a
``KeyValue`` (numbers written with ``repr`` so they read back exactly):

================================  =====================================================
key                               value
================================  =====================================================
plan_id                           running number of the plan in this node run
source                            ``topic`` or ``service``
status                            PlanStatus value, or ``rejected`` (bad input)
error_code                        "" on success, else the stable error code
method                            ``batch-lm``, ``isam2``, ... ("" when rejected)
iterations                        optimizer iterations (iSAM2 update steps)
planning_time_s                   wall time of the planner calls in the node, s
init_time_s, solve_time_s         the planner's own split of it, s
mean/final/min_manipulability     of the sampled trajectory (dimensionless)
lambda_max                        the robot's largest manipulability
goal_error_m, min_clearance_m     m ("" when there are no obstacles)
goal_x, goal_y, goal_z            the goal used, base frame, m
goal_stamp_ns                     header stamp of the goal message, ns
duration_s, n_support             of the planned problem
use_singularity_avoidance         ``true`` / ``false``
executed                          ``true`` when published to the controller
fixed_index, t_fixed_s            iSAM2 replans: support index pinned to the measured
                                  state and its time, s; the published part starts there
coalesced_goals                   goals superseded before they could be planned
================================  =====================================================

Every execution event (:mod:`manip_planner.ros.trajectory_execution`) is one more record,
``<node name>: execution`` (:func:`execution_diagnostics`), level OK (``sent``,
``accepted``, ``succeeded``, ``preempted``), WARN (``canceled``) or ERROR (``rejected``,
``aborted``, ``tracking_error``, ``stalled``, ``goal_not_reached``, ``no_feedback``,
``no_controller``, ``send_failed``):

================================  =====================================================
key                               value
================================  =====================================================
execution_id, plan_id             running number of the execution; the plan it runs
outcome                           the event (see above)
path                              ``action`` (FollowJointTrajectory) or ``topic``
controller                        the action or topic name the trajectory went to
error_code, error_code_name       the controller's FollowJointTrajectory result code
                                  (0 ``SUCCESSFUL``, -4 ``PATH_TOLERANCE_VIOLATED``, ...)
error_string                      the controller's text
latency_s                         event time minus send time, s
duration_s                        the trajectory's end time, s
monitor                           the joint-state monitor's verdict (``executing``,
                                  ``succeeded``, ``tracking_error``, ...)
max_error_rad, max_error_joint    largest joint error from the trajectory so far, rad,
max_error_time_s                  its joint and time since the start, s
final_error_rad                   latest error from the last point, rad
lateness_s                        goal reached minus end time, s (succeeded only)
n_measurements                    joint states judged
================================  =====================================================
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Mapping, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

__all__ = [
    "plan_diagnostics",
    "execution_diagnostics",
    "EXECUTION_LEVELS",
    "duplicate_findings",
    "duplicate_diagnostics",
    "status_to_dict",
    "diagnostics_to_dicts",
    "format_value",
    "parse_value",
]


def format_value(value: Any) -> str:
    """A KeyValue value: ``repr`` for floats (exact round trip), lower-case bools, "" for None."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        return format_value(value.item())
    return str(value)


def parse_value(text: str) -> Any:
    """Inverse of :func:`format_value`: int, float, bool, None ("") or the string."""
    if text == "":
        return None
    if text in ("true", "false"):
        return text == "true"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def plan_diagnostics(
    stamp,
    node_name: str,
    *,
    source: str,
    error_code: str = "",
    message: str = "",
    result=None,
    values: Optional[Mapping[str, Any]] = None,
    hardware_id: str = "manip_planner",
) -> DiagnosticArray:
    """One plan's record.

    Parameters
    ----------
    stamp : builtin_interfaces.msg.Time
        Header stamp.
    node_name : str
    source : str
        ``"topic"`` or ``"service"``.
    error_code : str
        "" for a usable plan; the stable error code otherwise.
    message : str
        Human-readable outcome; defaults to ``result.message``.
    result : PlanResult, optional
        The planner's result (absent when the input was rejected).
    values : mapping, optional
        Further keys (goal, timing, execution state; see the module table).

    Returns
    -------
    DiagnosticArray
        level OK (converged), WARN (usable: iteration limit) or ERROR (failed or rejected).
    """
    kv: Dict[str, Any] = {"source": source, "error_code": error_code}
    if result is not None:
        kv.update(
            status=result.status.value,
            method=result.method,
            iterations=int(result.iterations),
            init_time_s=float(result.init_time_s),
            solve_time_s=float(result.solve_time_s),
            mean_manipulability=float(result.mean_manipulability),
            final_manipulability=float(result.final_manipulability),
            min_manipulability=float(result.min_manipulability),
            lambda_max=float(result.lambda_max),
            goal_error_m=float(result.goal_error_m),
            min_clearance_m=None if result.min_clearance_m is None else float(result.min_clearance_m),
            final_error=float(result.final_error) if math.isfinite(result.final_error) else None,
        )
        if not message:
            message = result.message
        if error_code:
            level = DiagnosticStatus.ERROR
        elif result.status.value == "converged":
            level = DiagnosticStatus.OK
        else:
            level = DiagnosticStatus.WARN
    else:
        kv["status"] = "rejected"
        level = DiagnosticStatus.ERROR
    if values:
        kv.update(values)
    status = DiagnosticStatus(
        level=level,
        name=f"{node_name}: plan",
        message=message,
        hardware_id=hardware_id,
        values=[KeyValue(key=str(k), value=format_value(v)) for k, v in kv.items()],
    )
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = [status]
    return msg


#: DiagnosticStatus level of each execution event.
EXECUTION_LEVELS = {
    "sent": DiagnosticStatus.OK,
    "accepted": DiagnosticStatus.OK,
    "succeeded": DiagnosticStatus.OK,
    "preempted": DiagnosticStatus.OK,  # a newer plan (e.g. a live replan) took over: normal operation
    "canceled": DiagnosticStatus.WARN,
}


def execution_diagnostics(
    stamp, node_name: str, outcome: str, message: str, values: Mapping[str, Any], hardware_id: str = "manip_planner"
) -> DiagnosticArray:
    """One execution event's record (see the module's second table).

    Parameters
    ----------
    stamp : builtin_interfaces.msg.Time
    node_name : str
    outcome : str
        The event; its level is :data:`EXECUTION_LEVELS` (ERROR when not listed).
    message : str
        Human-readable sentence.
    values : mapping
        Further keys.
    """
    kv: Dict[str, Any] = {"outcome": outcome}
    kv.update(values)
    status = DiagnosticStatus(
        level=EXECUTION_LEVELS.get(outcome, DiagnosticStatus.ERROR),
        name=f"{node_name}: execution",
        message=message,
        hardware_id=hardware_id,
        values=[KeyValue(key=str(k), value=format_value(v)) for k, v in kv.items()],
    )
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = [status]
    return msg


def duplicate_findings(
    own: str, trajectory_topic: str, publishers: List[str], service: str, servers: List[str]
) -> tuple:
    """Sentences naming the other nodes on this planner's trajectory topic and service.

    Parameters
    ----------
    own : str
        This node's fully qualified name.
    trajectory_topic, service : str
        Resolved names.
    publishers, servers : list of str
        Other nodes publishing on ``trajectory_topic`` / serving ``service``.

    Returns
    -------
    tuple of str
        Empty when this node is alone on both names.
    """
    out = []
    if publishers:
        out.append(
            f"{', '.join(publishers)} also publish(es) on {trajectory_topic}: two planners commanding one "
            f"controller fight over the arm; run each planner in its own namespace (e.g. __ns:=/arm1)"
        )
    if servers:
        out.append(
            f"{', '.join(servers)} also serve(s) {service}: clients reach either planner at random; "
            f"run each planner in its own namespace or under its own name"
        )
    return tuple(out)


def duplicate_diagnostics(stamp, node_name: str, findings, hardware_id: str = "manip_planner") -> DiagnosticArray:
    """The ``<node>: duplicates`` entry: WARN with the findings, OK (empty) when alone again."""
    status = DiagnosticStatus(
        level=DiagnosticStatus.WARN if findings else DiagnosticStatus.OK,
        name=f"{node_name}: duplicates",
        message="; ".join(findings) if findings else "no other planner on this node's topic and service",
        hardware_id=hardware_id,
        values=[KeyValue(key=f"finding_{i}", value=text) for i, text in enumerate(findings)],
    )
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = [status]
    return msg


def status_to_dict(status: DiagnosticStatus) -> Dict[str, Any]:
    """A DiagnosticStatus as ``{"name", "level", "message", "hardware_id", **values}`` (values parsed)."""
    level = status.level
    out: Dict[str, Any] = {
        "name": status.name,
        "level": level[0] if isinstance(level, bytes) else int(level),
        "message": status.message,
        "hardware_id": status.hardware_id,
    }
    for kv in status.values:
        out[kv.key] = parse_value(kv.value)
    return out


def diagnostics_to_dicts(msg) -> List[Dict[str, Any]]:
    """Every status of a DiagnosticArray (rclpy or rosbags message) as :func:`status_to_dict`."""
    return [status_to_dict(s) for s in msg.status]
