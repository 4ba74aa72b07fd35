"""load_joint_limits: the shipped defaults and bad files."""

import numpy as np
import pytest

from manip_planner.exceptions import InvalidInputError
from manip_planner.io.joint_limits_file import default_joint_limits_path, load_joint_limits
from manip_planner.kinematics.robot_model import RobotModel

FRANKA_ACCELERATIONS = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]  # rad/s^2, datasheet


def test_shipped_defaults(ur10):
    robot = load_joint_limits("", ur10)
    assert np.all(robot.limits.acceleration == 10.0)
    np.testing.assert_array_equal(robot.limits.velocity, ur10.limits.velocity)
    panda = load_joint_limits("", RobotModel.panda())
    np.testing.assert_array_equal(panda.limits.acceleration, FRANKA_ACCELERATIONS)
    assert default_joint_limits_path("no_such_robot") is None


def test_robot_without_default_is_unchanged(ur10):
    other = RobotModel.from_urdf_string(ur10.urdf_xml, base_frame="base_link", name="my_arm")
    assert load_joint_limits("", other) is other


def test_user_file(tmp_path, ur10):
    path = tmp_path / "limits.yaml"
    path.write_text("joint_limits:\n  elbow_joint:\n    has_acceleration_limits: true\n    max_acceleration: 2.5\n")
    robot = load_joint_limits(str(path), ur10)
    assert robot.limits.acceleration[2] == 2.5 and np.isinf(robot.limits.acceleration[0])


@pytest.mark.parametrize(
    "text, field",
    [
        ("joint_limits: [unclosed", "joint_limits"),
        ("- just\n- a list\n", "joint_limits"),
        ("joint_limits:\n  wrist_9_joint:\n    max_velocity: 1.0\n", "joint_limits.wrist_9_joint"),
        ("joint_limits:\n  elbow_joint:\n    max_acceleration: -3\n", "joint_limits.elbow_joint.max_acceleration"),
        ("joint_limits:\n  elbow_joint:\n    max_velocity: .nan\n", "joint_limits.elbow_joint.max_velocity"),
    ],
)
def test_bad_files(tmp_path, ur10, text, field):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(InvalidInputError) as info:
        load_joint_limits(str(path), ur10)
    assert info.value.field == field


def test_missing_and_binary_files(tmp_path, ur10):
    with pytest.raises(InvalidInputError, match="cannot be read"):
        load_joint_limits(str(tmp_path / "missing.yaml"), ur10)
    path = tmp_path / "binary.yaml"
    path.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(InvalidInputError) as info:
        load_joint_limits(str(path), ur10)
    assert info.value.field == "joint_limits"


def test_default_of_a_namesake_robot_with_other_joints_is_not_applied(ur10):
    xml = ur10.urdf_xml
    for joint in ur10.joint_names:
        xml = xml.replace(f'"{joint}"', f'"arm_{joint}"')
    other = RobotModel.from_urdf_string(xml, base_frame="base_link")
    assert other.name == "ur10" and other.joint_names[0] == "arm_shoulder_pan_joint"
    assert load_joint_limits("", other) is other
