"""The reactive manipulability-gradient baseline of the experiments."""

import numpy as np

from manip_planner.cli.reactive import _null_share, run_reactive
from manip_planner.scenarios import UNCONSTRAINED


def test_reactive_reaches_the_goal_within_speed_limits(ur10):
    run = run_reactive(ur10, UNCONSTRAINED.start, UNCONSTRAINED.goal, duration=2.0, lambda_max=0.3578, null_gain=20.0)
    assert run.goal_error_m < 1e-3 and run.arrival_time_s is not None and run.arrival_time_s <= 2.5
    assert run.max_speed_ratio <= 1.0 + 1e-9
    assert run.final_manipulability > run.manipulability[0]
    assert run.positions.shape == (len(run.times), 6)


def test_null_share_keeps_every_joint_within_its_limit():
    rng = np.random.default_rng(0)
    for _ in range(200):
        vlim = rng.uniform(1, 3, 6)
        task = rng.uniform(-1, 1, 6) * vlim
        null = rng.normal(size=6) * 5
        a = _null_share(task, null, vlim)
        assert 0.0 <= a <= 1.0
        assert np.all(np.abs(task + a * null) <= vlim + 1e-9)
        if a < 1.0:  # a is the largest share: a bit more breaks a limit
            assert np.any(np.abs(task + (a + 1e-6) * null) > vlim)
