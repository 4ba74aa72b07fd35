"""Frame parameters: descriptors, defaults, validation naming the parameter, GoalFrames from them."""

import math

import numpy as np
import pytest
from rcl_interfaces.msg import ParameterType

from manip_planner.exceptions import InvalidInputError
from manip_planner.msg_adapters.frame_params import (
    FrameSettings,
    frame_param_specs,
    frame_settings_from_values,
    goal_frames,
)

FRAME_PARAMETERS = frame_param_specs()


def test_descriptors_and_defaults():
    assert {s.name for s in FRAME_PARAMETERS} == {
        "world_frame",
        "world_to_base_translation",
        "world_to_base_rotation",
        "goal_pose_orientation",
        "tf2_timeout",
    }
    for spec in FRAME_PARAMETERS:
        d = spec.descriptor()
        assert d.description and d.type == spec.type
    assert frame_settings_from_values({}) == FrameSettings()
    tf2 = next(s for s in FRAME_PARAMETERS if s.name == "tf2_timeout")
    assert tf2.type == ParameterType.PARAMETER_DOUBLE and tf2.descriptor().floating_point_range[0].to_value == 10.0


def test_values_are_normalized():
    s = frame_settings_from_values(
        {"world_frame": " map ", "world_to_base_translation": [1, 2, 3], "world_to_base_rotation": [0, 0, 2, 2]}
    )
    assert s.world_frame == "map"
    assert s.world_translation == (1.0, 2.0, 3.0)
    np.testing.assert_allclose(s.world_quaternion, [0, 0, math.sqrt(0.5), math.sqrt(0.5)])


@pytest.mark.parametrize(
    "name, value, words",
    [
        ("world_frame", "my world", "without spaces"),
        ("world_to_base_translation", [0.0, 1.0], "expected 3 values"),
        ("world_to_base_translation", [0.0, float("nan"), 0.0], "NaN"),
        ("world_to_base_rotation", [0.0, 0.0, 0.0, 0.0], "zero-norm"),
        ("world_to_base_rotation", [0.0, 0.0, 1.0], "expected 4 values"),
        ("tf2_timeout", -1.0, "[0, 10]"),
        ("goal_pose_orientation", "yes", "true or false"),
    ],
)
def test_invalid_values_name_the_parameter(name, value, words):
    with pytest.raises(InvalidInputError, match=words.replace("[", r"\[").replace("]", r"\]")) as err:
        frame_settings_from_values({name: value})
    assert err.value.field == name


def test_goal_frames_from_settings(ur10):
    s = math.sqrt(0.5)
    settings = frame_settings_from_values(
        {"world_frame": "map", "world_to_base_translation": [1, 0, 0], "world_to_base_rotation": [0, 0, s, s]}
    )
    frames = goal_frames(ur10, settings)
    p, _ = frames.to_base("map", [1.0, 1.0, 0.0])
    np.testing.assert_allclose(p, [1.0, 0.0, 0.0], atol=1e-12)
    with pytest.raises(InvalidInputError) as err:  # the UR10 URDF has its own `world` link
        goal_frames(ur10, frame_settings_from_values({"world_frame": "world"}))
    assert err.value.field == "world_frame"
