"""Obstacles: construction, validation, the CLI and dict spellings, python-fcl objects."""

import fcl
import numpy as np
import pytest

from manip_planner.collision.obstacles import (
    Box,
    Cylinder,
    Sphere,
    obstacle_from_dict,
    obstacle_to_dict,
    parse_obstacle_spec,
)
from manip_planner.exceptions import InvalidInputError, ObstacleSpecError


def test_box_fields_are_read_only_arrays():
    box = Box(center=(0.75, -0.15, 0.85), size=[0.6, 1.0, 0.05], name="table_top")
    assert box.center.shape == (3,) and box.size.dtype == float
    np.testing.assert_array_equal(box.size, [0.6, 1.0, 0.05])
    with pytest.raises(ValueError):
        box.center[0] = 1.0
    with pytest.raises(AttributeError):
        box.name = "other"  # frozen
    assert Box((0, 0, 0), (1, 1, 1)).name == "box"


def test_equality_and_hash():
    a = Sphere((0.1, 0.2, 0.3), 0.2, name="s")
    b = Sphere(np.array([0.1, 0.2, 0.3]), 0.2, name="s")
    assert a == b and hash(a) == hash(b) and len({a, b}) == 1
    assert a != Sphere((0.1, 0.2, 0.3), 0.21, name="s")
    assert Box((0, 0, 0), (1, 1, 1)) != Cylinder((0, 0, 0), 1, 1)


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: Box((0, 0), (1, 1, 1)), "box.center"),
        (lambda: Box((0, 0, np.nan), (1, 1, 1)), "box.center"),
        (lambda: Box((0, 0, 0), (1, 0, 1)), "box.size"),
        (lambda: Box((0, 0, 0), (1, -1, 1)), "box.size"),
        (lambda: Box((0, 0, 0), (1, 1, np.inf)), "box.size"),
        (lambda: Box((0, 0, 0), ("a", 1, 1)), "box.size"),
        (lambda: Box((0, 0, 0), (1, 1, 1), name=""), "box.name"),
        (lambda: Sphere((0, 0, 0), 0.0), "sphere.radius"),
        (lambda: Sphere((0, 0, 0), np.nan), "sphere.radius"),
        (lambda: Sphere((0, 0, 0), True), "sphere.radius"),
        (lambda: Sphere((0, 0, 0, 0), 1.0), "sphere.center"),
        (lambda: Cylinder((0, 0, 0), 1.0, -2.0), "cylinder.length"),
        (lambda: Cylinder((0, 0, 0), "r", 2.0), "cylinder.radius"),
    ],
)
def test_invalid_obstacles_raise_naming_the_field(make, field):
    with pytest.raises(ObstacleSpecError) as info:
        make()
    assert info.value.field == field
    assert isinstance(info.value, InvalidInputError) and info.value.code == "invalid_obstacle"


def test_parse_cli_specs():
    box = parse_obstacle_spec("box:0.75,-0.15,0.85,0.6,1.0,0.05", name="table")
    assert box == Box((0.75, -0.15, 0.85), (0.6, 1.0, 0.05), name="table")
    assert parse_obstacle_spec(" Sphere: 1, 2, 3, 0.5 ") == Sphere((1, 2, 3), 0.5, name="sphere")
    cyl = parse_obstacle_spec("cylinder:0.5,0,0.3,0.1,0.6")
    assert cyl == Cylinder((0.5, 0, 0.3), 0.1, 0.6, name="cylinder")


@pytest.mark.parametrize(
    "spec",
    [
        "",
        "box",
        "box:1,2,3",
        "box:1,2,3,4,5,6,7",
        "cone:1,2,3,4",
        "sphere:1,2,x,4",
        "sphere:0,0,0,-1",
        "cylinder:0,0,0,1",
        None,
        3,
    ],
)
def test_parse_rejects_bad_specs(spec):
    with pytest.raises(ObstacleSpecError):
        parse_obstacle_spec(spec)


@pytest.mark.parametrize(
    "obstacle",
    [
        Box((0.75, -0.15, 0.85), (0.6, 1.0, 0.05), name="table_top"),
        Sphere((0.3, 0.4, 0.5), 0.2, name="ball"),
        Cylinder((0.5, 0.0, 0.3), 0.1, 0.6, name="post"),
    ],
)
def test_dict_round_trip(obstacle):
    d = obstacle_to_dict(obstacle)
    assert d["type"] == obstacle.kind and d["name"] == obstacle.name
    assert all(isinstance(v, (str, float, list)) for v in d.values())
    assert obstacle_from_dict(d) == obstacle


def test_from_dict_defaults_and_errors():
    assert obstacle_from_dict({"type": "sphere", "center": [0, 0, 1], "radius": 0.1}).name == "sphere"
    with pytest.raises(ObstacleSpecError) as info:
        obstacle_from_dict({"type": "box", "center": [0, 0, 0]})
    assert info.value.field == "box.size"
    with pytest.raises(ObstacleSpecError):
        obstacle_from_dict({"type": "box", "center": [0, 0, 0], "size": [1, 1, 1], "radius": 2})
    with pytest.raises(ObstacleSpecError):
        obstacle_from_dict({"type": "torus", "center": [0, 0, 0]})
    with pytest.raises(ObstacleSpecError):
        obstacle_from_dict({"center": [0, 0, 0]})
    with pytest.raises(ObstacleSpecError):
        obstacle_from_dict(["box"])
    with pytest.raises(ObstacleSpecError):
        obstacle_to_dict("box")


def _distance_to_point_sphere(obj, point):
    probe = fcl.CollisionObject(fcl.Sphere(1e-3), fcl.Transform(np.eye(3), np.asarray(point, float)))
    return fcl.distance(obj, probe, fcl.DistanceRequest(), fcl.DistanceResult()) + 1e-3


def test_fcl_objects_have_the_right_pose_and_size():
    box = Box((1.0, 2.0, 3.0), (0.2, 0.4, 0.6))
    assert _distance_to_point_sphere(box.fcl_object(), (1.0, 2.0, 3.0 + 0.3 + 0.5)) == pytest.approx(0.5, abs=1e-9)
    assert _distance_to_point_sphere(box.fcl_object(), (1.0 + 0.1 + 0.5, 2.0, 3.0)) == pytest.approx(0.5, abs=1e-9)
    sphere = Sphere((0.0, -1.0, 0.5), 0.25)
    assert _distance_to_point_sphere(sphere.fcl_object(), (0.0, 0.0, 0.5)) == pytest.approx(0.75, abs=1e-9)
    cyl = Cylinder((0.0, 0.0, 1.0), 0.1, 0.4)  # axis along z, from z = 0.8 to 1.2
    assert _distance_to_point_sphere(cyl.fcl_object(), (0.0, 0.0, 1.5)) == pytest.approx(0.3, abs=1e-9)
    assert _distance_to_point_sphere(cyl.fcl_object(), (0.6, 0.0, 1.1)) == pytest.approx(0.5, abs=1e-9)
    # Pure: every call builds a new object.
    assert box.fcl_object() is not box.fcl_object()


# ---------------------------------------------------------------------------- physical ranges
@pytest.mark.parametrize(
    "spec, field",
    [
        ({"type": "box", "center": [0, 0, 0], "size": [1e300, 1e300, 1e300]}, "box.size"),
        ({"type": "box", "center": [0, 0, 0], "size": [0.1, 0.1, 1e-6]}, "box.size"),
        ({"type": "box", "center": [0, 1e160, 0], "size": [0.1, 0.1, 0.1]}, "box.center"),
        ({"type": "sphere", "center": [0, 0, 0], "radius": 1e300}, "sphere.radius"),
        ({"type": "sphere", "center": [0, 0, -101.0], "radius": 0.1}, "sphere.center"),
        ({"type": "sphere", "center": [0, 0, 0], "radius": 1e-5}, "sphere.radius"),
        ({"type": "cylinder", "center": [0, 0, 0], "radius": 0.1, "length": 1e200}, "cylinder.length"),
        ({"type": "cylinder", "center": [0, 0, 0], "radius": 500.0, "length": 1.0}, "cylinder.radius"),
        ({"type": "cylinder", "center": [1e9, 0, 0], "radius": 0.1, "length": 1.0}, "cylinder.center"),
    ],
)
def test_out_of_physical_range_is_refused_naming_field_and_value(spec, field):
    with pytest.raises(ObstacleSpecError) as err:
        obstacle_from_dict(spec)
    assert err.value.field == field and err.value.code == "invalid_obstacle"
    assert field in str(err.value) and len(str(err.value)) < 300  # value shown, abbreviated


def test_range_limits_are_inclusive():
    from manip_planner.collision.obstacles import MAX_COORDINATE, MAX_EXTENT, MIN_EXTENT

    Box(center=(MAX_COORDINATE, -MAX_COORDINATE, 0.0), size=(MIN_EXTENT, MAX_EXTENT, 1.0))
    Sphere(center=(0.0, 0.0, MAX_COORDINATE), radius=MAX_EXTENT)
    Cylinder(center=(0.0, 0.0, 0.0), radius=MIN_EXTENT, length=MAX_EXTENT)
    with pytest.raises(ObstacleSpecError):
        parse_obstacle_spec("sphere:0,0,0,100.0001")
