"""Planning in a worker process that can be abandoned, killed and restarted.

The planner node never plans in its own process: a native library that loops forever
holding the GIL (python-fcl's degenerate distance cases, a gtsam or pinocchio fault)
would otherwise freeze its executor, its parameter services and its shutdown. A
:class:`PlanWorker` owns one child process holding the
:class:`~manip_planner.planner.Planner` objects and the iSAM2
:class:`~manip_planner.solvers.replanner.Replanner` of the executing trajectory; every call has a
hard deadline, and a worker that misses it is killed (SIGKILL) and replaced at once.

Processes come from a ``forkserver`` that has imported numpy, gtsam, pinocchio and the
planner modules once, so a replacement worker is a fork (a few tens of ms, measured by
``scripts/bench_node.py --worker``), not a fresh interpreter. The worker imports no rclpy;
it dies with the node (its pipe closes, and the kernel kills it when the forkserver goes).

Protocol (pickled tuples over a ``multiprocessing`` pipe): the worker first sends
``("ready", pid)``, then answers each request ``(op, seq, ...)`` with
``("ok", seq, payload, worker_time_s)`` or ``("error", seq, PortableError, worker_time_s)``.
A plan asked with progress also sends ``("progress", seq, ProgressSummary)`` per optimizer
iteration before its answer; the node's stop request of the running plan is a shared
event the worker's :class:`~manip_planner.solvers.progress.PlanMonitor` polls.

Fault injection (a test hook): when the environment variable
``MANIP_PLANNER_WORKER_FAULT`` is ``<kind>@<x>,<y>,<z>`` (several separated by ``;``), a
plan whose goal is that point misbehaves in the worker: ``hold_gil`` (sleeps in native code holding the GIL, as the
python-fcl freeze does), ``busy`` (a pure-Python endless loop), ``crash`` (SIGSEGV) or
``exit`` (the worker exits). Nothing happens without the variable.
"""

from __future__ import annotations

import itertools
import multiprocessing
import os
import signal
import threading
import time
import traceback
from dataclasses import dataclass
from typing import Any, Callable, Dict, Optional, Sequence, Tuple

import numpy as np

from manip_planner.exceptions import ManipPlannerError
from manip_planner.execution import replan_step

__all__ = [
    "PlannerSpec",
    "PlanWorker",
    "PlanningTimeoutError",
    "WorkerCrashedError",
    "StaleReplannerError",
    "PortableError",
    "FAULT_ENV",
]

#: How often a call with a ``should_stop`` polls it while waiting for the worker, s.
STOP_POLL_S = 0.002
#: Environment variable of the fault-injection test hook (see the module docstring).
FAULT_ENV = "MANIP_PLANNER_WORKER_FAULT"
_PRELOAD = ("numpy", "gtsam", "pinocchio", "manip_planner.planner", "manip_planner.solvers.replanner")
_context_lock = threading.Lock()
_context = None
_logged: set = set()  # the worker warnings logged so far (each once per node process)


class PlanningTimeoutError(ManipPlannerError):
    """A plan did not finish within its deadline (the worker was stopped and replaced)."""

    code = "timeout"


class WorkerCrashedError(ManipPlannerError):
    """The worker process died while planning (a native crash); it was replaced."""

    code = "planner_crashed"


class StaleReplannerError(ManipPlannerError):
    """The iSAM2 replanner asked for is gone (its worker was replaced or it was dropped)."""

    code = "replanner_unavailable"


@dataclass(frozen=True)
class PlannerSpec:
    """Everything a worker needs to build a Planner (picklable).

    Attributes
    ----------
    robot : RobotModel
        The robot, with the limits to plan within.
    config : PlannerConfig
    obstacles : tuple
        Box, Sphere, Cylinder objects, base frame, m.
    capsules : tuple
        The arm's collision shapes (LinkCapsule).
    """

    robot: Any
    config: Any
    obstacles: tuple
    capsules: tuple


class PortableError(Exception):
    """An exception raised in the worker, carried to the node with its class and fields.

    :meth:`rebuild` turns it back into an instance of the original
    :mod:`manip_planner.exceptions` class (same ``code``, ``field``, ``reason`` and
    message), or into a :class:`WorkerInternalError` for anything else.
    """

    def __init__(self, module: str, name: str, message: str, attrs: Dict[str, Any], trace: str = ""):
        super().__init__(module, name, message, attrs, trace)
        self.module, self.name, self.message, self.attrs, self.trace = module, name, message, attrs, trace

    @classmethod
    def capture(cls, exc: BaseException) -> PortableError:
        attrs = {}
        for key in ("code", "field", "value", "reason"):
            if key in vars(exc) or (key == "code" and hasattr(exc, "code")):
                value = getattr(exc, key)
                attrs[key] = value if isinstance(value, (str, int, float, bool, type(None))) else repr(value)
        trace = "" if isinstance(exc, ManipPlannerError) else traceback.format_exc()
        return cls(type(exc).__module__, type(exc).__qualname__, str(exc), attrs, trace)

    def rebuild(self) -> BaseException:
        if self.module == "manip_planner.exceptions":
            import manip_planner.exceptions as exceptions

            klass = getattr(exceptions, self.name, None)
            if isinstance(klass, type) and issubclass(klass, ManipPlannerError):
                exc = klass.__new__(klass)
                Exception.__init__(exc, self.message)
                for key, value in self.attrs.items():
                    setattr(exc, key, value)
                return exc
        if self.module == __name__ and self.name in ("StaleReplannerError",):
            return StaleReplannerError(self.message)
        return WorkerInternalError(f"{self.name}: {self.message}", self.trace)


class WorkerInternalError(Exception):
    """A non-manip_planner exception in the worker (a bug or a library failure)."""

    def __init__(self, message: str, trace: str = ""):
        super().__init__(message)
        self.trace = trace


# ---------------------------------------------------------------------- the worker process
def _fault_for(spec: str, goal) -> str:
    """The fault kind of ``goal`` in ``spec`` (``kind@x,y,z[;kind@x,y,z...]``), or ""."""
    for entry in spec.split(";"):
        kind, sep, point = entry.strip().partition("@")
        if not sep:
            continue
        try:
            target = np.array([float(v) for v in point.split(",")])
        except ValueError:
            continue
        if target.shape == (3,) and np.allclose(np.asarray(goal, dtype=float), target, atol=1e-9, rtol=0.0):
            return kind
    return ""


def _inject(kind: str) -> None:
    if kind == "hold_gil":
        import ctypes

        ctypes.PyDLL(None).sleep(1_000_000)  # PyDLL keeps the GIL across the native call
    elif kind == "busy":
        while True:
            pass
    elif kind == "crash":
        os.kill(os.getpid(), signal.SIGSEGV)
    elif kind == "exit":
        os._exit(3)


def _die_with_parent() -> None:
    """Ask the kernel to SIGKILL this process when its parent (the forkserver) exits."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    except Exception:  # noqa: BLE001 - not Linux: the closed pipe still ends the loop
        pass


class _WorkerState:
    """The worker's planners (by spec id) and replanners (by handle)."""

    def __init__(self, fault: str = ""):
        self.fault = fault
        self.specs: Dict[int, PlannerSpec] = {}
        self.planners: Dict[int, Any] = {}
        self.bases: Dict[Any, Any] = {}
        self.replanners: Dict[int, Any] = {}
        self.handles = itertools.count(1)
        self.meshes: Dict[tuple, Any] = {}  # collision geometry by robot, None = cannot be loaded

    def planner(self, spec_id: int, spec: Optional[PlannerSpec]):
        from manip_planner.planner import Planner

        if spec is not None:
            self.specs[spec_id] = spec
            self.planners.pop(spec_id, None)
        planner = self.planners.get(spec_id)
        if planner is None:
            spec = self.specs[spec_id]
            robot = spec.robot
            base_key = (
                hash(getattr(robot, "urdf_xml", "")),
                tuple(robot.joint_names),
                robot.base_frame,
                robot.tool_frame,
                spec.config.manipulability,
                spec.config.lambda_floor,
            )
            base = self.bases.get(base_key)
            if base is None:  # lambda_max from the user cache, estimated and stored once per robot
                from manip_planner.io.lambda_cache import load_or_estimate

                lam = load_or_estimate(robot, spec.config.manipulability)
            else:
                lam = base.lambda_max
            pairs = None
            fitted = None
            if spec.config.self_collision:  # the pair selection, cached across processes
                from manip_planner.io.mesh_capsules import default_fitted_capsules
                from manip_planner.io.self_collision_cache import load_or_select_pairs

                # base links' shapes of an arm without a shipped table (read from the user cache the
                # node's capsules_from_settings filled; its warning was logged there)
                fitted = default_fitted_capsules(robot)[0]
                pairs = load_or_select_pairs(robot, spec.capsules, fitted=fitted)
            from manip_planner.io.collision_meshes import meshes_key

            planner = Planner(
                spec.robot,
                spec.config,
                spec.obstacles,
                spec.capsules,
                lambda_max=lam,
                collision_meshes=self.meshes.get(meshes_key(robot)),
                self_collision_pairs=pairs,
                fitted_capsules=fitted,
            )
            self.bases.setdefault(base_key, planner)
            self.planners[spec_id] = planner
            if len(self.planners) > 8:  # keep the cache small: drop the oldest
                oldest = next(iter(self.planners))
                if oldest != spec_id:
                    self.planners.pop(oldest)
        return planner

    def plan(
        self, spec_id, spec, request, sample_dt, keep, progress=False, limits=None, conn=None, seq=None, cancel=None
    ):
        """``(result, handle, checked)``: ``checked`` is :func:`_executable` of the result with
        ``limits`` (None when not asked)."""
        result, handle = self._plan(spec_id, spec, request, sample_dt, keep, progress, conn, seq, cancel)
        return _shippable(result), handle, _executable(result, limits)

    def _plan(self, spec_id, spec, request, sample_dt, keep, progress, conn, seq, cancel):
        _inject(_fault_for(self.fault, request.goal_position))
        planner = self.planner(spec_id, spec)
        try:
            return self._plan_with(planner, request, sample_dt, keep, progress, conn, seq, cancel)
        except ManipPlannerError as exc:  # a start refused on its capsules: decided on the meshes
            retry = self._mesh_planner(spec_id, planner, exc, conn, seq)
            if retry is None:
                raise
        return self._plan_with(retry, request, sample_dt, keep, progress, conn, seq, cancel)

    def _mesh_planner(self, spec_id, planner, exc, conn, seq):
        """The planner of ``spec_id`` with the collision meshes, loaded once per robot (METHOD.md
        section 26), when ``exc`` refused a start on its capsules alone; else None. A URDF whose
        meshes cannot be loaded keeps the capsule decision, with one warning to the node."""
        from manip_planner.exceptions import StartInSelfCollisionError
        from manip_planner.io.collision_meshes import mesh_retry_planner, meshes_key

        if not isinstance(exc, StartInSelfCollisionError) or planner.collision_meshes is not None:
            return None
        key = meshes_key(planner.robot)
        if key in self.meshes and self.meshes[key] is None:
            return None
        retry, warning = mesh_retry_planner(planner, exc, self.meshes.get(key))
        self.meshes[key] = None if retry is None else retry.collision_meshes
        if warning is not None and conn is not None:
            conn.send(("log", seq, "warn", f"collision meshes: {warning}"))
        if retry is not None:
            self.planners[spec_id] = retry
        return retry

    def _plan_with(self, planner, request, sample_dt, keep, progress, conn, seq, cancel):
        from manip_planner.solvers.progress import monitoring
        from manip_planner.solvers.replanner import Replanner

        with monitoring(_plan_monitor(planner, progress, conn, seq, cancel)):
            if not keep:
                return planner.plan(request, sample_dt=sample_dt), None
            try:
                rp = Replanner(planner, request, sample_dt=sample_dt)
            except ManipPlannerError:
                raise
            except Exception as exc:  # noqa: BLE001 - iSAM2 unavailable: a batch plan without live replanning
                result = planner.plan(request, sample_dt=sample_dt)
                return result, ("unavailable", f"{type(exc).__name__}: {_first_line(exc)}")
        self.replanners.clear()  # only the executing trajectory's replanner is kept
        handle = next(self.handles)
        self.replanners[handle] = rp
        return rp.result, handle

    def replan(self, handle, t, q, qd, goal, sample_dt, goal_rotation=None, obstacle_ops=(), limits=None):
        """iSAM2 update pinning the support at execution time ``t`` to ``(q, qd)``.

        ``goal_rotation`` (3, 3) or None is the goal orientation; ``obstacle_ops`` are
        ``("add", obstacle)`` / ``("remove", name)`` changes of the live graph's obstacles.
        Returns None when ``t`` is past the last interval (nothing left to replan), else
        ``(result, sampled from t_k, k, t_k, duration)``, plus the limit check of ``sampled``
        (:func:`_executable`, None for a failed update) when ``limits`` are given.
        """
        payload = self._replan(handle, t, q, qd, goal, sample_dt, goal_rotation, obstacle_ops)
        if payload is None or limits is None:
            return payload
        result, sampled = payload[0], payload[1]
        checked = None
        if sampled is not None and result.success:
            from manip_planner.trajectory.limit_check import check_executable

            checked = check_executable(sampled, limits)
        return payload + (checked,)

    def _replan(self, handle, t, q, qd, goal, sample_dt, goal_rotation, obstacle_ops):
        _inject(_fault_for(self.fault, goal))
        rp = self.replanners.get(handle)
        if rp is None:
            raise StaleReplannerError(f"replanner {handle} is gone")
        try:
            payload = replan_step(rp, t, q, qd, goal, sample_dt, goal_rotation=goal_rotation, ops=obstacle_ops)
        except Exception:
            self.replanners.pop(handle, None)  # no longer the executing trajectory
            raise
        if payload is not None and payload[1] is None:
            self.replanners.pop(handle, None)
        if payload is None:
            return None
        return (_shippable(payload[0]),) + tuple(payload[1:])


def _shippable(result):
    """``result`` without its factor graph (gtsam objects do not pickle; dropping it up front
    saves a failed pickling attempt per reply)."""
    if getattr(result, "graph", None) is None:
        return result
    import copy

    light = copy.copy(result)
    object.__setattr__(light, "graph", None)
    return light


def _executable(result, limits):
    """The one limit check of what the controller would receive, run here so that the node only
    writes arrays into a message: :func:`~manip_planner.trajectory.limit_check.check_executable`
    with ``limits`` for a successful plan, inspection points (no check) for a failed one;
    None without ``limits``."""
    if limits is None:
        return None
    from manip_planner.trajectory.limit_check import check_executable

    return check_executable(result.sampled, limits if result.success else None)


def _plan_monitor(planner, progress: bool, conn, seq, cancel):
    """The plan monitor of one request: progress reports ``("progress", seq, ProgressSummary)`` on
    ``conn`` (when asked for) and the node's stop request (``cancel``, a shared event)."""
    from manip_planner.solvers.progress import PlanMonitor, summary_monitor

    should_stop = cancel.is_set if cancel is not None else None
    if progress and conn is not None:
        return summary_monitor(planner, lambda summary: conn.send(("progress", seq, summary)), should_stop)
    return PlanMonitor(should_stop=should_stop) if should_stop is not None else None


def _serve(conn, fault: str = "", cancel=None) -> None:
    """The worker's loop: answer requests until the pipe closes or ``("stop",)`` arrives."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C stops the node, which stops us
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent()
    state = _WorkerState(fault)
    conn.send(("ready", os.getpid()))
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        op = message[0]
        if op == "stop":
            return
        seq = message[1]
        t0 = time.perf_counter()
        try:
            if op == "plan":
                payload = state.plan(*message[2:], conn=conn, seq=seq, cancel=cancel)
            elif op == "replan":
                payload = state.replan(*message[2:])
            elif op == "check":
                payload = float(state.planner(*message[2:]).lambda_max)
            elif op == "drop":
                state.replanners.pop(message[2], None)
                payload = None
            elif op == "ping":
                payload = os.getpid()
            else:
                raise ValueError(f"unknown worker request {op!r}")
            reply = ("ok", seq, payload, time.perf_counter() - t0)
        except BaseException as exc:  # noqa: BLE001 - every failure is an answer
            reply = ("error", seq, PortableError.capture(exc), time.perf_counter() - t0)
        try:
            conn.send_bytes(_dumps(reply))
        except (EOFError, OSError):
            return


def _dumps(reply) -> bytes:
    """Pickle a reply; fields that cannot cross processes (e.g. a result's gtsam graph) become None."""
    import pickle

    try:
        return pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL)
    except Exception:  # noqa: BLE001 - sanitize below
        pass
    kind, seq, payload, worker_time = reply
    try:
        portable = _portable(payload)
        return pickle.dumps((kind, seq, portable, worker_time), protocol=pickle.HIGHEST_PROTOCOL)
    except Exception as exc:  # noqa: BLE001 - report it instead of dying
        return pickle.dumps(("error", seq, PortableError.capture(exc), worker_time), protocol=pickle.HIGHEST_PROTOCOL)


def _portable(value):
    """``value`` with unpicklable dataclass fields set to None (tuples and lists walked)."""
    import dataclasses
    import pickle

    if isinstance(value, (tuple, list)):
        return type(value)(_portable(v) for v in value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        changes = {}
        for f in dataclasses.fields(value):
            if not f.init:
                continue
            item = getattr(value, f.name)
            try:
                pickle.dumps(item, protocol=pickle.HIGHEST_PROTOCOL)
            except Exception:  # noqa: BLE001
                changes[f.name] = None
        return dataclasses.replace(value, **changes) if changes else value
    return value


def _mp_context():
    global _context
    with _context_lock:
        if _context is None:
            ctx = multiprocessing.get_context("forkserver")
            ctx.set_forkserver_preload(list(_PRELOAD))
            _context = ctx
        return _context


# ---------------------------------------------------------------------- the node's side
class PlanWorker:
    """A planning worker process, used by one thread at a time (calls serialize on a lock).

    Parameters
    ----------
    name : str
        For log lines (``topic``, ``service``).
    log : callable, optional
        ``log(level, text)``, level "info" / "warn" / "error".
    fault : str, optional
        The fault-injection hook (see the module docstring); default the value of
        :data:`FAULT_ENV` in the environment ("" = none).

    Attributes
    ----------
    generation : int
        Incremented each time the process is replaced.
    restarts : int
        Replacements so far (timeouts and crashes).
    last_restart_s : float
        Wall time of the last replacement until the new worker was ready, s (nan before).
    """

    def __init__(self, name: str, log: Optional[Callable[[str, str], None]] = None, fault: Optional[str] = None):
        self.name = name
        self._fault = os.environ.get(FAULT_ENV, "") if fault is None else str(fault)
        self._log = log or (lambda level, text: None)
        self._lock = threading.Lock()
        self._proc = None
        self._conn = None
        self._ready = False
        self._started_perf = 0.0
        self._spec_ids: Dict[Any, int] = {}
        self._known_specs: set = set()
        self._seq = itertools.count(1)
        self._closed = False
        self._pause_lock = threading.Lock()
        self._paused_at: Optional[float] = None
        self._paused_total = 0.0
        self.generation = 0
        self.restarts = 0
        self.last_restart_s = float("nan")
        self.startup_s = float("nan")

    # ------------------------------------------------------------------ process
    def start(self, wait: float = 0.0) -> None:
        """Start the process (idempotent); optionally wait up to ``wait`` s for it to be ready."""
        with self._lock:
            if self._proc is None:
                self._spawn()
            if wait > 0:
                self._wait_ready(time.monotonic() + wait)

    def _spawn(self) -> None:
        ctx = _mp_context()
        parent, child = ctx.Pipe(duplex=True)
        self._cancel = ctx.Event()  # the node's stop request of the running plan (PlanMonitor.should_stop)
        proc = ctx.Process(
            target=_serve,
            args=(child, self._fault, self._cancel),
            name=f"manip_planner_{self.name}_worker",
            daemon=True,
        )
        self._started_perf = time.perf_counter()
        proc.start()
        child.close()
        self._proc, self._conn, self._ready = proc, parent, False
        self._known_specs = set()

    def _wait_ready(self, deadline: float) -> bool:
        while not self._ready:
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not self._conn.poll(remaining):
                return False
            message = self._conn.recv()
            if message[0] == "ready":
                self._ready = True
                elapsed = time.perf_counter() - self._started_perf
                if self.generation == 0:
                    self.startup_s = elapsed
                else:
                    self.last_restart_s = elapsed
        return True

    def _replace(self, why: str) -> None:
        """Kill the process and start another (the caller holds the lock)."""
        self.resume()
        proc, conn = self._proc, self._conn
        if proc is not None:
            try:
                os.kill(proc.pid, signal.SIGKILL)
            except (ProcessLookupError, TypeError):
                pass
            proc.join(timeout=2.0)
            conn.close()
        self._proc = None
        self.generation += 1
        self.restarts += 1
        self._log("warn", f"{self.name} planning worker replaced ({why}); restart #{self.restarts}")
        if not self._closed:
            self._spawn()

    # ------------------------------------------------------------------ yielding
    def pause(self) -> None:
        """Stop the process (SIGSTOP) so that it yields the CPU; a call waiting on it gets its
        deadline extended by the time paused. Idempotent."""
        with self._pause_lock:
            if self._paused_at is not None:
                return
            self._paused_at = time.monotonic()
            self._signal(signal.SIGSTOP)

    def resume(self) -> None:
        """Continue a paused process (SIGCONT). Idempotent."""
        with self._pause_lock:
            if self._paused_at is None:
                return
            self._paused_total += time.monotonic() - self._paused_at
            self._paused_at = None
            self._signal(signal.SIGCONT)

    def _paused_so_far(self) -> float:
        with self._pause_lock:
            now = time.monotonic()
            return self._paused_total + (0.0 if self._paused_at is None else now - self._paused_at)

    def _signal(self, sig) -> None:
        proc = self._proc
        if proc is not None and proc.pid is not None:
            try:
                os.kill(proc.pid, sig)
            except ProcessLookupError:
                pass

    @property
    def pid(self) -> Optional[int]:
        proc = self._proc
        return None if proc is None else proc.pid

    def close(self) -> None:
        """Stop the process (SIGKILL: it holds nothing that needs a clean exit)."""
        self._closed = True
        acquired = self._lock.acquire(timeout=0.5)
        try:
            proc, conn = self._proc, self._conn
            self._proc = None
            if proc is not None:
                try:
                    os.kill(proc.pid, signal.SIGKILL)
                except (ProcessLookupError, TypeError):
                    pass
                proc.join(timeout=2.0)
                conn.close()
        finally:
            if acquired:
                self._lock.release()

    # ------------------------------------------------------------------ calls
    def _call(
        self,
        op: str,
        args,
        deadline: float,
        what: str,
        on_progress: Optional[Callable[[Any], None]] = None,
        should_stop: Optional[Callable[[], bool]] = None,
    ) -> Tuple[Any, float]:
        """Send a request and wait for its answer until ``deadline`` (time.monotonic()).

        ``on_progress(summary)`` receives the worker's progress reports of this request;
        ``should_stop()`` is polled every :data:`STOP_POLL_S` while waiting, and once true
        the worker is asked to stop planning (it answers with PlanningCanceledError).
        Returns ``(payload, worker_time_s)``; raises the worker's exception, or
        :class:`PlanningTimeoutError` / :class:`WorkerCrashedError` after replacing it.
        """
        if not self._lock.acquire(timeout=max(0.0, deadline - time.monotonic())):
            raise PlanningTimeoutError(f"{what}: the {self.name} planning worker stayed busy past the deadline")
        try:
            if self._closed:
                raise WorkerCrashedError(f"{what}: the node is shutting down")
            if self._proc is None:
                self._spawn()
            seq = next(self._seq)
            t_send = time.monotonic()
            if callable(args):
                args = args()
            paused_at_send = self._paused_so_far()
            self._cancel.clear()
            stop_sent = False
            slice_s = STOP_POLL_S if should_stop is not None else 0.25
            try:
                self._conn.send((op, seq) + args)
                while True:
                    extended = deadline + (self._paused_so_far() - paused_at_send)  # paused time does not count
                    remaining = extended - time.monotonic()
                    if self._paused_at is not None:
                        remaining = max(remaining, 0.05)
                    if remaining <= 0 or not self._conn.poll(min(remaining, slice_s)):
                        if should_stop is not None and not stop_sent and should_stop():
                            self._cancel.set()
                            stop_sent = True
                        if time.monotonic() < deadline + (self._paused_so_far() - paused_at_send) or (
                            self._paused_at is not None
                        ):
                            continue
                        waited = time.monotonic() - t_send
                        self._replace(f"{what} still running after {waited:.3f} s")
                        raise PlanningTimeoutError(
                            f"{what} did not finish within its deadline ({waited:.3f} s); "
                            f"the planning worker was stopped and restarted"
                        )
                    message = self._conn.recv()
                    if message[0] == "ready":
                        self._ready = True
                        self.last_restart_s = time.perf_counter() - self._started_perf
                        if self.generation == 0:
                            self.startup_s = self.last_restart_s
                        continue
                    if message[1] != seq:
                        continue
                    if message[0] == "log":  # a worker's warning, logged once per text
                        if message[3] not in _logged:
                            _logged.add(message[3])
                            self._log(message[2], message[3])
                        continue
                    if message[0] == "progress":
                        if on_progress is not None:
                            try:
                                on_progress(message[2])
                            except Exception as exc:  # noqa: BLE001 - a report never fails the plan
                                self._log("warn", f"{self.name} progress callback failed: {exc}")
                        continue
                    break
            except (EOFError, OSError, BrokenPipeError) as exc:
                code = self._proc.exitcode if self._proc is not None else None
                if self._proc is not None:
                    self._proc.join(timeout=1.0)
                    code = self._proc.exitcode
                how = f"signal {signal.Signals(-code).name}" if code is not None and code < 0 else f"exit code {code}"
                self._replace(f"died during {what}: {how}")
                raise WorkerCrashedError(
                    f"{what}: the planning worker died ({how}; {type(exc).__name__}); it was restarted"
                ) from None
            kind, _, payload, worker_time = message
            if kind == "error":
                raise payload.rebuild()
            return payload, float(worker_time)
        finally:
            self._lock.release()

    def _spec_args(self, key, spec: PlannerSpec) -> Tuple[int, Optional[PlannerSpec]]:
        spec_id = self._spec_ids.get(key)
        if spec_id is None:
            spec_id = self._spec_ids[key] = len(self._spec_ids) + 1
        return spec_id, (None if (self.generation, spec_id) in self._known_specs else spec)

    def plan(
        self,
        key,
        spec: PlannerSpec,
        request,
        sample_dt: float,
        keep_replanner: bool,
        deadline: float,
        on_progress: Optional[Callable[[Any], None]] = None,
        should_stop: Optional[Callable[[], bool]] = None,
    ):
        """A batch plan: ``(result, handle, worker_time_s)``.

        ``handle`` (with ``keep_replanner``) names the iSAM2 replanner kept in the worker:
        ``(generation, id)``, or ``("unavailable", reason)`` when iSAM2 could not be built.
        ``on_progress`` receives a :class:`~manip_planner.solvers.progress.ProgressSummary` per
        optimizer iteration; ``should_stop`` (polled) stops the plan cooperatively
        (:class:`~manip_planner.exceptions.PlanningCanceledError`, within one iteration).
        """
        result, handle, worker_time, _ = self._plan(
            key, spec, request, sample_dt, keep_replanner, deadline, on_progress, should_stop, None
        )
        return result, handle, worker_time

    def plan_executable(
        self,
        key,
        spec: PlannerSpec,
        request,
        sample_dt: float,
        keep_replanner: bool,
        deadline: float,
        limits,
        on_progress: Optional[Callable[[Any], None]] = None,
        should_stop: Optional[Callable[[], bool]] = None,
    ):
        """:meth:`plan`, plus the one limit check of what a controller would receive, run in the
        worker: ``(result, handle, worker_time_s, checked)``.

        ``checked`` is :func:`~manip_planner.trajectory.limit_check.check_executable` of
        ``result.sampled`` with ``limits`` (JointLimits with the request's scaling) for a
        successful plan, or inspection points without a check for a failed one (an
        :class:`~manip_planner.trajectory.limit_check.ExecutableCheck`); the node writes its
        points into the message (:func:`manip_planner.msg_adapters.plan_service.executable_message`).
        """
        return self._plan(key, spec, request, sample_dt, keep_replanner, deadline, on_progress, should_stop, limits)

    def _plan(self, key, spec, request, sample_dt, keep_replanner, deadline, on_progress, should_stop, limits):
        sent_as = {}

        def args():
            spec_id, sent = self._spec_args(key, spec)
            sent_as.update(spec_id=spec_id, generation=self.generation)
            return (spec_id, sent, request, float(sample_dt), bool(keep_replanner), on_progress is not None, limits)

        (result, handle, checked), worker_time = self._call(
            "plan", args, deadline, "the plan", on_progress, should_stop
        )
        self._known_specs.add((sent_as["generation"], sent_as["spec_id"]))
        if isinstance(handle, int):
            handle = (sent_as["generation"], handle)
        return result, handle, worker_time, checked

    def replan(
        self,
        handle,
        t: float,
        q,
        qd,
        goal,
        sample_dt: float,
        deadline: float,
        goal_rotation=None,
        obstacle_ops=(),
        limits=None,
    ):
        """An iSAM2 update at execution time ``t`` (s on the replanner's timeline).

        ``goal_rotation`` (3, 3) or None: the goal orientation; ``obstacle_ops``:
        ``("add", obstacle)`` / ``("remove", name)`` changes of the live graph's obstacles.
        Returns ``(payload, worker_time_s)``; payload None when ``t`` is past the last
        interval, else ``(result, sampled or None, k, t_k, duration)``; with ``limits``
        (JointLimits) a sixth item, the worker's
        :func:`~manip_planner.trajectory.limit_check.check_executable` of ``sampled``
        (None for a failed update).
        """
        self._check_handle(handle)
        q = np.asarray(q, dtype=float)
        qd = None if qd is None else np.asarray(qd, dtype=float)
        R = None if goal_rotation is None else np.asarray(goal_rotation, dtype=float)
        goal = np.asarray(goal, dtype=float)
        args = (handle[1], float(t), q, qd, goal, float(sample_dt), R, tuple(obstacle_ops), limits)
        return self._call("replan", args, deadline, "the iSAM2 replan")

    def check(self, key, spec: PlannerSpec, deadline: float) -> float:
        """Build the Planner of ``spec`` in the worker (validation); returns its lambda_max."""

        def args():
            spec_id, sent = self._spec_args(key, spec)
            return (spec_id, spec)

        payload, _ = self._call("check", args, deadline, "building the planner")
        return payload

    def ping(self, deadline: float) -> float:
        """Round-trip time of an empty request, s (waits for a starting worker)."""
        t0 = time.perf_counter()
        self._call("ping", (), deadline, "ping")
        return time.perf_counter() - t0

    def _check_handle(self, handle) -> None:
        if not (isinstance(handle, tuple) and len(handle) == 2 and handle[0] == self.generation):
            raise StaleReplannerError(f"the iSAM2 replanner {handle} belongs to a replaced {self.name} worker")


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def spec_of(robot, config, obstacles: Sequence, capsules: Sequence) -> PlannerSpec:
    """A :class:`PlannerSpec` (tuples for the sequences)."""
    return PlannerSpec(robot, config, tuple(obstacles), tuple(capsules))
