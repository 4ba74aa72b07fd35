r"""Incremental replanning on gtsam.ISAM2 (METHOD.md section 6, GPMP2's iGPMP2).

A :class:`Replanner` solves a request once in batch, then keeps the final graph in
iSAM2. Changes are queued and applied by :meth:`Replanner.update`, which removes and
adds only the affected factors:

* :meth:`move_goal` swaps the goal factor on X(N);
* :meth:`fix_state` pins support state k to a measured state (execution has
  progressed to t_k); a later call replaces the earlier pin;
* :meth:`add_obstacle` / :meth:`remove_obstacle` swap the collision factors.

How an update iterates
----------------------
iSAM2 takes Gauss-Newton steps, and on these graphs plain Gauss-Newton diverges (the
weak GP prior, Q_c = 1e3, against the goal's sigma of 1e-4 m leaves the linear
systems nearly indeterminate, and the joint-limit hinges only enter the linearization
once violated). Each update therefore runs Levenberg-Marquardt with iSAM2 as the
linear solver: weak *proximal* priors ``x_k ~ N(x_k^acc, sigma^2 I)`` on the supports
1..N, centred on the last accepted iterate ``x^acc``, damp the step (damping
``1/sigma^2`` in whitened units). After each iSAM2 update the final configuration of
the estimate is projected onto the goal position (minimum-norm change of q_N, two
Gauss-Newton steps on the tool position), and the true graph error (without the
proximal priors) decides:

* lower: accept and loosen the damping (``sigma *= SIGMA_GROWTH``);
* not lower: keep ``x^acc``, tighten (``sigma *= SIGMA_SHRINK``), and let the next
  iSAM2 update keep the current linearization point (``noRelinKeys``), so that a
  rejected estimate never becomes one.

The update stops when an accepted step lowers the error by less than
``relative_error_tol`` of it (or by less than ``ABSOLUTE_ERROR_TOL``), or moves no
state by more than ``step_tolerance``, or after ``max_update_iterations`` iSAM2
updates. At a fixed point the priors are centred on the solution and contribute
nothing, so the result is a stationary point of the graph of :meth:`current_graph`,
which a batch solve of that graph confirms (``test/test_replanner.py``).

The batch solution enters iSAM2 with tight proximal priors: iSAM2's first solve is an
undamped Gauss-Newton step, which would otherwise leave the estimate (and the next
linearization point) tens of radians away.

Cost: re-centring the priors touches every support, and gtsam's iSAM2 re-eliminates
from scratch, relinearizing *every* factor (Python callbacks, ~1.4 ms here), whenever
an update affects 65 % of the variables or more (``kBatchThreshold`` in
``ISAM2.cpp``). A 5 cm goal move re-shapes the whole trajectory (support states move
by up to 0.25 rad, velocities by up to 3 rad/s) in any case, so each update costs
about one batch iteration (~2.9 ms with the error evaluation); what iSAM2 saves is the
number of iterations (3-5 instead of the 11-15 of a solve from scratch).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from types import SimpleNamespace
from typing import Dict, List, Optional

import gtsam
import numpy as np

from .attempts import plan_problem
from .chain_lm import LinearHinge
from .collision import ArmCollisionChecker
from .exceptions import InvalidInputError
from .factors import linear
from .graph import FactorBuilder, GraphSpec, TrajectoryGraph, X, states_to_values, values_to_states
from .planner import Planner
from .problem import PlanRequest
from .results import PlanResult
from .solver import ABSOLUTE_ERROR_TOL, SolveOutcome
from .validation import check_vector

__all__ = ["Replanner", "PROX_SIGMA", "RELINEARIZE_THRESHOLD"]

#: Initial standard deviation of the proximal priors of an update (rad, rad/s).
PROX_SIGMA = 0.02
#: Bounds of the proximal sigma during an update.
PROX_SIGMA_MIN, PROX_SIGMA_MAX = 1e-4, 3.0
#: Factors applied to the proximal sigma after an accepted / a rejected step.
SIGMA_GROWTH, SIGMA_SHRINK = 2.0, 0.25
#: iSAM2 relinearizes a variable when its estimate moved this far from its
#: linearization point (rad, rad/s).
RELINEARIZE_THRESHOLD = 1e-2
#: Project each iSAM2 estimate's final configuration onto the goal position (Gauss-Newton
#: on the tool position, minimum-norm change of q_N) before it is evaluated.
GOAL_PROJECTION = True
#: iSAM2 factorization (the proximal priors keep the systems well conditioned).
FACTORIZATION = "CHOLESKY"
#: Default relative error decrease below which an update has converged.
REPLAN_RELATIVE_TOL = 1e-3
#: Factor types that belong to the update iterations, not to the problem.
_SOLVER_KINDS = ("proximal",)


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
        iSAM2 updates per :meth:`update` at most. Default 12.
    step_tolerance : float
        An update stops after an accepted step that moves no state by more than this
        (rad, rad/s). Default 1e-4.
    relative_error_tol : float, optional
        An update stops after an accepted step that lowers the graph error by less
        than this fraction. Default :data:`REPLAN_RELATIVE_TOL` (3e-3: tighter than a
        batch solve from scratch, so that the result stays within 1 % of the error a
        batch solve of the same graph reaches).

    Attributes
    ----------
    result : PlanResult
        The latest result (batch for the initial solve, ``method="isam2"`` after).
    times : np.ndarray
        Support times, shape (N+1,), s.
    """

    def __init__(
        self,
        planner: Planner,
        request: PlanRequest,
        sample_dt: float = 0.01,
        max_update_iterations: int = 12,
        step_tolerance: float = 1e-4,
        relative_error_tol: Optional[float] = None,
    ):
        self.planner = planner
        self.config = planner.config
        self.sample_dt = float(sample_dt)
        self.max_update_iterations = int(max_update_iterations)
        self.step_tolerance = float(step_tolerance)
        self.relative_error_tol = float(REPLAN_RELATIVE_TOL if relative_error_tol is None else relative_error_tol)
        # the batch plan as Planner.plan makes it (feasibility rounds, fallbacks, shortest
        # duration, deadline: METHOD.md sections 10-14); iSAM2 then keeps the graph of the
        # solve that produced it, escalated weights included
        with planner._lock:
            t0 = time.perf_counter()
            budget = request.allowed_planning_time
            deadline = t0 + (budget if budget is not None else planner.config.allowed_planning_time)
            problem = planner.prepare(request)
            self.result = plan_problem(planner, problem, self.sample_dt, deadline)
        self._limits = problem.limits
        self.request = request
        chosen = self.result.graph if self.result.graph is not None else planner.builder.build(problem.spec)
        self.spec: GraphSpec = replace(
            problem.spec,
            duration=float(self.result.duration),
            use_singularity=any(k == "singularity" for k in chosen.types),
            sigma_singularity=self.config.sigma_singularity,
        )
        outcome = SimpleNamespace(graph=chosen, values=states_to_values(self.result.trajectory.states))
        self.times = np.linspace(0.0, self.spec.duration, self.config.n_support + 1)
        self._builder = planner.builder
        self._obstacles = list(planner.obstacles)
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(RELINEARIZE_THRESHOLD)
        params.relinearizeSkip = 1
        params.setFactorization(FACTORIZATION)
        self._isam = gtsam.ISAM2(params)
        self._types: List[str] = []  # factor type by iSAM2 index
        self._hinges: Dict[int, LinearHinge] = {}  # limit factors by iSAM2 index
        self._removed: set = set()
        self._pending = gtsam.NonlinearFactorGraph()
        self._pending_types: List[str] = []
        self._pending_hinges: List[Optional[LinearHinge]] = []
        self._pending_remove: List[int] = []
        self._fixed_index: Optional[int] = None
        self._goal_indices: List[int] = []
        self._collision_indices: List[int] = []
        self._prox_indices: List[int] = []
        self._all_keys = gtsam.KeyList()
        for i in range(self.config.n_support + 1):
            self._all_keys.push_back(X(i))
        self._goal_changed = False
        self._error_graph: Optional[gtsam.NonlinearFactorGraph] = None
        self._states = values_to_states(outcome.values, self.config.n_support)
        # The batch solution enters with tight proximal priors: iSAM2's first solve is an
        # undamped Gauss-Newton step, which would otherwise leave the estimate (and the
        # next linearization point) far from the solution.
        hinge_of = {h.index: h for h in outcome.graph.hinges}
        for i, kind in enumerate(outcome.graph.types):
            self._queue(outcome.graph.graph.at(i), kind, hinge_of.get(i))
        self._queue_proximal(self._states, PROX_SIGMA_MIN)
        res = self._isam.update(self._pending, outcome.values)
        self._register(res, self._pending_types, self._pending_hinges)
        self._pending = gtsam.NonlinearFactorGraph()
        self._pending_types, self._pending_hinges = [], []
        self._last_accepted = True

    # ------------------------------------------------------------------ queries
    def support_index_at(self, t: float) -> int:
        """Smallest support index k with t_k >= t (t in s from the trajectory start)."""
        t = float(t)
        if not np.isfinite(t):
            raise InvalidInputError("t", t, "must be finite")
        k = int(np.searchsorted(self.times, t - 1e-9, side="left"))
        return min(max(k, 0), self.config.n_support)

    def current_graph(self) -> TrajectoryGraph:
        """The problem's active factors as a batch graph (after the last :meth:`update`).

        The proximal priors of the update iterations are not part of the problem and
        are left out; the limit factors keep their hinge rows (``hinges``), so a batch
        solve of this graph is the same problem the update solved.
        """
        graph = self._isam.getFactorsUnsafe()
        tg = TrajectoryGraph()
        for i, kind in enumerate(self._types):
            if i in self._removed or kind in ("",) + _SOLVER_KINDS:
                continue
            factor = graph.at(i)
            if factor is None:
                continue
            index = tg.add(factor, kind, self._hinges.get(i))
            if kind == "goal":
                tg.goal_indices.append(index)
        return tg

    def estimate(self) -> gtsam.Values:
        """The current estimate of the support states: the last accepted iSAM2 solution."""
        return states_to_values(self._states)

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

        Raises
        ------
        InvalidInputError
            When k is not a support index or q, qd have the wrong length or NaN/inf.
        """
        n = self.planner.robot.n_dof
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= int(k) <= self.config.n_support:
            raise InvalidInputError("k", k, f"must be a support index in [0, {self.config.n_support}]")
        q = check_vector("q", q, n)
        qd = np.zeros(n) if qd is None else check_vector("qd", qd, n)
        if self._fixed_index is not None:
            self._pending_remove.append(self._fixed_index)
            self._fixed_index = None
        self._drop_pending("fixed_state")
        self._queue(self._builder.state_prior(X(int(k)), np.concatenate([q, qd])), "fixed_state")
        self._fixed_support = int(k)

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
        """Apply the queued changes and re-solve incrementally (see the module notes).

        Returns
        -------
        PlanResult
            ``method="isam2"``; ``iterations`` counts iSAM2 updates.
        """
        t0 = time.perf_counter()
        if self._goal_changed:
            self._pending_remove.extend(self._goal_indices)
            self._goal_indices = []
            self._drop_pending("goal")
            self._queue(
                self._builder.goal_factor(self.spec.goal_position, self.spec.goal_rotation, X(self.config.n_support)),
                "goal",
            )
            self._goal_changed = False
        steps, hit, failure = self._iterate()
        values = states_to_values(self._states)
        elapsed = time.perf_counter() - t0
        finite = not failure and bool(np.all(np.isfinite(self._states)))
        tg = self.current_graph()
        final_error = float(tg.graph.error(values)) if finite else float("nan")
        outcome = SolveOutcome(
            values=values,
            graph=tg,
            iterations=steps,
            hit_iteration_limit=hit,
            final_error=final_error,
            error_by_factor=tg.error_by_type(values) if finite else {},
            finite=finite,
            solve_time_s=elapsed,
            failure=failure,
        )
        self.result = self.planner.make_result(
            self.spec, outcome, 0.0, self.sample_dt, method="isam2", limits=self._limits
        )
        return self.result

    # ------------------------------------------------------------------ internals
    def _iterate(self):
        """Levenberg-Marquardt with iSAM2 steps; returns (updates, hit_limit, failure)."""
        X_acc = self._states
        sigma = PROX_SIGMA
        steps = 0
        err = None
        relinearize = self._last_accepted
        while True:
            self._queue_proximal(X_acc, sigma)
            try:
                self._apply_pending(relinearize)
                if err is None:
                    err = self._problem_error(X_acc)
                    if not math.isfinite(err):
                        return steps + 1, False, "the graph error at the current trajectory is not finite"
                X_new = self._estimate_states()
            except RuntimeError as exc:
                text = str(exc).strip()
                return steps + 1, False, f"iSAM2: {text.splitlines()[0] if text else type(exc).__name__}"
            steps += 1
            if GOAL_PROJECTION and self.spec.goal_rotation is None and np.all(np.isfinite(X_new)):
                X_new = self._project_goal(X_new)
            err_new = self._problem_error(X_new) if np.all(np.isfinite(X_new)) else math.inf
            if err_new < err:
                moved = float(np.max(np.abs(X_new - X_acc)))
                converged = (
                    err - err_new < max(self.relative_error_tol * err, ABSOLUTE_ERROR_TOL)
                    or moved < self.step_tolerance
                )
                X_acc, err = X_new, err_new
                sigma = min(sigma * SIGMA_GROWTH, PROX_SIGMA_MAX)
                relinearize = True
            else:
                sigma *= SIGMA_SHRINK
                converged = sigma < PROX_SIGMA_MIN
                relinearize = False
            self._states = X_acc
            self._last_accepted = relinearize
            if converged:
                return steps, False, ""
            if steps >= self.max_update_iterations:
                return steps, True, ""

    def _estimate_states(self) -> np.ndarray:
        return values_to_states(self._isam.calculateEstimate(), self.config.n_support)

    def _project_goal(self, states: np.ndarray) -> np.ndarray:
        """Move q_N by the minimum-norm change that puts the tool on the goal (Gauss-Newton).

        The change dq is blended in over the free supports with the smoothstep
        h(s) = 3s^2 - 2s^3, s from 0 at the last pinned support (or the start) to 1 at t_N:
        q_i += h(s_i) dq, qd_i += h'(s_i) dq / (t_N - t_0). Moving q_N alone would put the
        whole change into the last interval's acceleration (6 dq / dt^2), which the
        acceleration hinges (METHOD.md section 9) reject.
        """
        robot, n = self.planner.robot, self.planner.robot.n_dof
        if not hasattr(self, "_data"):
            self._data = robot.create_data()
        out = states.copy()
        q = out[-1, :n].copy()
        for _ in range(2):
            e = robot.tool_position(self._data, q) - self.spec.goal_position
            J = robot.tool_jacobian(self._data, q)[:3]
            q = q - J.T @ np.linalg.solve(J @ J.T + 1e-12 * np.eye(3), e)
        dq = q - out[-1, :n]
        k0 = getattr(self, "_fixed_support", 0)
        t0, tN = self.times[k0], self.times[-1]
        span = max(tN - t0, 1e-12)
        for i in range(k0 + 1, self.config.n_support + 1):
            u = (self.times[i] - t0) / span
            out[i, :n] += (3 * u * u - 2 * u**3) * dq
            out[i, n:] += (6 * u - 6 * u * u) / span * dq
        out[-1, :n] = q
        return out

    def _problem_error(self, states: np.ndarray) -> float:
        if self._error_graph is None:
            self._error_graph = self.current_graph().graph
        e = float(self._error_graph.error(states_to_values(states)))
        return e if math.isfinite(e) else math.inf

    def _queue_proximal(self, states: np.ndarray, sigma: float) -> None:
        self._pending_remove.extend(self._prox_indices)
        self._prox_indices = []
        for k in range(1, self.config.n_support + 1):
            self._queue(linear.state_prior_factor(X(k), states[k], sigma), "proximal")

    def _apply_pending(self, relinearize: bool = True) -> None:
        structural = any(kind not in _SOLVER_KINDS for kind in self._pending_types) or any(
            self._types[i] not in _SOLVER_KINDS for i in self._pending_remove
        )
        if relinearize:
            res = self._isam.update(self._pending, gtsam.Values(), self._pending_remove)
        else:
            res = self._isam.update(self._pending, gtsam.Values(), self._pending_remove, None, self._all_keys)
        self._removed.update(self._pending_remove)
        self._register(res, self._pending_types, self._pending_hinges)
        self._pending = gtsam.NonlinearFactorGraph()
        self._pending_types, self._pending_hinges, self._pending_remove = [], [], []
        if structural:
            self._error_graph = None

    def _queue(self, factor, kind: str, hinge: Optional[LinearHinge] = None) -> None:
        self._pending.add(factor)
        self._pending_types.append(kind)
        self._pending_hinges.append(hinge)

    def _drop_pending(self, kind: str) -> None:
        """Forget queued factors of one type (a newer change replaces them)."""
        keep = [i for i, k in enumerate(self._pending_types) if k != kind]
        if len(keep) == len(self._pending_types):
            return
        graph = gtsam.NonlinearFactorGraph()
        for i in keep:
            graph.add(self._pending.at(i))
        self._pending = graph
        self._pending_types = [self._pending_types[i] for i in keep]
        self._pending_hinges = [self._pending_hinges[i] for i in keep]

    def _register(self, res, kinds: List[str], hinges: List[Optional[LinearHinge]]) -> None:
        indices = list(res.getNewFactorsIndices())
        for index, kind, hinge in zip(indices, kinds, hinges):
            while len(self._types) <= index:
                self._types.append("")
            self._types[index] = kind
            if hinge is not None:
                self._hinges[index] = hinge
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
        self._builder = FactorBuilder(planner.robot, self.config, planner.manipulability, checker, planner.self_checker)
        self.planner = planner.with_obstacles(self._obstacles)
        self._pending_remove.extend(self._collision_indices)
        self._collision_indices = []
        self._drop_pending("collision")
        if checker is None or checker.n_pairs == 0:
            return
        collision_only = self._builder.build_collision(self.spec)
        for factor_index in range(collision_only.graph.size()):
            self._queue(collision_only.graph.at(factor_index), "collision")
