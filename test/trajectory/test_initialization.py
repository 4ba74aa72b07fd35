"""Null-space manipulability ascent of the initial end configuration."""

import numpy as np
import pytest

from manip_planner.exceptions import InvalidInputError
from manip_planner.kinematics.ik import solve_position_ik
from manip_planner.kinematics.manipulability import ManipulabilityModel
from manip_planner.scenarios import UNCONSTRAINED
from manip_planner.trajectory.initialization import manipulability_ascent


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
