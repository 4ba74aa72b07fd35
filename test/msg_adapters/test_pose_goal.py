"""PoseStamped / PointStamped -> goal in its frame -> base frame; the tf2 edge with a stand-in buffer."""

import math

import numpy as np
import pinocchio as pin
import pytest
from geometry_msgs.msg import PointStamped, PoseStamped, TransformStamped

from manip_planner.exceptions import InvalidInputError, UnknownGoalFrameError
from manip_planner.kinematics.frames import GoalFrames
from manip_planner.msg_adapters.pose_goal import (
    goal_to_pose_stamped,
    make_tf2_buffer,
    point_stamped_to_pose_goal,
    pose_stamped_to_goal,
    tf2_frame_lookup,
)

Q = np.array([0.3, -1.1, 0.9, -1.4, 0.6, 0.2])


def _pose(frame, p, xyzw):
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in p)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in xyzw)
    return msg


def test_pose_with_orientation():
    s = math.sqrt(0.5)
    goal = pose_stamped_to_goal(_pose("tool0", [0.1, 0.2, 0.3], [0, 0, 2 * s, 2 * s]))  # norm 2: normalized
    assert goal.frame_id == "tool0"
    np.testing.assert_array_equal(goal.position, [0.1, 0.2, 0.3])
    np.testing.assert_allclose(goal.rotation, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)


def test_orientation_ignored_and_unchecked_when_not_used():
    goal = pose_stamped_to_goal(_pose("", [0.1, 0.2, 0.3], [0, 0, 0, 0]), use_orientation=False)
    assert goal.rotation is None


@pytest.mark.parametrize(
    "xyzw, reason",
    [([0, 0, 0, 0], "zero-norm"), ([math.nan, 0, 0, 1], "NaN"), ([0, math.inf, 0, 1], "NaN or inf")],
)
def test_bad_orientation_refused(xyzw, reason):
    with pytest.raises(InvalidInputError, match=reason) as err:
        pose_stamped_to_goal(_pose("base_link", [0.5, 0, 0.5], xyzw))
    assert err.value.field == "goal.pose.orientation"


def test_nan_position_refused():
    with pytest.raises(InvalidInputError) as err:
        pose_stamped_to_goal(_pose("base_link", [0.5, math.nan, 0.5], [0, 0, 0, 1]), field="action.goal")
    assert err.value.field == "action.goal.pose.position"


def test_point_stamped_in_any_frame():
    msg = PointStamped()
    msg.header.frame_id = "wrist_3_link"
    msg.point.x = 0.2
    goal = point_stamped_to_pose_goal(msg)
    assert goal.frame_id == "wrist_3_link" and goal.rotation is None
    msg.point.y = math.inf
    with pytest.raises(InvalidInputError) as err:
        point_stamped_to_pose_goal(msg)
    assert err.value.field == "goal.point"


def test_goal_in_link_frame_to_base(ur10):
    frames = GoalFrames(ur10)
    data = ur10.create_data()
    bMtool = ur10.tool_placement(data, Q)
    # "5 cm back along the tool's z axis, turned 90 deg about it"
    goal = pose_stamped_to_goal(_pose("tool0", [0, 0, -0.05], [0, 0, math.sqrt(0.5), math.sqrt(0.5)]))
    p, R = goal.in_base(frames, q=Q)
    np.testing.assert_allclose(p, bMtool.translation - 0.05 * bMtool.rotation[:, 2], atol=1e-12)
    np.testing.assert_allclose(R, bMtool.rotation @ pin.exp3(np.array([0, 0, math.pi / 2])), atol=1e-12)


def test_unknown_frame_is_typed(ur10):
    with pytest.raises(UnknownGoalFrameError) as err:
        pose_stamped_to_goal(_pose("map", [0, 0, 0], [0, 0, 0, 1])).in_base(GoalFrames(ur10))
    assert err.value.code == "unknown_frame" and "base_link" in err.value.known_frames


def test_pose_stamped_round_trip():
    rng = np.random.default_rng(1)
    R = pin.exp3(rng.normal(size=3))
    msg = goal_to_pose_stamped([0.4, -0.1, 0.6], R, "base_link")
    assert msg.header.frame_id == "base_link"
    goal = pose_stamped_to_goal(msg)
    np.testing.assert_allclose(goal.rotation, R, atol=1e-12)
    np.testing.assert_allclose(goal.position, [0.4, -0.1, 0.6])
    assert goal_to_pose_stamped([0, 0, 0]).pose.orientation.w == 1.0


class _LookupException(Exception):
    """Stands in for tf2_ros.LookupException (matched by class name)."""


_LookupException.__name__ = "LookupException"


class _FakeBuffer:
    """tf2's lookup_transform(target, source, time, timeout) over a dict of base->frame transforms."""

    def __init__(self, transforms):
        self.transforms = transforms
        self.calls = []

    def lookup_transform(self, target, source, time, timeout):
        self.calls.append((target, source))
        if source == "far_away":
            raise RuntimeError("extrapolation into the future")
        if source not in self.transforms:
            raise _LookupException(f'"{source}" passed to lookupTransform argument source_frame does not exist')
        msg = TransformStamped()
        t, xyzw = self.transforms[source]
        msg.transform.translation.x, msg.transform.translation.y, msg.transform.translation.z = t
        r = msg.transform.rotation
        r.x, r.y, r.z, r.w = xyzw
        return msg


def test_tf2_lookup_places_other_frames(ur10):
    s = math.sqrt(0.5)
    buffer = _FakeBuffer({"camera": ((0.0, 0.0, 1.0), (0.0, 0.0, s, s))})
    frames = GoalFrames(ur10, lookup=tf2_frame_lookup(buffer, "base_link"))
    p, R = frames.to_base("camera", [1.0, 0.0, 0.0], np.eye(3))
    np.testing.assert_allclose(p, [0.0, 1.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(R, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    assert buffer.calls == [("base_link", "camera")]
    frames.to_base("tool0", [0, 0, 0], q=Q)  # URDF links never go through tf2
    assert len(buffer.calls) == 1
    with pytest.raises(UnknownGoalFrameError, match="tf2"):
        frames.to_base("lidar", [0, 0, 0])
    with pytest.raises(InvalidInputError, match="extrapolation"):
        frames.to_base("far_away", [0, 0, 0])


def test_tf2_is_optional():
    try:
        import tf2_ros  # noqa: F401
    except ImportError:
        assert make_tf2_buffer(node=None) is None
    else:
        pytest.skip("tf2_ros is installed here")
