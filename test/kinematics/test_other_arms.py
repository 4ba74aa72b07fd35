"""Arms other than the UR10 and the Panda: continuous joints, sub-chains, 5 joints, name clashes."""

import numpy as np
import pinocchio as pin
import pytest

from manip_planner.cli.arm_sweep import ARMS, arm_urdf_path, load_arm
from manip_planner.exceptions import InvalidInputError, RobotModelError, UnknownFrameError
from manip_planner.kinematics.manipulability import ManipulabilityModel
from manip_planner.kinematics.robot_model import CONTINUOUS_RANGE, RobotModel


def _full_model(spec):
    return pin.buildModelFromUrdf(arm_urdf_path(spec))


def _full_q(full: pin.Model, robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """The configuration of the unreduced model: q for the planned joints (cos/sin for
    continuous ones), neutral (clipped into the limits, as the reduction locks them) elsewhere."""
    x = np.clip(pin.neutral(full), full.lowerPositionLimit, full.upperPositionLimit)
    for name, value in zip(robot.joint_names, q):
        j = full.joints[full.getJointId(name)]
        if j.nq == 2:
            x[j.idx_q : j.idx_q + 2] = (np.cos(value), np.sin(value))
        else:
            x[j.idx_q] = value
    return x


@pytest.mark.parametrize("arm", ["kinova_j2s6s200", "pr2_left"])
def test_continuous_joints_are_planned_with_the_same_kinematics(arm):
    spec = ARMS[arm]
    robot = load_arm(spec)
    full = _full_model(spec)
    chain_nq2 = [n for n in robot.joint_names if full.joints[full.getJointId(n)].nq == 2]
    assert chain_nq2 and robot.continuous_joints == tuple(chain_nq2)  # none dropped
    for name in robot.continuous_joints:
        j = robot.joint_names.index(name)
        assert (robot.limits.lower[j], robot.limits.upper[j]) == CONTINUOUS_RANGE
        assert robot.limits.velocity[j] == full.velocityLimit[full.joints[full.getJointId(name)].idx_v]
    rng = np.random.default_rng(0)
    data, fdata = robot.create_data(), full.createData()
    base = full.getFrameId(spec.base, pin.FrameType.BODY)
    tool = full.getFrameId(spec.tool)
    for _ in range(5):
        q = robot.random_configuration(rng)
        pin.framesForwardKinematics(full, fdata, _full_q(full, robot, q))
        expected = fdata.oMf[base].actInv(fdata.oMf[tool])
        got = robot.tool_placement(data, q)
        assert np.allclose(got.homogeneous, expected.homogeneous, atol=1e-12)


def test_continuous_joint_without_velocity_limit_names_it():
    urdf = """<robot name="two">
      <link name="base"/><link name="a"/><link name="tool"/>
      <joint name="j1" type="continuous"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/></joint>
      <joint name="j2" type="revolute"><parent link="a"/><child link="tool"/><origin xyz="0.3 0 0"/>
        <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="2"/></joint>
    </robot>"""
    with pytest.raises(RobotModelError, match="j1"):
        RobotModel.from_urdf_string(urdf, tool_frame="tool")
    robot = RobotModel.from_urdf_string(urdf, tool_frame="tool", velocity_limits=[1.5, 2.0])
    assert robot.joint_names == ("j1", "j2") and robot.continuous_joints == ("j1",)
    assert robot.limits.velocity.tolist() == [1.5, 2.0]


@pytest.mark.parametrize("arm", ["tiago_arm", "pr2_left", "talos_left", "baxter_left"])
def test_sub_chain_plans_the_joints_between_base_and_tool(arm):
    spec = ARMS[arm]
    robot = load_arm(spec)
    full = _full_model(spec)
    base_joint = full.frames[full.getFrameId(spec.base, pin.FrameType.BODY)].parentJoint
    tool_joint = full.frames[full.getFrameId(spec.tool)].parentJoint
    between = [full.names[j] for j in full.supports[tool_joint] if j not in set(full.supports[base_joint])]
    assert list(robot.joint_names) == between and robot.n_dof == 7
    # the pose is relative to the named base, whatever the locked joints above it
    data, fdata = robot.create_data(), full.createData()
    q = robot.random_configuration(np.random.default_rng(1))
    pin.framesForwardKinematics(full, fdata, _full_q(full, robot, q))
    expected = fdata.oMf[full.getFrameId(spec.base, pin.FrameType.BODY)].actInv(fdata.oMf[full.getFrameId(spec.tool)])
    assert np.allclose(robot.tool_placement(data, q).homogeneous, expected.homogeneous, atol=1e-12)


def test_planning_a_joint_above_the_base_names_it():
    spec = ARMS["tiago_arm"]
    joints = ["torso_lift_joint"] + [f"arm_{k}_joint" for k in range(1, 8)]
    with pytest.raises(RobotModelError, match="torso_lift_joint"):
        RobotModel.from_urdf_file(arm_urdf_path(spec), base_frame=spec.base, tool_frame=spec.tool, joint_names=joints)
    # with the base below it, the prismatic torso joint is planned
    robot = RobotModel.from_urdf_file(arm_urdf_path(spec), base_frame="base_link", tool_frame=spec.tool)
    assert robot.joint_names[0] == "torso_lift_joint" and robot.n_dof == 8


def test_tool_frame_above_the_base_is_refused():
    spec = ARMS["talos_left"]
    with pytest.raises(RobotModelError, match="no joint moves it"):
        RobotModel.from_urdf_file(arm_urdf_path(spec), base_frame=spec.tool, tool_frame=spec.base)


@pytest.mark.parametrize("field", ["base_frame", "tool_frame"])
def test_bad_frames_are_typed(field):
    spec = ARMS["xarm7"]
    kwargs = {"base_frame": spec.base, "tool_frame": spec.tool, field: "no_such_frame"}
    with pytest.raises(UnknownFrameError) as info:
        RobotModel.from_urdf_file(arm_urdf_path(spec), **kwargs)
    assert info.value.field == field and "link_eef" in str(info.value)


def test_joint_and_link_with_one_name():
    # the SO-100's last joint and the link it carries are both "gripper": the link is the tool
    robot = load_arm(ARMS["so100"])
    assert robot.n_dof == 5 and "gripper" not in robot.joint_names
    frame = robot.pin_model.frames[robot.tool_frame_id]
    assert frame.name == "gripper" and frame.type == pin.FrameType.BODY
    assert robot.frame_id("gripper") == robot.tool_frame_id


def test_five_joints_need_the_translation_manipulability():
    robot = load_arm(ARMS["so100"])
    with pytest.raises(InvalidInputError, match="vanish"):
        ManipulabilityModel(robot, kind="full", lambda_max=1.0)
    manip = ManipulabilityModel(robot, kind="translation")
    data = robot.create_data()
    q = robot.random_configuration(np.random.default_rng(2))
    J = robot.tool_jacobian(data, q)[:3]
    assert manip.value(data, q) == pytest.approx(np.sqrt(np.linalg.det(J @ J.T)), rel=1e-9)
    assert 0.0 < manip.value(data, q) <= manip.lambda_max


def test_other_arms_have_no_acceleration_limits_by_default():
    robot = load_arm(ARMS["ur5"])  # the shipped joint_limits.yaml is the UR10's only
    assert not robot.limits.has_acceleration_limits
