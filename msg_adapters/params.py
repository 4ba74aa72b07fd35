"""ROS parameters of the planner node: declarations, validation and conversion.

Every planner setting is a ROS parameter with a :class:`ParameterDescriptor`
(description, range). :func:`declare_planner_parameters` declares them on a node;
:func:`settings_from_values` turns a ``{name: value}`` mapping into a frozen
:class:`NodeSettings` (with its validated :class:`~manip_planner.config.PlannerConfig`)
or raises a typed error naming the parameter and the value. The node validates every
``set_parameters`` request with :func:`validate_changes` in its
``add_on_set_parameters_callback`` and applies the new settings to the next plan.

Parameters (defaults in :data:`PARAMETERS` and ``config/planner.yaml``)
-----------------------------------------------------------------------
Robot: ``robot_description`` (URDF XML, the robot_state_publisher convention; wins
when set), ``robot_urdf`` (path; both empty = the UR10 of example-robot-data),
``robot_description_topic`` (read-only; "" = do not subscribe), ``base_frame``,
``tool_frame``, ``joint_names`` ([] = the chain from base to tool).

Planner: every field of :class:`~manip_planner.config.PlannerConfig` under its own
name (``qc``, ``sigma_singularity``, ``sigma_obstacle``, ``epsilon``, ``n_support``,
``n_interp``, ``duration``, ``solver``, ``max_iterations``, ...).

Obstacles: ``obstacles``, a string array; each entry is one obstacle as a YAML/JSON
flow mapping in the base frame (m), e.g.
``"{type: box, name: table, center: [0.75, -0.15, 0.85], size: [0.6, 1.0, 0.05]}"``,
``"{type: sphere, center: [0.5, 0.2, 0.6], radius: 0.1}"`` or
``"{type: cylinder, center: [...], radius: 0.05, length: 0.4}"``. Empty entries are
ignored (``['']`` clears the list: ROS cannot send a typed empty array).

Node: ``sample_rate`` (Hz), ``log_directory`` ("" = no run logs; default
``$ROS_HOME/manip_planner/logs``, ``ROS_HOME`` defaulting to ``~/.ros``),
``joint_state_timeout`` (s; 0 = never stale), ``trajectory_topic`` (read-only, relative),
``replan_during_execution``, ``replan_max_state_age`` (s), ``future_stamp_tolerance`` (s),
``joint_limits`` (path of a MoveIt joint_limits.yaml; "" = the default shipped for the
robot, e.g. ``config/joint_limits_ur10.yaml``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, fields
from typing import Any, Callable, Dict, Mapping, Optional, Sequence, Tuple

import yaml
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult

from manip_planner.config import SOLVERS, PlannerConfig
from manip_planner.exceptions import InvalidInputError, ManipPlannerError, ObstacleSpecError

from .frame_params import FrameSettings, frame_param_specs, frame_settings_from_values

__all__ = [
    "ParamSpec",
    "PARAMETERS",
    "PLANNER_FIELDS",
    "ROBOT_PARAMETERS",
    "PLANNER_PARAMETERS",
    "NodeSettings",
    "declare_planner_parameters",
    "parameter_values",
    "settings_from_values",
    "validate_changes",
    "robot_from_settings",
    "capsules_from_settings",
    "parse_link_capsules",
    "parse_obstacles",
    "load_parameter_file",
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

_T = ParameterType


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter.

    Attributes
    ----------
    name : str
    default : Any
        Default value; its type (with ``type``) is the parameter's static type.
    type : int
        ``rcl_interfaces.msg.ParameterType`` constant.
    description : str
        Shown by ``ros2 param describe``; carries the unit.
    range : tuple, optional
        ``(low, high)`` inclusive; a FloatingPointRange or IntegerRange in the descriptor.
    choices : tuple of str, optional
        Allowed string values (listed in ``additional_constraints``).
    read_only : bool
        Fixed after start-up.
    """

    name: str
    default: Any
    type: int
    description: str
    range: Optional[Tuple[float, float]] = None
    choices: Optional[Tuple[str, ...]] = None
    read_only: bool = False

    def descriptor(self) -> ParameterDescriptor:
        """The ``ParameterDescriptor`` declared for this parameter."""
        d = ParameterDescriptor(name=self.name, type=self.type, description=self.description, read_only=self.read_only)
        if self.range is not None:
            low, high = self.range
            if self.type == _T.PARAMETER_INTEGER:
                d.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=0)]
            elif self.type == _T.PARAMETER_DOUBLE:
                d.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
            d.additional_constraints = f"in [{low}, {high}]"
        if self.choices is not None:
            d.additional_constraints = "one of: " + ", ".join(self.choices)
        return d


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
) + frame_param_specs()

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


@dataclass(frozen=True)
class NodeSettings:
    """Validated settings of the planner node (built by :func:`settings_from_values`).

    Attributes
    ----------
    planner : PlannerConfig
    obstacles : tuple
        Obstacle objects (Box, Sphere, Cylinder), base frame.
    obstacle_specs : tuple of str
        The ``obstacles`` parameter entries they were parsed from.
    robot_description, robot_urdf, base_frame, tool_frame : str
    joint_names : tuple of str
        Empty = the chain default.
    robot_description_topic : str
    sample_rate : float
        Hz.
    log_directory : str
        Expanded path, or "" for no logs.
    joint_state_timeout : float
        s; 0 = never stale.
    trajectory_topic : str
    link_capsules : str
        The ``link_capsules`` parameter (YAML text); :attr:`capsule_overrides` is its
        parsed mapping.
    replan_during_execution : bool
    replan_max_state_age : float
        s; older joint states are not pinned into iSAM2 replans.
    future_stamp_tolerance : float
        s; joint states stamped further ahead are refused.
    joint_limits : str
        Path of a MoveIt-style joint_limits.yaml ("" = the default shipped for the robot).
    frames : FrameSettings
        World frame, goal_pose orientation, tf2 timeout
        (:mod:`msg_adapters.frame_params`).
    """

    planner: PlannerConfig
    obstacles: tuple = ()
    obstacle_specs: Tuple[str, ...] = ()
    robot_description: str = ""
    robot_urdf: str = ""
    robot_description_topic: str = ""
    base_frame: str = "base_link"
    tool_frame: str = "tool0"
    joint_names: Tuple[str, ...] = ()
    sample_rate: float = 100.0
    log_directory: str = ""
    joint_state_timeout: float = 1.0
    trajectory_topic: str = "joint_trajectory_controller/joint_trajectory"
    replan_during_execution: bool = True
    link_capsules: str = ""
    replan_max_state_age: float = 0.03
    future_stamp_tolerance: float = 0.1
    joint_limits: str = ""
    frames: FrameSettings = FrameSettings()
    values: Dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    @property
    def allowed_planning_time(self) -> float:
        """Deadline of a plan, s (``PlannerConfig.allowed_planning_time``)."""
        return float(self.planner.allowed_planning_time)

    @property
    def request_limits(self):
        """The bounds a service request is checked against (:class:`~msg_adapters.plan_service.RequestLimits`)."""
        from .plan_service import RequestLimits

        return RequestLimits(
            duration_range=_SPECS["duration"].range,
            allowed_planning_time_range=_SPECS["allowed_planning_time"].range,
            sample_rate=self.sample_rate,
            max_points=MAX_TRAJECTORY_POINTS,
        )

    @property
    def sample_dt(self) -> float:
        """Period of the published trajectory points, 1 / sample_rate, s."""
        return 1.0 / self.sample_rate

    @property
    def robot_key(self) -> tuple:
        """Everything the robot model depends on (equal keys = same model)."""
        return (
            self.robot_description,
            self.robot_urdf,
            self.base_frame,
            self.tool_frame,
            self.joint_names,
            self.link_capsules,
            self.joint_limits,
        )

    @property
    def capsule_overrides(self) -> Dict[str, Dict[str, Any]]:
        """``link_capsules`` parsed: ``link -> override mapping`` (empty = none)."""
        return parse_link_capsules(self.link_capsules)

    def planner_key(self) -> tuple:
        """Everything a Planner depends on: robot, configuration and obstacle specs."""
        return self.robot_key + (self.planner, self.obstacle_specs)


# ---------------------------------------------------------------------- conversion
def parse_obstacles(entries: Sequence[str]) -> tuple:
    """Parse the ``obstacles`` parameter.

    Parameters
    ----------
    entries : sequence of str
        One YAML/JSON flow mapping per obstacle (see the module docstring) or the
        command-line syntax (``box:CX,CY,CZ,SX,SY,SZ``, ``sphere:CX,CY,CZ,R``,
        ``cylinder:CX,CY,CZ,R,H``); empty entries are skipped. Unnamed obstacles are
        called ``obstacle_<i>``.

    Returns
    -------
    tuple
        Box, Sphere or Cylinder objects, base frame, m.

    Raises
    ------
    ObstacleSpecError
        Naming ``obstacles[i]`` and the entry, when an entry is not a mapping, has an
        unknown type or bad dimensions, or two obstacles share a name.
    """
    from manip_planner.collision.obstacles import obstacle_from_dict, parse_obstacle_spec

    out, names = [], set()
    for i, entry in enumerate(entries):
        if not isinstance(entry, str):
            raise ObstacleSpecError(f"obstacles[{i}]", entry, "must be a string holding a YAML mapping")
        if not entry.strip():
            continue
        try:
            spec = yaml.safe_load(entry)
        except yaml.YAMLError as exc:
            raise ObstacleSpecError(f"obstacles[{i}]", entry, f"is not valid YAML: {_first_line(exc)}") from None
        if not isinstance(spec, (dict, str)):
            raise ObstacleSpecError(
                f"obstacles[{i}]", entry, "must be a mapping like {type: sphere, center: [x, y, z], radius: r}"
            )
        try:
            if isinstance(spec, str):  # the command-line syntax, e.g. sphere:0.5,0.2,0.6,0.1
                obstacle = parse_obstacle_spec(spec.strip(), name=f"obstacle_{i}")
            else:
                spec = dict(spec)
                spec.setdefault("name", f"obstacle_{i}")
                obstacle = obstacle_from_dict(spec)
        except ManipPlannerError as exc:
            raise ObstacleSpecError(f"obstacles[{i}]", entry, str(exc)) from None
        except (TypeError, ValueError, KeyError) as exc:
            raise ObstacleSpecError(f"obstacles[{i}]", entry, f"{type(exc).__name__}: {exc}") from None
        if obstacle.name in names:
            raise ObstacleSpecError(f"obstacles[{i}]", entry, f"duplicate obstacle name {obstacle.name!r}")
        names.add(obstacle.name)
        out.append(obstacle)
    return tuple(out)


def settings_from_values(values: Mapping[str, Any]) -> NodeSettings:
    """Build validated :class:`NodeSettings` from parameter values.

    Parameters
    ----------
    values : mapping
        ``{parameter name: value}``; missing names take their defaults, unknown names
        are ignored (other parts of a node may own them).

    Returns
    -------
    NodeSettings

    Raises
    ------
    InvalidInputError
        (or :class:`ObstacleSpecError`) naming the parameter and the value.
    """
    merged = {s.name: s.default for s in PARAMETERS}
    merged.update({k: v for k, v in values.items() if k in _SPECS})
    for name, value in merged.items():
        _check_type(_SPECS[name], value)
    planner = PlannerConfig.from_dict({name: _plain(merged[name]) for name in PLANNER_FIELDS})
    rate = float(merged["sample_rate"])
    if not math.isfinite(rate) or not 1.0 <= rate <= 1000.0:
        raise InvalidInputError("sample_rate", merged["sample_rate"], "must be in [1, 1000] Hz")
    timeout = float(merged["joint_state_timeout"])
    if not math.isfinite(timeout) or timeout < 0:
        raise InvalidInputError("joint_state_timeout", merged["joint_state_timeout"], "must be finite and >= 0 s")
    for name in ("base_frame", "tool_frame"):
        if not merged[name].strip():
            raise InvalidInputError(name, merged[name], "must be a non-empty frame name")
    joint_names = tuple(str(n) for n in merged["joint_names"] if str(n).strip())
    if len(set(joint_names)) != len(joint_names):
        raise InvalidInputError("joint_names", list(joint_names), "lists a joint twice")
    topic = merged["trajectory_topic"].strip()
    if not topic:
        raise InvalidInputError("trajectory_topic", merged["trajectory_topic"], "must be a topic name")
    specs = tuple(str(s) for s in merged["obstacles"])
    obstacles = parse_obstacles(specs)
    points = planner.duration * rate + 1
    if points > MAX_TRAJECTORY_POINTS:
        raise InvalidInputError(
            "duration",
            merged["duration"],
            f"at sample_rate={rate:g} Hz gives {points:.0f} trajectory points, more than {MAX_TRAJECTORY_POINTS}",
        )
    log_dir = merged["log_directory"].strip()
    capsules = str(merged["link_capsules"])
    parse_link_capsules(capsules)
    return NodeSettings(
        planner=planner,
        obstacles=obstacles,
        obstacle_specs=tuple(s for s in specs if s.strip()),
        robot_description=merged["robot_description"],
        robot_urdf=merged["robot_urdf"].strip(),
        robot_description_topic=merged["robot_description_topic"].strip(),
        base_frame=merged["base_frame"].strip(),
        tool_frame=merged["tool_frame"].strip(),
        joint_names=joint_names,
        sample_rate=rate,
        log_directory=os.path.expanduser(log_dir) if log_dir else "",
        joint_state_timeout=timeout,
        trajectory_topic=topic,
        replan_during_execution=bool(merged["replan_during_execution"]),
        link_capsules=capsules,
        replan_max_state_age=float(merged["replan_max_state_age"]),
        future_stamp_tolerance=float(merged["future_stamp_tolerance"]),
        joint_limits=str(merged["joint_limits"]).strip(),
        frames=frame_settings_from_values(merged),
        values={k: _plain(v) for k, v in merged.items()},
    )


def parse_link_capsules(text: str) -> Dict[str, Dict[str, Any]]:
    """Parse the ``link_capsules`` parameter: a YAML mapping ``link -> mapping`` ("" = none).

    Only the syntax is checked here; link names and values are checked against the robot
    model by :func:`~manip_planner.collision.capsules.derive_link_capsules`.

    Raises
    ------
    InvalidInputError
        Naming ``link_capsules`` when the text is not such a mapping.
    """
    if not str(text).strip():
        return {}
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise InvalidInputError("link_capsules", text, f"is not valid YAML: {exc}") from None
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise InvalidInputError("link_capsules", text, "must be a mapping link -> {radius, p0, p1} or {disabled: true}")
    return {str(k): dict(v) for k, v in data.items()}


def capsules_from_settings(robot, settings: NodeSettings):
    """The arm's collision capsules: derived from the URDF with ``link_capsules`` applied.

    Raises
    ------
    UnknownFrameError, InvalidInputError
        When an override names an unknown link or holds an invalid value.
    """
    from manip_planner.collision.capsules import derive_link_capsules

    try:
        return derive_link_capsules(robot, overrides=settings.capsule_overrides or None)
    except InvalidInputError as exc:  # named after the parameter the value came from
        field = str(exc.field)
        if not field.startswith("link_capsules"):
            field = "link_capsules" + (field[len("overrides") :] if field.startswith("overrides") else f".{field}")
        raise type(exc)(field, exc.value, exc.reason) from None


def robot_from_settings(settings: NodeSettings):
    """The :class:`~manip_planner.kinematics.robot_model.RobotModel` the settings describe.

    ``robot_description`` (XML) wins over ``robot_urdf`` (path); with both empty the
    example-robot-data UR10 is loaded. The ``joint_limits`` file (or the default shipped
    for the robot) is merged over the URDF's limits.

    Raises
    ------
    RobotModelError, UnknownFrameError, UnknownJointError, InvalidInputError
        Naming the parameter (``robot_urdf``, ``base_frame``, ...) and the value; a bad
        joint-limits file names the joint and key (``joint_limits.<joint>.<key>``).
    """
    from manip_planner.kinematics.robot_model import RobotModel

    kwargs = dict(
        base_frame=settings.base_frame, tool_frame=settings.tool_frame, joint_names=list(settings.joint_names) or None
    )
    if settings.robot_description.strip():
        robot = RobotModel.from_urdf_string(settings.robot_description, **kwargs)
    elif settings.robot_urdf:
        robot = RobotModel.from_urdf_file(os.path.expanduser(settings.robot_urdf), **kwargs)
    else:
        robot = RobotModel.ur10(**kwargs)
    from manip_planner.io.joint_limits_file import load_joint_limits

    path = os.path.expanduser(settings.joint_limits) if settings.joint_limits else ""
    return load_joint_limits(path, robot)


# ---------------------------------------------------------------------- rclpy glue
def declare_planner_parameters(node) -> NodeSettings:
    """Declare every parameter of :data:`PARAMETERS` on ``node`` and read them.

    Parameter overrides (``--ros-args --params-file config/planner.yaml``, ``-p``)
    apply. Array parameters without a value are set to a typed empty array.

    Returns
    -------
    NodeSettings

    Raises
    ------
    InvalidInputError
        When the start-up values are invalid (names the parameter and value).
    """
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    from rclpy.parameter import Parameter

    for spec in PARAMETERS:
        is_array = spec.type in (_T.PARAMETER_STRING_ARRAY, _T.PARAMETER_DOUBLE_ARRAY)
        default = Parameter.Type(spec.type) if is_array else spec.default
        try:
            declared = node.declare_parameter(spec.name, default, spec.descriptor())
        except InvalidParameterTypeException as exc:
            raise InvalidInputError(
                spec.name,
                _override_value(node, spec.name),
                f"wrong type: {exc}; expected {Parameter.Type(spec.type).name}",
            ) from None
        except InvalidParameterValueException as exc:
            raise InvalidInputError(spec.name, _override_value(node, spec.name), str(exc)) from None
        if is_array and declared.type_ == Parameter.Type.NOT_SET:
            node.set_parameters([Parameter(spec.name, Parameter.Type(spec.type), list(spec.default))])
    return settings_from_values(parameter_values(node))


def parameter_values(node, overrides: Sequence = ()) -> Dict[str, Any]:
    """Current values of the declared planner parameters, with ``overrides`` applied.

    Parameters
    ----------
    node : rclpy.node.Node
    overrides : sequence of rclpy.parameter.Parameter
        Pending changes (as passed to an on-set callback).
    """
    values = {}
    for spec in PARAMETERS:
        if node.has_parameter(spec.name):
            try:
                values[spec.name] = node.get_parameter(spec.name).value
            except Exception:  # uninitialized: keep the default
                pass
    for param in overrides:
        if param.name in _SPECS:
            values[param.name] = param.value
    return values


def validate_changes(
    current: Mapping[str, Any], changes: Sequence, check_robot: Optional[Callable[[NodeSettings], None]] = None
) -> Tuple[SetParametersResult, Optional[NodeSettings]]:
    """Validate a ``set_parameters`` request against the current values.

    Parameters
    ----------
    current : mapping
        Current parameter values (:func:`parameter_values`).
    changes : sequence of rclpy.parameter.Parameter
        The requested changes.
    check_robot : callable, optional
        Called with the candidate settings when a robot parameter changes; raises a
        :class:`ManipPlannerError` to reject (e.g. :func:`robot_from_settings`).

    Returns
    -------
    result : SetParametersResult
        ``successful=False`` with a reason naming the parameter and value on rejection.
    settings : NodeSettings or None
        The candidate settings when accepted.
    """
    merged = dict(current)
    for param in changes:
        if param.name in _SPECS:
            merged[param.name] = param.value
    try:
        settings = settings_from_values(merged)
        if check_robot is not None and any(p.name in ROBOT_PARAMETERS for p in changes):
            check_robot(settings)
    except ManipPlannerError as exc:
        return SetParametersResult(successful=False, reason=f"rejected: {exc}"), None
    return SetParametersResult(successful=True, reason=""), settings


def load_parameter_file(path: str, node_name: str = "planner_node") -> Dict[str, Any]:
    """Read ``node_name``'s ``ros__parameters`` from a ROS 2 parameter YAML file.

    Accepts ``/**`` and ``/<node_name>`` sections too. Used by the offline replay.

    Raises
    ------
    InvalidInputError
        When the file cannot be read or has no such section.
    """
    try:
        with open(path, encoding="utf-8") as fh:
            doc = yaml.safe_load(fh) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise InvalidInputError("config", path, f"cannot be read as YAML: {_first_line(exc)}") from None
    if not isinstance(doc, dict):
        raise InvalidInputError("config", path, "must be a mapping of node names")
    for key in (node_name, "/" + node_name, "/**", "**"):
        section = doc.get(key)
        if isinstance(section, dict) and isinstance(section.get("ros__parameters"), dict):
            return dict(section["ros__parameters"])
    raise InvalidInputError("config", path, f"has no '{node_name}: ros__parameters:' section")


# ---------------------------------------------------------------------- helpers
_PY_TYPES = {
    _T.PARAMETER_BOOL: (bool,),
    _T.PARAMETER_INTEGER: (int,),
    _T.PARAMETER_DOUBLE: (float, int),
    _T.PARAMETER_STRING: (str,),
}


def _check_type(spec: ParamSpec, value) -> None:
    if spec.type in _PY_TYPES:
        ok = isinstance(value, _PY_TYPES[spec.type])
        if spec.type in (_T.PARAMETER_INTEGER, _T.PARAMETER_DOUBLE) and isinstance(value, bool):
            ok = False
    elif spec.type == _T.PARAMETER_STRING_ARRAY:
        ok = isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value)
    else:  # double array
        ok = isinstance(value, (list, tuple)) or hasattr(value, "tolist")
        if ok:
            seq = value.tolist() if hasattr(value, "tolist") else value
            ok = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in seq)
    if not ok:
        kind = {
            _T.PARAMETER_BOOL: "a bool",
            _T.PARAMETER_INTEGER: "an integer",
            _T.PARAMETER_DOUBLE: "a number",
            _T.PARAMETER_STRING: "a string",
            _T.PARAMETER_STRING_ARRAY: "a list of strings",
            _T.PARAMETER_DOUBLE_ARRAY: "a list of numbers",
        }[spec.type]
        raise InvalidInputError(spec.name, value, f"must be {kind}")
    if spec.range is not None and spec.type in (_T.PARAMETER_INTEGER, _T.PARAMETER_DOUBLE):
        low, high = spec.range
        v = float(value)
        if not (math.isfinite(v) and low <= v <= high):
            raise InvalidInputError(spec.name, value, f"must be in [{low}, {high}]")


def _plain(value):
    """Parameter value as plain Python (arrays as lists)."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, tuple):
        return list(value)
    return value


def _override_value(node, name: str):
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    param = overrides.get(name)
    return getattr(param, "value", None)


def _first_line(exc: Exception) -> str:
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
