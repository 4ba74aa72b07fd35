"""Goal-frame parameters: moved to :mod:`manip_planner.io.frame_settings` (no ROS in them); re-exported here."""

from manip_planner.io.frame_settings import (  # noqa: F401
    FRAME_PARAMETER_NAMES,
    FRAME_PARAMETER_ROWS,
    FrameSettings,
    frame_param_specs,
    frame_settings_from_values,
    goal_frames,
)

__all__ = [
    "FRAME_PARAMETER_ROWS",
    "FRAME_PARAMETER_NAMES",
    "frame_param_specs",
    "FrameSettings",
    "frame_settings_from_values",
    "goal_frames",
]
