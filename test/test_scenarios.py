"""The benchmark scenarios are what their descriptions say."""

import numpy as np

from manip_planner.kinematics.manipulability import ManipulabilityModel
from manip_planner.scenarios import BENCH_SCENARIOS, SCENARIOS, SINGULAR_FAR


def test_paper_scenarios_stay_the_papers():
    assert set(SCENARIOS) == {"unconstrained", "table"}
    assert set(BENCH_SCENARIOS) == {"unconstrained", "singular_far", "table"}


def test_harder_singular_start_is_elbow_straight_wrist_singular_and_far(ur10, ur10_data):
    q = SINGULAR_FAR.start
    assert abs(q[2]) < 1e-3 and abs(q[4]) < 1e-3  # elbow straight, wrist singular
    model = ManipulabilityModel(ur10, lambda_max=0.3578)
    paper = ManipulabilityModel(ur10, lambda_max=0.3578).value(ur10_data, SCENARIOS["unconstrained"].start)
    assert model.value(ur10_data, q) < paper  # harder than the paper's start
    assert np.linalg.norm(ur10.tool_position(ur10_data, q) - SINGULAR_FAR.goal) > 1.0
    assert ur10.limits.contains(q)
