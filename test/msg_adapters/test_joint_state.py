"""JointState <-> numpy conversion: matching by name, validation, round trip."""

import math

import numpy as np
import pytest
from sensor_msgs.msg import JointState

from manip_planner.exceptions import InvalidInputError
from manip_planner.msg_adapters.joint_state import arrays_to_joint_state, joint_state_to_arrays, stamp_to_time_msg

UR10 = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]


def _msg(names, position, velocity=()):
    msg = JointState()
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    return msg


def test_in_order():
    q = np.linspace(-1.0, 1.0, 6)
    qd = np.linspace(0.1, 0.6, 6)
    got_q, got_qd = joint_state_to_arrays(_msg(UR10, q, qd), UR10)
    np.testing.assert_array_equal(got_q, q)
    np.testing.assert_array_equal(got_qd, qd)


def test_any_order_and_extra_joints_ignored():
    rng = np.random.default_rng(0)
    q = rng.uniform(-3, 3, 6)
    qd = rng.uniform(-1, 1, 6)
    perm = rng.permutation(6)
    names = [UR10[i] for i in perm] + ["gripper_finger_joint"]
    msg = _msg(names, list(q[perm]) + [math.nan], list(qd[perm]) + [0.3])
    got_q, got_qd = joint_state_to_arrays(msg, UR10)
    np.testing.assert_array_equal(got_q, q)
    np.testing.assert_array_equal(got_qd, qd)


def test_velocities_optional():
    q, qd = joint_state_to_arrays(_msg(UR10, range(6)), UR10)
    np.testing.assert_array_equal(qd, np.zeros(6))
    assert q.shape == (6,)


def test_missing_joints_are_named():
    with pytest.raises(InvalidInputError) as err:
        joint_state_to_arrays(_msg(UR10[:4], range(4)), UR10, field="start")
    assert err.value.field == "start.name"
    assert "wrist_2_joint" in str(err.value) and "wrist_3_joint" in str(err.value)
    assert err.value.code == "missing_joints"  # set where it is raised


def test_empty_message():
    with pytest.raises(InvalidInputError, match="empty") as err:
        joint_state_to_arrays(JointState(), UR10)
    assert err.value.field == "joint_state.name"


@pytest.mark.parametrize(
    "position, velocity, field",
    [
        (range(5), (), "joint_state.position"),
        (range(6), range(3), "joint_state.velocity"),
    ],
)
def test_length_mismatch(position, velocity, field):
    with pytest.raises(InvalidInputError) as err:
        joint_state_to_arrays(_msg(UR10, position, velocity), UR10)
    assert err.value.field == field


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite(bad):
    q = [0.0] * 6
    q[2] = bad
    with pytest.raises(InvalidInputError, match="elbow_joint") as err:
        joint_state_to_arrays(_msg(UR10, q), UR10)
    assert err.value.field == "joint_state.position"
    qd = [0.0] * 6
    qd[5] = bad
    with pytest.raises(InvalidInputError, match="wrist_3_joint") as err:
        joint_state_to_arrays(_msg(UR10, [0.0] * 6, qd), UR10)
    assert err.value.field == "joint_state.velocity"


def test_duplicate_name():
    with pytest.raises(InvalidInputError, match="twice"):
        joint_state_to_arrays(_msg(UR10 + ["elbow_joint"], range(7)), UR10)


def test_round_trip():
    q = np.array([0.1, -1.2, 1.3, -0.4, 0.5, 2.6])
    qd = np.array([0.0, 0.1, -0.2, 0.3, -0.4, 0.5])
    msg = arrays_to_joint_state(UR10, q, qd, stamp=1_500_000_001)
    assert msg.header.stamp.sec == 1 and msg.header.stamp.nanosec == 500_000_001
    assert list(msg.name) == UR10
    got_q, got_qd = joint_state_to_arrays(msg, UR10)
    np.testing.assert_array_equal(got_q, q)
    np.testing.assert_array_equal(got_qd, qd)
    assert len(arrays_to_joint_state(UR10, q).velocity) == 0


@pytest.mark.parametrize("q, qd", [(np.zeros(5), None), (np.zeros(6), np.zeros(7)), (np.full(6, np.nan), None)])
def test_reverse_validates(q, qd):
    with pytest.raises(InvalidInputError):
        arrays_to_joint_state(UR10, q, qd)


def test_stamp_conversion():
    assert stamp_to_time_msg(None).sec == 0
    with pytest.raises(InvalidInputError):
        stamp_to_time_msg(-1)
    with pytest.raises(InvalidInputError):
        stamp_to_time_msg(1.5)
