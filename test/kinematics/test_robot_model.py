"""RobotModel: kinematic derivatives against finite differences, and input validation."""

import numpy as np
import pinocchio as pin
import pytest

from manip_planner.exceptions import InvalidInputError, RobotModelError, UnknownFrameError, UnknownJointError
from manip_planner.kinematics.robot_model import RobotModel, default_ur10_urdf_path
from manip_planner.validation import check_vector

EPS = 1e-6  # rad, central differences
TOL = 1e-7  # absolute, on entries of order 1 (truncation ~EPS^2, rounding ~1e-16/EPS)


@pytest.fixture(scope="module")
def ur10_rotated_base():
    """The UR10 with outputs in the ``base`` frame (rotated by 180 deg about z)."""
    return RobotModel.ur10(base_frame="base")


def _random_qs(robot, n, seed):
    rng = np.random.default_rng(seed)
    return [robot.random_configuration(rng) for _ in range(n)]


def _fd(f, q, eps=EPS):
    """Central differences of f (any array shape) w.r.t. q: result[..., k] = df/dq_k."""
    cols = []
    for k in range(q.size):
        dq = np.zeros_like(q)
        dq[k] = eps
        cols.append((f(q + dq) - f(q - dq)) / (2 * eps))
    return np.stack(cols, axis=-1)


def _angular_fd(robot, data, q, eps=EPS):
    """Columns omega_k from R(q + eps e_k) R(q - eps e_k)^T = exp(2 eps [omega_k]x), base axes."""
    cols = []
    for k in range(q.size):
        dq = np.zeros_like(q)
        dq[k] = eps
        Rp = robot.tool_placement(data, q + dq).rotation
        Rm = robot.tool_placement(data, q - dq).rotation
        cols.append(pin.log3(Rp @ Rm.T) / (2 * eps))
    return np.column_stack(cols)


@pytest.mark.parametrize("base", ["base_link", "base"])
def test_tool_jacobian_matches_finite_differences(base, ur10, ur10_rotated_base):
    robot = ur10 if base == "base_link" else ur10_rotated_base
    data = robot.create_data()
    for q in _random_qs(robot, 5, seed=1):
        J = robot.tool_jacobian(data, q)
        Jv_fd = _fd(lambda x: robot.tool_position(data, x), q)
        Jw_fd = _angular_fd(robot, data, q)
        np.testing.assert_allclose(J[:3], Jv_fd, atol=TOL)
        np.testing.assert_allclose(J[3:], Jw_fd, atol=TOL)


@pytest.mark.parametrize("base", ["base_link", "base"])
def test_tool_jacobian_hessian_matches_finite_differences(base, ur10, ur10_rotated_base):
    robot = ur10 if base == "base_link" else ur10_rotated_base
    data = robot.create_data()
    for q in _random_qs(robot, 5, seed=2):
        J, H = robot.tool_jacobian_hessian(data, q)
        assert J.shape == (6, 6) and H.shape == (6, 6, 6)
        np.testing.assert_allclose(J, robot.tool_jacobian(data, q), atol=1e-12)
        # _fd gives dJ[r, j]/dq_k at [r, j, k]; H[k] = dJ/dq_k.
        H_fd = np.moveaxis(_fd(lambda x: robot.tool_jacobian(data, x), q), -1, 0)
        np.testing.assert_allclose(H, H_fd, atol=TOL)


def test_rotated_base_rotates_outputs(ur10, ur10_rotated_base):
    q = _random_qs(ur10, 1, seed=3)[0]
    Rz = np.diag([-1.0, -1.0, 1.0])  # base_link -> base: 180 deg about z
    p = ur10.tool_position(ur10.create_data(), q)
    p_rot = ur10_rotated_base.tool_position(ur10_rotated_base.create_data(), q)
    np.testing.assert_allclose(p_rot, Rz @ p, atol=1e-12)


def test_frame_point_jacobian_matches_finite_differences(ur10, ur10_data):
    robot, data = ur10, ur10_data
    offset = np.array([0.03, -0.05, 0.2])  # a point fixed on each link, in the link frame
    for q in _random_qs(robot, 3, seed=4):
        for link in ("shoulder_link", "upper_arm_link", "forearm_link", "wrist_3_link"):
            fid = robot.frame_id(link)

            def point(x, fid=fid):
                robot.forward(data, x)
                return robot.bMframe(data, fid).act(offset)

            p = point(q)
            robot.compute_joint_jacobians(data, q)
            Jp = robot.frame_point_jacobian(data, fid, p)
            assert Jp.shape == (3, 6)
            np.testing.assert_allclose(Jp, _fd(point, q), atol=TOL)


def test_unknown_frame_raises(ur10):
    with pytest.raises(UnknownFrameError) as info:
        ur10.frame_id("no_such_link")
    assert info.value.field == "frame" and info.value.value == "no_such_link"
    with pytest.raises(UnknownFrameError):
        RobotModel.ur10(tool_frame="no_such_tool")
    with pytest.raises(UnknownFrameError):
        RobotModel.ur10(base_frame="no_such_base")


def test_unknown_joint_raises():
    with pytest.raises(UnknownJointError) as info:
        RobotModel.ur10(joint_names=["shoulder_pan_joint", "no_such_joint"])
    assert info.value.value == "no_such_joint"
    with pytest.raises(UnknownJointError):
        RobotModel.ur10(locked_positions={"no_such_joint": 0.0})


def test_base_moved_by_a_joint_is_rejected():
    # planning a joint that moves the base is refused, and the message names the joints
    every = [f"{p}_joint" for p in ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")]
    with pytest.raises(RobotModelError, match="shoulder_pan_joint"):
        RobotModel.ur10(base_frame="forearm_link", joint_names=every)


def test_base_on_the_chain_plans_the_joints_below_it():
    # by default only the joints between base and tool are planned; the others are locked
    robot = RobotModel.ur10(base_frame="forearm_link")
    assert robot.joint_names == ("wrist_1_joint", "wrist_2_joint", "wrist_3_joint")


@pytest.mark.parametrize(
    "text",
    [
        "",
        "not xml at all",
        "<robot name='x'><link name='a'>",
        "<?xml version='1.0'?><robot name='r'><joint name='j' type='revolute'>"
        "<parent link='nope'/><child link='none'/></joint></robot>",
    ],
)
def test_malformed_urdf_raises(text):
    with pytest.raises(RobotModelError):
        RobotModel.from_urdf_string(text)


def test_missing_urdf_file_raises(tmp_path):
    with pytest.raises(RobotModelError):
        RobotModel.from_urdf_file(str(tmp_path / "missing.urdf"))


def test_from_string_equals_from_file(ur10):
    with open(default_ur10_urdf_path(), encoding="utf-8") as fh:
        robot = RobotModel.from_urdf_string(fh.read(), base_frame="base_link")
    q = _random_qs(ur10, 1, seed=5)[0]
    np.testing.assert_allclose(
        robot.tool_position(robot.create_data(), q), ur10.tool_position(ur10.create_data(), q), atol=1e-14
    )
    assert robot.joint_names == ur10.joint_names and robot.n_dof == 6


@pytest.mark.parametrize("bad", [np.zeros(5), np.zeros(7), [0.0] * 5, []])
def test_wrong_vector_length_raises(ur10, bad):
    with pytest.raises(InvalidInputError) as info:
        ur10.check_q(bad)
    assert info.value.field == "q"


@pytest.mark.parametrize("bad_value", [np.nan, np.inf, -np.inf])
def test_non_finite_vector_raises(ur10, bad_value):
    q = np.zeros(6)
    q[2] = bad_value
    with pytest.raises(InvalidInputError):
        ur10.check_q(q)
    with pytest.raises(InvalidInputError):
        check_vector("goal", [0.0, bad_value, 1.0], 3)


def test_non_numeric_vector_raises():
    with pytest.raises(InvalidInputError):
        check_vector("goal", ["a", "b", "c"], 3)


def test_limits_are_read_only_and_contain_random_samples(ur10, rng):
    with pytest.raises(ValueError):
        ur10.limits.lower[0] = 0.0
    for _ in range(20):
        assert ur10.limits.contains(ur10.random_configuration(rng))
    assert not ur10.limits.contains(ur10.limits.upper + 0.1)
