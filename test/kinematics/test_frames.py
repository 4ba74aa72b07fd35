"""Goal frames: base, URDF links (fixed and moving), the configured world frame, a lookup."""

import math

import numpy as np
import pinocchio as pin
import pytest

from manip_planner.exceptions import InvalidInputError, UnknownFrameError, UnknownGoalFrameError
from manip_planner.kinematics.frames import GoalFrames, quaternion_from_rotation, rotation_from_quaternion

Q = np.array([0.3, -1.1, 0.9, -1.4, 0.6, 0.2])


def _rz(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_base_frame_and_empty_name_are_identity(ur10):
    frames = GoalFrames(ur10)
    for name in ("", "base_link"):
        p, R = frames.to_base(name, [0.5, -0.2, 0.3], np.eye(3))
        np.testing.assert_allclose(p, [0.5, -0.2, 0.3])
        np.testing.assert_allclose(R, np.eye(3))
    p, R = frames.to_base("base_link", [1, 2, 3])
    assert R is None


def test_fixed_link_needs_no_configuration(ur10):
    # example-robot-data's UR10: `base` is `base_link` turned by 180 deg about z.
    frames = GoalFrames(ur10)
    assert not frames.needs_configuration("base")
    p, R = frames.to_base("base", [0.1, 0.2, 0.3], np.eye(3))
    np.testing.assert_allclose(p, [-0.1, -0.2, 0.3], atol=1e-12)
    np.testing.assert_allclose(R, _rz(math.pi), atol=1e-12)


def test_tool_frame_goal_is_defined_at_the_given_configuration(ur10):
    frames = GoalFrames(ur10)
    assert frames.needs_configuration("tool0")
    data = ur10.create_data()
    bMtool = ur10.tool_placement(data, Q)
    # 10 cm along the tool's current z axis, orientation unchanged
    p, R = frames.to_base("tool0", [0.0, 0.0, 0.1], np.eye(3), q=Q)
    np.testing.assert_allclose(p, bMtool.translation + 0.1 * bMtool.rotation[:, 2], atol=1e-12)
    np.testing.assert_allclose(R, bMtool.rotation, atol=1e-12)
    # another configuration places the same goal elsewhere
    p2, _ = frames.to_base("tool0", [0.0, 0.0, 0.1], q=Q + 0.2)
    assert np.linalg.norm(p2 - p) > 0.05


def test_moving_link_placement_matches_pinocchio_world_placements(ur10):
    """bMf from the URDF model's world placements oMbase^-1 oMf, at random configurations."""
    frames = GoalFrames(ur10)
    model = ur10.pin_model
    data = model.createData()
    rng = np.random.default_rng(3)
    for link in ("shoulder_link", "forearm_link", "wrist_2_link", "ee_link", "tool0"):
        q = ur10.random_configuration(rng)
        pin.framesForwardKinematics(model, data, q)
        oMb = data.oMf[model.getFrameId("base_link")]
        oMf = data.oMf[model.getFrameId(link)]
        p_f = rng.normal(size=3)
        R_f = pin.exp3(rng.normal(size=3))
        p, R = frames.to_base(link, p_f, R_f, q=q)
        p_world = oMf.rotation @ p_f + oMf.translation
        np.testing.assert_allclose(p, oMb.rotation.T @ (p_world - oMb.translation), atol=1e-12)
        np.testing.assert_allclose(R, oMb.rotation.T @ oMf.rotation @ R_f, atol=1e-12)


def test_moving_link_without_configuration_is_refused(ur10):
    frames = GoalFrames(ur10)
    with pytest.raises(InvalidInputError, match="current configuration") as err:
        frames.to_base("wrist_1_link", [0, 0, 0])
    assert err.value.field == "goal.header.frame_id"
    with pytest.raises(InvalidInputError, match="expected 6 values"):
        frames.to_base("wrist_1_link", [0, 0, 0], q=[0.0, 1.0])


def test_world_frame_transform(ur10):
    # the base stands at (1, 2, 0.5) in "map", turned by +90 deg about z
    s = math.sqrt(0.5)
    frames = GoalFrames(ur10, world_frame="map", world_translation=[1.0, 2.0, 0.5], world_quaternion=[0, 0, s, s])
    np.testing.assert_allclose(frames.worldMbase.rotation, _rz(math.pi / 2), atol=1e-12)
    # the base x axis is the map y axis: 1 m along map y from the base origin is base (1, 0, 0)
    p, R = frames.to_base("map", [1.0, 3.0, 0.5], np.eye(3))
    np.testing.assert_allclose(p, [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(R, _rz(-math.pi / 2), atol=1e-12)
    assert "map" in frames.known_frames()


def test_world_frame_may_not_shadow_a_urdf_link(ur10):
    # the example-robot-data UR10 has its own `world` link: its placement comes from the URDF
    assert "world" in GoalFrames(ur10).link_names
    with pytest.raises(InvalidInputError, match="link of the robot's URDF") as err:
        GoalFrames(ur10, world_frame="world", world_translation=[1, 0, 0])
    assert err.value.field == "world_frame"
    with pytest.raises(InvalidInputError):
        GoalFrames(ur10, world_frame="base_link")


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"world_translation": [0, float("nan"), 0]}, "world_translation"),
        ({"world_quaternion": [0, 0, 0, 0]}, "world_quaternion"),
        ({"world_quaternion": [0, 0, float("inf"), 1]}, "world_quaternion"),
        ({"world_quaternion": [0, 0, 1]}, "world_quaternion"),
    ],
)
def test_invalid_world_transform_is_refused(ur10, kwargs, field):
    with pytest.raises(InvalidInputError) as err:
        GoalFrames(ur10, world_frame="map", **kwargs)
    assert err.value.field == field


def test_unknown_frame_names_the_frame_and_the_known_ones(ur10):
    frames = GoalFrames(ur10, world_frame="map")
    for bad in ("camera_link", "shoulder_pan_joint", "universe"):  # joint frames are not links
        with pytest.raises(UnknownGoalFrameError) as err:
            frames.to_base(bad, [0, 0, 0], q=Q)
        exc = err.value
        assert isinstance(exc, UnknownFrameError)
        assert exc.code == "unknown_frame"
        assert exc.frame == bad and exc.field == "goal.header.frame_id"
        assert {"base_link", "tool0", "wrist_1_link", "map"} <= set(exc.known_frames)
        assert bad in str(exc) and "tool0" in str(exc)


def test_external_lookup_is_asked_for_other_frames_only(ur10):
    asked = []
    R_cam = _rz(0.3)

    def lookup(frame):
        asked.append(frame)
        return (R_cam, np.array([0.0, 0.0, 1.0])) if frame == "camera" else None

    frames = GoalFrames(ur10, lookup=lookup)
    p, R = frames.to_base("camera", [1.0, 0.0, 0.0], np.eye(3))
    np.testing.assert_allclose(p, R_cam @ [1.0, 0.0, 0.0] + [0.0, 0.0, 1.0])
    np.testing.assert_allclose(R, R_cam)
    frames.to_base("tool0", [0, 0, 0], q=Q)
    assert asked == ["camera"]
    with pytest.raises(UnknownGoalFrameError, match="tf2"):
        frames.to_base("lidar", [0, 0, 0])


def test_nan_goal_position_is_refused(ur10):
    with pytest.raises(InvalidInputError) as err:
        GoalFrames(ur10).to_base("base_link", [0, float("nan"), 0])
    assert err.value.field == "goal.position"


def test_quaternion_conversion():
    rng = np.random.default_rng(0)
    for _ in range(20):
        R = pin.exp3(rng.normal(size=3))
        xyzw = quaternion_from_rotation(R)
        assert xyzw[3] >= 0 and abs(np.linalg.norm(xyzw) - 1) < 1e-12
        np.testing.assert_allclose(rotation_from_quaternion(xyzw), R, atol=1e-12)
        np.testing.assert_allclose(rotation_from_quaternion(3.0 * xyzw), R, atol=1e-12)  # normalized
    # 90 deg about x, ROS order x, y, z, w
    s = math.sqrt(0.5)
    np.testing.assert_allclose(rotation_from_quaternion([s, 0, 0, s]), [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-12)


@pytest.mark.parametrize("bad", [[0, 0, 0, 0], [1e-9, 0, 0, 0], [float("nan"), 0, 0, 1], [0, 0, 1]])
def test_bad_quaternions_are_refused(bad):
    with pytest.raises(InvalidInputError) as err:
        rotation_from_quaternion(bad, "goal.pose.orientation")
    assert err.value.field == "goal.pose.orientation"
