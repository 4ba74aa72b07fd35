"""Stacked configurations of the batched groups and the shared kinematics of the singularity group."""

import numpy as np
import pytest

from manip_planner.collision.self_collision import SelfCollisionChecker
from manip_planner.factors.singularity import SingularityBatch, kernel_batch_costs
from manip_planner.factors.stacked_states import interval_position_map, stacked_positions, trajectory_rows
from manip_planner.kinematics.manipulability import ManipulabilityModel
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.trajectory.gp import GPInterpolator

N, M = 6, 3


@pytest.fixture(scope="module")
def interp(ur10):
    return GPInterpolator(0.25, 1e3, ur10.n_dof, M)


def _trajectory(robot, rng):
    q = np.array([robot.random_configuration(rng) for _ in range(N + 1)])
    return np.concatenate([q, 0.3 * rng.normal(size=q.shape)], axis=1)


def test_stacked_positions_are_the_support_and_interpolated_configurations(ur10, interp, rng):
    X = _trajectory(ur10, rng)
    Q = stacked_positions(X, np.array([1, 4]), np.array([0, 3]), interval_position_map(interp))
    n = ur10.n_dof
    assert Q.shape == (2 + 2 * M, n)
    np.testing.assert_array_equal(Q[:2], X[[1, 4], :n])
    for row, t in enumerate((0, 3)):
        expected = interp.interpolate_positions(X[t], X[t + 1])
        np.testing.assert_allclose(Q[2 + row * M : 2 + (row + 1) * M], expected, rtol=1e-13, atol=1e-13)


def test_trajectory_rows_pick_a_group_stack_out_of_the_trajectory_stack(ur10, interp, rng):
    X = _trajectory(ur10, rng)
    LP = interval_position_map(interp)
    full = stacked_positions(X, np.arange(1, N + 1), np.arange(N), LP)
    supports, intervals = np.array([2, 3, 6]), np.array([2, 5])
    rows = trajectory_rows(N, M, supports, intervals)
    np.testing.assert_allclose(full[rows], stacked_positions(X, supports, intervals, LP), rtol=1e-14, atol=1e-14)
    assert trajectory_rows(N, M, np.array([0, 1]), np.array([], dtype=int)) is None  # x_0 is not in it
    assert trajectory_rows(N, M, np.array([1]), np.array([N])) is None


def _batch(robot, interp, supports, intervals):
    costs = kernel_batch_costs(ManipulabilityModel(robot, lambda_max=0.36))
    k = len(supports) + len(intervals)
    return SingularityBatch(
        range(k), supports, intervals, interp, costs["batch_cost_fn"], costs["batch_cost_only_fn"], 0.05
    )


def _normal(batch, X):
    n_blocks, D = X.shape
    Dg, U, Atb = np.zeros((n_blocks, D, D)), np.zeros((n_blocks - 1, D, D)), np.zeros((n_blocks, D))
    batch.add_normal(X, Dg, U, Atb)
    return Dg, U, Atb


@pytest.mark.parametrize(
    "supports, intervals",
    [([2, 3, 4, 5, 6], [2, 3, 4]), ([0, 2, 5], [2, 3, 4]), ([1, 3], [])],
    ids=["in-stack", "with-x0", "supports-only"],
)
def test_singularity_batch_on_the_collision_kinematics_equals_the_pinocchio_path(interp, rng, supports, intervals):
    """With a collision checker on the robot the group takes its Jacobians from the shared placements
    (supports within the trajectory stack); the error and normal equations are those of the
    pinocchio path, and the placements are those the checker then reuses."""
    plain_robot, shared_robot = RobotModel.ur10(), RobotModel.ur10()
    checker = SelfCollisionChecker.for_robot(shared_robot)
    ip = interp if intervals else None
    plain = _batch(plain_robot, ip, supports, intervals)
    shared = _batch(shared_robot, ip, supports, intervals)
    assert plain._kernel.chain() is None and shared._kernel.chain() is not None
    for _ in range(3):
        X = _trajectory(shared_robot, rng)
        assert shared.error(X) == pytest.approx(plain.error(X), rel=1e-11)
        # the shared memo now holds the placements of the trajectory stack (the collision groups' states)
        every = np.arange(N if intervals else 0)
        Q = stacked_positions(X, np.arange(1, N + 1), every, interval_position_map(interp) if intervals else None)
        assert (checker._kin._shared._memo[0] == Q.tobytes()) == (0 not in supports)
        for a, b in zip(_normal(shared, X), _normal(plain, X)):
            np.testing.assert_allclose(a, b, rtol=1e-8, atol=1e-10 * np.abs(b).max())
