"""Tests of the joint position / velocity limit hinges (METHOD.md section 5)."""

import numpy as np
import pytest

from manip_planner.exceptions import InvalidInputError
from manip_planner.factors.limits import interpolated_limit_factor, limit_factor
from manip_planner.trajectory.gp import GPInterpolator

N_DOF = 3
LOWER = np.array([-1.0, -2.0, -0.5])
UPPER = np.array([1.0, 0.5, 2.5])
VMAX = np.array([2.0, 1.0, 3.0])


def _expected(x):
    lo = np.concatenate([LOWER, -VMAX])
    hi = np.concatenate([UPPER, VMAX])
    return np.where(x > hi, x - hi, np.where(x < lo, lo - x, 0.0))


def _away_from_kinks(x, margin=1e-3):
    bounds = np.concatenate([LOWER, UPPER, -VMAX, VMAX])
    return np.min(np.abs(np.concatenate([x[:N_DOF], x[:N_DOF], x[N_DOF:], x[N_DOF:]]) - bounds)) > margin


def _random_states(rng, count):
    out = []
    while len(out) < count:
        x = rng.uniform(-4.0, 4.0, size=2 * N_DOF)
        if _away_from_kinks(x):
            out.append(x)
    return out


def test_hinge_values(fd):
    f = limit_factor(fd.X(0), LOWER, UPPER, VMAX, 1e-3)
    inside = np.array([0.0, -1.0, 2.0, 1.9, -0.9, 0.0])
    np.testing.assert_array_equal(f.unwhitenedError(fd.make_values({fd.X(0): inside})), 0.0)
    outside = np.array([1.5, -2.25, -0.6, -2.5, 1.0, 3.5])
    np.testing.assert_allclose(
        f.unwhitenedError(fd.make_values({fd.X(0): outside})), [0.5, 0.25, 0.1, 0.5, 0.0, 0.5], atol=1e-15
    )
    # Continuous at the bounds, positive outside.
    for delta in (-1e-9, 0.0, 1e-9):
        x = np.concatenate([UPPER + delta, VMAX + delta])
        e = f.unwhitenedError(fd.make_values({fd.X(0): x}))
        assert np.all(e >= 0.0) and np.all(e <= 1e-9 + 1e-15)


def test_support_factor_jacobian(fd, rng):
    f = limit_factor(fd.X(4), LOWER, UPPER, VMAX, [1e-3] * N_DOF + [1e-2] * N_DOF)
    for x in _random_states(rng, 8):
        values = fd.make_values({fd.X(4): x})
        np.testing.assert_allclose(f.unwhitenedError(values), _expected(x), atol=1e-15)
        (H,) = fd.check(f, values, atol=1e-8)
        g = np.sign(_expected(x)) * np.sign(x)  # +1 above, -1 below (bounds straddle zero)
        np.testing.assert_array_equal(H, np.diag(g))
    np.testing.assert_allclose(f.noiseModel().sigmas(), [1e-3] * N_DOF + [1e-2] * N_DOF)


@pytest.mark.parametrize("n_interp", [1, 4])
def test_interpolated_factor_values_and_jacobians(fd, rng, n_interp):
    interp = GPInterpolator(0.3, 1e3, N_DOF, n_interp)
    f = interpolated_limit_factor(fd.X(0), fd.X(1), interp, LOWER, UPPER, VMAX, 1e-3)
    assert f.dim() == n_interp * 2 * N_DOF
    checked = 0
    while checked < 5:
        x_i, x_j = rng.uniform(-3, 3, size=2 * N_DOF), rng.uniform(-3, 3, size=2 * N_DOF)
        X = interp.interpolate(x_i, x_j)
        if not all(_away_from_kinks(x) for x in X):
            continue
        values = fd.make_values({fd.X(0): x_i, fd.X(1): x_j})
        e = f.unwhitenedError(values)
        np.testing.assert_allclose(e, np.concatenate([_expected(x) for x in X]), atol=1e-14)
        H_i, H_j = fd.check(f, values, atol=1e-8)
        assert H_i.shape == H_j.shape == (n_interp * 2 * N_DOF, 2 * N_DOF)
        checked += 1


def test_infinite_bounds_disable_a_side(fd):
    f = limit_factor(fd.X(0), [-np.inf] * N_DOF, UPPER, np.inf, 1e-3)
    x = np.array([-100.0, 0.0, 3.0, 50.0, -50.0, 0.0])
    values = fd.make_values({fd.X(0): x})
    np.testing.assert_allclose(f.unwhitenedError(values), [0, 0, 0.5, 0, 0, 0])
    (H,) = fd.check(f, values, atol=1e-8)
    assert np.all(np.isfinite(H))


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(lower=UPPER, upper=LOWER),
        dict(lower=LOWER[:2]),
        dict(upper=[1.0, np.nan, 2.0]),
        dict(vmax=0.0),
        dict(vmax=[1.0, 2.0]),
        dict(sigma=0.0),
        dict(sigma=[1e-3] * 5),
        dict(key=-1),
    ],
)
def test_invalid_inputs(fd, kwargs):
    args = dict(key=fd.X(0), lower=LOWER, upper=UPPER, vmax=VMAX, sigma=1e-3)
    args.update(kwargs)
    with pytest.raises(InvalidInputError):
        limit_factor(**args)


def test_interpolated_invalid_inputs(fd):
    interp = GPInterpolator(0.3, 1e3, N_DOF + 1, 2)
    with pytest.raises(InvalidInputError):
        interpolated_limit_factor(fd.X(0), fd.X(1), interp, LOWER, UPPER, VMAX, 1e-3)
    with pytest.raises(InvalidInputError):
        interpolated_limit_factor(fd.X(0), fd.X(1), None, LOWER, UPPER, VMAX, 1e-3)
    with pytest.raises(InvalidInputError):
        interpolated_limit_factor(fd.X(1), fd.X(1), GPInterpolator(0.3, 1e3, N_DOF, 2), LOWER, UPPER, VMAX, 1e-3)


def test_acceleration_rows_are_the_gp_acceleration(rng):
    from manip_planner.factors.limits import acceleration_rows
    from manip_planner.trajectory.curve import Trajectory

    dt = 0.37
    A_i, A_j = acceleration_rows(dt, N_DOF)
    for _ in range(4):
        x_i, x_j = rng.uniform(-2, 2, 2 * N_DOF), rng.uniform(-2, 2, 2 * N_DOF)
        traj = Trajectory(times=[0.0, dt], states=[x_i, x_j], qc=1.0, joint_names=("a", "b", "c"))
        eps = 1e-6
        fd_start = (traj.states_at([2 * eps])[1][0] - traj.states_at([0.0])[1][0]) / (2 * eps)
        fd_end = (traj.states_at([dt])[1][0] - traj.states_at([dt - 2 * eps])[1][0]) / (2 * eps)
        z = A_i @ x_i + A_j @ x_j
        np.testing.assert_allclose(z[:N_DOF], fd_start, rtol=1e-4, atol=1e-4)
        np.testing.assert_allclose(z[N_DOF:], fd_end, rtol=1e-4, atol=1e-4)


def test_acceleration_factor_jacobian(fd, rng):
    from manip_planner.factors.limits import acceleration_limit_factor, acceleration_rows

    dt = 0.2
    amax = np.array([5.0, 10.0, np.inf])
    f = acceleration_limit_factor(fd.X(2), fd.X(3), dt, amax, 0.1)
    A_i, A_j = acceleration_rows(dt, N_DOF)
    hi = np.concatenate([amax, amax])
    checked = 0
    while checked < 8:
        x_i, x_j = rng.uniform(-1, 1, 2 * N_DOF), rng.uniform(-1, 1, 2 * N_DOF)
        z = A_i @ x_i + A_j @ x_j
        if np.min(np.abs(np.abs(z) - hi)) < 1e-2:  # away from the kinks
            continue
        values = fd.make_values({fd.X(2): x_i, fd.X(3): x_j})
        expected = np.maximum(np.abs(z) - hi, 0.0)
        np.testing.assert_allclose(f.unwhitenedError(values), expected, atol=1e-12)
        fd.check(f, values, atol=1e-6)
        checked += 1
    with pytest.raises(InvalidInputError):
        acceleration_limit_factor(fd.X(0), fd.X(1), dt, [1.0, -1.0, 1.0], 0.1)
    with pytest.raises(InvalidInputError):
        acceleration_limit_factor(fd.X(0), fd.X(1), 0.0, amax, 0.1)
