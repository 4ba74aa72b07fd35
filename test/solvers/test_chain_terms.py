"""The batch solver's numpy terms against the gtsam graph they stand for (METHOD.md section 18).

The lean path (:meth:`FactorBuilder.chain_problem`: constant normal blocks of the linear
factors, the direct goal kernel, the batched singularity group, the cached structure
re-weighted per round and stage) must give the same errors and Gauss-Newton systems as
gtsam's linearization of ``FactorBuilder.build`` of the same spec, at random states and
weights, and the same solve.
"""

from dataclasses import replace

import numpy as np
import pytest

from manip_planner.collision.obstacles import Box
from manip_planner.config import PlannerConfig
from manip_planner.io.joint_limits_file import load_joint_limits
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.solvers.batch import solve_batch
from manip_planner.solvers.chain_lm import HingeRows, LMSettings, _normal_blocks, optimize_chain, optimize_problem
from manip_planner.solvers.graph import states_to_values, values_to_states
from manip_planner.solvers.trajectory_graph import TrajectoryGraph

START = (0.0, -1.2, 0.001, -1.2, 0.001, 0.0)
GOAL = (1.035, 0.595, 0.212)
TABLE = (Box(center=(0.8, -0.1, 0.5), size=(0.6, 0.6, 0.05), name="table_top"),)


@pytest.fixture(scope="module")
def robot():
    return load_joint_limits("", RobotModel.ur10())


@pytest.fixture(scope="module")
def planner(robot):
    return Planner(robot, PlannerConfig().with_changes(sigma_singularity=1e-2, qc=1e3))


@pytest.fixture(scope="module")
def table_planner(robot):
    cfg = PlannerConfig().with_changes(sigma_singularity=0.1, qc=1e3, sigma_obstacle=float(np.sqrt(1e-3)))
    return Planner(robot, cfg, TABLE)


def _gtsam_model(tg, X):
    """Error per type and the normal equations of every non-hinge factor, by gtsam's linearization."""
    import gtsam

    hinge_index = {h.index for h in tg.hinges}
    smooth = gtsam.NonlinearFactorGraph()
    for i in range(tg.graph.size()):
        if i not in hinge_index:
            smooth.add(tg.graph.at(i))
    values = states_to_values(X)
    Dg, U, Atb, _ = _normal_blocks(smooth.linearize(values), X.shape[0], X.shape[1])
    return tg.error_by_type(values), float(smooth.error(values)), Dg, U, Atb


def _lean_model(problem, X):
    n_blocks, D = X.shape
    Dg, U, Atb = np.zeros((n_blocks, D, D)), np.zeros((n_blocks - 1, D, D)), np.zeros((n_blocks, D))
    for term in problem.terms:
        term.add_normal(X, Dg, U, Atb)
    return float(sum(t.error(X) for t in problem.terms)), Dg, U, Atb


def _specs(planner, rng):
    req = PlanRequest(start_q=START, goal_position=GOAL)
    spec = planner.prepare(req).spec
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    R *= np.sign(np.linalg.det(R))
    return {
        "paper": replace(spec, sigma_singularity=1e-2),
        "escalated": replace(spec, sigma_singularity=0.1, limit_weight=10.0, boundary_weight=10.0, goal_weight=3.0),
        "gpmp2": replace(spec, use_singularity=False, acceleration_hinges=False),
        "pose goal": replace(spec, goal_rotation=R, goal_weight=2.0),
    }


@pytest.mark.parametrize("which", ["paper", "escalated", "gpmp2", "pose goal"])
def test_lean_terms_equal_the_gtsam_linearization(planner, rng, which):
    spec = _specs(planner, rng)[which]
    builder = planner.builder
    tg = builder.build(spec)
    problem = builder.chain_problem(spec)
    base = values_to_states(planner.prepare(PlanRequest(start_q=START, goal_position=GOAL)).initial, 10)
    for _ in range(3):
        X = base + rng.normal(scale=0.05, size=base.shape)
        by_type, smooth_error, Dg, U, Atb = _gtsam_model(tg, X)
        lean_error, lDg, lU, lAtb = _lean_model(problem, X)
        assert lean_error == pytest.approx(smooth_error, rel=1e-10)
        for a, b in ((lDg, Dg), (lU, U), (lAtb, Atb)):
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * np.abs(b).max())
        # the exact hinges are the limit factors' error, per type
        hinge_rows = problem.hinges
        lean_hinges = hinge_rows.cost_by_type(hinge_rows.z(X))
        for kind in ("limits", "acceleration_limits"):
            if kind in by_type:
                assert lean_hinges.get(kind, 0.0) == pytest.approx(by_type[kind], rel=1e-10, abs=1e-12)
            else:
                assert kind not in lean_hinges


def test_collision_and_self_collision_terms_equal_the_graph(table_planner, rng):
    spec = table_planner.prepare(PlanRequest(start_q=START, goal_position=GOAL)).spec
    tg = table_planner.builder.build(spec)
    problem = table_planner.builder.chain_problem(spec)
    X = values_to_states(table_planner.prepare(PlanRequest(start_q=START, goal_position=GOAL)).initial, 10)
    X = X + rng.normal(scale=0.02, size=X.shape)
    by_type, smooth_error, Dg, U, Atb = _gtsam_model(tg, X)
    assert by_type.get("collision", 0.0) > 0.0  # the initialization passes through the table
    lean_error, lDg, lU, lAtb = _lean_model(problem, X)
    assert lean_error == pytest.approx(smooth_error, rel=1e-10)
    for a, b in ((lDg, Dg), (lU, U), (lAtb, Atb)):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * np.abs(b).max())


def test_lean_solve_equals_the_graph_solve(planner):
    """Same LM iteration on the lean terms and on the gtsam graph (optimize_chain linearizes by gtsam)."""
    problem_ = planner.prepare(PlanRequest(start_q=START, goal_position=GOAL))
    spec = replace(problem_.spec, sigma_singularity=1e-2)
    tg = planner.builder.build(spec)
    X0 = values_to_states(problem_.initial, 10)
    settings = LMSettings(max_iterations=30, relative_error_tol=1e-2, absolute_error_tol=1e-3, lambda_initial=1.0)
    via_gtsam = optimize_chain(tg.graph, tg.hinges, X0, settings, tg.goal_indices, batched=tg.batched)
    lean = optimize_problem(planner.builder.chain_problem(spec), X0, settings)
    assert lean.iterations == via_gtsam.iterations and lean.iterations > 3
    np.testing.assert_allclose(lean.states, via_gtsam.states, rtol=1e-9, atol=1e-9)
    assert lean.error == pytest.approx(via_gtsam.error, rel=1e-9)
    # the error per type of the lean result is the gtsam graph's at its states
    expected = tg.error_by_type(states_to_values(lean.states))
    assert lean.error_by_type.keys() == expected.keys()
    for kind, value in expected.items():
        assert lean.error_by_type[kind] == pytest.approx(value, rel=1e-9, abs=1e-12)


def test_structure_is_cached_and_reweighted_not_rebuilt(planner, monkeypatch):
    from manip_planner.solvers import chain_graph

    spec = planner.prepare(PlanRequest(start_q=START, goal_position=GOAL)).spec
    built = []
    original = chain_graph.ChainStructure.__init__

    def counting(self, *args, **kwargs):
        built.append(1)
        original(self, *args, **kwargs)

    monkeypatch.setattr(chain_graph.ChainStructure, "__init__", counting)
    planner.builder._chains.clear()
    planner.builder.chain_problem(spec)
    planner.builder.chain_problem(replace(spec, limit_weight=4.0, boundary_weight=4.0, goal_weight=2.0))
    planner.builder.chain_problem(replace(spec, sigma_singularity=0.5, start_state=spec.start_state + 0.01))
    assert len(built) == 1
    planner.builder.chain_problem(replace(spec, duration=spec.duration * 1.1))  # another structure
    assert len(built) == 2


def test_solve_outcome_graph_is_built_on_first_use_and_matches_the_report(planner):
    problem = planner.prepare(PlanRequest(start_q=START, goal_position=GOAL))
    outcome = solve_batch(planner.builder, problem.spec, problem.initial)
    assert isinstance(outcome.graph, TrajectoryGraph) and not outcome.graph.is_built
    graph_error = float(outcome.graph.graph.error(outcome.values))
    assert outcome.graph.is_built
    assert outcome.final_error == pytest.approx(graph_error, rel=1e-9)
    by_type = outcome.graph.error_by_type(outcome.values)
    assert set(by_type) == set(outcome.error_by_factor)
    for kind, value in by_type.items():
        assert outcome.error_by_factor[kind] == pytest.approx(value, rel=1e-9, abs=1e-12)
    fresh = planner.builder.build(replace(problem.spec, sigma_singularity=planner.config.singularity_stages()[-1]))
    assert outcome.graph.types == fresh.types and outcome.graph.goal_indices == fresh.goal_indices


def test_hinge_rows_reweighting_and_split(rng):
    from manip_planner.solvers.chain_lm import LinearHinge

    D = 2
    hinges = [
        LinearHinge(0, 0, rng.normal(size=(3, D)), rng.normal(size=(3, D)), -np.ones(3), np.ones(3), np.full(3, 2.0)),
        LinearHinge(
            1,
            1,
            rng.normal(size=(2, D)),
            rng.normal(size=(2, D)),
            -np.ones(2),
            np.ones(2),
            np.ones(2),
            kind="acceleration_limits",
        ),
    ]
    rows = HingeRows(hinges, 3, D)
    X = rng.normal(scale=3.0, size=(3, D))
    split = rows.cost_by_type(rows.z(X))
    assert sum(split.values()) == pytest.approx(rows.cost(rows.z(X)), rel=1e-14)
    heavier = rows.reweighted({"acceleration_limits": 3.0})
    z = rows.z(X)
    assert heavier.cost_by_type(z)["acceleration_limits"] == pytest.approx(9.0 * split["acceleration_limits"])
    assert heavier.cost_by_type(z)["limits"] == pytest.approx(split["limits"])
    assert rows.cost_by_type(z) == split  # the original is unchanged


def test_batched_terms_without_a_type_are_reported_under_their_factors_type():
    from manip_planner.solvers.chain_graph import _with_kind
    from manip_planner.solvers.chain_terms import term_errors_by_type

    class Bare:
        indices = (3, 4)

        def error(self, X):
            return 2.5

        def add_normal(self, X, Dg, U, Atb):
            Dg += 1.0

    wrapped = _with_kind(Bare(), {"collision"})
    X = np.zeros((3, 2))
    assert term_errors_by_type(wrapped, X, wrapped.error(X)) == {"collision": 2.5}
    Dg = np.zeros((3, 2, 2))
    wrapped.add_normal(X, Dg, np.zeros((2, 2, 2)), np.zeros((3, 2)))
    assert np.all(Dg == 1.0)
    mixed = Bare()
    assert _with_kind(mixed, {"collision", "self_collision"}) is mixed


def test_linear_system_stacks_groups_with_repeated_intervals(rng):
    """The stacked residual of all groups (zero-padded per interval) is that of each group's rows."""
    from manip_planner.solvers.chain_terms import LinearRows, LinearSystem

    D, n_blocks = 3, 5
    groups = [
        LinearRows("a", [0, 1, 2, 3], rng.normal(size=(4, 2, 2 * D)), rng.normal(size=(4, 2))),
        LinearRows("b", [2, 2, 0], rng.normal(size=(3, 4, 2 * D)), rng.normal(size=(3, 4))),  # interval 2 twice
        LinearRows.unary("c", n_blocks - 1, n_blocks, rng.normal(size=(3, D)), rng.normal(size=3)),
    ]
    system = LinearSystem(groups, n_blocks)
    X = rng.normal(size=(n_blocks, D))
    assert system.error(X) == pytest.approx(sum(g.error(X) for g in groups), rel=1e-13)
    Dg, U, Atb = np.zeros((n_blocks, D, D)), np.zeros((n_blocks - 1, D, D)), np.zeros((n_blocks, D))
    system.add_normal(X, Dg, U, Atb)
    expected = np.zeros((n_blocks, D))
    for g in groups:
        h = np.einsum("kmi,km->ki", g.M, g.residual(X))
        np.subtract.at(expected, g.ts, h[:, :D])
        np.subtract.at(expected, g.ts + 1, h[:, D:])
    np.testing.assert_allclose(Atb, expected, rtol=1e-12, atol=1e-12)
