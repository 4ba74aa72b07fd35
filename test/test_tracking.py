"""TrackingMonitor: measured joint states against the trajectory sent (manip_planner.tracking)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from manip_planner.exceptions import InvalidInputError
from manip_planner.tracking import TrackingMonitor, TrackingOutcome, TrackingTolerances

JOINTS = ("a", "b", "c")


def _trajectory(amplitude=1.0, duration=2.0, k=21):
    """A rest-to-rest motion of 3 joints (cosine ramp), with its exact derivative."""
    t = np.linspace(0.0, duration, k)
    s = 0.5 * (1.0 - np.cos(np.pi * t / duration))
    sd = 0.5 * np.pi / duration * np.sin(np.pi * t / duration)
    scale = amplitude * np.array([1.0, -0.5, 0.25])
    return t, s[:, None] * scale, sd[:, None] * scale


def _hermite(t, t0, t1, q0, q1, v0, v1):
    """Cubic Hermite between two points (textbook basis functions), an oracle for ``expected``."""
    h = t1 - t0
    s = (t - t0) / h
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * q0 + h10 * h * v0 + h01 * q1 + h11 * h * v1


def _run(monitor, measure, rate=100.0, until=None, qd=None):
    """Feed measurements ``measure(t)`` at ``rate`` Hz until a terminal outcome or ``until`` s."""
    until = monitor.end_time + 2.0 if until is None else until
    for t in np.arange(0.0, until, 1.0 / rate):
        status = monitor.update(t, measure(t), None if qd is None else qd(t))
        if status.outcome.terminal:
            return status
    return monitor.status


def test_expected_is_the_hermite_curve_through_the_points():
    t, q, qd = _trajectory()
    monitor = TrackingMonitor(t, q, qd, JOINTS)
    rng = np.random.default_rng(0)
    for tau in rng.uniform(0.0, t[-1], 20):
        k = int(np.searchsorted(t, tau, side="right") - 1)
        oracle = _hermite(tau, t[k], t[k + 1], q[k], q[k + 1], qd[k], qd[k + 1])
        np.testing.assert_allclose(monitor.expected(tau), oracle, atol=1e-12)
    np.testing.assert_allclose(monitor.expected(-1.0), q[0])
    np.testing.assert_allclose(monitor.expected(t[-1] + 5.0), q[-1])


def test_perfect_tracking_succeeds_at_the_end_time():
    t, q, qd = _trajectory()
    monitor = TrackingMonitor(t, q, qd, JOINTS)
    status = _run(monitor, monitor.expected)
    assert status.outcome is TrackingOutcome.SUCCEEDED
    assert status.max_error < 1e-12
    assert 0.0 <= status.lateness < 0.011  # the first measurement at or after T
    assert status.final_error <= TrackingTolerances().goal_tolerance
    assert status.n_measurements == pytest.approx(t[-1] * 100, abs=2)


def test_offset_beyond_the_path_tolerance_is_a_tracking_error_naming_the_joint():
    t, q, qd = _trajectory()
    monitor = TrackingMonitor(t, q, qd, JOINTS, TrackingTolerances(path_tolerance=0.05, latency_tolerance=0.0))

    def measure(tau):
        out = monitor.expected(tau)
        if tau >= 1.0:
            out[1] += 0.06  # joint b jumps off the path at t = 1 s
        return out

    status = _run(monitor, measure)
    assert status.outcome is TrackingOutcome.TRACKING_ERROR
    assert status.time == pytest.approx(1.0, abs=0.011)
    assert "b is 0.06 rad" in status.message and "path tolerance 0.05" in status.message
    assert status.max_error_joint == "b" and status.max_error == pytest.approx(0.06)


def test_a_late_start_within_the_latency_tolerance_is_no_error():
    t, q, qd = _trajectory()
    for latency, outcome in [(0.1, TrackingOutcome.SUCCEEDED), (0.0, TrackingOutcome.TRACKING_ERROR)]:
        tol = TrackingTolerances(path_tolerance=0.02, latency_tolerance=latency)
        monitor = TrackingMonitor(t, q, qd, JOINTS, tol)
        status = _run(monitor, lambda tau, m=monitor: m.expected(tau - 0.08))  # the controller started 80 ms late
        assert status.outcome is outcome, status
    # a delay explains nothing when the arm is off the path: a constant offset of a joint at rest
    q_rest = q.copy()
    q_rest[:, 2] = 0.3
    monitor = TrackingMonitor(t, q_rest, None, JOINTS, TrackingTolerances(path_tolerance=0.05))
    status = _run(monitor, lambda tau: monitor.expected(tau) + np.array([0.0, 0.0, 0.06]))
    assert status.outcome is TrackingOutcome.TRACKING_ERROR and status.max_error_joint == "c"


def test_an_arm_that_does_not_move_is_stalled_before_the_error_reaches_the_path_tolerance():
    t, q, qd = _trajectory(amplitude=0.08)  # small motion: the error never exceeds 0.1 rad
    monitor = TrackingMonitor(t, q, qd, JOINTS)
    status = _run(monitor, lambda tau: q[0])
    assert status.outcome is TrackingOutcome.STALLED
    assert status.max_error < TrackingTolerances().path_tolerance
    assert status.time >= TrackingTolerances().stall_window
    assert "moved 0 rad" in status.message


def test_an_arm_stopping_halfway_is_stalled_or_off_the_path():
    t, q, qd = _trajectory()
    monitor = TrackingMonitor(t, q, qd, JOINTS)
    status = _run(monitor, lambda tau: monitor.expected(min(tau, 1.0)))
    assert status.outcome in (TrackingOutcome.STALLED, TrackingOutcome.TRACKING_ERROR)
    assert status.time > 1.0


def test_a_slow_arm_is_a_tracking_error():
    t, q, qd = _trajectory()
    monitor = TrackingMonitor(t, q, qd, JOINTS)
    status = _run(monitor, lambda tau: monitor.expected(0.7 * tau))
    assert status.outcome is TrackingOutcome.TRACKING_ERROR
    assert status.max_error > 0.1


def test_late_within_the_goal_time_tolerance_succeeds_and_reports_the_lateness():
    t, q, qd = _trajectory()
    tol = TrackingTolerances(path_tolerance=1.0, goal_tolerance=1e-4, goal_time_tolerance=0.5)
    monitor = TrackingMonitor(t, q, qd, JOINTS, tol)
    status = _run(monitor, lambda tau: monitor.expected(tau - 0.2))  # 0.2 s behind
    assert status.outcome is TrackingOutcome.SUCCEEDED
    assert 0.15 < status.lateness <= 0.2 + 1e-9


def test_not_at_the_goal_after_the_goal_time_tolerance_is_goal_not_reached():
    t, q, qd = _trajectory()
    tol = TrackingTolerances(path_tolerance=1.0, goal_time_tolerance=0.3)
    monitor = TrackingMonitor(t, q, qd, JOINTS, tol)
    status = _run(monitor, lambda tau: monitor.expected(tau) + np.array([0.0, 0.0, 0.02]))
    assert status.outcome is TrackingOutcome.GOAL_NOT_REACHED
    assert status.time == pytest.approx(t[-1] + 0.3, abs=0.011)
    assert "0.02 rad from the goal" in status.message


def test_moving_at_the_goal_is_not_success_until_stopped():
    t, q, qd = _trajectory()
    monitor = TrackingMonitor(t, q, qd, JOINTS)
    end = t[-1]
    status = _run(
        monitor, monitor.expected, qd=lambda tau: np.full(3, 0.2 if tau < end + 0.1 else 0.0)
    )  # still moving for 0.1 s after T
    assert status.outcome is TrackingOutcome.SUCCEEDED
    assert status.lateness == pytest.approx(0.1, abs=0.011)


def test_check_reports_missing_feedback_and_the_goal_time():
    t, q, qd = _trajectory()
    tol = TrackingTolerances(feedback_timeout=0.3)
    monitor = TrackingMonitor(t, q, qd, JOINTS, tol)
    assert monitor.check(0.2).outcome is TrackingOutcome.EXECUTING
    status = monitor.check(0.31)
    assert status.outcome is TrackingOutcome.NO_FEEDBACK and "since the start" in status.message

    monitor = TrackingMonitor(t, q, qd, JOINTS, tol)
    monitor.update(0.5, monitor.expected(0.5))
    assert monitor.check(0.75).outcome is TrackingOutcome.EXECUTING
    assert "since t=0.500 s" in monitor.check(0.81).message

    monitor = TrackingMonitor(t, q, qd, JOINTS, TrackingTolerances(feedback_timeout=10.0, goal_time_tolerance=0.2))
    monitor.update(1.0, monitor.expected(1.0))
    assert monitor.check(t[-1] + 0.1).outcome is TrackingOutcome.EXECUTING
    assert monitor.check(t[-1] + 0.21).outcome is TrackingOutcome.GOAL_NOT_REACHED


def test_the_first_terminal_outcome_is_final():
    t, q, qd = _trajectory()
    monitor = TrackingMonitor(t, q, qd, JOINTS, TrackingTolerances(path_tolerance=0.05))
    first = monitor.update(0.5, monitor.expected(0.5) + 0.1)
    assert first.outcome is TrackingOutcome.TRACKING_ERROR
    assert monitor.update(t[-1], q[-1]) is first
    assert monitor.check(100.0) is first


def test_measurements_before_the_start_are_not_judged():
    t, q, qd = _trajectory()
    monitor = TrackingMonitor(t, q, qd, JOINTS)
    status = monitor.update(-0.1, q[0] + 5.0)
    assert status.outcome is TrackingOutcome.EXECUTING and status.n_measurements == 0


def test_a_first_point_after_zero_moves_from_the_start_positions():
    t, q, qd = _trajectory()
    start = q[0] - 0.05
    monitor = TrackingMonitor(t + 0.5, q, qd, JOINTS, start=start)
    np.testing.assert_allclose(monitor.expected(0.0), start)
    np.testing.assert_allclose(monitor.expected(0.5), q[0])
    assert _run(monitor, monitor.expected).outcome is TrackingOutcome.SUCCEEDED
    # without the start nothing before the first point is compared
    monitor = TrackingMonitor(t + 0.5, q, qd, JOINTS)
    assert monitor.update(0.2, q[0] + 1.0).outcome is TrackingOutcome.EXECUTING
    assert monitor.update(0.6, monitor.expected(0.6) + 1.0).outcome is TrackingOutcome.TRACKING_ERROR


def test_single_point_and_piecewise_linear_trajectories():
    monitor = TrackingMonitor([1.0], [[0.1, 0.2, 0.3]], None, JOINTS)
    assert monitor.update(1.0, [0.1, 0.2, 0.3]).outcome is TrackingOutcome.SUCCEEDED
    monitor = TrackingMonitor([0.0, 1.0], [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]], None, JOINTS)
    np.testing.assert_allclose(monitor.expected(0.25), [0.25, 0.25, 0.25])


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(times=[0.0, 1.0], positions=[[0.0, 0.0, 0.0]]),
        dict(times=[0.0, 0.0], positions=[[0.0] * 3, [1.0] * 3]),
        dict(times=[-1.0, 1.0], positions=[[0.0] * 3, [1.0] * 3]),
        dict(times=[0.0, 1.0], positions=[[0.0] * 3, [math.nan] * 3]),
        dict(times=[0.0, 1.0], positions=[[0.0] * 3, [1.0] * 3], velocities=[[0.0] * 3]),
        dict(times=[0.0, 1.0], positions=[[0.0] * 2, [1.0] * 2]),  # 2 columns, 3 names
    ],
)
def test_invalid_trajectories_are_refused(kwargs):
    with pytest.raises(InvalidInputError):
        TrackingMonitor(joint_names=JOINTS, **kwargs)


def test_invalid_measurements_and_tolerances_are_refused():
    t, q, qd = _trajectory()
    monitor = TrackingMonitor(t, q, qd, JOINTS)
    with pytest.raises(InvalidInputError, match="q"):
        monitor.update(0.1, [0.0, 0.0])
    with pytest.raises(InvalidInputError, match="q"):
        monitor.update(0.1, [0.0, math.nan, 0.0])
    for name, value in [
        ("path_tolerance", 0.0),
        ("goal_tolerance", -1.0),
        ("goal_time_tolerance", -0.1),
        ("latency_tolerance", -0.01),
        ("stall_ratio", 0.5),
        ("feedback_timeout", math.inf),
    ]:
        with pytest.raises(InvalidInputError, match=name):
            TrackingTolerances(**{name: value})
