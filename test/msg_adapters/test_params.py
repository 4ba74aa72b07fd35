"""Planner-node parameters: descriptors, conversion to NodeSettings, validation on set."""

import math
import os
from dataclasses import fields

import pytest
import rclpy
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter

from manip_planner.collision.obstacles import Box, Cylinder, Sphere
from manip_planner.config import PlannerConfig
from manip_planner.exceptions import InvalidInputError, ObstacleSpecError
from manip_planner.msg_adapters.params import (
    PARAMETERS,
    PLANNER_FIELDS,
    UNDESCRIBED_FIELDS,
    declare_planner_parameters,
    load_parameter_file,
    parameter_values,
    parse_obstacles,
    robot_from_settings,
    settings_from_values,
    validate_changes,
)

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CONFIG = os.path.join(ROOT, "config", "planner.yaml")


def test_every_planner_setting_is_a_parameter_with_a_description():
    names = {s.name for s in PARAMETERS}
    assert {f.name for f in fields(PlannerConfig)} == set(PLANNER_FIELDS) <= names
    assert UNDESCRIBED_FIELDS == (), "give these PlannerConfig fields a row in msg_adapters.params"
    for required in (
        "robot_urdf",
        "robot_description",
        "base_frame",
        "tool_frame",
        "joint_names",
        "obstacles",
        "sample_rate",
        "log_directory",
        "joint_state_timeout",
        "trajectory_topic",
    ):
        assert required in names
    for spec in PARAMETERS:
        d = spec.descriptor()
        assert d.description and d.type == spec.type
        if spec.range is not None and spec.type == ParameterType.PARAMETER_DOUBLE:
            assert d.floating_point_range[0].from_value <= d.floating_point_range[0].to_value
    assert next(s for s in PARAMETERS if s.name == "trajectory_topic").descriptor().read_only


def test_defaults_give_the_default_planner_config():
    settings = settings_from_values({})
    assert settings.planner == PlannerConfig()
    assert settings.base_frame == "base_link" and settings.tool_frame == "tool0"
    assert settings.obstacles == () and settings.joint_names == ()
    assert settings.sample_dt == pytest.approx(0.01)
    assert settings.log_directory.startswith(os.path.expanduser("~"))


def test_values_reach_the_planner_config():
    settings = settings_from_values(
        {
            "qc": 50.0,
            "n_support": 12,
            "solver": "dogleg",
            "duration": 3.0,
            "sigma_singularity": 0.1,
            "epsilon": 0.02,
            "max_iterations": 7,
            "singularity_continuation": [2.0],
        }
    )
    cfg = settings.planner
    assert (cfg.qc, cfg.n_support, cfg.solver, cfg.duration) == (50.0, 12, "dogleg", 3.0)
    assert (cfg.sigma_singularity, cfg.epsilon, cfg.max_iterations) == (0.1, 0.02, 7)
    assert cfg.singularity_continuation == (2.0,)


@pytest.mark.parametrize(
    "name, value, words",
    [
        ("qc", -1.0, "qc"),
        ("qc", math.nan, "qc"),
        ("n_support", 0, "n_support"),
        ("solver", "adam", "solver"),
        ("sample_rate", 0.0, "sample_rate"),
        ("joint_state_timeout", -1.0, "joint_state_timeout"),
        ("duration", "2", "duration"),
        ("base_frame", " ", "base_frame"),
        ("joint_names", ["a", "a"], "twice"),
        ("velocity_limit_margin", 1.0, "velocity_limit_margin"),
        ("n_interp", 2.5, "n_interp"),
    ],
)
def test_invalid_values_are_rejected_naming_the_parameter(name, value, words):
    with pytest.raises(InvalidInputError) as info:
        settings_from_values({name: value})
    assert words in str(info.value)


def test_obstacles_yaml_and_cli_syntax():
    obstacles = parse_obstacles(
        [
            "{type: box, name: table, center: [0.75, -0.15, 0.85], size: [0.6, 1.0, 0.05]}",
            '{"type": "sphere", "center": [0.5, 0.2, 0.6], "radius": 0.1}',
            "cylinder:0.4,-0.4,0.3,0.05,0.6",
            "  ",
        ]
    )
    assert [type(o) for o in obstacles] == [Box, Sphere, Cylinder]
    assert [o.name for o in obstacles] == ["table", "obstacle_1", "obstacle_2"]
    assert obstacles[0].size.tolist() == [0.6, 1.0, 0.05]
    assert obstacles[2].length == 0.6


@pytest.mark.parametrize(
    "entry, words",
    [
        ("{type: cone, center: [0, 0, 0]}", "obstacles[0]"),
        ("{type: sphere, center: [0, 0], radius: 0.1}", "center"),
        ("{type: sphere, center: [0, 0, 0], radius: -1}", "radius"),
        ("[1, 2, 3]", "mapping"),
        ("{type: box, center: [0, 0, 0", "YAML"),
    ],
)
def test_bad_obstacles_are_rejected(entry, words):
    with pytest.raises(ObstacleSpecError) as info:
        settings_from_values({"obstacles": [entry]})
    assert words in str(info.value)


def test_duplicate_obstacle_names_rejected():
    with pytest.raises(ObstacleSpecError, match="duplicate"):
        parse_obstacles(
            [
                "{type: sphere, name: a, center: [0, 0, 1], radius: 0.1}",
                "{type: sphere, name: a, center: [0, 1, 1], radius: 0.1}",
            ]
        )


def test_robot_from_settings_default_and_bad_frames():
    robot = robot_from_settings(settings_from_values({}))
    assert robot.n_dof == 6 and robot.tool_frame == "tool0"
    with pytest.raises(InvalidInputError, match="tool_frame"):
        robot_from_settings(settings_from_values({"tool_frame": "no_such_frame"}))
    with pytest.raises(InvalidInputError, match="urdf"):
        robot_from_settings(settings_from_values({"robot_urdf": "/nonexistent/robot.urdf"}))
    with open(robot.urdf_path, encoding="utf-8") as fh:
        xml = fh.read()
    from_xml = robot_from_settings(settings_from_values({"robot_description": xml}))
    assert from_xml.joint_names == robot.joint_names


def test_validate_changes_accepts_and_rejects_with_reason():
    current = {s.name: s.default for s in PARAMETERS}
    ok, settings = validate_changes(current, [Parameter("qc", Parameter.Type.DOUBLE, 10.0)])
    assert ok.successful and settings.planner.qc == 10.0
    bad, none = validate_changes(current, [Parameter("sigma_singularity", Parameter.Type.DOUBLE, 0.0)])
    assert not bad.successful and none is None
    assert "sigma_singularity" in bad.reason and "0.0" in bad.reason
    robot_bad, _ = validate_changes(
        current, [Parameter("tool_frame", Parameter.Type.STRING, "nowhere")], check_robot=robot_from_settings
    )
    assert not robot_bad.successful and "nowhere" in robot_bad.reason


def test_config_file_is_complete_valid_and_at_the_core_defaults():
    values = load_parameter_file(CONFIG)
    text = open(CONFIG, encoding="utf-8").read()
    for spec in PARAMETERS:  # every parameter is set or shown (commented) in the file
        assert spec.name in values or f"# {spec.name}:" in text, spec.name
    settings = settings_from_values(values)
    assert settings.planner == PlannerConfig(), "config/planner.yaml differs from PlannerConfig's defaults"
    assert settings.trajectory_topic.endswith("joint_trajectory")
    with pytest.raises(InvalidInputError, match="ros__parameters"):
        load_parameter_file(CONFIG, node_name="other_node")


@pytest.fixture
def node():
    rclpy.init(
        args=[
            "--ros-args",
            "-p",
            "qc:=20.0",
            "-p",
            "obstacles:=['{type: sphere, center: [0.5, 0.2, 0.6], radius: 0.1}']",
        ]
    )
    n = rclpy.create_node("planner_node")
    yield n
    n.destroy_node()
    rclpy.shutdown()


def test_declare_on_a_node_reads_overrides_and_types_empty_arrays(node):
    settings = declare_planner_parameters(node)
    assert settings.planner.qc == 20.0
    assert isinstance(settings.obstacles[0], Sphere)
    assert node.get_parameter("joint_names").type_ == Parameter.Type.STRING_ARRAY
    assert node.describe_parameter("sigma_singularity").floating_point_range
    values = parameter_values(node, [Parameter("qc", Parameter.Type.DOUBLE, 3.0)])
    assert values["qc"] == 3.0
    # the descriptor's range is enforced by rclpy on set, before any callback
    result = node.set_parameters([Parameter("qc", Parameter.Type.DOUBLE, -1.0)])[0]
    assert not result.successful and "qc" in result.reason


def test_link_capsules_parameter():
    from manip_planner.msg_adapters.params import capsules_from_settings, robot_from_settings

    settings = settings_from_values({"link_capsules": "{forearm_link: {radius: 0.09}, wrist_3_link: {disabled: true}}"})
    assert settings.capsule_overrides == {"forearm_link": {"radius": 0.09}, "wrist_3_link": {"disabled": True}}
    assert settings.link_capsules in settings.robot_key  # a change rebuilds the model
    capsules = capsules_from_settings(robot_from_settings(settings), settings)
    by_link = {c.link: c for c in capsules}
    assert by_link["forearm_link"].radius == 0.09 and "wrist_3_link" not in by_link
    for bad in ("[1, 2]", "{forearm_link: 3}", "{a: [unclosed"):
        with pytest.raises(InvalidInputError) as err:
            settings_from_values({"link_capsules": bad})
        assert err.value.field == "link_capsules"


def test_log_directory_default_honours_ros_home(monkeypatch):
    from manip_planner.msg_adapters.params import default_log_directory

    monkeypatch.setenv("ROS_HOME", "/tmp/some_ros_home")
    assert default_log_directory() == "/tmp/some_ros_home/manip_planner/logs"
    monkeypatch.delenv("ROS_HOME")
    assert default_log_directory() == "~/.ros/manip_planner/logs"


def test_new_node_parameters_are_validated():
    for name, bad in (("replan_max_state_age", -1.0), ("future_stamp_tolerance", 1e9), ("allowed_planning_time", 0.0)):
        with pytest.raises(InvalidInputError) as err:
            settings_from_values({name: bad})
        assert err.value.field == name
    with pytest.raises(InvalidInputError) as err:
        settings_from_values({"duration": 300.0})  # 30001 points at 100 Hz
    assert err.value.field == "duration" and "trajectory points" in str(err.value)
