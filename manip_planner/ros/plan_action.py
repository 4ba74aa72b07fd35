"""The PlanTrajectory action server: goals, feedback per optimizer iteration, cancel, preemption.

:class:`PlanActionServer` wraps an ``rclpy.action.ActionServer`` of
``manip_planner_msgs/action/PlanTrajectory``. The node supplies the planning itself as
``plan_fn(job) -> PlanTrajectory.Result``; the helper runs it **off the executor**, in a
thread of its own per goal, so the executor keeps serving cancel requests, other goals,
joint states and parameters while a plan runs:

* goal callback: every goal is accepted (a malformed one ends ABORTED with the
  ``error_code`` and message of the problem, which a rejection could not carry);
* one goal plans at a time: an accepted goal **preempts** the active one, which stops
  at its next check and ends ABORTED with ``error_code`` ``preempted``;
* cancel callback: accepted while the goal plans; it sets the job's stop flag, which the
  planner polls through :class:`~manip_planner.solvers.progress.PlanMonitor` (each optimizer
  iteration and trial step), so planning stops within one linearization; the goal
  ends CANCELED with ``error_code`` ``canceled``;
* feedback: ``plan_fn`` reports through :meth:`PlanJob.publish` (a
  :class:`~manip_planner.solvers.progress.ProgressSummary`), at least once per optimizer
  iteration when it plans with :meth:`PlanJob.monitor`.

The execute callback is a coroutine that waits for the planning thread's rclpy
``Future``; the thread wakes the executor with a guard condition when it finishes, so
the result goes out about a millisecond later, with any executor.
"""

from __future__ import annotations

import threading
import time
from typing import Callable, Dict, Optional

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.task import Future

from manip_planner.exceptions import PlanningCanceledError
from manip_planner.msg_adapters.plan_goal import fill_feedback
from manip_planner.msg_adapters.plan_service import fill_error
from manip_planner.solvers.progress import PlanMonitor, ProgressSummary, summary_monitor
from manip_planner_msgs.action import PlanTrajectory

__all__ = ["PlanJob", "PlanActionServer", "DEFAULT_ACTION_NAME"]

#: Default action name, relative to the node (``<node>/plan_trajectory``).
DEFAULT_ACTION_NAME = "~/plan_trajectory"


class PlanJob:
    """One accepted goal: its request, stop flag, progress and timing.

    Attributes
    ----------
    goal : PlanTrajectory.Goal
    goal_id : str
        The goal's UUID as hex (for logs).
    stop_reason : str
        "" while not asked to stop, else ``"canceled"`` or ``"preempted"``.
    stop_requested_perf : float or None
        ``time.perf_counter()`` when the stop was asked for.
    finished_perf : float or None
        ``time.perf_counter()`` when ``plan_fn`` returned.
    feedback_count : int
        Feedback messages published.
    """

    def __init__(self, goal_handle, publish_feedback: Callable):
        self.goal_handle = goal_handle
        self.goal = goal_handle.request
        self.goal_id = bytes(goal_handle.goal_id.uuid).hex()
        self.stop_reason = ""
        self.stop_requested_perf: Optional[float] = None
        self.finished_perf: Optional[float] = None
        self.started_perf = time.perf_counter()
        self.feedback_count = 0
        self._stop = threading.Event()
        self._publish = publish_feedback
        self.future = Future()

    # ------------------------------------------------------------------ stop
    def request_stop(self, reason: str) -> None:
        """Ask the plan to stop (first reason wins)."""
        if not self._stop.is_set():
            self.stop_reason = reason
            self.stop_requested_perf = time.perf_counter()
            self._stop.set()

    def should_stop(self) -> bool:
        """True once a stop was requested (cheap: polled by the optimizer)."""
        return self._stop.is_set()

    @property
    def stop_latency_s(self) -> Optional[float]:
        """From the stop request to ``plan_fn`` returning, s (None when not stopped)."""
        if self.stop_requested_perf is None or self.finished_perf is None:
            return None
        return max(self.finished_perf - self.stop_requested_perf, 0.0)

    # ------------------------------------------------------------------ feedback
    def publish(self, summary: ProgressSummary) -> None:
        """Publish one feedback message (from any thread)."""
        self._publish(fill_feedback(PlanTrajectory.Feedback(), summary))
        self.feedback_count += 1

    def monitor(self, planner) -> PlanMonitor:
        """A :class:`PlanMonitor` for a plan of ``planner`` in this thread: feedback per iteration, this job's stop."""
        return summary_monitor(planner, self.publish, self.should_stop)


class PlanActionServer:
    """The PlanTrajectory action on ``node``.

    Parameters
    ----------
    node : rclpy.node.Node
    plan_fn : callable
        ``plan_fn(job: PlanJob) -> PlanTrajectory.Result``, run in a planning thread. It
        may raise: :class:`PlanningCanceledError` ends the goal as canceled / preempted,
        any other exception as aborted with ``error_code_fn(exc)`` and its message.
    name : str
        Action name (default ``~/plan_trajectory``).
    error_code_fn : callable, optional
        Exception -> error code (default: the exception's ``code`` or ``internal_error``).
    log : callable, optional
        ``log(level, text)`` with level "info" / "warn" / "error" (default the node's logger).
    callback_group : rclpy callback group, optional

    Attributes
    ----------
    last_job : PlanJob or None
        The most recently finished job (its timing, for logs and tests).
    """

    def __init__(
        self,
        node,
        plan_fn: Callable[[PlanJob], object],
        name: str = DEFAULT_ACTION_NAME,
        error_code_fn: Optional[Callable[[BaseException], str]] = None,
        log: Optional[Callable[[str, str], None]] = None,
        callback_group=None,
    ):
        self._node = node
        self._plan_fn = plan_fn
        self._error_code = error_code_fn or (lambda exc: getattr(exc, "code", None) or "internal_error")
        logger = node.get_logger()
        self._log = log or (lambda level, text: getattr(logger, "warning" if level == "warn" else level)(text))
        self._lock = threading.Lock()
        self._active: Optional[PlanJob] = None
        self._jobs: Dict[str, PlanJob] = {}
        self._previous_thread: Optional[threading.Thread] = None
        self._closed = False
        self.last_job: Optional[PlanJob] = None
        self._wake = node.create_guard_condition(lambda: None, callback_group=callback_group)
        # Load the message type support now: done lazily at the first result, it delays that one by ~30 ms.
        for make in (PlanTrajectory.Impl.GetResultService.Response, PlanTrajectory.Impl.FeedbackMessage):
            make()
        self._server = ActionServer(
            node,
            PlanTrajectory,
            name,
            execute_callback=self._execute,
            goal_callback=self._on_goal,
            handle_accepted_callback=self._on_accepted,
            cancel_callback=self._on_cancel,
            callback_group=callback_group,
        )

    # ------------------------------------------------------------------ callbacks
    def _on_goal(self, goal_request) -> GoalResponse:
        return GoalResponse.REJECT if self._closed else GoalResponse.ACCEPT

    def _on_accepted(self, goal_handle) -> None:
        job = PlanJob(goal_handle, goal_handle.publish_feedback)
        with self._lock:
            previous, self._active = self._active, job
            self._jobs[job.goal_id] = job
        if previous is not None:
            previous.request_stop("preempted")
            self._log("info", f"plan goal {previous.goal_id[:8]} preempted by goal {job.goal_id[:8]}")
        goal_handle.execute()

    def _on_cancel(self, goal_handle) -> CancelResponse:
        with self._lock:
            job = self._jobs.get(bytes(goal_handle.goal_id.uuid).hex())
        if job is None or job.future.done():
            return CancelResponse.REJECT
        job.request_stop("canceled")
        return CancelResponse.ACCEPT

    async def _execute(self, goal_handle):
        goal_id = bytes(goal_handle.goal_id.uuid).hex()
        with self._lock:
            job = self._jobs[goal_id]
            thread = threading.Thread(
                target=self._run, args=(job, self._previous_thread), name=f"plan_action_{goal_id[:8]}", daemon=True
            )
            self._previous_thread = thread
        thread.start()
        result = await job.future
        with self._lock:
            self._jobs.pop(goal_id, None)
            if self._active is job:
                self._active = None
        self.last_job = job
        if job.stop_reason == "canceled" and result.error_code == "canceled":
            if goal_handle.is_cancel_requested:
                goal_handle.canceled()
            else:  # the cancel was accepted but the goal is not CANCELING (a race of threads): end it anyway
                goal_handle.abort()
        elif result.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return result

    # ------------------------------------------------------------------ planning thread
    def _run(self, job: PlanJob, wait_for: Optional[threading.Thread]) -> None:
        if wait_for is not None:
            wait_for.join()  # one plan at a time: the preempted one stops within one iteration
        try:
            if job.should_stop():
                raise PlanningCanceledError("before planning")
            result = self._plan_fn(job)
        except PlanningCanceledError as exc:
            reason = job.stop_reason or "canceled"
            detail = "replaced by a newer goal" if reason == "preempted" else "canceled by the client"
            elapsed = time.perf_counter() - job.started_perf
            result = fill_error(PlanTrajectory.Result(), reason, f"{detail}: {exc}", elapsed)
        except Exception as exc:  # noqa: BLE001 - every failure is an answer, the server keeps serving
            code = self._error_code(exc)
            result = fill_error(PlanTrajectory.Result(), code, str(exc), time.perf_counter() - job.started_perf)
            if code == "internal_error":
                self._log("error", f"plan goal {job.goal_id[:8]}: unexpected {type(exc).__name__}: {exc}")
        job.finished_perf = time.perf_counter()
        job.future.set_result(result)
        self._wake.trigger()
        if job.stop_reason == "canceled" and result.error_code == "canceled":
            # logged here, not in the executor: the first log call costs ~20 ms, which would delay the result
            ms = job.stop_latency_s * 1e3
            self._log("info", f"plan goal {job.goal_id[:8]} canceled: planning stopped {ms:.1f} ms after the request")

    # ------------------------------------------------------------------ lifetime
    def destroy(self) -> None:
        """Stop the active plan and destroy the action server."""
        self._closed = True
        with self._lock:
            active, thread = self._active, self._previous_thread
        if active is not None:
            active.request_stop("canceled")
        if thread is not None:
            thread.join(timeout=2.0)
        self._server.destroy()
        self._node.destroy_guard_condition(self._wake)
