"""The generated manip_planner_msgs module: defaults, installed definition, a service round trip."""

import sys
from pathlib import Path

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor

from manip_planner.msg_adapters.goal import goal_to_point_stamped
from manip_planner.msg_adapters.joint_state import arrays_to_joint_state
from manip_planner_msgs.srv import PlanTrajectory  # built into the venv by scripts/build_interfaces.sh

REPO = Path(__file__).resolve().parents[2]


def test_request_defaults_and_fields():
    req = PlanTrajectory.Request()
    assert req.duration == 0.0
    assert req.use_singularity_avoidance is True
    assert req.execute is False
    assert len(req.start.name) == 0
    assert req.allowed_planning_time == 0.0  # the parameter
    assert req.velocity_scaling_factor == 0.0 and req.acceleration_scaling_factor == 0.0  # the file's defaults
    assert set(PlanTrajectory.Response.get_fields_and_field_types()) == {
        "success",
        "error_code",
        "message",
        "trajectory",
        "manipulability",
        "mean_manipulability",
        "final_manipulability",
        "goal_error",
        "planning_time",
        "duration",
    }
    assert PlanTrajectory.Response.get_fields_and_field_types()["manipulability"] == "sequence<double>"


def test_installed_definition_matches_the_source():
    installed = Path(sys.prefix) / "share" / "manip_planner_msgs" / "srv" / "PlanTrajectory.srv"
    source = REPO / "manip_planner_msgs" / "srv" / "PlanTrajectory.srv"
    assert installed.read_text() == source.read_text(), "stale build: run bash scripts/setup_env.sh"
    index = Path(sys.prefix) / "share" / "ament_index" / "resource_index"
    assert (index / "rosidl_interfaces" / "manip_planner_msgs").is_file()
    assert (index / "packages" / "manip_planner_msgs").is_file()


def test_service_round_trip(rclpy_context, ros_harness):
    server = rclpy.create_node("plan_server", context=rclpy_context)
    client_node = rclpy.create_node("plan_client", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    received = []

    def handle(request, response):
        received.append(request)
        response.success = True
        response.error_code = ""
        response.message = f"planned to {request.goal.point.x:.2f}"
        response.trajectory.joint_names = list(request.start.name)
        response.manipulability = [0.05, 0.06, 0.07]
        response.mean_manipulability = 0.06
        response.final_manipulability = 0.07
        response.goal_error = 1e-5
        response.planning_time = 0.25
        return response

    try:
        server.create_service(PlanTrajectory, "plan_trajectory", handle)
        client = client_node.create_client(PlanTrajectory, "plan_trajectory")
        executor.add_node(server)
        executor.add_node(client_node)
        assert ros_harness.spin_until(executor, client.service_is_ready, timeout=5.0)
        request = PlanTrajectory.Request()
        request.start = arrays_to_joint_state(["a", "b"], [0.1, 0.2])
        request.goal = goal_to_point_stamped([0.6, -0.1, 0.4], "base_link")
        request.duration = 2.5
        request.execute = True
        future = client.call_async(request)
        executor.spin_until_future_complete(future, timeout_sec=5.0)
        response = future.result()
    finally:
        executor.shutdown()
        server.destroy_node()
        client_node.destroy_node()
    assert response is not None and response.success
    assert response.message == "planned to 0.60"
    assert list(response.trajectory.joint_names) == ["a", "b"]
    np.testing.assert_allclose(response.manipulability, [0.05, 0.06, 0.07])
    assert response.planning_time == 0.25
    (got,) = received
    assert got.duration == 2.5 and got.execute and got.use_singularity_avoidance
    assert got.goal.header.frame_id == "base_link"
    assert list(got.start.position) == [0.1, 0.2]
