"""PlanTrajectory service conversion: request -> inputs, errors -> codes, result -> response."""

import math

import numpy as np
import pytest

from manip_planner.exceptions import (
    InvalidInputError,
    StartInCollisionError,
    StartOutOfLimitsError,
    UnreachableGoalError,
)
from manip_planner.msg_adapters.plan_service import (
    ERROR_CODES,
    PlanInputError,
    error_code_for,
    fill_error,
    fill_response,
    limit_violation,
    no_joint_state_error,
    request_inputs,
    stale_joint_state_error,
)
from manip_planner.msg_adapters.trajectory import sampled_to_joint_trajectory
from manip_planner.results import PlanResult, PlanStatus
from manip_planner.trajectory.curve import Trajectory
from manip_planner_msgs.srv import PlanTrajectory

JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]


def _request(goal=(0.6, -0.6, 0.5), frame="base_link", start=None, names=JOINTS, duration=0.0, **kw):
    req = PlanTrajectory.Request()
    req.goal.header.frame_id = frame
    req.goal.point.x, req.goal.point.y, req.goal.point.z = (float(v) for v in goal)
    if start is not None:
        req.start.name = list(names)
        req.start.position = [float(v) for v in start]
    req.duration = float(duration)
    for key, value in kw.items():
        setattr(req, key, value)
    return req


def _code(req):
    with pytest.raises(InvalidInputError) as info:
        request_inputs(req, JOINTS, "base_link")
    return error_code_for(info.value), str(info.value)


def test_empty_start_means_latest_joint_states_and_defaults():
    inputs = request_inputs(_request(), JOINTS, "base_link")
    assert inputs.start is None and inputs.duration == 0.0  # 0 = the shortest feasible duration
    assert inputs.allowed_planning_time is None and inputs.core_options == {}
    assert inputs.use_singularity and not inputs.execute
    np.testing.assert_array_equal(inputs.goal, [0.6, -0.6, 0.5])


def test_start_in_any_order_duration_and_flags():
    q = np.arange(6) * 0.1
    perm = [5, 3, 1, 0, 2, 4]
    req = _request(
        start=q[perm], names=[JOINTS[i] for i in perm], duration=3.5, use_singularity_avoidance=False, execute=True
    )
    inputs = request_inputs(req, JOINTS, "base_link")
    np.testing.assert_allclose(inputs.start[0], q)
    np.testing.assert_array_equal(inputs.start[1], np.zeros(6))
    assert inputs.duration == 3.5 and not inputs.use_singularity and inputs.execute
    assert request_inputs(_request(frame=""), JOINTS, "base_link").goal.shape == (3,)


@pytest.mark.parametrize(
    "req, expected, words",
    [
        (_request(goal=(math.nan, 0, 0.5)), "invalid_goal", "nan"),
        (_request(goal=(0.5, math.inf, 0.5)), "invalid_goal", "inf"),
        (_request(frame="world"), "unknown_frame", "world"),
        (_request(start=[0, 0, math.nan, 0, 0, 0]), "invalid_joint_state", "elbow_joint"),
        (_request(start=[0, 0, 0, 0, 0]), "joint_state_size_mismatch", "5 entries"),
        (_request(start=[0, 0, 0, 0, 0], names=JOINTS[:5]), "missing_joints", "wrist_3_joint"),
        (_request(duration=-1.0), "invalid_duration", "-1.0"),
        (_request(duration=math.nan), "invalid_duration", "nan"),
    ],
)
def test_bad_requests_get_specific_codes(req, expected, words):
    code, message = _code(req)
    assert code == expected
    assert words in message


def test_planner_and_node_errors_map_to_codes():
    assert error_code_for(UnreachableGoalError([3, 0, 0], 3.0, 1.3)) == "goal_unreachable"
    assert error_code_for(StartInCollisionError(-0.01, "forearm", "table")) == "start_in_collision"
    assert (
        error_code_for(StartOutOfLimitsError("start_q", [9] * 6, "joint 'a' = 9 rad is outside its limits"))
        == "start_out_of_limits"
    )
    assert error_code_for(no_joint_state_error("/joint_states")) == "no_joint_state"
    stale = stale_joint_state_error("/joint_states", 5.2, 1.0)
    assert error_code_for(stale) == "stale_joint_state" and "5.200 s" in str(stale)
    assert error_code_for(PlanInputError("planner_unavailable", "x")) == "planner_unavailable"
    assert error_code_for(RuntimeError("boom")) == "internal_error"
    assert error_code_for(InvalidInputError("something", 1, "bad")) == "invalid_request"
    # the code is the one set where the error is raised, never read from the message text
    assert error_code_for(InvalidInputError("start_q", [9] * 6, "is outside its limits")) == "invalid_joint_state"
    assert error_code_for(InvalidInputError("x", 1, "bad", code="missing_joints")) == "missing_joints"
    for code in ("diverged", "goal_not_reached", "in_collision"):
        assert code in ERROR_CODES and PlanStatus(code)


def _result(status=PlanStatus.CONVERGED):
    times = np.linspace(0.0, 1.0, 3)
    states = np.zeros((3, 12))
    states[:, :6] = np.linspace(0.0, 0.3, 3)[:, None]
    states[1, 6:] = 0.3
    traj = Trajectory(times=times, states=states, qc=1.0, joint_names=JOINTS)
    sampled = traj.sample(0.25)
    sampled = sampled.with_manipulability(np.linspace(0.1, 0.2, len(sampled)))
    return PlanResult(
        status=status,
        message=f"{status.value} message",
        trajectory=traj,
        sampled=sampled,
        iterations=4,
        final_error=0.1,
        error_by_factor={},
        solve_time_s=0.05,
        init_time_s=0.01,
        goal_error_m=2e-4,
        min_clearance_m=None,
        lambda_max=0.3,
        mean_manipulability=0.15,
        final_manipulability=0.2,
        min_manipulability=0.1,
    )


def test_fill_response_success():
    result = _result()
    msg = sampled_to_joint_trajectory(result.sampled)
    resp = fill_response(PlanTrajectory.Response(), result, msg, planning_time=0.07)
    assert resp.success and resp.error_code == ""
    assert len(resp.trajectory.points) == len(resp.manipulability) == len(result.sampled)
    assert list(resp.manipulability) == pytest.approx(result.sampled.manipulability.tolist())
    assert (resp.mean_manipulability, resp.final_manipulability, resp.goal_error, resp.planning_time) == pytest.approx(
        (0.15, 0.2, 2e-4, 0.07)
    )
    assert resp.trajectory.joint_names == JOINTS


def test_fill_response_failure_keeps_the_trajectory_for_inspection():
    result = _result(PlanStatus.GOAL_NOT_REACHED)
    resp = fill_response(PlanTrajectory.Response(), result, sampled_to_joint_trajectory(result.sampled), 0.1)
    assert not resp.success and resp.error_code == "goal_not_reached"
    assert resp.message == "goal_not_reached message" and len(resp.trajectory.points) > 0


def test_fill_error():
    resp = fill_error(PlanTrajectory.Response(), "stale_joint_state", "too old", 0.001)
    assert (resp.success, resp.error_code, resp.message) == (False, "stale_joint_state", "too old")
    assert len(resp.trajectory.points) == 0


def test_limit_violation_names_joint_time_and_value():
    from manip_planner.kinematics.robot_model import JointLimits

    sampled = _result().sampled
    limits = JointLimits(lower=np.full(6, -1.0), upper=np.full(6, 1.0), velocity=np.full(6, 1.0))
    assert limit_violation(sampled, limits) is None
    slow = JointLimits(lower=limits.lower, upper=limits.upper, velocity=np.full(6, 0.2))
    reason = limit_violation(sampled, slow)  # the core check: joint, kind, value, limit, time
    assert "shoulder_pan_joint" in reason and "velocity" in reason and "rad/s" in reason and "0.2" in reason
    narrow = JointLimits(lower=np.full(6, -1.0), upper=np.full(6, 0.25), velocity=limits.velocity)
    reason = limit_violation(sampled, narrow)
    assert "position" in reason and "upper limit" in reason and "t = " in reason
    soft = JointLimits(lower=limits.lower, upper=limits.upper, velocity=limits.velocity, acceleration=np.full(6, 1e-3))
    assert "acceleration" in limit_violation(sampled, soft)


# ---------------------------------------------------------------------- bounds (issue 6)
@pytest.mark.parametrize(
    "kw, code, words",
    [
        (dict(duration=7200.0), "invalid_duration", "duration=7200.0: must be 0"),
        (dict(duration=1e300), "invalid_duration", "duration=1e+300"),
        (dict(duration=300.0), "invalid_duration", "trajectory points"),
        (dict(allowed_planning_time=-1.0), "invalid_request", "allowed_planning_time"),
        (dict(allowed_planning_time=math.inf), "invalid_request", "allowed_planning_time"),
        (dict(velocity_scaling_factor=1.01), "invalid_request", "velocity_scaling_factor"),
        (dict(acceleration_scaling_factor=math.nan), "invalid_request", "acceleration_scaling_factor"),
    ],
)
def test_request_numbers_are_bounded_and_named(kw, code, words):
    got, message = _code(_request(**kw))
    assert got == code and words in message and len(message) < 300


def test_request_options_pass_through():
    inputs = request_inputs(
        _request(duration=3.0, allowed_planning_time=0.5, velocity_scaling_factor=0.5), JOINTS, "base_link"
    )
    assert inputs.duration == 3.0 and inputs.allowed_planning_time == 0.5
    assert inputs.core_options == {"velocity_scaling": 0.5}


def test_a_start_with_only_velocities_is_refused():
    req = _request()
    req.start.velocity = [0.1] * 6
    got, message = _code(req)
    assert got == "invalid_joint_state" and "start.name" in message


def test_state_age_and_start_velocity_checks():
    from manip_planner.exceptions import StaleJointStateError
    from manip_planner.kinematics.robot_model import RobotModel
    from manip_planner.msg_adapters.plan_service import check_start_state, check_state_age

    check_state_age(0.5, 1.0, 0.1, "/joint_states", "joint_state")
    check_state_age(-0.05, 1.0, 0.1, "/joint_states", "joint_state")  # within the tolerance
    with pytest.raises(InvalidInputError) as err:
        check_state_age(-2.0, 1.0, 0.1, "/joint_states", "joint_state")
    assert error_code_for(err.value) == "invalid_joint_state" and "future" in str(err.value)
    with pytest.raises(StaleJointStateError) as err:
        check_state_age(2.0, 1.0, 0.1, "/joint_states", "joint_state")
    assert err.value.code == "stale_joint_state"
    robot = RobotModel.ur10()
    check_start_state(robot, np.zeros(6), robot.limits.velocity)
    with pytest.raises(InvalidInputError) as err:
        check_start_state(robot, np.zeros(6), [0, 0, 0, 9.0, 0, 0], field="start")
    assert error_code_for(err.value) == "start_out_of_limits" and "wrist_1_joint" in str(err.value)


def test_executable_message_uses_the_workers_check_only_for_the_same_limits():
    from manip_planner.kinematics.robot_model import RobotModel
    from manip_planner.msg_adapters.plan_service import executable_message
    from manip_planner.trajectory.limit_check import ExecutableCheck, check_executable

    result = _result()
    limits = RobotModel.ur10().limits
    msg, problem = executable_message(result.sampled, limits)  # checked here
    assert problem == "" and msg == sampled_to_joint_trajectory(result.sampled)
    worker = check_executable(result.sampled, limits)
    assert executable_message(result.sampled, limits, worker) == (msg, "")
    marked = ExecutableCheck(worker.points, "marked by the worker", limits)
    assert executable_message(result.sampled, limits, marked)[1] == "marked by the worker"  # used as is
    slow = limits.replace(velocity_scaling=0.01)
    msg_slow, problem = executable_message(result.sampled, slow, marked)  # other limits: checked again here
    assert problem.startswith("the plan exceeds a joint limit") and msg_slow is not None
    inspect, problem = executable_message(result.sampled, None, None)  # a failed plan, for inspection
    assert inspect == msg and problem == ""
