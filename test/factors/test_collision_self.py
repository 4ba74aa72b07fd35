"""Self-collision hinge factors (support and batched interpolated states): Jacobians vs central differences."""

from functools import partial

import numpy as np
import pytest

from manip_planner.collision.self_collision import SelfCollisionChecker
from manip_planner.factors.collision import collision_factor, interpolated_collision_factor
from manip_planner.io.srdf_file import load_srdf
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.trajectory.gp import GPInterpolator


def _distances_only(checker, data, q):
    return checker.signed_distances(data, q, with_jacobian=False)[0]


def _batch_distances_only(checker, data, Q):
    return checker.signed_distances_batch(data, Q, with_jacobian=False)[0]


@pytest.fixture(scope="module")
def panda():
    return RobotModel.panda()


@pytest.fixture(scope="module", params=["ur10", "panda"])
def setup(request, ur10, panda):
    robot = {"ur10": ur10, "panda": panda}[request.param]
    checker = SelfCollisionChecker.for_robot(robot, srdf_xml=load_srdf("", robot))
    # a margin large enough that some pairs are active at random configurations
    return robot, checker, 0.25


def _away_from_kinks(checker, robot, Q, eps, margin=1e-4):
    """No hinge switching and no crossing cores within the FD step of any state."""
    data = robot.create_data()
    d, _ = checker.signed_distances_batch(data, np.atleast_2d(Q), with_jacobian=False)
    return np.min(np.abs(eps - d)) > margin and np.min(np.abs(d + checker._rsum)) > 1e-3


def test_support_factor_jacobian(fd, setup, rng):
    robot, checker, eps = setup
    n = robot.n_dof
    data = robot.create_data()
    f = collision_factor(
        fd.X(1),
        partial(checker.signed_distances, data),
        epsilon=eps,
        sigma=0.03,
        n_pairs=checker.n_pairs,
        distance_only_fn=partial(_distances_only, checker, robot.create_data()),
    )
    active = tested = 0
    while tested < 6:
        q = robot.random_configuration(rng)
        if not _away_from_kinks(checker, robot, q, eps):
            continue
        values = fd.make_values({fd.X(1): np.concatenate([q, rng.normal(size=n)])})
        (H,) = fd.check(f, values, atol=2e-6, rtol=1e-6)
        assert np.all(H[:, n:] == 0.0)
        e = f.unwhitenedError(values)
        active += int(np.any(e > 0.0))
        d, _ = checker.signed_distances(data, q, with_jacobian=False)
        np.testing.assert_allclose(e, np.maximum(eps - d, 0.0), atol=1e-12)
        tested += 1
    assert active >= 1


def test_interpolated_batched_factor_jacobian(fd, setup, rng):
    robot, checker, eps = setup
    n = robot.n_dof
    interp = GPInterpolator(0.2, 1e3, n, 4)
    f = interpolated_collision_factor(
        fd.X(0),
        fd.X(1),
        interp,
        None,
        epsilon=eps,
        sigma=0.03,
        n_pairs=checker.n_pairs,
        batch_distance_fn=partial(checker.signed_distances_batch, robot.create_data()),
        batch_distance_only_fn=partial(_batch_distances_only, checker, robot.create_data()),
    )
    tested = active = 0
    while tested < 4:
        q0 = robot.random_configuration(rng)
        q1 = np.clip(q0 + rng.normal(scale=0.3, size=n), robot.limits.lower, robot.limits.upper)
        x0 = np.concatenate([q0, rng.normal(scale=0.5, size=n)])
        x1 = np.concatenate([q1, rng.normal(scale=0.5, size=n)])
        Q = interp.interpolate_positions(x0, x1)
        if not _away_from_kinks(checker, robot, Q, eps):
            continue
        values = fd.make_values({fd.X(0): x0, fd.X(1): x1})
        fd.check(f, values, atol=2e-6, rtol=1e-6)
        e = f.unwhitenedError(values)
        assert e.shape == (interp.n_interp * checker.n_pairs,)
        active += int(np.any(e > 0.0))
        tested += 1
    assert active >= 1


def test_batched_and_per_state_interpolated_factors_agree(fd, ur10, rng):
    checker = SelfCollisionChecker.for_robot(ur10, srdf_xml=load_srdf("", ur10))
    interp = GPInterpolator(0.2, 1e3, 6, 4)
    eps = 0.3
    batched = interpolated_collision_factor(
        fd.X(0),
        fd.X(1),
        interp,
        None,
        epsilon=eps,
        sigma=0.03,
        n_pairs=checker.n_pairs,
        batch_distance_fn=partial(checker.signed_distances_batch, ur10.create_data()),
    )
    per_state = interpolated_collision_factor(
        fd.X(0), fd.X(1), interp, partial(checker.signed_distances, ur10.create_data()), eps, 0.03
    )
    values = fd.make_values({fd.X(0): rng.normal(size=12), fd.X(1): rng.normal(size=12)})
    np.testing.assert_allclose(batched.unwhitenedError(values), per_state.unwhitenedError(values), atol=1e-14)
    (A1, _), (A2, _) = fd.linearized_jacobians(batched, values), fd.linearized_jacobians(per_state, values)
    for a, b in zip(A1, A2):
        np.testing.assert_allclose(a, b, atol=1e-12)
