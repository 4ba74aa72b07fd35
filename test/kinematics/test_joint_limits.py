"""merge_joint_limits, JointLimits and RobotModel.with_limits / panda."""

import math

import numpy as np
import pytest

from manip_planner.exceptions import InvalidInputError
from manip_planner.kinematics.joint_limits import merge_joint_limits
from manip_planner.kinematics.robot_model import JointLimits, RobotModel


@pytest.fixture(scope="module")
def panda():
    return RobotModel.panda()


def test_merge_sets_acceleration_velocity_scaling(ur10):
    spec = {
        "default_velocity_scaling_factor": 0.5,
        "default_acceleration_scaling_factor": 0.25,
        "joint_limits": {
            "shoulder_pan_joint": {"has_acceleration_limits": True, "max_acceleration": 4.0},
            "elbow_joint": {"has_velocity_limits": True, "max_velocity": 1.0, "max_acceleration": 3.0},
            "wrist_3_joint": {"has_position_limits": True, "min_position": -1.0, "max_position": 2.0},
        },
    }
    robot = merge_joint_limits(ur10, spec)
    lim = robot.limits
    assert lim.acceleration[0] == 4.0 and lim.acceleration[2] == 3.0 and math.isinf(lim.acceleration[1])
    assert lim.velocity[2] == 1.0 and lim.velocity[0] == ur10.limits.velocity[0]
    assert lim.velocity_scaling == 0.5 and lim.acceleration_scaling == 0.25
    assert lim.max_velocity[2] == 0.5 and lim.max_acceleration[0] == 1.0
    assert lim.lower[5] == -1.0 and lim.upper[5] == 2.0 and lim.lower[4] == ur10.limits.lower[4]
    # the original is untouched, the kinematics are shared
    assert math.isinf(ur10.limits.acceleration[0]) and robot.joint_names == ur10.joint_names
    assert robot.name == "ur10"


def test_flags_false_keep_urdf_or_remove_acceleration(ur10):
    first = merge_joint_limits(ur10, {"joint_limits": {"elbow_joint": {"max_acceleration": 3.0}}})
    spec = {
        "joint_limits": {
            "elbow_joint": {
                "has_velocity_limits": False,
                "max_velocity": 0.1,
                "has_acceleration_limits": False,
                "max_acceleration": 3.0,
            }
        }
    }
    robot = merge_joint_limits(first, spec)
    assert robot.limits.velocity[2] == ur10.limits.velocity[2] and math.isinf(robot.limits.acceleration[2])


@pytest.mark.parametrize(
    "spec, field",
    [
        ({"joint_limits": {"no_such_joint": {"max_velocity": 1.0}}}, "joint_limits.no_such_joint"),
        (
            {"joint_limits": {"elbow_joint": {"has_acceleration_limits": True, "max_acceleration": -1.0}}},
            "joint_limits.elbow_joint.max_acceleration",
        ),
        ({"joint_limits": {"elbow_joint": {"max_velocity": float("nan")}}}, "joint_limits.elbow_joint.max_velocity"),
        ({"joint_limits": {"elbow_joint": {"max_velocity": 0.0}}}, "joint_limits.elbow_joint.max_velocity"),
        ({"joint_limits": {"elbow_joint": {"max_velocity": "fast"}}}, "joint_limits.elbow_joint.max_velocity"),
        (
            {"joint_limits": {"elbow_joint": {"max_acceleration": float("inf")}}},
            "joint_limits.elbow_joint.max_acceleration",
        ),
        ({"joint_limits": {"elbow_joint": {"max_speed": 1.0}}}, "joint_limits.elbow_joint.max_speed"),
        (
            {"joint_limits": {"elbow_joint": {"has_velocity_limits": "yes"}}},
            "joint_limits.elbow_joint.has_velocity_limits",
        ),
        (
            {"joint_limits": {"elbow_joint": {"has_acceleration_limits": True}}},
            "joint_limits.elbow_joint.max_acceleration",
        ),
        (
            {"joint_limits": {"elbow_joint": {"has_position_limits": True, "max_position": 9.0}}},
            "joint_limits.elbow_joint.max_position",
        ),
        (
            {"joint_limits": {"elbow_joint": {"has_position_limits": True, "min_position": 1, "max_position": 0}}},
            "joint_limits.elbow_joint.max_position",
        ),
        ({"joint_limits": {"elbow_joint": 3.0}}, "joint_limits.elbow_joint"),
        ({"joint_limits": [1, 2]}, "joint_limits"),
        ({"default_velocity_scaling_factor": 1.5}, "default_velocity_scaling_factor"),
        ({"default_acceleration_scaling_factor": 0.0}, "default_acceleration_scaling_factor"),
        ({"joint_limit": {}}, "joint_limit"),
        ([1, 2], "joint_limits"),
    ],
)
def test_bad_specs_name_joint_and_key(ur10, spec, field):
    with pytest.raises(InvalidInputError) as info:
        merge_joint_limits(ur10, spec)
    assert info.value.field == field
    assert field in str(info.value)


def test_ignore_joints(panda):
    spec = {"joint_limits": {"panda_finger_joint1": {"max_velocity": 0.2}, "panda_joint2": {"max_acceleration": 7.5}}}
    with pytest.raises(InvalidInputError):
        merge_joint_limits(panda, spec)
    robot = merge_joint_limits(panda, spec, ignore_joints=["panda_finger_joint1"])
    assert robot.limits.acceleration[1] == 7.5


def test_panda_model(panda):
    assert panda.name == "panda" and panda.n_dof == 7 and panda.base_frame == "panda_link0"
    assert panda.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert panda.limits.upper[3] == pytest.approx(-0.0698)
    flange = RobotModel.panda(tool_frame="panda_link8")
    q = np.zeros(7)
    d = np.linalg.norm(panda.tool_position(panda.create_data(), q) - flange.tool_position(flange.create_data(), q))
    assert d == pytest.approx(0.1034, abs=1e-4)


def test_joint_limits_validation():
    ok = JointLimits(lower=[-1, -1], upper=[1, 1], velocity=[1, 2])
    assert np.all(np.isinf(ok.acceleration)) and ok.velocity_scaling == 1.0
    assert not ok.has_acceleration_limits
    with pytest.raises(InvalidInputError, match="acceleration"):
        JointLimits(lower=[-1, -1], upper=[1, 1], velocity=[1, 2], acceleration=[1, -1])
    with pytest.raises(InvalidInputError, match="velocity_scaling"):
        JointLimits(lower=[-1, -1], upper=[1, 1], velocity=[1, 2], velocity_scaling=0.0)
    with pytest.raises(InvalidInputError, match="upper"):
        JointLimits(lower=[-1, 1], upper=[1, 1], velocity=[1, 2])
    with pytest.raises(InvalidInputError, match="acceleration"):
        JointLimits(lower=[-1, -1], upper=[1, 1], velocity=[1, 2], acceleration=[1, np.nan])
    with pytest.raises(InvalidInputError, match="unknown"):
        ok.replace(jerk=1.0)
    assert ok.replace(acceleration=[3.0, 4.0]).has_acceleration_limits


def test_with_limits_checks_size_and_finiteness(ur10):
    with pytest.raises(InvalidInputError):
        ur10.with_limits(JointLimits(lower=[-1], upper=[1], velocity=[1]))
    with pytest.raises(InvalidInputError, match="velocity"):
        ur10.with_limits(ur10.limits.replace(velocity=np.full(6, np.inf)))
    with pytest.raises(InvalidInputError):
        ur10.with_limits("fast")
