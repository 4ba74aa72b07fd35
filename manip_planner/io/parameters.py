"""The planner node's parameters as data: every setting's name, default, type, description, range.

One table for the node (declared as ROS parameters by :mod:`manip_planner.msg_adapters.params`),
replay and the CLI (:func:`manip_planner.io.settings.load_settings`). The PlannerConfig rows take
their defaults from :class:`~manip_planner.config.PlannerConfig` itself, so the two cannot drift.
"""

from __future__ import annotations

import os
from dataclasses import fields
from typing import Dict, Tuple

from manip_planner.config import SOLVERS, PlannerConfig
from manip_planner.io.execution_settings import execution_param_specs
from manip_planner.io.frame_settings import frame_param_specs
from manip_planner.io.param_spec import ParamSpec, ParamType

__all__ = [
    "PARAMETERS",
    "PLANNER_FIELDS",
    "UNDESCRIBED_FIELDS",
    "ROBOT_PARAMETERS",
    "PLANNER_PARAMETERS",
    "SPECS",
    "DEFAULT_LOG_DIRECTORY",
    "default_log_directory",
    "MAX_TRAJECTORY_POINTS",
]


def default_log_directory() -> str:
    """``$ROS_HOME/manip_planner/logs`` (``ROS_HOME`` defaults to ``~/.ros``, as ROS 2's own logs)."""
    return os.path.join(os.environ.get("ROS_HOME") or "~/.ros", "manip_planner", "logs")


#: Where run logs go by default (``~`` expanded when the node starts); read at import.
DEFAULT_LOG_DIRECTORY = default_log_directory()
#: Most points a published trajectory may have (duration x sample_rate + 1).
MAX_TRAJECTORY_POINTS = 20_000

_T = ParamType


_DEFAULT = PlannerConfig()

# (name, type, description, range or choices) of every PlannerConfig field; the
# defaults come from PlannerConfig itself so the two cannot drift apart.
_PLANNER_TABLE = (
    ("n_support", _T.PARAMETER_INTEGER, "Support intervals N of the GP trajectory (N + 1 support states).", (1, 1000)),
    (
        "n_interp",
        _T.PARAMETER_INTEGER,
        "GP-interpolated states per interval where singularity and collision costs are also evaluated.",
        (0, 100),
    ),
    (
        "duration",
        _T.PARAMETER_DOUBLE,
        "Default trajectory duration T, s (a service request may override it within this range).",
        (1e-3, 600.0),
    ),
    (
        "qc",
        _T.PARAMETER_DOUBLE,
        "White-noise-acceleration power-spectral density Q_c = qc I, (rad/s^2)^2 s.",
        (1e-9, 1e12),
    ),
    (
        "sigma_singularity",
        _T.PARAMETER_DOUBLE,
        "Final standard deviation sigma_S of the singularity residual ln(lambda_max/lambda) (Sigma_S = sigma_S^2).",
        (1e-9, 1e6),
    ),
    (
        "singularity_continuation",
        _T.PARAMETER_DOUBLE_ARRAY,
        "sigma_S values solved in turn before sigma_singularity, each warm-started from the last.",
        None,
    ),
    (
        "singularity_huber",
        _T.PARAMETER_DOUBLE,
        "Threshold on ln(lambda_max/lambda) above which the singularity cost grows linearly (Huber); 0 = off.",
        (0.0, 1e6),
    ),
    (
        "singularity_skip_intervals",
        _T.PARAMETER_INTEGER,
        "Singularity factors start at support k = this value (none next to a possibly singular start).",
        (1, 1000),
    ),
    (
        "sigma_obstacle",
        _T.PARAMETER_DOUBLE,
        "Standard deviation of the collision hinge (Sigma_obs = sigma^2), m.",
        (1e-9, 1e6),
    ),
    ("epsilon", _T.PARAMETER_DOUBLE, "Collision safety distance eps of the hinge max(0, eps - d), m.", (0.0, 10.0)),
    ("sigma_goal", _T.PARAMETER_DOUBLE, "Standard deviation of the goal position residual, m.", (1e-12, 1e6)),
    (
        "sigma_goal_orientation",
        _T.PARAMETER_DOUBLE,
        "Standard deviation of the goal orientation residual, rad.",
        (1e-12, 1e6),
    ),
    ("sigma_start", _T.PARAMETER_DOUBLE, "Standard deviation of the start prior, rad and rad/s.", (1e-12, 1e6)),
    ("sigma_end_velocity", _T.PARAMETER_DOUBLE, "Standard deviation of the end-at-rest prior, rad/s.", (1e-12, 1e6)),
    ("sigma_limits", _T.PARAMETER_DOUBLE, "Standard deviation of the joint limit hinges, rad and rad/s.", (1e-12, 1e6)),
    ("joint_limit_margin", _T.PARAMETER_DOUBLE, "Margin kept inside the URDF position limits, rad.", (0.0, 3.2)),
    (
        "velocity_limit_margin",
        _T.PARAMETER_DOUBLE,
        "Fraction of the URDF velocity limit kept free, in [0, 1).",
        (0.0, 0.99),
    ),
    (
        "velocity_limit_scale",
        _T.PARAMETER_DOUBLE,
        "Velocity limit used = scale * URDF limit * (1 - margin).",
        (1e-6, 100.0),
    ),
    (
        "manipulability",
        _T.PARAMETER_STRING,
        "Manipulability measure: 'full' (6 x n Jacobian) or 'translation' (3 x n).",
        ("full", "translation"),
    ),
    (
        "lambda_floor",
        _T.PARAMETER_DOUBLE,
        "Floor lambda_f of the clamp sqrt(lambda^2 + lambda_f^2) keeping the singularity cost finite.",
        (1e-15, 1.0),
    ),
    (
        "solver",
        _T.PARAMETER_STRING,
        "Batch optimizer: lm (trajectory Levenberg-Marquardt), gn (gtsam Gauss-Newton), dogleg (gtsam), "
        "gtsam_lm (gtsam Levenberg-Marquardt).",
        tuple(SOLVERS),
    ),
    ("max_iterations", _T.PARAMETER_INTEGER, "Optimizer iteration limit per continuation stage.", (1, 100000)),
    (
        "relative_error_tol",
        _T.PARAMETER_DOUBLE,
        "Relative error decrease below which a stage has converged.",
        (1e-15, 1.0),
    ),
    (
        "goal_tolerance",
        _T.PARAMETER_DOUBLE,
        "Goal position error above which a plan fails (goal_not_reached), m.",
        (1e-9, 1.0),
    ),
    (
        "goal_orientation_tolerance",
        _T.PARAMETER_DOUBLE,
        "Goal orientation error above which a plan with an orientation goal fails (goal_not_reached), rad.",
        (1e-9, 3.2),
    ),
    (
        "allowed_planning_time",
        _T.PARAMETER_DOUBLE,
        "Planning deadline of one plan, s (MoveIt's allowed_planning_time; a service request may ask for "
        "another value in this range); past it the plan ends with 'timeout', and a plan still running "
        "0.2 s later is stopped.",
        (1e-3, 600.0),
    ),
    (
        "sigma_acceleration_limits",
        _T.PARAMETER_DOUBLE,
        "Standard deviation of the acceleration limit hinges, rad/s^2.",
        (1e-9, 1e6),
    ),
    (
        "acceleration_limit_margin",
        _T.PARAMETER_DOUBLE,
        "Fraction of the acceleration limit kept free by the hinges, in [0, 1).",
        (0.0, 0.99),
    ),
    (
        "feasibility_rounds",
        _T.PARAMETER_INTEGER,
        "Re-solves with escalated limit/goal weights while a limit is violated.",
        (0, 20),
    ),
    (
        "feasibility_penalty_growth",
        _T.PARAMETER_DOUBLE,
        "Factor on the limit/goal weights per feasibility round (> 1).",
        (1.01, 1e6),
    ),
    (
        "self_collision",
        _T.PARAMETER_BOOL,
        "Self-collision hinges between capsules of non-adjacent links, and the self_collision check of plans.",
        None,
    ),
    (
        "self_collision_margin",
        _T.PARAMETER_DOUBLE,
        "Safety distance of the self-collision hinge max(0, margin - d), m (capsules already bound the meshes).",
        (0.0, 0.5),
    ),
    (
        "initializations",
        _T.PARAMETER_INTEGER,
        "Singularity-aware solves from different end configurations of a position goal (1 = the nearest only).",
        (1, 10),
    ),
    (
        "initialization_seeds",
        _T.PARAMETER_INTEGER,
        "IK seeds of the search for other end configurations.",
        (0, 100),
    ),
    (
        "initialization_gain",
        _T.PARAMETER_DOUBLE,
        "Another end configuration is solved when its initial line's mean manipulability is this multiple (>= 1).",
        (1.0, 100.0),
    ),
    (
        "initialization_search_below",
        _T.PARAMETER_DOUBLE,
        "Other end configurations are searched when the first plan failed or its mean lambda is below this share.",
        (0.01, 1.0),
    ),
    (
        "initialization_search_end_below",
        _T.PARAMETER_DOUBLE,
        "... or when the first plan's initial end configuration has lambda below this share of lambda_max.",
        (0.01, 1.0),
    ),
)


def _undescribed_fields() -> tuple:
    """Rows for PlannerConfig fields missing from the table (declared with a generic text).

    A setting added to PlannerConfig is thus a parameter at once; the unit tests ask for
    a proper row (description and range).
    """
    known = {row[0] for row in _PLANNER_TABLE}
    rows = []
    for f in fields(PlannerConfig):
        if f.name in known:
            continue
        value = getattr(_DEFAULT, f.name)
        if isinstance(value, bool):
            ptype = _T.PARAMETER_BOOL
        elif isinstance(value, int):
            ptype = _T.PARAMETER_INTEGER
        elif isinstance(value, float):
            ptype = _T.PARAMETER_DOUBLE
        elif isinstance(value, str):
            ptype = _T.PARAMETER_STRING
        elif isinstance(value, tuple):
            ptype = _T.PARAMETER_DOUBLE_ARRAY
        else:  # pragma: no cover - no such field today
            continue
        rows.append((f.name, ptype, f"PlannerConfig.{f.name} (see manip_planner.config).", None))
    return tuple(rows)


def _planner_specs() -> Tuple[ParamSpec, ...]:
    specs = []
    for name, ptype, text, extra in _PLANNER_TABLE + _undescribed_fields():
        default = getattr(_DEFAULT, name)
        if ptype == _T.PARAMETER_DOUBLE_ARRAY:
            default = [float(v) for v in default]
        elif ptype == _T.PARAMETER_DOUBLE:
            default = float(default)
        if ptype == _T.PARAMETER_STRING:
            specs.append(ParamSpec(name, default, ptype, text, choices=extra))
        else:
            specs.append(ParamSpec(name, default, ptype, text, range=extra))
    return tuple(specs)


_NODE_SPECS = (
    ParamSpec(
        "robot_description",
        "",
        _T.PARAMETER_STRING,
        "URDF XML of the robot (robot_state_publisher convention); takes precedence over robot_urdf.",
    ),
    ParamSpec(
        "robot_urdf",
        "",
        _T.PARAMETER_STRING,
        "Path of the robot's URDF file; empty with an empty robot_description = the example-robot-data UR10.",
    ),
    ParamSpec(
        "robot_description_topic",
        "",
        _T.PARAMETER_STRING,
        "std_msgs/String topic (transient local) carrying the URDF, e.g. /robot_description; "
        "each message sets robot_description. Empty = not subscribed.",
        read_only=True,
    ),
    ParamSpec(
        "base_frame",
        "base_link",
        _T.PARAMETER_STRING,
        "Planning frame: plans, markers and the published trajectory's goal are in it; goals and obstacles "
        "may also be given in any link of the URDF, world_frame, or (when tf2_ros is installed) a tf frame.",
    ),
    ParamSpec("tool_frame", "tool0", _T.PARAMETER_STRING, "Frame whose origin is driven to the goal point."),
    ParamSpec(
        "joint_names",
        [],
        _T.PARAMETER_STRING_ARRAY,
        "Planned joints from base to tool; empty = every 1-DOF joint on the base-to-tool chain.",
    ),
    ParamSpec(
        "obstacles",
        [],
        _T.PARAMETER_STRING_ARRAY,
        "Static obstacles in the base frame, one YAML/JSON mapping per entry, e.g. "
        "'{type: box, name: table, center: [0.75, -0.15, 0.85], size: [0.6, 1.0, 0.05]}' or "
        "'{type: sphere, center: [x, y, z], radius: r}' (m). Empty entries are ignored.",
    ),
    ParamSpec(
        "sample_rate", 100.0, _T.PARAMETER_DOUBLE, "Rate of the published trajectory points, Hz.", range=(1.0, 1000.0)
    ),
    ParamSpec(
        "log_directory",
        DEFAULT_LOG_DIRECTORY,
        _T.PARAMETER_STRING,
        "Directory of the MCAP run logs (one bag per node run); empty = no logs; default "
        "$ROS_HOME/manip_planner/logs (ROS_HOME defaults to ~/.ros).",
    ),
    ParamSpec(
        "joint_state_timeout",
        1.0,
        _T.PARAMETER_DOUBLE,
        "A /joint_states message older than this is stale and not planned from, s; 0 = never stale.",
        range=(0.0, 1e6),
    ),
    ParamSpec(
        "trajectory_topic",
        "joint_trajectory_controller/joint_trajectory",
        _T.PARAMETER_STRING,
        "Topic of the published trajectory_msgs/JointTrajectory (the controller's command topic; "
        "relative names resolve in the node's namespace).",
        read_only=True,
    ),
    ParamSpec(
        "replan_max_state_age",
        0.03,
        _T.PARAMETER_DOUBLE,
        "A joint state older than this is not pinned into a live iSAM2 replan (the goal is planned in "
        "batch from it instead), s; default 3 periods of a 100 Hz joint_states stream.",
        range=(0.0, 10.0),
    ),
    ParamSpec(
        "future_stamp_tolerance",
        0.1,
        _T.PARAMETER_DOUBLE,
        "A joint state stamped more than this ahead of the node's clock is refused, s.",
        range=(0.0, 60.0),
    ),
    ParamSpec(
        "link_capsules",
        "",
        _T.PARAMETER_STRING,
        "Overrides of the arm's collision capsules, a YAML mapping link -> {radius: m, p0: [x, y, z], "
        "p1: [x, y, z]} (link frame, m; a subset keeps the derived rest) or link -> {disabled: true}; "
        "empty = every capsule derived from the URDF.",
    ),
    ParamSpec(
        "joint_limits",
        "",
        _T.PARAMETER_STRING,
        "Path of a MoveIt-style joint_limits.yaml (max_velocity, max_acceleration, position limits, default "
        "scaling factors) merged over the URDF's limits; empty = the file shipped for the robot "
        "(config/joint_limits_ur10.yaml, config/joint_limits_panda.yaml), else the URDF's limits.",
    ),
    ParamSpec(
        "replan_during_execution",
        True,
        _T.PARAMETER_BOOL,
        "A goal arriving while a trajectory executes updates the iSAM2 graph from the measured state "
        "(true) or is planned from scratch (false).",
    ),
    ParamSpec(
        "autostart",
        True,
        _T.PARAMETER_BOOL,
        "The lifecycle node configures and activates itself at start-up (true), or starts unconfigured and "
        "waits for the lifecycle transitions (false).",
        read_only=True,
    ),
) + frame_param_specs()
_NODE_SPECS += execution_param_specs()  # manip_planner/io/execution_settings.py

#: Every PlannerConfig field, as a parameter.
PLANNER_FIELDS: Tuple[str, ...] = tuple(row[0] for row in _PLANNER_TABLE + _undescribed_fields())
#: PlannerConfig fields declared without a description of their own (should be empty).
UNDESCRIBED_FIELDS: Tuple[str, ...] = tuple(row[0] for row in _undescribed_fields())
#: Parameters that define the robot model (a change rebuilds the model).
ROBOT_PARAMETERS: Tuple[str, ...] = (
    "robot_description",
    "robot_urdf",
    "base_frame",
    "tool_frame",
    "joint_names",
    "link_capsules",
    "joint_limits",
)
#: Parameters a Planner depends on (a change is checked by building the planner).
PLANNER_PARAMETERS: Tuple[str, ...] = ROBOT_PARAMETERS + ("obstacles",) + PLANNER_FIELDS
#: All declared parameters, node settings first.
PARAMETERS: Tuple[ParamSpec, ...] = _NODE_SPECS + _planner_specs()
_SPECS: Dict[str, ParamSpec] = {s.name: s for s in PARAMETERS}
#: Every parameter by name.
SPECS = _SPECS
