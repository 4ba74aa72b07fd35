"""load_joint_limits: the shipped defaults and bad files."""

import json

import numpy as np
import pytest
import yaml

from manip_planner.exceptions import InvalidInputError
from manip_planner.io import joint_limits_file as jl_file
from manip_planner.io.cache_files import NO_CACHE_ENV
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


@pytest.fixture
def fresh_cache(monkeypatch, tmp_path):
    """An empty cache directory (through XDG_CACHE_HOME)."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.delenv(NO_CACHE_ENV, raising=False)
    return tmp_path / "cache" / "manip_planner"


def _parse_fails(monkeypatch):
    def fail(*args, **kwargs):
        raise AssertionError("the YAML parser ran although a valid cache file exists")

    monkeypatch.setattr(jl_file, "_parse", fail)


def test_parsed_file_is_cached_and_read_back(fresh_cache, monkeypatch, ur10):
    expected = load_joint_limits("", ur10)
    assert len(list(fresh_cache.glob("joint_limits-*.json"))) == 1
    _parse_fails(monkeypatch)
    again = load_joint_limits("", ur10)
    np.testing.assert_array_equal(again.limits.acceleration, expected.limits.acceleration)
    np.testing.assert_array_equal(again.limits.velocity, expected.limits.velocity)
    path = default_joint_limits_path("ur10")
    assert jl_file.read_joint_limits_yaml(path) == yaml.safe_load(open(path, encoding="utf-8").read())


def test_content_that_json_would_change_is_not_cached(fresh_cache, tmp_path, ur10):
    path = tmp_path / "limits.yaml"
    path.write_text("joint_limits: {}\n1: integer key\nwhen: 2024-01-01\n")
    first = jl_file.read_joint_limits_yaml(str(path))
    assert first == yaml.safe_load(path.read_text())
    assert not fresh_cache.exists() or not list(fresh_cache.glob("joint_limits-*.json"))


def test_corrupted_cache_file_parses_again(fresh_cache, tmp_path):
    path = tmp_path / "limits.yaml"
    path.write_text("joint_limits:\n  elbow_joint:\n    max_velocity: 1.5\n")
    assert jl_file.read_joint_limits_yaml(str(path))["joint_limits"]["elbow_joint"]["max_velocity"] == 1.5
    (cached,) = fresh_cache.glob("joint_limits-*.json")
    cached.write_text("{not json")
    assert jl_file.read_joint_limits_yaml(str(path))["joint_limits"]["elbow_joint"]["max_velocity"] == 1.5
    assert json.loads(cached.read_text())["data"]["joint_limits"]["elbow_joint"]["max_velocity"] == 1.5


def test_no_cache_env_parses_every_time(fresh_cache, monkeypatch, ur10):
    monkeypatch.setenv(NO_CACHE_ENV, "1")
    load_joint_limits("", ur10)
    assert not fresh_cache.exists()
