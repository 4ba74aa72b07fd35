"""The one settings loader of the planner: node, replay and CLI build their settings here.

:func:`settings_from_values` turns a ``{parameter name: value}`` mapping into the frozen,
validated :class:`NodeSettings` (with its :class:`~manip_planner.config.PlannerConfig`),
or raises a typed error naming the parameter and the value. Every way in goes through it:

* the node: its ROS parameters (:mod:`manip_planner.msg_adapters.params` declares them and
  passes their values, at configure and on every set);
* replay and scripts: :func:`load_settings` (recorded values, ``planner_node:
  ros__parameters:`` YAML files, overrides), e.g. ``load_settings(files=["config/planner.yaml"])``.

The parameters (names, defaults, types, ranges, descriptions) are the table of
:mod:`manip_planner.io.parameters`. :func:`robot_from_settings` and
:func:`capsules_from_settings` build the robot model and its collision capsules.
No ROS imports.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple

from manip_planner.config import PlannerConfig
from manip_planner.exceptions import InvalidInputError, ManipPlannerError, ObstacleSpecError
from manip_planner.io.execution_settings import ExecutionSettings, execution_settings_from_values
from manip_planner.io.frame_settings import FrameSettings, frame_settings_from_values
from manip_planner.io.param_spec import ParamSpec, ParamType
from manip_planner.io.parameters import MAX_TRAJECTORY_POINTS, PARAMETERS, PLANNER_FIELDS
from manip_planner.io.parameters import SPECS as _SPECS

__all__ = [
    "NodeSettings",
    "settings_from_values",
    "load_settings",
    "load_parameter_file",
    "robot_from_settings",
    "capsules_from_settings",
    "parse_link_capsules",
    "parse_obstacles",
]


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
    execution : ExecutionSettings
        How trajectories reach the controller and how their execution is monitored
        (:mod:`manip_planner.io.execution_settings`).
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
    execution: ExecutionSettings = ExecutionSettings()
    values: Dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    @property
    def allowed_planning_time(self) -> float:
        """Deadline of a plan, s (``PlannerConfig.allowed_planning_time``)."""
        return float(self.planner.allowed_planning_time)

    @property
    def request_limits(self):
        """The bounds a service request is checked against (:class:`~msg_adapters.plan_service.RequestLimits`)."""
        from manip_planner.msg_adapters.plan_service import RequestLimits  # the ROS side's request bounds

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
    if not entries:
        return ()
    import yaml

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
        execution=execution_settings_from_values(merged),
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
    import yaml

    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise InvalidInputError("link_capsules", text, f"is not valid YAML: {exc}") from None
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise InvalidInputError("link_capsules", text, "must be a mapping link -> {radius, p0, p1} or {disabled: true}")
    return {str(k): dict(v) for k, v in data.items()}


def capsules_from_settings(robot, settings: NodeSettings):
    """The arm's collision capsules: derived from the URDF with ``link_capsules`` applied.

    Arms without a shipped capsule table get capsules fitted to their collision meshes
    (:func:`~manip_planner.io.mesh_capsules.default_fitted_capsules`, cached per robot); when
    the meshes cannot be loaded the heuristic capsules stay, with a logged warning.

    Raises
    ------
    UnknownFrameError, InvalidInputError
        When an override names an unknown link or holds an invalid value.
    """
    from manip_planner.collision.capsules import derive_link_capsules
    from manip_planner.io.mesh_capsules import default_fitted_capsules

    fitted, warning = default_fitted_capsules(robot)  # arms without a shipped table (io/mesh_capsules.py)
    if warning is not None:
        import logging

        logging.getLogger(__name__).warning("%s", warning)
    try:
        return derive_link_capsules(robot, overrides=settings.capsule_overrides or None, fitted=fitted)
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


def load_parameter_file(path: str, node_name: str = "planner_node") -> Dict[str, Any]:
    """Read ``node_name``'s ``ros__parameters`` from a ROS 2 parameter YAML file.

    Accepts ``/**`` and ``/<node_name>`` sections too. Used by the offline replay.

    Raises
    ------
    InvalidInputError
        When the file cannot be read or has no such section.
    """
    import yaml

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
    ParamType.PARAMETER_BOOL: (bool,),
    ParamType.PARAMETER_INTEGER: (int,),
    ParamType.PARAMETER_DOUBLE: (float, int),
    ParamType.PARAMETER_STRING: (str,),
}


def _check_type(spec: ParamSpec, value) -> None:
    if spec.type in _PY_TYPES:
        ok = isinstance(value, _PY_TYPES[spec.type])
        if spec.type in (ParamType.PARAMETER_INTEGER, ParamType.PARAMETER_DOUBLE) and isinstance(value, bool):
            ok = False
    elif spec.type == ParamType.PARAMETER_STRING_ARRAY:
        ok = isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value)
    else:  # double array
        ok = isinstance(value, (list, tuple)) or hasattr(value, "tolist")
        if ok:
            seq = value.tolist() if hasattr(value, "tolist") else value
            ok = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in seq)
    if not ok:
        kind = {
            ParamType.PARAMETER_BOOL: "a bool",
            ParamType.PARAMETER_INTEGER: "an integer",
            ParamType.PARAMETER_DOUBLE: "a number",
            ParamType.PARAMETER_STRING: "a string",
            ParamType.PARAMETER_STRING_ARRAY: "a list of strings",
            ParamType.PARAMETER_DOUBLE_ARRAY: "a list of numbers",
        }[spec.type]
        raise InvalidInputError(spec.name, value, f"must be {kind}")
    if spec.range is not None and spec.type in (ParamType.PARAMETER_INTEGER, ParamType.PARAMETER_DOUBLE):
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


def _first_line(exc: Exception) -> str:
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__


def load_settings(
    values: Optional[Mapping[str, Any]] = None,
    files: Sequence[str] = (),
    overrides: Optional[Mapping[str, Any]] = None,
    node_name: str = "planner_node",
) -> NodeSettings:
    """Settings from values, then parameter files, then overrides (later wins), validated once.

    Parameters
    ----------
    values : mapping, optional
        ``{parameter name: value}`` to start from (e.g. the settings recorded in a run log).
    files : sequence of str
        ROS 2 parameter YAML files (``<node_name>: ros__parameters:`` sections), as
        ``--ros-args --params-file`` would apply them.
    overrides : mapping, optional
        ``{parameter name: value}`` applied last (``-p name:=value``).
    node_name : str

    Returns
    -------
    NodeSettings

    Raises
    ------
    InvalidInputError
        A file that cannot be read, or a parameter value that is invalid (named).
    """
    merged: Dict[str, Any] = dict(values or {})
    for path in files:
        merged.update(load_parameter_file(path, node_name))
    merged.update(overrides or {})
    return settings_from_values(merged)
