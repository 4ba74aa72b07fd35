"""Planner configuration: frozen dataclasses with units, validated once at construction.

The ROS adapter layer (``msg_adapters.params``) and the CLI build these from ROS
parameters or YAML; the math core only ever sees validated instances.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Tuple

from manip_planner.exceptions import InvalidInputError
from manip_planner.validation import check_positive

__all__ = ["PlannerConfig", "SOLVERS"]

SOLVERS = ("lm", "gn", "dogleg", "gtsam_lm")
MANIPULABILITY_KINDS = ("full", "translation")


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of one planning problem (METHOD.md section 5).

    Attributes
    ----------
    n_support : int
        Number of support intervals N (N + 1 support states). Default 10.
    n_interp : int
        GP-interpolated states per interval where singularity and collision costs are
        also evaluated. Default 4.
    duration : float
        Trajectory duration T, s. Default 2.0.
    qc : float
        Power-spectral density of the white-noise acceleration, Q_c = qc * I,
        (rad/s^2)^2 * s. Default 1e3 (the paper's value).
    sigma_singularity : float
        Final standard deviation sigma_S of the singularity residual ln(lambda_max/lambda)
        (dimensionless). Default 0.01 (Sigma_S = 1e-4).
    singularity_continuation : tuple of float
        sigma_S values solved in turn, each stage warm-started from the last, ending
        with ``sigma_singularity``. Default (1.0, 0.1). With ``solver="lm"`` the stages
        before the last are a short warm-up (see :mod:`manip_planner.solvers.batch`); ``()``
        solves the final stage directly.
    singularity_huber : float
        Threshold on h = ln(lambda_max/lambda) above which the singularity cost grows
        linearly instead of quadratically (a Huber kernel at h / sigma_S); 0 disables it.
        Default 0.3.
        Bounds the pull of states that cannot escape a singularity quickly (next to a
        nearly singular start) against the velocity limits.
    singularity_skip_intervals : int
        Singularity factors start at support state k = this value (and its interval):
        none on the pinned start, none in the first k intervals, whose states sit next to
        a possibly singular start and cannot escape it faster than the velocity limits
        allow (METHOD.md section 8). Default 2, at least 1.
    sigma_obstacle : float
        Standard deviation of the collision hinge, m. Default sqrt(1e-3).
    epsilon : float
        Collision safety distance eps of the hinge max(0, eps - d), m. Default 0.05.
    sigma_goal : float
        Standard deviation of the goal position residual, m. Default 1e-4.
    sigma_goal_orientation : float
        Standard deviation of the orientation residual, rad (used only with an
        orientation goal). Default 1e-3.
    sigma_start : float
        Standard deviation of the start prior and of a pinned measured state (rad, rad/s).
        Default 1e-6: the start is kept to about 1e-7 rad.
    sigma_end_velocity : float
        Standard deviation of the end-at-rest prior, rad/s. Default 1e-4.
    sigma_limits : float
        Standard deviation of the joint position and velocity limit hinges (rad, rad/s).
        Default 1e-2.
    sigma_acceleration_limits : float
        Standard deviation of the acceleration limit hinges, rad/s^2 (METHOD.md section 9).
        Default 0.1.
    acceleration_limit_margin : float
        Fraction of the acceleration limit kept free, in [0, 1): the hinge starts at
        (1 - margin) * limit. Covers the difference between the continuous trajectory
        and the cubic a controller interpolates through its samples across a support
        time. Default 0.02.
    feasibility_rounds : int
        Extra solves with the limit-hinge weights (and, when the goal is missed, the goal
        weight) multiplied by ``feasibility_penalty_growth`` each, warm-started, while the
        trajectory leaves a limit (METHOD.md section 10). Default 3.
    feasibility_penalty_growth : float
        Factor on the weights of each feasibility round (> 1). Default 10.
    joint_limit_margin : float
        Margin kept inside the URDF position limits, rad. Default 0.05.
    velocity_limit_margin : float
        Fraction of the URDF velocity limit kept free, in [0, 1): the hinge starts at
        (1 - margin) * limit, so that the small violations a penalty leaves stay within the
        limit. Default 0.05.
    velocity_limit_scale : float
        Velocity limit used = scale * URDF limit * (1 - margin). Default 1.0.
    manipulability : str
        ``"full"`` (6 x n twist Jacobian) or ``"translation"`` (3 x n). Default ``"full"``.
    lambda_floor : float
        Floor lambda_f of the smooth clamp lambda_eff = sqrt(lambda^2 + lambda_f^2) that
        keeps the singularity cost finite at an exact singularity. Default 1e-6.
    solver : str
        ``"lm"`` (the trajectory Levenberg-Marquardt of :mod:`manip_planner.solvers.chain_lm`, default),
        ``"gn"`` (gtsam Gauss-Newton), ``"dogleg"`` (gtsam Dogleg) or ``"gtsam_lm"`` (gtsam
        Levenberg-Marquardt).
    max_iterations : int
        Iteration limit per optimization stage (the final one; earlier continuation
        stages stop sooner, see :mod:`manip_planner.solvers.batch`). Default 30.
    relative_error_tol : float
        Relative decrease of the graph error below which a stage has converged. Default 1e-2.
    goal_tolerance : float
        Goal position error above which a plan fails with ``goal_not_reached``, m. Default 1e-3.
    goal_orientation_tolerance : float
        Goal orientation error (angle of R_goal^T R_tool) above which a plan with an
        orientation goal fails with ``goal_not_reached``, rad. Default 1e-2.
    allowed_planning_time : float
        Planning deadline of one plan, s (MoveIt's ``allowed_planning_time``), checked
        between optimizer iterations and between attempts; when it passes the plan ends
        with ``PlanStatus.TIMEOUT`` and the best trajectory so far (METHOD.md section 14).
        Default 5.0.
    self_collision : bool
        Self-collision hinges between capsules of non-adjacent links (METHOD.md section 15)
        and the ``self_collision`` check of the result. Default True.
    self_collision_margin : float
        Safety distance eps_self of the self-collision hinge max(0, eps_self - d), m
        (the capsules already bound the collision meshes, +2 mm). Default 0.01.
    initializations : int
        Singularity-aware solves of a position goal from different end configurations
        (METHOD.md section 19): the ascended IK solution nearest the start, then up to
        ``initializations - 1`` other IK branches, most manipulable first; the ok plan with
        the highest time-mean manipulability is returned, every solve is an attempt.
        1 disables the search. Default 2.
    initialization_seeds : int
        IK seeds of the search for other end configurations. Default 16 (each screened with a
        short ascent, METHOD.md section 26).
    initialization_gain : float
        Another end configuration is solved only when the mean manipulability on its
        straight initial line is at least this multiple of the nearest one's (>= 1).
        Default 1.25.
    initialization_search_below : float
        Other end configurations are searched only when the first plan failed or its
        time-mean manipulability is below this fraction of lambda_max, in (0, 1]; 1 searches
        always. Default 0.7.
    initialization_search_end_below : float
        ... or when the manipulability of the first plan's initial end configuration (the
        ascended IK solution nearest the start) is below this fraction of lambda_max, in
        (0, 1]: that IK branch then holds the plan's end back, whatever its time-mean
        (METHOD.md section 26). Default 0.8.
    """

    n_support: int = 10
    n_interp: int = 4
    duration: float = 2.0
    qc: float = 1e3
    sigma_singularity: float = 0.01
    singularity_continuation: Tuple[float, ...] = (1.0, 0.1)
    singularity_huber: float = 0.3
    singularity_skip_intervals: int = 2
    sigma_obstacle: float = math.sqrt(1e-3)
    epsilon: float = 0.05
    sigma_goal: float = 1e-4
    sigma_goal_orientation: float = 1e-3
    sigma_start: float = 1e-6
    sigma_end_velocity: float = 1e-4
    sigma_limits: float = 1e-2
    sigma_acceleration_limits: float = 0.1
    acceleration_limit_margin: float = 0.02
    feasibility_rounds: int = 3
    feasibility_penalty_growth: float = 10.0
    joint_limit_margin: float = 0.05
    velocity_limit_margin: float = 0.05
    velocity_limit_scale: float = 1.0
    manipulability: str = "full"
    lambda_floor: float = 1e-6
    solver: str = "lm"
    max_iterations: int = 30
    relative_error_tol: float = 1e-2
    goal_tolerance: float = 1e-3
    goal_orientation_tolerance: float = 1e-2
    allowed_planning_time: float = 5.0
    self_collision: bool = True
    self_collision_margin: float = 0.01
    initializations: int = 2
    initialization_seeds: int = 16
    initialization_gain: float = 1.25
    initialization_search_below: float = 0.7
    initialization_search_end_below: float = 0.8

    def __post_init__(self):
        for name in (
            "n_support",
            "n_interp",
            "max_iterations",
            "singularity_skip_intervals",
            "feasibility_rounds",
            "initializations",
            "initialization_seeds",
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                if isinstance(value, float) and value.is_integer():
                    object.__setattr__(self, name, int(value))
                else:
                    raise InvalidInputError(name, value, "must be an integer")
        if self.n_support < 1:
            raise InvalidInputError("n_support", self.n_support, "must be >= 1")
        if not 1 <= self.singularity_skip_intervals <= self.n_support:
            raise InvalidInputError(
                "singularity_skip_intervals",
                self.singularity_skip_intervals,
                f"must be in [1, n_support={self.n_support}]",
            )
        if self.n_interp < 0:
            raise InvalidInputError("n_interp", self.n_interp, "must be >= 0")
        if self.max_iterations < 1:
            raise InvalidInputError("max_iterations", self.max_iterations, "must be >= 1")
        if self.initializations < 1:
            raise InvalidInputError("initializations", self.initializations, "must be >= 1")
        if self.initialization_seeds < 0:
            raise InvalidInputError("initialization_seeds", self.initialization_seeds, "must be >= 0")
        gain = check_positive("initialization_gain", self.initialization_gain)
        if gain < 1.0:
            raise InvalidInputError("initialization_gain", gain, "must be >= 1")
        object.__setattr__(self, "initialization_gain", gain)
        below = check_positive("initialization_search_below", self.initialization_search_below)
        if below > 1.0:
            raise InvalidInputError("initialization_search_below", below, "must be in (0, 1]")
        object.__setattr__(self, "initialization_search_below", below)
        end_below = check_positive("initialization_search_end_below", self.initialization_search_end_below)
        if end_below > 1.0:
            raise InvalidInputError("initialization_search_end_below", end_below, "must be in (0, 1]")
        object.__setattr__(self, "initialization_search_end_below", end_below)
        if self.feasibility_rounds < 0:
            raise InvalidInputError("feasibility_rounds", self.feasibility_rounds, "must be >= 0")
        for name in (
            "duration",
            "qc",
            "sigma_singularity",
            "sigma_obstacle",
            "sigma_goal",
            "sigma_goal_orientation",
            "sigma_start",
            "sigma_end_velocity",
            "sigma_limits",
            "sigma_acceleration_limits",
            "lambda_floor",
            "relative_error_tol",
            "goal_tolerance",
            "goal_orientation_tolerance",
            "velocity_limit_scale",
            "allowed_planning_time",
        ):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        if not isinstance(self.self_collision, bool):
            raise InvalidInputError("self_collision", self.self_collision, "must be true or false")
        for name in ("epsilon", "joint_limit_margin", "singularity_huber", "self_collision_margin"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name), allow_zero=True))
        for name in ("velocity_limit_margin", "acceleration_limit_margin"):
            m = check_positive(name, getattr(self, name), allow_zero=True)
            if m >= 1.0:
                raise InvalidInputError(name, m, "must be in [0, 1)")
            object.__setattr__(self, name, m)
        growth = check_positive("feasibility_penalty_growth", self.feasibility_penalty_growth)
        if growth <= 1.0:
            raise InvalidInputError("feasibility_penalty_growth", growth, "must be > 1")
        object.__setattr__(self, "feasibility_penalty_growth", growth)
        try:
            cont = tuple(float(v) for v in self.singularity_continuation)
        except (TypeError, ValueError):
            raise InvalidInputError(
                "singularity_continuation", self.singularity_continuation, "must be a sequence of numbers"
            ) from None
        for v in cont:
            check_positive("singularity_continuation", v)
        object.__setattr__(self, "singularity_continuation", cont)
        if self.solver not in SOLVERS:
            raise InvalidInputError("solver", self.solver, f"must be one of {SOLVERS}")
        if self.manipulability not in MANIPULABILITY_KINDS:
            raise InvalidInputError("manipulability", self.manipulability, f"must be one of {MANIPULABILITY_KINDS}")

    @property
    def dt(self) -> float:
        """Support interval Delta t = T / N, s."""
        return self.duration / self.n_support

    def singularity_stages(self) -> Tuple[float, ...]:
        """The continuation schedule of sigma_S: stages larger than the final one, then it."""
        return tuple(s for s in self.singularity_continuation if s > self.sigma_singularity) + (self.sigma_singularity,)

    def with_changes(self, **changes) -> PlannerConfig:
        """A validated copy with some fields changed; unknown names raise InvalidInputError."""
        known = {f.name for f in fields(self)}
        for name in changes:
            if name not in known:
                raise InvalidInputError(name, changes[name], f"unknown planner setting; known: {sorted(known)}")
        return replace(self, **changes)

    @classmethod
    def from_dict(cls, values: dict) -> PlannerConfig:
        """Build from a plain mapping (YAML, ROS parameters); unknown keys raise InvalidInputError."""
        return cls().with_changes(**dict(values))
