"""``manip_planner_msgs/ObstacleArray`` -> runtime obstacle updates in the base frame.

Each :class:`manip_planner_msgs.msg.Obstacle` adds (or replaces, by name) or removes one
obstacle; its ``shape_msgs/SolidPrimitive`` and ``geometry_msgs/Pose`` (in the array's
``header.frame_id``, placed by :class:`~manip_planner.kinematics.frames.GoalFrames`) become one of
the core's shapes in the base frame:

=============  ============================================  ===========================
primitive      dimensions (m)                                core shape
=============  ============================================  ===========================
``BOX``        ``[x, y, z]`` full edge lengths               :class:`Box` (axis-aligned)
``SPHERE``     ``[radius]``                                  :class:`Sphere`
``CYLINDER``   ``[height, radius]``, axis along the shape z  :class:`Cylinder` (upright)
=============  ============================================  ===========================

The core models boxes aligned with the base axes and cylinders upright in the base
frame, so an orientation is accepted only when, once in the base frame, it maps the
box's axes onto the base axes (any rotation by multiples of 90 degrees; the edge
lengths are permuted accordingly) or keeps the cylinder's axis parallel to the base z
axis (any turn about it, or upside down), within :data:`ORIENTATION_TOLERANCE`. Other
orientations, ``CONE`` and ``PRISM`` are refused with the reason; a sphere takes any
orientation. Quaternions are validated and normalized as for goals.

A message is converted as a whole before anything is applied: one bad entry rejects
the message (the error names ``obstacles[i]`` and the value) and the obstacle set is
left unchanged. Removing a name that is not present is a no-op.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Mapping, Optional, Tuple

import numpy as np
from shape_msgs.msg import SolidPrimitive

from manip_planner.collision.obstacles import Box, Cylinder, Obstacle, Sphere
from manip_planner.exceptions import ObstacleSpecError
from manip_planner.kinematics.frames import GoalFrames
from manip_planner_msgs.msg import Obstacle as ObstacleMsg
from manip_planner_msgs.msg import ObstacleArray

from .pose_goal import pose_to_arrays

__all__ = [
    "ObstacleOp",
    "ObstacleUpdate",
    "obstacle_array_to_update",
    "primitive_to_obstacle",
    "obstacle_to_msg",
    "obstacles_to_array",
    "ORIENTATION_TOLERANCE",
]

#: Largest deviation (rad, about) of a box's axes from the base axes, or of a cylinder's
#: axis from the base z axis, that is still accepted (and snapped to the aligned shape).
ORIENTATION_TOLERANCE = 1e-3

_SUPPORTED = "BOX (1), SPHERE (2) or CYLINDER (3)"
_NAMES = {SolidPrimitive.BOX: "BOX", SolidPrimitive.SPHERE: "SPHERE", SolidPrimitive.CYLINDER: "CYLINDER"}
_NAMES.update({SolidPrimitive.CONE: "CONE", SolidPrimitive.PRISM: "PRISM"})


@dataclass(frozen=True)
class ObstacleOp:
    """One converted entry: ``obstacle`` is set for an ADD and None for a REMOVE."""

    name: str
    obstacle: Optional[Obstacle]

    @property
    def is_add(self) -> bool:
        return self.obstacle is not None


@dataclass(frozen=True)
class ObstacleUpdate:
    """A converted ObstacleArray.

    Attributes
    ----------
    clear : bool
        Remove every runtime obstacle before applying ``ops``.
    ops : tuple of ObstacleOp
        In message order (a later entry of the same name wins).
    """

    clear: bool
    ops: Tuple[ObstacleOp, ...]

    def apply(self, current: Mapping[str, Obstacle]) -> Dict[str, Obstacle]:
        """The obstacle set (name -> obstacle, base frame) after this update; ``current`` is not modified."""
        result = {} if self.clear else dict(current)
        for op in self.ops:
            if op.is_add:
                result[op.name] = op.obstacle
            else:
                result.pop(op.name, None)
        return result


def _snap_box_rotation(R: np.ndarray, field: str) -> np.ndarray:
    """The signed permutation matrix ``R`` is within tolerance of, or ObstacleSpecError."""
    P = np.round(R)
    if np.max(np.abs(R - P)) > ORIENTATION_TOLERANCE or not np.allclose(np.abs(P).sum(axis=0), 1.0):
        raise ObstacleSpecError(
            field,
            np.round(R, 4).tolist(),
            "the planner models boxes aligned with the base frame's axes: in the base frame the box may only be "
            "turned by multiples of 90 degrees about its axes (use a sphere or a bounding box otherwise)",
        )
    return P


def primitive_to_obstacle(shape: SolidPrimitive, center_b, R_b: np.ndarray, name: str, field: str) -> Obstacle:
    """The core obstacle of a primitive placed at ``center_b`` (3,) with orientation ``R_b`` (3, 3), base frame.

    Raises
    ------
    ObstacleSpecError
        Unsupported primitive type, wrong number of dimensions, a size that is not > 0
        or an orientation the core cannot represent (see the module notes).
    """
    kind = int(shape.type)
    dims = np.array(shape.dimensions, dtype=float)
    need = {SolidPrimitive.BOX: 3, SolidPrimitive.SPHERE: 1, SolidPrimitive.CYLINDER: 2}.get(kind)
    if need is None:
        raise ObstacleSpecError(
            f"{field}.shape.type",
            f"{_NAMES.get(kind, 'unknown')} ({kind})",
            f"unsupported primitive; the planner takes {_SUPPORTED}",
        )
    if dims.size != need:
        raise ObstacleSpecError(
            f"{field}.shape.dimensions", dims.tolist(), f"a {_NAMES[kind]} takes {need} dimensions, got {dims.size}"
        )
    if kind == SolidPrimitive.BOX:
        P = _snap_box_rotation(R_b, f"{field}.pose.orientation")
        size_b = np.abs(P) @ dims
        return Box(center=center_b, size=size_b, name=name)
    if kind == SolidPrimitive.SPHERE:
        return Sphere(center=center_b, radius=dims[SolidPrimitive.SPHERE_RADIUS], name=name)
    axis = R_b[:, 2]
    if np.linalg.norm(axis[:2]) > ORIENTATION_TOLERANCE:
        raise ObstacleSpecError(
            f"{field}.pose.orientation",
            np.round(axis, 4).tolist(),
            "the planner models upright cylinders: the cylinder's axis (its z axis, shown in base coordinates) "
            "must be parallel to the base frame's z axis",
        )
    return Cylinder(
        center=center_b,
        radius=dims[SolidPrimitive.CYLINDER_RADIUS],
        length=dims[SolidPrimitive.CYLINDER_HEIGHT],
        name=name,
    )


def obstacle_array_to_update(msg, frames: GoalFrames, q=None, field: str = "obstacles") -> ObstacleUpdate:
    """Convert a ``manip_planner_msgs/ObstacleArray``.

    Parameters
    ----------
    msg : manip_planner_msgs.msg.ObstacleArray
    frames : GoalFrames
        Places ``header.frame_id`` in the base frame.
    q : array_like, optional
        Current (measured) configuration, rad: places a frame on a moving link (the
        obstacle then stays where that link was at this configuration).
    field : str
        Prefix of the error fields (``obstacles[i].shape.type``, ...).

    Raises
    ------
    ObstacleSpecError
        Any bad entry (name, operation, shape, orientation), naming it.
    UnknownGoalFrameError, InvalidInputError
        Unknown ``header.frame_id``; NaN/inf or zero-norm quaternions in a pose.
    """
    ops = []
    bMf = None
    for i, entry in enumerate(msg.obstacles):
        item = f"{field}[{i}]"
        name = str(entry.name).strip()
        if not name:
            raise ObstacleSpecError(f"{item}.name", entry.name, "must be a non-empty name")
        op = int(entry.operation)
        if op == ObstacleMsg.REMOVE:
            ops.append(ObstacleOp(name, None))
            continue
        if op != ObstacleMsg.ADD:
            raise ObstacleSpecError(f"{item}.operation", op, "must be ADD (0) or REMOVE (1)")
        if bMf is None:
            bMf = frames.bMframe(str(msg.header.frame_id), q=q, field=f"{field}.header.frame_id")
        p_f, R_f = pose_to_arrays(entry.pose, f"{item}.pose")
        center_b = bMf.rotation @ p_f + bMf.translation
        ops.append(ObstacleOp(name, primitive_to_obstacle(entry.shape, center_b, bMf.rotation @ R_f, name, item)))
    return ObstacleUpdate(clear=bool(msg.clear), ops=tuple(ops))


def obstacle_to_msg(obstacle: Obstacle):
    """An ADD ``manip_planner_msgs/Obstacle`` (pose in the base frame, identity orientation)."""
    msg = ObstacleMsg()
    msg.name = obstacle.name
    msg.operation = ObstacleMsg.ADD
    if isinstance(obstacle, Box):
        msg.shape.type = SolidPrimitive.BOX
        msg.shape.dimensions = [float(v) for v in obstacle.size]
    elif isinstance(obstacle, Sphere):
        msg.shape.type = SolidPrimitive.SPHERE
        msg.shape.dimensions = [float(obstacle.radius)]
    elif isinstance(obstacle, Cylinder):
        msg.shape.type = SolidPrimitive.CYLINDER
        msg.shape.dimensions = [float(obstacle.length), float(obstacle.radius)]
    else:
        raise ObstacleSpecError("obstacle", obstacle, "not a Box, Sphere or Cylinder")
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in obstacle.center)
    msg.pose.orientation.w = 1.0
    return msg


def obstacles_to_array(obstacles, base_frame: str, clear: bool = False):
    """An ``ObstacleArray`` in ``base_frame`` adding ``obstacles`` (e.g. to log or republish a set)."""
    msg = ObstacleArray()
    msg.header.frame_id = str(base_frame)
    msg.clear = bool(clear)
    msg.obstacles = [obstacle_to_msg(o) for o in obstacles]
    return msg
