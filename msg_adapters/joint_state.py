"""``sensor_msgs/JointState`` <-> numpy joint vectors in the planner's joint order.

A ``JointState`` names its joints; its arrays may list them in any order and may carry
joints the planner does not plan (grippers, other arms). :func:`joint_state_to_arrays`
picks the planner's joints **by name**, ignores the others and validates what it uses;
:func:`arrays_to_joint_state` builds the message back.

Units: positions rad (revolute) or m (prismatic), velocities rad/s or m/s.
"""

from __future__ import annotations

from typing import Sequence, Tuple

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState

from manip_planner.exceptions import InvalidInputError
from manip_planner.validation import check_vector

__all__ = ["joint_state_to_arrays", "arrays_to_joint_state", "stamp_to_time_msg"]


#: Error codes of a joint state that cannot be used (set here, where it is found).
_INVALID, _SIZE = "invalid_joint_state", "joint_state_size_mismatch"


def joint_state_to_arrays(
    msg: JointState, joint_names: Sequence[str], field: str = "joint_state"
) -> Tuple[np.ndarray, np.ndarray]:
    """Positions and velocities of ``joint_names`` read from a ``JointState``.

    Parameters
    ----------
    msg : sensor_msgs.msg.JointState
        The message. ``name`` and ``position`` must have equal lengths; ``velocity``
        is either empty (read as zeros) or as long as ``name``; ``effort`` is ignored.
    joint_names : sequence of str
        The planner's joints, in the order of the returned vectors (length n).
    field : str
        Name of the message in error reports (e.g. ``"start"`` for the service's start
        state), used as the prefix of :attr:`InvalidInputError.field`.

    Returns
    -------
    q : np.ndarray
        Shape (n,), rad, ordered as ``joint_names``.
    qd : np.ndarray
        Shape (n,), rad/s (zeros when the message has no velocities).

    Raises
    ------
    InvalidInputError
        Empty message (``field.name``), a name listed twice (``field.name``),
        ``position`` / ``velocity`` lengths that do not match ``name``
        (``field.position`` / ``field.velocity``), missing planner joints, named in the
        error (``field.name``), or NaN / inf in a used entry.

    Notes
    -----
    Only the entries of the planner's joints are checked for finiteness: a NaN on an
    ignored joint does not make the state unusable.
    """
    names = [str(n) for n in msg.name]
    wanted = [str(n) for n in joint_names]
    if not names:
        raise InvalidInputError(f"{field}.name", [], "empty JointState: no joint names", code=_INVALID)
    n_names = len(names)
    n_pos = len(msg.position)
    n_vel = len(msg.velocity)
    if n_pos != n_names:
        raise InvalidInputError(
            f"{field}.position", list(msg.position), f"has {n_pos} entries but name has {n_names}", code=_SIZE
        )
    if n_vel not in (0, n_names):
        raise InvalidInputError(
            f"{field}.velocity",
            list(msg.velocity),
            f"has {n_vel} entries but name has {n_names} (must be 0 or {n_names})",
            code=_SIZE,
        )
    index = {}
    for i, name in enumerate(names):
        if name in index:
            raise InvalidInputError(f"{field}.name", names, f"joint {name!r} is listed twice", code=_INVALID)
        index[name] = i
    missing = [name for name in wanted if name not in index]
    if missing:
        raise InvalidInputError(
            f"{field}.name", names, f"missing joints {missing} (needs {wanted})", code="missing_joints"
        )
    order = np.array([index[name] for name in wanted], dtype=int)
    q = np.asarray(msg.position, dtype=float)[order]
    if not np.all(np.isfinite(q)):
        bad = [wanted[k] for k in np.flatnonzero(~np.isfinite(q))]
        raise InvalidInputError(f"{field}.position", q.tolist(), f"NaN or inf for joints {bad}", code=_INVALID)
    if n_vel == 0:
        qd = np.zeros(len(wanted))
    else:
        qd = np.asarray(msg.velocity, dtype=float)[order]
        if not np.all(np.isfinite(qd)):
            bad = [wanted[k] for k in np.flatnonzero(~np.isfinite(qd))]
            raise InvalidInputError(f"{field}.velocity", qd.tolist(), f"NaN or inf for joints {bad}", code=_INVALID)
    return q, qd


def arrays_to_joint_state(joint_names: Sequence[str], q, qd=None, stamp=None, frame_id: str = "") -> JointState:
    """A ``JointState`` with the given joints, positions and (optional) velocities.

    Parameters
    ----------
    joint_names : sequence of str
        Joint names, length n (unique).
    q : array_like
        Shape (n,), positions, rad.
    qd : array_like, optional
        Shape (n,), velocities, rad/s; ``None`` leaves ``velocity`` empty.
    stamp : builtin_interfaces.msg.Time or int, optional
        Header stamp: a ``Time`` message or integer nanoseconds; ``None`` = zero.
    frame_id : str
        Header frame (usually empty for joint states).

    Returns
    -------
    sensor_msgs.msg.JointState

    Raises
    ------
    InvalidInputError
        When a length differs from ``len(joint_names)``, a value is NaN or inf or a
        name is repeated.
    """
    names = [str(n) for n in joint_names]
    if len(set(names)) != len(names):
        raise InvalidInputError("joint_names", names, "joint names must be unique")
    pos = check_vector("q", q, len(names))
    msg = JointState()
    msg.header.stamp = stamp_to_time_msg(stamp)
    msg.header.frame_id = frame_id
    msg.name = names
    msg.position = pos.tolist()
    if qd is not None:
        msg.velocity = check_vector("qd", qd, len(names)).tolist()
    return msg


def stamp_to_time_msg(stamp) -> Time:
    """``builtin_interfaces/Time`` from ``None`` (zero), integer nanoseconds or a ``Time``.

    Raises
    ------
    InvalidInputError
        For a negative or non-integer value.
    """
    if stamp is None:
        return Time()
    if isinstance(stamp, Time):
        return stamp
    if hasattr(stamp, "to_msg"):  # rclpy.time.Time
        return stamp.to_msg()
    if isinstance(stamp, (int, np.integer)) and not isinstance(stamp, bool):
        ns = int(stamp)
        if ns < 0:
            raise InvalidInputError("stamp", stamp, "must be >= 0 ns")
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
    raise InvalidInputError("stamp", stamp, "must be None, integer nanoseconds or builtin_interfaces/Time")
