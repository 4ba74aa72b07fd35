"""The planner node: topics, a one-shot plan service, live iSAM2 replanning, run logs.

``ros2 run manip_planner planner_node --ros-args --params-file config/planner.yaml``

Interfaces (every name relative or private, so ``__ns:=/arm1`` moves them all)
------------------------------------------------------------------------------
* subscribes ``joint_states`` (sensor_msgs/JointState; joints matched by name),
  ``goal_point`` (geometry_msgs/PointStamped, a position goal; remap it to RViz's
  ``/clicked_point`` with ``-r goal_point:=/clicked_point``), ``goal_pose``
  (geometry_msgs/PoseStamped, a pose goal; position only when ``goal_pose_orientation``
  is false) and ``obstacles`` (manip_planner_msgs/ObstacleArray: obstacles added or
  removed at runtime, see :mod:`msg_adapters.obstacle_msgs`). Goals and obstacles may be
  given in the base frame, any link of the URDF (a link the arm moves is placed at the
  latest joint state), the ``world_frame`` parameter's frame, or a tf frame when tf2_ros
  is installed (:mod:`manip_planner.kinematics.frames`);
* publishes the plan on ``trajectory_topic`` (trajectory_msgs/JointTrajectory, default
  ``joint_trajectory_controller/joint_trajectory``), the tool path colored by
  manipulability on ``~/markers`` (visualization_msgs/MarkerArray) and one record per
  plan on ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, the ecosystem's aggregated
  topic; records are named after the node's full name, see
  :mod:`msg_adapters.diagnostics`);
* serves ``~/plan`` (manip_planner_msgs/srv/PlanTrajectory; its point goal in any of
  those frames) and the action ``~/plan_trajectory``
  (manip_planner_msgs/action/PlanTrajectory: a pose or point goal, feedback per
  optimizer iteration, cancel, a newer goal preempting; :mod:`manip_planner.ros.plan_action`);
  error codes in :mod:`msg_adapters.plan_service`;
* parameters in :mod:`msg_adapters.params` (validated on set exactly as at start-up;
  applied to the next plan).

Liveness
--------
The node never plans in its own process: two planning workers
(:class:`~manip_planner.ros.plan_worker.PlanWorker`, one for the service, one for topic
goals, so the service never waits behind a topic goal and no two plans share a GIL)
hold the Planner and the iSAM2 replanner. Every plan has a deadline,
``allowed_planning_time`` (parameter, or per request) plus
:data:`PLANNING_GRACE_S`; a worker that misses it (e.g. a native library looping
with the GIL held) is killed and replaced, and the plan is answered with ``timeout``.
A worker that crashes is replaced too (``planner_crashed``). The node's executor only
stores what arrives: ``~/plan`` is served in a thread of its own (a hidden node
``_<name>_plan`` with its own executor, :mod:`manip_planner.ros.service_thread`), which
takes a request, waits on the worker without the GIL and answers, so parameters, topics
and SIGINT are served while any plan runs and the executor's work (a goal flood, joint
states) is not on a request's path. Topic goals yield to the
service: a service request is being served from its callback until its response has been
handed to the middleware (a task the service's executor runs after the send); meanwhile the topic
worker is paused (SIGSTOP; its deadline is extended by the pause), goal messages wait in
their reader queue, the topic thread holds back a finished topic plan, and the reports and
execution records wait, also between the messages they write (a plan's report, the service
plan's too, starts only after the response is out). The waiting threads sleep on a
condition, so nothing polls, and all of this waits :data:`REPORT_QUIET_S` more for the
response to reach its client (a topic worker continuing at once took the CPU from the
client receiving it). A parameter change that affects the planner is validated by building that planner
in a throw-away worker, exactly as the first plan would (a value that crashes or hangs
the planner is refused instead of failing every plan).

What is published is checked as the controller will follow it: the core limit check
(:func:`manip_planner.trajectory.limit_check.check_limits`) on the planner's samples and on the
JointTrajectory message itself (points and the cubic Hermite curve between them), with
the request's scaling factors; a plan that fails it is answered ``invalid_trajectory``
and never sent.

Topic goals go to a one-slot mailbox (latest wins; superseded goals are counted, never
queued), so a goal flood costs one plan at a time and the last goal is always planned.
A reporter thread publishes markers and diagnostics and writes the run log after each
plan, so planning never waits on I/O.

Lifecycle
---------
A managed (lifecycle) node. ``configure`` loads and checks the settings (the one loader,
:func:`manip_planner.io.settings.settings_from_values`), builds the robot model, starts the
planning workers, the run log and the node's threads; ``activate`` creates the
subscriptions, the service, the action and the duplicate check (the publishers send only
while active); ``deactivate`` removes them again; ``cleanup`` stops the workers and closes
the run log; ``shutdown`` does both from any state. With ``autostart`` (read-only
parameter, default true) the node configures and activates itself at start-up, so plain
``ros2 run`` works; ``autostart:=false`` leaves it unconfigured for ``ros2 lifecycle set``
or a lifecycle manager (``~/change_state``, ``~/get_state``, ...). Parameters are
validated on set in every state.

Live replanning
---------------
The decisions below are those of :class:`manip_planner.execution.ExecutionTimeline`, the
ROS-free object replay drives too (:mod:`manip_planner.ros.replay`). A topic goal that
arrives while a trajectory executes (its time span has not elapsed since it was published)
is planned incrementally when the joint state is fresh (age at
most ``replan_max_state_age``): the support index k at the current execution time is
pinned to the measured joint state, the goal factor is replaced and iSAM2 re-solves;
the trajectory from t_k on is published (starting "now"). When the state is older, the
incremental solve fails or nothing executes, the goal is planned in batch from the
measured state (which must be younger than ``joint_state_timeout``).

Runtime obstacles that changed since the executing trajectory was planned are added to /
removed from its live graph in the same update (collision factors swapped). An
``obstacles`` message that changes the runtime set while a trajectory executes re-plans
the executing goal that way at once (unless a goal is already waiting); plans that start
afterwards include the new set.

Duplicates
----------
Every :data:`DUPLICATE_CHECK_PERIOD_S` the node looks for other nodes serving its
service or publishing on its trajectory topic; each finding is logged as a
``[duplicate_planner]`` warning and published as a diagnostics entry
``<node>: duplicates`` (level WARN), and listed in every plan record.

Run logs
--------
Every plan is written to an MCAP bag (``log_directory``): the joint state and goal it
used, the published trajectory and its diagnostics record; the node's settings are
written once per bag and after every parameter change on ``~/settings``. A directory
that cannot be written is reported once; planning continues without a log.
"""

from __future__ import annotations

import dataclasses
import functools
import gc
import threading
import time
import traceback
from typing import Any, Dict, Optional, Tuple

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from manip_planner.exceptions import (
    ManipPlannerError,
    NoJointStateError,
    PlanningCanceledError,
)
from manip_planner.execution import ExecutionTimeline, ReplanPolicy, check_state_age, state_age
from manip_planner.msg_adapters.diagnostics import duplicate_diagnostics, duplicate_findings
from manip_planner.msg_adapters.frame_params import FRAME_PARAMETER_NAMES
from manip_planner.msg_adapters.joint_state import joint_state_to_arrays
from manip_planner.msg_adapters.obstacle_msgs import obstacle_array_to_update
from manip_planner.msg_adapters.params import (
    PLANNER_PARAMETERS,
    ROBOT_PARAMETERS,
    NodeSettings,
    declare_planner_parameters,
    parameter_values,
    settings_from_values,
    validate_changes,
)
from manip_planner.msg_adapters.plan_goal import action_goal_inputs, service_goal_inputs
from manip_planner.msg_adapters.plan_service import (
    check_start_state,
    error_code_for,
    executable_message,
    fill_error,
    fill_response,
    limit_violation,
    make_plan_request,
)
from manip_planner.msg_adapters.plan_service import has_start as _has_start
from manip_planner.msg_adapters.pose_goal import (
    goal_to_pose_stamped,
    make_tf2_buffer,
    point_stamped_to_pose_goal,
    pose_stamped_to_goal,
)
from manip_planner.ros.goal_mailbox import GoalMailbox
from manip_planner.ros.plan_action import PlanActionServer
from manip_planner.ros.plan_reports import PlanReporter, inputs_logged
from manip_planner.ros.plan_worker import PlannerSpec, PlanningTimeoutError, PlanWorker
from manip_planner.ros.planner_cache import PlannerCache, static_key
from manip_planner.ros.run_log import QuietWrites
from manip_planner.ros.run_log import RunLog as _RunLog
from manip_planner.ros.runtime_obstacles import RuntimeObstacles
from manip_planner.ros.sent_trajectory import checked_trajectory_message
from manip_planner.ros.service_thread import ServiceThread
from manip_planner.ros.trajectory_execution import TrajectoryExecution
from manip_planner_msgs.action import PlanTrajectory as PlanTrajectoryAction
from manip_planner_msgs.msg import ObstacleArray
from manip_planner_msgs.srv import PlanTrajectory

__all__ = ["PlannerNode", "GoalMailbox", "main"]

NODE_NAME = "planner_node"
JOINT_STATES_TOPIC = "joint_states"
GOAL_TOPIC = "goal_point"
GOAL_POSE_TOPIC = "goal_pose"
OBSTACLES_TOPIC = "obstacles"
ACTION_NAME = "~/plan_trajectory"
#: Mailbox item: re-plan the executing trajectory's goal because the runtime obstacles changed.
OBSTACLES_CHANGED = "obstacles_changed"
DIAGNOSTICS_TOPIC = "/diagnostics"
#: Time a plan may overrun its allowed_planning_time before its worker is killed, s.
PLANNING_GRACE_S = 0.2
#: Quiet time after a service response was sent, for it to reach its client, before the topic
#: worker continues, goal messages are taken and reports (markers, log, diagnostics) run, s.
REPORT_QUIET_S = 0.01
#: Period of the duplicate-node check, s.
DUPLICATE_CHECK_PERIOD_S = 2.0
#: How long a parameter change may take to build its planner before it is refused, s.
PARAMETER_CHECK_TIMEOUT_S = 5.0
#: How long start-up waits for the planning workers, s.
WORKER_START_TIMEOUT_S = 60.0

_RELIABLE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
_LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


class _YieldingGroup(MutuallyExclusiveCallbackGroup):
    """A callback group that executes nothing while ``busy()`` (then one callback at a time).

    The executor leaves its entities out of the wait set meanwhile (their messages wait in
    the reader queue); whoever ends ``busy`` wakes the executor.
    """

    def __init__(self, busy):
        super().__init__()
        self._busy = busy

    def can_execute(self, entity) -> bool:
        return not self._busy() and super().can_execute(entity)

    def beginning_execution(self, entity) -> bool:
        return not self._busy() and super().beginning_execution(entity)


class _WorkerBackend:
    """A :class:`~manip_planner.execution.PlanBackend` on a planning worker process, for one planner spec."""

    def __init__(self, worker: PlanWorker, key: tuple, spec: PlannerSpec, sample_dt: float, limits, **plan_kwargs):
        self.worker, self.key, self.spec, self.sample_dt = worker, key, spec, float(sample_dt)
        self.limits = limits  # the worker checks what a controller would receive with these
        self.plan_kwargs = plan_kwargs  # on_progress, should_stop of an action goal
        self._checked = (None, None)

    def plan(self, request, keep: bool, deadline: float):
        result, handle, worker_time, checked = self.worker.plan_executable(
            self.key, self.spec, request, self.sample_dt, keep, deadline, self.limits, **self.plan_kwargs
        )
        self._checked = (result, checked)
        return result, handle, worker_time

    def checked(self, result):
        """The worker's check of what a controller receives, when ``result`` is the plan it was made for."""
        return self._checked[1] if self._checked[0] is result else None

    def replan(self, handle, t, q, qd, goal, rotation, ops, sample_dt, deadline):
        return self.worker.replan(handle, t, q, qd, goal, sample_dt, deadline, goal_rotation=rotation, obstacle_ops=ops)


class PlannerNode(LifecycleNode):
    """ROS 2 node ``planner_node`` (see the module docstring).

    Raises
    ------
    InvalidInputError
        At construction, when the start-up parameters are invalid or the robot model
        cannot be built (the message names the parameter and value).
    """

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.settings: NodeSettings = declare_planner_parameters(self)
        self._settings_lock = threading.Lock()
        self._tf2 = None
        self._runtime_obstacles = RuntimeObstacles()
        self._cache = PlannerCache(self._runtime_obstacles)  # robot models, planner specs, goal frames
        self._js_lock = threading.Lock()
        self._latest_js: Optional[Tuple[JointState, int]] = None
        self._timeline = ExecutionTimeline()  # what executes; replan-or-batch decisions (shared with replay)
        self._plan_id_lock = threading.Lock()
        self._plan_id = 0
        self._warned_once: set = set()
        self._duplicates: Tuple[str, ...] = ()
        self.settings_topic = self.resolve_topic_name("~/settings")
        self._service_name = self.resolve_service_name("~/plan")
        self._service_lock = threading.Condition()  # notified when the service goes idle
        self._service_active = 0
        self._service_idle_since = time.monotonic()
        self._workers: Dict[str, PlanWorker] = {}
        self._interfaces: list = []  # what activate creates and deactivate destroys
        self._action = None
        self._plan_server: Optional[ServiceThread] = None
        self._trajectory_execution = None
        self.run_log = None
        self._stop = threading.Event()
        self._mailbox = GoalMailbox()
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

    @property
    def autostart(self) -> bool:
        """The ``autostart`` parameter: configure and activate at start-up."""
        return bool(self.get_parameter("autostart").value)

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Load and check the settings, build the robot model, start the planning workers,
        the run log and the node's threads; create the (inactive) publishers."""
        try:
            self.settings = settings_from_values(parameter_values(self))
            robot = self._cache.robot(self.settings, fresh=True)[0]  # a bad robot model fails here, as on set
            self._tf2 = make_tf2_buffer(self)  # None without tf2_ros: frames outside the URDF need world_frame
            self._cache.goal_frames(self.settings, robot, self._tf2)  # world_frame checked here
        except ManipPlannerError as exc:
            self.get_logger().fatal(f"[{error_code_for(exc)}] cannot configure: {exc}")
            return TransitionCallbackReturn.FAILURE
        self._stop = threading.Event()
        self._mailbox = GoalMailbox()
        self._workers = {
            role: PlanWorker(role, log=self._worker_log) for role in ("service", "topic")
        }  # the service never waits behind topic goals
        for worker in self._workers.values():
            worker.start()
        self._traj_pub = self.create_lifecycle_publisher(JointTrajectory, self.settings.trajectory_topic, _RELIABLE)
        self._marker_pub = self.create_lifecycle_publisher(MarkerArray, "~/markers", _RELIABLE)
        self._diag_pub = self.create_lifecycle_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, _RELIABLE)
        self.run_log = _RunLog(self)
        self.run_log.settings_changed()
        self._reports = PlanReporter(self, self._wait_for_service_idle)  # planning never waits on I/O
        self._worker = threading.Thread(target=self._worker_loop, name="planner_node_goals", daemon=True)
        self._worker.start()
        for worker in self._workers.values():
            worker.start(wait=WORKER_START_TIMEOUT_S)
        self.get_logger().info(
            f"configured: planning workers {[w.pid for w in self._workers.values()]}; run log: "
            f"{self.run_log.path or self.run_log.error or 'disabled'}"
        )
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Subscriptions, the service, the action and the duplicate check go live; publishers activate."""
        self._js_sub = self.create_subscription(
            JointState, JOINT_STATES_TOPIC, self._on_joint_state, qos_profile_sensor_data
        )
        # Goal topics yield to the service: while a service request is served their group does not
        # execute, so goal messages wait in their reader queue (KEEP_LAST 10) instead of costing the
        # executor a callback each; the latest are taken, and coalesced, after the answer.
        self._goal_group = _YieldingGroup(self._service_quiet)
        self._goal_sub = self.create_subscription(
            PointStamped, GOAL_TOPIC, self._on_goal, _RELIABLE, callback_group=self._goal_group
        )
        self._pose_sub = self.create_subscription(
            PoseStamped, GOAL_POSE_TOPIC, self._on_goal, _RELIABLE, callback_group=self._goal_group
        )
        self._obstacles_sub = self.create_subscription(ObstacleArray, OBSTACLES_TOPIC, self._on_obstacles, _RELIABLE)
        # The service in a thread of its own (a hidden node and executor): a request is taken,
        # planned and answered there, never waiting on this executor (goal floods, joint states).
        self._plan_server = ServiceThread(self, PlanTrajectory, self._service_name, self._on_plan_request, "plan")
        self._srv = self._plan_server.service
        self.run_log.record_service(self._srv)
        # the action in its own group too (its goal, cancel and result requests never wait on other callbacks)
        self._action = PlanActionServer(
            self,
            self._plan_action_goal,
            ACTION_NAME,
            error_code_fn=error_code_for,
            callback_group=MutuallyExclusiveCallbackGroup(),
        )
        # trajectories go out through FollowJointTrajectory or the topic, monitored (ros/trajectory_execution.py)
        self._trajectory_execution = TrajectoryExecution(
            self,
            self._traj_pub,
            lambda: self.settings.execution,
            JOINT_STATES_TOPIC,
            self._diag_pub,
            QuietWrites(self.run_log, self._wait_for_service_idle),  # execution records yield to the service too
        )
        self._interfaces = [self._js_sub, self._goal_sub, self._pose_sub, self._obstacles_sub]
        if self.settings.robot_description_topic:
            self._interfaces.append(
                self.create_subscription(
                    String, self.settings.robot_description_topic, self._on_robot_description, _LATCHED
                )
            )
        self._interfaces.append(self.create_timer(DUPLICATE_CHECK_PERIOD_S, self._check_duplicates))
        result = super().on_activate(state)
        robot = self._cache.robot(self.settings)[0]
        limits = robot.limits
        self.get_logger().info(
            f"ready: {robot.n_dof} joints {list(robot.joint_names)}, base {robot.base_frame!r}, tool "
            f"{robot.tool_frame!r}; joint limits {self.settings.joint_limits or '(shipped default)'}, "
            f"acceleration limits {'on' if limits.has_acceleration_limits else 'off'}; "
            f"joint states on {self._js_sub.topic_name}, goals on "
            f"{self._goal_sub.topic_name} and {self._pose_sub.topic_name}, obstacles on "
            f"{self._obstacles_sub.topic_name}, trajectories on {self._traj_pub.topic_name}, service "
            f"{self._service_name}, action {self.resolve_topic_name(ACTION_NAME)}; tf2 "
            f"{'on' if self._tf2 is not None else 'not installed'}; planning workers "
            f"{[w.pid for w in self._workers.values()]}; run log: "
            f"{self.run_log.path or self.run_log.error or 'disabled'}"
        )
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Subscriptions, the service, the action and the timer go away; publishers stop sending.

        A goal already being planned finishes; its trajectory is not sent (inactive publisher).
        """
        self._deactivate()
        result = super().on_deactivate(state)
        self.get_logger().info("deactivated: no goals, service or action until activated again")
        return result

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop the workers and threads, close the run log, destroy the publishers."""
        self._release()
        self.get_logger().info("cleaned up: unconfigured")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """From any state: release everything (as cleanup)."""
        self._deactivate()
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def _deactivate(self) -> None:
        if self._plan_server is not None:
            self._plan_server.destroy()
            self._plan_server = None
        if self._action is not None:
            self._action.destroy()
            self._action = None
        if self._trajectory_execution is not None:
            self._trajectory_execution.destroy()
            self._trajectory_execution = None
        for entity in self._interfaces:
            destroy = {
                "Subscription": self.destroy_subscription,
                "Service": self.destroy_service,
                "Timer": self.destroy_timer,
            }[type(entity).__name__]
            destroy(entity)
        self._interfaces = []

    def _release(self) -> None:
        """Stop the planning workers and the goal thread, close the run log (idempotent)."""
        if not self._workers:
            return
        self._stop.set()
        with self._service_lock:
            self._service_lock.notify_all()  # threads waiting for the service to go idle see the stop
        self._mailbox.close()
        for worker in self._workers.values():
            worker.close()  # unblocks any thread waiting on a plan
        if self._worker.is_alive() and threading.current_thread() is not self._worker:
            self._worker.join(timeout=10.0)
        self._reports.close()
        self.run_log.close()
        for pub in (self._traj_pub, self._marker_pub, self._diag_pub):
            self.destroy_lifecycle_publisher(pub)
        self._workers, self.run_log = {}, None

    # ------------------------------------------------------------------ parameters
    def _validate_parameters(self, params):
        current = parameter_values(self)
        result, settings = validate_changes(
            current, params, check_robot=lambda candidate: self._cache.robot(candidate, fresh=True)
        )
        if result.successful and any(p.name in PLANNER_PARAMETERS for p in params):
            reason = self._check_planner(settings)
            if reason:
                result = SetParametersResult(successful=False, reason=f"rejected: {reason}")
        if result.successful and any(p.name in FRAME_PARAMETER_NAMES + ROBOT_PARAMETERS for p in params):
            try:  # world_frame may not name a link of the (new) URDF
                self._cache.goal_frames(settings, self._cache.robot(settings)[0], self._tf2)
            except ManipPlannerError as exc:
                result = SetParametersResult(successful=False, reason=f"rejected: {exc}")
        if not result.successful:
            self.get_logger().warn(f"[invalid_parameter] {result.reason}")
        return result

    def _apply_parameters(self, params) -> None:
        try:
            settings = settings_from_values(parameter_values(self))
        except ManipPlannerError as exc:  # validated already; keep the old settings if not
            self.get_logger().error(f"[invalid_parameter] {exc}")
            return
        with self._settings_lock:
            self.settings = settings
        names = ", ".join(p.name for p in params)
        self.get_logger().info(f"parameters changed ({names}); applied to the next plan")
        if self.run_log is not None:
            self.run_log.settings_changed()

    def _check_planner(self, settings: NodeSettings) -> str:
        """Build the Planner of ``settings`` in a throw-away worker process: "" or why it fails.

        This is what start-up does before the first plan; a value that makes the planner
        crash or hang (a native fault) is refused here instead of failing every plan.
        """
        try:
            key, _robot, spec = self._cache.spec(settings)
        except ManipPlannerError as exc:
            return str(exc)
        checker = PlanWorker("check")
        try:
            checker.check(key, spec, time.monotonic() + PARAMETER_CHECK_TIMEOUT_S)
        except PlanningTimeoutError:
            return f"building the planner took longer than {PARAMETER_CHECK_TIMEOUT_S} s"
        except ManipPlannerError as exc:
            return f"the planner cannot be built: {exc}"
        except Exception as exc:  # noqa: BLE001
            return f"the planner cannot be built: {type(exc).__name__}: {exc}"
        finally:
            checker.close()
        return ""

    def _on_robot_description(self, msg: String) -> None:
        if msg.data == self.settings.robot_description:
            return
        from rclpy.parameter import Parameter

        result = self.set_parameters([Parameter("robot_description", Parameter.Type.STRING, msg.data)])[0]
        if not result.successful:
            self.get_logger().error(
                f"[planner_unavailable] robot_description from "
                f"{self.settings.robot_description_topic} rejected: {result.reason}"
            )

    # ------------------------------------------------------------------ planners
    def _measured_q(self, robot):
        """The latest joint state's positions of ``robot``'s joints, or None (none or unusable)."""
        with self._js_lock:
            item = self._latest_js
        if item is None:
            return None
        try:
            return joint_state_to_arrays(item[0], robot.joint_names, field="joint_state")[0]
        except ManipPlannerError:
            return None

    def _worker_log(self, level: str, text: str) -> None:
        getattr(self.get_logger(), {"warn": "warn", "error": "error"}.get(level, "info"))(f"[worker] {text}")

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned_once:
            self._warned_once.add(key)
            self.get_logger().warn(text + " (reported once)")

    # ------------------------------------------------------------------ inputs
    def _on_joint_state(self, msg: JointState) -> None:
        now = self.get_clock().now().nanoseconds
        with self._js_lock:
            self._latest_js = (msg, now)

    def _on_goal(self, msg) -> None:
        """A PointStamped (goal_point) or PoseStamped (goal_pose) goal: to the mailbox."""
        self._mailbox.put((msg, self.get_clock().now().nanoseconds, time.perf_counter()))

    def _on_obstacles(self, msg: ObstacleArray) -> None:
        """Apply a runtime obstacle update (all of it or, on error, nothing); an executing
        trajectory is replanned on its live iSAM2 graph with the new set."""
        settings = self.settings
        topic = self._obstacles_sub.topic_name
        now_ns = self.get_clock().now().nanoseconds
        self._reports.put(self.run_log.write_many, [(topic, msg, now_ns)])  # every update, also refused ones
        try:
            robot = self._cache.robot(settings)[0]
            frames = self._cache.goal_frames(settings, robot, self._tf2)
            update = obstacle_array_to_update(msg, frames, q=self._measured_q(robot))
            change = self._runtime_obstacles.apply(update, [o.name for o in settings.obstacles])
        except Exception as exc:  # noqa: BLE001 - a bad message never stops the node
            code = getattr(exc, "code", None) or "internal_error"
            self.get_logger().error(f"[{code}] obstacles on {topic}: {exc}; the runtime obstacles are unchanged")
            return
        if not change.changed:
            return
        self.get_logger().info(f"runtime obstacles from {topic}: {change.summary()}")
        if self._timeline.obstacle_replan_goal(now_ns) is not None:
            self._mailbox.put_if_empty((OBSTACLES_CHANGED, now_ns, time.perf_counter()))

    def _topic_goal(self, goal_msg, settings: NodeSettings):
        """``(PoseGoal in its frame, goal topic)`` of a topic goal message."""
        if isinstance(goal_msg, PoseStamped):
            pose_goal = pose_stamped_to_goal(goal_msg, settings.frames.goal_pose_orientation, field="goal")
            return pose_goal, self._pose_sub.topic_name
        return point_stamped_to_pose_goal(goal_msg, field="goal"), self._goal_sub.topic_name

    def _latest_joint_state(self) -> Tuple[JointState, int]:
        """The latest joint state and its receive time (ns), or ``no_joint_state``."""
        with self._js_lock:
            item = self._latest_js
        if item is None:
            raise NoJointStateError(self._js_sub.topic_name)
        return item

    def _state_age(self, settings: NodeSettings, msg: JointState, received_ns: int, field: str) -> float:
        """Age of a joint state, s; raises ``stale_joint_state`` or refuses a future stamp.

        The age is taken from the header stamp, or from the receive time when the stamp
        is zero. A stamp more than ``future_stamp_tolerance`` ahead of the node's clock is
        refused (clocks out of sync, or a forged stamp).
        """
        age = state_age(_stamp_ns(msg.header.stamp), received_ns, self.get_clock().now().nanoseconds)
        return check_state_age(
            age, settings.joint_state_timeout, settings.future_stamp_tolerance, self._js_sub.topic_name, field
        )

    def _next_plan_id(self) -> int:
        with self._plan_id_lock:
            self._plan_id += 1
            return self._plan_id

    # ------------------------------------------------------------------ duplicates
    def _check_duplicates(self) -> None:
        """Warn (once per change) and publish a diagnostics entry when another node serves
        this node's service or publishes on its trajectory topic."""
        try:
            own = self.get_fully_qualified_name()
            publishers = {
                _node_path(info.node_namespace, info.node_name)
                for info in self.get_publishers_info_by_topic(self._traj_pub.topic_name)
            }
            servers = set()
            if self.count_services(self._service_name) > 1:
                for name, namespace in self.get_node_names_and_namespaces():
                    path = _node_path(namespace, name)
                    if path == own or (self._plan_server is not None and path == self._plan_server.node_path):
                        continue
                    try:
                        served = self.get_service_names_and_types_by_node(name, namespace)
                    except Exception:  # noqa: BLE001 - the node left meanwhile
                        continue
                    if any(s == self._service_name for s, _ in served):
                        servers.add(path)
                if not servers:
                    servers.add("(unnamed node)")
        except Exception as exc:  # noqa: BLE001 - a graph query failing must not stop the node
            self._warn_once("graph_query", f"duplicate-node check failed: {type(exc).__name__}: {exc}")
            return
        findings = duplicate_findings(
            own, self._traj_pub.topic_name, sorted(publishers - {own}), self._service_name, sorted(servers)
        )
        if findings != self._duplicates:
            self._duplicates = findings
            for text in findings:
                self.get_logger().warn(f"[duplicate_planner] {text}")
            if not findings:
                self.get_logger().info("duplicate-node check: this node is again the only planner on its names")
        if findings or self._duplicates_reported:
            self._diag_pub.publish(duplicate_diagnostics(self.get_clock().now().to_msg(), own, findings))
            self._duplicates_reported = bool(findings)

    _duplicates_reported = False

    # ------------------------------------------------------------------ topic goals
    def _worker_loop(self) -> None:
        while not self._stop.is_set():
            item = self._mailbox.take(timeout=0.5)
            if item is None:
                continue
            try:
                self._plan_topic_goal(*item)
            except Exception as exc:  # noqa: BLE001 - the node keeps serving
                if self._stop.is_set():
                    return
                self.get_logger().error(
                    f"[internal_error] topic goal: {type(exc).__name__}: {exc}\n{traceback.format_exc()}"
                )

    def _plan_topic_goal(self, goal_msg, received_ns: int, received_perf: float) -> None:
        """Plan a goal_point / goal_pose goal, or (``OBSTACLES_CHANGED``) re-plan the executing goal."""
        taken_perf = time.perf_counter()
        settings = self.settings
        replan_goal = None
        if isinstance(goal_msg, str) and goal_msg == OBSTACLES_CHANGED:
            replan_goal = self._timeline.obstacle_replan_goal(self.get_clock().now().nanoseconds)
            if replan_goal is None:
                return  # finished meanwhile: the next plan has the new obstacles anyway
            goal_msg = goal_to_pose_stamped(replan_goal[0], replan_goal[1], settings.base_frame)
        plan_id = self._next_plan_id()
        start_ns = self.get_clock().now().nanoseconds
        context: Dict[str, Any] = {
            "plan_id": plan_id,
            "goal_stamp_ns": _stamp_ns(goal_msg.header.stamp),
            "goal_received_ns": received_ns,
            "coalesced_goals": self._mailbox.coalesced,
            "wait_s": taken_perf - received_perf,
            "use_singularity_avoidance": True,
        }
        js_msg, js_ns, robot = None, 0, None
        goal_topic = self.resolve_topic_name("~/obstacle_replan/goal") if replan_goal else self._goal_sub.topic_name
        try:
            key, robot, spec = self._cache.spec(settings)
            if replan_goal is None:
                pose_goal, goal_topic = self._topic_goal(goal_msg, settings)
            js_msg, js_ns = self._latest_joint_state()
            age = self._state_age(settings, js_msg, js_ns, "joint_state")
            q, qd = joint_state_to_arrays(js_msg, robot.joint_names, field="joint_state")
            check_start_state(robot, q, qd, field="joint_state")
            if replan_goal is None:  # a goal in a moving link is placed at the measured configuration
                goal, rotation = pose_goal.in_base(self._cache.goal_frames(settings, robot, self._tf2), q=q)
            else:
                goal, rotation = replan_goal
            context.update(goal_x=float(goal[0]), goal_y=float(goal[1]), goal_z=float(goal[2]))
            context["goal_orientation"] = rotation is not None
        except Exception as exc:  # noqa: BLE001
            self._reject(
                "topic",
                exc,
                context,
                inputs_logged(self._js_sub.topic_name, js_msg, js_ns, goal_topic, goal_msg, start_ns),
            )
            return
        logged_inputs = inputs_logged(self._js_sub.topic_name, js_msg, js_ns, goal_topic, goal_msg, start_ns)
        context["joint_state_age_s"] = age
        allowed = settings.allowed_planning_time
        deadline = time.monotonic() + allowed + PLANNING_GRACE_S

        backend = _WorkerBackend(self._workers["topic"], key, spec, settings.sample_dt, robot.limits)
        while True:
            t_plan = time.perf_counter()
            context["decision_ns"] = decision_ns = self.get_clock().now().nanoseconds  # replay decides at it too
            info: Dict[str, Any] = {}
            try:
                plan = self._timeline.plan_goal(
                    backend,
                    q,
                    qd,
                    (goal, rotation),
                    age,
                    decision_ns,
                    static_key(key),
                    spec.obstacles,
                    ReplanPolicy.of(settings),
                    deadline,
                    request_options={"allowed_planning_time": allowed},
                    limit_violation=lambda sampled: limit_violation(sampled, robot.limits),
                    timeout_errors=(PlanningTimeoutError,),
                    info=info,
                )
            except Exception as exc:  # noqa: BLE001 - unreachable goal, start out of limits, timeout ...
                context.update(info)  # e.g. why iSAM2 failed before the batch plan timed out
                context["planning_time_s"] = time.perf_counter() - t_plan
                self._reject("topic", exc, context, logged_inputs)
                return
            self._note_handle(plan.handle)
            result, sampled = plan.result, plan.sampled
            planning_time = time.perf_counter() - t_plan
            context.update(plan.info)
            context["planning_time_s"] = planning_time
            t_yield = time.perf_counter()
            self._wait_for_service_idle()  # topic goals yield to the service (no GIL race with its answer)
            context["yield_s"] = time.perf_counter() - t_yield
            published, traj_msg, error = False, None, ""
            if result.success:
                try:
                    traj_msg = checked_trajectory_message(sampled, robot.limits, backend.checked(result))
                except ManipPlannerError as exc:
                    error, context["conversion_error"] = exc.code, str(exc)
            else:
                error = result.status.value
            if traj_msg is not None:
                execution = self._timeline.commit(
                    plan,
                    self._sent_ns,
                    static_key(key),
                    spec.obstacles,
                    (goal, rotation),
                    send=functools.partial(self._send_trajectory, traj_msg, context.get("plan_id")),
                )
                if execution is None:
                    continue  # a service plan took over the arm meanwhile: plan against it
                publish_ns = context["published_ns"] = execution.t0_ns + int(round(plan.t_k * 1e9))
                published = True
                context["latency_s"] = time.perf_counter() - received_perf
                context["publish_s"] = time.perf_counter() - t_plan - planning_time - context["yield_s"]
            break

        context["executed"] = published
        if error:
            self.get_logger().error(
                f"[{error}] topic goal {goal.tolist()}: {context.get('conversion_error') or result.message}"
            )
        self._finish(
            "topic",
            settings,
            robot,
            result,
            sampled if published else None,
            goal,
            error,
            context,
            logged_inputs + ([(self._traj_pub.topic_name, traj_msg, publish_ns)] if published else []),
        )

    def _send_trajectory(self, traj_msg: JointTrajectory, plan_id: Optional[int] = None) -> None:
        """Send a plan to the controller (the one place trajectories leave the node): through
        FollowJointTrajectory or the topic, monitored (:mod:`manip_planner.ros.trajectory_execution`)."""
        if self._trajectory_execution is None:  # not active
            self._traj_pub.publish(traj_msg)
        else:
            self._trajectory_execution.send(traj_msg, plan_id=plan_id)

    def _sent_ns(self) -> int:
        """Node-clock time (ns) the trajectory just sent left the node (read after the send: the
        publish or the goal request itself, not the execution records written after it)."""
        execution = self._trajectory_execution
        sent = None if execution is None else execution.sent_ns
        return self.get_clock().now().nanoseconds if sent is None else int(sent)

    def _note_handle(self, handle) -> None:
        if isinstance(handle, tuple) and handle and handle[0] == "unavailable":
            self._warn_once(
                "isam2", f"iSAM2 replanner unavailable ({handle[1]}); planning in batch without live replanning"
            )

    # ------------------------------------------------------------------ service
    def _on_plan_request(self, request, response):
        """Plan a request in the service's own thread (:class:`ServiceThread`; it waits on the
        worker without the GIL): the node's executor keeps serving parameters, topics and
        shutdown meanwhile, and is not on the request's path.

        The request counts as being served (topic goals and reports yield, see
        :meth:`_yield_to_service`) from this callback until its response has been handed to
        the middleware: the service's executor sends it when this callback returns, then runs
        the task created just before. The plan's report is queued only then.
        """
        received = time.monotonic()
        server = self._plan_server
        if server is None:  # not served by the service thread (direct calls)
            return self._serve_plan(request, response, received)
        self._yield_to_service(True)
        reports: list = []
        try:
            response = self._plan_for_service(request, response, received, reports=reports)
        except BaseException:
            self._service_answered(reports, None)
            raise
        server.after_send(self._service_answered, reports, time.monotonic())
        return response

    def _service_answered(self, reports: list, resumed: Optional[float]) -> None:
        """After a service response was sent (or the request failed): the service may go idle,
        and the plan's report is queued with the times of its answer."""
        sent = time.monotonic()
        for args in reports:
            context = args[7]
            ready = context.pop("response_ready", None)
            if ready is not None and resumed is not None:
                context["resumed_s"] = resumed - ready  # response ready -> the callback returned it
                context["sent_s"] = sent - ready  # response ready -> handed to the middleware
            self._reports.plan(*args)
        self._yield_to_service(False)

    def _serve_plan(self, request, response, received: float, job=None):
        """Serve one request (or, with ``job``, one action goal); topic planning and reporting
        yield meanwhile (see :meth:`_yield_to_service`)."""
        self._yield_to_service(True)
        reports: list = []
        try:
            return self._plan_for_service(request, response, received, job, reports)
        finally:
            self._service_answered(reports, None)

    def _plan_action_goal(self, job):
        """The action's plan function (in the action's planning thread): as a service request,
        with feedback per optimizer iteration and the goal's cancel / preemption."""
        return self._serve_plan(job.goal, PlanTrajectoryAction.Result(), time.monotonic(), job)

    def _yield_to_service(self, starting: bool) -> None:
        """Topic goals yield to the service: the topic worker is paused (SIGSTOP, its deadline
        extended by the pause) while any service request is being served, and the reporter
        waits, so the service plans on an otherwise quiet node."""
        with self._service_lock:
            self._service_active += 1 if starting else -1
            first, last = starting and self._service_active == 1, not starting and self._service_active == 0
            if last:
                self._service_idle_since = time.monotonic()
                self._service_lock.notify_all()
        if first:
            self._workers["topic"].pause()
        elif last:  # the topic goals go on once the response had REPORT_QUIET_S to reach its client
            timer = threading.Timer(REPORT_QUIET_S, self._end_service_quiet, args=(self._service_idle_since,))
            timer.daemon = True
            timer.start()

    def _end_service_quiet(self, idle_since: float) -> None:
        """:data:`REPORT_QUIET_S` after the service went idle at ``idle_since`` (and stayed so): the
        topic worker continues and the goal topics can execute again (the executor is woken)."""
        with self._service_lock:
            if self._service_active or self._service_idle_since != idle_since:
                return  # a request came meanwhile: its end schedules this again
            worker = self._workers.get("topic")
        if worker is not None:
            worker.resume()
        executor = self.executor
        if executor is not None:
            executor.wake()  # the goal topics' group executes again: waited on from now

    def _service_quiet(self) -> bool:
        """True while a service request is served and for :data:`REPORT_QUIET_S` after its answer."""
        return self._service_active > 0 or time.monotonic() - self._service_idle_since < REPORT_QUIET_S

    def _wait_for_service_idle(self) -> None:
        """Until no service request is being served and its response had time to leave (bounded).

        The waiting threads sleep on a condition (no polling that would take the GIL from the
        service's threads); woken when the service goes idle, they wait out :data:`REPORT_QUIET_S`.
        """
        deadline = time.monotonic() + 2.0 * PARAMETER_CHECK_TIMEOUT_S
        with self._service_lock:
            while not self._stop.is_set():
                now = time.monotonic()
                if now >= deadline:
                    return
                if self._service_active == 0:
                    quiet_left = self._service_idle_since + REPORT_QUIET_S - now
                    if quiet_left <= 0.0:
                        return
                    self._service_lock.wait(quiet_left)
                else:
                    self._service_lock.wait(min(deadline - now, 0.5))  # 0.5 s: the stop is seen too

    def _plan_for_service(self, request, response, received: float, job=None, reports: Optional[list] = None):
        """Plan one request; its report goes to ``reports`` (queued by the caller once the
        response is out) or, without ``reports``, to the reporter at once."""
        source = "service" if job is None else "action"
        plan_id = self._next_plan_id()
        t_start = time.perf_counter()
        start_ns = self.get_clock().now().nanoseconds
        settings = self.settings
        context: Dict[str, Any] = {
            "plan_id": plan_id,
            "goal_stamp_ns": _stamp_ns(request.goal.header.stamp),
            "goal_received_ns": start_ns,
            "use_singularity_avoidance": bool(request.use_singularity_avoidance),
            "queued_s": time.monotonic() - received,
        }
        prefix = "~/plan" if job is None else ACTION_NAME
        start_topic = self.resolve_topic_name(f"{prefix}/start")
        goal_topic = self.resolve_topic_name(f"{prefix}/goal")
        js_msg, js_ns = (request.start, start_ns) if _has_start(request.start) else (None, 0)
        robot = None
        try:
            key, robot, spec = self._cache.spec(settings)
            convert = service_goal_inputs if job is None else action_goal_inputs
            inputs = convert(request, robot.joint_names, limits=settings.request_limits)
            if inputs.start is None:
                context["start_source"] = "joint_states"
                js_msg, js_ns = self._latest_joint_state()
                context["joint_state_age_s"] = self._state_age(settings, js_msg, js_ns, "joint_state")
                q, qd = joint_state_to_arrays(js_msg, robot.joint_names, field="joint_state")
                check_start_state(robot, q, qd, field="joint_state")
            else:
                context["start_source"] = "request"
                self._state_age(
                    dataclasses.replace(settings, joint_state_timeout=0.0), request.start, start_ns, "start"
                )  # an explicit start may be old, never from the future
                q, qd = inputs.start
                check_start_state(robot, q, qd, field="start")
            # a goal in a link the arm moves is placed at the start configuration
            goal, rotation = inputs.goal.in_base(self._cache.goal_frames(settings, robot, self._tf2), q=q)
            context.update(goal_x=float(goal[0]), goal_y=float(goal[1]), goal_z=float(goal[2]))
            context["goal_orientation"] = rotation is not None
            allowed = inputs.allowed_planning_time or settings.allowed_planning_time
            context["allowed_planning_time_s"] = allowed
            deadline = received + allowed + PLANNING_GRACE_S
            plan_request = make_plan_request(
                start_q=q,
                start_qd=qd,
                goal_position=goal,
                goal_rotation=rotation,
                duration=inputs.duration,
                use_singularity=inputs.use_singularity,
                allowed_planning_time=max(1e-3, allowed - (time.monotonic() - received)),
                **inputs.core_options,
            )
            t_plan = time.perf_counter()
            context["pre_plan_s"] = t_plan - t_start  # request taken -> sent to the worker
            backend = _WorkerBackend(
                self._workers["service"],
                key,
                spec,
                settings.sample_dt,
                robot.limits.replace(**inputs.core_options),
                on_progress=None if job is None else job.publish,
                should_stop=None if job is None else job.should_stop,
            )
            result, handle, worker_time = backend.plan(plan_request, bool(inputs.execute), deadline)
            self._note_handle(handle)
            planning_time = time.perf_counter() - t_plan
            context["worker_time_s"] = worker_time
        except Exception as exc:  # noqa: BLE001 - every failure is an answer, never a crash
            code, message = self._reject(
                source,
                exc,
                context,
                inputs_logged(start_topic, js_msg, js_ns, goal_topic, request.goal, start_ns),
                reports,
            )
            if job is not None and isinstance(exc, PlanningCanceledError):
                raise  # the action ends the goal as canceled / preempted
            return fill_error(response, code, message, time.perf_counter() - t_start)

        context.update(
            planning_time_s=planning_time,
            duration_s=float(result.trajectory.duration),
            n_support=result.trajectory.n_support,
        )
        error = "" if result.success else result.status.value
        # the one check of what a controller receives (run in the worker; a failed plan: inspection only)
        traj_msg, problem = executable_message(
            result.sampled, backend.limits if result.success else None, backend.checked(result)
        )
        if problem and not error:
            error = "invalid_trajectory"
            context["conversion_error"] = f"not sent to the controller: {problem}"
        fill_response(response, result, traj_msg, planning_time)
        if error == "invalid_trajectory":
            fill_error(response, error, context["conversion_error"], planning_time)
        executed = False
        publish_ns = self.get_clock().now().nanoseconds
        if inputs.execute and not error and traj_msg is not None:
            execution = self._timeline.commit(
                result,
                self._sent_ns,
                static_key(key),
                spec.obstacles,
                (goal, rotation),
                send=lambda: self._send_trajectory(traj_msg, context.get("plan_id")),
                backend=backend,
                handle=handle,
                duration=float(result.trajectory.duration),
            )
            publish_ns = execution.t0_ns
            executed = True
        context["executed"] = executed
        context["in_node_s"] = time.monotonic() - received  # request taken -> response ready
        context["post_plan_s"] = time.perf_counter() - t_plan - planning_time  # plan back -> response ready
        if error:
            self.get_logger().warn(f"[{error}] {source} plan to {goal.tolist()}: {response.message}")
        extra = []
        if traj_msg is not None:
            extra.append((self.resolve_topic_name(f"{prefix}/trajectory"), traj_msg, publish_ns))
        if executed:
            extra.append((self._traj_pub.topic_name, traj_msg, publish_ns))
        context["response_ready"] = time.monotonic()
        self._finish(
            source,
            settings,
            robot,
            result,
            result.sampled if traj_msg is not None else None,
            goal,
            error,
            context,
            inputs_logged(start_topic, js_msg, js_ns, goal_topic, request.goal, start_ns) + extra,
            reports,
        )
        return response

    # ------------------------------------------------------------------ outputs
    def _reject(
        self, source: str, exc: BaseException, context: Dict[str, Any], logged, reports: Optional[list] = None
    ) -> Tuple[str, str]:
        """Report an input that could not be planned: log line, diagnostics, run log (queued, or
        appended to ``reports``)."""
        code = error_code_for(exc)
        message = str(exc) if str(exc) else type(exc).__name__
        if code == "internal_error":
            message = f"{type(exc).__name__}: {message}"
            self.get_logger().error(f"[internal_error] {source}: {message}\n{traceback.format_exc()}")
        else:
            self.get_logger().error(f"[{code}] {source}: {message}")
        self._report((source, None, None, None, None, code, message, context, logged), reports)
        return code, message

    def _finish(
        self,
        source: str,
        settings: NodeSettings,
        robot,
        result,
        sampled,
        goal,
        error: str,
        context,
        logged,
        reports: Optional[list] = None,
    ):
        """Queue the markers, diagnostics and run log of a plan (the trajectory is out already;
        a service plan's go to ``reports``, queued once its response is out)."""
        self._report((source, settings, robot, result, sampled, error, "", context, logged, goal), reports)

    def _report(self, args: tuple, reports: Optional[list]) -> None:
        """:meth:`PlanReporter.plan` of ``args`` now, or later: appended to ``reports``."""
        if reports is None:
            self._reports.plan(*args)
        else:
            reports.append(args)

    def _log_state(self) -> Dict[str, Any]:
        return {
            "log_error": self.run_log.error or "",
            "duplicate_nodes": "; ".join(self._duplicates),
            "worker_restarts": sum(w.restarts for w in self._workers.values()),
        }

    # ------------------------------------------------------------------ shutdown
    def destroy_node(self):
        """Release everything (as the shutdown transition), then destroy the node."""
        self._deactivate()
        self._release()
        return super().destroy_node()


def _node_path(namespace: str, name: str) -> str:
    return f"{namespace.rstrip('/')}/{name}"


def _stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def main(args=None) -> int:
    """Entry point of ``ros2 run manip_planner planner_node``.

    With ``autostart`` (default true) the node configures and activates itself; with
    ``autostart:=false`` it waits unconfigured for the lifecycle transitions
    (``~/change_state``). Returns 0 on a clean shutdown (SIGINT, SIGTERM), 1 when the
    start-up parameters are invalid (or, with autostart, configuring fails).
    """
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = PlannerNode()
        if node.autostart:
            if node.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                raise _ConfigureFailed()
            node.trigger_activate()
        # The start-up objects (robot model, factors, message classes) live as long as the
        # node: keep them out of the collector's full passes, which otherwise take ~20 ms.
        gc.freeze()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _ConfigureFailed:
        code = 1  # the reason is logged by on_configure
    except ManipPlannerError as exc:
        rclpy.logging.get_logger(NODE_NAME).fatal(f"[{error_code_for(exc)}] cannot start: {exc}")
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


class _ConfigureFailed(Exception):
    """The autostart configure transition failed (already logged)."""


if __name__ == "__main__":
    raise SystemExit(main())
