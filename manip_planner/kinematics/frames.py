"""Goal frames: express a goal given in another frame in the robot's base frame.

A goal (a point, optionally with an orientation of the tool) may be given in

* the base frame ``b`` (also spelled as an empty frame name);
* any link of the robot's own URDF (a pinocchio ``BODY`` frame of the
  :class:`~manip_planner.kinematics.robot_model.RobotModel`). A link that a planned joint moves
  (e.g. ``tool0`` or ``wrist_1_link``) is placed at a configuration ``q`` the caller
  supplies: **a goal in a moving link's frame is defined at the current measured
  configuration** (the start of the plan), and stays fixed in the base frame
  afterwards, whatever the arm does. ``{frame_id: tool0, position: [0, 0, 0.1]}`` means
  "10 cm along the tool's current z axis";
* a configured ``world`` frame, given by the fixed transform ``worldMbase`` (the pose of
  the base in the world frame, as a tf ``world -> base`` transform: translation in m and
  a unit quaternion ``[x, y, z, w]``). Its name must not be a link of the URDF (a link's
  placement comes from the URDF only, one source of truth per frame);
* any other frame an external lookup knows (at the ROS edge: a tf2 buffer when
  ``tf2_ros`` is importable; the core never needs it).

Conventions: ``bMf`` is the placement of frame ``f`` in the base frame, so a point
``p_f`` given in ``f`` is ``p_b = bMf.rotation @ p_f + bMf.translation`` and a goal
orientation ``fRtool`` becomes ``bRtool = bMf.rotation @ fRtool``. Units: m, rad.
"""

from __future__ import annotations

from typing import Callable, Optional, Sequence, Tuple

import numpy as np
import pinocchio as pin

from manip_planner.exceptions import InvalidInputError, UnknownGoalFrameError
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.validation import check_vector

__all__ = ["GoalFrames", "FrameLookup", "rotation_from_quaternion", "quaternion_from_rotation", "QUATERNION_MIN_NORM"]

#: A quaternion whose norm is below this is refused (it has no direction to normalize).
QUATERNION_MIN_NORM = 1e-6

#: External placement lookup: ``lookup(frame_id) -> bMf`` as ``(rotation (3, 3), translation (3,))``
#: in the base frame, or None when the frame is unknown to it.
FrameLookup = Callable[[str], Optional[Tuple[np.ndarray, np.ndarray]]]


def rotation_from_quaternion(quaternion, field: str = "quaternion") -> np.ndarray:
    """The rotation matrix of a quaternion ``[x, y, z, w]`` (ROS order), normalized.

    Parameters
    ----------
    quaternion : array_like
        Shape (4,): ``x, y, z, w``. Any non-zero norm is accepted and normalized.
    field : str
        Name of the value in error reports.

    Returns
    -------
    np.ndarray
        Shape (3, 3), a proper rotation matrix.

    Raises
    ------
    InvalidInputError
        When the quaternion has NaN or inf entries or a norm below
        :data:`QUATERNION_MIN_NORM` (e.g. the all-zero quaternion of an unset orientation).
    """
    xyzw = check_vector(field, quaternion, 4)
    norm = float(np.linalg.norm(xyzw))
    if norm < QUATERNION_MIN_NORM:
        raise InvalidInputError(
            field, xyzw.tolist(), f"zero-norm quaternion (norm {norm:.3g}); a unit quaternion [x, y, z, w] is needed"
        )
    x, y, z, w = xyzw / norm
    return pin.Quaternion(w, x, y, z).toRotationMatrix()


def quaternion_from_rotation(rotation) -> np.ndarray:
    """The unit quaternion ``[x, y, z, w]`` (ROS order, w >= 0) of a rotation matrix (3, 3)."""
    q = pin.Quaternion(np.asarray(rotation, dtype=float))
    xyzw = np.array([q.x, q.y, q.z, q.w])
    return -xyzw if xyzw[3] < 0 else xyzw


class GoalFrames:
    """Resolves goal frames of one robot into its base frame.

    Parameters
    ----------
    robot : RobotModel
    world_frame : str
        Name of the configured fixed world frame; empty = none. Must differ from the
        base frame and from every link of the URDF.
    world_translation : array_like
        Shape (3,): translation of ``worldMbase`` (the base origin in world coordinates), m.
    world_quaternion : array_like
        Shape (4,): rotation of ``worldMbase`` as ``[x, y, z, w]`` (normalized here).
    lookup : FrameLookup, optional
        Asked for frames that are neither the base, a link nor the world frame.

    Raises
    ------
    InvalidInputError
        Field ``world_frame`` when it names the base or a URDF link; ``world_translation``
        / ``world_quaternion`` when not finite (or a zero-norm quaternion).

    Notes
    -----
    Thread-safe: every call uses its own pinocchio work buffer.
    """

    def __init__(
        self,
        robot: RobotModel,
        world_frame: str = "",
        world_translation: Sequence[float] = (0.0, 0.0, 0.0),
        world_quaternion: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
        lookup: Optional[FrameLookup] = None,
    ):
        if not isinstance(robot, RobotModel):
            raise InvalidInputError("robot", robot, "must be a RobotModel")
        self.robot = robot
        model = robot.pin_model
        self._link_ids = {f.name: i for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY}
        self._fixed = {name for name, i in self._link_ids.items() if model.frames[i].parentJoint == 0}
        if not isinstance(world_frame, str):
            raise InvalidInputError("world_frame", world_frame, "must be a string (empty = no world frame)")
        world_frame = world_frame.strip()
        if world_frame and (world_frame == robot.base_frame or world_frame in self._link_ids):
            raise InvalidInputError(
                "world_frame",
                world_frame,
                "is a link of the robot's URDF; its placement comes from the URDF (leave world_frame empty, "
                "or name a frame outside the URDF)",
            )
        t = check_vector("world_translation", world_translation, 3)
        R = rotation_from_quaternion(world_quaternion, "world_quaternion")
        self.world_frame = world_frame
        #: worldMbase: the base placement in the world frame.
        self.worldMbase = pin.SE3(R, t)
        self._bMworld = self.worldMbase.inverse()
        self._lookup = lookup

    # ------------------------------------------------------------------ queries
    @property
    def link_names(self) -> list:
        """The URDF links (pinocchio BODY frames) a goal may be given in."""
        return list(self._link_ids)

    def known_frames(self) -> list:
        """Every frame name this object resolves without the external lookup."""
        names = [self.robot.base_frame] + [n for n in self._link_ids if n != self.robot.base_frame]
        return names + ([self.world_frame] if self.world_frame else [])

    def is_known(self, frame_id: str) -> bool:
        """True for the base frame, an empty name, a URDF link or the world frame."""
        return frame_id in ("", self.robot.base_frame, self.world_frame) or frame_id in self._link_ids

    def needs_configuration(self, frame_id: str) -> bool:
        """True when ``frame_id`` is a URDF link moved by a planned joint (its placement depends on q)."""
        return frame_id in self._link_ids and frame_id not in self._fixed

    # ------------------------------------------------------------------ placements
    def bMframe(self, frame_id: str, q=None, field: str = "frame_id") -> pin.SE3:
        """Placement ``bMf`` of a frame in the base frame.

        Parameters
        ----------
        frame_id : str
            Base frame (or ""), a URDF link, the world frame, or a frame of the lookup.
        q : array_like, optional
            Shape (n,): configuration (rad) placing a moving link; required for those.
        field : str
            Name of the frame in error reports (e.g. ``goal.header.frame_id``).

        Raises
        ------
        UnknownGoalFrameError
            ``frame_id`` is none of those (code ``unknown_frame``); lists the known frames.
        InvalidInputError
            A moving link without ``q``, or an invalid ``q`` (field ``q``).
        """
        if not isinstance(frame_id, str):
            raise InvalidInputError(field, frame_id, "must be a frame name (string)", code="unknown_frame")
        robot = self.robot
        if frame_id in ("", robot.base_frame):
            return pin.SE3.Identity()
        if frame_id in self._link_ids:
            data = robot.create_data()
            if frame_id in self._fixed:
                q_used = pin.neutral(robot.pin_model)
            elif q is None:
                raise InvalidInputError(
                    field,
                    frame_id,
                    "is a link moved by the arm's joints: a goal in it is defined at the current configuration, "
                    "and none is available",
                    code="unknown_frame",
                )
            else:
                q_used = robot.check_q(q, "q")
            robot.forward(data, q_used)
            return robot.bMframe(data, self._link_ids[frame_id]).copy()
        if self.world_frame and frame_id == self.world_frame:
            return self._bMworld.copy()
        if self._lookup is not None:
            found = self._lookup(frame_id)
            if found is not None:
                R, t = found
                return pin.SE3(np.asarray(R, dtype=float), check_vector(field, t, 3))
        raise UnknownGoalFrameError(field, frame_id, self.known_frames(), external=self._lookup is not None)

    def to_base(
        self, frame_id: str, position, rotation=None, q=None, field: str = "goal"
    ) -> Tuple[np.ndarray, Optional[np.ndarray]]:
        """A goal given in ``frame_id``, expressed in the base frame.

        Parameters
        ----------
        frame_id : str
            See :meth:`bMframe`.
        position : array_like
            Shape (3,): goal point in ``frame_id``, m.
        rotation : array_like, optional
            Shape (3, 3): goal orientation ``fRtool`` of the tool in ``frame_id``.
        q : array_like, optional
            Current (measured) configuration, rad; required for a moving link.
        field : str
            Prefix of the error fields (``<field>.position``, ``<field>.header.frame_id``).

        Returns
        -------
        position_b : np.ndarray
            Shape (3,), m, base frame.
        rotation_b : np.ndarray or None
            Shape (3, 3): ``bRtool``; None when ``rotation`` is None.
        """
        p = check_vector(f"{field}.position", position, 3)
        bMf = self.bMframe(frame_id, q=q, field=f"{field}.header.frame_id")
        p_b = bMf.rotation @ p + bMf.translation
        if rotation is None:
            return p_b, None
        R = np.asarray(rotation, dtype=float)
        if R.shape != (3, 3) or not np.all(np.isfinite(R)):
            raise InvalidInputError(f"{field}.orientation", rotation, "must be a finite 3x3 rotation matrix")
        return p_b, bMf.rotation @ R
