"""Cubic Hermite interpolation: interpolation conditions, derivative, exact bounds."""

import numpy as np
import pytest

from manip_planner.exceptions import InvalidInputError
from manip_planner.trajectory.hermite import HermiteSpline


def _random_spline(rng, K=6, n=3):
    times = np.cumsum(rng.uniform(0.1, 0.5, K))
    return HermiteSpline(times, rng.uniform(-2, 2, (K, n)), rng.uniform(-1, 1, (K, n)))


@pytest.mark.parametrize("seed", range(3))
def test_passes_through_waypoints_with_their_velocities(seed):
    spline = _random_spline(np.random.default_rng(seed))
    Q, QD = spline.evaluate_many(spline.times[:-1])
    np.testing.assert_allclose(Q, spline.positions[:-1], atol=1e-12)
    np.testing.assert_allclose(QD, spline.velocities[:-1], atol=1e-12)
    # just before the end the curve reaches the last waypoint and its velocity
    q, qd = spline.evaluate(spline.end_time - 1e-9)
    np.testing.assert_allclose(q, spline.positions[-1], atol=1e-8)
    np.testing.assert_allclose(qd, spline.velocities[-1], atol=1e-6)


@pytest.mark.parametrize("seed", range(3))
def test_velocity_is_the_derivative(seed):
    spline = _random_spline(np.random.default_rng(seed))
    ts = np.linspace(spline.start_time + 1e-3, spline.end_time - 1e-3, 200)
    eps = 1e-6
    Qp, _ = spline.evaluate_many(ts + eps)
    Qm, _ = spline.evaluate_many(ts - eps)
    _, QD = spline.evaluate_many(ts)
    np.testing.assert_allclose((Qp - Qm) / (2 * eps), QD, atol=1e-5)


@pytest.mark.parametrize("seed", range(4))
def test_bounds_are_exact(seed):
    spline = _random_spline(np.random.default_rng(seed))
    ts = np.linspace(spline.start_time, spline.end_time - 1e-12, 20001)
    Q, QD = spline.evaluate_many(ts)
    lo, hi = spline.position_range()
    assert np.all(Q >= lo - 1e-12) and np.all(Q <= hi + 1e-12)
    np.testing.assert_allclose(lo, Q.min(axis=0), atol=1e-6)
    np.testing.assert_allclose(hi, Q.max(axis=0), atol=1e-6)
    np.testing.assert_allclose(spline.max_abs_velocity(), np.abs(QD).max(axis=0), rtol=1e-5)


def test_outside_the_span_holds_at_rest():
    spline = HermiteSpline([1.0, 2.0], [[0.0, 1.0], [1.0, 3.0]], [[0.5, 0.5], [0.0, 0.0]])
    q, qd = spline.evaluate(0.0)
    np.testing.assert_array_equal(q, [0.0, 1.0])
    np.testing.assert_array_equal(qd, [0.0, 0.0])
    q, qd = spline.evaluate(5.0)
    np.testing.assert_array_equal(q, [1.0, 3.0])
    np.testing.assert_array_equal(qd, [0.0, 0.0])


def test_rest_to_rest_cubic_peak_speed():
    spline = HermiteSpline([0.0, 2.0], [[0.0], [1.0]], [[0.0], [0.0]])
    assert spline.max_abs_velocity()[0] == pytest.approx(1.5 * 1.0 / 2.0)
    np.testing.assert_allclose(spline.evaluate(1.0)[0], [0.5])


def test_linear_without_velocities():
    spline = HermiteSpline([0.0, 1.0, 3.0], [[0.0], [1.0], [0.0]])
    q, qd = spline.evaluate(2.0)
    np.testing.assert_allclose(q, [0.5])
    np.testing.assert_allclose(qd, [-0.5])
    np.testing.assert_allclose(spline.max_abs_velocity(), [1.0])


@pytest.mark.parametrize(
    "times, positions, velocities, field",
    [
        ([0.0, 0.0], [[0.0], [1.0]], None, "times"),
        ([1.0, 0.5], [[0.0], [1.0]], None, "times"),
        ([0.0, 1.0], [[0.0], [np.nan]], None, "positions"),
        ([0.0, 1.0], [[0.0], [1.0], [2.0]], None, "positions"),
        ([0.0, 1.0], [[0.0], [1.0]], [[0.0, 1.0], [0.0, 0.0]], "velocities"),
        ([0.0, 1.0], [[0.0], [1.0]], [[np.inf], [0.0]], "velocities"),
        ([], np.zeros((0, 1)), None, "times"),
    ],
)
def test_validation(times, positions, velocities, field):
    with pytest.raises(InvalidInputError) as err:
        HermiteSpline(times, positions, velocities)
    assert err.value.field == field


def test_shifted_and_immutable():
    spline = HermiteSpline([0.0, 1.0], [[0.0], [1.0]], [[0.0], [0.0]])
    later = spline.shifted(2.0)
    np.testing.assert_allclose(later.evaluate(2.5)[0], spline.evaluate(0.5)[0])
    with pytest.raises(ValueError):
        spline.positions[0, 0] = 3.0
