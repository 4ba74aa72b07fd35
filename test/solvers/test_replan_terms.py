"""The replanner's graph as batch-solver terms: the same error and Gauss-Newton terms as the gtsam graph."""

import numpy as np
import pytest

from manip_planner.exceptions import InvalidInputError
from manip_planner.factors import linear
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.scenarios import UNCONSTRAINED
from manip_planner.solvers.chain_terms import LinearSystem
from manip_planner.solvers.graph import X, states_to_values
from manip_planner.solvers.replan_terms import _linear_rows, problem_error, problem_error_by_type, replan_problem
from manip_planner.solvers.replanner import Replanner


@pytest.fixture(scope="module")
def pinned(ur10):
    """A replanner after a pin at support 3 (the past dropped) and a goal move, and its terms."""
    planner = Planner(ur10)
    rp = Replanner(planner, PlanRequest(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal))
    q, qd = rp.result.trajectory.state_at(rp.times[3])
    rp.fix_state(3, q + 0.01, qd)
    rp.move_goal(UNCONSTRAINED.goal + np.array([0.0, 0.05, 0.0]))
    rp.update()
    tg = rp.current_graph()
    N = planner.config.n_support
    data = ur10.create_data()
    problem = replan_problem(
        tg, [X(i) for i in range(N + 1)], 2 * ur10.n_dof, ur10, lambda: data, rp.spec.goal_position, None
    )
    return rp, tg, problem


@pytest.mark.parametrize("scale", [0.0, 0.01, 0.1])
def test_error_equals_the_gtsam_graph(pinned, scale):
    rp, tg, problem = pinned
    states = rp._states + scale * np.random.default_rng(0).normal(size=rp._states.shape)
    values = states_to_values(states)
    assert problem_error(problem, states) == pytest.approx(tg.graph.error(values), rel=1e-9)
    want = tg.error_by_type(values)
    got = problem_error_by_type(problem, states)
    assert got.keys() == want.keys()
    for kind, value in want.items():
        assert got[kind] == pytest.approx(value, rel=1e-9, abs=1e-12), kind
    assert "fixed_state" in got and "start" not in got  # the pin replaced the past


def test_linear_rows_gradient_matches_central_differences():
    """The rows read from gtsam's linear factors: -A^T r equals minus the error's gradient."""
    N, n = 3, 2
    D = 2 * n
    keys = [X(i) for i in range(N + 1)]
    rng = np.random.default_rng(1)
    factors = [
        linear.state_prior_factor(X(1), rng.normal(size=D), 0.1),
        linear.end_velocity_factor(X(N), n, 0.2),
        linear.gp_prior_factor(X(0), X(1), 0.1, 1.0, n),
    ]
    groups = _linear_rows("mixed", factors, keys, D)  # as many factors as intervals, not one on each
    system = LinearSystem(groups, N + 1)
    states = rng.normal(size=(N + 1, D))
    assert system.error(states) == pytest.approx(sum(f.error(states_to_values(states)) for f in factors), rel=1e-12)
    # add_normal's right-hand side is -grad(error); compare with central differences
    Dg, U, Atb = np.zeros((N + 1, D, D)), np.zeros((N, D, D)), np.zeros((N + 1, D))
    system.add_normal(states, Dg, U, Atb)
    h = 1e-6
    grad = np.zeros_like(states)
    for i in range(N + 1):
        for j in range(D):
            up, down = states.copy(), states.copy()
            up[i, j] += h
            down[i, j] -= h
            grad[i, j] = (system.error(up) - system.error(down)) / (2 * h)
    np.testing.assert_allclose(Atb, -grad, rtol=1e-6, atol=1e-6)


def test_linear_rows_reject_factors_on_distant_supports():
    keys = [X(i) for i in range(4)]
    far = linear.gp_prior_factor(X(0), X(2), 0.1, 1.0, 2)
    with pytest.raises(InvalidInputError):
        _linear_rows("gp_prior", [far], keys, 4)
