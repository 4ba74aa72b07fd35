"""Incremental replanning on gtsam.ISAM2 (METHOD.md section 6, GPMP2's iGPMP2).

A :class:`Replanner` solves a request once in batch (with the sigma_S continuation),
then keeps the final graph in iSAM2. Changes are queued and applied by
:meth:`Replanner.update`, which removes and adds only the affected factors and lets
iSAM2 relinearize and re-eliminate the affected part of the Bayes tree:

* :meth:`move_goal` swaps the goal factor on X(N);
* :meth:`fix_state` pins support state k to a measured state (execution has
  progressed to t_k); a later call replaces the earlier pin;
* :meth:`add_obstacle` / :meth:`remove_obstacle` swap the collision factors.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import List, Optional

import gtsam
import numpy as np

from .exceptions import InvalidInputError
from .factors import linear
from .graph import FactorBuilder, GraphSpec, TrajectoryGraph, X, values_to_states
from .collision import ArmCollisionChecker
from .planner import Planner
from .problem import PlanRequest
from .results import PlanResult
from .robot_model import check_vector
from .solver import SolveOutcome, solve_batch

__all__ = ["Replanner", "GOAL_SIGMA_CONTINUATION"]

#: A moved goal enters the graph with its sigma scaled by these factors in turn (one
#: iSAM2 stage each), so that Gauss-Newton steps never face a residual of hundreds of
#: sigmas at once.
GOAL_SIGMA_CONTINUATION = (10.0, 1.0)
USE_DOGLEG = False
PROX_SIGMA = 0.01


class Replanner:
    """A trajectory kept in iSAM2 and updated incrementally.

    Parameters
    ----------
    planner : Planner
        Robot, configuration and obstacles (not modified).
    request : PlanRequest
        The initial problem, solved in batch by the constructor.
    sample_dt : float
        Period of the samples in every returned result, s.
    max_update_iterations : int
        iSAM2 update steps per :meth:`update` at most (each a Gauss-Newton step on the
        affected part of the tree). Default 10.
    step_tolerance : float
        An update stops when the largest state change of a step is below this
        (rad, rad/s). Default 1e-4.

    Attributes
    ----------
    result : PlanResult
        The latest result (batch for the initial solve, ``method="isam2"`` after).
    times : np.ndarray
        Support times, shape (N+1,), s.
    """

    def __init__(self, planner: Planner, request: PlanRequest, sample_dt: float = 0.01,
                 max_update_iterations: int = 10, step_tolerance: float = 1e-4):
        self.planner = planner
        self.config = planner.config
        self.sample_dt = float(sample_dt)
        self.max_update_iterations = int(max_update_iterations)
        self.step_tolerance = float(step_tolerance)
        problem = planner.prepare(request)
        outcome = solve_batch(planner.builder, problem.spec, problem.initial)
        self.request = request
        self.spec: GraphSpec = replace(problem.spec, sigma_singularity=self.config.sigma_singularity)
        self.result = planner.make_result(self.spec, outcome, problem.init_time_s, self.sample_dt,
                                          method=f"batch-{self.config.solver}")
        self.times = np.linspace(0.0, self.spec.duration, self.config.n_support + 1)
        self._builder = planner.builder
        self._obstacles = list(planner.obstacles)
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(1e-3)
        params.relinearizeSkip = 1
        params.setFactorization("QR")
        dogleg = gtsam.ISAM2DoglegParams()
        dogleg.setInitialDelta(0.1)
        dogleg.setAdaptationMode("SEARCH_EACH_ITERATION")
        params.setOptimizationParams(dogleg) if USE_DOGLEG else None
        self._isam = gtsam.ISAM2(params)
        self._types: List[str] = []
        self._pending = gtsam.NonlinearFactorGraph()
        self._pending_types: List[str] = []
        self._pending_remove: List[int] = []
        self._fixed_index: Optional[int] = None
        self._goal_indices: List[int] = []
        self._collision_indices: List[int] = []
        self._removed: set = set()
        self._goal_changed = False
        self._prox_indices: List[int] = []
        self.prox_sigma = PROX_SIGMA
        res = self._isam.update(outcome.graph.graph, outcome.values)
        self._register(res, outcome.graph.types)

    # ------------------------------------------------------------------ queries
    def support_index_at(self, t: float) -> int:
        """Smallest support index k with t_k >= t (t in s from the trajectory start)."""
        t = float(t)
        if not np.isfinite(t):
            raise InvalidInputError("t", t, "must be finite")
        k = int(np.searchsorted(self.times, t - 1e-9, side="left"))
        return min(max(k, 0), self.config.n_support)

    def current_graph(self) -> TrajectoryGraph:
        """The active factors (after the pending changes are applied) as a batch graph."""
        graph = self._isam.getFactorsUnsafe()
        tg = TrajectoryGraph()
        for i, kind in enumerate(self._types):
            if i in self._removed:
                continue
            factor = graph.at(i)
            if factor is not None:
                tg.add(factor, kind)
        return tg

    def estimate(self) -> gtsam.Values:
        """The current iSAM2 estimate of the support states."""
        return self._isam.calculateEstimate()

    # ------------------------------------------------------------------ changes
    def move_goal(self, goal_position, goal_rotation=None) -> None:
        """Queue a new goal position (base frame, m) and optional rotation (3, 3)."""
        goal = check_vector("goal_position", goal_position, 3)
        request = replace(self.request, goal_position=goal, goal_rotation=goal_rotation)
        self.request = request
        self.spec = replace(self.spec, goal_position=request.goal_position, goal_rotation=request.goal_rotation)
        self._goal_changed = True

    def fix_state(self, k: int, q, qd=None) -> None:
        """Queue a tight prior pinning support state k to a measured state.

        Parameters
        ----------
        k : int
            Support index in [0, N].
        q, qd : array_like
            Shape (n,): measured positions (rad) and velocities (rad/s; default zeros).
        """
        n = self.planner.robot.n_dof
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= int(k) <= self.config.n_support:
            raise InvalidInputError("k", k, f"must be a support index in [0, {self.config.n_support}]")
        q = check_vector("q", q, n)
        qd = np.zeros(n) if qd is None else check_vector("qd", qd, n)
        if self._fixed_index is not None:
            self._pending_remove.append(self._fixed_index)
            self._fixed_index = None
        self._queue(self._builder.state_prior(X(int(k)), np.concatenate([q, qd])), "fixed_state")

    def add_obstacle(self, obstacle) -> None:
        """Queue an obstacle (Box, Sphere or Cylinder) to be avoided from now on."""
        names = [o.name for o in self._obstacles]
        if obstacle.name in names:
            raise InvalidInputError("obstacle.name", obstacle.name, "an obstacle of that name exists already")
        self._set_obstacles(self._obstacles + [obstacle])

    def remove_obstacle(self, name: str) -> None:
        """Queue the removal of the obstacle called ``name``."""
        names = [o.name for o in self._obstacles]
        if name not in names:
            raise InvalidInputError("name", name, f"no such obstacle; obstacles: {names}")
        self._set_obstacles([o for o in self._obstacles if o.name != name])

    def update(self) -> PlanResult:
        """Apply the queued changes and re-solve incrementally.

        Returns
        -------
        PlanResult
            ``method="isam2"``; ``iterations`` counts iSAM2 update steps.
        """
        t0 = time.perf_counter()
        scales = GOAL_SIGMA_CONTINUATION if self._goal_changed else (None,)
        steps = 0
        for scale in scales:
            if scale is not None:
                self._pending_remove.extend(self._goal_indices)
                self._goal_indices = []
                self._queue(self._builder.goal_factor(self.spec.goal_position, self.spec.goal_rotation,
                                                      X(self.config.n_support), sigma_scale=scale), "goal")
            steps += self._apply_pending_and_iterate()
        self._goal_changed = False
        values = self._isam.calculateEstimate()
        elapsed = time.perf_counter() - t0
        finite = bool(np.all(np.isfinite(values_to_states(values, self.config.n_support))))
        tg = self.current_graph()
        final_error = float(tg.graph.error(values)) if finite else float("nan")
        outcome = SolveOutcome(values=values, graph=tg, iterations=steps,
                               hit_iteration_limit=steps >= self.max_update_iterations * len(scales),
                               final_error=final_error,
                               error_by_factor=tg.error_by_type(values) if finite else {},
                               finite=finite, solve_time_s=elapsed)
        self.result = self.planner.make_result(self.spec, outcome, 0.0, self.sample_dt, method="isam2")
        return self.result

    # ------------------------------------------------------------------ internals
    def _apply_pending_and_iterate(self) -> int:
        """Apply the queued factor changes, then take damped steps until the change is small.

        Each step re-centres weak proximal priors ``x_k ~ N(current x_k, sigma_prox^2)``
        on the support states (Levenberg-Marquardt damping expressed as factors, since
        iSAM2 itself only takes Gauss-Newton or Dogleg steps); at a fixed point they
        are centred on the solution and contribute nothing.
        """
        steps = 0
        while True:
            estimate = self._isam.calculateEstimate()
            self._pending_remove.extend(self._prox_indices)
            self._prox_indices = []
            for k in range(1, self.config.n_support + 1):
                self._queue(linear.state_prior_factor(X(k), estimate.atVector(X(k)), self.prox_sigma), "proximal")
            res = self._isam.update(self._pending, gtsam.Values(), self._pending_remove)
            self._removed.update(self._pending_remove)
            self._register(res, self._pending_types)
            self._pending = gtsam.NonlinearFactorGraph()
            self._pending_types = []
            self._pending_remove = []
            steps += 1
            delta = self._isam.getDelta()
            largest = float(np.max(np.abs(delta.vector()))) if delta.size() else 0.0
            if largest < self.step_tolerance or steps >= self.max_update_iterations:
                return steps

    def _queue(self, factor, kind: str) -> None:
        self._pending.add(factor)
        self._pending_types.append(kind)

    def _register(self, res, kinds: List[str]) -> None:
        indices = list(res.getNewFactorsIndices())
        for index, kind in zip(indices, kinds):
            while len(self._types) <= index:
                self._types.append("")
            self._types[index] = kind
            if kind == "goal":
                self._goal_indices.append(index)
            elif kind == "fixed_state":
                self._fixed_index = index
            elif kind == "collision":
                self._collision_indices.append(index)
            elif kind == "proximal":
                self._prox_indices.append(index)

    def _set_obstacles(self, obstacles) -> None:
        planner = self.planner
        self._obstacles = list(obstacles)
        checker = ArmCollisionChecker(planner.robot, planner.capsules, self._obstacles) if self._obstacles else None
        self._builder = FactorBuilder(planner.robot, self.config, planner.manipulability, checker)
        self.planner = planner.with_obstacles(self._obstacles)
        self._pending_remove.extend(self._collision_indices)
        self._collision_indices = []
        if checker is None or checker.n_pairs == 0:
            return
        collision_only = self._builder.build_collision(self.spec)
        for factor_index in range(collision_only.graph.size()):
            self._queue(collision_only.graph.at(factor_index), "collision")

