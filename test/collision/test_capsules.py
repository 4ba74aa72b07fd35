"""Arm collision capsules derived from the URDF."""

import numpy as np
import pytest

from manip_planner.collision.capsules import DEFAULT_RADIUS, ROBOT_LINK_RADII, LinkCapsule, derive_link_capsules
from manip_planner.exceptions import InvalidInputError, RobotModelError, UnknownFrameError
from manip_planner.kinematics.robot_model import RobotModel

UR10_LINKS = ["shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link"]

# A two-joint arm whose links carry primitive collision geometry.
PRIMITIVE_URDF = """<?xml version="1.0"?>
<robot name="toy">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="2" effort="10"/>
  </joint>
  <link name="l1">
    <collision>
      <origin xyz="0 0 0.2" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.4"/></geometry>
    </collision>
  </link>
  <joint name="j2" type="revolute">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.4" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" velocity="2" effort="10"/>
  </joint>
  <link name="l2">
    <collision>
      <origin xyz="0.15 0 0" rpy="0 1.5707963267948966 0"/><geometry><box size="0.04 0.06 0.3"/></geometry>
    </collision>
    <collision><origin xyz="0.3 0 0"/><geometry><sphere radius="0.05"/></geometry></collision>
    <collision><origin xyz="0.1 0 0"/><geometry><sphere radius="0.01"/></geometry></collision>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="l2"/><child link="tool"/><origin xyz="0.3 0 0"/>
  </joint>
  <link name="tool"/>
</robot>
"""


@pytest.fixture(scope="module")
def toy():
    return RobotModel.from_urdf_string(PRIMITIVE_URDF, tool_frame="tool")


@pytest.fixture
def no_fitted_tables(monkeypatch):
    """The derivation rules 1-3 alone (without the fitted tables of rule 0)."""
    import manip_planner.collision.capsules as cm

    monkeypatch.setattr(cm, "ROBOT_LINK_CAPSULES", {})


def test_ur10_uses_its_fitted_capsules(ur10):
    from manip_planner.collision.capsules import ROBOT_LINK_CAPSULES

    table = ROBOT_LINK_CAPSULES["ur10"]
    caps = derive_link_capsules(ur10)
    assert list(dict.fromkeys(c.link for c in caps)) == UR10_LINKS
    for link in UR10_LINKS:
        mine = [(c.p0.tolist(), c.p1.tolist(), c.radius) for c in caps if c.link == link]
        assert mine == [(list(p0), list(p1), r) for p0, p1, r in table[link][1]]
    fixed = derive_link_capsules(ur10, include_fixed=True)
    assert list(dict.fromkeys(c.link for c in fixed)) == ["base_link"] + UR10_LINKS


def test_fitted_table_needs_the_same_collision_geometry(ur10):
    """A URDF whose link geometry differs from the fitted one falls back to the segment rule."""
    xml = ur10.urdf_xml.replace("collision/upperarm.stl", "collision/other_upperarm.stl")
    other = RobotModel.from_urdf_string(xml, base_frame="base_link")
    caps = derive_link_capsules(other)
    upper = [c for c in caps if c.link == "upper_arm_link"]
    assert len(upper) == 1
    np.testing.assert_allclose(upper[0].p1, [0.0, -0.1719, 0.612])
    assert upper[0].radius == ROBOT_LINK_RADII["ur10"]["upper_arm_link"]
    fore = [c for c in caps if c.link == "forearm_link"]
    assert all(c.radius != ROBOT_LINK_RADII["ur10"]["forearm_link"] for c in fore)  # still fitted


def test_ur10_capsules_follow_the_chain(ur10, no_fitted_tables):
    caps = derive_link_capsules(ur10)
    assert [c.link for c in caps] == UR10_LINKS
    model = ur10.pin_model
    for c in caps:
        assert c.frame_id == ur10.frame_id(c.link)
        np.testing.assert_array_equal(c.p0, np.zeros(3))
        assert c.radius == ROBOT_LINK_RADII["ur10"][c.link]
    by_link = {c.link: c for c in caps}
    # Segment to the next joint's origin, in the link frame (the UR10's link offsets, m).
    np.testing.assert_allclose(by_link["upper_arm_link"].p1, [0.0, -0.1719, 0.612])
    np.testing.assert_allclose(by_link["forearm_link"].p1, [0.0, 0.0, 0.5723])
    # The last link reaches the tool frame origin.
    tool = model.frames[ur10.tool_frame_id].placement.translation
    np.testing.assert_allclose(by_link["wrist_3_link"].p1, tool)
    assert 0.07 <= by_link["upper_arm_link"].radius <= 0.08
    assert by_link["forearm_link"].radius == pytest.approx(0.06)
    # The UR10 URDF's 1 cm ee_link box lies inside the wrist_3 capsule and is dropped.
    assert "ee_link" not in by_link


def test_primitive_geometry_gives_bounding_capsules(toy):
    caps = derive_link_capsules(toy)
    assert [c.link for c in caps] == ["l1", "l2", "l2"]
    cyl, box, sphere = caps
    # Cylinder (axis z, origin z = 0.2, length 0.4): segment z in [0, 0.4], radius 0.05.
    np.testing.assert_allclose(np.sort([cyl.p0[2], cyl.p1[2]]), [0.0, 0.4], atol=1e-12)
    assert cyl.radius == pytest.approx(0.05)
    # Box 0.04 x 0.06 x 0.3, its long z edge turned onto the link's x axis at x = 0.15.
    np.testing.assert_allclose(np.sort([box.p0[0], box.p1[0]]), [0.0, 0.3], atol=1e-12)
    np.testing.assert_allclose(box.p0[1:], 0.0, atol=1e-12)
    assert box.radius == pytest.approx(0.5 * np.hypot(0.04, 0.06))
    # Spheres are capsules with p0 == p1; the small one inside the box's capsule is dropped.
    assert sphere.is_sphere and sphere.length == 0.0 and sphere.radius == pytest.approx(0.05)
    np.testing.assert_allclose(sphere.p0, [0.3, 0.0, 0.0])


def test_bounding_capsule_contains_the_box_corners(toy):
    box = derive_link_capsules(toy)[1]
    corners = np.array([[x, y, z] for x in (-0.02, 0.02) for y in (-0.03, 0.03) for z in (-0.15, 0.15)])
    # The box frame: rpy (0, pi/2, 0) turns its z axis onto the link x axis, centred at x = 0.15.
    R = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    pts = corners @ R.T + [0.15, 0.0, 0.0]
    a, b = box.p0, box.p1
    t = np.clip((pts - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
    dist = np.linalg.norm(pts - (a + t[:, None] * (b - a)), axis=1)
    assert np.all(dist <= box.radius + 1e-12)


def test_radius_argument(ur10):
    caps = derive_link_capsules(ur10, radius=0.1)
    assert all(c.radius == 0.1 for c in caps)
    caps = derive_link_capsules(ur10, radius={"forearm_link": 0.2})
    from manip_planner.collision.capsules import ROBOT_LINK_CAPSULES

    assert all(c.radius == 0.2 for c in caps if c.link == "forearm_link")
    upper = [c.radius for c in caps if c.link == "upper_arm_link"]
    assert upper == [r for _, _, r in ROBOT_LINK_CAPSULES["ur10"]["upper_arm_link"][1]]
    with pytest.raises(InvalidInputError):
        derive_link_capsules(ur10, radius=-0.1)
    with pytest.raises(UnknownFrameError):
        derive_link_capsules(ur10, radius={"no_link": 0.1})


def test_robot_without_table_uses_default_radius(ur10):
    bare = RobotModel(ur10.pin_model, "base_link", "tool0")  # no URDF text
    caps = derive_link_capsules(bare)
    assert [c.link for c in caps] == UR10_LINKS
    assert all(c.radius == DEFAULT_RADIUS for c in caps)


def test_overrides(ur10, no_fitted_tables):
    caps = derive_link_capsules(
        ur10,
        overrides={
            "wrist_3_link": {"disabled": True},
            "forearm_link": {"radius": 0.07},
            "upper_arm_link": {"p0": [0.0, 0.0, 0.05], "p1": [0.0, -0.17, 0.6], "radius": 0.08},
            "ee_link": {"p0": [0, 0, 0], "p1": [0, 0, 0], "radius": 0.2},  # a new shape
        },
    )
    by_link = {c.link: c for c in caps}
    assert "wrist_3_link" not in by_link
    assert by_link["forearm_link"].radius == 0.07
    np.testing.assert_allclose(by_link["forearm_link"].p1, [0.0, 0.0, 0.5723])
    np.testing.assert_allclose(by_link["upper_arm_link"].p0, [0.0, 0.0, 0.05])
    assert by_link["ee_link"].is_sphere and by_link["ee_link"].radius == 0.2


@pytest.mark.parametrize(
    "overrides, error",
    [
        ({"no_such_link": {"radius": 0.1}}, UnknownFrameError),
        ({"base_link": {"radius": 0.1}}, UnknownFrameError),  # not moved by a joint
        ({"forearm_link": {"radius": 0.0}}, InvalidInputError),
        ({"forearm_link": {"colour": "red"}}, InvalidInputError),
        ({"forearm_link": {"p1": [0, 0]}}, InvalidInputError),
        ({"tool0": {"radius": 0.1}}, InvalidInputError),  # no derived shape to resize
        ({"forearm_link": 0.1}, InvalidInputError),
    ],
)
def test_invalid_overrides_raise(ur10, overrides, error):
    with pytest.raises(error):
        derive_link_capsules(ur10, overrides=overrides)


def test_link_capsule_validation():
    with pytest.raises(InvalidInputError):
        LinkCapsule("l", 3, [0, 0, 0], [0, 0, np.nan], 0.1)
    with pytest.raises(InvalidInputError):
        LinkCapsule("l", 3, [0, 0, 0], [0, 0, 1], -0.1)
    with pytest.raises(InvalidInputError):
        LinkCapsule("", 3, [0, 0, 0], [0, 0, 1], 0.1)
    with pytest.raises(InvalidInputError):
        LinkCapsule("l", -1, [0, 0, 0], [0, 0, 1], 0.1)
    c = LinkCapsule("l", 3, [0, 0, 0], [0, 0, 1], 0.1)
    assert c.length == 1.0 and not c.is_sphere and c == LinkCapsule("l", 3, (0, 0, 0), (0, 0, 1), 0.1)


def test_malformed_urdf_text_raises(ur10):
    broken = RobotModel(ur10.pin_model, "base_link", "tool0", urdf_xml="<robot name='x'><link")
    with pytest.raises(RobotModelError):
        derive_link_capsules(broken)
