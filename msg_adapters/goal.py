"""``geometry_msgs/PointStamped`` <-> goal position in the robot's base frame.

The planner takes goals in the base frame only (there is no tf lookup): a goal is
accepted when its ``header.frame_id`` is the configured base frame or empty (meaning
"the base frame").

Units: m.
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PointStamped

from manip_planner.exceptions import InvalidInputError

from .joint_state import stamp_to_time_msg

__all__ = ["point_stamped_to_goal", "goal_to_point_stamped"]


#: Largest goal coordinate accepted, m (anything further is a unit or encoding error).
MAX_GOAL_COORDINATE = 1000.0


def point_stamped_to_goal(msg: PointStamped, base_frame: str, field: str = "goal") -> np.ndarray:
    """Goal position (3,) in the base frame from a ``PointStamped``.

    Parameters
    ----------
    msg : geometry_msgs.msg.PointStamped
        The goal; ``header.frame_id`` must be ``base_frame`` or empty.
    base_frame : str
        The robot's base frame (the planner's reference frame).
    field : str
        Name of the message in error reports (prefix of :attr:`InvalidInputError.field`).

    Returns
    -------
    np.ndarray
        Shape (3,), ``[x, y, z]`` in m, base frame.

    Raises
    ------
    InvalidInputError
        ``field.header.frame_id`` when the frame is another one (no transforms are
        applied), ``field.point`` when a coordinate is NaN, inf or beyond
        :data:`MAX_GOAL_COORDINATE`.
    """
    frame = str(msg.header.frame_id)
    if frame not in ("", base_frame):
        raise InvalidInputError(
            f"{field}.header.frame_id",
            frame,
            f"goals must be given in the base frame {base_frame!r} (or with an empty "
            f"frame_id); frame {frame!r} is not supported (no transforms are applied)",
            code="unknown_frame",
        )
    p = np.array([msg.point.x, msg.point.y, msg.point.z], dtype=float)
    if not np.all(np.isfinite(p)):
        raise InvalidInputError(f"{field}.point", p.tolist(), "contains NaN or inf")
    if np.any(np.abs(p) > MAX_GOAL_COORDINATE):
        raise InvalidInputError(
            f"{field}.point",
            [float(f"{v:.6g}") for v in p],
            f"a coordinate is beyond +-{MAX_GOAL_COORDINATE:g} m of the base: not a goal for an arm",
        )
    return p


def goal_to_point_stamped(goal, base_frame: str, stamp=None) -> PointStamped:
    """A ``PointStamped`` in ``base_frame`` from a goal position.

    Parameters
    ----------
    goal : array_like
        Shape (3,), m.
    base_frame : str
        ``header.frame_id`` of the message.
    stamp : builtin_interfaces.msg.Time or int, optional
        Header stamp (``Time`` or integer ns); ``None`` = zero.

    Raises
    ------
    InvalidInputError
        When ``goal`` is not 3 finite numbers.
    """
    try:
        p = np.asarray(goal, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError("goal", goal, f"not a numeric vector ({exc})") from None
    if p.size != 3 or not np.all(np.isfinite(p)):
        raise InvalidInputError("goal", goal, "expected 3 finite coordinates (m)")
    msg = PointStamped()
    msg.header.frame_id = base_frame
    msg.header.stamp = stamp_to_time_msg(stamp)
    msg.point.x, msg.point.y, msg.point.z = (float(v) for v in p)
    return msg
