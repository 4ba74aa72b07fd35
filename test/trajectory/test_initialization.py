"""Null-space manipulability ascent of the initial end configuration."""

import numpy as np
import pytest

from manip_planner.exceptions import InvalidInputError
from manip_planner.kinematics.ik import solve_position_ik
from manip_planner.kinematics.manipulability import ManipulabilityModel
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.scenarios import UNCONSTRAINED
from manip_planner.trajectory.initialization import (
    DISTINCT,
    end_configuration_candidates,
    line_manipulability,
    manipulability_ascent,
)


@pytest.fixture(scope="module")
def panda():
    return RobotModel.panda()


@pytest.fixture
def panda_data(panda):
    return panda.create_data()


@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0), (0.05, 0.0, 0.0), (-0.1, 0.1, 0.1)])
def test_ascent_raises_manipulability_on_the_goal(ur10, ur10_data, offset):
    model = ManipulabilityModel(ur10)
    goal = UNCONSTRAINED.goal + np.array(offset)
    q_ik = solve_position_ik(ur10, ur10_data, goal, UNCONSTRAINED.start).q
    q = manipulability_ascent(model, ur10_data, goal, q_ik)
    assert np.linalg.norm(ur10.tool_position(ur10_data, q) - goal) < 1e-6
    assert model.value(ur10_data, q) >= model.value(ur10_data, q_ik)
    assert model.value(ur10_data, q) >= 0.8 * model.lambda_max
    assert np.all(q >= ur10.limits.lower) and np.all(q <= ur10.limits.upper)


def test_ascent_rejects_bad_input(ur10, ur10_data):
    model = ManipulabilityModel(ur10)
    with pytest.raises(InvalidInputError):
        manipulability_ascent(model, ur10_data, [1.0, np.nan, 0.0], UNCONSTRAINED.start)
    with pytest.raises(InvalidInputError):
        manipulability_ascent(model, ur10_data, UNCONSTRAINED.goal, [0.0] * 5)


def test_ascent_moves_an_ik_solution_next_to_a_limit(panda, panda_data):
    """Joints at a bound are held (active set) instead of stopping the ascent at its first step."""
    model = ManipulabilityModel(panda)
    q0 = np.array([-2.89, 1.76, 2.62, -3.06, 1.19, 0.94, -0.93])  # joints 1, 2 and 4 within 0.1 rad of a limit
    goal = panda.tool_position(panda_data, q0)
    q = manipulability_ascent(model, panda_data, goal, q0)
    assert np.linalg.norm(panda.tool_position(panda_data, q) - goal) < 1e-6
    assert model.value(panda_data, q) >= 1.5 * model.value(panda_data, q0)
    lower, upper = panda.limits.lower + 0.1, panda.limits.upper - 0.1
    assert np.all(q >= np.minimum(lower, q0) - 1e-12) and np.all(q <= np.maximum(upper, q0) + 1e-12)


def test_end_configuration_candidates(panda, panda_data):
    model = ManipulabilityModel(panda)
    start = np.array([0.1327, 0.9265, 1.0844, -0.3478, -0.9435, 0.1039, -1.0469])
    goal = np.array([-0.1275, -0.4356, 0.7009])
    cands = end_configuration_candidates(model, panda_data, goal, start, None, panda.limits, 1.6, seeds=8)
    assert len(cands) >= 2
    scores = [c.line_manipulability for c in cands]
    assert scores == sorted(scores, reverse=True)
    for k, c in enumerate(cands):
        assert np.linalg.norm(panda.tool_position(panda_data, c.q) - goal) < 1e-6
        assert np.all(c.q >= panda.limits.lower) and np.all(c.q <= panda.limits.upper)
        assert c.motion_time <= 1.6
        assert c.manipulability == pytest.approx(model.value(panda_data, c.q))
        assert c.line_manipulability == pytest.approx(line_manipulability(model, panda_data, start, c.q))
        for other in cands[:k]:
            assert np.max(np.abs(c.q - other.q)) >= DISTINCT
    # deterministic: the same list for the same problem
    again = end_configuration_candidates(model, panda_data, goal, start, None, panda.limits, 1.6, seeds=8)
    assert [c.q.tolist() for c in again] == [c.q.tolist() for c in cands]
    # a time budget nothing fits in leaves no candidate
    assert end_configuration_candidates(model, panda_data, goal, start, None, panda.limits, 1e-3, seeds=4) == []


def test_screening_ascent_is_the_start_of_the_full_one(panda, panda_data):
    """``ascent_iterations`` bounds the ascent of each candidate; more steps never lower lambda."""
    model = ManipulabilityModel(panda)
    start = np.array([0.1327, 0.9265, 1.0844, -0.3478, -0.9435, 0.1039, -1.0469])
    goal = np.array([-0.1275, -0.4356, 0.7009])
    raw = end_configuration_candidates(
        model, panda_data, goal, start, None, panda.limits, 1.6, seeds=8, ascent_iterations=0
    )
    short = end_configuration_candidates(
        model, panda_data, goal, start, None, panda.limits, 1.6, seeds=8, ascent_iterations=10
    )
    assert raw and short
    for c in raw:  # no ascent: plain IK solutions
        assert np.linalg.norm(panda.tool_position(panda_data, c.q) - goal) < 1e-4
    full = [manipulability_ascent(model, panda_data, goal, c.q) for c in short]
    for c, q in zip(short, full):
        assert model.value(panda_data, q) >= c.manipulability - 1e-12
        assert np.linalg.norm(panda.tool_position(panda_data, q) - goal) < 1e-6
    assert max(c.manipulability for c in short) > max(c.manipulability for c in raw)
