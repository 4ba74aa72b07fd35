"""SingularityBatch: all singularity factors of a graph in one kernel call, against the gtsam factors."""

from dataclasses import replace

import gtsam
import numpy as np
import pytest

from manip_planner.config import PlannerConfig
from manip_planner.exceptions import InvalidInputError
from manip_planner.factors.singularity import SingularityBatch
from manip_planner.kinematics.manipulability import ManipulabilityModel
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.scenarios import UNCONSTRAINED
from manip_planner.solvers.chain_lm import LMSettings, optimize_chain
from manip_planner.solvers.graph import X, states_to_values, values_to_states


@pytest.fixture(scope="module", params=[0.3, 0.0], ids=["huber", "gaussian"])
def planner(ur10, request):
    cfg = PlannerConfig().with_changes(**UNCONSTRAINED.config, singularity_huber=request.param)
    return Planner(ur10, cfg)


@pytest.fixture(scope="module")
def graph(planner):
    problem = planner.prepare(PlanRequest(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal))
    tg = planner.builder.build(replace(problem.spec, sigma_singularity=0.01))
    return tg, values_to_states(problem.initial, planner.config.n_support)


def _states(base, rng, scale):
    X_ = base.copy()
    X_[1:] += rng.normal(scale=scale, size=X_[1:].shape)
    return X_


def _singularity_only(tg, batch):
    g = gtsam.NonlinearFactorGraph()
    for i in batch.indices:
        g.add(tg.graph.at(i))
    return g


def test_graph_has_one_batch_standing_for_every_singularity_factor(graph):
    tg, _ = graph
    assert [type(b) for b in tg.batched].count(SingularityBatch) == 1  # other groups: collision costs
    assert sorted(tg.batched[0].indices) == [i for i, k in enumerate(tg.types) if k == "singularity"]


@pytest.mark.parametrize("scale", [0.0, 0.05, 0.5])
def test_batch_error_equals_the_gtsam_factors_error(graph, rng, scale):
    tg, base = graph
    batch = tg.batched[0]
    for _ in range(3):
        states = _states(base, rng, scale)
        expected = float(_singularity_only(tg, batch).error(states_to_values(states)))
        assert expected > 0.0
        assert batch.error(states) == pytest.approx(expected, rel=1e-10)


@pytest.mark.parametrize("scale", [0.0, 0.05, 0.5])
def test_batch_normal_equations_equal_the_gtsam_linearization(graph, rng, scale):
    tg, base = graph
    batch = tg.batched[0]
    n_blocks, D = base.shape
    for _ in range(3):
        states = _states(base, rng, scale)
        lin = _singularity_only(tg, batch).linearize(states_to_values(states))
        # The factors have no rows on the first supports: zero factors keep every key in the ordering.
        order = gtsam.Ordering()
        for i in range(n_blocks):
            lin.add(X(i), np.zeros((D, D)), np.zeros(D), gtsam.noiseModel.Unit.Create(D))
            order.push_back(X(i))
        H, eta = lin.hessian(order)
        Dg_ref = np.stack([H[D * k : D * k + D, D * k : D * k + D] for k in range(n_blocks)])
        U_ref = np.stack([H[D * k : D * k + D, D * k + D : D * k + 2 * D] for k in range(n_blocks - 1)])
        Atb_ref = eta.reshape(n_blocks, D)
        Dg, U, Atb = np.zeros((n_blocks, D, D)), np.zeros((n_blocks - 1, D, D)), np.zeros((n_blocks, D))
        batch.add_normal(states, Dg, U, Atb)
        scale_H = np.abs(Dg_ref).max()
        np.testing.assert_allclose(Dg, Dg_ref, rtol=1e-9, atol=1e-11 * scale_H)
        np.testing.assert_allclose(U, U_ref, rtol=1e-9, atol=1e-11 * scale_H)
        np.testing.assert_allclose(Atb, Atb_ref, rtol=1e-9, atol=1e-11 * np.abs(Atb_ref).max())


def test_batch_gradient_matches_central_differences_of_its_error(graph, rng):
    """-A^T b is the gradient of the (robust) error: checks the chain rule through the GP interpolation."""
    tg, base = graph
    batch = tg.batched[0]
    states = _states(base, rng, 0.2)
    n_blocks, D = states.shape
    Dg, U, Atb = np.zeros((n_blocks, D, D)), np.zeros((n_blocks - 1, D, D)), np.zeros((n_blocks, D))
    batch.add_normal(states, Dg, U, Atb)
    eps = 1e-6
    numeric = np.zeros_like(states)
    for k in range(n_blocks):
        for c in range(D):
            plus, minus = states.copy(), states.copy()
            plus[k, c] += eps
            minus[k, c] -= eps
            numeric[k, c] = (batch.error(plus) - batch.error(minus)) / (2 * eps)
    np.testing.assert_allclose(-Atb, numeric, rtol=1e-5, atol=1e-5 * np.abs(numeric).max())


def test_support_factor_costs_use_the_batched_kernel_and_match_the_hessian_path(planner, ur10, rng):
    costs = planner.builder.singularity_costs()
    model = planner.manipulability
    data = ur10.create_data()
    for _ in range(5):
        q = ur10.random_configuration(rng)
        h, g = costs["cost_fn"](q)
        h_ref, g_ref = model.cost_and_gradient(data, q)
        assert h == pytest.approx(h_ref, rel=1e-10, abs=1e-12)
        assert costs["cost_only_fn"](q) == pytest.approx(h_ref, rel=1e-10, abs=1e-12)
        np.testing.assert_allclose(g, g_ref, rtol=1e-7, atol=1e-9 * max(1.0, np.abs(g_ref).max()))


def test_chain_lm_with_the_batch_takes_the_same_steps_as_with_the_gtsam_factors(planner, graph):
    tg, base = graph
    settings = LMSettings(max_iterations=8, lambda_initial=1.0)
    fast = optimize_chain(tg.graph, tg.hinges, base, settings, tg.goal_indices, batched=tg.batched)
    slow = optimize_chain(tg.graph, tg.hinges, base, settings, tg.goal_indices)
    assert fast.iterations == slow.iterations > 0
    assert fast.error == pytest.approx(slow.error, rel=1e-9)
    np.testing.assert_allclose(fast.states, slow.states, rtol=1e-9, atol=1e-9)


def test_batch_rejects_inconsistent_layouts(ur10):
    model = ManipulabilityModel(ur10)
    data = ur10.create_data()

    def fns():
        return (lambda Q: model.costs_and_gradients(data, Q), lambda Q: model.costs(data, Q))

    with pytest.raises(InvalidInputError):
        SingularityBatch([0, 1], [1], [], None, *fns(), sigma=0.01)
    with pytest.raises(InvalidInputError):
        SingularityBatch([0, 1], [1], [1], None, *fns(), sigma=0.01)
    with pytest.raises(InvalidInputError):
        SingularityBatch([0], [1], [], None, *fns(), sigma=0.0)


def test_non_finite_kernel_output_stops_the_solve_as_diverged(graph):
    tg, base = graph
    real = tg.batched[0]
    bad = SingularityBatch(
        real.indices,
        real.supports,
        real.intervals,
        real.interpolator,
        lambda Q: (np.full(Q.shape[0], np.nan), np.zeros(Q.shape)),
        real._cost_only,
        sigma=0.01,
    )
    res = optimize_chain(tg.graph, tg.hinges, base, LMSettings(max_iterations=3), tg.goal_indices, batched=[bad])
    assert not res.finite
    assert res.iterations == 0


def test_reweighted_batch_equals_the_batch_built_at_that_sigma(planner, graph, rng):
    tg, base = graph
    problem = planner.prepare(PlanRequest(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal))
    built = planner.builder.build(replace(problem.spec, sigma_singularity=0.1))
    stage = planner.builder.reweighted_singularity(tg, 0.1)
    assert stage.graph is tg.graph and stage.batched[0].indices == tg.batched[0].indices
    states = _states(base, rng, 0.05)
    assert stage.batched[0].error(states) == pytest.approx(built.batched[0].error(states), rel=1e-12)
    assert stage.batched[0].error(states) != pytest.approx(tg.batched[0].error(states), rel=1e-3)
    n_blocks, D = states.shape
    terms = []
    for b in (stage.batched[0], built.batched[0]):
        Dg, U, Atb = np.zeros((n_blocks, D, D)), np.zeros((n_blocks - 1, D, D)), np.zeros((n_blocks, D))
        b.add_normal(states, Dg, U, Atb)
        terms.append((Dg, U, Atb))
    for a, b in zip(*terms):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14 * np.abs(b).max())
