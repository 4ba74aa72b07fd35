"""Replay a recorded bag through the planner offline and report regressions.

``ros2 run manip_planner replay BAG [options]`` (or the ``replay`` console script)

The joint states and goals of a rosbag2 bag (a planner_node run log, or any bag with
sensor_msgs/JointState and geometry_msgs/PointStamped or PoseStamped topics) are fed
through :class:`~manip_planner.planner.Planner` without ROS communication: every goal is
planned from the latest joint state logged before it. When the bag holds a
trajectory_msgs/JointTrajectory after the goal (and before the next goal), the new
plan is compared with it:

* **max joint deviation**: the largest |q_new(t) - q_rec(t)| over the recorded points
  and joints, rad (when the durations differ, both are compared at equal fractions of
  their duration);
* **manipulability change**: the relative drop of the time-mean manipulability,
  ``(mean_rec - mean_new) / mean_rec``, both computed by the same model at the
  recorded times (positive = the new plan is worse).

A planner_node log also records the node's settings (``/planner_node/settings``)
and a diagnostics record per plan; replay then uses the recorded settings (``--config``
overrides them), the recorded per-plan options (singularity avoidance on or off,
duration), and repeats the node's iSAM2 replans on the plan they updated (see
:class:`_Replayer`). Without them, the defaults of ``config/planner.yaml`` apply.

A planner_node run log records the controller command topic as
``/manip_planner/log/<trajectory topic>`` (so that ``ros2 bag play`` cannot drive an arm,
:mod:`manip_planner.ros.run_log`); replay reads that name and the plain one of older logs
and other recorders. Goals with no recorded trajectory are planned all the same and the
new plan's figures are printed (status, mean and final manipulability, goal error).

Bags of other recorders
-----------------------
* Storage: MCAP as ``ros2 bag record`` writes it (any chunk compression, unchunked, a
  split bag's files merged by log time, without summary after a crash: read up to the
  last complete record, with a warning) and sqlite3 ``.db3`` bags when the ``rosbags``
  package is installed. The path is the bag folder, its ``metadata.yaml`` or one file.
* Topics: ``--joint-states-topic``, ``--goal-topic`` (PointStamped), ``--goal-pose-topic``
  (PoseStamped; orientation constrained unless ``goal_pose_orientation`` is false, as in
  the node) and ``--trajectory-topic`` name them; ``--remap BAG_TOPIC:=TOPIC`` (as
  ``ros2 bag play --remap``) renames bag topics to those names, and the node's own ROS
  arguments work too: ``--ros-args -r joint_states:=/robot/joint_states -r __ns:=/arm``.
  Other topics and types (images, tf, types not installed here) are not read.
* Goals are placed in the base frame as the node places them: the base frame, any URDF
  link (a moving link at the logged joint state) or ``world_frame``; tf frames cannot be
  resolved offline (``rejected: unknown_frame``). Joint states are matched by name
  (other order and extra joints are fine; a missing arm joint rejects the goal).
* Times: the log (receive) times order the messages and give the state's age; header
  stamps may be zero.

Exit status:

* 0 (``RESULT: PASS``): at least one goal was planned, every comparison is within the
  thresholds and no plan fails that succeeded in the recording;
* 1 (``RESULT: FAIL``): a threshold is exceeded or a plan that succeeded in the
  recording fails (or is rejected) now;
* 2: the bag cannot be used: unreadable or corrupt (``[bag_unreadable]``, also a message
  that does not deserialize as its type), a storage not read here (``[unsupported_storage]``:
  sqlite3 without ``rosbags``, file-compressed ``.mcap.zstd``, ROS 1; the message says how to
  convert), no goal topic, the joint-states topic missing or of another type, a ``--remap``
  naming a topic the bag lacks; or an invalid option;
* 3 (``RESULT: NOTHING PLANNED``): no goal could be planned and nothing was compared
  (every goal rejected, e.g. ``no_joint_state``, ``unknown_frame``, or every plan failed).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass, field
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np
import yaml

from manip_planner.exceptions import InvalidInputError, ManipPlannerError, NoJointStateError
from manip_planner.execution import ExecutionTimeline, LocalBackend, ReplanPolicy, check_state_age, state_age
from manip_planner.io.frame_settings import goal_frames
from manip_planner.io.mesh_capsules import default_fitted_capsules
from manip_planner.io.parameters import PARAMETERS
from manip_planner.io.settings import capsules_from_settings, load_settings, robot_from_settings
from manip_planner.msg_adapters.diagnostics import diagnostics_to_dicts
from manip_planner.msg_adapters.joint_state import joint_state_to_arrays
from manip_planner.msg_adapters.plan_service import check_start_state, error_code_for, limit_violation
from manip_planner.msg_adapters.pose_goal import point_stamped_to_pose_goal, pose_stamped_to_goal
from manip_planner.msg_adapters.trajectory import joint_trajectory_to_arrays
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.ros.run_log import LOG_PREFIX
from manip_planner.ros.sent_trajectory import checked_trajectory_message

__all__ = ["Episode", "ReplayReport", "replay_bag", "main", "EXIT_PASS", "EXIT_FAIL", "EXIT_UNUSABLE", "EXIT_NOTHING"]

#: Exit statuses of :func:`main` (see the module docstring).
EXIT_PASS, EXIT_FAIL, EXIT_UNUSABLE, EXIT_NOTHING = 0, 1, 2, 3

DEFAULT_JOINT_STATES_TOPIC = "/joint_states"
DEFAULT_GOAL_TOPIC = "/goal_point"
DEFAULT_GOAL_POSE_TOPIC = "/goal_pose"
DEFAULT_TRAJECTORY_TOPIC = "/joint_trajectory_controller/joint_trajectory"
#: Where planner_node logs the inputs and results of its ~/plan service (un-namespaced node; a
#: bag of a node under a namespace or another name holds ``<node>/plan/{start,goal,trajectory}``,
#: found by :func:`_service_topics`).
SERVICE_START_TOPIC = "/planner_node/plan/start"
SERVICE_GOAL_TOPIC = "/planner_node/plan/goal"
SERVICE_TRAJECTORY_TOPIC = "/planner_node/plan/trajectory"
#: Default threshold of the max joint deviation, rad.
DEFAULT_MAX_JOINT_DEVIATION = 0.01
#: Default threshold of the relative drop of the time-mean manipulability.
DEFAULT_MAX_MANIPULABILITY_DROP = 0.05

_JOINT_STATE = "sensor_msgs/msg/JointState"
_POINT_STAMPED = "geometry_msgs/msg/PointStamped"
_POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"


@dataclass
class Episode:
    """One replayed goal.

    Attributes
    ----------
    index : int
        1-based number of the goal in the bag.
    time_s : float
        Log time of the goal, s after the bag's first message.
    goal : list of float
        Shape (3,), m.
    source : str
        ``topic`` (a goal topic) or ``service`` (the node's ~/plan service).
    recorded_method, recorded_status : str
        From the node's diagnostics record ("" when absent).
    status : str
        The new plan's ``<method>/<status>``, or ``rejected: <error_code>``.
    message : str
    compared : bool
        True when a recorded trajectory was compared.
    max_joint_deviation : float or None
        rad.
    recorded_mean_manipulability, new_mean_manipulability : float or None
        Time-means at the recorded times (when compared); without a recording,
        ``new_mean_manipulability`` is the new plan's own time-mean.
    manipulability_drop : float or None
        Relative drop (positive = worse).
    planned : bool
        True when a new plan was computed and succeeded.
    new_final_manipulability : float or None
        The new plan's manipulability at its end.
    new_goal_error_m : float or None
        The new plan's goal position error, m.
    new_duration_s : float or None
        The new plan's duration, s.
    exceeded : list of str
        Which checks failed: ``joint_deviation``, ``manipulability``, ``plan_failed``.
    """

    index: int
    time_s: float
    goal: List[float]
    source: str = "topic"
    recorded_method: str = ""
    recorded_status: str = ""
    status: str = ""
    message: str = ""
    compared: bool = False
    max_joint_deviation: Optional[float] = None
    recorded_mean_manipulability: Optional[float] = None
    new_mean_manipulability: Optional[float] = None
    manipulability_drop: Optional[float] = None
    exceeded: List[str] = field(default_factory=list)
    planned: bool = False
    new_final_manipulability: Optional[float] = None
    new_goal_error_m: Optional[float] = None
    new_duration_s: Optional[float] = None


@dataclass
class ReplayReport:
    """The result of a replay.

    Attributes
    ----------
    bag : str
    settings_source : str
        Where the planner settings came from.
    episodes : list of Episode
    max_joint_deviation_threshold, max_manipulability_drop_threshold : float
    """

    bag: str
    settings_source: str
    episodes: List[Episode]
    max_joint_deviation_threshold: float
    max_manipulability_drop_threshold: float

    @property
    def compared(self) -> int:
        """Episodes with a recorded trajectory."""
        return sum(e.compared for e in self.episodes)

    @property
    def failed(self) -> List[Episode]:
        """Episodes that exceeded a threshold."""
        return [e for e in self.episodes if e.exceeded]

    @property
    def planned(self) -> int:
        """Episodes whose new plan succeeded."""
        return sum(e.planned for e in self.episodes)

    @property
    def ok(self) -> bool:
        """True when no episode exceeded a threshold and something was planned or compared."""
        return not self.failed and not self.nothing_planned

    @property
    def nothing_planned(self) -> bool:
        """True when no goal could be planned and nothing was compared."""
        return self.planned == 0 and self.compared == 0

    @property
    def exit_status(self) -> int:
        """:data:`EXIT_PASS`, :data:`EXIT_FAIL` or :data:`EXIT_NOTHING`."""
        if self.failed:
            return EXIT_FAIL
        return EXIT_NOTHING if self.nothing_planned else EXIT_PASS

    def to_dict(self) -> Dict[str, Any]:
        """Plain-data form (for ``--json``)."""
        return {
            "bag": self.bag,
            "settings_source": self.settings_source,
            "ok": self.ok,
            "exit_status": self.exit_status,
            "planned": self.planned,
            "compared": self.compared,
            "max_joint_deviation_threshold": self.max_joint_deviation_threshold,
            "max_manipulability_drop_threshold": self.max_manipulability_drop_threshold,
            "episodes": [asdict(e) for e in self.episodes],
        }

    def format(self) -> str:
        """The printed regression report."""
        lines = [
            f"replay of {self.bag}",
            f"settings: {self.settings_source}",
            f"{'#':>3} {'t [s]':>7} {'source':<8} {'recorded':<22} {'new':<26} {'max dev [rad]':>13} "
            f"{'mean lam rec':>12} {'mean lam new':>12} {'drop':>7}  verdict",
        ]
        for e in self.episodes:
            recorded = "/".join(v for v in (e.recorded_method, e.recorded_status) if v) or "-"
            dev = f"{e.max_joint_deviation:.2e}" if e.max_joint_deviation is not None else "-"
            rec = f"{e.recorded_mean_manipulability:.4f}" if e.recorded_mean_manipulability is not None else "-"
            new = f"{e.new_mean_manipulability:.4f}" if e.new_mean_manipulability is not None else "-"
            drop = f"{100 * e.manipulability_drop:+.1f}%" if e.manipulability_drop is not None else "-"
            if e.exceeded:
                verdict = "EXCEEDED " + ",".join(e.exceeded)
            elif e.compared:
                verdict = "ok"
            elif e.planned:
                verdict = (
                    f"no recording; new: final lam {e.new_final_manipulability:.4f}, goal error "
                    f"{e.new_goal_error_m:.1e} m, T {e.new_duration_s:.2f} s"
                )
            else:
                verdict = "not planned"
            lines.append(
                f"{e.index:>3} {e.time_s:>7.2f} {e.source:<8} {recorded[:22]:<22} {e.status[:26]:<26} "
                f"{dev:>13} {rec:>12} {new:>12} {drop:>7}  {verdict}"
            )
        devs = [e.max_joint_deviation for e in self.episodes if e.max_joint_deviation is not None]
        drops = [e.manipulability_drop for e in self.episodes if e.manipulability_drop is not None]
        lines.append(
            f"summary: {len(self.episodes)} goals, {self.planned} planned, {self.compared} compared, "
            f"{len(self.failed)} exceeded; "
            f"max joint deviation {max(devs) if devs else float('nan'):.2e} rad "
            f"(threshold {self.max_joint_deviation_threshold}), largest manipulability drop "
            f"{100 * max(drops) if drops else float('nan'):+.2f}% "
            f"(threshold {100 * self.max_manipulability_drop_threshold:.1f}%)"
        )
        status = self.exit_status
        if status == EXIT_NOTHING:
            lines.append(
                "RESULT: NOTHING PLANNED (no goal could be planned and no recorded trajectory was compared; "
                "see the status column)"
            )
        else:
            lines.append("RESULT: " + ("PASS" if status == EXIT_PASS else "FAIL"))
        return "\n".join(lines)


def _diagnostics_topics(available) -> List[str]:
    """``/diagnostics`` and namespaced ``/<ns>/diagnostics`` DiagnosticArray topics."""
    return sorted(
        t
        for t, (type_name, _) in available.items()
        if type_name == "diagnostic_msgs/msg/DiagnosticArray" and (t == "/diagnostics" or t.endswith("/diagnostics"))
    )


def _service_topics(available, goal_topic: str):
    """``(start, goal, trajectory)`` topics of a planner_node's logged service plans, or None.

    ``/planner_node/plan/...`` when present, else the ``<node>/plan/goal`` PointStamped topic
    (a node under a namespace or renamed); with several, the one in the goal topic's
    namespace, else the first by name.
    """
    if SERVICE_GOAL_TOPIC in available:
        return SERVICE_START_TOPIC, SERVICE_GOAL_TOPIC, SERVICE_TRAJECTORY_TOPIC
    goals = sorted(t for t, (ty, _) in available.items() if ty == _POINT_STAMPED and t.endswith("/plan/goal"))
    if not goals:
        return None
    namespace = goal_topic.rsplit("/", 1)[0] + "/"
    chosen = next((g for g in goals if g.startswith(namespace) and namespace != "/"), goals[0])
    base = chosen[: -len("/goal")]
    return base + "/start", chosen, base + "/trajectory"


def parse_remap(rule: str) -> Tuple[str, str]:
    """``(bag topic, topic replay reads it as)`` of a ``FROM:=TO`` rule (``ros2 bag play --remap`` style).

    Raises
    ------
    InvalidInputError
        ``remap`` when the rule has no ``:=`` or an empty side.
    """
    old, sep, new = str(rule).partition(":=")
    old, new = old.strip(), new.strip()
    if not sep or not old or not new:
        raise InvalidInputError("remap", rule, "expected FROM:=TO, e.g. --remap /robot/joint_states:=/joint_states")
    return ("/" + old.lstrip("/"), "/" + new.lstrip("/"))


def _normal_type(type_name: str) -> str:
    """``pkg/msg/Type`` of a schema name, also of ``pkg/Type`` (ROS 1 style, some converters)."""
    parts = str(type_name).split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 and all(parts) else str(type_name)


def _remapped_topics(bag: str, available, remap: Mapping[str, str]):
    """``{name replay uses: (type, count)}`` and ``{name replay uses: bag topic}`` after ``remap``."""
    from manip_planner.ros.bag.errors import BagLogError

    renamed: Dict[str, Any] = {}
    origin: Dict[str, str] = {}
    for topic, info in available.items():
        name = remap.get(topic, topic)
        if name in origin:
            raise BagLogError(
                bag,
                f"--remap maps bag topics {origin[name]!r} and {topic!r} both onto {name!r}",
                code="bag_unusable",
            )
        type_name, count = info
        renamed[name], origin[name] = (_normal_type(type_name), count), topic
    missing = sorted(set(remap) - set(available))
    if missing:
        raise BagLogError(
            bag,
            f"--remap names bag topics {missing} that the bag does not hold; topics: {sorted(available)}",
            code="bag_unusable",
        )
    return renamed, origin


def _read(path: str, topics: Sequence[str], goal_topic: str, remap: Mapping[str, str]):
    from manip_planner.ros.bag.reader import bag_topics, read_bag

    available, origin = _remapped_topics(path, bag_topics(path), remap)
    service = _service_topics(available, goal_topic) or ()
    wanted = [t for t in list(topics) + list(service) if t in available]
    extra = _diagnostics_topics(available) + [
        t for t, (type_name, _) in available.items() if type_name == "std_msgs/msg/String" and t.endswith("/settings")
    ]
    names = {origin[t]: t for t in set(wanted + extra)}
    messages = [(names[topic], msg, stamp) for topic, msg, stamp in read_bag(path, topics=sorted(names))]
    return available, messages


def _recorded_settings(messages) -> Optional[Dict[str, Any]]:
    known = {s.name for s in PARAMETERS}
    for topic, msg, _ in messages:
        if topic.endswith("/settings") and hasattr(msg, "data"):
            try:
                values = yaml.safe_load(msg.data)
            except yaml.YAMLError:
                continue
            if isinstance(values, dict) and known & set(values):
                return values  # the settings the run started with
    return None


def _mean(values: np.ndarray, times: np.ndarray) -> float:
    if values.size == 1 or times[-1] <= times[0]:
        return float(values[0])
    return float(np.trapezoid(values, times) / (times[-1] - times[0]))


def replay_bag(
    bag: str,
    joint_states_topic: str = DEFAULT_JOINT_STATES_TOPIC,
    goal_topic: str = DEFAULT_GOAL_TOPIC,
    trajectory_topic: str = DEFAULT_TRAJECTORY_TOPIC,
    max_joint_deviation: float = DEFAULT_MAX_JOINT_DEVIATION,
    max_manipulability_drop: float = DEFAULT_MAX_MANIPULABILITY_DROP,
    config: Optional[str] = None,
    include_service: bool = True,
    goal_pose_topic: str = DEFAULT_GOAL_POSE_TOPIC,
    remap: Optional[Mapping[str, str]] = None,
) -> ReplayReport:
    """Replay ``bag`` (see the module docstring).

    Parameters
    ----------
    bag : str
        rosbag2 folder or ``.mcap`` file.
    joint_states_topic, goal_topic, trajectory_topic : str
        Topics of the JointState inputs, PointStamped goals and recorded trajectories.
    goal_pose_topic : str
        Topic of PoseStamped goals (the node's ``goal_pose``; position only unless
        ``goal_pose_orientation`` is set), replayed with the PointStamped goals when present.
    max_joint_deviation : float
        rad.
    max_manipulability_drop : float
        Relative drop of the time-mean manipulability (0.05 = 5 %).
    config : str, optional
        A ``planner_node: ros__parameters:`` YAML file overriding the recorded settings.
    include_service : bool
        Also replay the node's service plans (``<node>/plan/{start,goal,trajectory}``, e.g.
        ``/planner_node/plan/goal``) when the bag has them.
    remap : mapping of str to str, optional
        ``{bag topic: topic name replay reads it as}`` (``--remap FROM:=TO``), applied
        before the topic options: e.g. ``{"/robot/joint_states": "/joint_states"}``.

    Returns
    -------
    ReplayReport

    Raises
    ------
    ManipPlannerError
        When the bag cannot be read, holds no goal on ``goal_topic``, or the settings
        are invalid.
    """
    from manip_planner.ros.bag.errors import BagLogError

    logged_trajectory_topic = LOG_PREFIX + trajectory_topic
    available, messages = _read(
        bag,
        [joint_states_topic, goal_topic, goal_pose_topic, trajectory_topic, logged_trajectory_topic],
        goal_topic,
        dict(remap or {}),
    )
    service_topics = _service_topics(available, goal_topic)
    diag_topics = set(_diagnostics_topics(available))

    def of_type(type_name: str) -> List[str]:
        return sorted(t for t, (ty, _) in available.items() if ty == type_name)

    goal_topics = tuple(t for t in (goal_topic, goal_pose_topic) if t in available)
    if not goal_topics:
        raise BagLogError(
            bag,
            f"no goal topic {goal_topic!r} (PointStamped, --goal-topic) or {goal_pose_topic!r} (PoseStamped, "
            f"--goal-pose-topic) in the bag; name yours with those options or --remap BAG_TOPIC:={goal_topic}; "
            f"PointStamped topics: {of_type(_POINT_STAMPED)}, PoseStamped topics: {of_type(_POSE_STAMPED)}, "
            f"all topics: {sorted(available)}",
            code="bag_unusable",
        )
    if joint_states_topic not in available and (service_topics is None or goal_topic != service_topics[1]):
        raise BagLogError(
            bag,
            f"no joint-states topic {joint_states_topic!r} in the bag (--joint-states-topic or --remap "
            f"BAG_TOPIC:={joint_states_topic}): no goal could be planned; JointState topics: {of_type(_JOINT_STATE)}",
            code="bag_unusable",
        )
    if logged_trajectory_topic in available:
        trajectory_topic = logged_trajectory_topic
    for topic, expected in (
        (goal_topic, _POINT_STAMPED),
        (goal_pose_topic, _POSE_STAMPED),
        (joint_states_topic, _JOINT_STATE),
        (trajectory_topic, _TRAJECTORY),
    ):
        if topic in available and available[topic][0] != expected:
            raise BagLogError(
                bag, f"topic {topic!r} has type {available[topic][0]}, expected {expected}", code="bag_unusable"
            )
    recorded = _recorded_settings(messages)
    source = "recorded in the bag" if recorded else "defaults"
    if config:
        source += f" + {config}"
    settings = load_settings(recorded, files=[config] if config else ())
    robot = robot_from_settings(settings)
    planner = Planner(
        robot,
        settings.planner,
        settings.obstacles,
        capsules=capsules_from_settings(robot, settings),
        fitted_capsules=default_fitted_capsules(robot)[0],  # base links of an arm without a shipped table
    )
    data = robot.create_data()
    t0 = messages[0][2] if messages else 0

    is_service_goal = service_topics is not None and goal_topic == service_topics[1]
    streams = [(joint_states_topic, goal_topics, trajectory_topic, "service" if is_service_goal else "topic")]
    if include_service and service_topics is not None and not is_service_goal:
        start, service_goal, service_trajectory = service_topics
        streams.append((start, (service_goal,), service_trajectory, "service"))
    episodes_raw = sorted(
        (raw for stream in streams for raw in _split(messages, *stream, diag_topics)), key=lambda raw: raw["stamp"]
    )
    if not episodes_raw:
        raise BagLogError(bag, f"no messages on the goal topics {list(goal_topics)}", code="bag_unusable")

    episodes = []
    replayer = _Replayer(planner, settings, (recorded or {}).get("duration"))
    for i, raw in enumerate(episodes_raw, start=1):
        episode = Episode(index=i, time_s=(raw["stamp"] - t0) * 1e-9, goal=_goal_xyz(raw["goal"]), source=raw["source"])
        diag = raw["diag"] or {}
        episode.recorded_method = str(diag.get("method") or "")
        episode.recorded_status = str(diag.get("status") or "")
        try:
            result, t_offset = replayer.plan(raw, diag)
        except ManipPlannerError as exc:
            episode.status = f"rejected: {error_code_for(exc)}"
            episode.message = str(exc)
            if raw["traj"] is not None:
                episode.exceeded.append("plan_failed")
            episodes.append(episode)
            continue
        episode.status = f"{result.method}/{result.status.value}"
        episode.message = result.message
        episode.planned = bool(result.success)
        episode.new_final_manipulability = float(result.final_manipulability)
        episode.new_goal_error_m = float(result.goal_error_m)
        episode.new_duration_s = float(result.trajectory.duration) - t_offset
        episode.new_mean_manipulability = float(result.mean_manipulability)
        if raw["traj"] is not None:
            _compare(episode, planner, data, result, raw["traj"], robot.joint_names, t_offset)
            if not result.success:
                episode.exceeded.append("plan_failed")
            if episode.max_joint_deviation is not None and episode.max_joint_deviation > max_joint_deviation:
                episode.exceeded.append("joint_deviation")
            if episode.manipulability_drop is not None and episode.manipulability_drop > max_manipulability_drop:
                episode.exceeded.append("manipulability")
        episodes.append(episode)
    return ReplayReport(
        bag=str(bag),
        settings_source=source,
        episodes=episodes,
        max_joint_deviation_threshold=float(max_joint_deviation),
        max_manipulability_drop_threshold=float(max_manipulability_drop),
    )


def _goal_xyz(msg) -> List[float]:
    """The position of a PointStamped or PoseStamped goal as given (its own frame), m."""
    p = msg.pose.position if hasattr(msg, "pose") else msg.point
    return [float(p.x), float(p.y), float(p.z)]


def _same_goal(status: Dict[str, Any], point) -> bool:
    if "goal_x" not in status:  # rejected before the goal was read (e.g. NaN)
        return True
    return all(
        status.get(key) == value
        or (isinstance(status.get(key), float) and math.isnan(status[key]) and math.isnan(value))
        for key, value in (("goal_x", point.x), ("goal_y", point.y), ("goal_z", point.z))
    )


def _split(
    messages, js_topic: str, goal_topics, traj_topic: str, source: str, diag_topics=frozenset({"/diagnostics"})
) -> List[Dict[str, Any]]:
    """The goals of one stream, each with the latest joint state logged before it, and
    the first trajectory and the diagnostics record of ``source`` after it (until the
    next goal; a trajectory after the record belongs to another plan)."""
    out: List[Dict[str, Any]] = []
    latest_js, js_stamp = None, 0
    for topic, msg, stamp in messages:
        if topic == js_topic:
            latest_js, js_stamp = msg, stamp
        elif topic in goal_topics:
            out.append(
                {
                    "goal": msg,
                    "js": latest_js,
                    "js_stamp": js_stamp,
                    "stamp": stamp,
                    "traj": None,
                    "traj_stamp": None,
                    "diag": None,
                    "source": source,
                }
            )
        elif not out or out[-1]["diag"] is not None:
            continue
        elif topic == traj_topic and out[-1]["traj"] is None:
            out[-1]["traj"], out[-1]["traj_stamp"] = msg, stamp
        elif topic in diag_topics:
            for status in diagnostics_to_dicts(msg):
                if status.get("source") == source and _same_goal(status, _GoalPoint(*_goal_xyz(out[-1]["goal"]))):
                    out[-1]["diag"] = status
                    break
    return out


@dataclass
class _GoalPoint:
    x: float
    y: float
    z: float


class _Replayer:
    """Plans the episodes in time order through the node's own decisions.

    The node's :class:`~manip_planner.execution.ExecutionTimeline` runs on the bag's clock:
    each goal is accepted or refused by the node's freshness rule, a topic goal is replanned
    on iSAM2 or planned in batch exactly when the node would (the executing trajectory, the
    state's age, ``replan_during_execution``), and what the node sent becomes the executing
    trajectory at its logged publication time. The clock of a decision is the node's own
    when its diagnostics record has it (``decision_ns``; older logs: the recorded execution
    time ``t_exec_s``), else the goal's log time. Planning runs in this process
    (:class:`~manip_planner.execution.LocalBackend`). Without any history (a foreign bag,
    or the first plan of the chain missing) a recorded iSAM2 replan is planned as the
    equivalent batch problem: from the logged state over the remaining N - k intervals.
    """

    def __init__(self, planner: Planner, settings, recorded_default_duration: Optional[float]):
        self.planner = planner
        self.settings = settings
        self.recorded_default_duration = recorded_default_duration
        self.backend = LocalBackend(planner, settings.sample_dt)
        self.timeline = ExecutionTimeline()
        self.policy = ReplanPolicy.of(settings)
        self.key = ("replay",)  # one planner for the whole bag
        self.frames = goal_frames(planner.robot, settings.frames, None)  # no tf offline: URDF links, world

    def _goal(self, msg, q):
        """``(position (3,), rotation or None)`` in the base frame, as the node resolves a goal."""
        if hasattr(msg, "pose"):
            pose_goal = pose_stamped_to_goal(msg, self.settings.frames.goal_pose_orientation, field="goal")
        else:
            pose_goal = point_stamped_to_pose_goal(msg, field="goal")
        return pose_goal.in_base(self.frames, q=q)

    def plan(self, raw: Dict[str, Any], diag: Dict[str, Any]):
        """``(result, t_offset)``: the new plan and the time of its timeline where the
        recorded trajectory starts (t_k for an iSAM2 replan, else 0)."""
        planner, settings = self.planner, self.settings
        if raw["js"] is None:
            raise NoJointStateError("the bag")
        q, qd = joint_state_to_arrays(raw["js"], planner.robot.joint_names, field="joint_state")
        check_start_state(planner.robot, q, qd, field="joint_state")
        goal, rotation = self._goal(raw["goal"], q)
        age = self._age(raw, diag)
        recorded_duration = diag.get("duration_s")
        k = diag.get("fixed_index")
        if self.timeline.current is None and diag.get("method") == "isam2" and isinstance(k, int):
            if isinstance(recorded_duration, float) and isinstance(diag.get("n_support"), int):
                n_left = max(diag["n_support"] - k, 1)
                equivalent = planner.with_config(planner.config.with_changes(n_support=n_left))
                request = PlanRequest(
                    start_q=q,
                    start_qd=qd,
                    goal_position=goal,
                    goal_rotation=rotation,
                    duration=recorded_duration - float(diag["t_fixed_s"]),
                )
                return equivalent.plan(request, sample_dt=settings.sample_dt), 0.0
        options = {"use_singularity": _flag(diag.get("use_singularity_avoidance"), True)}
        if (
            isinstance(recorded_duration, float)
            and self.recorded_default_duration is not None
            and not math.isclose(recorded_duration, float(self.recorded_default_duration))
            and diag.get("method") != "isam2"
        ):
            options["duration"] = recorded_duration  # the request asked for its own duration
        if raw["source"] == "topic":
            now_ns = self._decision_ns(raw, diag)
            plan = self.timeline.plan_goal(
                self.backend,
                q,
                qd,
                (goal, rotation),
                age,
                now_ns,
                self.key,
                settings.obstacles,
                self.policy,
                float("inf"),
                request_options=options,
                limit_violation=lambda sampled: limit_violation(sampled, planner.robot.limits),
            )
            if self._sendable(plan.result, plan.sampled):
                self.timeline.commit(
                    plan, self._publish_ns(raw, now_ns), self.key, settings.obstacles, (goal, rotation)
                )
            return plan.result, plan.t_k
        executed = diag.get("executed") if diag else raw["traj"] is not None
        request = PlanRequest(start_q=q, start_qd=qd, goal_position=goal, goal_rotation=rotation, **options)
        result, handle, _ = self.backend.plan(request, bool(executed), float("inf"))
        if executed and self._sendable(result, result.sampled):
            self.timeline.commit(
                result,
                self._publish_ns(raw, raw["stamp"]),
                self.key,
                settings.obstacles,
                (goal, rotation),
                backend=self.backend,
                handle=handle,
                duration=float(result.trajectory.duration),
            )
        return result, 0.0

    def _age(self, raw, diag) -> float:
        """The start state's age by the node's freshness rule (refused when stale, as the node does)."""
        if raw["source"] == "service" and diag.get("start_source") == "request":
            return 0.0  # an explicit start may be old
        age = diag.get("joint_state_age_s")
        if not isinstance(age, float):  # the receive times: a foreign stamp may be on another clock
            age = state_age(0, raw["js_stamp"], raw["stamp"])
        timeout = self.settings.joint_state_timeout
        return check_state_age(age, timeout, self.settings.future_stamp_tolerance, "the bag", "joint_state")

    def _decision_ns(self, raw, diag) -> int:
        if isinstance(diag.get("decision_ns"), int):
            return diag["decision_ns"]
        execution = self.timeline.current
        if execution is not None and isinstance(diag.get("t_exec_s"), float):
            return execution.t0_ns + int(round(diag["t_exec_s"] * 1e9))
        return int(raw["stamp"])

    @staticmethod
    def _publish_ns(raw, default: int) -> int:
        return int(raw["traj_stamp"]) if raw["traj_stamp"] is not None else int(default)

    def _sendable(self, result, sampled) -> bool:
        """True when the node would have sent the plan (success, within the limits as a message too)."""
        if not result.success or sampled is None:
            return False
        try:
            checked_trajectory_message(sampled, self.planner.robot.limits)
        except ManipPlannerError:
            return False
        return True


def _flag(value, default: bool) -> bool:
    return default if value is None else bool(value)


def _compare(episode: Episode, planner: Planner, data, result, traj_msg, joint_names, t_offset: float) -> None:
    """Deviation and manipulability change of ``result`` (from ``t_offset`` on) against the recording."""
    times, positions, _ = joint_trajectory_to_arrays(traj_msg, joint_names)
    episode.compared = True
    T_rec = float(times[-1]) if times[-1] > 0 else 1.0
    T_new = result.trajectory.duration - t_offset
    t_new = np.clip(t_offset + times / T_rec * T_new, 0.0, result.trajectory.duration)
    q_new, _ = result.trajectory.states_at(t_new)
    episode.max_joint_deviation = float(np.max(np.abs(q_new - positions)))
    lam_rec = planner.manipulability.values(data, positions)
    lam_new = planner.manipulability.values(data, q_new)
    mean_rec, mean_new = _mean(lam_rec, times), _mean(lam_new, times)
    episode.recorded_mean_manipulability = mean_rec
    episode.new_mean_manipulability = mean_new
    episode.manipulability_drop = (mean_rec - mean_new) / mean_rec if mean_rec > 0 else 0.0


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="replay",
        description=__doc__.split("\n\n")[1].strip(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("bag", help="rosbag2 folder (MCAP or sqlite3), its metadata.yaml, or one .mcap / .db3 file")
    p.add_argument(
        "--joint-states-topic", default=DEFAULT_JOINT_STATES_TOPIC, help="JointState inputs (default %(default)s)"
    )
    p.add_argument("--goal-topic", default=DEFAULT_GOAL_TOPIC, help="PointStamped goals (default %(default)s)")
    p.add_argument("--goal-pose-topic", default=DEFAULT_GOAL_POSE_TOPIC, help="PoseStamped goals (default %(default)s)")
    p.add_argument(
        "--trajectory-topic",
        default=DEFAULT_TRAJECTORY_TOPIC,
        help="recorded JointTrajectory plans to compare with (default %(default)s; a run log's "
        f"{LOG_PREFIX}<topic> is found too)",
    )
    p.add_argument(
        "--max-joint-deviation",
        type=float,
        default=DEFAULT_MAX_JOINT_DEVIATION,
        metavar="RAD",
        help=f"threshold of the max joint deviation, rad (default {DEFAULT_MAX_JOINT_DEVIATION})",
    )
    p.add_argument(
        "--max-manipulability-drop",
        type=float,
        default=DEFAULT_MAX_MANIPULABILITY_DROP,
        metavar="X",
        help="threshold of the relative drop of the time-mean manipulability "
        f"(default {DEFAULT_MAX_MANIPULABILITY_DROP} = {100 * DEFAULT_MAX_MANIPULABILITY_DROP:.0f}%%)",
    )
    p.add_argument("--config", metavar="FILE", help="planner_node parameter YAML overriding the recorded settings")
    p.add_argument(
        "--no-service", action="store_true", help="do not replay the planner_node service plans logged in the bag"
    )
    p.add_argument(
        "--remap",
        action="append",
        default=[],
        metavar="BAG_TOPIC:=TOPIC",
        help="read the bag's BAG_TOPIC as TOPIC (as `ros2 bag play --remap`), e.g. "
        "--remap /robot/joint_states:=/joint_states; repeatable. The node's own remaps also work: "
        "--ros-args -r joint_states:=/robot/joint_states",
    )
    p.add_argument("--json", metavar="FILE", help="also write the report as JSON to FILE")
    return p


def _joined_remap_values(argv: Sequence[str]) -> List[str]:
    """``--remap VALUE`` before ``--ros-args`` as ``--remap=VALUE``."""
    out: List[str] = []
    argv = list(argv)
    i = 0
    while i < len(argv):
        if argv[i] == "--ros-args":
            return out + argv[i:]
        if argv[i] == "--remap" and i + 1 < len(argv):
            out.append("--remap=" + argv[i + 1])
            i += 2
            continue
        out.append(argv[i])
        i += 1
    return out


def _ros_remaps(argv: Sequence[str]) -> Tuple[List[str], str]:
    """``(rules, namespace)`` of the node's ROS arguments after ``--ros-args``.

    ``-r NODE_TOPIC:=BAG_TOPIC`` rules (the node's remaps) become ``BAG_TOPIC:=NODE_TOPIC``
    rules of ``--remap``; ``-r __ns:=/NS`` is the node's namespace (``""`` when absent),
    under which relative names are resolved. Other rules (``__node``) are skipped.
    """
    pairs: List[Tuple[str, str]] = []
    namespace = ""
    in_ros, i = False, 0
    argv = list(argv)
    while i < len(argv):
        arg = argv[i]
        if arg == "--ros-args":
            in_ros = True
        elif arg == "--":
            in_ros = False
        elif in_ros and arg in ("-r", "--remap") and i + 1 < len(argv):
            i += 1
            node_topic, sep, bag_topic = argv[i].partition(":=")
            node_topic = node_topic.split(":", 1)[-1]  # a node-qualified rule: planner_node:goal_point:=...
            if sep and node_topic == "__ns":
                namespace = "/" + bag_topic.strip("/") if bag_topic.strip("/") else ""
            elif sep and not node_topic.startswith("__"):
                pairs.append((node_topic, bag_topic))
        i += 1

    def resolve(name: str) -> str:
        return name if name.startswith("/") else f"{namespace}/{name}"

    return [f"{resolve(bag)}:={resolve(node)}" for node, bag in pairs], namespace


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Console entry point; returns the exit status (0 pass, 1 regression, 2 unusable input, 3 nothing planned)."""
    if argv is None:
        argv = sys.argv[1:]
    ros_remaps, namespace = _ros_remaps(argv)
    argv = _joined_remap_values(argv)  # rcl drops a bare FROM:=TO argument (ROS 1 remap syntax)
    try:  # drop ROS arguments that ros2 run may append (their topic remaps were kept above)
        from rclpy.utilities import remove_ros_args

        argv = remove_ros_args(["replay"] + list(argv))[1:]
    except ImportError:
        pass
    args = _parser().parse_args(argv)
    for name in ("max_joint_deviation", "max_manipulability_drop"):
        value = getattr(args, name)
        if not math.isfinite(value) or value < 0:
            print(f"replay: --{name.replace('_', '-')}={value} must be finite and >= 0", file=sys.stderr)
            return 2
    for name, default in (
        ("joint_states_topic", DEFAULT_JOINT_STATES_TOPIC),
        ("goal_topic", DEFAULT_GOAL_TOPIC),
        ("goal_pose_topic", DEFAULT_GOAL_POSE_TOPIC),
        ("trajectory_topic", DEFAULT_TRAJECTORY_TOPIC),
    ):
        if namespace and getattr(args, name) == default:  # the node's relative names under -r __ns:=/NS
            setattr(args, name, namespace + default)
    if args.json:
        try:
            open(args.json, "a", encoding="utf-8").close()
        except OSError as exc:
            print(f"replay: --json {args.json}: cannot write: {exc.strerror or exc}", file=sys.stderr)
            return 2
    try:
        remap = dict(parse_remap(rule) for rule in list(args.remap) + ros_remaps)
        report = replay_bag(
            args.bag,
            args.joint_states_topic,
            args.goal_topic,
            args.trajectory_topic,
            args.max_joint_deviation,
            args.max_manipulability_drop,
            args.config,
            include_service=not args.no_service,
            goal_pose_topic=args.goal_pose_topic,
            remap=remap,
        )
    except ManipPlannerError as exc:
        print(f"replay: [{getattr(exc, 'code', 'error')}] {exc}", file=sys.stderr)
        return 2
    print(report.format())
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(report.to_dict(), fh, indent=2)
    return report.exit_status


if __name__ == "__main__":
    raise SystemExit(main())
