"""planner_node (as a process) on starts whose capsules overlap (METHOD.md section 26).

The node's planning worker loads the robot's collision meshes when a start is refused on
its capsules and decides it on them: a UR10 start whose capsules overlap while the meshes
are apart is planned; one whose meshes touch is refused with ``start_in_self_collision``;
a ``robot_description`` whose meshes cannot be found keeps the capsule decision, with one
warning in the node's log.
"""

from __future__ import annotations

import re

import pytest

from manip_planner.kinematics.robot_model import default_ur10_urdf_path
from manip_planner.scenarios import START_CONTACT_APART, START_CONTACT_TOUCHING

#: UR10 starts in capsule contact (METHOD.md section 26).
APART = list(START_CONTACT_APART.start_q)
GOAL = START_CONTACT_APART.goal_position
TOUCHING = list(START_CONTACT_TOUCHING.start_q)
WARNING = "collision meshes cannot be loaded"


@pytest.fixture(scope="module")
def node(colcon_install, ros_harness, tmp_path_factory):
    logs = tmp_path_factory.mktemp("start_contact_logs")
    params = {"log_directory": str(logs), "joint_state_timeout": 0.5}
    with ros_harness.planner_system(params, ready=lambda p: p.js_pub.get_subscription_count() > 0) as system:
        yield system


def test_a_start_in_capsule_contact_with_meshes_apart_gets_a_plan(node):
    response = node.probe.call(goal=GOAL, start=APART, use_singularity_avoidance=False, timeout=60.0)
    assert response.success and response.error_code == "", response.message
    assert max(abs(a - b) for a, b in zip(response.trajectory.points[0].positions, APART)) < 1e-4


def test_a_start_in_mesh_contact_is_refused(node):
    response = node.probe.call(goal=GOAL, start=TOUCHING, use_singularity_avoidance=False, timeout=60.0)
    assert not response.success
    assert response.error_code == "start_in_self_collision", response.message
    assert "so do their meshes" in response.message
    assert WARNING not in node.planner.output


def test_meshes_not_found_keep_the_capsule_decision_with_one_warning(node):
    text = open(default_ur10_urdf_path()).read().replace("package://example-robot-data/", "package://no_such_pkg/")
    probe = node.probe
    assert all(r.successful for r in probe.set_params(robot_description=text))
    try:
        for _ in range(2):
            response = probe.call(goal=GOAL, start=APART, use_singularity_avoidance=False, timeout=60.0)
            assert response.error_code == "start_in_self_collision", response.message
            assert "so do their meshes" not in response.message
        node.planner.wait_for_line(WARNING, timeout=10.0)
        assert len(re.findall(WARNING, node.planner.output)) == 1, node.planner.output
    finally:
        assert all(r.successful for r in probe.set_params(robot_description=""))
    response = probe.call(goal=GOAL, start=APART, use_singularity_avoidance=False, timeout=60.0)
    assert response.success, response.message
