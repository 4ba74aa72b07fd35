"""Factor-graph construction for one planning problem (METHOD.md section 5).

:class:`TrajectoryGraph` assembles the factors of a request on the support states
``X(0) .. X(N)`` and remembers, for every factor, its type and its index in the
graph, so that solvers can report the error per factor type and the iSAM2 replanner
can swap a goal or pin a measured state.

Factor placement (the remedies of METHOD.md section 8 are applied here):

* start prior on X(0); GP prior between consecutive supports; goal and end-at-rest
  on X(N);
* joint position and velocity limit hinges on X(1..N) and on the interpolated states
  of every interval; acceleration limit hinges on both ends of every interval (exact
  for the continuous trajectory, METHOD.md section 9), when the limits have any;
* singularity factors on X(1..N) (never on the pinned start) and on the interpolated
  states of intervals 1..N-1 (none in the first interval, whose interpolated states
  sit next to the pinned, possibly singular start);
* collision factors on X(1..N) and on the interpolated states of every interval.
"""

from __future__ import annotations

import copy
from collections import OrderedDict
from dataclasses import dataclass
from typing import TYPE_CHECKING, Optional

import gtsam
import numpy as np

from manip_planner.collision.self_collision import SelfCollisionChecker
from manip_planner.config import PlannerConfig
from manip_planner.factors import goal as goal_factors
from manip_planner.factors import limits as limit_factors
from manip_planner.factors import linear
from manip_planner.factors import singularity as singularity_factors
from manip_planner.factors.collision_batch import CollisionBatch
from manip_planner.kinematics.manipulability import ManipulabilityModel
from manip_planner.kinematics.robot_model import JointLimits, RobotModel
from manip_planner.solvers.chain_lm import LinearHinge
from manip_planner.solvers.trajectory_graph import FactorType, TrajectoryGraph
from manip_planner.trajectory.gp import GPInterpolator

if TYPE_CHECKING:  # an annotation only: the obstacle checker is imported where obstacles are
    from manip_planner.collision.arm import ArmCollisionChecker

__all__ = ["X", "FactorType", "TrajectoryGraph", "GraphSpec"]

FACTOR_TYPES = (
    "start",
    "gp_prior",
    "goal",
    "end_velocity",
    "limits",
    "acceleration_limits",
    "singularity",
    "collision",
    "fixed_state",
    "self_collision",
)


#: Graph structures kept by :meth:`FactorBuilder.chain_problem` (durations of a shortest-duration search).
CHAIN_CACHE_SIZE = 8


def X(i: int) -> int:
    """gtsam key of support state i."""
    return gtsam.symbol("x", i)


@dataclass(frozen=True)
class GraphSpec:
    """Everything that defines the graph of one problem.

    Attributes
    ----------
    start_state : np.ndarray
        Shape (2n,): x_0 = [q_0; qd_0], rad and rad/s.
    goal_position : np.ndarray
        Shape (3,), base frame, m.
    goal_rotation : np.ndarray or None
        Shape (3, 3), optional goal orientation.
    duration : float
        Trajectory duration T, s.
    use_singularity : bool
        Whether singularity factors are added.
    sigma_singularity : float
        sigma_S of this stage (dimensionless).
    limits : JointLimits, optional
        Limits of this problem (scaled ones are used); default the robot's.
    limit_weight : float
        Multiplier of the weights (1/sigma) of every limit hinge: the penalty of the
        feasibility rounds (METHOD.md section 10). Default 1.
    goal_weight : float
        Multiplier of the goal factor's weight (1/sigma). Default 1.
    acceleration_hinges : bool
        Add the acceleration limit hinges (when the limits have any). Default True.
    boundary_weight : float
        Multiplier of the weights of the start prior and the end-at-rest prior (escalated
        with the limits, so that they are not traded against them). Default 1.
    """

    start_state: np.ndarray
    goal_position: np.ndarray
    goal_rotation: Optional[np.ndarray]
    duration: float
    use_singularity: bool
    sigma_singularity: float
    limits: Optional[JointLimits] = None
    limit_weight: float = 1.0
    goal_weight: float = 1.0
    acceleration_hinges: bool = True
    boundary_weight: float = 1.0


class FactorBuilder:
    """Creates the factors of a problem for one robot, configuration and obstacle set.

    Parameters
    ----------
    robot : RobotModel
    config : PlannerConfig
    manipulability : ManipulabilityModel
    checker : ArmCollisionChecker or None
        None when there are no obstacles.
    self_checker : SelfCollisionChecker or None
        Self-collision pairs; None (or ``config.self_collision`` False) adds no
        self-collision factors.

    Notes
    -----
    Every nonlinear factor gets its own pinocchio work buffer, so factors never share
    scratch space even if gtsam linearizes them in parallel.
    """

    def __init__(
        self,
        robot: RobotModel,
        config: PlannerConfig,
        manipulability: ManipulabilityModel,
        checker: Optional[ArmCollisionChecker],
        self_checker: Optional[SelfCollisionChecker] = None,
    ):
        self.robot = robot
        self.config = config
        self.manipulability = manipulability
        self.checker = checker
        self.self_checker = self_checker
        n = robot.n_dof
        self.q_lower, self.q_upper, self.v_max, self.a_max = self.bounds(robot.limits)
        self.n = n
        self._chains = OrderedDict()  # structure key -> ChainStructure (chain_problem)

    def bounds(self, limits: Optional[JointLimits]):
        """Hinge bounds of ``limits`` (default the robot's), shrunk by the configured margins.

        Returns
        -------
        q_lower, q_upper : np.ndarray
            Shape (n,): position limits moved inwards by ``joint_limit_margin`` (at most
            a quarter of the range), rad.
        v_max : np.ndarray
            ``velocity_limit_scale * max_velocity * (1 - velocity_limit_margin)``, rad/s.
        a_max : np.ndarray
            ``max_acceleration * (1 - acceleration_limit_margin)``, rad/s^2 (inf = none).
        """
        cfg = self.config
        lim = self.robot.limits if limits is None else limits
        margin = np.minimum(cfg.joint_limit_margin, 0.25 * (lim.upper - lim.lower))
        v_max = lim.max_velocity * cfg.velocity_limit_scale * (1.0 - cfg.velocity_limit_margin)
        a_max = lim.max_acceleration * (1.0 - cfg.acceleration_limit_margin)
        return lim.lower + margin, lim.upper - margin, v_max, a_max

    # ---------------------------------------------------------------- factors
    def singularity_costs(self) -> dict:
        """Keyword arguments ``cost_fn`` and ``cost_only_fn`` of a singularity factor, on its own
        work buffer (made on first use), by the batched kernel with one row
        (:func:`~manip_planner.factors.singularity.kernel_costs`)."""
        return singularity_factors.kernel_costs(self.manipulability)

    def batch_singularity_costs(self) -> dict:
        """Keyword arguments ``batch_cost_fn`` and ``batch_cost_only_fn`` of an interpolated
        singularity factor (:func:`~manip_planner.factors.singularity.kernel_batch_costs`)."""
        return singularity_factors.kernel_batch_costs(self.manipulability)

    def goal_factor(
        self, goal_position: np.ndarray, goal_rotation: Optional[np.ndarray], key: int, sigma_scale: float = 1.0
    ):
        """Goal factor on ``key``; ``sigma_scale`` multiplies the configured goal sigmas."""
        cfg = self.config
        if goal_rotation is None:
            return goal_factors.goal_position_factor(
                key, self.robot, self.robot.create_data(), goal_position, cfg.sigma_goal * sigma_scale
            )
        return goal_factors.goal_pose_factor(
            key,
            self.robot,
            self.robot.create_data(),
            goal_position,
            goal_rotation,
            cfg.sigma_goal * sigma_scale,
            cfg.sigma_goal_orientation * sigma_scale,
        )

    def limit_hinge(
        self, first: int, interp: Optional[GPInterpolator], second: bool = False, bounds=None, weight: float = 1.0
    ) -> LinearHinge:
        """The hinge rows of a limit factor (see :class:`~manip_planner.solvers.chain_lm.LinearHinge`).

        Parameters
        ----------
        first : int
            Support index t of the interval (t, t+1) the rows are expressed on.
        interp : GPInterpolator or None
            Interpolated states of the interval; None for the support state itself,
            ``x_{t+1}`` when ``second`` else ``x_t``.
        bounds : tuple, optional
            ``(q_lower, q_upper, v_max, a_max)`` of :meth:`bounds`; default the robot's.
        weight : float
            Multiplier of ``1 / sigma_limits``.
        """
        D = 2 * self.n
        q_lower, q_upper, v_max, _ = self.bounds(None) if bounds is None else bounds
        lo = np.concatenate([q_lower, -v_max])
        hi = np.concatenate([q_upper, v_max])
        if interp is None:
            eye, zero = np.eye(D), np.zeros((D, D))
            A_first, A_second = (zero, eye) if second else (eye, zero)
            reps = 1
        else:
            A_first = interp.Lambdas.reshape(-1, D)
            A_second = interp.Psis.reshape(-1, D)
            reps = interp.n_interp
        inv_sigma = np.full(D * reps, weight / self.config.sigma_limits)
        return LinearHinge(
            index=-1,
            first=int(first),
            A_first=A_first,
            A_second=A_second,
            lower=np.tile(lo, reps),
            upper=np.tile(hi, reps),
            inv_sigma=inv_sigma,
            kind="limits",
        )

    def acceleration_hinge(self, first: int, dt: float, a_max: np.ndarray, weight: float = 1.0) -> LinearHinge:
        """Hinge rows of the acceleration limits of interval (first, first+1) (METHOD.md section 9)."""
        A_first, A_second = limit_factors.acceleration_rows(dt, self.n)
        hi = np.concatenate([a_max, a_max])
        return LinearHinge(
            index=-1,
            first=int(first),
            A_first=A_first,
            A_second=A_second,
            lower=-hi,
            upper=hi,
            inv_sigma=np.full(2 * self.n, weight / self.config.sigma_acceleration_limits),
            kind="acceleration_limits",
        )

    def chain_problem(self, spec: GraphSpec):
        """The graph of ``spec`` as the batch solver's terms (:class:`~manip_planner.solvers.chain_terms.ChainProblem`).

        The structure (GP prior rows and their normal blocks, hinge rows, interpolators,
        singularity and collision groups) is built once per duration, limits and factor
        set and kept (the last :data:`CHAIN_CACHE_SIZE`); a spec that differs only in its
        start, goal, weights or sigma_S re-targets and re-weights it (METHOD.md section 18).
        Not for concurrent use from several threads (the planner serializes its plans).
        """
        from manip_planner.solvers.chain_graph import ChainStructure, structure_key

        key = structure_key(self, spec)
        structure = self._chains.get(key)
        if structure is None:
            structure = ChainStructure(self, spec)
            self._chains[key] = structure
            while len(self._chains) > CHAIN_CACHE_SIZE:
                self._chains.popitem(last=False)
        else:
            self._chains.move_to_end(key)
        return structure.problem(spec)

    def state_prior(self, key: int, state: np.ndarray):
        return linear.state_prior_factor(key, state, self.config.sigma_start)

    def build(self, spec: GraphSpec) -> TrajectoryGraph:
        """The whole graph of ``spec``."""
        cfg = self.config
        N, n = cfg.n_support, self.n
        dt = spec.duration / N
        interp = GPInterpolator(dt, cfg.qc, n, cfg.n_interp) if cfg.n_interp > 0 else None
        tg = TrajectoryGraph()
        bw = float(spec.boundary_weight)
        tg.add(linear.state_prior_factor(X(0), spec.start_state, cfg.sigma_start / bw), "start")
        for i in range(N):
            tg.add(linear.gp_prior_factor(X(i), X(i + 1), dt, cfg.qc, n), "gp_prior")
        goal = self.goal_factor(spec.goal_position, spec.goal_rotation, X(N), sigma_scale=1.0 / spec.goal_weight)
        tg.goal_indices.append(tg.add(goal, "goal"))
        tg.add(linear.end_velocity_factor(X(N), n, cfg.sigma_end_velocity / bw), "end_velocity")
        bounds = self.bounds(spec.limits)
        q_lower, q_upper, v_max, a_max = bounds
        w = float(spec.limit_weight)
        sigma = cfg.sigma_limits / w
        for i in range(1, N + 1):
            tg.add(
                limit_factors.limit_factor(X(i), q_lower, q_upper, v_max, sigma),
                "limits",
                self.limit_hinge(i - 1, None, second=True, bounds=bounds, weight=w),
            )
        if interp is not None:
            for i in range(N):
                tg.add(
                    limit_factors.interpolated_limit_factor(X(i), X(i + 1), interp, q_lower, q_upper, v_max, sigma),
                    "limits",
                    self.limit_hinge(i, interp, bounds=bounds, weight=w),
                )
        if spec.acceleration_hinges and np.any(np.isfinite(a_max)):
            sigma_a = cfg.sigma_acceleration_limits / w
            for i in range(N):
                tg.add(
                    limit_factors.acceleration_limit_factor(X(i), X(i + 1), dt, a_max, sigma_a),
                    "acceleration_limits",
                    self.acceleration_hinge(i, dt, a_max, weight=w),
                )
        if spec.use_singularity:
            self._add_singularity(tg, spec.sigma_singularity, interp)
        self._add_collision(tg, interp)
        self._add_self_collision(tg, interp)
        return tg

    def with_sigma_singularity(self, tg: TrajectoryGraph, spec: GraphSpec) -> TrajectoryGraph:
        """``build(spec)`` for a graph ``tg`` built from a spec that differs only in sigma_S.

        Shares every other factor of ``tg`` (a continuation stage rebuilds only its
        singularity factors); the factor order, and so ``hinges`` and
        ``goal_indices``, may differ from ``build``'s.
        """
        cfg = self.config
        interp = (
            GPInterpolator(spec.duration / cfg.n_support, cfg.qc, self.n, cfg.n_interp) if cfg.n_interp > 0 else None
        )
        hinge_of = {h.index: h for h in tg.hinges}
        out = TrajectoryGraph()
        for i, kind in enumerate(tg.types):
            if kind == "singularity":
                continue
            index = out.add(tg.graph.at(i), kind, hinge_of.get(i))
            if i in tg.goal_indices:
                out.goal_indices.append(index)
        if spec.use_singularity:
            self._add_singularity(out, spec.sigma_singularity, interp)
        return out

    def singularity_huber_k(self, sigma: float) -> Optional[float]:
        """Huber threshold on the whitened singularity residual at ``sigma`` (None = Gaussian)."""
        return self.config.singularity_huber / sigma if self.config.singularity_huber > 0 else None

    def reweighted_singularity(self, tg: TrajectoryGraph, sigma: float) -> TrajectoryGraph:
        """``tg`` whose batched singularity factors use ``sigma`` (a continuation stage of the batch solver).

        Shares ``tg.graph``: its gtsam singularity factors keep the sigma they were built
        with, so the result is for :func:`manip_planner.solvers.chain_lm.optimize_chain`, which
        uses ``batched`` in their place, not for gtsam's optimizers, iSAM2 or error reports
        (for those, :meth:`with_sigma_singularity` rebuilds the factors).
        """
        huber = self.singularity_huber_k(sigma)
        tg._ensure()
        out = copy.copy(tg)
        out.batched = [
            b.reweighted(sigma, huber) if isinstance(b, singularity_factors.SingularityBatch) else b for b in tg.batched
        ]
        return out

    def _add_singularity(self, tg: TrajectoryGraph, sigma: float, interp: Optional[GPInterpolator]) -> None:
        cfg = self.config
        N = cfg.n_support
        huber = self.singularity_huber_k(sigma)
        first = max(1, int(cfg.singularity_skip_intervals))
        indices, supports, intervals = [], [], []
        for i in range(first, N + 1):
            indices.append(
                tg.add(
                    singularity_factors.singularity_factor(
                        X(i), sigma=sigma, huber_k=huber, **self.singularity_costs()
                    ),
                    "singularity",
                )
            )
            supports.append(i)
        if interp is not None:
            for i in range(first, N):
                indices.append(
                    tg.add(
                        singularity_factors.interpolated_singularity_factor(
                            X(i), X(i + 1), interp, sigma=sigma, huber_k=huber, **self.batch_singularity_costs()
                        ),
                        "singularity",
                    )
                )
                intervals.append(i)
        if indices:
            costs = self.batch_singularity_costs()
            tg.batched.append(
                singularity_factors.SingularityBatch(
                    indices,
                    supports,
                    intervals,
                    interp,
                    costs["batch_cost_fn"],
                    costs["batch_cost_only_fn"],
                    sigma,
                    huber,
                )
            )

    def build_collision(self, spec: GraphSpec) -> TrajectoryGraph:
        """Only the collision factors of ``spec`` (empty without obstacles)."""
        cfg = self.config
        interp = (
            GPInterpolator(spec.duration / cfg.n_support, cfg.qc, self.n, cfg.n_interp) if cfg.n_interp > 0 else None
        )
        tg = TrajectoryGraph()
        self._add_collision(tg, interp)
        return tg

    def _add_collision(self, tg: TrajectoryGraph, interp: Optional[GPInterpolator]) -> None:
        """Obstacle hinges (METHOD.md sections 5, 17): one factor per support state X(1..N) and one
        per interval, all pairs of the checker, evaluated as one :class:`CollisionBatch`."""
        if self.checker is None or self.checker.n_pairs == 0:
            return
        cfg = self.config
        self._add_collision_batch(tg, interp, self.checker, cfg.epsilon, cfg.sigma_obstacle, "collision")

    def _add_self_collision(self, tg: TrajectoryGraph, interp: Optional[GPInterpolator]) -> None:
        """Self-collision hinges (METHOD.md sections 15, 17): placed like the obstacle hinges, over all
        checked link pairs, evaluated as one :class:`CollisionBatch`."""
        sc = self.self_checker
        if sc is None or sc.n_pairs == 0 or not self.config.self_collision:
            return
        cfg = self.config
        self._add_collision_batch(tg, interp, sc, cfg.self_collision_margin, cfg.sigma_obstacle, "self_collision")

    def _add_collision_batch(self, tg: TrajectoryGraph, interp, kernel, epsilon, sigma, kind: FactorType) -> None:
        N = self.config.n_support
        batch = CollisionBatch(
            [X(i) for i in range(N + 1)],
            range(1, N + 1),
            range(N) if interp is not None else (),
            interp,
            kernel,
            epsilon,
            sigma,
        )
        batch.set_indices([tg.add(f, kind) for f in batch.factors()])
        tg.batched.append(batch)


def straight_line_values(
    q_start: np.ndarray, qd_start: np.ndarray, q_goal: np.ndarray, n_support: int, duration: float
) -> gtsam.Values:
    """Initial values: the straight line in joint space from start to goal at constant speed.

    The start keeps its measured velocity; the other supports move at
    (q_goal - q_start) / T, except the last, which is at rest.
    """
    values = gtsam.Values()
    v = (q_goal - q_start) / duration
    for i in range(n_support + 1):
        s = i / n_support
        q = (1.0 - s) * q_start + s * q_goal
        qd = qd_start if i == 0 else (np.zeros_like(v) if i == n_support else v)
        values.insert(X(i), np.concatenate([q, qd]))
    return values


def values_to_states(values: gtsam.Values, n_support: int) -> np.ndarray:
    """Support states as an array of shape (N+1, 2n)."""
    return np.stack([values.atVector(X(i)) for i in range(n_support + 1)])


def states_to_values(states: np.ndarray) -> gtsam.Values:
    """gtsam.Values from an array of support states of shape (N+1, 2n)."""
    values = gtsam.Values()
    for i, x in enumerate(states):
        values.insert(X(i), np.asarray(x, dtype=float))
    return values
