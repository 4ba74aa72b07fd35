"""The planner node: topics, a one-shot plan service, live iSAM2 replanning, run logs.

``ros2 run manip_planner planner_node --ros-args --params-file config/planner.yaml``

Interfaces
----------
* subscribes ``/joint_states`` (sensor_msgs/JointState; joints matched by name) and
  ``/goal_point`` (geometry_msgs/PointStamped in the base frame; remap it to RViz's
  ``/clicked_point`` with ``-r /goal_point:=/clicked_point``);
* publishes the plan on ``trajectory_topic`` (trajectory_msgs/JointTrajectory, default
  ``/joint_trajectory_controller/joint_trajectory``), the tool path colored by
  manipulability on ``~/markers`` (visualization_msgs/MarkerArray) and one record per
  plan on ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, see
  :mod:`msg_adapters.diagnostics`);
* serves ``~/plan`` (manip_planner_msgs/srv/PlanTrajectory); error codes in
  :mod:`msg_adapters.plan_service`;
* parameters in :mod:`msg_adapters.params` (validated on set; applied to the next plan).

Threads
-------
Callbacks run in a SingleThreadedExecutor and only store what arrives. Topic goals go
to a one-slot mailbox (latest wins; superseded goals are counted, never queued) served
by a worker thread, so a goal flood costs one plan at a time and the last goal is
always planned. The service plans in the executor thread with its own Planner
instance, so it answers while the worker plans topic goals (messages arriving during
a service plan wait in their DDS queues and are taken right after); a reporter thread
publishes markers and diagnostics and writes the run log after each plan, so neither
waits on I/O. (rclpy's MultiThreadedExecutor is not used: with a 100 Hz /joint_states
stream it delayed other callbacks by hundreds of ms in measurements on Jazzy.)
Planning itself is done by :class:`~manip_planner.planner.Planner` and
:class:`~manip_planner.replanner.Replanner`; conversions by :mod:`msg_adapters`.

Live replanning
---------------
A topic goal that arrives while a trajectory executes (its time span has not elapsed
since it was published) is planned incrementally: the support index k at the current
execution time is pinned to the measured joint state, the goal factor is replaced and
iSAM2 re-solves; the trajectory from t_k on is published (starting "now"). When the
incremental solve fails, or nothing executes, the goal is planned in batch from the
measured state.

Run logs
--------
Every plan is written to an MCAP bag (``log_directory``): the joint state and goal it
used, the published trajectory and its diagnostics record; the node's settings are
written once per bag and after every parameter change on ``~/settings``. A directory
that cannot be written is reported once; planning continues without a log.
"""

from __future__ import annotations

import gc
import queue
import threading
import time
import traceback
from dataclasses import dataclass
from typing import Any, Dict, Optional, Tuple

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from manip_planner.exceptions import ManipPlannerError
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.replanner import Replanner
from manip_planner.ros.run_log import RunLog as _RunLog
from manip_planner_msgs.srv import PlanTrajectory
from msg_adapters.diagnostics import plan_diagnostics
from msg_adapters.goal import point_stamped_to_goal
from msg_adapters.joint_state import joint_state_to_arrays
from msg_adapters.markers import plan_markers, tool_path
from msg_adapters.params import (
    NodeSettings,
    capsules_from_settings,
    declare_planner_parameters,
    parameter_values,
    robot_from_settings,
    settings_from_values,
    validate_changes,
)
from msg_adapters.plan_service import (
    PlanInputError,
    error_code_for,
    fill_error,
    fill_response,
    limit_violation,
    no_joint_state_error,
    request_inputs,
    stale_joint_state_error,
)
from msg_adapters.trajectory import sampled_to_joint_trajectory

__all__ = ["PlannerNode", "GoalMailbox", "main"]

NODE_NAME = "planner_node"
JOINT_STATES_TOPIC = "/joint_states"
GOAL_TOPIC = "/goal_point"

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


class GoalMailbox:
    """A one-slot mailbox: :meth:`put` replaces an unserved item (latest wins).

    Attributes
    ----------
    received : int
        Items put so far.
    coalesced : int
        Items replaced before they were taken.
    """

    def __init__(self):
        self._cond = threading.Condition()
        self._item = None
        self._closed = False
        self.received = 0
        self.coalesced = 0

    def put(self, item) -> None:
        """Store ``item``, replacing (and counting) an item not yet taken."""
        with self._cond:
            if self._item is not None:
                self.coalesced += 1
            self._item = item
            self.received += 1
            self._cond.notify()

    def take(self, timeout: Optional[float] = None):
        """The stored item (then empty), or None on timeout or after :meth:`close`."""
        with self._cond:
            if self._item is None and not self._closed:
                self._cond.wait(timeout)
            item, self._item = self._item, None
            return item

    def close(self) -> None:
        """Wake the consumer; later :meth:`take` calls return at once."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()


@dataclass
class _Execution:
    """The trajectory the controller executes (as far as the node knows).

    ``t0_ns`` is the node-clock time of t = 0 of the replanner's timeline: execution
    time t = (now - t0_ns) / 1e9; it runs until t = ``duration``.
    """

    replanner: Optional[Replanner]
    t0_ns: int
    duration: float
    planner_key: tuple
    generation: int

    def time_at(self, now_ns: int) -> float:
        return (now_ns - self.t0_ns) * 1e-9


class PlannerNode(Node):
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
        self._planner_lock = threading.Lock()
        self._base: Optional[Tuple[tuple, Planner]] = None
        self._role_planners: Dict[str, Tuple[tuple, Planner]] = {}
        self._ensure_base(self.settings)  # fail at start-up on a bad robot model
        self._js_lock = threading.Lock()
        self._latest_js: Optional[Tuple[JointState, int]] = None
        self._exec_lock = threading.Lock()
        self._execution: Optional[_Execution] = None
        self._generation = 0
        self._plan_id_lock = threading.Lock()
        self._plan_id = 0
        self._isam2_warned = False
        self.settings_topic = self.resolve_topic_name("~/settings")

        self._traj_pub = self.create_publisher(JointTrajectory, self.settings.trajectory_topic, _RELIABLE)
        self._marker_pub = self.create_publisher(MarkerArray, "~/markers", _RELIABLE)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", _RELIABLE)
        self._js_sub = self.create_subscription(
            JointState, JOINT_STATES_TOPIC, self._on_joint_state, qos_profile_sensor_data
        )
        self._goal_sub = self.create_subscription(PointStamped, GOAL_TOPIC, self._on_goal, _RELIABLE)
        self._srv = self.create_service(PlanTrajectory, "~/plan", self._on_plan_request)
        self._description_sub = None
        if self.settings.robot_description_topic:
            self._description_sub = self.create_subscription(
                String, self.settings.robot_description_topic, self._on_robot_description, _LATCHED
            )
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self.run_log = _RunLog(self)
        self.run_log.settings_changed()
        self._mailbox = GoalMailbox()
        self._stop = threading.Event()
        self._reports: queue.Queue = queue.Queue()
        self._reporter = threading.Thread(target=self._reporter_loop, name="planner_node_reports", daemon=True)
        self._reporter.start()
        self._worker = threading.Thread(target=self._worker_loop, name="planner_node_goals", daemon=True)
        self._worker.start()
        robot = self._base[1].robot
        self.get_logger().info(
            f"ready: {robot.n_dof} joints {list(robot.joint_names)}, base {robot.base_frame!r}, tool "
            f"{robot.tool_frame!r}; goals on {self._goal_sub.topic_name}, trajectories on "
            f"{self._traj_pub.topic_name}, service {self.resolve_service_name('~/plan')}; run log: "
            f"{self.run_log.path or self.run_log.error or 'disabled'}"
        )

    # ------------------------------------------------------------------ parameters
    def _validate_parameters(self, params):
        current = parameter_values(self)
        result, _ = validate_changes(current, params, check_robot=robot_from_settings)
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
        self.run_log.settings_changed()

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
    def _ensure_base(self, settings: NodeSettings) -> Planner:
        key = settings.robot_key + (settings.planner.manipulability,)
        with self._planner_lock:
            if self._base is None or self._base[0] != key:
                robot = robot_from_settings(settings)
                self._base = (key, Planner(robot, settings.planner, capsules=capsules_from_settings(robot, settings)))
            return self._base[1]

    def _planner(self, role: str, settings: NodeSettings) -> Planner:
        """The Planner of ``role`` ("topic" or "service") for ``settings`` (cached)."""
        key = settings.planner_key()
        cached = self._role_planners.get(role)
        if cached is not None and cached[0] == key:
            return cached[1]
        try:
            base = self._ensure_base(settings)
        except ManipPlannerError as exc:
            raise PlanInputError(
                "planner_unavailable", f"the robot model cannot be built from the parameters: {exc}"
            ) from None
        planner = base.with_config(settings.planner).with_obstacles(settings.obstacles)
        self._role_planners[role] = (key, planner)
        return planner

    # ------------------------------------------------------------------ inputs
    def _on_joint_state(self, msg: JointState) -> None:
        now = self.get_clock().now().nanoseconds
        with self._js_lock:
            self._latest_js = (msg, now)

    def _on_goal(self, msg: PointStamped) -> None:
        self._mailbox.put((msg, self.get_clock().now().nanoseconds, time.perf_counter()))

    def _latest_joint_state(self) -> Tuple[JointState, int]:
        """The latest /joint_states message and its receive time (ns), or ``no_joint_state``."""
        with self._js_lock:
            item = self._latest_js
        if item is None:
            raise no_joint_state_error(self._js_sub.topic_name)
        return item

    def _check_fresh(self, settings: NodeSettings, msg: JointState, received_ns: int) -> None:
        """Raise ``stale_joint_state`` when ``msg`` is older than ``joint_state_timeout``.

        The age is taken from the header stamp, or from the receive time when the
        stamp is zero.
        """
        stamp_ns = _stamp_ns(msg.header.stamp)
        reference = stamp_ns if stamp_ns > 0 else received_ns
        age = (self.get_clock().now().nanoseconds - reference) * 1e-9
        if settings.joint_state_timeout > 0 and age > settings.joint_state_timeout:
            raise stale_joint_state_error(self._js_sub.topic_name, age, settings.joint_state_timeout)

    def _next_plan_id(self) -> int:
        with self._plan_id_lock:
            self._plan_id += 1
            return self._plan_id

    # ------------------------------------------------------------------ topic goals
    def _worker_loop(self) -> None:
        while not self._stop.is_set():
            item = self._mailbox.take(timeout=0.5)
            if item is None:
                continue
            try:
                self._plan_topic_goal(*item)
            except Exception as exc:  # noqa: BLE001 - the node keeps serving
                self.get_logger().error(
                    f"[internal_error] topic goal: {type(exc).__name__}: {exc}\n{traceback.format_exc()}"
                )

    def _plan_topic_goal(self, goal_msg: PointStamped, received_ns: int, received_perf: float) -> None:
        taken_perf = time.perf_counter()
        plan_id = self._next_plan_id()
        settings = self.settings
        start_ns = self.get_clock().now().nanoseconds
        context: Dict[str, Any] = {
            "plan_id": plan_id,
            "goal_stamp_ns": _stamp_ns(goal_msg.header.stamp),
            "goal_received_ns": received_ns,
            "coalesced_goals": self._mailbox.coalesced,
            "wait_s": taken_perf - received_perf,
            "use_singularity_avoidance": True,
        }
        js_msg, js_ns = None, 0
        try:
            planner = self._planner("topic", settings)
            goal = point_stamped_to_goal(goal_msg, settings.base_frame, field="goal")
            context.update(goal_x=float(goal[0]), goal_y=float(goal[1]), goal_z=float(goal[2]))
            js_msg, js_ns = self._latest_joint_state()
            self._check_fresh(settings, js_msg, js_ns)
            q, qd = joint_state_to_arrays(js_msg, planner.robot.joint_names, field="joint_state")
        except Exception as exc:  # noqa: BLE001
            self._reject(
                "topic",
                exc,
                context,
                self._inputs_logged(
                    self._js_sub.topic_name, js_msg, js_ns, self._goal_sub.topic_name, goal_msg, start_ns
                ),
            )
            return
        inputs_logged = self._inputs_logged(
            self._js_sub.topic_name, js_msg, js_ns, self._goal_sub.topic_name, goal_msg, start_ns
        )

        while True:
            with self._exec_lock:
                execution = self._execution
            t_plan = time.perf_counter()
            try:
                result, sampled, t_k, replanner, info = self._replan_or_plan(planner, settings, execution, q, qd, goal)
            except Exception as exc:  # noqa: BLE001 - unreachable goal, start out of limits, ...
                context["planning_time_s"] = time.perf_counter() - t_plan
                self._reject("topic", exc, context, inputs_logged)
                return
            planning_time = time.perf_counter() - t_plan
            context.update(info)
            context["planning_time_s"] = planning_time
            published, traj_msg, error = False, None, ""
            if result.success:
                violation = limit_violation(sampled, planner.robot.limits)
                try:
                    if violation is not None:
                        raise PlanInputError("invalid_trajectory", f"not sent to the controller: {violation}")
                    traj_msg = sampled_to_joint_trajectory(sampled)
                except ManipPlannerError as exc:
                    error, context["conversion_error"] = "invalid_trajectory", str(exc)
            else:
                error = result.status.value
            if traj_msg is not None:
                with self._exec_lock:
                    if self._execution is not execution:
                        continue  # a service plan took over the arm meanwhile: plan against it
                    self._traj_pub.publish(traj_msg)
                    now_ns = publish_ns = self.get_clock().now().nanoseconds
                    context["published_ns"] = publish_ns
                    self._generation += 1
                    self._execution = _Execution(
                        replanner,
                        now_ns - int(round(t_k * 1e9)),
                        float(result.trajectory.times[-1]),
                        settings.planner_key(),
                        self._generation,
                    )
                published = True
                context["latency_s"] = time.perf_counter() - received_perf
                context["publish_s"] = time.perf_counter() - t_plan - planning_time
            break

        context["executed"] = published
        if error:
            self.get_logger().error(
                f"[{error}] topic goal {goal.tolist()}: {context.get('conversion_error') or result.message}"
            )
        self._finish(
            "topic",
            settings,
            planner,
            result,
            sampled if published else None,
            goal,
            error,
            context,
            inputs_logged + ([(self._traj_pub.topic_name, traj_msg, publish_ns)] if published else []),
        )

    def _replan_or_plan(self, planner, settings, execution, q, qd, goal):
        """Incremental replan on the executing trajectory when possible, else batch.

        Returns (result, sampled to publish, t_k, replanner, diagnostics values).
        """
        info: Dict[str, Any] = {}
        now_ns = self.get_clock().now().nanoseconds
        if (
            execution is not None
            and execution.replanner is not None
            and settings.replan_during_execution
            and execution.planner_key == settings.planner_key()
        ):
            rp = execution.replanner
            t_exec = execution.time_at(now_ns)
            k = rp.support_index_at(max(t_exec, 0.0))
            if t_exec < execution.duration and k < rp.config.n_support:
                t_k = float(rp.times[k])
                info.update(fixed_index=k, t_fixed_s=t_k, t_exec_s=t_exec)
                t_isam2 = time.perf_counter()
                try:
                    rp.fix_state(k, q, qd)
                    rp.move_goal(goal)
                    result = rp.update()
                    info["isam2_time_s"] = time.perf_counter() - t_isam2
                    if result.success:
                        sampled = rp.planner.sample(result.trajectory, settings.sample_dt, t_start=t_k)
                        violation = limit_violation(sampled, planner.robot.limits)
                        if violation is None:
                            info.update(duration_s=float(rp.times[-1]), n_support=rp.config.n_support)
                            return result, sampled, t_k, rp, info
                        info["isam2_status"] = "invalid_trajectory"
                        info["isam2_message"] = violation
                    else:
                        info["isam2_status"] = result.status.value
                        info["isam2_message"] = result.message
                except Exception as exc:  # noqa: BLE001 - bad input or a numerical failure of iSAM2
                    info["isam2_status"] = "error"
                    info["isam2_message"] = f"{type(exc).__name__}: {exc}"
                # the incremental graph is no longer the executing trajectory
                with self._exec_lock:
                    if self._execution is execution:
                        execution.replanner = None
                for key in ("fixed_index", "t_fixed_s"):
                    info.pop(key, None)
        request = PlanRequest(start_q=q, start_qd=qd, goal_position=goal)
        rp, result = self._batch_with_replanner(planner, request, settings.sample_dt)
        info.update(duration_s=float(result.trajectory.duration), n_support=result.trajectory.n_support)
        if rp is None:
            info["isam2_status"] = "unavailable"
        return result, result.sampled, 0.0, rp, info

    def _batch_with_replanner(self, planner: Planner, request: PlanRequest, sample_dt: float):
        """A batch plan kept in iSAM2 for later replans: ``(replanner, result)``.

        When the iSAM2 graph cannot be built (a numerical failure, not bad input), the
        plan is made by the batch planner alone and ``replanner`` is None (later goals
        during its execution are then planned in batch too).
        """
        try:
            rp = Replanner(planner, request, sample_dt=sample_dt)
            return rp, rp.result
        except ManipPlannerError:
            raise
        except Exception as exc:  # noqa: BLE001
            if not self._isam2_warned:
                self._isam2_warned = True
                self.get_logger().warn(
                    f"iSAM2 replanner unavailable ({type(exc).__name__}: "
                    f"{str(exc).strip().splitlines()[0] if str(exc).strip() else ''}); "
                    f"planning in batch without live replanning (reported once)"
                )
            return None, planner.plan(request, sample_dt=sample_dt)

    # ------------------------------------------------------------------ service
    def _on_plan_request(self, request, response):
        plan_id = self._next_plan_id()
        t_start = time.perf_counter()
        start_ns = self.get_clock().now().nanoseconds
        settings = self.settings
        context: Dict[str, Any] = {
            "plan_id": plan_id,
            "goal_stamp_ns": _stamp_ns(request.goal.header.stamp),
            "goal_received_ns": start_ns,
            "use_singularity_avoidance": bool(request.use_singularity_avoidance),
        }
        start_topic = self.resolve_topic_name("~/plan/start")
        goal_topic = self.resolve_topic_name("~/plan/goal")
        js_msg, js_ns = (request.start, start_ns) if len(request.start.name) else (None, 0)
        try:
            planner = self._planner("service", settings)
            inputs = request_inputs(request, planner.robot.joint_names, settings.base_frame)
            context.update(goal_x=float(inputs.goal[0]), goal_y=float(inputs.goal[1]), goal_z=float(inputs.goal[2]))
            if inputs.start is None:
                context["start_source"] = "joint_states"
                js_msg, js_ns = self._latest_joint_state()
                self._check_fresh(settings, js_msg, js_ns)
                q, qd = joint_state_to_arrays(js_msg, planner.robot.joint_names, field="joint_state")
            else:
                context["start_source"] = "request"
                q, qd = inputs.start
            plan_request = PlanRequest(
                start_q=q,
                start_qd=qd,
                goal_position=inputs.goal,
                duration=inputs.duration,
                use_singularity=inputs.use_singularity,
            )
            t_plan = time.perf_counter()
            if inputs.execute:
                replanner, result = self._batch_with_replanner(
                    planner.with_obstacles(planner.obstacles), plan_request, settings.sample_dt
                )
            else:
                replanner = None
                result = planner.plan(plan_request, sample_dt=settings.sample_dt)
            planning_time = time.perf_counter() - t_plan
        except Exception as exc:  # noqa: BLE001 - every failure is an answer, never a crash
            code, message = self._reject(
                "service",
                exc,
                context,
                self._inputs_logged(start_topic, js_msg, js_ns, goal_topic, request.goal, start_ns),
            )
            return fill_error(response, code, message, time.perf_counter() - t_start)

        context.update(
            planning_time_s=planning_time,
            duration_s=float(result.trajectory.duration),
            n_support=result.trajectory.n_support,
        )
        traj_msg, error = None, "" if result.success else result.status.value
        violation = limit_violation(result.sampled, planner.robot.limits) if result.success else None
        if violation is not None:
            error = "invalid_trajectory"
            context["conversion_error"] = f"the plan exceeds a joint limit: {violation}"
        try:
            traj_msg = sampled_to_joint_trajectory(result.sampled, final_velocity_tol=(None if error else 1e-2))
        except ManipPlannerError as exc:
            error = "invalid_trajectory"
            context["conversion_error"] = str(exc)
        fill_response(response, result, traj_msg, planning_time)
        if error == "invalid_trajectory":
            fill_error(response, error, context["conversion_error"], planning_time)
        executed = False
        publish_ns = self.get_clock().now().nanoseconds
        if inputs.execute and not error and traj_msg is not None:
            with self._exec_lock:
                self._traj_pub.publish(traj_msg)
                publish_ns = self.get_clock().now().nanoseconds
                self._generation += 1
                self._execution = _Execution(
                    replanner, publish_ns, float(result.trajectory.duration), settings.planner_key(), self._generation
                )
            executed = True
        context["executed"] = executed
        if error:
            self.get_logger().warn(f"[{error}] service plan to {inputs.goal.tolist()}: {response.message}")
        extra = [(self.resolve_topic_name("~/plan/trajectory"), traj_msg, publish_ns)] if traj_msg is not None else []
        if executed:
            extra.append((self._traj_pub.topic_name, traj_msg, publish_ns))
        self._finish(
            "service",
            settings,
            planner,
            result,
            result.sampled if traj_msg is not None else None,
            inputs.goal,
            error,
            context,
            self._inputs_logged(start_topic, js_msg, js_ns, goal_topic, request.goal, start_ns) + extra,
        )
        return response

    # ------------------------------------------------------------------ outputs
    @staticmethod
    def _inputs_logged(js_topic: str, js_msg, js_ns: int, goal_topic: str, goal_msg, start_ns: int) -> list:
        """Run-log items of a plan's inputs: the joint state, then the goal.

        The goal is logged at the time its plan started and the joint state at its
        receive time, but never after the goal: a reader pairing each goal with the
        latest joint state before it finds the state the plan used.
        """
        items = []
        if js_msg is not None:
            items.append((js_topic, js_msg, min(int(js_ns), start_ns - 1), qos_profile_sensor_data))
        items.append((goal_topic, goal_msg, start_ns))
        return items

    def _reject(self, source: str, exc: BaseException, context: Dict[str, Any], logged) -> Tuple[str, str]:
        """Report an input that could not be planned: log line, diagnostics, run log."""
        code = error_code_for(exc)
        message = str(exc) if str(exc) else type(exc).__name__
        if code == "internal_error":
            message = f"{type(exc).__name__}: {message}"
            self.get_logger().error(f"[internal_error] {source}: {message}\n{traceback.format_exc()}")
        else:
            self.get_logger().error(f"[{code}] {source}: {message}")
        self._reports.put((self._report, (source, None, None, None, None, code, message, context, logged)))
        return code, message

    def _finish(
        self,
        source: str,
        settings: NodeSettings,
        planner: Planner,
        result,
        sampled,
        goal,
        error: str,
        context: Dict[str, Any],
        logged,
    ) -> None:
        """Queue the markers, diagnostics and run log of a plan (the trajectory is out already)."""
        self._reports.put(
            (self._report, (source, settings, planner, result, sampled, error, "", context, logged, goal))
        )

    def _reporter_loop(self) -> None:
        """Run queued reports in order until the ``None`` sentinel (so planning never waits on I/O)."""
        while True:
            job = self._reports.get()
            if job is None:
                return
            function, args = job
            try:
                function(*args)
            except Exception as exc:  # noqa: BLE001 - reporting must not stop the node
                self.get_logger().error(
                    f"[internal_error] report: {type(exc).__name__}: {exc}\n{traceback.format_exc()}"
                )

    def _report(
        self,
        source: str,
        settings: Optional[NodeSettings],
        planner: Optional[Planner],
        result,
        sampled,
        error: str,
        message: str,
        context: Dict[str, Any],
        logged,
        goal=None,
    ) -> None:
        """Markers (when there is a trajectory), the run log, then the diagnostics record of a plan."""
        stamp = self.get_clock().now()
        if sampled is not None:
            try:
                points = tool_path(planner.robot, sampled.positions)
                lam = sampled.manipulability
                markers = plan_markers(
                    points,
                    lam,
                    settings.base_frame,
                    stamp.to_msg(),
                    full_scale=planner.lambda_max,
                    goal=goal,
                    obstacles=settings.obstacles,
                    text=f"lambda/lambda_max: mean {result.mean_manipulability / planner.lambda_max:.2f}, "
                    f"final {result.final_manipulability / planner.lambda_max:.2f}",
                )
                self._marker_pub.publish(markers)
            except Exception as exc:  # noqa: BLE001 - markers are cosmetic
                self.get_logger().warn(f"markers not published: {exc}")
        diag = plan_diagnostics(
            stamp.to_msg(),
            self.get_name(),
            source=source,
            error_code=error,
            message=message,
            result=result,
            values=dict(context, **self._log_state()),
        )
        self.run_log.write_many(
            [item for item in logged if item[1] is not None] + [("/diagnostics", diag, stamp.nanoseconds)]
        )
        self._diag_pub.publish(diag)

    def _log_state(self) -> Dict[str, Any]:
        return {"log_error": self.run_log.error or ""}

    # ------------------------------------------------------------------ shutdown
    def destroy_node(self):
        """Stop the goal worker and close the run log, then destroy the node."""
        self._stop.set()
        self._mailbox.close()
        if self._worker.is_alive() and threading.current_thread() is not self._worker:
            self._worker.join(timeout=10.0)
        self._reports.put(None)
        if self._reporter.is_alive():
            self._reporter.join(timeout=10.0)
        self.run_log.close()
        return super().destroy_node()


def _stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def main(args=None) -> int:
    """Entry point of ``ros2 run manip_planner planner_node``.

    Returns 0 on a clean shutdown (SIGINT, SIGTERM), 1 when the start-up parameters
    are invalid.
    """
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = PlannerNode()
        # The start-up objects (robot model, factors, message classes) live as long as the
        # node: keep them out of the collector's full passes, which otherwise take ~20 ms.
        gc.freeze()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ManipPlannerError as exc:
        rclpy.logging.get_logger(NODE_NAME).fatal(f"[{error_code_for(exc)}] cannot start: {exc}")
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    raise SystemExit(main())
