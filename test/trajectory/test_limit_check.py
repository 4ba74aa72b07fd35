"""limit_check: the one limit check, against a dense sampling of the same Hermite curve."""

import numpy as np
import pytest

from manip_planner.exceptions import InvalidInputError
from manip_planner.kinematics.robot_model import JointLimits
from manip_planner.trajectory.curve import Trajectory
from manip_planner.trajectory.hermite import HermiteSpline
from manip_planner.trajectory.limit_check import LIMIT_TOLERANCE, LimitViolation, check_limits, check_trajectory_limits

NAMES = ("a", "b", "c")


def _limits(pos=1.0, vel=1.0, acc=np.inf, **kw):
    n = len(NAMES)
    return JointLimits(
        lower=np.full(n, -pos), upper=np.full(n, pos), velocity=np.full(n, vel), acceleration=np.full(n, acc), **kw
    )


def _dense_extremes(times, Q, QD, m=20001):
    """Oracle: max |q|, |qd|, |qdd| per joint from a dense sampling (finite-differenced acceleration)."""
    spline = HermiteSpline(times, Q, QD)
    ts = np.linspace(times[0], times[-1], m)
    q, qd = spline.evaluate_many(ts)
    q[-1], qd[-1] = Q[-1], QD[-1]
    qdd = np.diff(qd, axis=0) / np.diff(ts)[:, None]
    return np.abs(q).max(0), np.abs(qd).max(0), np.abs(qdd).max(0)


def test_within_limits_is_none():
    t = np.array([0.0, 1.0, 2.0])
    Q = np.zeros((3, 3))
    Q[1] = 0.3
    assert check_limits(_limits(), NAMES, t, Q, np.zeros((3, 3))) is None


def test_two_points_one_millisecond_apart_fail_on_velocity():
    # issue 6: a 2-point plan over 1 ms implied ~1500 rad/s while the points themselves are at rest
    t = np.array([0.0, 0.001])
    Q = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    v = check_limits(_limits(), NAMES, t, Q, np.zeros((2, 3)))
    assert isinstance(v, LimitViolation)
    assert v.kind == "velocity" and v.joint == "a"
    assert abs(v.value) == pytest.approx(1.5 * 0.5 / 0.001)  # cubic peak speed 3/2 d/h at s = 1/2
    assert v.time_s == pytest.approx(0.0005)
    assert "'a'" in v.message and "rad/s" in v.message and "above its limit" in v.message


def test_position_overshoot_between_points_is_caught():
    # both points inside [-1, 1] but the cubic between them overshoots (large end velocities)
    t = np.array([0.0, 1.0])
    Q = np.array([[0.9, 0.0, 0.0], [0.9, 0.0, 0.0]])
    QD = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    v = check_limits(_limits(vel=10.0), NAMES, t, Q, QD)
    assert v is not None and v.kind == "position" and v.joint == "a"
    assert v.value == pytest.approx(0.9 + 0.25) and v.limit == 1.0 and v.time_s == pytest.approx(0.5)


@pytest.mark.parametrize("seed", range(5))
def test_matches_dense_oracle(seed):
    rng = np.random.default_rng(seed)
    K = 6
    t = np.cumsum(rng.uniform(0.05, 0.3, K))
    Q = rng.uniform(-0.5, 0.5, (K, 3))
    QD = rng.uniform(-2.0, 2.0, (K, 3))
    qmax, vmax, amax = _dense_extremes(t, Q, QD)
    # limits just above / below the true extremes of joint "b"
    for kind, true in (("position", qmax), ("velocity", vmax), ("acceleration", amax)):
        big = {"pos": 1e3, "vel": 1e3, "acc": 1e6}
        key = {"position": "pos", "velocity": "vel", "acceleration": "acc"}[kind]
        above = dict(big)
        above[key] = float(true.max()) * 1.01
        assert check_limits(_limits(**above), NAMES, t, Q, QD) is None
        below = dict(big)
        below[key] = float(true.max()) * 0.99
        found = check_limits(_limits(**below), NAMES, t, Q, QD)
        assert found is not None and found.kind == kind
        assert NAMES.index(found.joint) == int(np.argmax(true))
        assert abs(found.value) == pytest.approx(true.max(), rel=2e-3)


def test_given_accelerations_and_scaling_are_checked():
    t = np.array([0.0, 1.0])
    Q = np.zeros((2, 3))
    acc = np.zeros((2, 3))
    acc[1, 2] = 5.0
    assert check_limits(_limits(acc=6.0), NAMES, t, Q, Q, acc) is None
    v = check_limits(_limits(acc=6.0, acceleration_scaling=0.5), NAMES, t, Q, Q, acc)
    assert v is not None and v.kind == "acceleration" and v.joint == "c" and v.limit == pytest.approx(3.0)


def test_tolerance_is_relative_for_speed():
    t = np.array([0.0])
    QD = np.array([[1.0 + 0.5 * LIMIT_TOLERANCE, 0.0, 0.0]])
    assert check_limits(_limits(), NAMES, t, np.zeros((1, 3)), QD) is None
    QD[0, 0] = 1.0 + 2 * LIMIT_TOLERANCE
    assert check_limits(_limits(), NAMES, t, np.zeros((1, 3)), QD).kind == "velocity"


def test_trajectory_check_is_the_gp_curve():
    times = np.array([0.0, 0.5, 1.0])
    states = np.zeros((3, 6))
    states[1, :3] = [0.2, 0.0, 0.0]
    states[1, 3:] = [0.6, 0.0, 0.0]
    traj = Trajectory(times=times, states=states, qc=1.0, joint_names=NAMES)
    q, qd = traj.states_at(np.linspace(0, 1, 2001))
    amax = np.abs(np.diff(qd, axis=0) / (1 / 2000)).max()
    assert check_trajectory_limits(traj, _limits(acc=amax * 1.01)) is None
    v = check_trajectory_limits(traj, _limits(acc=amax * 0.99))
    assert v is not None and v.kind == "acceleration"


def test_bad_input_is_refused():
    with pytest.raises(InvalidInputError):
        check_limits(_limits(), NAMES, [0.0, 0.0], np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(InvalidInputError):
        check_limits(_limits(), NAMES, [0.0, 1.0], np.zeros((2, 3)), np.zeros((3, 3)))
    with pytest.raises(InvalidInputError):
        check_limits(_limits(), NAMES, [0.0, np.nan], np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(InvalidInputError):
        check_limits(_limits(), ("a",), [0.0], np.zeros((1, 3)), np.zeros((1, 3)))


# ---------------------------------------------------------------------- what a controller receives
def _rest_to_rest(K=21, T=2.0, amplitude=0.4, last_dt=None, final_speed=0.0):
    """Samples of q_j(t) = a_j (1 - cos(pi t / T)) / 2 (at rest at both ends), duck-typed."""
    from types import SimpleNamespace

    times = np.linspace(0.0, T, K)
    if last_dt is not None:
        times = np.append(times, T + last_dt)
    a = amplitude * np.array([1.0, -0.5, 0.25])
    s = np.minimum(times, T)[:, None]
    positions = a * (1.0 - np.cos(np.pi * s / T)) / 2.0
    velocities = a * np.pi / (2.0 * T) * np.sin(np.pi * s / T)
    velocities[-1] += final_speed
    return SimpleNamespace(times=times + 3.0, positions=positions, velocities=velocities, joint_names=NAMES)


def test_executable_points_are_rounded_merged_and_at_rest():
    from manip_planner.trajectory.limit_check import FINAL_VELOCITY_ZERO, executable_points

    sampled = _rest_to_rest(last_dt=0.02, final_speed=0.5 * FINAL_VELOCITY_ZERO)  # last interval 0.02 < 0.1 / 2
    points = executable_points(sampled)
    assert points.time_ns.dtype == np.int64 and points.time_ns[0] == 0
    assert points.positions.shape == (21, 3)  # the sample before the short last interval is dropped
    assert points.time_ns[-1] == round(2.02e9) and points.times[-1] == pytest.approx(2.02, abs=1e-12)
    assert np.array_equal(points.velocities[-1], np.zeros(3))  # numerical rest written as 0
    np.testing.assert_array_equal(points.positions[:-1], sampled.positions[:-2])
    with pytest.raises(InvalidInputError, match="does not end at rest"):
        executable_points(_rest_to_rest(final_speed=0.5))
    assert executable_points(_rest_to_rest(final_speed=0.5), final_velocity_tol=None).velocities[-1, 0] > 0.4


def test_check_executable_verdicts():
    from manip_planner.trajectory.limit_check import check_executable

    ok = check_executable(_rest_to_rest(), _limits())
    assert ok.ok and ok.problem == "" and ok.limits is not None
    # the samples leave a velocity limit: refused, the points kept for inspection
    fast = check_executable(_rest_to_rest(T=0.5), _limits(vel=1.0))
    assert not fast.ok and fast.problem.startswith("the plan exceeds a joint limit: joint 'a' velocity")
    assert fast.points is not None
    # not at rest: no points to send
    moving = check_executable(_rest_to_rest(final_speed=0.5), _limits())
    assert moving.points is None and "does not end at rest" in moving.problem
    # without limits: inspection points only, never "ok"
    inspect = check_executable(_rest_to_rest(final_speed=0.5), None)
    assert inspect.points is not None and inspect.problem == "" and not inspect.ok


def test_check_executable_checks_the_curve_between_the_points():
    # issue 6: two points at rest 1 ms apart imply ~1500 rad/s on the controller's cubic
    from types import SimpleNamespace

    from manip_planner.trajectory.limit_check import check_executable

    two = SimpleNamespace(
        times=np.array([0.0, 0.001]),
        positions=np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]),
        velocities=np.zeros((2, 3)),
        joint_names=NAMES,
    )
    found = check_executable(two, _limits(pos=2.0, vel=10.0))
    assert not found.ok and "velocity 1500 rad/s" in found.problem


def test_points_check_equals_check_limits_on_the_points(seed=3):
    from manip_planner.trajectory.limit_check import check_executable

    rng = np.random.default_rng(seed)
    for _ in range(20):
        sampled = _rest_to_rest(K=int(rng.integers(3, 40)), T=float(rng.uniform(0.3, 3.0)), amplitude=1.5)
        limits = _limits(pos=2.0, vel=float(rng.uniform(0.5, 3.0)), acc=float(rng.uniform(1.0, 20.0)))
        got = check_executable(sampled, limits)
        expected = check_limits(limits, NAMES, sampled.times, sampled.positions, sampled.velocities)
        if expected is None:
            p = got.points
            expected = check_limits(limits, NAMES, p.times, p.positions, p.velocities)
        assert got.ok == (expected is None)
        if expected is not None:
            assert got.problem.endswith(expected.message)


def test_same_limits():
    from manip_planner.trajectory.limit_check import same_limits

    assert same_limits(_limits(), _limits()) and not same_limits(_limits(), None)
    assert not same_limits(_limits(), _limits(vel=2.0))
    assert not same_limits(_limits(), _limits(velocity_scaling=0.5))
    assert not same_limits(_limits(acc=5.0), _limits(acc=5.0, acceleration_scaling=0.5))
