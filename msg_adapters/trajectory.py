"""Sampled trajectories <-> ``trajectory_msgs/JointTrajectory``.

:func:`sampled_to_joint_trajectory` turns a planner result into the message that
ros2_control's ``joint_trajectory_controller`` accepts: every joint named, one point per
sample with positions and velocities, ``time_from_start`` strictly increasing from 0 at the
first sample, the final velocity exactly zero and ``header.stamp`` zero ("start now").

:func:`joint_trajectory_to_arrays` reads such a message back into arrays in a chosen
joint order, validating it as a controller would (used by the simulated arm and by
replay).

Units: s, rad, rad/s.
"""

from __future__ import annotations

from array import array
from typing import Optional, Sequence, Tuple

import numpy as np
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from manip_planner.exceptions import InvalidInputError
from manip_planner.trajectory.limit_check import (
    DEFAULT_FINAL_VELOCITY_TOL,
    FINAL_VELOCITY_ZERO,
    ExecutablePoints,
    executable_points,
)

__all__ = [
    "sampled_to_joint_trajectory",
    "points_to_joint_trajectory",
    "joint_trajectory_to_arrays",
    "seconds_to_duration",
    "duration_to_seconds",
    "DEFAULT_FINAL_VELOCITY_TOL",
    "FINAL_VELOCITY_ZERO",
]


def seconds_to_duration(t: float) -> Duration:
    """``builtin_interfaces/Duration`` of ``t`` seconds (>= 0), rounded to the nanosecond.

    Raises
    ------
    InvalidInputError
        For a negative, NaN or infinite ``t``.
    """
    t = float(t)
    if not np.isfinite(t) or t < 0.0:
        raise InvalidInputError("duration", t, "must be finite and >= 0 s")
    ns = int(round(t * 1e9))
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def duration_to_seconds(d: Duration) -> float:
    """Seconds of a ``builtin_interfaces/Duration`` (``sec`` may be negative)."""
    return float(d.sec) + float(d.nanosec) * 1e-9


def sampled_to_joint_trajectory(
    trajectory, final_velocity_tol: Optional[float] = DEFAULT_FINAL_VELOCITY_TOL, frame_id: str = ""
) -> JointTrajectory:
    """A ``JointTrajectory`` for ``joint_trajectory_controller`` from a sampled trajectory.

    The points are :func:`manip_planner.trajectory.limit_check.executable_points` of
    ``trajectory`` (see there for the last interval and the final velocity), written by
    :func:`points_to_joint_trajectory`.

    Parameters
    ----------
    trajectory : manip_planner.trajectory.curve.SampledTrajectory or duck-typed equivalent
        Anything with ``times`` (K,) s, ``positions`` (K, n) rad, ``velocities``
        (K, n) rad/s and ``joint_names`` (n,); other attributes are ignored.
    final_velocity_tol : float or None
        When a velocity of the last point exceeds this (rad/s) the trajectory does not
        end at rest and is rejected. ``None``: no check.
    frame_id : str
        ``header.frame_id`` (the controller ignores it).

    Returns
    -------
    trajectory_msgs.msg.JointTrajectory
        ``header.stamp`` zero, ``joint_names`` as given, point ``k`` at
        ``time_from_start = times[k] - times[0]`` with positions and velocities; no
        accelerations or efforts.

    Raises
    ------
    InvalidInputError
        For missing attributes, shapes that disagree, NaN / inf, times that are not
        strictly increasing (also after rounding to nanoseconds), empty or repeated joint
        names, or a final speed above ``final_velocity_tol``.
    """
    return points_to_joint_trajectory(executable_points(trajectory, final_velocity_tol), frame_id)


def points_to_joint_trajectory(points: ExecutablePoints, frame_id: str = "") -> JointTrajectory:
    """The ``JointTrajectory`` carrying exactly ``points`` (array by array, nothing recomputed).

    Parameters
    ----------
    points : manip_planner.trajectory.limit_check.ExecutablePoints
        Validated points (as :func:`~manip_planner.trajectory.limit_check.check_executable` checks them).
    frame_id : str

    Returns
    -------
    trajectory_msgs.msg.JointTrajectory
        ``header.stamp`` zero; positions and velocities as float64 arrays, no accelerations
        or efforts.
    """
    K, n = points.positions.shape
    row = 8 * n
    pos = np.ascontiguousarray(points.positions, dtype=np.float64).tobytes()
    vel = np.ascontiguousarray(points.velocities, dtype=np.float64).tobytes()
    sec, nanosec = np.divmod(np.asarray(points.time_ns, dtype=np.int64), 1_000_000_000)
    msg = JointTrajectory()
    msg.header.frame_id = frame_id
    msg.joint_names = list(points.joint_names)
    # the fields are validated already: built without the generated per-element checks
    msg.points = [
        JointTrajectoryPoint(
            check_fields=False,
            positions=array("d", pos[k * row : (k + 1) * row]),
            velocities=array("d", vel[k * row : (k + 1) * row]),
            time_from_start=Duration(check_fields=False, sec=s, nanosec=ns),
        )
        for k, s, ns in zip(range(K), sec.tolist(), nanosec.tolist())
    ]
    return msg


def joint_trajectory_to_arrays(
    msg: JointTrajectory, joint_names: Optional[Sequence[str]] = None, field: str = "trajectory"
) -> Tuple[np.ndarray, np.ndarray, Optional[np.ndarray]]:
    """Arrays of a ``JointTrajectory``, validated, in the order of ``joint_names``.

    Parameters
    ----------
    msg : trajectory_msgs.msg.JointTrajectory
        The message.
    joint_names : sequence of str, optional
        The expected joints, in the order of the returned columns. The message must name
        exactly these joints, in any order. ``None``: the message's own order.
    field : str
        Prefix of :attr:`InvalidInputError.field` in error reports.

    Returns
    -------
    times : np.ndarray
        Shape (K,), ``time_from_start`` of each point, s (>= 0, strictly increasing).
    positions : np.ndarray
        Shape (K, n), rad.
    velocities : np.ndarray or None
        Shape (K, n), rad/s; ``None`` when no point carries velocities.

    Raises
    ------
    InvalidInputError
        No joints or points, repeated / unknown / missing joint names, a point whose
        ``positions`` or ``velocities`` length differs from the joint count, velocities on
        some points only, NaN / inf, negative or non-increasing ``time_from_start``.
    """
    names = [str(n) for n in msg.joint_names]
    if not names:
        raise InvalidInputError(f"{field}.joint_names", names, "no joints named")
    if len(set(names)) != len(names):
        raise InvalidInputError(f"{field}.joint_names", names, "joint names must be unique")
    if joint_names is None:
        order = np.arange(len(names))
        wanted = names
    else:
        wanted = [str(n) for n in joint_names]
        unknown = [n for n in names if n not in wanted]
        if unknown:
            raise InvalidInputError(f"{field}.joint_names", names, f"unknown joints {unknown} (expected {wanted})")
        missing = [n for n in wanted if n not in names]
        if missing:
            raise InvalidInputError(f"{field}.joint_names", names, f"missing joints {missing} (expected {wanted})")
        order = np.array([names.index(n) for n in wanted], dtype=int)
    n = len(names)
    K = len(msg.points)
    if K == 0:
        raise InvalidInputError(f"{field}.points", [], "no points")
    times = np.empty(K)
    positions = np.empty((K, n))
    velocities = np.empty((K, n))
    with_velocity = 0
    for k, point in enumerate(msg.points):
        if len(point.positions) != n:
            raise InvalidInputError(
                f"{field}.points[{k}].positions",
                list(point.positions),
                f"has {len(point.positions)} entries for {n} joints",
            )
        if len(point.velocities) not in (0, n):
            raise InvalidInputError(
                f"{field}.points[{k}].velocities",
                list(point.velocities),
                f"has {len(point.velocities)} entries for {n} joints (must be 0 or {n})",
            )
        times[k] = duration_to_seconds(point.time_from_start)
        positions[k] = point.positions
        if len(point.velocities):
            velocities[k] = point.velocities
            with_velocity += 1
    if with_velocity not in (0, K):
        raise InvalidInputError(
            f"{field}.points",
            f"{with_velocity} of {K} points with velocities",
            "velocities must be given on every point or on none",
        )
    bad_q = ~np.isfinite(positions).all(axis=1)
    bad_qd = ~np.isfinite(velocities).all(axis=1) if with_velocity else np.zeros(K, dtype=bool)
    if bad_q.any() or bad_qd.any():  # the first point with a NaN or inf, positions before velocities
        k = int(np.argmax(bad_q | bad_qd))
        if bad_q[k]:
            raise InvalidInputError(f"{field}.points[{k}].positions", positions[k].tolist(), "contains NaN or inf")
        raise InvalidInputError(f"{field}.points[{k}].velocities", velocities[k].tolist(), "contains NaN or inf")
    if times[0] < 0.0:
        raise InvalidInputError(f"{field}.points[0].time_from_start", float(times[0]), "must be >= 0 s")
    steps = np.diff(times)
    if np.any(steps <= 0.0):
        k = int(np.argmax(steps <= 0.0)) + 1
        raise InvalidInputError(
            f"{field}.points[{k}].time_from_start",
            float(times[k]),
            f"must be strictly greater than the previous point's {float(times[k - 1])} s",
        )
    positions = positions[:, order]
    vel = velocities[:, order] if with_velocity else None
    return times, positions, vel
