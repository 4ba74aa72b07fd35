"""Trajectory quality figures used by the experiments and benchmarks."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.results import PlanResult
from manip_planner.trajectory.limit_check import LimitViolation, check_limits

__all__ = [
    "TrajectoryMetrics",
    "metrics_of",
    "NEARLY_SINGULAR_FRACTION",
    "SampleCheck",
    "check_samples",
    "first_self_collision",
    "hermite_accelerations",
]

#: A state counts as nearly singular when lambda < this fraction of lambda_max.
NEARLY_SINGULAR_FRACTION = 0.05


@dataclass(frozen=True)
class SampleCheck:
    """The checks of one sampled trajectory.

    Attributes
    ----------
    violation : LimitViolation or None
        First limit violation found by the core limit check; None when within limits.
    self_collision : str or None
        The first self-collision found by the mesh check ("link_a-link_b at t = ... s"); None when free.
    max_speed_ratio, max_acceleration_ratio : float
        Largest |qd| / v_max and |qdd| / a_max over the samples and the Hermite curve between them.
    """

    violation: Optional[LimitViolation]
    self_collision: Optional[str]
    max_speed_ratio: float
    max_acceleration_ratio: float

    @property
    def within_limits(self) -> bool:
        """No position, speed or acceleration limit exceeded."""
        return self.violation is None

    @property
    def collision_free(self) -> bool:
        """No self-collision on the samples."""
        return self.self_collision is None

    def kind(self, kind: str) -> bool:
        """True when the violation found is of ``kind`` ("position", "velocity", "acceleration")."""
        return self.violation is not None and self.violation.kind == kind


def hermite_accelerations(times: np.ndarray, positions: np.ndarray, velocities: np.ndarray) -> np.ndarray:
    """Largest |acceleration| of the cubic Hermite curve on each interval, shape (K - 1, n), rad/s^2.

    The acceleration of a cubic is linear on the interval, so its extremes are at the ends:
    ``a(0) = (6 dq - 4 h v0 - 2 h v1) / h^2`` and ``a(h) = (-6 dq + 2 h v0 + 4 h v1) / h^2``.
    """
    h = np.diff(times)[:, None]
    dq = np.diff(positions, axis=0)
    v0, v1 = velocities[:-1], velocities[1:]
    a0 = (6 * dq - 4 * h * v0 - 2 * h * v1) / h**2
    a1 = (-6 * dq + 2 * h * v0 + 4 * h * v1) / h**2
    return np.maximum(np.abs(a0), np.abs(a1))


def first_self_collision(mesh, times, positions) -> Optional[str]:
    """The first sample whose meshes touch (coal's collision test), as "link_a-link_b at t = ... s"; or None.

    Parameters
    ----------
    mesh : MeshCollisionChecker
    times : array_like
        Shape (K,), s.
    positions : array_like
        Shape (K, n), rad.
    """
    for t, q in zip(np.asarray(times, dtype=float), np.asarray(positions, dtype=float)):
        if mesh.in_collision(q):
            d, (a, b) = mesh.min_distance(q)
            return f"{a}-{b} at t = {t:.3f} s (mesh distance {d:.4f} m)"
    return None


def check_samples(robot: RobotModel, limits, times, positions, velocities, accelerations=None, mesh=None):
    """Check a sampled trajectory: the core limit check and, with ``mesh``, the self-collision check.

    Parameters
    ----------
    robot : RobotModel
    limits : JointLimits
        The limits to hold (position, speed, acceleration).
    times : np.ndarray
        Shape (K,), s.
    positions, velocities : np.ndarray
        Shape (K, n), rad and rad/s.
    accelerations : np.ndarray, optional
        Shape (K, n), rad/s^2, when the trajectory has them at the samples.
    mesh : MeshCollisionChecker, optional
        The independent mesh check (:mod:`manip_planner.cli.mesh_check`); None = not checked.

    Returns
    -------
    SampleCheck
    """
    times = np.asarray(times, dtype=float)
    positions = np.asarray(positions, dtype=float)
    velocities = np.asarray(velocities, dtype=float)
    violation = check_limits(limits, robot.joint_names, times, positions, velocities, accelerations)
    v_max = np.asarray(limits.max_velocity, dtype=float)
    a_max = np.asarray(limits.max_acceleration, dtype=float)
    speed = float(np.max(np.abs(velocities) / v_max))
    acc = hermite_accelerations(times, positions, velocities) if len(times) > 1 else np.zeros((1, robot.n_dof))
    if accelerations is not None:
        acc = np.vstack([acc, np.abs(np.asarray(accelerations, dtype=float))])
    with np.errstate(divide="ignore", invalid="ignore"):
        acc_ratio = float(np.max(np.where(np.isfinite(a_max), acc / a_max, 0.0)))
    collision = None if mesh is None else first_self_collision(mesh, times, positions)
    return SampleCheck(
        violation=violation, self_collision=collision, max_speed_ratio=speed, max_acceleration_ratio=acc_ratio
    )


@dataclass(frozen=True)
class TrajectoryMetrics:
    """Quality of one planned trajectory (all from its dense samples).

    Attributes
    ----------
    mean_lambda, final_lambda : float
        Time-mean and final manipulability.
    min_lambda_after : float
        Minimum manipulability over t >= 0.2 T.
    singular_fraction : float
        Fraction of time with lambda < NEARLY_SINGULAR_FRACTION * lambda_max.
    goal_error_m : float
    max_speed_ratio : float
        Largest |qd_j| / URDF velocity limit_j over the samples (<= 1 is executable).
    max_speed : float
        Largest |qd_j| over the samples, rad/s.
    min_clearance_m : float or None
    solve_time_s, total_time_s : float
    status : str
    start_error : float
        Largest deviation of the first sample from the requested start, rad.
    max_acceleration_ratio : float
        Largest |qdd_j| / acceleration limit_j of the samples' Hermite curve (nan without ``limits``).
    limit_check : str
        "within", or the kind of limit the core limit check finds exceeded ("" without ``limits``).
    """

    mean_lambda: float
    final_lambda: float
    min_lambda_after: float
    singular_fraction: float
    goal_error_m: float
    max_speed_ratio: float
    max_speed: float
    min_clearance_m: Optional[float]
    solve_time_s: float
    total_time_s: float
    status: str
    start_error: float
    max_acceleration_ratio: float = float("nan")
    limit_check: str = ""


def metrics_of(result: PlanResult, velocity_limits: np.ndarray, start_q: np.ndarray, limits=None) -> TrajectoryMetrics:
    """Compute :class:`TrajectoryMetrics` of ``result``; with ``limits`` (JointLimits) also the
    acceleration ratio and the core limit check of the samples."""
    s = result.sampled
    lam = s.manipulability
    T = s.times[-1] - s.times[0]
    after = s.times >= s.times[0] + 0.2 * T
    singular = lam < NEARLY_SINGULAR_FRACTION * result.lambda_max
    dt = np.diff(s.times)
    frac = float(np.sum(dt * singular[:-1]) / T) if T > 0 else float(singular[0])
    speeds = np.abs(s.velocities)
    return TrajectoryMetrics(
        mean_lambda=result.mean_manipulability,
        final_lambda=result.final_manipulability,
        min_lambda_after=float(lam[after].min()),
        singular_fraction=frac,
        goal_error_m=result.goal_error_m,
        max_speed_ratio=float(np.max(speeds / velocity_limits[None, :])),
        max_speed=float(speeds.max()),
        min_clearance_m=result.min_clearance_m,
        solve_time_s=result.solve_time_s,
        total_time_s=result.total_time_s,
        status=result.status.value,
        start_error=float(np.max(np.abs(s.positions[0] - start_q))),
        **_limit_figures(result, limits),
    )


def _limit_figures(result: PlanResult, limits) -> dict:
    if limits is None:
        return {}
    s = result.sampled
    names = result.trajectory.joint_names
    violation = check_limits(limits, names, s.times, s.positions, s.velocities)
    a_max = np.asarray(limits.max_acceleration, dtype=float)
    acc = hermite_accelerations(s.times, s.positions, s.velocities) if len(s.times) > 1 else np.zeros((1, len(names)))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = float(np.max(np.where(np.isfinite(a_max), acc / a_max, 0.0)))
    return {
        "max_acceleration_ratio": ratio,
        "limit_check": "within" if violation is None else f"{violation.kind} exceeded",
    }
