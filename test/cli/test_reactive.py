"""The NEO-style QP controller: limits, arrival, determinism, the per-step bounds."""

from dataclasses import replace

import numpy as np
import pytest

from manip_planner.cli.reactive import NeoSettings, run_neo, step_bounds
from manip_planner.exceptions import InvalidInputError
from manip_planner.scenarios import UNCONSTRAINED

LAMBDA_MAX = 0.3578


def _limits(robot, acceleration):
    return replace(robot.limits, acceleration=np.full(robot.n_dof, acceleration))


def _assert_within(run, limits, dt):
    acc = np.diff(run.velocities, axis=0) / dt
    assert np.all(np.abs(run.velocities) <= limits.velocity * (1 + 1e-9))
    assert np.all(np.abs(acc) <= limits.acceleration * (1 + 1e-9) + 1e-9)
    assert np.all(run.positions >= limits.lower - 1e-9) and np.all(run.positions <= limits.upper + 1e-9)
    # the recorded motion is the trapezoidal integration of the velocity ramps
    dq = np.diff(run.positions, axis=0)
    assert np.allclose(dq, 0.5 * dt * (run.velocities[1:] + run.velocities[:-1]), atol=1e-12)


@pytest.mark.parametrize("acceleration", [10.0, 5.0])
def test_controller_reaches_the_goal_within_speed_and_acceleration_limits(ur10, acceleration):
    limits = _limits(ur10, acceleration)
    settings = NeoSettings(position_gain=4.0, manipulability_gain=0.3)
    run = run_neo(ur10, UNCONSTRAINED.start, UNCONSTRAINED.goal, LAMBDA_MAX, settings, limits=limits)
    assert run.arrived and run.qp_failures == 0
    assert run.goal_error_m <= settings.goal_tolerance
    assert np.max(np.abs(run.velocities[-1])) <= settings.rest_speed
    _assert_within(run, limits, settings.dt)
    assert run.max_speed_ratio <= 1 + 1e-9 and run.max_acceleration_ratio <= 1 + 1e-9
    # the limits bind: the controller uses what it may
    assert run.max_speed_ratio > 0.9 and run.max_acceleration_ratio > 0.9
    # it leaves the singular start: manipulability rises by orders of magnitude
    assert run.manipulability[0] < 1e-6 and run.final_manipulability > 0.25
    assert run.mean_manipulability == pytest.approx(
        np.trapezoid(run.manipulability, run.times) / run.arrival_time_s, rel=1e-12
    )


def test_lower_acceleration_limit_arrives_later(ur10):
    settings = NeoSettings(position_gain=4.0, manipulability_gain=0.3)
    fast = run_neo(ur10, UNCONSTRAINED.start, UNCONSTRAINED.goal, LAMBDA_MAX, settings, limits=_limits(ur10, 10.0))
    slow = run_neo(ur10, UNCONSTRAINED.start, UNCONSTRAINED.goal, LAMBDA_MAX, settings, limits=_limits(ur10, 5.0))
    assert slow.arrived and fast.arrived and slow.arrival_time_s > fast.arrival_time_s


def test_controller_is_deterministic(ur10):
    limits = _limits(ur10, 10.0)
    a = run_neo(ur10, UNCONSTRAINED.start, UNCONSTRAINED.goal, LAMBDA_MAX, NeoSettings(), limits=limits)
    b = run_neo(ur10, UNCONSTRAINED.start, UNCONSTRAINED.goal, LAMBDA_MAX, NeoSettings(), limits=limits)
    assert np.array_equal(a.positions, b.positions) and a.arrival_time_s == b.arrival_time_s


def test_unreachable_in_time_reports_no_arrival(ur10):
    settings = NeoSettings(max_time=0.3)
    run = run_neo(ur10, UNCONSTRAINED.start, UNCONSTRAINED.goal, LAMBDA_MAX, settings, limits=_limits(ur10, 10.0))
    assert not run.arrived and run.arrival_time_s is None and run.goal_error_m > 0.1
    assert run.times[-1] == pytest.approx(0.3)


def test_step_bounds_stay_within_speed_and_acceleration_limits(rng):
    settings = NeoSettings()
    n, dt = 6, 0.01
    lower, upper = -np.full(n, 2.0), np.full(n, 2.0)
    v_max, a_max = np.full(n, 3.0), np.full(n, 10.0)
    for _ in range(500):
        q = rng.uniform(lower - 0.1, upper + 0.1)
        qd = rng.uniform(-v_max, v_max)
        lb, ub = step_bounds(q, qd, lower, upper, v_max, a_max, dt, settings)
        assert np.all(lb <= ub)
        assert np.all(ub <= np.minimum(v_max, qd + a_max * dt) + 1e-12)
        assert np.all(lb >= np.maximum(-v_max, qd - a_max * dt) - 1e-12)


def test_braking_bound_stops_a_joint_before_its_limit():
    """A joint driven at full speed towards its limit, always at the upper bound, stops short of it."""
    settings = NeoSettings()
    lower, upper = np.array([-3.0]), np.array([1.0])
    v_max, a_max = np.array([3.0]), np.array([5.0])
    dt, q, qd = 0.01, np.array([-2.5]), np.array([3.0])
    peak = q.copy()
    for _ in range(1000):
        _, ub = step_bounds(q, qd, lower, upper, v_max, a_max, dt, settings)
        assert abs(ub[0] - qd[0]) <= a_max[0] * dt + 1e-12
        q = q + 0.5 * dt * (qd + ub)
        qd = ub
        peak = np.maximum(peak, q)
    assert peak[0] <= upper[0] - settings.damper_stop + 1e-9
    assert abs(qd[0]) < 1e-3  # at rest against the damper's stop distance


def test_without_acceleration_limit_the_speed_may_jump():
    settings = NeoSettings()
    lb, ub = step_bounds(
        np.zeros(2), np.zeros(2), -np.ones(2) * 3, np.ones(2) * 3, np.full(2, 2.0), np.full(2, np.inf), 0.01, settings
    )
    assert np.allclose(ub, 2.0) and np.allclose(lb, -2.0)


def test_bad_settings_are_refused():
    with pytest.raises(InvalidInputError, match="dt"):
        NeoSettings(dt=0.0)
    with pytest.raises(InvalidInputError, match="damper_stop"):
        NeoSettings(damper_stop=0.6, damper_influence=0.5)


def test_panda_reaches_a_goal_within_its_datasheet_limits():
    from manip_planner.cli.random_bench import load_bench_robot

    panda = load_bench_robot("panda")  # Franka's accelerations 7.5 ... 20 rad/s^2
    q_ready = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    goal = panda.tool_position(panda.create_data(), q_ready) + np.array([0.15, -0.2, -0.1])
    run = run_neo(panda, q_ready, goal)
    assert run.arrived and run.goal_error_m <= 1e-3 and run.qp_failures == 0
    dt = run.settings.dt
    assert np.all(np.abs(run.velocities) <= panda.limits.max_velocity * (1 + 1e-9))
    assert np.all(np.abs(np.diff(run.velocities, axis=0)) / dt <= panda.limits.max_acceleration * (1 + 1e-9) + 1e-9)
    assert panda.limits.contains(run.positions.min(axis=0)) and panda.limits.contains(run.positions.max(axis=0))


def test_collision_dampers_keep_the_arm_off_the_table(ur10):
    from manip_planner.planner import Planner
    from manip_planner.scenarios import TABLE

    limits = _limits(ur10, 10.0)
    planner = Planner(ur10.with_limits(limits), obstacles=TABLE.obstacles, lambda_max=LAMBDA_MAX)
    kwargs = dict(settings=NeoSettings(), limits=limits, manipulability=planner.manipulability)
    free = run_neo(ur10, TABLE.start, TABLE.goal, LAMBDA_MAX, **kwargs)
    data = ur10.create_data()
    assert min(planner.checker.min_clearance(data, q)[0] for q in free.positions) < 0.0  # blind: through the table
    run = run_neo(ur10, TABLE.start, TABLE.goal, LAMBDA_MAX, collision=planner.checker, **kwargs)
    assert run.arrived and run.qp_failures == 0
    assert run.min_clearance_m >= NeoSettings().collision_stop - 2e-3
    assert min(planner.checker.min_clearance(data, q)[0] for q in run.positions) == pytest.approx(run.min_clearance_m)
    _assert_within(run, limits, run.settings.dt)


def test_self_collision_dampers_keep_the_links_apart():
    """A random UR10 problem where the controller, blind to its own links, folds its capsules into each other."""
    from manip_planner.cli import random_bench as rb
    from manip_planner.planner import Planner

    robot = rb.load_bench_robot("ur10")
    problem = rb.make_problems({"ur10": robot}, 4, seed=0, mesh_checkers={"ur10": rb.independent_mesh_checker(robot)})[
        3
    ]
    planner = Planner(robot)
    data = robot.create_data()
    blind = run_neo(robot, problem.start, problem.goal, manipulability=planner.manipulability)
    assert planner.self_checker.min_clearance_along(data, blind.positions)[0] < -0.01
    run = run_neo(
        robot, problem.start, problem.goal, manipulability=planner.manipulability, self_collision=planner.self_checker
    )
    start_clearance = planner.self_checker.min_clearance(data, problem.start)[0]
    assert run.min_self_clearance_m >= min(start_clearance, run.settings.collision_stop) - 2e-3
    assert run.min_clearance_m is None and run.arrived
    _assert_within(run, robot.limits, run.settings.dt)
