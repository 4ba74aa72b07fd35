"""The planning decisions of the planner node, without ROS: shared by the node and replay.

:class:`ExecutionTimeline` knows which trajectory the controller executes (as far as the
planner knows: it runs by elapsed time from its publication) and decides, for each goal:

* whether its start state is usable (:func:`check_state_age`: the freshness rule);
* whether the goal is replanned incrementally on the executing trajectory's iSAM2 graph
  (the support at the current execution time pinned to the measured state) or planned in
  batch from the measured state (:meth:`ExecutionTimeline.plan_goal`);
* what becomes the executing trajectory once a plan is sent (:meth:`ExecutionTimeline.commit`),
  and what a runtime obstacle change replans (:meth:`ExecutionTimeline.obstacle_replan_goal`).

The planning itself is done by a :class:`PlanBackend`: the node's planning worker processes,
or replay's in-process :class:`LocalBackend`. Time is always passed in (``now_ns``, the
caller's clock: the node's ROS clock, the bag's log times in replay), so replay takes the
node's decisions by construction. No rclpy, no messages, no files.

Conventions: times in ns (int) on the caller's clock; execution times ``t`` in s on the
executing trajectory's timeline (t = 0 is its first support); joint values in rad, rad/s;
goals ``(position (3,) m, rotation (3, 3) or None)`` in the base frame.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, Optional, Protocol, Sequence, Tuple

import numpy as np

from manip_planner.exceptions import FutureStampError, ManipPlannerError, StaleJointStateError
from manip_planner.problem import PlanRequest

__all__ = [
    "ReplanPolicy",
    "Execution",
    "GoalPlan",
    "PlanBackend",
    "LocalBackend",
    "ExecutionTimeline",
    "check_state_age",
    "state_age",
    "obstacle_ops",
    "replan_step",
    "is_live_handle",
]


_ANY = object()  # commit(expected=...) default: a GoalPlan's based_on, else never superseded


@dataclass(frozen=True)
class ReplanPolicy:
    """When an executing trajectory is replanned incrementally.

    Attributes
    ----------
    replan_during_execution : bool
        False: every goal is planned in batch.
    replan_max_state_age : float
        s; an older joint state is not pinned into the executing trajectory (the goal is
        planned in batch from it instead).
    sample_dt : float
        Period of the sent trajectory's points, s.
    """

    replan_during_execution: bool = True
    replan_max_state_age: float = 0.03
    sample_dt: float = 0.01

    @classmethod
    def of(cls, settings) -> ReplanPolicy:
        """The policy of a settings object with these attribute names (e.g. ``NodeSettings``)."""
        return cls(
            bool(settings.replan_during_execution), float(settings.replan_max_state_age), float(settings.sample_dt)
        )


def state_age(stamp_ns: int, received_ns: int, now_ns: int) -> float:
    """Age of a joint state at ``now_ns``, s: from its stamp, or its receive time when the stamp is 0."""
    reference = int(stamp_ns) if int(stamp_ns) > 0 else int(received_ns)
    return (int(now_ns) - reference) * 1e-9


def check_state_age(age_s: float, timeout_s: float, future_tolerance_s: float, source: str, field: str) -> float:
    """The freshness rule of a start state; returns ``age_s``.

    Parameters
    ----------
    age_s : float
        s (negative: stamped in the future).
    timeout_s : float
        s; older states are refused (0 = never stale).
    future_tolerance_s : float
        s; states stamped further ahead are refused.
    source, field : str
        Named in the error (topic, message field).

    Raises
    ------
    FutureStampError
        Code ``invalid_joint_state``.
    StaleJointStateError
        Code ``stale_joint_state``.
    """
    if -age_s > future_tolerance_s:
        raise FutureStampError(source, field, -age_s, future_tolerance_s)
    if timeout_s > 0 and age_s > timeout_s:
        raise StaleJointStateError(source, age_s, timeout_s)
    return float(age_s)


def obstacle_ops(before, after) -> Tuple[tuple, ...]:
    """``("remove", name)`` then ``("add", obstacle)`` operations turning the set ``before`` into ``after``.

    Both are sequences of named obstacles; an obstacle of the same name that changed is
    removed and added again.
    """
    old = {o.name: o for o in before}
    new = {o.name: o for o in after}
    removed = sorted(n for n in old if n not in new or new[n] != old[n])
    added = sorted(n for n in new if n not in old or new[n] != old[n])
    return tuple(("remove", n) for n in removed) + tuple(("add", new[n]) for n in added)


def is_live_handle(handle) -> bool:
    """True when ``handle`` names a kept iSAM2 replanner (not None, not ``("unavailable", why)``)."""
    if handle is None:
        return False
    if isinstance(handle, tuple):
        return bool(handle) and handle[0] != "unavailable"
    return True


def replan_step(rp, t: float, q, qd, goal, sample_dt: float, goal_rotation=None, ops=()):
    """One iSAM2 update of the Replanner ``rp`` at execution time ``t`` (s).

    The support k with t_k >= t is pinned to ``(q, qd)``, the obstacle ``ops`` applied
    (:func:`obstacle_ops`), the goal moved, and iSAM2 re-solves.

    Returns
    -------
    None when ``t`` is past the last interval (nothing left to replan), else
    ``(result, sampled from t_k or None when the update failed, k, t_k, duration)``.

    Raises
    ------
    Exception
        Whatever the update raises; ``rp`` is then no longer the executing trajectory.
    """
    k = rp.support_index_at(max(float(t), 0.0))
    if float(t) >= float(rp.times[-1]) or k >= rp.config.n_support:
        return None
    rp.fix_state(k, q, qd)
    for op, arg in ops:
        rp.add_obstacle(arg) if op == "add" else rp.remove_obstacle(arg)
    rp.move_goal(goal, goal_rotation)
    result = rp.update()
    t_k = float(rp.times[k])
    if not result.success:
        return result, None, k, t_k, float(rp.times[-1])
    return result, rp.planner.sample(result.trajectory, sample_dt, t_start=t_k), k, t_k, float(rp.times[-1])


class PlanBackend(Protocol):
    """Where plans are computed (the node's worker processes, or :class:`LocalBackend`)."""

    def plan(self, request: PlanRequest, keep: bool, deadline: float) -> Tuple[Any, Any, float]:
        """A batch plan: ``(result, handle or None, worker time s)``; ``keep``: keep its iSAM2 replanner."""

    def replan(self, handle, t: float, q, qd, goal, rotation, ops, sample_dt: float, deadline: float):
        """An iSAM2 update on ``handle``: ``(payload of :func:`replan_step`, worker time s)``."""


class LocalBackend:
    """A :class:`PlanBackend` in the calling process: a Planner, and the kept Replanner as the handle.

    Parameters
    ----------
    planner : manip_planner.planner.Planner
    sample_dt : float
        s.
    """

    def __init__(self, planner, sample_dt: float):
        self.planner = planner
        self.sample_dt = float(sample_dt)

    def plan(self, request: PlanRequest, keep: bool, deadline: float = float("inf")):
        from manip_planner.solvers.replanner import Replanner

        t0 = time.perf_counter()
        if keep:
            try:
                rp = Replanner(self.planner, request, sample_dt=self.sample_dt)
                return rp.result, rp, time.perf_counter() - t0
            except ManipPlannerError:
                raise
            except Exception as exc:  # noqa: BLE001 - iSAM2 unavailable: a batch plan, as the node does
                result = self.planner.plan(request, sample_dt=self.sample_dt)
                return result, ("unavailable", f"{type(exc).__name__}: {exc}"), time.perf_counter() - t0
        return self.planner.plan(request, sample_dt=self.sample_dt), None, time.perf_counter() - t0

    def replan(self, handle, t, q, qd, goal, rotation, ops, sample_dt, deadline=float("inf")):
        t0 = time.perf_counter()
        payload = replan_step(handle, t, q, qd, goal, sample_dt, goal_rotation=rotation, ops=ops)
        return payload, time.perf_counter() - t0


@dataclass
class Execution:
    """The trajectory the controller executes (as far as the planner knows).

    Attributes
    ----------
    backend : PlanBackend
        Holds its iSAM2 replanner under ``handle`` (None, or ``("unavailable", why)``: none).
    handle : Any
    t0_ns : int
        Caller-clock time of t = 0 of its timeline; execution time t = (now - t0_ns) / 1e9 s.
    duration : float
        s; it executes until t = duration.
    planner_key : tuple
        What its planner was built from (a live graph is reused only by an equal key).
    generation : int
        Counts the executions of a timeline.
    obstacles : tuple
        The obstacles in its graph (the runtime changes since are applied on a replan).
    goal : tuple or None
        ``(position (3,), rotation (3, 3) or None)``, base frame.
    """

    backend: Any
    handle: Any
    t0_ns: int
    duration: float
    planner_key: tuple
    generation: int
    obstacles: tuple = ()
    goal: Any = None

    def time_at(self, now_ns: int) -> float:
        """Execution time at ``now_ns``, s."""
        return (int(now_ns) - self.t0_ns) * 1e-9

    def running(self, now_ns: int) -> bool:
        """True while the trajectory executes at ``now_ns``."""
        return self.time_at(now_ns) < self.duration


@dataclass
class GoalPlan:
    """The outcome of :meth:`ExecutionTimeline.plan_goal`.

    Attributes
    ----------
    result : PlanResult
    sampled : SampledTrajectory or None
        What to send: from t_k on for an iSAM2 replan.
    t_k : float
        s; the sent trajectory starts at this time of the plan's timeline (0 for batch).
    backend, handle :
        Where its iSAM2 replanner lives (for :meth:`ExecutionTimeline.commit`).
    method : str
        ``isam2`` or ``batch``.
    based_on : Execution or None
        The execution it was planned against (:meth:`ExecutionTimeline.commit` refuses it
        when another plan took over meanwhile).
    info : dict
        Diagnostics values (``isam2_status``/``isam2_message`` saying why not iSAM2,
        ``t_exec_s``, ``fixed_index``, ``t_fixed_s``, ``duration_s``, ``n_support``, times).
    """

    result: Any
    sampled: Any
    t_k: float
    backend: Any
    handle: Any
    method: str
    based_on: Optional[Execution]
    info: Dict[str, Any] = field(default_factory=dict)


class ExecutionTimeline:
    """The executing trajectory and the replan-or-batch decision (thread-safe).

    Committing a plan (:meth:`commit`) makes it the executing trajectory; planning against
    an execution that was replaced meanwhile is detected there (the caller plans again).
    """

    def __init__(self):
        self._lock = threading.Lock()
        self._execution: Optional[Execution] = None
        self._generation = 0

    @property
    def current(self) -> Optional[Execution]:
        """The latest committed execution (it may have finished), or None."""
        with self._lock:
            return self._execution

    def running(self, now_ns: int) -> Optional[Execution]:
        """The execution running at ``now_ns``, or None."""
        execution = self.current
        return execution if execution is not None and execution.running(now_ns) else None

    def obstacle_replan_goal(self, now_ns: int):
        """The goal to replan after a runtime obstacle change: the running execution's, or None."""
        execution = self.running(now_ns)
        return None if execution is None else execution.goal

    def replan_decision(
        self, execution: Optional[Execution], now_ns: int, age_s: float, planner_key: tuple, policy: ReplanPolicy
    ) -> Tuple[Optional[float], Dict[str, Any]]:
        """``(t_exec or None, info)``: the execution time to replan at, or None for a batch plan.

        iSAM2 replans the executing trajectory when it runs at ``now_ns``, has a live
        graph of the same planner (``planner_key``), replanning is on and the state is
        fresh (``age_s <= replan_max_state_age``). ``info`` says why not, when relevant.
        """
        info: Dict[str, Any] = {}
        if (
            execution is None
            or not is_live_handle(execution.handle)
            or not policy.replan_during_execution
            or execution.planner_key != planner_key
        ):
            return None, info
        t_exec = execution.time_at(now_ns)
        if t_exec >= execution.duration:
            return None, info
        if age_s > policy.replan_max_state_age:
            info["isam2_status"] = "stale_state"
            info["isam2_message"] = (
                f"the joint state is {age_s:.3f} s old, older than replan_max_state_age="
                f"{policy.replan_max_state_age} s: planned in batch from it instead"
            )
            return None, info
        info["t_exec_s"] = t_exec
        return t_exec, info

    def plan_goal(
        self,
        batch_backend: PlanBackend,
        q,
        qd,
        goal: Tuple[Any, Any],
        age_s: float,
        now_ns: int,
        planner_key: tuple,
        obstacles: Sequence,
        policy: ReplanPolicy,
        deadline: float,
        request_options: Optional[Dict[str, Any]] = None,
        limit_violation: Optional[Callable[[Any], Optional[str]]] = None,
        timeout_errors: tuple = (),
        info: Optional[Dict[str, Any]] = None,
    ) -> GoalPlan:
        """Plan a goal from the measured state ``(q, qd)``: iSAM2 on the executing trajectory, else batch.

        Parameters
        ----------
        batch_backend : PlanBackend
            Plans in batch (and keeps the new plan's replanner for later replans).
        goal : tuple
            ``(position (3,), rotation (3, 3) or None)``, base frame.
        age_s : float
            Age of the measured state, s.
        now_ns : int
            Caller-clock time of the decision.
        planner_key, obstacles :
            The current planner's key and obstacles (static + runtime).
        deadline : float
            ``time.monotonic()`` deadline handed to the backend.
        request_options : dict, optional
            Extra :class:`~manip_planner.problem.PlanRequest` fields of the batch plan.
        limit_violation : callable, optional
            ``sampled -> str or None``: an iSAM2 result that leaves a limit falls back to batch.
        timeout_errors : tuple of exception types
            Raised on by an iSAM2 replan: the deadline is spent, no batch plan follows.
        info : dict, optional
            Filled with the diagnostics values (and returned as :attr:`GoalPlan.info`); the
            caller keeps what was found also when planning raises (e.g. why iSAM2 failed
            before a batch plan timed out).
        """
        execution = self.current
        goal_position, rotation = goal
        t_exec, found = self.replan_decision(execution, now_ns, age_s, planner_key, policy)
        info = {} if info is None else info
        info.update(found)
        if t_exec is not None:
            plan = self._replan(
                execution, t_exec, q, qd, goal, obstacles, policy, deadline, info, limit_violation, timeout_errors
            )
            if plan is not None:
                return plan
        options = dict(request_options or {})
        request = PlanRequest(
            start_q=np.asarray(q, dtype=float),
            start_qd=None if qd is None else np.asarray(qd, dtype=float),
            goal_position=np.asarray(goal_position, dtype=float),
            goal_rotation=rotation,
            **options,
        )
        result, handle, worker_time = batch_backend.plan(request, True, deadline)
        info["worker_time_s"] = worker_time
        info.update(duration_s=float(result.trajectory.duration), n_support=result.trajectory.n_support)
        if not is_live_handle(handle):
            info["isam2_status"] = "unavailable"
        return GoalPlan(result, result.sampled, 0.0, batch_backend, handle, "batch", execution, info)

    def _replan(
        self, execution, t_exec, q, qd, goal, obstacles, policy, deadline, info, limit_violation, timeout_errors
    ):
        """The iSAM2 attempt of :meth:`plan_goal`: a GoalPlan, or None (``info`` says why) for batch."""
        t_isam2 = time.perf_counter()
        try:
            ops = obstacle_ops(execution.obstacles, obstacles)
            if ops:
                info["isam2_obstacle_changes"] = len(ops)
            payload, worker_time = execution.backend.replan(
                execution.handle, t_exec, q, qd, goal[0], goal[1], ops, policy.sample_dt, deadline
            )
            info["isam2_time_s"] = time.perf_counter() - t_isam2
            info["worker_time_s"] = worker_time
            if payload is not None:
                result, sampled, k, t_k, duration = payload
                info.update(fixed_index=k, t_fixed_s=t_k)
                if result.success:
                    violation = None if limit_violation is None else limit_violation(sampled)
                    if violation is None:
                        info.update(duration_s=duration, n_support=result.trajectory.n_support)
                        return GoalPlan(
                            result, sampled, t_k, execution.backend, execution.handle, "isam2", execution, info
                        )
                    info["isam2_status"] = "invalid_trajectory"
                    info["isam2_message"] = violation
                else:
                    info["isam2_status"] = result.status.value
                    info["isam2_message"] = result.message
        except timeout_errors:
            raise  # the deadline is spent: no batch plan after it
        except Exception as exc:  # noqa: BLE001 - bad input or a numerical failure of iSAM2
            info["isam2_status"] = "error"
            info["isam2_message"] = f"{type(exc).__name__}: {exc}"
        self.invalidate(execution)  # the incremental graph is no longer the executing trajectory
        for name in ("fixed_index", "t_fixed_s"):
            info.pop(name, None)
        return None

    def invalidate(self, execution: Execution) -> None:
        """Drop ``execution``'s live graph (later goals are planned in batch) if it is still the current one."""
        with self._lock:
            if self._execution is execution:
                execution.handle = None

    def commit(
        self,
        plan_or_result,
        publish_ns: int,
        planner_key: tuple,
        obstacles: Sequence,
        goal,
        send: Optional[Callable[[], None]] = None,
        *,
        backend=None,
        handle=None,
        t_k: float = 0.0,
        expected: Any = _ANY,
        duration: Optional[float] = None,
    ) -> Optional[Execution]:
        """Make a sent plan the executing trajectory; returns it, or None when superseded.

        Parameters
        ----------
        plan_or_result : GoalPlan or PlanResult
            A :class:`GoalPlan` (its backend, handle, t_k and ``based_on`` apply) or a
            plain result with ``backend``/``handle``/``t_k`` given (the service path).
        publish_ns : int
            Caller-clock time it is sent (or a callable returning it, read after ``send``).
        send : callable, optional
            Sends the trajectory; called under the timeline's lock, only when not superseded.
        expected : Execution or None
            The execution the plan was made against; another one in place means a plan
            took over meanwhile: nothing is sent or committed. Default: a GoalPlan's
            ``based_on``; for a plain result, never superseded.
        duration : float, optional
            s; default the plan's timeline end.
        """
        if isinstance(plan_or_result, GoalPlan):
            plan = plan_or_result
            result, backend, handle, t_k = plan.result, plan.backend, plan.handle, plan.t_k
            if expected is _ANY:
                expected = plan.based_on
        else:
            result = plan_or_result
        if duration is None:
            duration = float(result.trajectory.times[-1])
        with self._lock:
            if expected is not _ANY and self._execution is not expected:
                return None
            if send is not None:
                send()
            now_ns = publish_ns() if callable(publish_ns) else int(publish_ns)
            self._generation += 1
            self._execution = Execution(
                backend,
                handle,
                now_ns - int(round(t_k * 1e9)),
                float(duration),
                planner_key,
                self._generation,
                obstacles=tuple(obstacles),
                goal=goal,
            )
            return self._execution
