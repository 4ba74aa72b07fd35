"""The planning request: start state, Cartesian goal and per-request options."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from manip_planner.exceptions import InvalidInputError
from manip_planner.validation import check_positive, check_vector

__all__ = ["PlanRequest"]


@dataclass(frozen=True)
class PlanRequest:
    """One planning problem (METHOD.md section 5).

    Attributes
    ----------
    start_q : np.ndarray
        Shape (n,). Start configuration, rad, in the robot's joint order.
    goal_position : np.ndarray
        Shape (3,). Goal of the tool origin in the robot's base frame, m.
    start_qd : np.ndarray, optional
        Shape (n,). Start joint velocity, rad/s; default zeros.
    goal_rotation : np.ndarray, optional
        Shape (3, 3). Optional goal orientation of the tool in the base frame.
    duration : float, optional
        Trajectory duration, s; None uses the planner configuration's; ``0.0`` asks for
        the shortest duration at which the plan meets every limit (METHOD.md section 13).
    use_singularity : bool
        Add the singularity-avoidance factors (False gives plain GPMP2).
    allowed_planning_time : float, optional
        Planning deadline, s (> 0); None uses ``PlannerConfig.allowed_planning_time``
        (METHOD.md section 14).
    velocity_scaling, acceleration_scaling : float, optional
        Scaling of the joint velocity and acceleration limits for this request, in
        (0, 1] (MoveIt's ``max_velocity_scaling_factor``); None keeps the limits'
        defaults (``JointLimits.velocity_scaling``, ``acceleration_scaling``).
    """

    start_q: np.ndarray
    goal_position: np.ndarray
    start_qd: Optional[np.ndarray] = None
    goal_rotation: Optional[np.ndarray] = None
    duration: Optional[float] = None
    use_singularity: bool = True
    allowed_planning_time: Optional[float] = None
    velocity_scaling: Optional[float] = None
    acceleration_scaling: Optional[float] = None

    def __post_init__(self):
        try:
            size = np.asarray(self.start_q, dtype=float).size
        except (TypeError, ValueError):
            raise InvalidInputError("start_q", self.start_q, "not a numeric vector") from None
        if size == 0:
            raise InvalidInputError("start_q", self.start_q, "is empty")
        object.__setattr__(self, "start_q", check_vector("start_q", self.start_q, size))
        object.__setattr__(self, "goal_position", check_vector("goal_position", self.goal_position, 3))
        n = self.start_q.size
        qd = np.zeros(n) if self.start_qd is None else check_vector("start_qd", self.start_qd, n)
        object.__setattr__(self, "start_qd", qd)
        if self.goal_rotation is not None:
            R = np.asarray(self.goal_rotation, dtype=float)
            if R.shape != (3, 3) or not np.all(np.isfinite(R)):
                raise InvalidInputError("goal_rotation", self.goal_rotation, "must be a finite 3x3 matrix")
            if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
                raise InvalidInputError("goal_rotation", R.tolist(), "must be a rotation matrix")
            object.__setattr__(self, "goal_rotation", R)
        if self.duration is not None:
            try:
                d = float(self.duration)
            except (TypeError, ValueError):
                raise InvalidInputError("duration", self.duration, "must be a number of seconds") from None
            if not np.isfinite(d) or d < 0:
                raise InvalidInputError("duration", self.duration, "must be finite and >= 0 s (0 = shortest feasible)")
            object.__setattr__(self, "duration", d)
        object.__setattr__(self, "use_singularity", bool(self.use_singularity))
        if self.allowed_planning_time is not None:
            object.__setattr__(
                self, "allowed_planning_time", check_positive("allowed_planning_time", self.allowed_planning_time)
            )
        for name in ("velocity_scaling", "acceleration_scaling"):
            value = getattr(self, name)
            if value is None:
                continue
            v = check_positive(name, value)
            if v > 1.0:
                raise InvalidInputError(name, value, "must be in (0, 1]")
            object.__setattr__(self, name, v)

    @property
    def auto_duration(self) -> bool:
        """True when the request asks for the shortest feasible duration (``duration == 0``)."""
        return self.duration == 0.0

    @property
    def start_state(self) -> np.ndarray:
        """x_0 = [start_q; start_qd], shape (2n,)."""
        return np.concatenate([self.start_q, self.start_qd])
