"""iSAM2 replanning: equivalence with batch solves of the same graph, changes, input checks."""

import numpy as np
import pytest

from manip_planner.collision.arm import ArmCollisionChecker
from manip_planner.collision.obstacles import Box
from manip_planner.exceptions import InvalidInputError
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.scenarios import UNCONSTRAINED
from manip_planner.solvers.batch import optimize_graph
from manip_planner.solvers.graph import states_to_values
from manip_planner.solvers.replanner import Replanner

GOAL_TOL = 1e-3  # m
#: Relative: how much lower a batch solve of the replanner's graph from the pre-change trajectory
#: may end. The update starts from the last trajectory projected onto the moved goal (METHOD.md
#: section 6), which on the paper scenario's +5 cm move reaches a minimum 1.04 % above the one
#: the batch solve from the unprojected trajectory finds (the only case above 1 % here).
COST_TOL = 0.02
#: Errors closer than this are equal (chi-square: 0.05 is a total whitened residual of 0.3 sigma);
#: it matters only for plain GPMP2, whose optimum has an error of ~1e-3.
COST_FLOOR = 0.05
#: How much further a batch solve from the iSAM2 result may lower the error on the moved-goal
#: problems under acceleration limits (relative). The polish stops at a relative decrease of
#: 3e-3 per step; a batch LM continued from it then lowered the error by at most 2.4 % on 15
#: moved goals, while batch plans from scratch leave up to 13 % (8 random UR10 goals, the
#: shipped limits, measured by continuing the same LM from their results).
STATIONARY_TOL = 0.03


@pytest.fixture(scope="module")
def planner(ur10):
    return Planner(ur10)


@pytest.fixture(scope="module")
def request_(planner):
    return PlanRequest(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal)


def _batch_errors(rp, planner, start_states):
    """Error of the replanner's graph at its estimate, and after batch LM from it and from start_states."""
    tg = rp.current_graph()
    e_isam = tg.graph.error(rp.estimate())
    from_isam = optimize_graph(tg, rp.estimate(), planner.config)
    from_batch = optimize_graph(tg, states_to_values(start_states), planner.config)
    assert from_isam.finite and from_batch.finite
    return e_isam, tg.graph.error(from_isam.values), tg.graph.error(from_batch.values)


def _check_equivalent(rp, planner, start_states, result, stationary_tol=COST_TOL):
    assert result.method == "isam2"
    assert result.success, result.message
    assert result.goal_error_m <= GOAL_TOL
    e_isam, e_from_isam, e_from_batch = _batch_errors(rp, planner, start_states)
    assert e_isam == pytest.approx(result.final_error, rel=1e-9)
    assert e_isam <= (1 + stationary_tol) * e_from_isam + COST_FLOOR
    assert e_isam <= (1 + COST_TOL) * e_from_batch + COST_FLOOR


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_move_goal_matches_a_batch_solve_of_the_same_graph(planner, request_, sign):
    rp = Replanner(planner, request_)
    assert rp.result.method == "batch-lm" and rp.result.success
    before = rp.result.trajectory.states.copy()
    goal = UNCONSTRAINED.goal + sign * np.array([0.05, 0.0, 0.0])
    rp.move_goal(goal)
    result = rp.update()
    _check_equivalent(rp, planner, before, result)
    np.testing.assert_allclose(rp.request.goal_position, goal)
    assert sum(1 for k in rp.current_graph().types if k == "goal") == 1
    assert "proximal" not in rp.current_graph().types


def test_fix_state_and_move_goal(planner, request_):
    rp = Replanner(planner, request_)
    before = rp.result.trajectory.states.copy()
    k = rp.support_index_at(0.5)
    assert rp.times[k] >= 0.5 - 1e-9 and (k == 0 or rp.times[k - 1] < 0.5)
    q, qd = rp.result.trajectory.state_at(rp.times[k])
    q_meas = q + 0.01
    rp.fix_state(k, q_meas, qd)
    rp.fix_state(k, q_meas, qd)  # a second pin replaces the first
    rp.move_goal(UNCONSTRAINED.goal + np.array([0.0, 0.05, 0.0]))
    result = rp.update()
    _check_equivalent(rp, planner, before, result)
    assert sum(1 for t in rp.current_graph().types if t == "fixed_state") == 1
    np.testing.assert_allclose(result.trajectory.states[k, :6], q_meas, atol=1e-3)
    # a later pin on another support replaces it
    rp.fix_state(k + 1, result.trajectory.states[k + 1, :6], result.trajectory.states[k + 1, 6:])
    result2 = rp.update()
    assert result2.success, result2.message
    assert sum(1 for t in rp.current_graph().types if t == "fixed_state") == 1


def test_update_without_changes_does_not_raise_the_error(planner, request_):
    rp = Replanner(planner, request_)
    err_before = rp.result.final_error
    result = rp.update()
    assert result.success, result.message
    assert result.final_error <= err_before * (1 + 1e-9)
    assert result.goal_error_m <= GOAL_TOL


def test_add_and_remove_obstacle(planner, request_, ur10):
    rp = Replanner(planner, request_)
    samples = rp.result.sampled.positions
    data = ur10.create_data()
    # a box below the tool at mid-trajectory, ~4 cm from the arm: inside the safety distance
    mid = ur10.tool_position(data, samples[len(samples) // 2])
    box = Box(center=mid + np.array([0.0, 0.0, -0.13]), size=(0.1, 0.1, 0.1), name="crate")
    before = min(ArmCollisionChecker(ur10, planner.capsules, [box]).min_clearance(data, q)[0] for q in samples)
    assert 0.0 < before < planner.config.epsilon
    rp.add_obstacle(box)
    with pytest.raises(InvalidInputError):
        rp.add_obstacle(box)  # same name
    start = rp.estimate()
    result = rp.update()
    _check_equivalent(rp, planner, np.array([start.atVector(k) for k in start.keys()]), result)
    assert result.extras["isam2_updates"] >= 1  # an obstacle change takes iSAM2 steps before the polish
    assert "collision" in rp.current_graph().types
    assert result.error_by_factor["collision"] > 0.0  # within the safety distance: active
    assert result.min_clearance_m is not None and result.min_clearance_m >= 0.0
    rp.remove_obstacle("crate")
    with pytest.raises(InvalidInputError):
        rp.remove_obstacle("crate")
    result = rp.update()
    assert result.success, result.message
    assert "collision" not in rp.current_graph().types
    assert result.min_clearance_m is None


@pytest.mark.parametrize("k", [-1, 11, 2.5, True, "3", None])
def test_invalid_support_index_is_rejected(planner, request_, k):
    rp = Replanner(planner, request_)
    with pytest.raises(InvalidInputError) as err:
        rp.fix_state(k, UNCONSTRAINED.start)
    assert err.value.field == "k"


@pytest.mark.parametrize(
    "q, qd, field",
    [
        ([0.0, np.nan, 0.0, 0.0, 0.0, 0.0], None, "q"),
        ([0.0] * 5, None, "q"),
        ([0.0] * 6, [0.0, 0.0, np.inf, 0.0, 0.0, 0.0], "qd"),
    ],
)
def test_invalid_state_is_rejected(planner, request_, q, qd, field):
    rp = Replanner(planner, request_)
    with pytest.raises(InvalidInputError) as err:
        rp.fix_state(3, q, qd)
    assert err.value.field == field


def test_invalid_goal_and_time_are_rejected(planner, request_):
    rp = Replanner(planner, request_)
    with pytest.raises(InvalidInputError):
        rp.move_goal([0.5, np.nan, 0.5])
    with pytest.raises(InvalidInputError):
        rp.support_index_at(float("nan"))
    assert rp.support_index_at(-1.0) == 0 and rp.support_index_at(99.0) == planner.config.n_support


def test_plain_gpmp2_replanning(planner):
    rp = Replanner(
        planner, PlanRequest(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal, use_singularity=False)
    )
    before = rp.result.trajectory.states.copy()
    rp.move_goal(UNCONSTRAINED.goal + np.array([-0.05, 0.0, 0.0]))
    result = rp.update()
    _check_equivalent(rp, planner, before, result)


def test_iteration_limit_is_reported(planner, request_):
    # the iSAM2 iterations alone (no polish): one update, then the limit stops them
    rp = Replanner(planner, request_, max_update_iterations=1, polish=False)
    rp.move_goal(UNCONSTRAINED.goal + np.array([0.05, 0.0, 0.0]))
    result = rp.update()
    assert result.iterations == 1
    assert result.extras["isam2_updates"] == 1 and result.extras["feasibility_rounds"] == 0
    # with the polish a goal move takes no iSAM2 step (the warm start stands in for them,
    # METHOD.md section 6) and the polish finishes
    rp = Replanner(planner, request_, max_update_iterations=1)
    rp.move_goal(UNCONSTRAINED.goal + np.array([0.05, 0.0, 0.0]))
    result = rp.update()
    assert result.extras["isam2_updates"] == 0 and result.iterations > 1
    assert result.success, result.message


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_isam2_goal_move_under_acceleration_limits(ur10, sign):
    from manip_planner.io.joint_limits_file import load_joint_limits
    from manip_planner.trajectory.limit_check import check_trajectory_limits

    robot = load_joint_limits("", ur10)
    rp = Replanner(Planner(robot), PlanRequest(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal))
    rp.move_goal(UNCONSTRAINED.goal + sign * np.array([0.05, 0.0, 0.0]))
    result = rp.update()
    # the goal change is blended in over the free supports (moving q_N alone breaks the
    # last interval's acceleration limit and every iSAM2 step was rejected)
    assert result.success and result.method == "isam2", result.message
    assert check_trajectory_limits(result.trajectory, robot.limits) is None


@pytest.fixture(scope="module")
def shipped(ur10):
    """The UR10 with the shipped joint limits (10 rad/s^2 on every joint) and its planner."""
    from manip_planner.io.joint_limits_file import load_joint_limits

    robot = load_joint_limits("", ur10)
    assert np.all(np.isfinite(robot.limits.acceleration))
    return robot, Planner(robot)


def _random_goals(robot, n, seed):
    """Tool positions of random configurations near a generic start (not tuned to a scenario)."""
    rng = np.random.default_rng(seed)
    data = robot.create_data()
    start = np.array([0.0, -1.3, 1.4, -1.6, -1.57, 0.0])
    return start, [robot.tool_position(data, start + rng.uniform(-0.35, 0.35, 6)) for _ in range(n)]


@pytest.mark.parametrize("seed", [3, 4])
def test_moved_goals_during_execution_under_acceleration_limits(shipped, seed):
    """As the node replans: pin the support at the execution time to the measured state, move the goal 2 cm."""
    from manip_planner.trajectory.limit_check import check_limits

    robot, planner = shipped
    start, goals = _random_goals(robot, 1, seed)
    rp = Replanner(planner, PlanRequest(start_q=start, goal_position=goals[0]))
    assert rp.result.success, rp.result.message
    rng = np.random.default_rng(seed)
    for t in (0.15, 0.3, 0.45):
        before = rp.estimate()
        before = np.array([before.atVector(key) for key in before.keys()])
        k = rp.support_index_at(t)
        q, qd = rp.result.trajectory.state_at(t)
        rp.fix_state(k, q, qd)
        angle = rng.uniform(0.0, 2.0 * np.pi)
        rp.move_goal(goals[0] + 0.02 * np.array([np.cos(angle), np.sin(angle), 0.0]))
        result = rp.update()
        _check_equivalent(rp, planner, before, result, STATIONARY_TOL)
        # the samples the node publishes (from the pinned support) pass the one limit check
        s = planner.sample(result.trajectory, 0.01, t_start=float(rp.times[k]))
        assert check_limits(robot.limits, s.joint_names, s.times, s.positions, s.velocities) is None
        np.testing.assert_allclose(result.trajectory.states[k], np.concatenate([q, qd]), atol=1e-4)
        # the past (t < t_k) is not planned: no limit, singularity or start factor on it, and its
        # supports lie on the constant-velocity extrapolation back from the pinned state
        graph = rp.current_graph()
        from manip_planner.solvers.graph import X

        for i, kind in enumerate(graph.types):
            if kind in ("start", "limits", "acceleration_limits", "singularity"):
                keys = list(graph.graph.at(i).keys())
                assert max(keys) > X(k) or keys == [X(k)], (kind, keys)
        x = result.trajectory.states
        for i in range(k):
            np.testing.assert_allclose(x[i, 6:], x[k, 6:], atol=1e-12)
            np.testing.assert_allclose(x[i, :6], x[k, :6] + (rp.times[i] - rp.times[k]) * x[k, 6:], atol=1e-12)


def test_feasibility_round_escalates_limits_and_boundary_priors_in_isam2(shipped):
    robot, planner = shipped
    start, goals = _random_goals(robot, 1, 5)
    rp = Replanner(planner, PlanRequest(start_q=start, goal_position=goals[0]))
    k = rp.support_index_at(0.3)
    q, qd = rp.result.trajectory.state_at(0.3)
    rp.fix_state(k, q, qd)
    rp.update()
    graph = rp.current_graph()
    weight = rp._limit_weight
    inv_before = {(graph.types[h.index], h.first): h.inv_sigma.copy() for h in graph.hinges}
    error_before = graph.error_by_type(rp.estimate())
    rp._escalate(limits=True, goal=False)
    growth = planner.config.feasibility_penalty_growth
    assert rp._limit_weight == pytest.approx(weight * growth)
    graph = rp.current_graph()
    assert sorted(graph.types) == sorted(rp.current_graph().types)
    assert sum(1 for t in graph.types if t == "fixed_state") == 1 and sum(1 for t in graph.types if t == "goal") == 1
    inv_after = {(graph.types[h.index], h.first): h.inv_sigma for h in graph.hinges}
    assert inv_after.keys() == inv_before.keys()
    for key, inv in inv_after.items():
        np.testing.assert_allclose(inv, inv_before[key] * growth)
    # the priors' errors scale with the weight squared; the estimate stays where it was
    error_after = graph.error_by_type(rp.estimate())
    assert "start" not in graph.types  # the past before the pinned support is not planned
    # (rel 1e-5: the pinned state sits ~1e-9 from its pin under a 1e-6 sigma, and the whitened residual
    # A x - A x_pin of the linear factor loses ~eps |x| / |x - x_pin| ~ 1e-6 of its digits)
    for kind in ("end_velocity", "fixed_state"):
        assert error_after[kind] == pytest.approx(error_before[kind] * growth**2, rel=1e-5, abs=1e-12)
    result = rp.update()
    assert result.success and result.method == "isam2", result.message


def test_error_graph_with_batched_singularity_equals_the_gtsam_error(planner, request_):
    from manip_planner.solvers.replan_steps import ErrorGraph

    rp = Replanner(planner, request_)
    rp.move_goal(UNCONSTRAINED.goal + np.array([0.0, 0.04, 0.0]))
    rp.update()
    tg = rp.current_graph()
    batched = {tg.types[b.indices[0]]: len(b.indices) for b in tg.batched}
    for kind in ("singularity", "self_collision"):
        assert batched[kind] == sum(1 for t in tg.types if t == kind)
    rng = np.random.default_rng(0)
    states = rp._states + rng.normal(scale=0.05, size=rp._states.shape)
    assert ErrorGraph(tg).error(states) == pytest.approx(tg.graph.error(states_to_values(states)), rel=1e-9)


def test_bounded_polish_stays_feasible(shipped):
    """A polish bound (a latency budget) caps the iterations; the result must still pass the limit check."""
    from manip_planner.trajectory.limit_check import check_limits

    robot, planner = shipped
    start, goals = _random_goals(robot, 1, 6)
    rp = Replanner(planner, PlanRequest(start_q=start, goal_position=goals[0]), max_polish_iterations=2)
    for t in (0.1, 0.2, 0.3):
        k = rp.support_index_at(t)
        q, qd = rp.result.trajectory.state_at(t)
        rp.fix_state(k, q, qd)
        rp.move_goal(goals[0] + np.array([0.0, 0.01 * t / 0.1, 0.0]))
        result = rp.update()
        assert result.success, result.message
        rounds = result.extras["feasibility_rounds"]
        assert result.iterations <= result.extras["isam2_updates"] + 2 * (rounds + 1)
        s = planner.sample(result.trajectory, 0.01, t_start=float(rp.times[k]))
        assert check_limits(robot.limits, s.joint_names, s.times, s.positions, s.velocities) is None
        assert result.goal_error_m <= planner.config.goal_tolerance


def test_error_by_type_with_batched_singularity_matches_the_graph(planner, request_):
    from manip_planner.solvers.replan_steps import ErrorGraph

    rp = Replanner(planner, request_)
    tg = rp.current_graph()
    states = rp._states + np.random.default_rng(1).normal(scale=0.03, size=rp._states.shape)
    got = ErrorGraph(tg).error_by_type(states)
    want = tg.error_by_type(states_to_values(states))
    assert got.keys() == want.keys()
    for kind, value in want.items():
        assert got[kind] == pytest.approx(value, rel=1e-9, abs=1e-12), kind


def test_queued_changes_reach_isam2_with_an_obstacle_update(planner, request_, ur10):
    """Goal moves and pins only queue their factors; the next update that takes iSAM2 steps applies them all."""
    rp = Replanner(planner, request_)
    for step, t in enumerate((0.2, 0.4, 0.6)):
        k = rp.support_index_at(t)
        q, qd = rp.result.trajectory.state_at(rp.times[k])
        rp.fix_state(k, q, qd)
        rp.move_goal(UNCONSTRAINED.goal + np.array([0.0, 0.01 * (step + 1), 0.0]))
        result = rp.update()
        assert result.success, result.message
        assert result.extras["isam2_updates"] == 0
    assert rp._pending_types  # the pin and the goal wait for iSAM2
    types_before = sorted(rp.current_graph().types)
    data = ur10.create_data()
    mid = ur10.tool_position(data, rp.result.sampled.positions[-1])
    rp.add_obstacle(Box(center=mid + np.array([0.0, 0.0, -0.25]), size=(0.1, 0.1, 0.1), name="low"))
    result = rp.update()
    assert result.success, result.message
    assert result.extras["isam2_updates"] >= 1
    assert not rp._pending_types and not rp._pending_remove
    graph = rp.current_graph()
    assert sorted(t for t in graph.types if t != "collision") == types_before
    assert sum(1 for t in graph.types if t == "goal") == 1 and sum(1 for t in graph.types if t == "fixed_state") == 1
    # iSAM2 holds exactly the problem's factors (plus the proximal priors of its iterations)
    held = [kind for i, kind in enumerate(rp._types) if i not in rp._removed and kind not in ("", "proximal")]
    assert sorted(held) == sorted(graph.types)
