"""Planner facade: validation, results, and the paper's findings on the UR10."""

import numpy as np
import pytest

from manip_planner.collision.obstacles import Box, Sphere
from manip_planner.config import PlannerConfig
from manip_planner.exceptions import InvalidInputError, StartInCollisionError, UnreachableGoalError
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.results import PlanStatus
from manip_planner.scenarios import TABLE, UNCONSTRAINED


@pytest.fixture(scope="module")
def planner(ur10):
    return Planner(ur10)


@pytest.fixture(scope="module")
def unconstrained(planner):
    req = dict(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal)
    return (
        planner.plan(PlanRequest(use_singularity=False, **req)),
        planner.plan(PlanRequest(use_singularity=True, **req)),
    )


@pytest.fixture(scope="module")
def table(ur10):
    cfg = PlannerConfig().with_changes(**TABLE.config)
    p = Planner(ur10, cfg, TABLE.obstacles)
    req = dict(start_q=TABLE.start, goal_position=TABLE.goal)
    return p, p.plan(PlanRequest(use_singularity=False, **req)), p.plan(PlanRequest(use_singularity=True, **req))


def _after(result, fraction=0.2):
    s = result.sampled
    return s.manipulability[s.times >= s.times[0] + fraction * (s.times[-1] - s.times[0])]


def test_results_are_complete_and_executable(unconstrained, ur10):
    for result in unconstrained:
        assert result.success, result.message
        s = result.sampled
        assert s.positions.shape == (len(s.times), 6) and s.velocities.shape == s.positions.shape
        assert np.all(np.diff(s.times) > 0) and s.times[0] == 0.0 and s.times[-1] == pytest.approx(2.0)
        assert result.goal_error_m <= 1e-3
        np.testing.assert_allclose(s.positions[0], UNCONSTRAINED.start, atol=1e-5)  # start kept
        np.testing.assert_allclose(s.velocities[-1], 0.0, atol=1e-3)  # ends at rest
        assert np.all(np.abs(s.velocities) <= ur10.limits.velocity[None, :])  # URDF speed limits
        assert np.all(s.positions >= ur10.limits.lower) and np.all(s.positions <= ur10.limits.upper)
        assert result.min_clearance_m is None
        assert {"start", "gp_prior", "goal", "end_velocity", "limits"} <= set(result.error_by_factor)
        assert result.method == "batch-lm" and result.iterations >= 1 and result.solve_time_s > 0


def test_singularity_factors_raise_manipulability(unconstrained, planner):
    plain, aware = unconstrained
    lam_max = planner.lambda_max
    assert "singularity" in aware.error_by_factor and "singularity" not in plain.error_by_factor
    assert aware.mean_manipulability >= 5.0 * plain.mean_manipulability
    assert aware.mean_manipulability >= 0.7 * lam_max
    assert aware.final_manipulability >= 0.8 * lam_max
    assert _after(aware).min() >= 0.5 * lam_max
    assert _after(plain).min() < 0.05 * lam_max  # plain GPMP2 passes nearly singular states


def test_sampled_manipulability_matches_the_model(unconstrained, planner, ur10):
    s = unconstrained[1].sampled
    data = ur10.create_data()
    idx = np.linspace(0, len(s.times) - 1, 7).astype(int)
    expected = [planner.manipulability.value(data, s.positions[i]) for i in idx]
    np.testing.assert_allclose(s.manipulability[idx], expected, rtol=1e-12)


def test_table_scenario_is_collision_free(table):
    p, plain, aware = table
    for result in (plain, aware):
        assert result.success, result.message
        assert result.min_clearance_m is not None and result.min_clearance_m >= 0.0
        dense = p.sample(result.trajectory, 0.002)
        data = p.robot.create_data()
        assert min(p.checker.min_clearance(data, q)[0] for q in dense.positions) >= 0.0
    # With capsules that contain the link meshes, plain GPMP2 passes the table on a less
    # extended route (about 0.29 lambda_max), so the ratio is bounded by lambda_max / 0.10;
    # what the singularity factors must still deliver is a plan near lambda_max.
    assert aware.mean_manipulability >= 0.8 * p.lambda_max
    assert aware.mean_manipulability >= 2.5 * plain.mean_manipulability


def test_table_initialization_passes_through_the_table(table):
    p = table[0]
    problem = p.prepare(PlanRequest(start_q=TABLE.start, goal_position=TABLE.goal))
    from manip_planner.solvers.graph import values_to_states
    from manip_planner.trajectory.curve import Trajectory

    states = values_to_states(problem.initial, p.config.n_support)
    init = Trajectory(
        times=np.linspace(0, 2, len(states)), states=states, qc=p.config.qc, joint_names=p.robot.joint_names
    )
    data = p.robot.create_data()
    assert min(p.checker.min_clearance(data, q)[0] for q in init.sample(0.02).positions) < -0.03


def test_variants_share_lambda_max(planner):
    other = planner.with_config(PlannerConfig(n_support=6))
    assert other.lambda_max == planner.lambda_max and other.config.n_support == 6
    assert planner.with_obstacles([Box((2, 2, 2), (0.1, 0.1, 0.1))]).lambda_max == planner.lambda_max


@pytest.mark.parametrize(
    "start, match",
    [
        ([0.0] * 5, "expected 6 joint positions"),
        ([0.0, -1.2, 3.5, -1.2, 0.1, 0.0], "outside its limits"),
    ],
)
def test_bad_start_is_rejected(planner, start, match):
    with pytest.raises(InvalidInputError, match=match) as err:
        planner.plan(PlanRequest(start_q=start, goal_position=UNCONSTRAINED.goal))
    assert err.value.field == "start_q"


def test_nan_in_request_is_rejected():
    with pytest.raises(InvalidInputError, match="NaN"):
        PlanRequest(start_q=[0, 0, np.nan, 0, 0, 0], goal_position=[1, 0, 0])
    with pytest.raises(InvalidInputError, match="goal_position"):
        PlanRequest(start_q=[0] * 6, goal_position=[1, np.inf, 0])
    with pytest.raises(InvalidInputError, match="duration"):
        PlanRequest(start_q=[0] * 6, goal_position=[1, 0, 0], duration=-1)


def test_unreachable_goal(planner):
    with pytest.raises(UnreachableGoalError) as err:
        planner.plan(PlanRequest(start_q=UNCONSTRAINED.start, goal_position=[5.0, 0.0, 0.5]))
    assert err.value.code == "goal_unreachable" and "reach" in str(err.value)


def test_start_in_collision(ur10, planner):
    data = ur10.create_data()
    p_tool = ur10.tool_position(data, UNCONSTRAINED.start)
    blocked = planner.with_obstacles([Box(center=p_tool, size=(0.3, 0.3, 0.3), name="crate")])
    with pytest.raises(StartInCollisionError) as err:
        blocked.plan(PlanRequest(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal))
    assert err.value.code == "start_in_collision" and "crate" in str(err.value)


@pytest.mark.parametrize("dt", [0.0, -0.01, float("nan"), "x"])
def test_bad_sample_period(planner, dt):
    with pytest.raises(InvalidInputError, match="sample_dt"):
        planner.plan(PlanRequest(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal), sample_dt=dt)


def test_goal_not_reached_is_a_status_not_an_exception(planner):
    tight = planner.with_config(PlannerConfig(max_iterations=1, singularity_continuation=(), goal_tolerance=1e-9))
    result = tight.plan(PlanRequest(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal))
    assert result.status in (PlanStatus.GOAL_NOT_REACHED, PlanStatus.ITERATION_LIMIT, PlanStatus.LIMIT_VIOLATION)
    assert result.trajectory is not None and result.message


def test_speeds_above_the_urdf_limits_are_a_failure(planner, ur10):
    # hinges at 10x the URDF speeds and no feasibility rounds: the singularity-aware solve
    # leaves the limits, the one check must catch it, and the GPMP2 fallback (METHOD.md
    # section 12) must be what comes back, within the limits
    loose = planner.with_config(PlannerConfig(velocity_limit_scale=10.0, duration=0.5, feasibility_rounds=0))
    result = loose.plan(PlanRequest(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal))
    first = result.attempts[0]
    assert first.name == "singularity-aware" and first.status == PlanStatus.LIMIT_VIOLATION
    assert result.success and result.method == "gpmp2-fallback"
    assert np.max(np.abs(result.sampled.velocities) / ur10.limits.velocity) <= 1.0 + 1e-6
    # the primary solve alone, reported through the same check
    problem = loose.prepare(PlanRequest(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal))
    from manip_planner.solvers.batch import solve_batch

    outcome = solve_batch(loose.builder, problem.spec, problem.initial)
    bad = loose.make_result(problem.spec, outcome, 0.0, 0.01, "batch-lm")
    assert np.max(np.abs(bad.sampled.velocities) / ur10.limits.velocity) > 1.0
    assert bad.status == PlanStatus.LIMIT_VIOLATION and not bad.success
    assert "rad/s" in bad.message and "above its limit" in bad.message


def _pose_goals(robot, count, seed):
    rng = np.random.default_rng(seed)
    data = robot.create_data()
    for _ in range(count):
        q0 = np.array([0.0, -1.4, 1.2, -1.4, -1.5, 0.0]) + rng.uniform(-0.3, 0.3, robot.n_dof)
        q1 = np.clip(q0 + rng.uniform(-0.4, 0.4, robot.n_dof), robot.limits.lower, robot.limits.upper)
        oMgoal = robot.tool_placement(data, q1)
        yield q0, oMgoal.translation.copy(), oMgoal.rotation.copy()


def test_an_ok_pose_plan_reaches_the_goal_orientation(ur10):
    planner = Planner(ur10, PlannerConfig(duration=3.0))
    checked = 0
    for q0, p, R in _pose_goals(ur10, 4, seed=7):
        request = PlanRequest(start_q=q0, goal_position=p, goal_rotation=R)
        result = planner.plan(request)
        if not result.status.success:
            continue
        checked += 1
        position_error, angle = planner.goal_errors(result.trajectory.positions[-1], planner.prepare(request).spec)
        assert position_error <= planner.config.goal_tolerance
        assert angle <= planner.config.goal_orientation_tolerance, result.message
    assert checked >= 2


def test_a_missed_goal_orientation_is_not_a_success(ur10):
    # a loose orientation residual (1 rad), which the singularity factors pull away from
    cfg = PlannerConfig(duration=3.0, sigma_goal_orientation=1.0, goal_orientation_tolerance=1e-3, feasibility_rounds=0)
    planner = Planner(ur10, cfg)
    q0, p, R = next(_pose_goals(ur10, 1, seed=7))
    result = planner.plan(PlanRequest(start_q=q0, goal_position=p, goal_rotation=R))
    first = result.attempts[0]
    assert first.name == "singularity-aware" and first.status is PlanStatus.GOAL_NOT_REACHED, result.attempts
    if result.status.success:  # returned by a fallback attempt, which must then reach the orientation
        _, angle = planner.goal_errors(result.trajectory.positions[-1], planner.prepare(result_request(q0, p, R)).spec)
        assert angle <= cfg.goal_orientation_tolerance


def result_request(q0, p, R):
    return PlanRequest(start_q=q0, goal_position=p, goal_rotation=R)


def test_variants_keep_the_selected_self_collision_pairs(monkeypatch):
    import manip_planner.collision.self_collision as self_collision

    planner = Planner(RobotModel.ur10())
    selected = planner.self_checker.pairs

    def no_selection(*args, **kwargs):
        raise AssertionError("the pairs were selected again")

    monkeypatch.setattr(self_collision, "self_collision_pairs", no_selection)
    with_ball = planner.with_obstacles([Sphere([1.0, 0.0, 0.5], 0.1)])
    stricter = planner.with_config(planner.config.with_changes(sigma_goal=1e-5))
    assert with_ball.self_checker.pairs == selected
    assert stricter.self_checker.pairs == selected
