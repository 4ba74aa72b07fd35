"""Tests of Trajectory (GP queries between supports) and SampledTrajectory."""

import dataclasses

import numpy as np
import pytest

from manip_planner.exceptions import InvalidInputError
from manip_planner.trajectory import gp
from manip_planner.trajectory.curve import SampledTrajectory, Trajectory

NAMES = ("j1", "j2", "j3")


def _cubic(c, t):
    t = np.asarray(t, dtype=float)[..., None]
    q = c[0] + c[1] * t + c[2] * t**2 + c[3] * t**3
    qd = c[1] + 2 * c[2] * t + 3 * c[3] * t**2
    return q, qd


@pytest.fixture
def cubic_traj():
    """Supports taken from one global cubic at non-uniform times: GP queries are exact."""
    rng = np.random.default_rng(3)
    c = rng.normal(size=(4, 3))
    times = np.array([0.5, 0.7, 1.0, 1.6, 2.5])
    q, qd = _cubic(c, times)
    return Trajectory(times=times, states=np.hstack([q, qd]), qc=1e3, joint_names=NAMES), c


def test_properties(cubic_traj):
    traj, c = cubic_traj
    assert traj.n_dof == 3
    assert traj.n_support == 4
    assert traj.duration == pytest.approx(2.0)
    assert traj.positions.shape == traj.velocities.shape == (5, 3)
    np.testing.assert_array_equal(traj.positions, traj.states[:, :3])
    np.testing.assert_array_equal(traj.velocities, traj.states[:, 3:])
    assert traj.joint_names == NAMES
    assert traj.qc == 1e3


def test_state_at_supports_is_exact(cubic_traj):
    traj, _ = cubic_traj
    for t, x in zip(traj.times, traj.states):
        q, qd = traj.state_at(t)
        np.testing.assert_array_equal(q, x[:3])
        np.testing.assert_array_equal(qd, x[3:])


def test_state_at_between_supports_matches_gp(cubic_traj):
    traj, c = cubic_traj
    for t in np.linspace(0.5, 2.5, 37):
        q, qd = traj.state_at(t)
        q_ref, qd_ref = _cubic(c, t)
        np.testing.assert_allclose(q, q_ref, atol=1e-11)
        np.testing.assert_allclose(qd, qd_ref, atol=1e-11)
    # And explicitly against the interpolation matrices of interval 2 (t in [1.0, 1.6]).
    t = 1.37
    Lam, Psi = gp.interpolation_matrices(t - 1.0, 0.6, 1e3, 3)
    x = Lam @ traj.states[2] + Psi @ traj.states[3]
    q, qd = traj.state_at(t)
    np.testing.assert_allclose(np.concatenate([q, qd]), x, atol=1e-14)


def test_states_at_vectorized_matches_loop(cubic_traj):
    traj, _ = cubic_traj
    ts = np.array([2.5, 0.5, 1.3, 0.71, 1.0, 2.2])
    Q, QD = traj.states_at(ts)
    assert Q.shape == QD.shape == (6, 3)
    for k, t in enumerate(ts):
        q, qd = traj.state_at(t)
        np.testing.assert_array_equal(Q[k], q)
        np.testing.assert_array_equal(QD[k], qd)


def test_velocity_is_derivative_of_position():
    rng = np.random.default_rng(4)
    times = np.array([0.0, 0.4, 0.8, 1.2])
    traj = Trajectory(times, rng.normal(size=(4, 4)), 1.0, ("a", "b"))
    ts = np.array([0.1, 0.35, 0.6, 1.1])
    h = 1e-6
    Qp, _ = traj.states_at(ts + h)
    Qm, _ = traj.states_at(ts - h)
    _, QD = traj.states_at(ts)
    np.testing.assert_allclose((Qp - Qm) / (2 * h), QD, atol=1e-7)


def test_time_span_and_slack(cubic_traj):
    traj, _ = cubic_traj
    traj.state_at(0.5 - 5e-10)
    traj.state_at(2.5 + 5e-10)
    for t in (0.5 - 1e-6, 2.5 + 1e-6, np.nan):
        with pytest.raises(InvalidInputError):
            traj.state_at(t)
    with pytest.raises(InvalidInputError):
        traj.states_at([1.0, 3.0])
    with pytest.raises(InvalidInputError):
        traj.state_at([1.0, 2.0])


def test_sample_uniform_including_final_time(cubic_traj):
    traj, c = cubic_traj
    s = traj.sample(0.1)
    assert isinstance(s, SampledTrajectory)
    assert len(s) == 21
    assert s.times[0] == 0.5 and s.times[-1] == 2.5
    assert np.all(np.diff(s.times) > 0)
    np.testing.assert_allclose(np.diff(s.times), 0.1, atol=1e-12)
    q_ref, qd_ref = _cubic(c, s.times)
    np.testing.assert_allclose(s.positions, q_ref, atol=1e-11)
    np.testing.assert_allclose(s.velocities, qd_ref, atol=1e-11)
    assert s.joint_names == NAMES and s.manipulability is None


def test_sample_uneven_and_t_start(cubic_traj):
    traj, _ = cubic_traj
    s = traj.sample(0.3, t_start=1.0)
    np.testing.assert_allclose(s.times, [1.0, 1.3, 1.6, 1.9, 2.2, 2.5], atol=1e-12)
    assert s.times[-1] == 2.5
    s = traj.sample(0.7)
    np.testing.assert_allclose(s.times, [0.5, 1.2, 1.9, 2.5])
    s = traj.sample(10.0)
    np.testing.assert_array_equal(s.times, [0.5, 2.5])
    s = traj.sample(0.1, t_start=2.5)
    np.testing.assert_array_equal(s.times, [2.5])
    # A grid point a hair before the end is merged into the final time.
    s = traj.sample(2.0 - 1e-12)
    np.testing.assert_array_equal(s.times, [0.5, 2.5])


@pytest.mark.parametrize(
    "kwargs",
    [dict(dt=0.0), dict(dt=-1.0), dict(dt=np.inf), dict(dt=0.1, t_start=0.0), dict(dt=0.1, t_start=3.0), dict(dt=1e-9)],
)
def test_sample_invalid(cubic_traj, kwargs):
    traj, _ = cubic_traj
    with pytest.raises(InvalidInputError):
        traj.sample(**kwargs)


@pytest.mark.parametrize(
    "times, states, qc, names",
    [
        ([0.0, 1.0], np.zeros((3, 6)), 1.0, NAMES),  # row count
        ([0.0], np.zeros((1, 6)), 1.0, NAMES),  # one support
        ([0.0, 1.0, 1.0], np.zeros((3, 6)), 1.0, NAMES),  # not strictly increasing
        ([0.0, 2.0, 1.0], np.zeros((3, 6)), 1.0, NAMES),
        ([0.0, 1.0], np.zeros((2, 5)), 1.0, NAMES),  # odd state width
        ([0.0, np.nan], np.zeros((2, 6)), 1.0, NAMES),
        ([0.0, 1.0], np.full((2, 6), np.inf), 1.0, NAMES),
        ([0.0, 1.0], np.zeros(6), 1.0, NAMES),  # 1-D states
        ([0.0, 1.0], np.zeros((2, 6)), -1.0, NAMES),  # qc
        ([0.0, 1.0], np.zeros((2, 6)), [1.0, 2.0], NAMES),
        ([0.0, 1.0], np.zeros((2, 6)), 1.0, ("a", "b")),  # names
        ([0.0, 1.0], np.zeros((2, 6)), 1.0, ("a", "b", 3)),
    ],
)
def test_trajectory_validation(times, states, qc, names):
    with pytest.raises(InvalidInputError):
        Trajectory(times=times, states=states, qc=qc, joint_names=names)


def test_trajectory_is_immutable_and_copies_input():
    states = np.zeros((2, 6))
    traj = Trajectory(np.array([0.0, 1.0]), states, np.array([1.0, 2.0, 3.0]), list(NAMES))
    states[0, 0] = 5.0
    assert traj.states[0, 0] == 0.0
    assert isinstance(traj.joint_names, tuple)
    np.testing.assert_array_equal(traj.qc, [1.0, 2.0, 3.0])
    with pytest.raises(dataclasses.FrozenInstanceError):
        traj.times = np.array([0.0, 2.0])
    with pytest.raises(ValueError):
        traj.states[0, 0] = 1.0


def test_sampled_trajectory_manipulability_and_speed():
    times = np.array([0.0, 0.1, 0.2])
    qd = np.array([[1.0, -3.0], [-2.0, 0.5], [0.0, 1.0]])
    s = SampledTrajectory(times, np.zeros((3, 2)), qd, ("a", "b"))
    np.testing.assert_array_equal(s.max_speed(), [2.0, 3.0])
    s2 = s.with_manipulability([0.1, 0.2, 0.3])
    assert s.manipulability is None
    np.testing.assert_array_equal(s2.manipulability, [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(s2.velocities, s.velocities)
    assert s2.n_dof == 2
    with pytest.raises(InvalidInputError):
        s.with_manipulability([0.1, 0.2])
    with pytest.raises(InvalidInputError):
        s.with_manipulability([0.1, np.nan, 0.2])


@pytest.mark.parametrize(
    "args",
    [
        (np.array([0.0, 0.1]), np.zeros((3, 2)), np.zeros((3, 2)), ("a", "b")),
        (np.array([0.0, 0.1, 0.1]), np.zeros((3, 2)), np.zeros((3, 2)), ("a", "b")),
        (np.array([0.0, 0.1, 0.2]), np.zeros((3, 2)), np.zeros((3, 3)), ("a", "b")),
        (np.array([0.0, 0.1, 0.2]), np.zeros((3, 2)), np.zeros((3, 2)), ("a",)),
        (np.array([]), np.zeros((0, 2)), np.zeros((0, 2)), ("a", "b")),
    ],
)
def test_sampled_trajectory_validation(args):
    with pytest.raises(InvalidInputError):
        SampledTrajectory(*args)


def test_accelerations_match_finite_differences_of_velocities():
    rng = np.random.default_rng(7)
    times = np.array([0.0, 0.3, 0.7, 1.0])
    states = rng.uniform(-1, 1, (4, 4))
    traj = Trajectory(times=times, states=states, qc=1.0, joint_names=("a", "b"))
    ts = np.array([0.05, 0.2, 0.31, 0.5, 0.69, 0.9])
    eps = 1e-6
    fd = (traj.states_at(ts + eps)[1] - traj.states_at(ts - eps)[1]) / (2 * eps)
    np.testing.assert_allclose(traj.accelerations_at(ts), fd, atol=1e-6)
    s = traj.sample(0.01)
    assert s.accelerations.shape == s.positions.shape
    np.testing.assert_allclose(s.accelerations[5], traj.accelerations_at([s.times[5]])[0])


def test_sample_with_knots_makes_the_hermite_curve_exact():
    from manip_planner.trajectory.hermite import HermiteSpline

    rng = np.random.default_rng(3)
    times = np.linspace(0.0, 1.37, 6)  # support interval 0.274 s, not a multiple of 0.01 s
    traj = Trajectory(times=times, states=rng.uniform(-1, 1, (6, 4)), qc=1.0, joint_names=("a", "b"))
    plain = traj.sample(0.01)
    s = traj.sample(0.01, knots=True)
    assert len(s) == len(plain) + 4  # the four inner supports
    assert np.all(np.diff(s.times) > 0) and set(times[1:-1]) <= set(s.times)
    ts = np.linspace(0, 1.37, 5001)
    q_ref, qd_ref = traj.states_at(ts)
    q, qd = HermiteSpline(s.times, s.positions, s.velocities).evaluate_many(ts[:-1])
    np.testing.assert_allclose(q, q_ref[:-1], atol=1e-12)
    np.testing.assert_allclose(qd, qd_ref[:-1], atol=1e-10)
    aligned = Trajectory(times=np.linspace(0, 2.0, 11), states=np.zeros((11, 4)), qc=1.0, joint_names=("a", "b"))
    assert len(aligned.sample(0.01, knots=True)) == len(aligned.sample(0.01)) == 201
