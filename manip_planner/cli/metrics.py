"""Trajectory quality figures used by the experiments and benchmarks."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..results import PlanResult

__all__ = ["TrajectoryMetrics", "metrics_of", "NEARLY_SINGULAR_FRACTION"]

#: A state counts as nearly singular when lambda < this fraction of lambda_max.
NEARLY_SINGULAR_FRACTION = 0.05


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


def metrics_of(result: PlanResult, velocity_limits: np.ndarray, start_q: np.ndarray) -> TrajectoryMetrics:
    """Compute :class:`TrajectoryMetrics` of ``result``."""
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
    )
