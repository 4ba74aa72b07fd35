"""Tests of the goal factors on the UR10, and a small end-to-end solve (METHOD.md section 5)."""

import gtsam
import numpy as np
import pinocchio as pin
import pytest

from manip_planner.exceptions import InvalidInputError
from manip_planner.factors.goal import goal_pose_factor, goal_position_factor
from manip_planner.factors.linear import end_velocity_factor, gp_prior_factor, state_prior_factor


def _random_state(robot, rng):
    # Avoid the exact ends of the +-2 pi range; any configuration is fine otherwise.
    q = 0.8 * robot.random_configuration(rng)
    return np.concatenate([q, rng.normal(size=robot.n_dof)])


def test_position_factor_value_and_jacobian(fd, ur10_robot, rng):
    robot = ur10_robot
    data = robot.create_data()
    goal = np.array([0.6, -0.4, 0.5])
    f = goal_position_factor(fd.X(10), robot, data, goal, 1e-4)
    n = robot.n_dof
    for _ in range(5):
        x = _random_state(robot, rng)
        values = fd.make_values({fd.X(10): x})
        np.testing.assert_allclose(
            f.unwhitenedError(values), robot.tool_position(robot.create_data(), x[:n]) - goal, atol=1e-14
        )
        (H,) = fd.check(f, values, atol=1e-7, rtol=1e-6)
        assert H.shape == (3, 2 * n)
        np.testing.assert_array_equal(H[:, n:], 0.0)
    assert f.error(values) == pytest.approx(0.5 * np.sum((f.unwhitenedError(values) / 1e-4) ** 2))


@pytest.mark.parametrize("angle", [0.3, 1.5, 2.8])
def test_pose_factor_value_and_jacobian(fd, ur10_robot, rng, angle):
    robot = ur10_robot
    data = robot.create_data()
    n = robot.n_dof
    for _ in range(3):
        x = _random_state(robot, rng)
        R_tool = robot.tool_placement(robot.create_data(), x[:n]).rotation
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        R_goal = R_tool @ pin.exp3(angle * axis)
        goal = np.array([0.5, 0.3, 0.4])
        f = goal_pose_factor(fd.X(5), robot, data, goal, R_goal, 1e-4, 1e-3)
        values = fd.make_values({fd.X(5): x})
        e = f.unwhitenedError(values)
        np.testing.assert_allclose(e[:3], robot.tool_position(robot.create_data(), x[:n]) - goal, atol=1e-14)
        np.testing.assert_allclose(e[3:], -angle * axis, atol=1e-10)
        np.testing.assert_allclose(e[3:], pin.log3(R_goal.T @ R_tool), atol=1e-14)
        (H,) = fd.check(f, values, atol=1e-6, rtol=1e-6)
        assert H.shape == (6, 2 * n)
        np.testing.assert_array_equal(H[:, n:], 0.0)
    np.testing.assert_allclose(f.noiseModel().sigmas(), [1e-4] * 3 + [1e-3] * 3)


def test_pose_error_only_path_matches_linearized(fd, ur10_robot, rng):
    """error() (no Jacobian, tool_placement path) equals the linearize() path's residual."""
    robot = ur10_robot
    x = _random_state(robot, rng)
    f = goal_pose_factor(fd.X(0), robot, robot.create_data(), [0.4, 0.4, 0.4], np.eye(3), 0.01, 0.1)
    values = fd.make_values({fd.X(0): x})
    _, e_lin = fd.linearized_jacobians(f, values)
    np.testing.assert_allclose(e_lin, f.unwhitenedError(values), atol=1e-13)


def _solve_reach(robot, goal_factor, q_start, N=10, T=2.0, qc=1e3):
    n = robot.n_dof
    dt = T / N
    X = lambda i: gtsam.symbol("x", i)  # noqa: E731
    graph = gtsam.NonlinearFactorGraph()
    x_start = np.concatenate([q_start, np.zeros(n)])
    graph.add(state_prior_factor(X(0), x_start, 1e-6))
    for i in range(N):
        graph.add(gp_prior_factor(X(i), X(i + 1), dt, qc, n))
    graph.add(goal_factor(X(N)))
    graph.add(end_velocity_factor(X(N), n, 1e-4))
    init = gtsam.Values()
    for i in range(N + 1):
        init.insert(X(i), x_start.copy())
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(100)
    params.setRelativeErrorTol(1e-8)
    result = gtsam.LevenbergMarquardtOptimizer(graph, init, params).optimize()
    return result, X, x_start


def test_end_to_end_ur10_reaches_goal_position(ur10_robot):
    robot = ur10_robot
    n, N = robot.n_dof, 10
    data = robot.create_data()
    q_start = np.array([0.0, -1.2, 1.5, -0.8, -1.57, 0.3])
    q_goal_cfg = np.array([0.9, -0.9, 1.1, -1.2, -1.3, 0.0])
    goal = robot.tool_position(robot.create_data(), q_goal_cfg)
    result, X, x_start = _solve_reach(
        robot, lambda key: goal_position_factor(key, robot, data, goal, 1e-4), q_start, N=N
    )
    q_N = result.atVector(X(N))[:n]
    assert np.linalg.norm(robot.tool_position(robot.create_data(), q_N) - goal) < 1e-4
    np.testing.assert_allclose(result.atVector(X(0)), x_start, atol=1e-5)
    assert np.max(np.abs(result.atVector(X(N))[n:])) < 1e-2


def test_end_to_end_ur10_reaches_goal_pose(ur10_robot):
    robot = ur10_robot
    n, N = robot.n_dof, 10
    data = robot.create_data()
    q_start = np.array([0.0, -1.2, 1.5, -0.8, -1.57, 0.3])
    bMgoal = robot.tool_placement(robot.create_data(), np.array([0.7, -1.0, 1.2, -1.0, -1.4, 0.5]))
    result, X, x_start = _solve_reach(
        robot,
        lambda key: goal_pose_factor(key, robot, data, bMgoal.translation, bMgoal.rotation, 1e-4, 1e-3),
        q_start,
        N=N,
    )
    bMtool = robot.tool_placement(robot.create_data(), result.atVector(X(N))[:n])
    assert np.linalg.norm(bMtool.translation - bMgoal.translation) < 1e-4
    assert np.linalg.norm(pin.log3(bMgoal.rotation.T @ bMtool.rotation)) < 1e-3
    np.testing.assert_allclose(result.atVector(X(0)), x_start, atol=1e-5)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(goal_position=[0.1, 0.2]),
        dict(goal_position=[0.1, np.nan, 0.2]),
        dict(sigma=0.0),
        dict(robot="ur10"),
    ],
)
def test_position_factor_invalid(fd, ur10_robot, kwargs):
    args = dict(key=fd.X(0), robot=ur10_robot, data=ur10_robot.create_data(), goal_position=[0.1, 0.2, 0.3], sigma=1e-4)
    args.update(kwargs)
    with pytest.raises(InvalidInputError):
        goal_position_factor(**args)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(goal_rotation=np.eye(3) * 2.0),
        dict(goal_rotation=np.diag([1.0, 1.0, -1.0])),
        dict(goal_rotation=np.eye(2)),
        dict(sigma_rotation=-1.0),
        dict(sigma_position=np.inf),
    ],
)
def test_pose_factor_invalid(fd, ur10_robot, kwargs):
    args = dict(
        key=fd.X(0),
        robot=ur10_robot,
        data=ur10_robot.create_data(),
        goal_position=[0.1, 0.2, 0.3],
        goal_rotation=np.eye(3),
        sigma_position=1e-4,
        sigma_rotation=1e-3,
    )
    args.update(kwargs)
    with pytest.raises(InvalidInputError):
        goal_pose_factor(**args)
