"""The process cache of lambda_max estimates and their key (METHOD.md sections 8, 18).

:class:`~manip_planner.kinematics.manipulability.ManipulabilityModel` keeps each estimate of
:func:`~manip_planner.kinematics.manipulability.estimate_lambda_max` here, per
:func:`lambda_max_key`; the edge (:mod:`manip_planner.io.lambda_cache`) stores them across
processes and puts them back with :func:`remember_lambda_max`.
"""

from __future__ import annotations

import hashlib
from typing import Dict, Tuple

import numpy as np

from manip_planner.exceptions import InvalidInputError
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.validation import check_positive

__all__ = ["lambda_max_key", "remember_lambda_max", "clear_lambda_max_cache"]

KINDS = ("full", "translation")

_LAMBDA_MAX_CACHE: Dict[tuple, Tuple[float, np.ndarray]] = {}


def _kinematic_key(robot: RobotModel, kind: str) -> tuple:
    """Cache key of lambda_max: URDF hash, frames, joints, kind and a kinematic fingerprint."""
    model = robot.pin_model
    urdf_hash = hashlib.sha256(robot.urdf_xml.encode("utf-8")).hexdigest() if robot.urdf_xml else None
    parts = [np.asarray(model.jointPlacements[j].homogeneous).ravel() for j in range(1, model.njoints)]
    parts.append(np.asarray(model.frames[robot.tool_frame_id].placement.homogeneous).ravel())
    parts += [robot.limits.lower, robot.limits.upper]
    fingerprint = hashlib.sha256(np.round(np.concatenate(parts), 12).tobytes()).hexdigest()
    return (urdf_hash, robot.base_frame, robot.tool_frame, tuple(robot.joint_names), kind, fingerprint)


#: Settings of :func:`estimate_lambda_max` used by :class:`ManipulabilityModel` (part of the cache key).
_ESTIMATE_SETTINGS = {"n_samples": 2000, "seed": 0, "n_starts": 6}


def lambda_max_key(robot: RobotModel, kind: str = "full") -> str:
    """A hex digest that identifies the lambda_max estimate of ``robot`` and ``kind``.

    It covers what the estimate depends on: the URDF text (hash), base and tool frames,
    planned joints, kind, joint placements and position limits, and the estimator's
    settings. Two robots with the same key have the same estimate.
    """
    if kind not in KINDS:
        raise InvalidInputError("kind", kind, f"must be one of {KINDS}")
    parts = repr((_kinematic_key(robot, kind), sorted(_ESTIMATE_SETTINGS.items())))
    return hashlib.sha256(parts.encode("utf-8")).hexdigest()


def remember_lambda_max(robot: RobotModel, kind: str, lambda_max: float, q_max: np.ndarray) -> None:
    """Put a known estimate (e.g. read from a cache at the edge) into this process's cache, so that
    :class:`ManipulabilityModel` objects built without ``lambda_max`` use it."""
    lam = check_positive("lambda_max", lambda_max)
    q = np.array(q_max, dtype=float).reshape(-1)
    if q.size != robot.n_dof or not np.all(np.isfinite(q)):
        raise InvalidInputError("q_max", q_max, f"must be {robot.n_dof} finite joint positions (rad)")
    q.setflags(write=False)
    _LAMBDA_MAX_CACHE[_kinematic_key(robot, kind)] = (lam, q)


def clear_lambda_max_cache() -> None:
    """Forget every cached lambda_max estimate (e.g. in tests)."""
    _LAMBDA_MAX_CACHE.clear()
