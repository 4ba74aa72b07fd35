"""planner_node on an arm it was not tuned on: the Kinova Jaco2 (3 continuous joints) by ``robot_urdf``."""

from __future__ import annotations

import numpy as np
import pytest

from manip_planner.cli.arm_sweep import ARMS, arm_urdf_path, load_arm
from manip_planner.msg_adapters.trajectory import duration_to_seconds

SPEC = ARMS["kinova_j2s6s200"]


@pytest.fixture(scope="module")
def kinova(colcon_install, ros_harness, tmp_path_factory):
    params = {
        "log_directory": str(tmp_path_factory.mktemp("kinova_logs")),
        "robot_urdf": arm_urdf_path(SPEC),
        "base_frame": SPEC.base,
        "tool_frame": SPEC.tool,
    }
    with ros_harness.planner_system(params, ready=lambda p: p.js_pub.get_subscription_count() > 0) as system:
        yield system


def test_service_plans_for_an_arm_with_continuous_joints(kinova):
    robot = load_arm(SPEC)
    start = np.array([0.0, 2.0, 2.0, 0.0, 2.0, 0.0])
    goal = (0.3, 0.1, 0.3)
    answer = kinova.probe.call(goal=goal, frame=SPEC.base, start=start, names=robot.joint_names, duration=4.0)
    assert answer.success, answer.message
    traj = answer.trajectory
    assert list(traj.joint_names) == list(robot.joint_names)
    Q = np.array([p.positions for p in traj.points])
    V = np.array([p.velocities for p in traj.points])
    assert duration_to_seconds(traj.points[-1].time_from_start) == pytest.approx(4.0)
    np.testing.assert_allclose(Q[0], start, atol=1e-4)
    assert np.all(Q >= robot.limits.lower - 1e-9) and np.all(Q <= robot.limits.upper + 1e-9)
    assert np.all(np.abs(V) <= robot.limits.velocity + 1e-9)
    data = robot.create_data()
    assert np.linalg.norm(robot.tool_position(data, Q[-1]) - goal) < 1e-3
    # a bad frame in a request is still a typed error, and the node keeps serving
    bad = kinova.probe.call(goal=goal, frame="no_such_frame", start=start, names=robot.joint_names, duration=4.0)
    assert not bad.success and bad.error_code
