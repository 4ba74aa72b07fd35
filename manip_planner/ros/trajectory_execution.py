"""Trajectory execution: FollowJointTrajectory when the controller offers it, the topic otherwise; monitored.

:class:`TrajectoryExecution` is what the planner node calls where it sends a trajectory
(``send``). It

* sends the trajectory as a ``control_msgs/action/FollowJointTrajectory`` goal when the
  action's server is discovered at that moment (``execution_mode: auto``; ``action`` =
  always, ``topic`` = never), with the execution tolerances as every joint's
  ``path_tolerance`` / ``goal_tolerance`` and the ``goal_time_tolerance``; otherwise it
  publishes the ``trajectory_msgs/JointTrajectory`` on the node's trajectory topic, as
  before;
* reports the controller's answer as soon as it arrives: ``accepted`` or ``rejected``
  (the goal response; a rejection is logged as an error and published as a diagnostics
  record from the executor callback that receives it, so it is reported a few
  milliseconds after the controller refuses), then the result (``aborted`` with the
  FollowJointTrajectory error code and text, ``canceled``);
* monitors the execution against ``joint_states`` in both cases with the ROS-free
  :class:`~manip_planner.tracking.TrackingMonitor` (the node's execution tolerances):
  ``succeeded`` (for the action: once the controller succeeded too, or
  :data:`CONTROLLER_RESULT_GRACE_S` after the goal time without its result), ``tracking_error``,
  ``stalled``, ``goal_not_reached``, ``no_feedback``; on a monitor failure the action goal
  is canceled (``execution_cancel_on_error``; the controller then holds position);
* a trajectory sent while another one executes ends the older one as ``preempted``.

Every event is one ``<node>: execution`` record
(:func:`manip_planner.msg_adapters.diagnostics.execution_diagnostics`) published on the node's
diagnostics topic and on ``~/execution`` (``diagnostic_msgs/DiagnosticArray``, only these
records), recorded in the run log under ``~/execution`` (so a reader of the log's
``/diagnostics`` finds plan records only), one log line ``[execution] <outcome> ...``, and the
latest ones are kept in :attr:`TrajectoryExecution.events`. The run log is written by a thread
of this class's own (executor callbacks never wait on I/O).
"""

from __future__ import annotations

import collections
import dataclasses
import itertools
import queue
import threading
import time
from typing import Any, Callable, Deque, Dict, Optional

from action_msgs.msg import GoalStatus
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.action import ActionClient
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.time import Time
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from manip_planner.exceptions import ManipPlannerError
from manip_planner.msg_adapters import follow_joint_trajectory as fjt
from manip_planner.msg_adapters.diagnostics import execution_diagnostics
from manip_planner.msg_adapters.execution_params import ExecutionSettings
from manip_planner.msg_adapters.joint_state import joint_state_to_arrays
from manip_planner.msg_adapters.trajectory import joint_trajectory_to_arrays
from manip_planner.tracking import TrackingMonitor, TrackingOutcome, TrackingStatus

__all__ = ["TrajectoryExecution", "ExecutionEvent", "MONITOR_PERIOD_S", "RECORDS_TOPIC"]

#: Period of the check for missing joint states and a missed goal time, s.
MONITOR_PERIOD_S = 0.05
#: How long after the goal time a controller's missing result is waited for once the joint
#: states show the goal reached, s (then ``succeeded`` is reported, saying so).
CONTROLLER_RESULT_GRACE_S = 1.0
#: Private topic of the execution records (also their name in the run log).
RECORDS_TOPIC = "~/execution"
_RECORDS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
_EVENTS_KEPT = 100


@dataclasses.dataclass(frozen=True)
class ExecutionEvent:
    """One reported event of an execution (also its diagnostics record).

    Attributes
    ----------
    outcome : str
        ``sent``, ``accepted``, ``rejected``, ``succeeded``, ``aborted``, ``canceled``,
        ``preempted``, ``tracking_error``, ``stalled``, ``goal_not_reached``,
        ``no_feedback``, ``no_controller``, ``send_failed``.
    message : str
    values : dict
        The record's keys (see :mod:`manip_planner.msg_adapters.diagnostics`).
    monotonic : float
        ``time.monotonic()`` when it was reported.
    """

    outcome: str
    message: str
    values: Dict[str, Any]
    monotonic: float


class _Execution:
    """State of one sent trajectory (guarded by the owner's lock)."""

    def __init__(self, execution_id, plan_id, path, controller, names, monitor, start_ns, duration, sent):
        self.execution_id = execution_id
        self.names = names
        self.plan_id = plan_id
        self.path = path
        self.controller = controller
        self.monitor: TrackingMonitor = monitor
        self.start_ns = start_ns
        self.duration = duration
        self.sent = sent  # time.monotonic() of the send
        self.handle = None  # the accepted goal's ClientGoalHandle
        self.controller_succeeded = False
        self.monitor_succeeded = False
        self.finished = False


class TrajectoryExecution:
    """Sends trajectories to the controller and monitors their execution (see the module docstring).

    Parameters
    ----------
    node : rclpy.node.Node
        The planner node (clock, logger, name, subscriptions and the action client are made on it).
    publisher : rclpy.publisher.Publisher
        The node's ``JointTrajectory`` publisher (the topic path).
    settings : callable
        Returns the current :class:`~manip_planner.msg_adapters.execution_params.ExecutionSettings`
        (read at every send: parameter changes apply to the next trajectory).
    joint_states_topic : str
        Joint states to monitor against (relative names resolve in the node's namespace).
    diagnostics : rclpy.publisher.Publisher, optional
        The node's ``DiagnosticArray`` publisher (``/diagnostics``); the records also go to
        ``~/execution`` (:data:`RECORDS_TOPIC`).
    run_log : optional
        Object with ``write_many([(topic, msg, stamp_ns), ...])`` (the node's RunLog).
    on_event : callable, optional
        Called with every :class:`ExecutionEvent` (from the thread that found it).
    """

    def __init__(
        self,
        node,
        publisher,
        settings: Callable[[], ExecutionSettings],
        joint_states_topic: str = "joint_states",
        diagnostics=None,
        run_log=None,
        on_event: Optional[Callable[[ExecutionEvent], None]] = None,
    ):
        self._node = node
        self._publisher = publisher
        self._settings = settings
        self._diagnostics = diagnostics
        self._run_log = run_log
        self._on_event = on_event
        self._lock = threading.RLock()
        #: Node-clock time (ns) the last trajectory left through the topic or the action client (None: not sent).
        self.sent_ns: Optional[int] = None
        self._ids = itertools.count(1)
        self._active: Optional[_Execution] = None
        self.events: Deque[ExecutionEvent] = collections.deque(maxlen=_EVENTS_KEPT)
        self._group = MutuallyExclusiveCallbackGroup()
        self._client = None
        self.action_name = ""
        if fjt.available():
            self._client = ActionClient(
                node, fjt.FollowJointTrajectory, settings().action_name, callback_group=self._group
            )
            self.action_name = node.resolve_topic_name(settings().action_name)
        self._joint_states = node.create_subscription(
            JointState, joint_states_topic, self._on_joint_state, qos_profile_sensor_data, callback_group=self._group
        )
        self._timer = node.create_timer(MONITOR_PERIOD_S, self._on_timer, callback_group=self._group)
        self._records = node.create_publisher(DiagnosticArray, RECORDS_TOPIC, _RECORDS_QOS)
        self._writes: queue.Queue = queue.Queue()
        self._writer = threading.Thread(target=self._write_loop, name="trajectory_execution_log", daemon=True)
        self._writer.start()

    # ------------------------------------------------------------------ sending
    @property
    def server_ready(self) -> bool:
        """True when the FollowJointTrajectory server is discovered."""
        return self._client is not None and self._client.server_is_ready()

    def send(self, msg: JointTrajectory, plan_id: Optional[int] = None) -> str:
        """Send ``msg`` to the controller; returns the path: ``action``, ``topic`` or ``none``
        (``execution_mode: action`` without a discovered server: nothing sent, reported as
        ``no_controller``). Never raises: controller problems are reported, and a failure of
        this class itself publishes ``msg`` on the topic unmonitored (logged)."""
        try:
            return self._send(msg, plan_id)
        except Exception as exc:  # noqa: BLE001 - the node must keep commanding the arm
            self._node.get_logger().error(
                "[execution] internal error, trajectory published on the topic unmonitored: "
                f"{type(exc).__name__}: {exc}"
            )
            self._publisher.publish(msg)
            self.sent_ns = self._node.get_clock().now().nanoseconds
            return "topic"

    def _send(self, msg: JointTrajectory, plan_id: Optional[int]) -> str:
        t_send = time.monotonic()
        self.sent_ns = None
        settings = self._settings()
        if settings.mode == "topic":
            path = "topic"
        elif self.server_ready:
            path = "action"
        else:
            path = "none" if settings.mode == "action" else "topic"
        times, positions, velocities = joint_trajectory_to_arrays(msg, field="trajectory")
        names = [str(n) for n in msg.joint_names]
        now_ns = self._node.get_clock().now().nanoseconds
        stamp_ns = Time.from_msg(msg.header.stamp).nanoseconds
        controller = self.action_name if path == "action" else self._publisher.topic_name
        with self._lock:
            previous = None
            if path != "none":  # nothing sent: the running trajectory goes on
                previous, self._active = self._active, None
            execution = _Execution(
                next(self._ids),
                plan_id,
                path,
                controller,
                names,
                TrackingMonitor(times, positions, velocities, names, settings.tolerances),
                stamp_ns if stamp_ns > 0 else now_ns,
                float(times[-1]),
                t_send,
            )
            if path == "none":
                execution.finished = True
                self._emit(
                    execution,
                    "no_controller",
                    f"execution_mode is action and no FollowJointTrajectory server is discovered on "
                    f"{self.action_name or settings.action_name}: the trajectory was not sent",
                )
                return path
            self._active = execution
            if path == "topic":
                self._publisher.publish(msg)
                self.sent_ns = self._node.get_clock().now().nanoseconds
                self._emit_preempted(previous)  # the records after the publish: they cost the controller nothing
                self._emit(execution, "sent", f"published on {controller}")
                return path
            self._emit_preempted(previous)
        goal = fjt.make_goal(
            msg,
            settings.tolerances.path_tolerance,
            settings.tolerances.goal_tolerance,
            settings.tolerances.goal_time_tolerance,
        )
        try:
            future = self._client.send_goal_async(goal)
            self.sent_ns = self._node.get_clock().now().nanoseconds
        except Exception as exc:  # noqa: BLE001 - a failing client must not stop the node
            with self._lock:
                execution.finished = True
                if self._active is execution:
                    self._active = None
                self._emit(execution, "send_failed", f"{type(exc).__name__}: {exc}")
            return path
        future.add_done_callback(lambda f, e=execution: self._on_goal_response(e, f))
        return path

    def _emit_preempted(self, old) -> None:
        if old is not None and not old.finished:
            old.finished = True
            self._emit(old, "preempted", "a newer trajectory was sent")

    # ------------------------------------------------------------------ controller answers
    def _on_goal_response(self, execution: _Execution, future) -> None:
        try:
            handle = future.result()
        except Exception as exc:  # noqa: BLE001
            handle, error = None, f"{type(exc).__name__}: {exc}"
        else:
            error = ""
        with self._lock:
            if handle is None or not handle.accepted:
                execution.finished = True
                if self._active is execution:
                    self._active = None
                if handle is None:
                    self._emit(execution, "send_failed", f"the goal request to {execution.controller} failed: {error}")
                else:
                    self._emit(execution, "rejected", f"{execution.controller} rejected the trajectory")
                return
            execution.handle = handle
            if not execution.finished:
                self._emit(execution, "accepted", f"{execution.controller} accepted the trajectory")
        handle.get_result_async().add_done_callback(lambda f, e=execution: self._on_result(e, f))

    def _on_result(self, execution: _Execution, future) -> None:
        try:
            response = future.result()
        except Exception as exc:  # noqa: BLE001
            with self._lock:
                self._finish_locked(execution, "send_failed", f"no result from {execution.controller}: {exc}")
            return
        status, result = response.status, response.result
        extra = dict(
            error_code=int(result.error_code),
            error_code_name=fjt.result_code_name(result.error_code),
            error_string=str(result.error_string),
        )
        with self._lock:
            if execution.finished:  # preempted, or the monitor reported first: the controller's word is logged only
                self._node.get_logger().info(
                    f"[execution] {execution.execution_id}: controller result after the outcome: status {status}, "
                    f"{extra['error_code_name']} {extra['error_string']}".rstrip()
                )
                return
            text = f"{extra['error_code_name']}" + (f": {extra['error_string']}" if extra["error_string"] else "")
            if status == GoalStatus.STATUS_SUCCEEDED and result.error_code == 0:
                execution.controller_succeeded = True
                if execution.monitor_succeeded:
                    self._finish_locked(execution, "succeeded", self._success_text(execution), extra)
                return
            outcome = "canceled" if status == GoalStatus.STATUS_CANCELED else "aborted"
            self._finish_locked(execution, outcome, f"{execution.controller}: {text}", extra)

    # ------------------------------------------------------------------ monitoring
    def _on_joint_state(self, msg: JointState) -> None:
        with self._lock:
            execution = self._active
            if execution is None or execution.finished:
                return
            try:
                q, qd = joint_state_to_arrays(msg, execution.names)
            except ManipPlannerError:
                return  # not this arm's joints (or a malformed message): nothing to judge
            stamp_ns = Time.from_msg(msg.header.stamp).nanoseconds or self._node.get_clock().now().nanoseconds
            status = execution.monitor.update(
                (stamp_ns - execution.start_ns) * 1e-9, q, qd if len(msg.velocity) else None
            )
            self._judge_locked(execution, status)

    def _on_timer(self) -> None:
        with self._lock:
            execution = self._active
            if execution is None or execution.finished:
                return
            now_ns = self._node.get_clock().now().nanoseconds
            t = (now_ns - execution.start_ns) * 1e-9
            self._judge_locked(execution, execution.monitor.check(t))
            limit = execution.duration + execution.monitor.tolerances.goal_time_tolerance + CONTROLLER_RESULT_GRACE_S
            if execution.monitor_succeeded and not execution.finished and t > limit:
                self._finish_locked(
                    execution,
                    "succeeded",
                    self._success_text(execution)
                    + f"; no result from {execution.controller} {CONTROLLER_RESULT_GRACE_S:g} s after the goal time",
                )

    def _judge_locked(self, execution: _Execution, status: TrackingStatus) -> None:
        if not status.outcome.terminal or execution.monitor_succeeded:
            return
        if status.outcome is TrackingOutcome.SUCCEEDED:
            execution.monitor_succeeded = True
            if execution.path == "topic" or execution.controller_succeeded:
                self._finish_locked(execution, "succeeded", self._success_text(execution))
            return
        self._finish_locked(execution, status.outcome.value, status.message)
        if execution.handle is not None and self._settings().cancel_on_error:
            execution.handle.cancel_goal_async()

    @staticmethod
    def _success_text(execution: _Execution) -> str:
        status = execution.monitor.status
        return (
            f"reached the goal via {execution.path} ({execution.controller}); largest tracking error "
            f"{status.max_error:.3g} rad ({status.max_error_joint or '-'}), {status.lateness:.3f} s after the end time"
        )

    def _finish_locked(self, execution: _Execution, outcome: str, message: str, extra=None) -> None:
        if execution.finished:
            return
        execution.finished = True
        if self._active is execution:
            self._active = None
        self._emit(execution, outcome, message, extra)

    # ------------------------------------------------------------------ reporting
    def _emit(self, execution: _Execution, outcome: str, message: str, extra=None) -> None:
        now = time.monotonic()
        status = execution.monitor.status
        values: Dict[str, Any] = dict(
            execution_id=execution.execution_id,
            plan_id=execution.plan_id,
            path=execution.path,
            controller=execution.controller,
            error_code=None,
            error_code_name="",
            error_string="",
            latency_s=now - execution.sent,
            duration_s=execution.duration,
            monitor=status.outcome.value,
            max_error_rad=status.max_error,
            max_error_joint=status.max_error_joint,
            max_error_time_s=status.max_error_time,
            final_error_rad=status.final_error,
            lateness_s=status.lateness,
            n_measurements=status.n_measurements,
        )
        values.update(extra or {})
        event = ExecutionEvent(outcome, message, values, now)
        self.events.append(event)
        stamp = self._node.get_clock().now()
        line = f"[execution] {outcome}: plan {execution.plan_id} via {execution.path}: {message}"
        if outcome in ("sent", "accepted", "succeeded", "preempted"):
            self._node.get_logger().info(line)
        elif outcome == "canceled":
            self._node.get_logger().warn(line)
        else:
            self._node.get_logger().error(line)
        diag = execution_diagnostics(stamp.to_msg(), self._node.get_fully_qualified_name(), outcome, message, values)
        if self._diagnostics is not None:
            self._diagnostics.publish(diag)
        self._records.publish(diag)
        if self._run_log is not None:
            self._writes.put([(self._records.topic_name, diag, stamp.nanoseconds)])
        if self._on_event is not None:
            self._on_event(event)

    def _write_loop(self) -> None:
        while True:
            items = self._writes.get()
            if items is None:
                return
            try:
                self._run_log.write_many(items)
            except Exception as exc:  # noqa: BLE001 - logging must not stop execution reports
                self._node.get_logger().warn(f"[execution] run log not written: {exc}")

    def destroy(self) -> None:
        """Stop the run-log thread and destroy the action client, subscription and timer."""
        self._writes.put(None)
        self._writer.join(timeout=2.0)
        if self._client is not None:
            self._client.destroy()
        self._node.destroy_subscription(self._joint_states)
        self._node.destroy_timer(self._timer)
        self._node.destroy_publisher(self._records)
