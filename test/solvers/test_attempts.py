"""Executable plans: acceleration limits, feasibility rounds, fallbacks, shortest duration, deadline."""

import time

import numpy as np
import pytest

from manip_planner.config import PlannerConfig
from manip_planner.io.joint_limits_file import load_joint_limits
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.results import PlanStatus
from manip_planner.scenarios import UNCONSTRAINED
from manip_planner.solvers.chain_lm import LMSettings, optimize_chain
from manip_planner.solvers.graph import values_to_states
from manip_planner.trajectory.limit_check import check_limits, check_trajectory_limits

REQ = dict(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal)


@pytest.fixture(scope="module")
def ur10_limited(ur10):
    return Planner(load_joint_limits("", ur10))


@pytest.fixture(scope="module")
def panda_limited():
    return Planner(load_joint_limits("", RobotModel.panda()))


def _independent_max_acceleration(result):
    """Finite differences of the sampled velocities (not the reported accelerations)."""
    s = result.sampled
    return np.abs(np.diff(s.velocities, axis=0)) / np.diff(s.times)[:, None]


def _within(result, limits):
    s = result.sampled
    assert check_trajectory_limits(result.trajectory, limits) is None
    assert check_limits(limits, s.joint_names, s.times, s.positions, s.velocities, s.accelerations) is None
    assert np.all(_independent_max_acceleration(result) <= limits.max_acceleration[None, :] * (1 + 1e-6))
    assert np.all(np.abs(s.velocities) <= limits.max_velocity[None, :] * (1 + 1e-6))
    assert np.all(s.positions >= limits.lower - 1e-9) and np.all(s.positions <= limits.upper + 1e-9)


@pytest.mark.parametrize("use", [False, True])
def test_ur10_plans_keep_the_acceleration_limits(ur10_limited, use):
    result = ur10_limited.plan(PlanRequest(use_singularity=use, **REQ))
    assert result.success, result.message
    _within(result, ur10_limited.robot.limits)
    assert result.goal_error_m <= 1e-3 and result.duration == 2.0
    if use:  # the paper's start: the wrist is singular; the plan escapes within the limits
        assert result.mean_manipulability > 0.7 * result.lambda_max


def test_without_acceleration_hinges_the_plan_breaks_the_limit(ur10_limited):
    # the finding, kept as a regression: the same problem without acceleration
    # limits in the planner peaks far above 10 rad/s^2
    free = Planner(ur10_limited.robot.with_limits(ur10_limited.robot.limits.replace(acceleration=None)))
    result = free.plan(PlanRequest(**REQ))
    assert result.success and np.max(_independent_max_acceleration(result)) > 20.0


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_random_panda_problems_are_executable(panda_limited, seed):
    robot = panda_limited.robot
    rng = np.random.default_rng(seed)
    lo, hi = robot.limits.lower + 0.1, robot.limits.upper - 0.1
    q0, qg = rng.uniform(lo, hi), rng.uniform(lo, hi)
    goal = robot.tool_position(robot.create_data(), qg)
    plain = panda_limited.plan(PlanRequest(start_q=q0, goal_position=goal, use_singularity=False))
    aware = panda_limited.plan(PlanRequest(start_q=q0, goal_position=goal))
    for r in (plain, aware):
        if r.success:
            _within(r, robot.limits)
    if plain.success:  # never worse than GPMP2 (METHOD.md section 12)
        assert aware.success and aware.mean_manipulability >= plain.mean_manipulability


def test_feasibility_rounds_enforce_what_one_solve_does_not(ur10_limited):
    soft = ur10_limited.with_config(PlannerConfig(sigma_acceleration_limits=1.0, feasibility_rounds=0))
    hard = ur10_limited.with_config(PlannerConfig(sigma_acceleration_limits=1.0))
    problem = soft.prepare(PlanRequest(**REQ))
    from manip_planner.solvers.attempts import solve_feasible

    one = solve_feasible(soft, problem.spec, problem.initial, problem.limits, None)
    rounds = solve_feasible(hard, problem.spec, problem.initial, problem.limits, None)
    traj = soft.make_result(problem.spec, one, 0.0, 0.01, "x", limits=problem.limits).trajectory
    assert check_trajectory_limits(traj, problem.limits) is not None  # a soft weight lets it through
    traj = hard.make_result(problem.spec, rounds, 0.0, 0.01, "x", limits=problem.limits).trajectory
    assert check_trajectory_limits(traj, problem.limits) is None
    assert rounds.iterations > one.iterations


def test_scaling_factors_of_the_request(ur10_limited):
    result = ur10_limited.plan(PlanRequest(velocity_scaling=0.5, acceleration_scaling=0.3, duration=4.0, **REQ))
    assert result.success, result.message
    limits = ur10_limited.request_limits(PlanRequest(velocity_scaling=0.5, acceleration_scaling=0.3, **REQ))
    assert np.allclose(limits.max_acceleration, 3.0) and np.allclose(limits.max_velocity, 0.5 * limits.velocity)
    _within(result, limits)


def test_shortest_duration_is_within_a_few_percent(ur10_limited):
    result = ur10_limited.plan(PlanRequest(duration=0.0, use_singularity=False, **REQ))
    assert result.success, result.message
    _within(result, ur10_limited.robot.limits)
    T = result.duration
    problem = ur10_limited.prepare(PlanRequest(use_singularity=False, **REQ))
    assert problem.minimum_duration <= T < 2.0
    assert result.trajectory.duration == pytest.approx(T)
    assert [a.status.success for a in result.attempts].count(True) >= 1
    # 6 % shorter is either refused or fails to meet the limits: T is the shortest within a few percent
    shorter = 0.94 * T
    if shorter >= problem.minimum_duration:
        assert not ur10_limited.plan(PlanRequest(duration=shorter, use_singularity=False, **REQ)).success


def test_deadline_returns_timeout_with_the_best_trajectory(ur10_limited):
    result = ur10_limited.plan(PlanRequest(allowed_planning_time=1e-4, **REQ))
    assert result.status == PlanStatus.TIMEOUT and not result.success
    assert "deadline" in result.message and result.trajectory.n_support == 10
    assert len(result.attempts) == 1  # no fallback started after the deadline
    cfg = ur10_limited.with_config(PlannerConfig(allowed_planning_time=1e-4))
    assert cfg.plan(PlanRequest(**REQ)).status == PlanStatus.TIMEOUT


def test_chain_lm_stops_at_its_deadline(ur10_limited):
    problem = ur10_limited.prepare(PlanRequest(**REQ))
    tg = ur10_limited.builder.build(problem.spec)
    states = values_to_states(problem.initial, 10)
    past = LMSettings(deadline=time.perf_counter() - 1.0)
    res = optimize_chain(tg.graph, tg.hinges, states, past, goal_indices=tg.goal_indices)
    assert res.timed_out and res.iterations == 0 and np.array_equal(res.states, states)
    res = optimize_chain(tg.graph, tg.hinges, states, LMSettings(max_iterations=3), goal_indices=tg.goal_indices)
    assert not res.timed_out and res.iterations == 3


def test_a_plan_that_leaves_its_start_or_does_not_stop_is_not_ok(ur10_limited):
    from dataclasses import replace as dc_replace

    from manip_planner.solvers.attempts import boundary_violation

    result = ur10_limited.plan(PlanRequest(**REQ))
    assert result.success
    problem = ur10_limited.prepare(PlanRequest(**REQ))
    traj = result.trajectory
    assert boundary_violation(traj, problem.spec) == ""
    moving = traj.states.copy()
    moving[-1, 6:] = 0.01  # 10 mrad/s at t = T
    moved = dc_replace(traj, states=moving)
    assert "does not end at rest" in boundary_violation(moved, problem.spec)
    shifted = traj.states.copy()
    shifted[0, 0] += 1e-3
    assert "leaves the start state" in boundary_violation(dc_replace(traj, states=shifted), problem.spec)


def test_other_end_configurations_are_attempts_and_the_best_is_returned(panda_limited):
    """A Panda goal whose nearest IK branch is poorly manipulable: another branch is solved as well."""
    req = PlanRequest(
        start_q=[0.1327, 0.9265, 1.0844, -0.3478, -0.9435, 0.1039, -1.0469],
        goal_position=[-0.1275, -0.4356, 0.7009],
        duration=2.0,
        allowed_planning_time=120.0,  # no deadline on a loaded machine
    )
    res = panda_limited.plan(req)
    assert res.success
    names = [a.name for a in res.attempts]
    assert res.attempts[0].mean_manipulability < 0.7 * res.lambda_max  # the search runs below that
    assert names[0] == "singularity-aware"
    assert any(n.startswith("singularity-aware, end configuration 2") for n in names)
    ok = [a for a in res.attempts if a.status.success]
    assert res.mean_manipulability == pytest.approx(max(a.mean_manipulability for a in ok))
    assert res.mean_manipulability > res.attempts[0].mean_manipulability
    one = panda_limited.with_config(panda_limited.config.with_changes(initializations=1)).plan(req)
    assert [a.name for a in one.attempts] == ["singularity-aware"]
    assert res.mean_manipulability >= one.mean_manipulability


def test_a_poor_end_configuration_triggers_the_search(panda_limited):
    """Random-benchmark Panda problem (seed 0, problem 19): mean lambda above 0.7 lambda_max, but the
    initial end configuration (and so the plan's end) is at 0.3 lambda_max; the search of METHOD.md
    section 26 finds a better branch."""
    req = PlanRequest(
        start_q=[-1.914013, 1.650117, 1.243232, -2.020362, 2.343436, 2.26177, -0.933601],
        goal_position=[-0.054529, 0.113826, 0.529542],
        duration=2.0,
        allowed_planning_time=120.0,
    )
    lam_max = panda_limited.lambda_max
    mean_only = panda_limited.with_config(panda_limited.config.with_changes(initialization_search_end_below=0.01))
    first = mean_only.plan(req)
    assert first.success and [a.name for a in first.attempts] == ["singularity-aware"]
    assert first.mean_manipulability >= 0.7 * lam_max and first.final_manipulability < 0.8 * lam_max
    problem = panda_limited.prepare(req)
    assert panda_limited.manipulability.value(panda_limited._data, problem.q_ik) < 0.8 * lam_max
    res = panda_limited.plan(req)
    assert res.success
    assert res.attempts[0].mean_manipulability == pytest.approx(first.mean_manipulability)
    assert any(a.name.startswith("singularity-aware, end configuration 2") for a in res.attempts)
    assert res.mean_manipulability > first.mean_manipulability
    assert res.final_manipulability > first.final_manipulability
