"""Settings of goal frames and pose goals: the parameter rows and their validation (no ROS).

Declared by the planner node beside its other parameters (:mod:`manip_planner.io.parameters`,
:mod:`manip_planner.msg_adapters.params`), validated on set the same way (a bad value is
refused with the reason):

``world_frame`` (string, default ``""``)
    A fixed frame outside the URDF in which goals and obstacles may also be given (e.g.
    ``world`` or ``map`` when the URDF has no such link); empty = none. It may not name
    a link of the URDF (those are placed by the URDF).
``world_to_base_translation`` (double[3], default ``[0, 0, 0]``)
    Origin of the base frame in ``world_frame`` (the tf ``world_frame -> base_frame``
    translation), m.
``world_to_base_rotation`` (double[4], default ``[0, 0, 0, 1]``)
    Orientation of the base frame in ``world_frame``, quaternion ``[x, y, z, w]``
    (normalized; a zero or non-finite quaternion is refused).
``goal_pose_orientation`` (bool, default ``true``)
    Goals on the ``goal_pose`` topic (``geometry_msgs/PoseStamped``) constrain the tool's
    orientation too; false = position only (as ``goal_point``).
``tf2_timeout`` (double, default ``0.1``)
    How long a goal or obstacle frame that is neither the base, a URDF link nor
    ``world_frame`` is waited for in tf2, s; used only when ``tf2_ros`` is importable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Optional, Tuple

from manip_planner.exceptions import InvalidInputError
from manip_planner.io.param_spec import ParamSpec, ParamType
from manip_planner.kinematics.frames import FrameLookup, GoalFrames, rotation_from_quaternion
from manip_planner.validation import check_vector

__all__ = [
    "FRAME_PARAMETER_ROWS",
    "FRAME_PARAMETER_NAMES",
    "frame_param_specs",
    "FrameSettings",
    "frame_settings_from_values",
    "goal_frames",
]

_T = ParamType

#: ``(name, default, type, description, range)`` of the frame parameters; :func:`frame_param_specs`
#: makes them :class:`~manip_planner.io.param_spec.ParamSpec` objects, declared like the node's others.
FRAME_PARAMETER_ROWS = (
    (
        "world_frame",
        "",
        _T.PARAMETER_STRING,
        "A fixed frame outside the URDF that goals and obstacles may be given in, placed by "
        "world_to_base_translation / world_to_base_rotation; empty = none. Must not be a link of the URDF.",
        None,
    ),
    (
        "world_to_base_translation",
        [0.0, 0.0, 0.0],
        _T.PARAMETER_DOUBLE_ARRAY,
        "Origin of base_frame in world_frame (the tf world_frame -> base_frame translation), [x, y, z] m.",
        None,
    ),
    (
        "world_to_base_rotation",
        [0.0, 0.0, 0.0, 1.0],
        _T.PARAMETER_DOUBLE_ARRAY,
        "Orientation of base_frame in world_frame, quaternion [x, y, z, w] (normalized).",
        None,
    ),
    (
        "goal_pose_orientation",
        True,
        _T.PARAMETER_BOOL,
        "Goals on goal_pose (geometry_msgs/PoseStamped) also constrain the tool orientation (true) or only "
        "its position (false).",
        None,
    ),
    (
        "tf2_timeout",
        0.1,
        _T.PARAMETER_DOUBLE,
        "How long a goal or obstacle frame that is neither base_frame, a URDF link nor world_frame is waited "
        "for in tf2, s (only when tf2_ros is installed).",
        (0.0, 10.0),
    ),
)
FRAME_PARAMETER_NAMES: Tuple[str, ...] = tuple(row[0] for row in FRAME_PARAMETER_ROWS)
_DEFAULTS = {row[0]: row[1] for row in FRAME_PARAMETER_ROWS}


def frame_param_specs() -> tuple:
    """The frame parameters as :class:`~manip_planner.io.param_spec.ParamSpec` objects."""
    return tuple(
        ParamSpec(name, default, ptype, text, range=rng) for name, default, ptype, text, rng in FRAME_PARAMETER_ROWS
    )


@dataclass(frozen=True)
class FrameSettings:
    """Validated frame parameters.

    Attributes
    ----------
    world_frame : str
        "" = none.
    world_translation : tuple of float
        (3,), m.
    world_quaternion : tuple of float
        (4,), ``[x, y, z, w]``, unit norm.
    goal_pose_orientation : bool
    tf2_timeout : float
        s.
    """

    world_frame: str = ""
    world_translation: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    world_quaternion: Tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    goal_pose_orientation: bool = True
    tf2_timeout: float = 0.1


def frame_settings_from_values(values: Mapping[str, Any]) -> FrameSettings:
    """:class:`FrameSettings` from parameter values (missing names take their defaults).

    Raises
    ------
    InvalidInputError
        Naming the parameter and the value: a world frame name with spaces, a
        translation that is not 3 finite numbers, a quaternion that is not 4 finite
        numbers or has zero norm, a timeout outside [0, 10] s.
    """
    merged = dict(_DEFAULTS)
    merged.update({k: v for k, v in values.items() if k in _DEFAULTS})
    world = merged["world_frame"]
    if not isinstance(world, str) or any(c.isspace() for c in world.strip()):
        raise InvalidInputError("world_frame", world, "must be a frame name without spaces (empty = none)")
    t = check_vector("world_to_base_translation", list(merged["world_to_base_translation"]), 3)
    q = check_vector("world_to_base_rotation", list(merged["world_to_base_rotation"]), 4)
    rotation_from_quaternion(q, "world_to_base_rotation")  # zero norm refused
    q = q / math.sqrt(float(q @ q))
    timeout = merged["tf2_timeout"]
    if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not 0.0 <= float(timeout) <= 10.0:
        raise InvalidInputError("tf2_timeout", timeout, "must be in [0, 10] s")
    orientation = merged["goal_pose_orientation"]
    if not isinstance(orientation, bool):
        raise InvalidInputError("goal_pose_orientation", orientation, "must be true or false")
    return FrameSettings(
        world_frame=world.strip(),
        world_translation=tuple(float(v) for v in t),
        world_quaternion=tuple(float(v) for v in q),
        goal_pose_orientation=orientation,
        tf2_timeout=float(timeout),
    )


def goal_frames(robot, settings: FrameSettings, lookup: Optional[FrameLookup] = None) -> GoalFrames:
    """The :class:`GoalFrames` of ``robot`` with these settings.

    Raises
    ------
    InvalidInputError
        ``world_frame`` naming the base frame or a link of the robot's URDF.
    """
    return GoalFrames(
        robot,
        world_frame=settings.world_frame,
        world_translation=settings.world_translation,
        world_quaternion=settings.world_quaternion,
        lookup=lookup,
    )
