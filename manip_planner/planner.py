"""The planner facade: validate a request, initialize, solve, and report a result.

Example
-------
>>> from manip_planner.kinematics.robot_model import RobotModel
>>> from manip_planner.planner import Planner
>>> from manip_planner.problem import PlanRequest
>>> planner = Planner(RobotModel.ur10())
>>> result = planner.plan(PlanRequest(start_q=[0, -1.2, 0.001, -1.2, 0.001, 0],
...                                   goal_position=[0.6, -0.6, 0.5]))
>>> result.status, result.mean_manipulability  # doctest: +SKIP
"""

from __future__ import annotations

import threading
import time
from typing import Optional, Sequence, Tuple

import numpy as np

from manip_planner.collision.capsules import LinkCapsule, derive_link_capsules
from manip_planner.collision.self_collision import SelfCollisionChecker
from manip_planner.collision.start_contact import LinkMeshDistance, decide_start, self_clearance_along
from manip_planner.config import PlannerConfig
from manip_planner.exceptions import (
    InfeasibleDurationError,
    InvalidInputError,
    StartInCollisionError,
    StartOutOfLimitsError,
)
from manip_planner.kinematics.ik import check_goal_reachable, solve_position_ik
from manip_planner.kinematics.manipulability import ManipulabilityModel
from manip_planner.kinematics.robot_model import JointLimits, RobotModel
from manip_planner.problem import PlanRequest
from manip_planner.results import Attempt, PlanResult, PlanStatus
from manip_planner.solvers import progress
from manip_planner.solvers.attempts import boundary_violation, plan_problem
from manip_planner.solvers.batch import SolveOutcome
from manip_planner.solvers.graph import FactorBuilder, GraphSpec, straight_line_values, values_to_states
from manip_planner.trajectory.curve import SampledTrajectory, Trajectory
from manip_planner.trajectory.duration import minimum_duration
from manip_planner.trajectory.initialization import manipulability_ascent
from manip_planner.trajectory.limit_check import LIMIT_TOLERANCE, check_limits, check_trajectory_limits

__all__ = ["Planner", "PreparedProblem", "LIMIT_TOLERANCE"]


class PreparedProblem:
    """A validated request with its initialization (what a solve starts from).

    Attributes
    ----------
    request : PlanRequest
    spec : GraphSpec
    initial : gtsam.Values
        The straight-line initialization.
    q_ik : np.ndarray
        Shape (n,): the IK solution used as the initial end configuration, rad (for
        singularity-aware requests with a position goal, moved towards higher
        manipulability by :func:`~manip_planner.trajectory.initialization.manipulability_ascent`).
    init_time_s : float
        Wall time of validation and IK, s.
    limits : JointLimits
        The limits of this request (the robot's, with the request's scaling factors).
    minimum_duration : float
        Lower bound of the feasible durations (:func:`~manip_planner.trajectory.duration.minimum_duration`), s.
    q_ik_plain : np.ndarray
        Shape (n,): the IK solution itself (before the manipulability ascent), rad: the
        end of the plain GPMP2 initialization.
    start_contacts : StartContacts or None
        Link pairs whose capsules overlap at the start while their meshes are apart
        (:func:`~manip_planner.collision.start_contact.decide_start`, METHOD.md section 26).
    """

    def __init__(
        self,
        request,
        spec,
        initial,
        q_ik,
        init_time_s,
        limits=None,
        minimum_duration=0.0,
        q_ik_plain=None,
        start_contacts=None,
    ):
        self.request = request
        self.start_contacts = start_contacts
        self.q_ik_plain = q_ik if q_ik_plain is None else q_ik_plain
        self.spec = spec
        self.initial = initial
        self.q_ik = q_ik
        self.init_time_s = init_time_s
        self.limits = limits
        self.minimum_duration = minimum_duration


class Planner:
    """Singularity-aware GP trajectory planner for one robot.

    Parameters
    ----------
    robot : RobotModel
    config : PlannerConfig, optional
    obstacles : sequence of Box, Sphere or Cylinder, optional
        Static obstacles in the base frame.
    capsules : sequence of LinkCapsule, optional
        The arm's collision shapes; derived from the URDF when omitted.
    lambda_max : float, optional
        The robot's largest manipulability; estimated (once per model, cached) when omitted.
    srdf_xml : str, optional
        SRDF text (MoveIt's ``robot_description_semantic``, not a path) whose
        ``disable_collisions`` pairs are not checked for self-collision; without it, see
        :func:`~manip_planner.collision.self_collision.self_collision_pairs`.
    collision_meshes : pinocchio.GeometryModel, optional
        The robot's collision geometry (loaded by the caller, e.g.
        :func:`manip_planner.io.collision_meshes.load_collision_meshes`). With it, a start
        whose capsules overlap while the meshes are apart is planned instead of refused
        (METHOD.md section 26).
    self_collision_pairs : sequence of (int, int), optional
        The checked self-collision pairs, indices into
        ``self_collision_shapes(robot, capsules, fitted_capsules)``, when already known (the selection of
        :func:`~manip_planner.collision.self_collision.self_collision_pairs` for these
        arguments, e.g. kept across processes by
        :func:`~manip_planner.io.self_collision_cache.load_or_select_pairs`); selected when omitted.
    fitted_capsules : mapping, optional
        ``link -> ((p0, p1, radius), ...)``: capsules fitted to the robot's meshes (e.g.
        :func:`~manip_planner.io.mesh_capsules.default_fitted_capsules`), for the
        self-collision shapes of links fixed to the base, which ``capsules`` (the moving
        links) do not hold (METHOD.md section 28).

    Notes
    -----
    A planner is safe to share between threads: :meth:`plan` serializes on an
    internal lock (the factors hold pinocchio work buffers).
    """

    def __init__(
        self,
        robot: RobotModel,
        config: Optional[PlannerConfig] = None,
        obstacles: Sequence = (),
        capsules: Optional[Sequence[LinkCapsule]] = None,
        lambda_max: Optional[float] = None,
        srdf_xml: Optional[str] = None,
        collision_meshes=None,
        self_collision_pairs: Optional[Sequence[Tuple[int, int]]] = None,
        fitted_capsules=None,
    ):
        if not isinstance(robot, RobotModel):
            raise InvalidInputError("robot", robot, "must be a RobotModel")
        self.robot = robot
        self.config = config if config is not None else PlannerConfig()
        if not isinstance(self.config, PlannerConfig):
            raise InvalidInputError("config", config, "must be a PlannerConfig")
        self.obstacles = tuple(obstacles)
        self.capsules = tuple(capsules) if capsules is not None else derive_link_capsules(robot)
        self.manipulability = ManipulabilityModel(
            robot, kind=self.config.manipulability, lambda_floor=self.config.lambda_floor, lambda_max=lambda_max
        )
        self.lambda_max = float(self.manipulability.lambda_max)
        self.checker = None
        if self.obstacles:
            from manip_planner.collision.arm import ArmCollisionChecker  # only with obstacles

            self.checker = ArmCollisionChecker(robot, self.capsules, self.obstacles)
        self.srdf_xml = srdf_xml
        self.fitted_capsules = fitted_capsules
        self.self_checker = (
            SelfCollisionChecker.for_robot(
                robot, capsules, srdf_xml, pairs=self_collision_pairs, fitted=fitted_capsules
            )
            if self.config.self_collision
            else None
        )
        self.builder = FactorBuilder(robot, self.config, self.manipulability, self.checker, self.self_checker)
        self.collision_meshes = collision_meshes
        self.mesh_distance = LinkMeshDistance(robot, collision_meshes) if collision_meshes is not None else None
        self._data = robot.create_data()
        self._lock = threading.RLock()

    # ------------------------------------------------------------------ variants
    def with_config(self, config: PlannerConfig) -> Planner:
        """A planner with another configuration (shares the robot, shapes and lambda_max)."""
        lam = self.lambda_max if config.manipulability == self.config.manipulability else None
        return self._variant(config=config, lambda_max=lam)

    def with_obstacles(self, obstacles: Sequence) -> Planner:
        """A planner with another obstacle set."""
        return self._variant(obstacles=obstacles)

    def with_collision_meshes(self, collision_meshes) -> Planner:
        """A planner with the robot's collision geometry (``pinocchio.GeometryModel``), everything else kept."""
        return self._variant(collision_meshes=collision_meshes)

    def _variant(self, **changes) -> Planner:
        """This planner rebuilt with ``changes`` to its constructor arguments; the selected
        self-collision pairs are kept (same robot, shapes and SRDF)."""
        arguments = dict(
            config=self.config,
            obstacles=self.obstacles,
            capsules=self.capsules,
            lambda_max=self.lambda_max,
            srdf_xml=self.srdf_xml,
            collision_meshes=self.collision_meshes,
            self_collision_pairs=self.self_checker.pairs if self.self_checker is not None else None,
            fitted_capsules=self.fitted_capsules,
        )
        arguments.update(changes)
        return Planner(self.robot, **arguments)

    # ------------------------------------------------------------------ planning
    def prepare(self, request: PlanRequest) -> PreparedProblem:
        """Validate ``request`` and compute the straight-line initialization.

        Raises
        ------
        InvalidInputError
            Wrong start length, start outside the joint limits.
        InfeasibleDurationError
            A requested duration shorter than the joint limits allow.
        UnreachableGoalError
            Goal beyond the arm's reach.
        StartInCollisionError
            The start configuration penetrates an obstacle.
        StartInSelfCollisionError
            Two checked links' capsules overlap at the start configuration (and, when the
            planner has collision meshes, their meshes touch too).
        """
        t0 = time.perf_counter()
        progress.check_stop("validation")
        if not isinstance(request, PlanRequest):
            raise InvalidInputError("request", request, "must be a PlanRequest")
        robot = self.robot
        q0 = request.start_q
        if q0.size != robot.n_dof:
            raise InvalidInputError(
                "start_q", q0.tolist(), f"expected {robot.n_dof} joint positions for {list(robot.joint_names)}"
            )
        lim = robot.limits
        bad = np.flatnonzero((q0 < lim.lower - 1e-9) | (q0 > lim.upper + 1e-9))
        if bad.size:
            j = int(bad[0])
            raise StartOutOfLimitsError(
                "start_q",
                q0.tolist(),
                f"joint {robot.joint_names[j]!r} = {q0[j]:.4f} rad is outside its limits "
                f"[{lim.lower[j]:.4f}, {lim.upper[j]:.4f}]",
            )
        check_goal_reachable(robot, request.goal_position)
        if self.checker is not None:
            clearance, link, obstacle = self.checker.min_clearance(self._data, q0)
            if clearance < 0.0:
                raise StartInCollisionError(clearance, link, obstacle)
        start_contacts = None
        if self.self_checker is not None:  # raises StartInSelfCollisionError (METHOD.md section 26)
            start_contacts = decide_start(self.self_checker, self.mesh_distance, self._data, q0)
        limits = self.request_limits(request)
        duration = request.duration if request.duration is not None else self.config.duration
        ik = solve_position_ik(robot, self._data, request.goal_position, q0, goal_rotation=request.goal_rotation)
        progress.check_stop("initialization")
        t_min, j_min = minimum_duration(q0, request.start_qd, ik.q, limits.max_velocity, limits.max_acceleration)
        if duration == 0.0:
            duration = max(t_min, 1e-3)
        elif duration < t_min:
            raise InfeasibleDurationError(
                duration, t_min, robot.joint_names[j_min], "rest-to-rest motion to the IK solution of the goal"
            )
        q_end = ik.q
        if request.use_singularity and request.goal_rotation is None and ik.converged:
            # the most manipulable IK solution nearby (fewer optimizer iterations)
            q_end = manipulability_ascent(self.manipulability, self._data, request.goal_position, ik.q)
        initial = straight_line_values(q0, request.start_qd, q_end, self.config.n_support, duration)
        spec = GraphSpec(
            start_state=request.start_state,
            goal_position=request.goal_position,
            goal_rotation=request.goal_rotation,
            duration=duration,
            use_singularity=request.use_singularity,
            sigma_singularity=self.config.sigma_singularity,
            limits=limits,
        )
        return PreparedProblem(
            request, spec, initial, q_end, time.perf_counter() - t0, limits, t_min, ik.q, start_contacts
        )

    def request_limits(self, request: Optional[PlanRequest] = None) -> JointLimits:
        """The robot's limits with the request's velocity and acceleration scaling factors (if set)."""
        lim = self.robot.limits
        if request is None:
            return lim
        changes = {}
        if request.velocity_scaling is not None:
            changes["velocity_scaling"] = request.velocity_scaling
        if request.acceleration_scaling is not None:
            changes["acceleration_scaling"] = request.acceleration_scaling
        return lim.replace(**changes) if changes else lim

    def plan(self, request: PlanRequest, sample_dt: float = 0.01) -> PlanResult:
        """Plan a trajectory for ``request``.

        Parameters
        ----------
        request : PlanRequest
        sample_dt : float
            Period of the returned samples (``result.sampled``), s.

        Returns
        -------
        PlanResult
            Planning failures are reported in ``status``; see :meth:`prepare` for the
            exceptions raised on invalid input.
        """
        sample_dt = _check_dt(sample_dt)
        with self._lock:
            t0 = time.perf_counter()
            budget = request.allowed_planning_time if isinstance(request, PlanRequest) else None
            deadline = t0 + (budget if budget is not None else self.config.allowed_planning_time)
            problem = self.prepare(request)
            return plan_problem(self, problem, sample_dt, deadline)

    def make_result(
        self,
        spec: GraphSpec,
        outcome: SolveOutcome,
        init_time_s: float,
        sample_dt: float,
        method: str,
        limits: Optional[JointLimits] = None,
        attempts: Sequence[Attempt] = (),
        start_contacts=None,
    ) -> PlanResult:
        """Turn a solver outcome into a :class:`PlanResult` (status, metrics, samples).

        ``limits`` (default the robot's) are checked on the continuous trajectory and on
        the samples with :func:`~manip_planner.trajectory.limit_check.check_limits`;
        ``start_contacts`` (of :meth:`prepare`) are judged on the meshes (METHOD.md section 26).
        """
        cfg = self.config
        limits = self.robot.limits if limits is None else limits
        states = values_to_states(outcome.values, cfg.n_support)
        times = np.linspace(0.0, spec.duration, cfg.n_support + 1)
        if not outcome.finite:
            states = np.nan_to_num(states, nan=0.0, posinf=0.0, neginf=0.0)
        trajectory = Trajectory(times=times, states=states, qc=cfg.qc, joint_names=self.robot.joint_names)
        sampled = self.sample(trajectory, sample_dt)
        lam = sampled.manipulability
        goal_error, orientation_error = self.goal_errors(trajectory.positions[-1], spec)
        min_clearance = self._min_clearance(sampled.positions)
        self_clearance = (
            self_clearance_along(self.self_checker, self._data, sampled.positions, start_contacts)
            if self.self_checker is not None
            else (float("inf"), "", "", -1)
        )
        mean_lam = (
            float(np.trapezoid(lam, sampled.times) / max(spec.duration, 1e-12)) if lam.size > 1 else float(lam[0])
        )
        violation = self.limit_violation(trajectory, sampled, limits) or boundary_violation(trajectory, spec)
        if getattr(outcome, "timed_out", False):
            status = PlanStatus.TIMEOUT
            message = f"planning deadline reached after {outcome.iterations} iterations; best trajectory so far: " + (
                violation or f"goal error {goal_error:.2e} m"
            )
        elif not outcome.finite:
            status = PlanStatus.DIVERGED
            message = f"the optimizer diverged: {getattr(outcome, 'failure', '') or 'non-finite states'}"
        elif min_clearance is not None and min_clearance < 0.0:
            status = PlanStatus.IN_COLLISION
            message = f"trajectory penetrates an obstacle: minimum clearance {min_clearance:.4f} m"
        elif self_clearance[0] < 0.0:
            status = PlanStatus.SELF_COLLISION
            message = (
                f"links {self_clearance[1]!r} and {self_clearance[2]!r} collide at t = "
                f"{sampled.times[self_clearance[3]]:.3f} s (capsules {-self_clearance[0]:.4f} m into each other)"
            )
        elif violation:
            status, message = PlanStatus.LIMIT_VIOLATION, violation
        elif goal_error > cfg.goal_tolerance:
            status = PlanStatus.GOAL_NOT_REACHED
            message = f"goal missed by {goal_error:.4f} m (tolerance {cfg.goal_tolerance} m)"
        elif orientation_error > cfg.goal_orientation_tolerance:
            status = PlanStatus.GOAL_NOT_REACHED
            message = (
                f"goal orientation missed by {orientation_error:.4f} rad "
                f"(tolerance {cfg.goal_orientation_tolerance} rad)"
            )
        elif outcome.hit_iteration_limit:
            status = PlanStatus.ITERATION_LIMIT
            message = f"iteration limit {cfg.max_iterations} reached; goal error {goal_error:.2e} m"
        else:
            status = PlanStatus.CONVERGED
            message = f"converged in {outcome.iterations} iterations; goal error {goal_error:.2e} m"
        return PlanResult(
            status=status,
            message=message,
            trajectory=trajectory,
            sampled=sampled,
            iterations=outcome.iterations,
            final_error=outcome.final_error,
            error_by_factor=outcome.error_by_factor,
            solve_time_s=outcome.solve_time_s,
            init_time_s=init_time_s,
            goal_error_m=goal_error,
            min_clearance_m=min_clearance,
            lambda_max=self.lambda_max,
            mean_manipulability=mean_lam,
            final_manipulability=float(lam[-1]),
            min_manipulability=float(lam.min()),
            method=method,
            attempts=tuple(attempts),
            duration=float(spec.duration),
            min_self_clearance_m=self_clearance[0] if self.self_checker is not None else None,
        )

    def goal_errors(self, q_end: np.ndarray, spec: GraphSpec) -> Tuple[float, float]:
        """``(position error m, orientation error rad)`` of the final configuration ``q_end``.

        The orientation error is the angle of ``R_goal^T R_tool``; 0 without an orientation goal.
        """
        oMtool = self.robot.tool_placement(self._data, q_end)
        position_error = float(np.linalg.norm(oMtool.translation - spec.goal_position))
        if spec.goal_rotation is None:
            return position_error, 0.0
        R = np.asarray(spec.goal_rotation).T @ oMtool.rotation
        cos_angle = float(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))
        return position_error, float(np.arccos(cos_angle))

    def sample(
        self, trajectory: Trajectory, dt: float, t_start: Optional[float] = None, knots: bool = True
    ) -> SampledTrajectory:
        """Sample ``trajectory`` every ``dt`` s (plus its support times, see :meth:`Trajectory.sample`)
        and attach the manipulability of each sample."""
        sampled = trajectory.sample(_check_dt(dt), t_start=t_start, knots=knots)
        with self._lock:
            lam = self.manipulability.values(self._data, sampled.positions)
        return sampled.with_manipulability(lam)

    def limit_violation(self, trajectory: Trajectory, sampled: SampledTrajectory, limits: JointLimits) -> str:
        """The message of the worst limit violation of the continuous trajectory or its samples, or "".

        Both go through the one check, :func:`~manip_planner.trajectory.limit_check.check_limits`
        (METHOD.md section 11): the GP trajectory exactly, and the cubic Hermite curve a
        controller follows through the samples.
        """
        found = check_trajectory_limits(trajectory, limits)
        if found is None:
            found = check_limits(limits, sampled.joint_names, sampled.times, sampled.positions, sampled.velocities)
        return "" if found is None else found.message

    def _min_clearance(self, positions: np.ndarray) -> Optional[float]:
        if self.checker is None or self.checker.n_pairs == 0:
            return None
        return self.checker.min_clearance_along(self._data, positions)[0]


def _check_dt(dt) -> float:
    try:
        value = float(dt)
    except (TypeError, ValueError):
        raise InvalidInputError("sample_dt", dt, "must be a number of seconds") from None
    if not np.isfinite(value) or value <= 0:
        raise InvalidInputError("sample_dt", dt, "must be finite and > 0 s")
    return value
