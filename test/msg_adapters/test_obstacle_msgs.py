"""ObstacleArray -> core obstacles in the base frame: shapes, frames, orientations, atomic updates."""

import math

import numpy as np
import pytest
from shape_msgs.msg import SolidPrimitive

from manip_planner.collision.obstacles import Box, Cylinder, Sphere
from manip_planner.exceptions import InvalidInputError, ObstacleSpecError, UnknownGoalFrameError
from manip_planner.kinematics.frames import GoalFrames
from manip_planner.msg_adapters.obstacle_msgs import obstacle_array_to_update, obstacles_to_array
from manip_planner_msgs.msg import Obstacle, ObstacleArray

Q = np.array([0.3, -1.1, 0.9, -1.4, 0.6, 0.2])
S = math.sqrt(0.5)


def _entry(name, kind, dims, center=(0.0, 0.0, 0.0), xyzw=(0.0, 0.0, 0.0, 1.0), op=Obstacle.ADD):
    msg = Obstacle()
    msg.name = name
    msg.operation = op
    msg.shape.type = kind
    msg.shape.dimensions = [float(v) for v in dims]
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in center)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in xyzw)
    return msg


def _array(entries, frame="base_link", clear=False):
    msg = ObstacleArray()
    msg.header.frame_id = frame
    msg.clear = clear
    msg.obstacles = list(entries)
    return msg


@pytest.fixture
def frames(ur10):
    return GoalFrames(ur10)


def test_three_shapes_in_the_base_frame(frames):
    msg = _array(
        [
            _entry("table", SolidPrimitive.BOX, [0.6, 1.0, 0.05], [0.8, 0.0, 0.4]),
            _entry("ball", SolidPrimitive.SPHERE, [0.1], [0.5, 0.5, 0.5], xyzw=(0.3, 0.1, 0.2, 0.9)),
            _entry("post", SolidPrimitive.CYLINDER, [1.2, 0.05], [-0.5, 0.3, 0.6]),
        ]
    )
    update = obstacle_array_to_update(msg, frames)
    obstacles = update.apply({})
    assert obstacles["table"] == Box(center=[0.8, 0.0, 0.4], size=[0.6, 1.0, 0.05], name="table")
    assert obstacles["ball"] == Sphere(center=[0.5, 0.5, 0.5], radius=0.1, name="ball")
    assert obstacles["post"] == Cylinder(center=[-0.5, 0.3, 0.6], radius=0.05, length=1.2, name="post")


def test_box_turned_by_90_degrees_permutes_its_edges(frames):
    # turned 90 deg about z: its local x edge lies along base y
    update = obstacle_array_to_update(
        _array([_entry("b", SolidPrimitive.BOX, [0.6, 1.0, 0.05], [1, 0, 0], xyzw=(0, 0, S, S))]), frames
    )
    np.testing.assert_allclose(update.ops[0].obstacle.size, [1.0, 0.6, 0.05])
    # 90 deg about x: local y edge along base z
    update = obstacle_array_to_update(
        _array([_entry("b", SolidPrimitive.BOX, [0.6, 1.0, 0.05], [1, 0, 0], xyzw=(S, 0, 0, S))]), frames
    )
    np.testing.assert_allclose(update.ops[0].obstacle.size, [0.6, 0.05, 1.0])


def test_frame_of_a_fixed_link(frames):
    # `base` is base_link turned by 180 deg about z: a box 1 m along base's +x is at base_link's -x
    update = obstacle_array_to_update(
        _array([_entry("b", SolidPrimitive.BOX, [0.2, 0.4, 0.1], [1, 0, 0])], "base"), frames
    )
    box = update.ops[0].obstacle
    np.testing.assert_allclose(box.center, [-1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(box.size, [0.2, 0.4, 0.1])


def test_frame_of_a_moving_link_is_placed_at_the_configuration(ur10, frames):
    bMtool = ur10.tool_placement(ur10.create_data(), Q)
    msg = _array([_entry("s", SolidPrimitive.SPHERE, [0.05], [0, 0, 0.2])], "tool0")
    sphere = obstacle_array_to_update(msg, frames, q=Q).ops[0].obstacle
    np.testing.assert_allclose(sphere.center, bMtool.translation + 0.2 * bMtool.rotation[:, 2], atol=1e-12)
    with pytest.raises(InvalidInputError, match="current configuration"):
        obstacle_array_to_update(msg, frames)


def test_world_frame(ur10):
    frames = GoalFrames(ur10, world_frame="map", world_translation=[2.0, 0.0, 0.0], world_quaternion=[0, 0, S, S])
    msg = _array([_entry("b", SolidPrimitive.BOX, [0.6, 1.0, 0.05], [2.0, 1.0, 0.3])], "map")
    box = obstacle_array_to_update(msg, frames).ops[0].obstacle
    # the base's x axis is map's y axis: the map-aligned box is turned by -90 deg in the base frame
    np.testing.assert_allclose(box.center, [1.0, 0.0, 0.3], atol=1e-12)
    np.testing.assert_allclose(box.size, [1.0, 0.6, 0.05])


@pytest.mark.parametrize(
    "entry, field, match",
    [
        (_entry("b", SolidPrimitive.BOX, [0.6, 1.0, 0.05], xyzw=(0, 0, 0.2588, 0.9659)), "pose.orientation", "90"),
        (_entry("c", SolidPrimitive.CYLINDER, [1.0, 0.1], xyzw=(S, 0, 0, S)), "pose.orientation", "upright"),
        (_entry("k", SolidPrimitive.CONE, [1.0, 0.1]), "shape.type", "CONE"),
        (_entry("p", SolidPrimitive.PRISM, [1.0]), "shape.type", "PRISM"),
        (_entry("u", 17, [1.0]), "shape.type", "unsupported"),
        (_entry("b", SolidPrimitive.BOX, [0.6, 1.0]), "shape.dimensions", "3 dimensions"),
        (_entry("b", SolidPrimitive.BOX, [0.6, 0.0, 1.0]), "box.size", "> 0"),
        (_entry("s", SolidPrimitive.SPHERE, [-0.1]), "sphere.radius", "> 0"),
        (_entry("", SolidPrimitive.SPHERE, [0.1]), "name", "non-empty"),
        (_entry("s", SolidPrimitive.SPHERE, [0.1], op=7), "operation", "ADD"),
    ],
)
def test_bad_entries_are_refused_with_the_reason(frames, entry, field, match):
    ok = _entry("fine", SolidPrimitive.SPHERE, [0.1])
    with pytest.raises(ObstacleSpecError, match=match) as err:
        obstacle_array_to_update(_array([ok, entry]), frames)
    assert err.value.code == "invalid_obstacle"
    # the index of the bad entry, except where the core's own shape check names the field
    assert err.value.field.endswith(field)
    if not field.startswith(("box", "sphere")):
        assert err.value.field == f"obstacles[1].{field}"


def test_orientation_within_tolerance_is_snapped(frames):
    a = 2e-4  # rad about z
    entry = _entry("b", SolidPrimitive.BOX, [0.6, 1.0, 0.05], xyzw=(0, 0, math.sin(a / 2), math.cos(a / 2)))
    box = obstacle_array_to_update(_array([entry]), frames).ops[0].obstacle
    np.testing.assert_allclose(box.size, [0.6, 1.0, 0.05])


def test_bad_quaternion_and_unknown_frame(frames):
    with pytest.raises(InvalidInputError, match="zero-norm") as err:
        obstacle_array_to_update(_array([_entry("b", SolidPrimitive.SPHERE, [0.1], xyzw=(0, 0, 0, 0))]), frames)
    assert err.value.field == "obstacles[0].pose.orientation"
    with pytest.raises(UnknownGoalFrameError) as err:
        obstacle_array_to_update(_array([_entry("b", SolidPrimitive.SPHERE, [0.1])], "camera"), frames)
    assert err.value.field == "obstacles.header.frame_id"


def test_update_semantics_add_replace_remove_clear(frames):
    current = {"old": Sphere(center=[0, 0, 2], radius=0.1, name="old"), "keep": Sphere([0, 1, 2], 0.1, "keep")}
    msg = _array(
        [
            _entry("new", SolidPrimitive.SPHERE, [0.2], [1, 0, 0]),
            _entry("old", 0, [], op=Obstacle.REMOVE),
            _entry("new", SolidPrimitive.SPHERE, [0.3], [1, 0, 0]),  # replaces the first "new"
            _entry("never_added", 0, [], op=Obstacle.REMOVE),  # no-op
        ]
    )
    result = obstacle_array_to_update(msg, frames).apply(current)
    assert set(result) == {"keep", "new"} and result["new"].radius == 0.3
    assert set(current) == {"old", "keep"}  # not modified
    cleared = obstacle_array_to_update(_array([_entry("x", SolidPrimitive.SPHERE, [0.1])], clear=True), frames)
    assert set(cleared.apply(current)) == {"x"}


def test_round_trip_of_core_obstacles(frames):
    obstacles = [
        Box(center=[0.8, 0.0, 0.4], size=[0.6, 1.0, 0.05], name="table"),
        Sphere(center=[0.5, 0.5, 0.5], radius=0.1, name="ball"),
        Cylinder(center=[-0.5, 0.3, 0.6], radius=0.05, length=1.2, name="post"),
    ]
    back = obstacle_array_to_update(obstacles_to_array(obstacles, "base_link"), frames).apply({})
    assert [back[o.name] for o in obstacles] == obstacles
