"""iSAM2 replanning: equivalence with batch solves of the same graph, changes, input checks."""

import numpy as np
import pytest

from manip_planner.collision import ArmCollisionChecker
from manip_planner.exceptions import InvalidInputError
from manip_planner.graph import states_to_values
from manip_planner.obstacles import Box
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.replanner import Replanner
from manip_planner.scenarios import UNCONSTRAINED
from manip_planner.solver import optimize_graph

GOAL_TOL = 1e-3  # m
COST_TOL = 0.01  # relative
#: Errors closer than this are equal (chi-square: 0.05 is a total whitened residual of 0.3 sigma);
#: it matters only for plain GPMP2, whose optimum has an error of ~1e-3.
COST_FLOOR = 0.05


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


def _check_equivalent(rp, planner, start_states, result):
    assert result.method == "isam2"
    assert result.success, result.message
    assert result.goal_error_m <= GOAL_TOL
    e_isam, e_from_isam, e_from_batch = _batch_errors(rp, planner, start_states)
    assert e_isam == pytest.approx(result.final_error, rel=1e-9)
    assert e_isam <= (1 + COST_TOL) * e_from_isam + COST_FLOOR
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
    rp = Replanner(planner, request_, max_update_iterations=1)
    rp.move_goal(UNCONSTRAINED.goal + np.array([0.05, 0.0, 0.0]))
    result = rp.update()
    assert result.iterations == 1
    assert not result.success or result.iterations <= 1


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_isam2_goal_move_under_acceleration_limits(ur10, sign):
    from manip_planner.io.joint_limits_file import load_joint_limits
    from manip_planner.limit_check import check_trajectory_limits

    robot = load_joint_limits("", ur10)
    rp = Replanner(Planner(robot), PlanRequest(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal))
    rp.move_goal(UNCONSTRAINED.goal + sign * np.array([0.05, 0.0, 0.0]))
    result = rp.update()
    # the goal change is blended in over the free supports (moving q_N alone breaks the
    # last interval's acceleration limit and every iSAM2 step was rejected)
    assert result.success and result.method == "isam2", result.message
    assert check_trajectory_limits(result.trajectory, robot.limits) is None
