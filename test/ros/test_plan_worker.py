"""The planning worker process: answers, typed errors, deadlines, crashes and restarts."""

from __future__ import annotations

import time

import numpy as np
import pytest

from manip_planner.collision.capsules import derive_link_capsules
from manip_planner.config import PlannerConfig
from manip_planner.exceptions import InvalidInputError, UnreachableGoalError
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.problem import PlanRequest
from manip_planner.ros.plan_worker import (
    FAULT_ENV,
    PlanningTimeoutError,
    PlanWorker,
    StaleReplannerError,
    WorkerCrashedError,
    spec_of,
)
from manip_planner.scenarios import UNCONSTRAINED

ROBOT = RobotModel.ur10()
SPEC = spec_of(ROBOT, PlannerConfig(), (), derive_link_capsules(ROBOT))
START = np.asarray(UNCONSTRAINED.start_q)
GOAL = np.asarray(UNCONSTRAINED.goal_position)


@pytest.fixture(scope="module")
def worker():
    w = PlanWorker("test")
    w.start(wait=60.0)
    yield w
    w.close()


def _request(goal=GOAL):
    return PlanRequest(start_q=START, goal_position=np.asarray(goal, dtype=float))


def _deadline(seconds=30.0):
    return time.monotonic() + seconds


def test_plans_and_keeps_a_replanner(worker):
    result, handle, worker_time = worker.plan("k", SPEC, _request(), 0.01, True, _deadline())
    assert result.success and worker_time > 0
    assert handle[0] == worker.generation
    q, qd = result.trajectory.state_at(0.5)
    (res, sampled, k, t_k, duration), _ = worker.replan(handle, 0.5, q, qd, GOAL + [0.0, 0.02, 0.0], 0.01, _deadline())
    times = result.trajectory.times
    assert res.method == "isam2" and 0 < k < times.size - 1 and t_k == pytest.approx(times[k]) and t_k >= 0.5
    assert res.success and sampled.times[0] == pytest.approx(t_k) and duration == pytest.approx(times[-1])
    assert worker.replan(handle, duration + 0.1, q, qd, GOAL, 0.01, _deadline())[0] is None


def test_errors_come_back_as_their_own_classes(worker):
    with pytest.raises(UnreachableGoalError) as info:
        worker.plan("k", SPEC, _request(goal=(3.0, 0.0, 0.0)), 0.01, False, _deadline())
    assert info.value.code == "goal_unreachable" and "reach" in str(info.value)
    bad = PlanRequest(start_q=START + [0, 0, 0, 0, 0, 9.0], goal_position=GOAL)
    with pytest.raises(InvalidInputError) as info:
        worker.plan("k", SPEC, bad, 0.01, False, _deadline())
    assert info.value.field == "start_q" and "wrist_3_joint" in str(info.value)


@pytest.mark.parametrize(
    "kind, error",
    [
        ("hold_gil", PlanningTimeoutError),
        ("busy", PlanningTimeoutError),
        ("crash", WorkerCrashedError),
        ("exit", WorkerCrashedError),
    ],
)
def test_a_faulty_worker_is_replaced_and_the_next_plan_succeeds(monkeypatch, kind, error):
    fault_goal = (0.81, 0.41, 0.31)
    monkeypatch.setenv(FAULT_ENV, f"{kind}@{','.join(map(str, fault_goal))}")
    worker = PlanWorker("faulty")  # reads the hook from the environment
    try:
        _faulty_worker_recovers(worker, fault_goal, error)
    finally:
        worker.close()


def _faulty_worker_recovers(worker, fault_goal, error):
    result, handle, _ = worker.plan("k", SPEC, _request(), 0.01, True, _deadline())
    generation = worker.generation
    t0 = time.monotonic()
    with pytest.raises(error):
        worker.plan("k", SPEC, _request(goal=fault_goal), 0.01, False, time.monotonic() + 1.0)
    assert time.monotonic() - t0 < 3.0
    assert worker.generation == generation + 1
    with pytest.raises(StaleReplannerError):
        worker.replan(handle, 0.5, START, np.zeros(6), GOAL, 0.01, _deadline())
    result, _, _ = worker.plan("k", SPEC, _request(), 0.01, False, _deadline())
    assert result.success
    assert worker.last_restart_s < 5.0


def test_unpicklable_result_fields_are_dropped_not_fatal(worker):
    from manip_planner.io.joint_limits_file import load_joint_limits

    robot = load_joint_limits("", ROBOT)  # acceleration limits: the result may carry solver objects
    spec = spec_of(robot, PlannerConfig(), (), derive_link_capsules(robot))
    request = PlanRequest(start_q=START, goal_position=GOAL, duration=0.0)
    result, _, _ = worker.plan("shipped", spec, request, 0.01, False, _deadline(60.0))
    assert result.success and result.trajectory.duration > 0
    result, _, _ = worker.plan("k", SPEC, _request(), 0.01, False, _deadline())  # the same process serves on
    assert result.success


def test_the_worker_checks_what_the_controller_receives(worker):
    from manip_planner.msg_adapters.plan_service import executable_message
    from manip_planner.msg_adapters.trajectory import sampled_to_joint_trajectory
    from manip_planner.trajectory.limit_check import same_limits

    result, _, _, checked = worker.plan_executable("k", SPEC, _request(), 0.01, False, _deadline(), ROBOT.limits)
    assert result.success and checked.ok and same_limits(checked.limits, ROBOT.limits)
    msg, problem = executable_message(result.sampled, ROBOT.limits, checked)
    assert problem == "" and msg == sampled_to_joint_trajectory(result.sampled)
    slow = ROBOT.limits.replace(velocity_scaling=0.01)  # the worker's verdict follows the limits it is given
    result, _, _, checked = worker.plan_executable("k", SPEC, _request(), 0.01, False, _deadline(), slow)
    assert not checked.ok and "exceeds a joint limit" in checked.problem and "velocity" in checked.problem
    assert worker.plan("k", SPEC, _request(), 0.01, False, _deadline())[0].success  # plan() unchanged


def test_replies_pickle_without_the_factor_graph():
    import pickle

    from manip_planner.planner import Planner
    from manip_planner.ros.plan_worker import _dumps, _shippable

    result = Planner(ROBOT, PlannerConfig(), capsules=SPEC.capsules).plan(_request())
    assert result.graph is not None
    light = _shippable(result)
    assert light.graph is None and result.graph is not None  # the worker's own copy keeps it
    assert light.sampled is result.sampled and light.status == result.status
    pickle.dumps(("ok", 1, (light, None, None), 0.1))  # in one go, no sanitizing pass
    kind, _, (back, _, _), _ = pickle.loads(_dumps(("ok", 1, (light, None, None), 0.1)))
    assert kind == "ok" and back.graph is None and np.array_equal(back.sampled.positions, result.sampled.positions)


def test_a_replan_with_limits_comes_back_checked(worker):
    result, handle, _ = worker.plan("k", SPEC, _request(), 0.01, True, _deadline())
    q, qd = result.trajectory.state_at(0.5)
    goal = GOAL + [0.0, 0.02, 0.0]
    (res, sampled, _, t_k, _, checked), _ = worker.replan(
        handle, 0.5, q, qd, goal, 0.01, _deadline(), limits=ROBOT.limits
    )
    assert res.success and checked.ok
    np.testing.assert_array_equal(checked.points.positions[0], sampled.positions[0])  # from t_k on
    assert checked.points.time_ns[0] == 0 and sampled.times[0] == pytest.approx(t_k)
