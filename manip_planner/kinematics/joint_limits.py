r"""Merge a MoveIt-style ``joint_limits.yaml`` mapping over a robot's URDF limits (METHOD.md section 9).

The mapping is what ``yaml.safe_load`` returns for MoveIt's format::

    default_velocity_scaling_factor: 1.0        # optional, (0, 1]
    default_acceleration_scaling_factor: 1.0    # optional, (0, 1]
    joint_limits:
      shoulder_pan_joint:
        has_velocity_limits: true
        max_velocity: 2.16                       # rad/s (m/s for prismatic joints)
        has_acceleration_limits: true
        max_acceleration: 10.0                   # rad/s^2
        has_position_limits: false               # optional: narrow the URDF range
        min_position: -3.14                      # rad
        max_position: 3.14

Rules (MoveIt's, made strict):

* every key of a joint is optional; a joint or key that is absent keeps the URDF's
  value (position, velocity) or "no limit" (acceleration);
* ``max_velocity`` / ``max_acceleration`` are used only when the matching
  ``has_*_limits`` is true (an explicit ``false`` removes an acceleration limit; a
  velocity limit cannot be removed, the URDF's stays);
* a ``max_*`` value given without its ``has_*_limits`` flag counts as enabled;
* ``min_position`` / ``max_position`` with ``has_position_limits: true`` may only
  narrow the URDF range (a real arm's URDF range is its hardware range);
* unknown joints, unknown keys, non-numeric, NaN, infinite, zero or negative limits
  raise :class:`~manip_planner.exceptions.InvalidInputError` whose ``field`` names the
  joint and key, e.g. ``joint_limits.shoulder_pan_joint.max_acceleration``.

Joints of the file that the robot does not plan (e.g. a gripper's fingers in a MoveIt
config) are an error unless listed in ``ignore_joints``: silently ignoring a typo
would drop a limit.
"""

from __future__ import annotations

import math
from typing import Iterable, Mapping

import numpy as np

from manip_planner.exceptions import InvalidInputError
from manip_planner.kinematics.robot_model import RobotModel

__all__ = ["merge_joint_limits", "JOINT_KEYS", "TOP_LEVEL_KEYS"]

#: Keys a joint entry may hold (MoveIt's ``joint_limits.yaml``; ``max_jerk`` and
#: ``has_jerk_limits`` are accepted and ignored: the planner has no jerk limit).
JOINT_KEYS = (
    "has_velocity_limits",
    "max_velocity",
    "has_acceleration_limits",
    "max_acceleration",
    "has_position_limits",
    "min_position",
    "max_position",
    "has_jerk_limits",
    "max_jerk",
    "has_effort_limits",
    "max_effort",
)
#: Keys of the top-level mapping.
TOP_LEVEL_KEYS = ("joint_limits", "default_velocity_scaling_factor", "default_acceleration_scaling_factor")


def _flag(field: str, value) -> bool:
    if not isinstance(value, bool):
        raise InvalidInputError(field, value, "must be true or false")
    return value


def _number(field: str, value, positive: bool) -> float:
    if isinstance(value, bool):
        raise InvalidInputError(field, value, "must be a number")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(field, value, "must be a number") from None
    if math.isnan(v):
        raise InvalidInputError(field, value, "is NaN")
    if not math.isfinite(v):
        raise InvalidInputError(field, value, "must be finite")
    if positive and v <= 0.0:
        raise InvalidInputError(field, value, "must be > 0")
    return v


def _scaling(field: str, value) -> float:
    v = _number(field, value, positive=True)
    if v > 1.0:
        raise InvalidInputError(field, value, "must be in (0, 1]")
    return v


def merge_joint_limits(robot: RobotModel, spec: Mapping, ignore_joints: Iterable[str] = ()) -> RobotModel:
    """The robot with the limits of a parsed ``joint_limits.yaml`` merged over its own.

    Parameters
    ----------
    robot : RobotModel
        The model whose limits (usually the URDF's) are the base.
    spec : Mapping
        The parsed file (see the module notes); an empty mapping changes nothing.
    ignore_joints : iterable of str
        Joints of the file that are not planned joints and may be skipped (e.g. the
        robot's locked finger joints).

    Returns
    -------
    RobotModel
        A copy (:meth:`RobotModel.with_limits`) with the merged :class:`JointLimits`.

    Raises
    ------
    InvalidInputError
        Naming the joint and key (``joint_limits.<joint>.<key>``) or the top-level key.
    """
    if not isinstance(robot, RobotModel):
        raise InvalidInputError("robot", robot, "must be a RobotModel")
    if spec is None:
        spec = {}
    if not isinstance(spec, Mapping):
        raise InvalidInputError("joint_limits", spec, "the file must hold a mapping with a 'joint_limits' key")
    unknown = sorted(str(k) for k in spec if k not in TOP_LEVEL_KEYS)
    if unknown:
        raise InvalidInputError(unknown[0], spec[unknown[0]], f"unknown key; known: {list(TOP_LEVEL_KEYS)}")
    base = robot.limits
    lower, upper = base.lower.copy(), base.upper.copy()
    vel, acc = base.velocity.copy(), base.acceleration.copy()
    v_scale, a_scale = base.velocity_scaling, base.acceleration_scaling
    if spec.get("default_velocity_scaling_factor") is not None:
        v_scale = _scaling("default_velocity_scaling_factor", spec["default_velocity_scaling_factor"])
    if spec.get("default_acceleration_scaling_factor") is not None:
        a_scale = _scaling("default_acceleration_scaling_factor", spec["default_acceleration_scaling_factor"])
    joints = spec.get("joint_limits") or {}
    if not isinstance(joints, Mapping):
        raise InvalidInputError("joint_limits", joints, "must be a mapping joint name -> limits")
    index = {name: i for i, name in enumerate(robot.joint_names)}
    ignored = set(ignore_joints)
    for joint, entry in joints.items():
        prefix = f"joint_limits.{joint}"
        if joint not in index:
            if joint in ignored:
                continue
            raise InvalidInputError(prefix, joint, f"unknown joint; the planned joints are {list(robot.joint_names)}")
        if entry is None:
            continue
        if not isinstance(entry, Mapping):
            raise InvalidInputError(prefix, entry, "must be a mapping of limit keys")
        bad = sorted(str(k) for k in entry if k not in JOINT_KEYS)
        if bad:
            raise InvalidInputError(f"{prefix}.{bad[0]}", entry[bad[0]], f"unknown key; known: {list(JOINT_KEYS)}")
        j = index[joint]
        for key in ("has_velocity_limits", "has_acceleration_limits", "has_position_limits"):
            if key in entry:
                _flag(f"{prefix}.{key}", entry[key])
        for key in ("max_velocity", "max_acceleration", "max_jerk", "max_effort"):
            if key in entry:
                _number(f"{prefix}.{key}", entry[key], positive=True)
        for key in ("min_position", "max_position"):
            if key in entry:
                _number(f"{prefix}.{key}", entry[key], positive=False)
        if entry.get("has_velocity_limits", "max_velocity" in entry) and "max_velocity" in entry:
            vel[j] = float(entry["max_velocity"])
        elif entry.get("has_velocity_limits") is True and "max_velocity" not in entry:
            raise InvalidInputError(f"{prefix}.max_velocity", None, "missing although has_velocity_limits is true")
        has_acc = entry.get("has_acceleration_limits", "max_acceleration" in entry)
        if has_acc:
            if "max_acceleration" not in entry:
                raise InvalidInputError(
                    f"{prefix}.max_acceleration", None, "missing although has_acceleration_limits is true"
                )
            acc[j] = float(entry["max_acceleration"])
        elif entry.get("has_acceleration_limits") is False:
            acc[j] = np.inf
        if entry.get("has_position_limits", False):
            lo = float(entry.get("min_position", lower[j]))
            hi = float(entry.get("max_position", upper[j]))
            if lo < base.lower[j] - 1e-12:
                raise InvalidInputError(
                    f"{prefix}.min_position", lo, f"may only narrow the URDF range [{base.lower[j]}, {base.upper[j]}]"
                )
            if hi > base.upper[j] + 1e-12:
                raise InvalidInputError(
                    f"{prefix}.max_position", hi, f"may only narrow the URDF range [{base.lower[j]}, {base.upper[j]}]"
                )
            if not lo < hi:
                raise InvalidInputError(f"{prefix}.max_position", hi, f"must exceed min_position = {lo}")
            lower[j], upper[j] = lo, hi
    limits = base.replace(
        lower=lower,
        upper=upper,
        velocity=vel,
        acceleration=acc,
        velocity_scaling=v_scale,
        acceleration_scaling=a_scale,
    )
    return robot.with_limits(limits)
