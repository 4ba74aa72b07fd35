"""Watching a plan while it runs: per-iteration progress and a cooperative stop request.

A :class:`PlanMonitor` carries two optional callables, ``should_stop()`` and
``on_iteration(info)``. It is installed for the calling thread (a ``contextvars``
variable) by :func:`monitoring`, around any planner call::

    monitor = PlanMonitor(should_stop=cancel_event.is_set, on_iteration=print)
    with monitoring(monitor):
        result = planner.plan(request)      # raises PlanningCanceledError once stopped

so that the planner's signatures stay unchanged and the solver loops only call the
two module functions below, which do nothing when no monitor is installed:

* :func:`check_stop` (planner validation and initialization, each continuation stage,
  each Levenberg-Marquardt iteration and each damped trial step of
  :func:`~manip_planner.solvers.chain_lm.optimize_chain`) raises
  :class:`~manip_planner.exceptions.PlanningCanceledError` when ``should_stop()`` is
  true: a stop takes effect within one linearization or one trial step (a few ms);
* :func:`iteration_done` (each accepted optimizer iteration; gtsam's own optimizers,
  ``solver`` ``gn`` / ``dogleg``, report once per continuation stage) calls
  ``on_iteration`` with an :class:`IterationInfo`;
* :func:`begin_stage` names the current continuation stage.

Exceptions raised by ``on_iteration`` never stop the plan: the first one is kept in
:attr:`PlanMonitor.callback_error`.
"""

from __future__ import annotations

import contextlib
import contextvars
import time
from dataclasses import dataclass
from typing import Callable, Iterator, Optional

import numpy as np

from manip_planner.exceptions import PlanningCanceledError

__all__ = [
    "IterationInfo",
    "ProgressSummary",
    "PlanMonitor",
    "summary_monitor",
    "monitoring",
    "check_stop",
    "iteration_done",
    "begin_stage",
    "current",
]


@dataclass(frozen=True)
class IterationInfo:
    """The optimizer's state after one accepted iteration.

    Attributes
    ----------
    stage : str
        The continuation stage (e.g. ``"sigma_S=0.01"``).
    iteration : int
        Iterations of this plan so far, over all stages (>= 1).
    cost : float
        Factor-graph error at the iterate, 0.5 * sum of squared whitened residuals.
    states : np.ndarray
        Shape (N+1, 2n): the iterate's support states ``[q_i; qd_i]`` (rad, rad/s), read-only.
    elapsed_s : float
        Wall time since the monitor was installed, s.
    """

    stage: str
    iteration: int
    cost: float
    states: np.ndarray
    elapsed_s: float


class PlanMonitor:
    """Stop request and progress callback of one plan.

    Parameters
    ----------
    should_stop : callable, optional
        ``should_stop() -> bool``, polled often (keep it cheap: e.g. ``threading.Event.is_set``).
    on_iteration : callable, optional
        ``on_iteration(info: IterationInfo)``, called in the planning thread.

    Attributes
    ----------
    iterations : int
        Iterations reported so far.
    stage : str
        The current stage name.
    callback_error : Exception or None
        The first exception ``on_iteration`` raised (it does not stop the plan).
    """

    def __init__(
        self,
        should_stop: Optional[Callable[[], bool]] = None,
        on_iteration: Optional[Callable[[IterationInfo], None]] = None,
    ):
        self._should_stop = should_stop
        self._on_iteration = on_iteration
        self.iterations = 0
        self.stage = ""
        self.callback_error: Optional[Exception] = None
        self._t0 = time.perf_counter()

    def stop_requested(self) -> bool:
        """The value of ``should_stop()`` (False without one)."""
        return bool(self._should_stop()) if self._should_stop is not None else False

    def _iteration(self, cost: float, states, count: int) -> None:
        self.iterations += max(int(count), 1)
        if self._on_iteration is None:
            return
        X = np.array(states, dtype=float)
        X.setflags(write=False)
        info = IterationInfo(self.stage, self.iterations, float(cost), X, time.perf_counter() - self._t0)
        try:
            self._on_iteration(info)
        except Exception as exc:  # noqa: BLE001 - progress reporting never stops a plan
            if self.callback_error is None:
                self.callback_error = exc


@dataclass(frozen=True)
class ProgressSummary:
    """What a progress report (e.g. action feedback) carries about one iteration (picklable, small).

    Attributes
    ----------
    stage : str
    iteration : int
        Iterations so far (0 = before the first).
    cost : float
        Graph error of the iterate (nan before the first iteration).
    mean_manipulability, min_manipulability : float
        Over the iterate's support configurations q_0 .. q_N (nan before the first iteration).
    elapsed_s : float
        s since the monitor was installed.
    """

    stage: str
    iteration: int
    cost: float
    mean_manipulability: float
    min_manipulability: float
    elapsed_s: float


def summary_monitor(
    planner, emit: Callable[[ProgressSummary], None], should_stop: Optional[Callable[[], bool]] = None
) -> PlanMonitor:
    """A monitor that turns each iteration of ``planner``'s plans into a :class:`ProgressSummary` for ``emit``.

    The manipulability of the support configurations is computed with the planner's
    :class:`~manip_planner.kinematics.manipulability.ManipulabilityModel` on a work buffer of the
    monitor's own (N+1 evaluations per iteration, well under a millisecond for a 6-DOF arm).
    """
    data = planner.robot.create_data()
    n = planner.robot.n_dof

    def on_iteration(info: IterationInfo) -> None:
        lam = planner.manipulability.values(data, info.states[:, :n])
        emit(
            ProgressSummary(
                info.stage, info.iteration, info.cost, float(np.mean(lam)), float(np.min(lam)), info.elapsed_s
            )
        )

    return PlanMonitor(should_stop=should_stop, on_iteration=on_iteration)


_CURRENT: contextvars.ContextVar[Optional[PlanMonitor]] = contextvars.ContextVar("manip_planner_monitor", default=None)


@contextlib.contextmanager
def monitoring(monitor: Optional[PlanMonitor]) -> Iterator[Optional[PlanMonitor]]:
    """Install ``monitor`` for the planner calls of this thread inside the ``with`` block (None = none)."""
    token = _CURRENT.set(monitor)
    try:
        yield monitor
    finally:
        _CURRENT.reset(token)


def current() -> Optional[PlanMonitor]:
    """The monitor installed for this thread, or None."""
    return _CURRENT.get()


def check_stop(where: str) -> None:
    """Raise :class:`PlanningCanceledError` (naming ``where``) when the installed monitor asks to stop."""
    monitor = _CURRENT.get()
    if monitor is not None and monitor.stop_requested():
        raise PlanningCanceledError(f"{where}, after {monitor.iterations} optimizer iterations")


def iteration_done(cost: float, states, count: int = 1) -> None:
    """Report ``count`` accepted iterations ending at ``states`` (N+1, 2n) with graph error ``cost``."""
    monitor = _CURRENT.get()
    if monitor is not None:
        monitor._iteration(cost, states, count)


def begin_stage(name: str) -> None:
    """Name the stage the next iterations belong to, and check for a stop."""
    monitor = _CURRENT.get()
    if monitor is not None:
        monitor.stage = str(name)
    check_stop(f"stage {name}")
