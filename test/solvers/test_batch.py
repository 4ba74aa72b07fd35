"""Batch solver: the chain Levenberg-Marquardt, status reporting, numerical failures."""

from dataclasses import replace

import gtsam
import numpy as np
import pytest

from manip_planner.config import PlannerConfig
from manip_planner.factors import linear
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.results import PlanStatus
from manip_planner.scenarios import UNCONSTRAINED
from manip_planner.solvers import chain_lm
from manip_planner.solvers.batch import optimize, optimize_graph, optimize_stage, solve_batch
from manip_planner.solvers.chain_lm import LinearHinge, LMSettings, hinge_cost, optimize_chain
from manip_planner.solvers.graph import X, states_to_values, values_to_states


@pytest.fixture(scope="module")
def planner(ur10):
    return Planner(ur10)


@pytest.fixture(scope="module")
def problem(planner):
    return planner.prepare(PlanRequest(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal))


# ---------------------------------------------------------------------------- linear algebra
def _random_block_system(rng, n, D):
    A = rng.normal(size=(3 * n * D, n * D))
    for r in range(A.shape[0]):  # keep a chain: each row touches two neighbouring blocks
        k = r % (n - 1)
        A[r, : k * D] = 0.0
        A[r, (k + 2) * D :] = 0.0
    H = A.T @ A + np.eye(n * D)
    Dg = np.stack([H[k * D : (k + 1) * D, k * D : (k + 1) * D] for k in range(n)])
    U = np.stack([H[k * D : (k + 1) * D, (k + 1) * D : (k + 2) * D] for k in range(n - 1)])
    return H, Dg, U


def test_block_tridiagonal_solve_matches_dense(rng):
    for n, D in ((2, 3), (7, 4), (30, 2)):
        H, Dg, U = _random_block_system(rng, n, D)
        rhs = rng.normal(size=(n, D))
        d = chain_lm._solve(Dg, U, rhs)
        np.testing.assert_allclose(d.ravel(), np.linalg.solve(H, rhs.ravel()), rtol=1e-9, atol=1e-10)
        assert chain_lm._quad(Dg, U, d) == pytest.approx(d.ravel() @ H @ d.ravel(), rel=1e-10)


def test_normal_blocks_match_gtsam_hessian(planner, problem):
    tg = planner.builder.build(replace(problem.spec, sigma_singularity=0.01))
    lin = tg.graph.linearize(problem.initial)
    N = planner.config.n_support
    order = gtsam.Ordering()
    for i in range(N + 1):
        order.push_back(X(i))
    H, eta = lin.hessian(order)
    Dg, U, Atb, _ = chain_lm._normal_blocks(lin, N + 1, 12)
    for k in range(N + 1):
        np.testing.assert_allclose(Dg[k], H[12 * k : 12 * k + 12, 12 * k : 12 * k + 12], rtol=1e-9, atol=1e-6)
    for k in range(N):
        np.testing.assert_allclose(U[k], H[12 * k : 12 * k + 12, 12 * k + 12 : 12 * k + 24], rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(Atb.ravel(), eta, rtol=1e-9, atol=1e-6)


def test_hinge_rows_reproduce_the_limit_factor_errors(planner, problem, rng):
    tg = planner.builder.build(replace(problem.spec, sigma_singularity=0.01))
    states = values_to_states(problem.initial, planner.config.n_support)
    states[:, 6:] += rng.normal(scale=3.0, size=states[:, 6:].shape)  # speeds over the limits
    values = states_to_values(states)
    gtsam_limits = tg.error_by_type(values)["limits"]
    assert gtsam_limits > 1.0
    assert hinge_cost(tg.hinges, states) == pytest.approx(gtsam_limits, rel=1e-10)
    assert sorted(h.index for h in tg.hinges) == [i for i, k in enumerate(tg.types) if k == "limits"]


def test_damped_step_is_the_minimizer_of_the_piecewise_quadratic_model(rng):
    """A 1-D check: min 1/2 h d^2 - g d + 1/2 w^2 max(0, z0 + d - hi)^2 + mu/2 d^2."""
    hinge = LinearHinge(
        index=0,
        first=0,
        A_first=np.array([[1.0]]),
        A_second=np.array([[0.0]]),
        lower=np.array([-np.inf]),
        upper=np.array([1.0]),
        inv_sigma=np.array([10.0]),
    )
    rows = chain_lm.HingeRows([hinge], 2, 1)
    Dg = np.array([[[1.0]], [[1.0]]])
    U = np.zeros((1, 1, 1))
    Atb = np.array([[5.0], [0.0]])  # the smooth model alone would step to d = 5
    z0 = rows.z(np.zeros((2, 1)))
    d, predicted = chain_lm._damped_step(Dg, U, Atb, rows, z0, mu=0.0)
    # stationarity of 1/2 d^2 - 5 d + 50 (d - 1)^2 for d > 1: d = (5 + 100) / 101
    assert d[0, 0] == pytest.approx(105.0 / 101.0, rel=1e-9)
    model = -(5.0 * d[0, 0] - 0.5 * d[0, 0] ** 2) + 50.0 * (d[0, 0] - 1.0) ** 2
    assert predicted == pytest.approx(-model, rel=1e-9)


def test_chain_lm_solves_a_linear_least_squares_problem_exactly(rng):
    graph = gtsam.NonlinearFactorGraph()
    targets = rng.normal(size=(4, 2))
    for i in range(4):
        graph.add(linear.state_prior_factor(X(i), targets[i], 0.1))
    for i in range(3):
        graph.add(linear.linear_container_factor([(X(i), np.eye(2)), (X(i + 1), -np.eye(2))], np.zeros(2)))
    res = optimize_chain(
        graph, [], np.zeros((4, 2)), LMSettings(max_iterations=50, relative_error_tol=1e-12, absolute_error_tol=1e-14)
    )
    M = np.zeros((4 * 2 + 3 * 2, 8))
    b = np.zeros(14)
    for i in range(4):
        M[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = 10.0 * np.eye(2)
        b[2 * i : 2 * i + 2] = 10.0 * targets[i]
    for i in range(3):
        M[8 + 2 * i : 10 + 2 * i, 2 * i : 2 * i + 2] = np.eye(2)
        M[8 + 2 * i : 10 + 2 * i, 2 * i + 2 : 2 * i + 4] = -np.eye(2)
    expected = np.linalg.lstsq(M, b, rcond=None)[0].reshape(4, 2)
    assert res.finite and not res.hit_limit
    np.testing.assert_allclose(res.states, expected, atol=1e-6)


def test_non_chain_graph_is_rejected(rng):
    graph = gtsam.NonlinearFactorGraph()
    graph.add(linear.linear_container_factor([(X(0), np.eye(2)), (X(2), -np.eye(2))], np.zeros(2)))
    for i in range(3):
        graph.add(linear.state_prior_factor(X(i), np.zeros(2), 1.0))
    from manip_planner.exceptions import InvalidInputError

    with pytest.raises(InvalidInputError):
        optimize_chain(graph, [], np.ones((3, 2)))


# ---------------------------------------------------------------------------- status and failures
def test_iteration_limit_is_reported(planner):
    tight = planner.with_config(PlannerConfig(max_iterations=2, singularity_continuation=(), feasibility_rounds=0))
    result = tight.plan(PlanRequest(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal))
    # the first attempt stops at the limit; fallbacks (if it fails) add their own iterations
    assert result.attempts[0].iterations == 2
    assert result.iterations == sum(a.iterations for a in result.attempts)
    assert result.status in (PlanStatus.ITERATION_LIMIT, PlanStatus.GOAL_NOT_REACHED, PlanStatus.LIMIT_VIOLATION)
    outcome = solve_batch(
        tight.builder,
        tight.prepare(PlanRequest(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal)).spec,
        tight.prepare(PlanRequest(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal)).initial,
    )
    assert outcome.hit_iteration_limit and outcome.finite


def test_converged_plan_reports_converged(planner):
    result = planner.plan(
        PlanRequest(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal, use_singularity=False)
    )
    assert result.status == PlanStatus.CONVERGED, result.message
    assert result.iterations >= 1


def test_gauss_newton_failure_becomes_a_diverged_outcome(planner, problem):
    """gtsam's Gauss-Newton raises "Indeterminant linear system" here; the solver reports it."""
    gn = planner.with_config(PlannerConfig(solver="gn", singularity_continuation=()))
    outcome = solve_batch(gn.builder, problem.spec, problem.initial)
    if outcome.finite:
        pytest.skip("Gauss-Newton happened to succeed on this machine")
    assert outcome.failure and np.isnan(outcome.final_error)
    result = gn.make_result(problem.spec, outcome, 0.0, 0.01, method="batch-gn")
    assert result.status == PlanStatus.DIVERGED and "diverged" in result.message


def test_indeterminate_system_is_caught(planner):
    """An unconstrained variable: gtsam raises RuntimeError, optimize_stage returns a failure."""
    graph = gtsam.NonlinearFactorGraph()
    graph.add(linear.state_prior_factor(X(0), np.ones(2), 1.0))
    graph.add(linear.linear_container_factor([(X(0), np.eye(2)), (X(1), np.zeros((2, 2)))], np.zeros(2)))
    values = states_to_values(np.zeros((2, 2)))
    res = optimize_stage(graph, values, PlannerConfig(solver="gn"))
    assert not res.finite and "RuntimeError" in res.failure
    values_out, iterations, hit = optimize(graph, values, PlannerConfig(solver="gn"))
    assert iterations == 0 and not hit


def test_non_finite_error_is_diverged_not_a_crash():
    def nan_error(this, values, H):
        if H is not None:
            H[0] = np.ones((1, 2))
        return np.array([np.nan])

    graph = gtsam.NonlinearFactorGraph()
    graph.add(linear.state_prior_factor(X(0), np.zeros(2), 1.0))
    graph.add(linear.state_prior_factor(X(1), np.zeros(2), 1.0))
    graph.add(gtsam.CustomFactor(gtsam.noiseModel.Unit.Create(1), [X(1)], nan_error))
    res = optimize_stage(graph, states_to_values(np.ones((2, 2))), PlannerConfig())
    assert not res.finite and res.failure


def test_lm_reaches_the_goal_of_plain_gpmp2(planner):
    result = planner.plan(
        PlanRequest(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal, use_singularity=False)
    )
    assert result.success, result.message
    assert result.goal_error_m < 1e-3


@pytest.mark.parametrize("solver", ["gn", "dogleg"])
def test_gtsam_solvers_never_raise(planner, solver):
    """Gauss-Newton and Dogleg may fail on these ill-conditioned systems: a status, not an exception."""
    p = planner.with_config(PlannerConfig(solver=solver))
    result = p.plan(PlanRequest(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal, use_singularity=False))
    assert result.success or result.status == PlanStatus.DIVERGED
    if result.status == PlanStatus.DIVERGED:
        assert "Indeterminate" in result.message or "non-finite" in result.message
    assert result.method == f"batch-{solver}"


def test_stage_warm_start_keeps_the_solution(planner, problem):
    """Re-solving a converged stage from its solution takes few iterations and keeps its error."""
    tg = planner.builder.build(replace(problem.spec, sigma_singularity=0.01))
    first = optimize_graph(tg, problem.initial, planner.config)
    again = optimize_graph(tg, first.values, planner.config, lambda_initial=first.lambda_final)
    assert tg.graph.error(again.values) <= tg.graph.error(first.values) * (1 + 1e-9)
    assert again.iterations <= 5
