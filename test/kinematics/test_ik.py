"""Damped least-squares IK and the reach check."""

import numpy as np
import pinocchio as pin
import pytest

from manip_planner.exceptions import InvalidInputError, UnreachableGoalError
from manip_planner.kinematics.ik import IKResult, check_goal_reachable, reach_radius, solve_position_ik


def test_position_ik_reaches_fk_goals_from_random_starts(ur10, ur10_data, rng):
    for _ in range(40):
        goal = ur10.tool_position(ur10_data, ur10.random_configuration(rng))
        q0 = ur10.random_configuration(rng)
        result = solve_position_ik(ur10, ur10_data, goal, q0)
        assert isinstance(result, IKResult) and result.converged
        assert result.position_error_m < 1e-6
        assert np.linalg.norm(ur10.tool_position(ur10_data, result.q) - goal) < 1e-5
        assert ur10.limits.contains(result.q) and result.iterations >= 1


def test_pose_ik_reaches_fk_poses(ur10, ur10_data, rng):
    for _ in range(20):
        q_goal = ur10.random_configuration(rng)
        bMt = ur10.tool_placement(ur10_data, q_goal)
        q0 = np.clip(q_goal + rng.normal(0.0, 0.5, 6), ur10.limits.lower, ur10.limits.upper)
        result = solve_position_ik(ur10, ur10_data, bMt.translation, q0, goal_rotation=bMt.rotation)
        assert result.converged and result.position_error_m < 1e-6 and result.orientation_error_rad < 1e-6
        reached = ur10.tool_placement(ur10_data, result.q)
        assert np.linalg.norm(reached.translation - bMt.translation) < 1e-5
        assert np.linalg.norm(pin.log3(reached.rotation @ bMt.rotation.T)) < 1e-5


def test_ik_from_a_solution_returns_it(ur10, ur10_data, rng):
    q = ur10.random_configuration(rng)
    result = solve_position_ik(ur10, ur10_data, ur10.tool_position(ur10_data, q), q)
    assert result.converged and result.iterations == 0
    np.testing.assert_array_equal(result.q, q)


def test_ik_is_deterministic(ur10, ur10_data):
    goal, q0 = np.array([0.6, -0.4, 0.3]), np.zeros(6)
    a = solve_position_ik(ur10, ur10_data, goal, q0)
    b = solve_position_ik(ur10, ur10_data, goal, q0)
    np.testing.assert_array_equal(a.q, b.q)


def test_ik_respects_joint_limits(ur10, ur10_data):
    # Start outside the elbow range (+-pi): the start is clipped and the result stays inside.
    q0 = np.array([0.0, -1.0, 4.0, 0.0, 1.0, 0.0])
    result = solve_position_ik(ur10, ur10_data, [0.5, 0.5, 0.5], q0)
    assert result.converged and ur10.limits.contains(result.q)


def test_unreachable_goal_does_not_converge(ur10, ur10_data):
    result = solve_position_ik(ur10, ur10_data, [3.0, 0.0, 0.0], np.zeros(6), restarts=1)
    assert not result.converged and result.position_error_m > 1.0


def test_reach_radius_of_the_ur10(ur10, ur10_data, rng):
    reach = reach_radius(ur10)
    # Sum of the UR10's link offsets (m), from the shoulder to tool0.
    expected = 0.220941 + np.hypot(0.1719, 0.612) + 0.5723 + 0.1149 + 0.1157 + 0.0922
    assert reach == pytest.approx(expected, abs=1e-9)
    shoulder = np.array([0.0, 0.0, 0.1273])
    far = max(
        np.linalg.norm(ur10.tool_position(ur10_data, ur10.random_configuration(rng)) - shoulder) for _ in range(2000)
    )
    assert far <= reach  # an upper bound ...
    assert far > 0.7 * reach  # ... and not a vacuous one


def test_check_goal_reachable(ur10):
    assert check_goal_reachable(ur10, [0.8, 0.2, 0.4]) == pytest.approx(np.linalg.norm([0.8, 0.2, 0.4 - 0.1273]))
    with pytest.raises(UnreachableGoalError) as info:
        check_goal_reachable(ur10, [2.0, 0.0, 0.1273])
    assert info.value.distance_m == pytest.approx(2.0) and info.value.reach_m == pytest.approx(reach_radius(ur10))
    assert info.value.code == "goal_unreachable"


@pytest.mark.parametrize("goal", [[0.5, np.nan, 0.2], [np.inf, 0, 0], [0.5, 0.2], [0.1, 0.2, 0.3, 0.4], "abc"])
def test_invalid_goals_raise(ur10, ur10_data, goal):
    with pytest.raises(InvalidInputError) as info:
        check_goal_reachable(ur10, goal)
    assert info.value.field == "goal_position"
    with pytest.raises(InvalidInputError):
        solve_position_ik(ur10, ur10_data, goal, np.zeros(6))


@pytest.mark.parametrize(
    "kwargs",
    [
        {"q0": np.zeros(5)},
        {"q0": np.full(6, np.nan)},
        {"goal_rotation": np.eye(2)},
        {"goal_rotation": 2.0 * np.eye(3)},
        {"goal_rotation": np.diag([1.0, 1.0, -1.0])},
        {"max_iterations": 0},
        {"damping": 0.0},
        {"tol": -1.0},
        {"restarts": -1},
    ],
)
def test_invalid_settings_raise(ur10, ur10_data, kwargs):
    args = {"goal_position": [0.5, 0.2, 0.3], "q0": np.zeros(6)}
    args.update(kwargs)
    with pytest.raises(InvalidInputError):
        solve_position_ik(ur10, ur10_data, **args)
