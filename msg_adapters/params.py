"""ROS parameters of the planner node: descriptors, declaration, validation on set (the ROS side).

Every planner setting is a ROS parameter with a :class:`ParameterDescriptor`
(description, range; :func:`descriptor_of`). :func:`declare_planner_parameters` declares
them on a node. The settings themselves are built by the one loader
:func:`manip_planner.io.settings.settings_from_values` (re-exported here with
:class:`NodeSettings`, the table :data:`PARAMETERS` and the robot builders), the same for
the node, replay and the CLI. The node validates every ``set_parameters`` request with
:func:`validate_changes` in its ``add_on_set_parameters_callback`` and applies the new
settings to the next plan.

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
robot, e.g. ``config/joint_limits_ur10.yaml``), ``autostart`` (read-only; false = the
lifecycle node starts unconfigured).
"""

from __future__ import annotations

from typing import Any, Callable, Dict, Mapping, Optional, Sequence, Tuple

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult

from manip_planner.exceptions import InvalidInputError, ManipPlannerError
from manip_planner.io.param_spec import ParamSpec, ParamType
from manip_planner.io.parameters import (
    DEFAULT_LOG_DIRECTORY,
    MAX_TRAJECTORY_POINTS,
    PARAMETERS,
    PLANNER_FIELDS,
    PLANNER_PARAMETERS,
    ROBOT_PARAMETERS,
    UNDESCRIBED_FIELDS,
    default_log_directory,
)
from manip_planner.io.parameters import SPECS as _SPECS
from manip_planner.io.settings import (
    NodeSettings,
    capsules_from_settings,
    load_parameter_file,
    load_settings,
    parse_link_capsules,
    parse_obstacles,
    robot_from_settings,
    settings_from_values,
)

__all__ = [
    "ParamSpec",
    "PARAMETERS",
    "PLANNER_FIELDS",
    "UNDESCRIBED_FIELDS",
    "ROBOT_PARAMETERS",
    "PLANNER_PARAMETERS",
    "NodeSettings",
    "descriptor_of",
    "declare_planner_parameters",
    "parameter_values",
    "settings_from_values",
    "load_settings",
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


def descriptor_of(spec: ParamSpec) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` declared for ``spec``."""
    d = ParameterDescriptor(name=spec.name, type=int(spec.type), description=spec.description, read_only=spec.read_only)
    if spec.range is not None:
        low, high = spec.range
        if spec.type == ParamType.PARAMETER_INTEGER:
            d.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=0)]
        elif spec.type == ParamType.PARAMETER_DOUBLE:
            d.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
        d.additional_constraints = f"in [{low}, {high}]"
    if spec.choices is not None:
        d.additional_constraints = "one of: " + ", ".join(spec.choices)
    return d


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
        is_array = spec.type in (ParamType.PARAMETER_STRING_ARRAY, ParamType.PARAMETER_DOUBLE_ARRAY)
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


def _override_value(node, name: str):
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    param = overrides.get(name)
    return getattr(param, "value", None)
