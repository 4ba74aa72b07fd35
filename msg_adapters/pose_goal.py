"""``geometry_msgs/PoseStamped`` / ``PointStamped`` -> a tool goal in any frame -> the base frame.

A goal message becomes a :class:`PoseGoal`: a position and an optional orientation of
the tool, both in the message's ``header.frame_id``; :meth:`PoseGoal.in_base` expresses
it in the robot's base frame through :class:`~manip_planner.kinematics.frames.GoalFrames` (base
frame, any link of the URDF, the configured world frame, tf2 when available).

Orientation is optional per request:

* ``goal_pose`` topic (``PoseStamped``): position and orientation by default (the node's
  ``goal_pose_use_orientation`` parameter turns the orientation off);
* ``goal_point`` topic (``PointStamped``): position only;
* the PlanTrajectory action: ``use_orientation`` in the goal.

The orientation is ``pose.orientation``, a quaternion ``[x, y, z, w]`` of the tool frame's
axes in ``header.frame_id``; it is normalized, and refused when it has a NaN/inf entry or
(nearly) zero norm. When the orientation is not used it is not checked either.

The tf2 edge (:func:`make_tf2_buffer`, :func:`tf2_frame_lookup`) is optional: tf2_ros is
not required, and frames of the URDF never go through tf2 (they are placed by the
planner's own kinematics at the measured configuration, as the plan is). Transforms
are looked up at their latest time, not at ``header.stamp``.

Units: m, rad.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np
from geometry_msgs.msg import PointStamped, PoseStamped

from manip_planner.exceptions import InvalidInputError
from manip_planner.kinematics.frames import FrameLookup, GoalFrames, quaternion_from_rotation, rotation_from_quaternion
from manip_planner.validation import check_vector

from .joint_state import stamp_to_time_msg

__all__ = [
    "PoseGoal",
    "pose_stamped_to_goal",
    "point_stamped_to_pose_goal",
    "pose_to_arrays",
    "goal_to_pose_stamped",
    "transform_to_arrays",
    "tf2_frame_lookup",
    "make_tf2_buffer",
]


@dataclass(frozen=True)
class PoseGoal:
    """A tool goal in its message's frame.

    Attributes
    ----------
    frame_id : str
        Frame of ``position`` and ``rotation`` ("" = the base frame).
    position : np.ndarray
        Shape (3,), m.
    rotation : np.ndarray or None
        Shape (3, 3): orientation of the tool in ``frame_id``; None = position-only goal.
    """

    frame_id: str
    position: np.ndarray
    rotation: Optional[np.ndarray] = None

    def in_base(self, frames: GoalFrames, q=None, field: str = "goal") -> Tuple[np.ndarray, Optional[np.ndarray]]:
        """``(position (3,), rotation (3, 3) or None)`` in the base frame.

        Parameters
        ----------
        frames : GoalFrames
        q : array_like, optional
            Current (measured) configuration, rad: places a goal given in a moving link.
        field : str
            Prefix of the error fields.

        Raises
        ------
        UnknownGoalFrameError, InvalidInputError
            See :meth:`GoalFrames.to_base`.
        """
        return frames.to_base(self.frame_id, self.position, self.rotation, q=q, field=field)


def pose_to_arrays(pose, field: str, use_orientation: bool = True) -> Tuple[np.ndarray, Optional[np.ndarray]]:
    """``(position (3,), rotation (3, 3) or None)`` of a ``geometry_msgs/Pose``.

    Raises
    ------
    InvalidInputError
        ``field.position`` with a NaN/inf coordinate, ``field.orientation`` with a NaN/inf
        or zero-norm quaternion (checked only when ``use_orientation``).
    """
    p = np.array([pose.position.x, pose.position.y, pose.position.z], dtype=float)
    if not np.all(np.isfinite(p)):
        raise InvalidInputError(f"{field}.position", p.tolist(), "contains NaN or inf")
    if not use_orientation:
        return p, None
    o = pose.orientation
    return p, rotation_from_quaternion([o.x, o.y, o.z, o.w], f"{field}.orientation")


def pose_stamped_to_goal(msg: PoseStamped, use_orientation: bool = True, field: str = "goal") -> PoseGoal:
    """A :class:`PoseGoal` from a ``PoseStamped``.

    Parameters
    ----------
    msg : geometry_msgs.msg.PoseStamped
    use_orientation : bool
        Also constrain the tool orientation to ``pose.orientation``.
    field : str
        Name of the message in error reports (``field.pose.position``, ...).

    Raises
    ------
    InvalidInputError
        See :func:`pose_to_arrays`.
    """
    p, R = pose_to_arrays(msg.pose, f"{field}.pose", use_orientation)
    return PoseGoal(frame_id=str(msg.header.frame_id), position=p, rotation=R)


def point_stamped_to_pose_goal(msg: PointStamped, field: str = "goal") -> PoseGoal:
    """A position-only :class:`PoseGoal` from a ``PointStamped`` (in any frame).

    Raises
    ------
    InvalidInputError
        ``field.point`` when a coordinate is NaN or inf.
    """
    p = np.array([msg.point.x, msg.point.y, msg.point.z], dtype=float)
    if not np.all(np.isfinite(p)):
        raise InvalidInputError(f"{field}.point", p.tolist(), "contains NaN or inf")
    return PoseGoal(frame_id=str(msg.header.frame_id), position=p, rotation=None)


def goal_to_pose_stamped(position, rotation=None, frame_id: str = "", stamp=None) -> PoseStamped:
    """A ``PoseStamped`` from a position (3,) and an optional rotation (3, 3) (identity when None)."""
    p = check_vector("goal.position", position, 3)
    msg = PoseStamped()
    msg.header.frame_id = str(frame_id)
    msg.header.stamp = stamp_to_time_msg(stamp)
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in p)
    xyzw = np.array([0.0, 0.0, 0.0, 1.0]) if rotation is None else quaternion_from_rotation(rotation)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in xyzw)
    return msg


def transform_to_arrays(transform, field: str = "transform") -> Tuple[np.ndarray, np.ndarray]:
    """``(rotation (3, 3), translation (3,))`` of a ``geometry_msgs/Transform``."""
    tr = transform.translation
    t = check_vector(f"{field}.translation", [tr.x, tr.y, tr.z], 3)
    r = transform.rotation
    return rotation_from_quaternion([r.x, r.y, r.z, r.w], f"{field}.rotation"), t


def tf2_frame_lookup(buffer, base_frame: str, timeout_s: float = 0.1) -> FrameLookup:
    """A :data:`~manip_planner.kinematics.frames.FrameLookup` backed by a tf2 buffer.

    Parameters
    ----------
    buffer : tf2_ros.Buffer
        Any object with tf2's ``lookup_transform(target, source, time, timeout)``.
    base_frame : str
        The robot's base frame (the lookup's target frame).
    timeout_s : float
        How long one lookup may wait for a transform, s.

    Returns
    -------
    callable
        ``lookup(frame) -> (bRf, bpf)``; None when tf2 does not know the frame
        (``LookupException``); other tf2 errors (no connection to the base,
        extrapolation) raise :class:`InvalidInputError` naming the frame.
    """
    from rclpy.duration import Duration
    from rclpy.time import Time

    def lookup(frame: str):
        try:
            stamped = buffer.lookup_transform(base_frame, frame, Time(), Duration(seconds=timeout_s))
        except Exception as exc:  # tf2's exception classes are not importable without tf2_ros
            if type(exc).__name__ == "LookupException":
                return None
            raise InvalidInputError(
                "goal.header.frame_id",
                frame,
                f"tf2 cannot transform it into {base_frame!r}: {exc}",
                code="unknown_frame",
            ) from None
        return transform_to_arrays(stamped.transform, "tf2")

    return lookup


def make_tf2_buffer(node):
    """``(buffer, listener)``: a tf2 buffer filled by a listener on ``node``, or None without tf2_ros.

    Keep the listener alive as long as the buffer is used; :func:`tf2_frame_lookup` turns
    the buffer into a frame lookup for a base frame.
    """
    try:
        import tf2_ros
    except ImportError:
        return None
    buffer = tf2_ros.Buffer()
    return buffer, tf2_ros.TransformListener(buffer, node)
