"""Planner outcomes: a status enum and a result object (never a silent None)."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any, Dict, Optional, Tuple

from manip_planner.trajectory.curve import SampledTrajectory, Trajectory

__all__ = ["PlanStatus", "PlanResult", "Attempt"]


class PlanStatus(str, enum.Enum):
    """Outcome of a solve. ``CONVERGED`` and ``ITERATION_LIMIT`` (goal reached, no
    collision, within the URDF limits, but the error still decreasing) are successes;
    the rest are failures. ``LIMIT_VIOLATION``: a sample exceeds a URDF joint position or
    velocity limit, so the trajectory is not executable. ``TIMEOUT``: the planning deadline
    (``allowed_planning_time``) passed; the result holds the best trajectory so far, not
    a usable plan. ``SELF_COLLISION``: two non-adjacent links' capsules touch on a sample
    of the trajectory."""

    CONVERGED = "converged"
    ITERATION_LIMIT = "iteration_limit"
    DIVERGED = "diverged"
    GOAL_NOT_REACHED = "goal_not_reached"
    IN_COLLISION = "in_collision"
    LIMIT_VIOLATION = "limit_violation"
    TIMEOUT = "timeout"
    SELF_COLLISION = "self_collision"

    @property
    def success(self) -> bool:
        """True for a usable trajectory."""
        return self in (PlanStatus.CONVERGED, PlanStatus.ITERATION_LIMIT)


@dataclass(frozen=True)
class Attempt:
    """One solve of a plan (METHOD.md section 12): a fallback, a duration try, a feasibility round.

    Attributes
    ----------
    name : str
        What was tried, e.g. ``"singularity-aware"``, ``"warm start from GPMP2"``,
        ``"duration 1.234 s"``.
    status : PlanStatus
        Outcome of that attempt alone.
    mean_manipulability : float
        Time-mean manipulability of its trajectory (dimensionless).
    iterations : int
        Optimizer iterations it took.
    solve_time_s : float
        Its wall time, s.
    duration : float
        Its trajectory duration, s.
    """

    name: str
    status: PlanStatus
    mean_manipulability: float
    iterations: int
    solve_time_s: float
    duration: float = float("nan")


@dataclass(frozen=True)
class PlanResult:
    """What a plan produced and how.

    Attributes
    ----------
    status : PlanStatus
    message : str
        Human-readable summary (what failed, with values).
    trajectory : Trajectory
        The optimized support states (also returned on failure, for inspection).
    sampled : SampledTrajectory
        The trajectory sampled at the requested rate, with manipulability per sample.
    iterations : int
        Optimizer iterations over all continuation stages (or iSAM2 updates).
    final_error : float
        Total factor-graph error 0.5 * sum ||whitened residual||^2 at the solution.
    error_by_factor : dict
        Graph error split by factor type ("gp_prior", "start", "goal", "end_velocity",
        "singularity", "collision", "limits", "fixed_state").
    solve_time_s : float
        Wall time of the optimization, s.
    init_time_s : float
        Wall time of validation, IK initialization and graph construction, s.
    goal_error_m : float
        Distance of the final tool position from the goal, m.
    min_clearance_m : float or None
        Minimum signed distance of the arm to obstacles along the densely sampled
        trajectory, m; None without obstacles.
    lambda_max : float
        The robot's largest manipulability, used to normalize.
    mean_manipulability, final_manipulability, min_manipulability : float
        Time-mean, last and minimum manipulability of the sampled trajectory.
    method : str
        "batch-<solver>" or "isam2".
    min_self_clearance_m : float or None
        Minimum signed distance between checked link capsules along the samples, m
        (the ``self_collision`` check); None when self-collision is off.
    attempts : tuple of Attempt
        Every solve that led to this result, in order (the chosen one included).
    duration : float
        Duration of the returned trajectory, s (the chosen one for ``duration = 0``).
    graph : TrajectoryGraph or None
        The factor graph whose solution the trajectory is (with the weights of its last
        feasibility round), for incremental replanning; None when not kept.
    """

    status: PlanStatus
    message: str
    trajectory: Trajectory
    sampled: SampledTrajectory
    iterations: int
    final_error: float
    error_by_factor: Dict[str, float]
    solve_time_s: float
    init_time_s: float
    goal_error_m: float
    min_clearance_m: Optional[float]
    lambda_max: float
    mean_manipulability: float
    final_manipulability: float
    min_manipulability: float
    method: str = "batch-lm"
    extras: Dict[str, float] = field(default_factory=dict)
    attempts: Tuple[Attempt, ...] = ()
    duration: float = float("nan")
    graph: Optional[Any] = field(default=None, repr=False, compare=False)
    min_self_clearance_m: Optional[float] = None

    @property
    def success(self) -> bool:
        """True when the trajectory is usable (see :class:`PlanStatus`)."""
        return self.status.success

    @property
    def total_time_s(self) -> float:
        """init_time_s + solve_time_s."""
        return self.init_time_s + self.solve_time_s
