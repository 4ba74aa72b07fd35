"""Progress reports and cooperative stop of plans in the worker process; goal orientation and
obstacle changes of live iSAM2 replans."""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin
import pytest

from manip_planner.collision.capsules import derive_link_capsules
from manip_planner.collision.obstacles import Sphere
from manip_planner.config import PlannerConfig
from manip_planner.exceptions import PlanningCanceledError
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.problem import PlanRequest
from manip_planner.ros.plan_worker import PlanWorker, spec_of
from manip_planner.scenarios import TABLE

ROBOT = RobotModel.ur10()
TABLE_SPEC = spec_of(ROBOT, PlannerConfig().with_changes(**TABLE.config), TABLE.obstacles, derive_link_capsules(ROBOT))
FREE_SPEC = spec_of(ROBOT, PlannerConfig(sigma_goal=1e-5, sigma_goal_orientation=1e-5), (), derive_link_capsules(ROBOT))
REQUEST = PlanRequest(start_q=TABLE.start, goal_position=TABLE.goal_position, duration=2.0)


@pytest.fixture(scope="module")
def worker():
    w = PlanWorker("progress_test")
    w.start(wait=60.0)
    yield w
    w.close()


def test_progress_once_per_iteration(worker):
    reports = []
    result, _, _ = worker.plan("table", TABLE_SPEC, REQUEST, 0.01, False, time.monotonic() + 60, reports.append)
    assert result.success
    assert [r.iteration for r in reports] == list(range(1, len(reports) + 1))
    assert len(reports) == result.iterations
    assert all(r.mean_manipulability > 0 and np.isfinite(r.cost) for r in reports)


def test_stop_while_planning(worker):
    reports = []
    t_stop = []
    seen_at_stop = []

    def should_stop():
        if len(reports) >= 2 and not t_stop:
            t_stop.append(time.perf_counter())
            seen_at_stop.append(len(reports))
        return bool(t_stop)

    with pytest.raises(PlanningCanceledError) as err:
        worker.plan("table", TABLE_SPEC, REQUEST, 0.01, False, time.monotonic() + 60, reports.append, should_stop)
    stopped = time.perf_counter() - t_stop[0]
    assert err.value.code == "canceled"
    # Stopped within the iteration under way when the request crossed the pipe, plus the one
    # whose report was in flight (a loaded machine delays the reports, not the stop); the
    # table plan runs 26 iterations when it is not stopped.
    assert len(reports) <= seen_at_stop[0] + 2
    print(f"\nworker plan stopped {stopped * 1e3:.1f} ms after should_stop() turned true")
    # the worker is not replaced, and the next plan is not stopped by the old request
    generation = worker.generation
    result, _, _ = worker.plan("table", TABLE_SPEC, REQUEST, 0.01, False, time.monotonic() + 60)
    assert result.success and worker.generation == generation


def test_replan_with_orientation_and_obstacles(worker):
    start = np.array([0.3, -1.1, 0.9, -1.4, 0.6, 0.2])
    data = ROBOT.create_data()
    bMtool = ROBOT.tool_placement(data, start)
    goal = bMtool.translation + bMtool.rotation @ [0.0, 0.0, 0.1]
    request = PlanRequest(start_q=start, goal_position=goal, duration=2.0)
    result, handle, _ = worker.plan("free", FREE_SPEC, request, 0.01, True, time.monotonic() + 60)
    assert result.success and isinstance(handle[1], int)
    q, qd = result.trajectory.state_at(0.4)
    rotation = bMtool.rotation @ pin.exp3(np.array([0.2, 0.0, 0.0]))
    ball = Sphere(center=goal + [0.0, 0.0, -0.3], radius=0.05, name="ball")
    payload, _ = worker.replan(
        handle, 0.4, q, qd, goal, 0.01, time.monotonic() + 60, goal_rotation=rotation, obstacle_ops=(("add", ball),)
    )
    replanned = payload[0]
    assert replanned.success, replanned.message
    assert replanned.min_clearance_m is not None  # the live graph has the ball
    bMend = ROBOT.tool_placement(data, replanned.trajectory.positions[-1])
    assert np.linalg.norm(bMend.translation - goal) < 1e-3
    assert np.linalg.norm(pin.log3(rotation.T @ bMend.rotation)) < 1e-2
    q, qd = replanned.trajectory.state_at(0.8)
    payload, _ = worker.replan(
        handle, 0.8, q, qd, goal, 0.01, time.monotonic() + 60, obstacle_ops=(("remove", "ball"),)
    )
    assert payload[0].min_clearance_m is None
