r"""Execution monitoring: does the arm follow the trajectory it was sent? (METHOD.md section 21)

A ROS-free check of measured joint states against the trajectory a controller was given,
used by the node for every trajectory it sends (through ``FollowJointTrajectory`` or the
``JointTrajectory`` topic alike). Times are seconds since the trajectory's start, positions
rad, in the trajectory's joint order.

The expected motion is the curve the controller interpolates: the cubic Hermite curve
through the points' positions and velocities (:class:`~manip_planner.trajectory.hermite.HermiteSpline`,
the curve :mod:`manip_planner.trajectory.limit_check` checks), ``q_ref(t)``, held at the last
point after its end time ``T``. Each measurement ``(t, q, qd)`` is judged, in this order:

``stalled`` (not moving)
    while ``t <= T``: over the last ``stall_window`` s the measured positions moved less
    than ``stall_motion`` rad (largest joint) although ``q_ref`` moved at least
    ``stall_ratio`` times that much. Catches an arm that does not start or stops early
    before the error reaches the path tolerance.
``tracking_error``
    while ``t <= T``: the error ``e(t) = min over tau in [t - latency_tolerance, t] of
    max_j |q_j - q_ref,j(tau)|`` exceeds ``path_tolerance`` (as joint_trajectory_controller's
    path tolerance, one value for every joint). The window forgives a controller that
    started the trajectory up to ``latency_tolerance`` s after the monitor's time 0 (the
    command's delivery: a trajectory on the topic starts on receipt), never an offset
    the delay cannot explain.
``succeeded``
    at ``t >= T``: ``max_j |q_j - q_j(T)| <= goal_tolerance`` and, when velocities are
    measured, ``max_j |qd_j| <= stopped_velocity``, no later than ``T + goal_time_tolerance``.
``goal_not_reached``
    no measurement met the goal condition by ``T + goal_time_tolerance`` (found by a
    measurement or by :meth:`TrackingMonitor.check` as time passes).
``no_feedback``
    :meth:`TrackingMonitor.check` at time ``t`` finds no measurement for more than
    ``feedback_timeout`` s (none since the start counts from ``t = 0``).

The first terminal outcome is final; later measurements change nothing. Measurements
stamped before the start (``t < 0``) only feed the stall window. The figures of the run
(largest error, its joint and time, final error, lateness) are in :class:`TrackingStatus`.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass, field
from typing import Deque, Optional, Sequence, Tuple

import numpy as np

from manip_planner.exceptions import InvalidInputError
from manip_planner.trajectory.hermite import HermiteSpline
from manip_planner.validation import check_array, check_vector

__all__ = ["TrackingOutcome", "TrackingTolerances", "TrackingStatus", "TrackingMonitor"]

#: Delays tried in ``[0, latency_tolerance]`` (evenly spaced, both ends included).
_LATENCY_SAMPLES = 21


class TrackingOutcome(str, enum.Enum):
    """What the joint states say about an execution."""

    EXECUTING = "executing"
    SUCCEEDED = "succeeded"
    TRACKING_ERROR = "tracking_error"
    STALLED = "stalled"
    GOAL_NOT_REACHED = "goal_not_reached"
    NO_FEEDBACK = "no_feedback"

    @property
    def terminal(self) -> bool:
        """True for every outcome but ``executing``."""
        return self is not TrackingOutcome.EXECUTING


@dataclass(frozen=True)
class TrackingTolerances:
    """Thresholds of :class:`TrackingMonitor` (validated at construction).

    Attributes
    ----------
    path_tolerance : float
        Largest allowed ``|q - q_ref(t)|`` of any joint during the motion, rad (> 0).
    latency_tolerance : float
        How much later than time 0 the controller may have started, s (>= 0; see the
        module docstring).
    goal_tolerance : float
        Largest allowed ``|q - q(T)|`` of any joint at the end, rad (> 0).
    stopped_velocity : float
        Largest measured joint speed counted as stopped at the end, rad/s (> 0; used only
        when velocities are measured).
    goal_time_tolerance : float
        How long after the trajectory's end time the goal may be reached, s (>= 0).
    stall_window : float
        Length of the window over which motion is compared, s (> 0).
    stall_motion : float
        Measured motion below which the arm counts as not moving, rad (> 0).
    stall_ratio : float
        The expected motion over the window must be at least this multiple of
        ``stall_motion`` for a stall to be reported (>= 1).
    feedback_timeout : float
        Longest gap without measurements, s (> 0).
    """

    path_tolerance: float = 0.1
    latency_tolerance: float = 0.1
    goal_tolerance: float = 0.01
    stopped_velocity: float = 0.05
    goal_time_tolerance: float = 0.5
    stall_window: float = 0.5
    stall_motion: float = 1e-3
    stall_ratio: float = 10.0
    feedback_timeout: float = 0.5

    def __post_init__(self):
        positive = ("path_tolerance", "goal_tolerance", "stopped_velocity", "stall_window", "stall_motion")
        for name in positive + ("feedback_timeout",):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise InvalidInputError(name, value, "must be a finite number > 0")
        for name in ("goal_time_tolerance", "latency_tolerance"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise InvalidInputError(name, value, "must be a finite number >= 0 (s)")
        value = self.stall_ratio
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 1):
            raise InvalidInputError("stall_ratio", value, "must be a finite number >= 1")


@dataclass(frozen=True)
class TrackingStatus:
    """The monitor's verdict and figures so far.

    Attributes
    ----------
    outcome : TrackingOutcome
    time : float
        Time of the verdict (of the measurement or check that decided it; the latest one
        while executing), s since the start.
    message : str
        One sentence naming the joint and the figures ("" while executing).
    max_error : float
        Largest error ``e(t)`` (module docstring) over the measurements up to ``T``, rad (0 before any).
    max_error_joint : str
        Its joint ("" before any measurement).
    max_error_time : float
        Its time, s.
    final_error : float
        ``max_j |q_j - q_j(T)|`` of the latest measurement, rad (nan before any).
    lateness : float
        When the goal was reached minus ``T``, s (nan unless succeeded; 0 when reached by ``T``).
    n_measurements : int
        Measurements judged (``t >= 0``).
    """

    outcome: TrackingOutcome
    time: float
    message: str = ""
    max_error: float = 0.0
    max_error_joint: str = ""
    max_error_time: float = 0.0
    final_error: float = float("nan")
    lateness: float = float("nan")
    n_measurements: int = 0


@dataclass
class _Figures:
    max_error: float = 0.0
    max_error_joint: str = ""
    max_error_time: float = 0.0
    final_error: float = float("nan")
    n_measurements: int = 0
    history: Deque[Tuple[float, np.ndarray]] = field(default_factory=deque)


class TrackingMonitor:
    """Judges measured joint states against an expected trajectory (see the module docstring).

    Parameters
    ----------
    times : array_like, shape (K,)
        Point times since the start, s, strictly increasing, ``times[0] >= 0``.
    positions : array_like, shape (K, n)
        Point positions, rad.
    velocities : array_like, shape (K, n), optional
        Point velocities, rad/s; None = piecewise-linear motion.
    joint_names : sequence of str
        The n joints (for messages).
    tolerances : TrackingTolerances, optional
    start : array_like, shape (n,), optional
        Positions when the trajectory starts, rad: when ``times[0] > 0`` the controller moves
        from there to the first point (as ``q_ref`` does then); without it nothing before
        ``times[0]`` is compared.

    Raises
    ------
    InvalidInputError
        Shapes that do not match, non-finite values, times not increasing.
    """

    def __init__(
        self,
        times,
        positions,
        velocities=None,
        joint_names: Sequence[str] = (),
        tolerances: Optional[TrackingTolerances] = None,
        start=None,
    ):
        times = check_array("times", times, ndim=1)
        positions = check_array("positions", positions, ndim=2)
        if positions.shape[0] != times.size or times.size == 0:
            raise InvalidInputError("positions", positions.shape, f"expected {times.size} rows, one per time")
        if velocities is not None:
            velocities = check_array("velocities", velocities, ndim=2)
            if velocities.shape != positions.shape:
                raise InvalidInputError("velocities", velocities.shape, f"expected shape {positions.shape}")
        if times[0] < 0 or np.any(np.diff(times) <= 0):
            raise InvalidInputError("times", times.tolist(), "must be >= 0 and strictly increasing")
        n = positions.shape[1]
        names = tuple(str(j) for j in joint_names) or tuple(f"joint_{j}" for j in range(n))
        if len(names) != n:
            raise InvalidInputError("joint_names", list(names), f"expected {n} names")
        self._t_first = 0.0
        if times[0] > 0:  # the controller moves from where it is to the first point
            if start is None:
                self._t_first = float(times[0])  # compared from the first point on
            else:
                times = np.concatenate([[0.0], times])
                positions = np.vstack([check_vector("start", start, n), positions])
                if velocities is not None:
                    velocities = np.vstack([np.zeros(n), velocities])
        self._spline = HermiteSpline(times, positions, velocities) if times.size > 1 else None
        self._final = positions[-1].copy()
        self._first = positions[0].copy()
        self.joint_names = names
        self.end_time = float(times[-1])
        self.tolerances = tolerances or TrackingTolerances()
        self._figures = _Figures()
        self._status = TrackingStatus(TrackingOutcome.EXECUTING, 0.0)
        self._last_t: Optional[float] = None

    # ------------------------------------------------------------------ reference
    def expected(self, t: float) -> np.ndarray:
        """``q_ref(t)``, rad: the first point before ``times[0]``, the last after ``T``."""
        if t >= self.end_time:
            return self._final.copy()
        if self._spline is None or t <= self._spline.start_time:
            return self._first.copy()
        return self._spline.evaluate(float(t))[0]

    # ------------------------------------------------------------------ judging
    @property
    def status(self) -> TrackingStatus:
        """The latest :class:`TrackingStatus`."""
        return self._status

    def update(self, t: float, q, qd=None) -> TrackingStatus:
        """Judge one measurement at ``t`` (s since the start); returns the new status.

        Raises
        ------
        InvalidInputError
            ``q`` (or ``qd``) of the wrong size or not finite.
        """
        n = len(self.joint_names)
        q = check_vector("q", q, n)
        if qd is not None:
            qd = check_vector("qd", qd, n)
        t = float(t)
        if self._status.outcome.terminal:
            return self._status
        fig = self._figures
        fig.history.append((t, q.copy()))
        self._last_t = t if self._last_t is None else max(self._last_t, t)
        if t < 0.0:
            return self._status
        fig.n_measurements += 1
        tol = self.tolerances
        fig.final_error = float(np.max(np.abs(q - self._final)))

        if self._t_first <= t <= self.end_time:
            error = self._path_error(t, q)
            j = int(np.argmax(error))
            if error[j] > fig.max_error:
                fig.max_error, fig.max_error_joint, fig.max_error_time = float(error[j]), self.joint_names[j], t
            stall = self._stall(t, q)
            if stall is not None:
                return self._decide(TrackingOutcome.STALLED, t, stall)
            if error[j] > tol.path_tolerance:
                return self._decide(
                    TrackingOutcome.TRACKING_ERROR,
                    t,
                    f"{self.joint_names[j]} is {error[j]:.4g} rad from the trajectory at t={t:.3f} s "
                    f"(path tolerance {tol.path_tolerance:g} rad)",
                )
        if t >= self.end_time:
            stopped = qd is None or float(np.max(np.abs(qd))) <= tol.stopped_velocity
            if fig.final_error <= tol.goal_tolerance and stopped:
                return self._decide(
                    TrackingOutcome.SUCCEEDED,
                    t,
                    f"within {tol.goal_tolerance:g} rad of the goal {t - self.end_time:.3f} s after the end time",
                    lateness=t - self.end_time,
                )
            if t > self.end_time + tol.goal_time_tolerance:
                return self._goal_not_reached(t, qd)
        self._status = self._make(TrackingOutcome.EXECUTING, t, "")
        return self._status

    def check(self, t: float) -> TrackingStatus:
        """Judge the passage of time at ``t`` (s since the start) without a measurement:
        ``no_feedback`` after a gap longer than ``feedback_timeout``, ``goal_not_reached``
        after ``T + goal_time_tolerance``; returns the status."""
        t = float(t)
        if self._status.outcome.terminal:
            return self._status
        tol = self.tolerances
        last = self._last_t if self._last_t is not None and self._last_t >= 0.0 else None
        gap = t - (last if last is not None else 0.0)
        if t > 0.0 and gap > tol.feedback_timeout:
            since = "since the start" if last is None else f"since t={last:.3f} s"
            return self._decide(
                TrackingOutcome.NO_FEEDBACK,
                t,
                f"no joint state for {gap:.3f} s {since} (feedback timeout {tol.feedback_timeout:g} s)",
            )
        if t > self.end_time + tol.goal_time_tolerance:
            return self._goal_not_reached(t, None)
        return self._status

    # ------------------------------------------------------------------ internals
    def _path_error(self, t: float, q: np.ndarray) -> np.ndarray:
        """Per-joint error to ``q_ref`` at the delay in ``[0, latency_tolerance]`` that fits best, rad."""
        latency = self.tolerances.latency_tolerance
        if latency <= 0.0 or self._spline is None:
            return np.abs(q - self.expected(t))
        taus = np.clip(t - np.linspace(0.0, latency, _LATENCY_SAMPLES), self._spline.start_time, self.end_time)
        errors = np.abs(q[None, :] - self._spline.evaluate_many(taus)[0])
        return errors[int(np.argmin(errors.max(axis=1)))]

    def _stall(self, t: float, q: np.ndarray) -> Optional[str]:
        tol = self.tolerances
        history = self._figures.history
        while len(history) > 1 and history[1][0] <= t - tol.stall_window:
            history.popleft()  # keep one measurement at or before the window start
        t0, q0 = history[0]
        if t - t0 < tol.stall_window or t0 < self._t_first:
            return None
        moved = float(np.max(np.abs(q - q0)))
        expected = float(np.max(np.abs(self.expected(t) - self.expected(t0))))
        if moved < tol.stall_motion and expected >= tol.stall_ratio * tol.stall_motion:
            return (
                f"the arm moved {moved:.3g} rad in the {t - t0:.3f} s up to t={t:.3f} s while the trajectory "
                f"moves {expected:.3g} rad (stall motion {tol.stall_motion:g} rad)"
            )
        return None

    def _goal_not_reached(self, t: float, qd) -> TrackingStatus:
        fig, tol = self._figures, self.tolerances
        detail = "no joint state" if math.isnan(fig.final_error) else f"{fig.final_error:.4g} rad from the goal"
        speed = "" if qd is None else f", speed {float(np.max(np.abs(qd))):.3g} rad/s"
        return self._decide(
            TrackingOutcome.GOAL_NOT_REACHED,
            t,
            f"{detail}{speed} at t={t:.3f} s, {tol.goal_time_tolerance:g} s after the end time {self.end_time:.3f} s "
            f"(goal tolerance {tol.goal_tolerance:g} rad)",
        )

    def _make(self, outcome: TrackingOutcome, t: float, message: str, lateness: float = float("nan")):
        fig = self._figures
        return TrackingStatus(
            outcome=outcome,
            time=t,
            message=message,
            max_error=fig.max_error,
            max_error_joint=fig.max_error_joint,
            max_error_time=fig.max_error_time,
            final_error=fig.final_error,
            lateness=lateness,
            n_measurements=fig.n_measurements,
        )

    def _decide(self, outcome: TrackingOutcome, t: float, message: str, lateness: float = float("nan")):
        self._status = self._make(outcome, t, message, lateness)
        return self._status
