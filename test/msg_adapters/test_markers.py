"""RViz markers of a plan: path colored by manipulability, goal, obstacles."""

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from visualization_msgs.msg import Marker

from manip_planner.collision.obstacles import Box, Cylinder, Sphere
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.msg_adapters.markers import manipulability_color, obstacle_marker, plan_markers, tool_path


def test_color_scale_red_to_green():
    low, mid, high = (manipulability_color(v, 0.4) for v in (0.0, 0.2, 0.4))
    assert (low.r, low.g) == (1.0, 0.0)
    assert (mid.r, mid.g) == (1.0, 1.0)
    assert (high.r, high.g) == (0.0, 1.0)
    assert manipulability_color(10.0, 0.4).g == 1.0 and manipulability_color(-1.0, 0.4).r == 1.0
    assert manipulability_color(float("nan"), 0.4).r == 1.0


def test_tool_path_matches_forward_kinematics():
    robot = RobotModel.ur10()
    q = np.array([[0.0, -1.2, 0.3, -1.2, 0.5, 0.0], [0.4, -1.0, 0.8, -1.5, 0.6, 0.2]])
    points = tool_path(robot, q)
    data = robot.create_data()
    assert points.shape == (2, 3)
    np.testing.assert_allclose(points[1], robot.tool_position(data, q[1]))


def test_plan_markers_layout():
    points = np.column_stack([np.linspace(0, 1, 5), np.zeros(5), np.ones(5)])
    lam = np.linspace(0.0, 0.4, 5)
    obstacles = (
        Box(center=(1, 0, 0), size=(0.2, 0.4, 0.6), name="b"),
        Sphere(center=(0, 1, 0), radius=0.1),
        Cylinder(center=(0, 0, 1), radius=0.05, length=0.3),
    )
    msg = plan_markers(points, lam, "base_link", Time(sec=3), full_scale=0.4, goal=(1.0, 0.0, 1.0), obstacles=obstacles)
    kinds = [(m.ns, m.type, m.action) for m in msg.markers]
    assert kinds[0][2] == Marker.DELETEALL
    assert ("tool_path", Marker.LINE_STRIP, Marker.ADD) in kinds
    assert ("goal", Marker.SPHERE, Marker.ADD) in kinds
    path = next(m for m in msg.markers if m.ns == "tool_path")
    assert path.header.frame_id == "base_link" and path.header.stamp.sec == 3
    assert len(path.points) == len(path.colors) == 5
    assert path.points[4].x == pytest.approx(1.0) and path.colors[0].r == 1.0 and path.colors[4].g == 1.0
    shapes = [m for m in msg.markers if m.ns == "obstacles"]
    assert [m.type for m in shapes] == [Marker.CUBE, Marker.SPHERE, Marker.CYLINDER]
    assert (shapes[0].scale.x, shapes[0].scale.y, shapes[0].scale.z) == pytest.approx((0.2, 0.4, 0.6))
    assert shapes[1].scale.x == pytest.approx(0.2)
    assert (shapes[2].scale.x, shapes[2].scale.z) == pytest.approx((0.1, 0.3))
    assert len({m.id for m in shapes}) == 3
    text = next(m for m in msg.markers if m.ns == "info")
    assert "mean 0.50" in text.text and "final 1.00" in text.text


def test_unknown_obstacle_has_no_marker():
    class Cone:
        center = (0.0, 0.0, 0.0)

    assert obstacle_marker(Cone(), 0, "base_link", Time()) is None
