"""The planner node's reports of each plan: markers, the run log, the diagnostics record.

:class:`PlanReporter` runs them in a thread of its own, in order, after the plan's answer
or trajectory is out (planning never waits on I/O), each after ``wait_quiet`` (the node
waits for the service to be idle, so reports never compete with a service response).
"""

from __future__ import annotations

import queue
import threading
import traceback
from typing import Any, Callable, Dict, Optional

from rclpy.qos import qos_profile_sensor_data

from manip_planner.msg_adapters.diagnostics import plan_diagnostics
from manip_planner.msg_adapters.markers import plan_markers, tool_path

__all__ = ["PlanReporter", "inputs_logged"]


def inputs_logged(js_topic: str, js_msg, js_ns: int, goal_topic: str, goal_msg, start_ns: int) -> list:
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


class PlanReporter:
    """Reports of plans, in order, in a thread of their own.

    Parameters
    ----------
    node : PlannerNode
        Gives the clock, logger, ``_marker_pub``, ``_diag_pub``, ``run_log`` and ``_log_state()``.
    wait_quiet : callable
        Called before each report and between its parts (markers, each run-log message,
        the diagnostics record): a report yields to a service request that arrives while it
        runs.
    """

    def __init__(self, node, wait_quiet: Callable[[], None]):
        self._node = node
        self._wait_quiet = wait_quiet
        self._queue: queue.Queue = queue.Queue()
        self._thread = threading.Thread(target=self._loop, name="planner_node_reports", daemon=True)
        self._thread.start()

    def put(self, function: Callable, *args) -> None:
        """Run ``function(*args)`` in the report thread, after the reports queued before."""
        self._queue.put((function, args))

    def plan(self, source: str, settings, robot, result, sampled, error: str, message: str, context, logged, goal=None):
        """Queue the report of one plan (``result`` None for a rejected input)."""
        self.put(self._report, source, settings, robot, result, sampled, error, message, context, logged, goal)

    def close(self, timeout: float = 10.0) -> None:
        """Run what is queued, then stop the thread."""
        self._queue.put(None)
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=timeout)

    def _loop(self) -> None:
        while True:
            job = self._queue.get()
            if job is None:
                return
            function, args = job
            self._wait_quiet()
            try:
                function(*args)
            except Exception as exc:  # noqa: BLE001 - reporting must not stop the node
                self._node.get_logger().error(
                    f"[internal_error] report: {type(exc).__name__}: {exc}\n{traceback.format_exc()}"
                )

    def _report(
        self,
        source: str,
        settings,
        robot,
        result,
        sampled,
        error: str,
        message: str,
        context: Dict[str, Any],
        logged,
        goal: Optional[Any] = None,
    ) -> None:
        """Markers (when there is a trajectory), the run log, then the diagnostics record of a plan."""
        node = self._node
        stamp = node.get_clock().now()
        if sampled is not None:
            try:
                markers = plan_markers(
                    tool_path(robot, sampled.positions),
                    sampled.manipulability,
                    settings.base_frame,
                    stamp.to_msg(),
                    full_scale=result.lambda_max,
                    goal=goal,
                    obstacles=settings.obstacles,
                    text=f"lambda/lambda_max: mean {result.mean_manipulability / result.lambda_max:.2f}, "
                    f"final {result.final_manipulability / result.lambda_max:.2f}",
                )
                node._marker_pub.publish(markers)
            except Exception as exc:  # noqa: BLE001 - markers are cosmetic
                node.get_logger().warn(f"markers not published: {exc}")
            self._wait_quiet()
        diag = plan_diagnostics(
            stamp.to_msg(),
            node.get_fully_qualified_name(),
            source=source,
            error_code=error,
            message=message,
            result=result,
            values=dict(context, **node._log_state()),
        )
        node.run_log.write_many(
            [item for item in logged if item[1] is not None] + [(node._diag_pub.topic_name, diag, stamp.nanoseconds)],
            wait=self._wait_quiet,
        )
        self._wait_quiet()
        node._diag_pub.publish(diag)
