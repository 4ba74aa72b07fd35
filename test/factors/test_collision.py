"""Tests of the collision hinge factors with a smooth synthetic distance field (METHOD.md 4, 5)."""

from functools import partial

import gtsam
import numpy as np
import pytest

from manip_planner.exceptions import InvalidInputError
from manip_planner.factors.collision import collision_factor, interpolated_collision_factor
from manip_planner.trajectory.gp import GPInterpolator

N_DOF = 3
CENTERS = np.array([[1.2, 0.3], [-0.5, 1.0], [0.4, -1.1], [1.9, 0.0]])
RADII = np.array([0.8, 0.6, 0.9, 0.5])
EPS = 0.25


def planar_point(q):
    """Tip of a planar 2-link arm (unit links, joints q0, q1) scaled by 1 + 0.2 sin(q2)."""
    s = 1.0 + 0.2 * np.sin(q[2])
    a, b = q[0], q[0] + q[1]
    p = s * np.array([np.cos(a) + np.cos(b), np.sin(a) + np.sin(b)])
    J = np.zeros((2, N_DOF))
    J[:, 0] = s * np.array([-np.sin(a) - np.sin(b), np.cos(a) + np.cos(b)])
    J[:, 1] = s * np.array([-np.sin(b), np.cos(b)])
    J[:, 2] = 0.2 * np.cos(q[2]) * np.array([np.cos(a) + np.cos(b), np.sin(a) + np.sin(b)])
    return p, J


def distances(q):
    """Signed distances of the tip to 4 discs and their Jacobian, shape (4,), (4, 3)."""
    p, J = planar_point(q)
    diff = p[None, :] - CENTERS
    norm = np.linalg.norm(diff, axis=1)
    d = norm - RADII
    D = (diff / norm[:, None]) @ J
    return d, D


def test_distance_field_gradient():
    q = np.array([0.3, 0.8, -0.4])
    d, D = distances(q)
    eps = 1e-6
    D_fd = np.column_stack([(distances(q + eps * e)[0] - distances(q - eps * e)[0]) / (2 * eps) for e in np.eye(N_DOF)])
    np.testing.assert_allclose(D, D_fd, atol=1e-8)


def _away_from_kinks(Q, margin=1e-4):
    return all(np.min(np.abs(EPS - distances(q)[0])) > margin for q in np.atleast_2d(Q))


def test_support_factor_value_and_jacobian(fd, rng):
    f = collision_factor(fd.X(1), distances, EPS, 0.03, n_pairs=4)
    active_seen = inactive_seen = 0
    tried = 0
    while tried < 20:
        x = rng.uniform(-np.pi, np.pi, size=2 * N_DOF)
        if not _away_from_kinks(x[:N_DOF]):
            continue
        tried += 1
        values = fd.make_values({fd.X(1): x})
        d, D = distances(x[:N_DOF])
        e = f.unwhitenedError(values)
        np.testing.assert_allclose(e, np.maximum(EPS - d, 0.0), atol=1e-15)
        (H,) = fd.check(f, values, atol=1e-7)
        active = d < EPS
        np.testing.assert_allclose(H[active, :N_DOF], -D[active], atol=1e-15)
        np.testing.assert_array_equal(H[~active], 0.0)
        np.testing.assert_array_equal(H[:, N_DOF:], 0.0)
        active_seen += active.sum()
        inactive_seen += (~active).sum()
    assert active_seen > 0 and inactive_seen > 0


@pytest.mark.parametrize("n_interp", [1, 3])
def test_interpolated_factor_value_and_jacobians(fd, rng, n_interp):
    interp = GPInterpolator(0.25, 1e3, N_DOF, n_interp)
    f = interpolated_collision_factor(fd.X(0), fd.X(1), interp, distances, EPS, 0.03, n_pairs=4)
    assert f.dim() == 4 * n_interp
    checked = active_seen = 0
    while checked < 8:
        x_i = rng.uniform(-np.pi, np.pi, size=2 * N_DOF)
        x_j = x_i + rng.normal(scale=0.5, size=2 * N_DOF)
        Q = interp.interpolate_positions(x_i, x_j)
        if not _away_from_kinks(Q):
            continue
        checked += 1
        values = fd.make_values({fd.X(0): x_i, fd.X(1): x_j})
        expected = np.concatenate([np.maximum(EPS - distances(q)[0], 0.0) for q in Q])
        e = f.unwhitenedError(values)
        np.testing.assert_allclose(e, expected, atol=1e-15)
        active_seen += np.count_nonzero(e)
        H_i, H_j = fd.check(f, values, atol=1e-7)
        assert H_i.shape == H_j.shape == (4 * n_interp, 2 * N_DOF)
    assert active_seen > 0


def test_pair_count_sources(fd):
    assert collision_factor(fd.X(0), distances, EPS, [0.03] * 4).dim() == 4
    assert collision_factor(fd.X(0), distances, [EPS] * 4, 0.03).dim() == 4

    class Checker:
        n_pairs = 4

        def __call__(self, q):
            return distances(q)

    assert collision_factor(fd.X(0), Checker(), EPS, 0.03).dim() == 4
    interp = GPInterpolator(0.25, 1e3, N_DOF, 2)
    assert interpolated_collision_factor(fd.X(0), fd.X(1), interp, Checker(), EPS, 0.03).dim() == 8
    with pytest.raises(InvalidInputError):
        collision_factor(fd.X(0), distances, EPS, 0.03)
    with pytest.raises(InvalidInputError):
        collision_factor(fd.X(0), distances, EPS, [0.03] * 4, n_pairs=3)


def test_pair_count_from_partial_of_bound_method(fd, rng):
    """``partial(checker.signed_distances, data)``: P comes from ``checker.n_pairs``."""

    class Checker:
        n_pairs = 4

        def signed_distances(self, data, q, with_jacobian=True):
            d, D = distances(q)
            return d, (D if with_jacobian else None)

    checker = Checker()
    fn = partial(checker.signed_distances, object())
    f = collision_factor(fd.X(0), fn, EPS, 0.03)
    assert f.dim() == 4
    interp = GPInterpolator(0.25, 1e3, N_DOF, 3)
    fi = interpolated_collision_factor(fd.X(0), fd.X(1), interp, fn, EPS, 0.03)
    assert fi.dim() == 12
    values = fd.make_values({fd.X(0): rng.normal(size=2 * N_DOF), fd.X(1): rng.normal(size=2 * N_DOF)})
    fd.linearized_jacobians(fi, values)
    with pytest.raises(InvalidInputError):
        collision_factor(fd.X(0), fn, EPS, 0.03, n_pairs=5)


def test_distance_only_fn_is_used_without_jacobians(fd, rng):
    calls = {"full": 0, "only": 0}

    def full(q):
        calls["full"] += 1
        return distances(q)

    def only(q):
        calls["only"] += 1
        return distances(q)[0]

    interp = GPInterpolator(0.25, 1e3, N_DOF, 3)
    values = fd.make_values({fd.X(0): rng.normal(size=2 * N_DOF), fd.X(1): rng.normal(size=2 * N_DOF)})
    fs = collision_factor(fd.X(0), full, EPS, 0.03, n_pairs=4, distance_only_fn=only)
    fi = interpolated_collision_factor(fd.X(0), fd.X(1), interp, full, EPS, 0.03, n_pairs=4, distance_only_fn=only)
    e_s, e_i = fs.error(values), fi.error(values)
    assert calls == {"full": 0, "only": 4}
    fs.linearize(values)
    fi.linearize(values)
    assert calls == {"full": 4, "only": 4}
    assert collision_factor(fd.X(0), distances, EPS, 0.03, n_pairs=4).error(values) == pytest.approx(e_s)
    assert interpolated_collision_factor(fd.X(0), fd.X(1), interp, distances, EPS, 0.03, n_pairs=4).error(
        values
    ) == pytest.approx(e_i)


def test_wrong_distance_shape_is_reported(fd):
    f = collision_factor(fd.X(0), distances, EPS, 0.03, n_pairs=5)
    values = fd.make_values({fd.X(0): np.zeros(2 * N_DOF)})
    with pytest.raises(InvalidInputError):
        f.error(values)
    with pytest.raises(InvalidInputError):
        f.linearize(values)


def test_lm_pushes_tip_out_of_the_margin(fd):
    """A collision factor plus a weak prior: LM moves the configuration out of the safety margin."""
    from manip_planner.factors.linear import state_prior_factor

    # Start with the tip inside disc 0 (penetrating by about 0.6 m).
    x0 = np.array([-0.5, 1.8, 0.0, 0.0, 0.0, 0.0])
    d0 = distances(x0[:N_DOF])[0]
    assert d0[0] < EPS
    graph = gtsam.NonlinearFactorGraph()
    graph.add(collision_factor(fd.X(0), distances, EPS, 1e-3, n_pairs=4))
    graph.add(state_prior_factor(fd.X(0), x0, 1.0))
    result = gtsam.LevenbergMarquardtOptimizer(
        graph, fd.make_values({fd.X(0): x0}), gtsam.LevenbergMarquardtParams()
    ).optimize()
    d = distances(result.atVector(fd.X(0))[:N_DOF])[0]
    assert np.all(d > EPS - 1e-3)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(epsilon=-0.1),
        dict(epsilon=[0.1, 0.2]),
        dict(sigma=0.0),
        dict(distance_fn=None),
        dict(n_pairs=0),
        dict(n_pairs=2.5),
        dict(distance_only_fn="d"),
    ],
)
def test_invalid_inputs(fd, kwargs):
    args = dict(key=fd.X(0), distance_fn=distances, epsilon=EPS, sigma=0.03, n_pairs=4)
    args.update(kwargs)
    with pytest.raises(InvalidInputError):
        collision_factor(**args)
