"""PointStamped -> goal position, with the base-frame check."""

import math

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped

from manip_planner.exceptions import InvalidInputError
from manip_planner.msg_adapters.goal import goal_to_point_stamped, point_stamped_to_goal


def _goal(x, y, z, frame):
    msg = PointStamped()
    msg.header.frame_id = frame
    msg.point.x, msg.point.y, msg.point.z = x, y, z
    return msg


@pytest.mark.parametrize("frame", ["base_link", ""])
def test_base_frame_or_empty_accepted(frame):
    p = point_stamped_to_goal(_goal(0.5, -0.2, 0.7, frame), "base_link")
    np.testing.assert_array_equal(p, [0.5, -0.2, 0.7])
    assert p.shape == (3,)


def test_other_frame_rejected_and_named():
    with pytest.raises(InvalidInputError) as err:
        point_stamped_to_goal(_goal(0.5, 0.0, 0.5, "world"), "base_link")
    assert err.value.field == "goal.header.frame_id"
    assert err.value.value == "world"
    assert "'world'" in str(err.value) and "'base_link'" in str(err.value)


@pytest.mark.parametrize("coords", [(math.nan, 0, 0), (0, math.inf, 0), (0, 0, -math.inf)])
def test_non_finite_rejected(coords):
    with pytest.raises(InvalidInputError) as err:
        point_stamped_to_goal(_goal(*coords, "base_link"), "base_link")
    assert err.value.field == "goal.point"


def test_round_trip():
    msg = goal_to_point_stamped([0.1, 0.2, 0.3], "base_link", stamp=7)
    assert msg.header.frame_id == "base_link" and msg.header.stamp.nanosec == 7
    np.testing.assert_array_equal(point_stamped_to_goal(msg, "base_link"), [0.1, 0.2, 0.3])
    with pytest.raises(InvalidInputError):
        goal_to_point_stamped([0.1, 0.2], "base_link")


def test_coordinates_beyond_a_physical_range_are_rejected():
    with pytest.raises(InvalidInputError) as err:
        point_stamped_to_goal(_goal(1e300, 0.0, 0.5, "base_link"), "base_link")
    assert err.value.field == "goal.point" and "1e+300" in str(err.value) and len(str(err.value)) < 200
    point_stamped_to_goal(_goal(999.0, 0.0, 0.5, "base_link"), "base_link")  # unreachable, but a goal
