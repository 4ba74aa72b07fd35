r"""Incremental replanning on gtsam.ISAM2 (METHOD.md sections 6 and 9, GPMP2's iGPMP2).

A :class:`Replanner` solves a request once in batch, then keeps the final graph in iSAM2.
Changes are queued (:mod:`~manip_planner.solvers.replan_factors`) and solved by
:meth:`Replanner.update`, which removes and adds only the affected factors: :meth:`move_goal`
swaps the goal factor on X(N); :meth:`fix_state` pins support k to a measured state
(replacing an earlier pin) and drops the past, the start prior and the limit, singularity and
(self-)collision factors of the states before t_k, whose supports then lie on the
constant-velocity extrapolation back from x_k (the exact minimizer of the GP priors left
there); :meth:`add_obstacle` / :meth:`remove_obstacle` swap the collision factors. An update
(METHOD.md section 6) runs

1. after a goal move or a pin, the warm start: the last trajectory with the pinned support
   moved onto its measured state (a cubic blend to the end), its end projected onto the
   moved goal (the blend of METHOD.md section 9) when that lowers the graph error. iSAM2
   takes no step (its Gauss-Newton steps from the pre-change linearization were rejected
   on goal moves) and the changes stay queued for it;
   after an obstacle change, at most ``max_update_iterations`` Levenberg-Marquardt
   iterations with iSAM2 as the linear solver: proximal priors ``x_k ~ N(x_k^acc, sigma^2 I)``
   centred on the last accepted iterate damp the step, the final configuration is projected
   onto the goal, and the true graph error accepts (sigma grows) or rejects (sigma shrinks,
   the linearization point is kept through ``noRelinKeys``);
2. the polish: ``chain_lm``'s exact-hinge LM on the batch-solver terms of
   :meth:`current_graph` (:mod:`~manip_planner.solvers.replan_terms`: constant normal blocks
   of the linear factors, the direct goal kernel, the batched singularity and collision
   kernels; no Python callback per factor); ``max_polish_iterations`` bounds it for a
   latency budget;
3. while the result breaks a limit, leaves its start, does not end at rest or misses the
   goal, at most ``feasibility_rounds`` rounds that swap the limit hinges and boundary
   priors (or the goal) for heavier ones and polish again (section 10).

Without a polish bound the result is where the exact-hinge LM of the same graph stops
(``test/solvers/test_replanner.py``); ``scripts/bench_replan.py`` times it against batch re-plans.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from types import SimpleNamespace
from typing import Dict, List, Optional

import gtsam
import numpy as np

from manip_planner.collision.arm import ArmCollisionChecker
from manip_planner.exceptions import InvalidInputError
from manip_planner.factors import linear
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.results import PlanResult
from manip_planner.solvers.attempts import _infeasible, plan_problem
from manip_planner.solvers.batch import ABSOLUTE_ERROR_TOL, LAMBDA_INITIAL, SolveOutcome
from manip_planner.solvers.chain_lm import LinearHinge, LMSettings, optimize_problem
from manip_planner.solvers.graph import FactorBuilder, GraphSpec, TrajectoryGraph, X, states_to_values, values_to_states
from manip_planner.solvers.replan_factors import ReplanFactors
from manip_planner.solvers.replan_steps import blend_pin, extrapolate_past, project_goal
from manip_planner.solvers.replan_terms import problem_error, problem_error_by_type, replan_problem
from manip_planner.validation import check_vector

__all__ = ["Replanner", "PROX_SIGMA", "RELINEARIZE_THRESHOLD", "ISAM2_UPDATES"]

#: Initial standard deviation of the proximal priors of an update (rad, rad/s).
PROX_SIGMA = 0.02
#: Bounds of the proximal sigma during an update.
PROX_SIGMA_MIN, PROX_SIGMA_MAX = 1e-4, 3.0
#: Factors applied to the proximal sigma after an accepted / a rejected step.
SIGMA_GROWTH, SIGMA_SHRINK = 2.0, 0.25
#: iSAM2 relinearizes a variable whose estimate moved this far from its linearization point.
RELINEARIZE_THRESHOLD = 1e-2
#: Project each iSAM2 estimate's final configuration onto the goal position before it is evaluated.
GOAL_PROJECTION = True
#: Start an update from the last trajectory projected onto the goal when that lowers the error.
WARM_START = True
#: iSAM2 factorization (the proximal priors keep the systems well conditioned).
FACTORIZATION = "CHOLESKY"
#: Default relative error decrease below which an update has converged.
REPLAN_RELATIVE_TOL = 3e-3
#: Default iSAM2 updates before the polish (one is as good on moved goals, but an obstacle added
#: across the trajectory needed the second to leave it: test_plan_worker_progress).
ISAM2_UPDATES = 2
#: Initial damping of the polish after a warm start (goal moves and pins; whitened units; after iSAM2
#: steps the polish starts at LAMBDA_INITIAL): it starts next to a minimum, so closer to Gauss-Newton.
#: Over 36 pinned 2 cm goal moves (12 random UR10 goals, 3 moves each) it ended nearer a stationary
#: point than 1.0: mean 0.8 % (worst 3.7 %) vs 1.0 % (6.8 %) above a batch LM continued from it.
POLISH_LAMBDA_INITIAL = 0.1
#: Factor types whose weights the feasibility rounds of an update escalate (METHOD.md section 10).
_ESCALATED_KINDS = ("start", "end_velocity", "limits", "acceleration_limits")


class Replanner(ReplanFactors):
    """A trajectory kept in iSAM2 and updated incrementally.

    Parameters
    ----------
    planner : Planner
        Robot, configuration and obstacles (not modified).
    request : PlanRequest
        The initial problem, solved in batch by the constructor.
    sample_dt : float
        Period of the samples in every returned result, s.
    max_update_iterations : int, optional
        iSAM2 updates per :meth:`update` at most: after an obstacle change, or on every
        update without the polish. Default :data:`ISAM2_UPDATES` with the polish, 12 without.
    polish : bool
        Steps 2 and 3 of the module notes. Default True; False leaves the iSAM2
        iterations alone (which end off the acceleration limits, METHOD.md section 9).
    step_tolerance : float
        An update stops after an accepted step that moves no state by more than this
        (rad, rad/s). Default 1e-4.
    max_polish_iterations : int, optional
        Bound on the polish iterations of each feasibility round (default: the planner's
        ``max_iterations``). A small bound (2) trades optimality for latency in a
        continuous replanning loop: each update still has to pass the limit check and
        reach the goal, and the next update continues from its result.
    relative_error_tol : float, optional
        The iSAM2 iterations and the polish stop after an accepted step that lowers the graph
        error by less than this fraction. Default :data:`REPLAN_RELATIVE_TOL` (METHOD.md section 6).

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
        max_update_iterations: Optional[int] = None,
        step_tolerance: float = 1e-4,
        relative_error_tol: Optional[float] = None,
        polish: bool = True,
        max_polish_iterations: Optional[int] = None,
    ):
        self.planner = planner
        self.config = planner.config
        self.sample_dt = float(sample_dt)
        self.polish = bool(polish)
        self.warm_start = WARM_START
        self.max_polish_iterations = None if max_polish_iterations is None else int(max_polish_iterations)
        if max_update_iterations is None:
            max_update_iterations = ISAM2_UPDATES if self.polish else 12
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
        # the start's capsule overlaps the meshes clear (METHOD.md section 26): every update is
        # judged with them, where those capsules still overlap (self_clearance_along)
        self.start_contacts = problem.start_contacts
        self.request = request
        chosen = self.result.graph if self.result.graph is not None else planner.builder.build(problem.spec)
        self.spec: GraphSpec = replace(
            problem.spec,
            duration=float(self.result.duration),
            use_singularity=any(k == "singularity" for k in chosen.types),
            sigma_singularity=self.config.sigma_singularity,
        )
        outcome = SimpleNamespace(graph=chosen, values=states_to_values(self.result.trajectory.states))
        # the batch kernels by factor type (singularity, collision, self_collision), for current_graph
        self._templates = {chosen.types[b.indices[0]]: b for b in chosen.batched if b.indices}
        # the penalty weights of the kept graph (escalated by the batch feasibility rounds,
        # limits and boundary priors together, METHOD.md section 10)
        self._limit_weight = max(
            [
                float(np.max(h.inv_sigma)) * self.config.sigma_limits
                for h in chosen.hinges
                if chosen.types[h.index] == "limits"
            ]
            or [1.0]
        )
        self._goal_weight = 1.0
        self.times = np.linspace(0.0, self.spec.duration, self.config.n_support + 1)
        self._builder = planner.builder
        self._data = planner.robot.create_data()
        self._obstacles = list(planner.obstacles)
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(RELINEARIZE_THRESHOLD)
        params.relinearizeSkip = 1
        params.setFactorization(FACTORIZATION)
        self._isam = gtsam.ISAM2(params)
        self._types: List[str] = []  # factor type by iSAM2 index
        self._hinges: Dict[int, LinearHinge] = {}  # limit factors by iSAM2 index
        self._removed: set = set()
        self._past: List[tuple] = []  # (factor, kind, hinge) left out before the pinned support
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
        self._obstacles_changed = False
        self._graph_cache: Optional[TrajectoryGraph] = None  # current_graph, until the factors change
        self._problem_cache = None  # its batch-solver terms (replan_terms.replan_problem)
        self._errors = (None, math.inf, None)  # (problem, error, error by type) of the current states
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

    def _problem(self):
        """The batch-solver terms of :meth:`current_graph` (made once per set of factors)."""
        if self._problem_cache is None:
            self._problem_cache = replan_problem(
                self.current_graph(),
                [X(i) for i in range(self.config.n_support + 1)],
                2 * self.planner.robot.n_dof,
                self.planner.robot,
                lambda: self._data,
                self.spec.goal_position,
                self.spec.goal_rotation,
            )
        return self._problem_cache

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
            self._remove([self._fixed_index])
            self._fixed_index = None
        self._drop_pending("fixed_state")
        self._fixed_state = np.concatenate([q, qd])
        self._fixed_support = int(k)
        self._queue(self._fixed_prior(), "fixed_state")
        self._set_past()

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
            ``method="isam2"``; ``iterations`` counts iSAM2 updates plus the iterations
            of the polish and its feasibility rounds.
        """
        t0 = time.perf_counter()
        if self._goal_changed:
            self._remove(self._goal_indices)
            self._goal_indices = []
            self._drop_pending("goal")
            self._queue(self._goal(), "goal")
            self._goal_changed = False
        self._accepted_steps = 0
        warm = self.polish and not self._obstacles_changed
        if warm:
            steps, hit, failure = self._apply_change()
        else:
            steps, hit, failure = self._iterate()
        self._obstacles_changed = False
        X = self._extrapolate_past(self._states)
        if not np.array_equal(X, self._states):
            self._states, self._errors = X, (None, math.inf, None)
        isam2_updates, rounds = steps, 0
        if self.polish and not failure:
            polished, hit, failure, rounds = self._polish_feasible(POLISH_LAMBDA_INITIAL if warm else LAMBDA_INITIAL)
            steps += polished
        values = states_to_values(self._states)
        elapsed = time.perf_counter() - t0
        finite = not failure and bool(np.all(np.isfinite(self._states)))
        tg = self.current_graph()
        problem = self._problem()
        by_type = {}
        if finite:
            known = self._errors
            by_type = (
                known[2]
                if known[0] is problem and known[2] is not None
                else problem_error_by_type(problem, self._states)
            )
        outcome = SolveOutcome(
            values=values,
            graph=tg,
            iterations=steps,
            hit_iteration_limit=hit,
            final_error=float(sum(by_type.values())) if finite else float("nan"),
            error_by_factor=by_type,
            finite=finite,
            solve_time_s=elapsed,
            failure=failure,
        )
        result = self.planner.make_result(
            self._result_spec(), outcome, 0.0, self.sample_dt, "isam2", self._limits, start_contacts=self.start_contacts
        )
        extras = dict(result.extras or {})
        extras.update(
            isam2_updates=isam2_updates,
            isam2_accepted=self._accepted_steps,
            feasibility_rounds=rounds,
            limit_weight=self._limit_weight,
        )
        self.result = replace(result, extras=extras)
        return self.result

    # ------------------------------------------------------------------ internals
    def _apply_change(self):
        """Step 1 after a goal move or a pin (module notes): the warm start stands in for iSAM2's
        Gauss-Newton steps (rejected on goal moves: they linearize at the trajectory before the
        move) and the changes stay queued for iSAM2. Returns (updates, hit_limit, failure)."""
        X = self._states
        if hasattr(self, "_fixed_support") and np.all(np.isfinite(X)):
            X = blend_pin(X, self.times, self._fixed_support, self._fixed_state)
        X = self._extrapolate_past(X)
        err = self._problem_error(X)
        if not math.isfinite(err):
            return 1, False, "the graph error at the current trajectory is not finite"
        self._states, err = self._warm_start(X, err)
        self._errors = (self._problem(), err, None)
        return 0, False, ""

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
                    X_acc, err = self._warm_start(X_acc, err)
                    if self.max_update_iterations <= 0:
                        self._states, self._errors = X_acc, (None, math.inf, None)
                        return 0, False, ""
                X_new = self._estimate_states()
            except RuntimeError as exc:
                text = str(exc).strip()
                return steps + 1, False, f"iSAM2: {text.splitlines()[0] if text else type(exc).__name__}"
            steps += 1
            if GOAL_PROJECTION and self.spec.goal_rotation is None and np.all(np.isfinite(X_new)):
                X_new = self._project_goal(X_new)
            err_new = self._problem_error(X_new) if np.all(np.isfinite(X_new)) else math.inf
            if err_new < err:
                self._accepted_steps += 1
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
            self._states, self._errors = X_acc, (None, math.inf, None)
            self._last_accepted = relinearize
            if converged:
                return steps, False, ""
            if steps >= self.max_update_iterations:
                return steps, True, ""

    def _warm_start(self, X: np.ndarray, err: float):
        """X with its end projected onto the (moved) goal when that lowers the error (METHOD.md section 6)."""
        if not (self.warm_start and GOAL_PROJECTION and self.spec.goal_rotation is None):
            return X, err
        X_proj = self._project_goal(X)
        if not np.all(np.isfinite(X_proj)):
            return X, err
        err_proj = self._problem_error(X_proj)
        return (X_proj, err_proj) if err_proj < err else (X, err)

    def _polish_feasible(self, lambda_initial: float):
        """Steps 2 and 3 of an update (module notes); returns (iterations, hit_limit, failure, rounds)."""
        cfg = self.config
        polish_cfg = cfg.with_changes(
            relative_error_tol=self.relative_error_tol,
            max_iterations=cfg.max_iterations if self.max_polish_iterations is None else self.max_polish_iterations,
        )
        iterations, hit, lam, rounds = 0, False, float(lambda_initial), 0
        for round_ in range(cfg.feasibility_rounds + 1):
            settings = LMSettings(
                max_iterations=polish_cfg.max_iterations,
                relative_error_tol=polish_cfg.relative_error_tol,
                absolute_error_tol=ABSOLUTE_ERROR_TOL,
                lambda_initial=lam,
            )
            problem = self._problem()
            before = self._error_of_states(problem)
            out = optimize_problem(problem, self._states, settings)
            iterations += out.iterations
            if not out.finite:
                return (
                    iterations,
                    False,
                    "the polish diverged: the linearization or the graph error became non-finite",
                    round_,
                )
            states = self._extrapolate_past(out.states)
            by_type = problem_error_by_type(problem, states)
            after = float(sum(by_type.values()))
            if after <= before:
                self._states = states
                self._errors = (problem, after, by_type)
            hit, lam = out.hit_limit, out.lambda_final
            if round_ == cfg.feasibility_rounds:
                break
            limits_bad, goal_bad, _ = _infeasible(
                self.planner,
                self._result_spec(),
                SimpleNamespace(values=states_to_values(self._states)),
                self._limits,
                self.start_contacts,
            )
            if not (limits_bad or goal_bad):
                break
            self._escalate(limits_bad, goal_bad)
            rounds += 1
        self._last_accepted = True
        return iterations, hit, "", rounds

    def _escalate(self, limits: bool, goal: bool) -> None:
        """Swap the limit hinges and boundary priors (and/or the goal) for heavier ones in iSAM2."""
        growth = self.config.feasibility_penalty_growth
        if limits:
            self._limit_weight *= growth
            spec = replace(
                self.spec,
                limit_weight=self._limit_weight,
                boundary_weight=self._limit_weight,
                acceleration_hinges=True,
                use_singularity=False,
            )
            heavier = self._builder.build(spec)
            self._past = [entry for entry in self._past if entry[1] not in _ESCALATED_KINDS]
            hinge_of = {h.index: h for h in heavier.hinges}
            self._remove(i for i, kind in enumerate(self._types) if kind in _ESCALATED_KINDS)
            for kind in _ESCALATED_KINDS + ("fixed_state",):
                self._drop_pending(kind)
            for i, kind in enumerate(heavier.types):
                if kind in _ESCALATED_KINDS:
                    self._queue(heavier.graph.at(i), kind, hinge_of.get(i))
            if self._fixed_index is not None:
                self._remove([self._fixed_index])
                self._fixed_index = None
            if hasattr(self, "_fixed_support"):
                self._queue(self._fixed_prior(), "fixed_state")
        if goal:
            self._goal_weight *= growth
            self._remove(self._goal_indices)
            self._goal_indices = []
            self._drop_pending("goal")
            self._queue(self._goal(), "goal")
        # queued for iSAM2 like any change: the next update that takes iSAM2 steps applies it

    def _goal(self):
        return self._builder.goal_factor(
            self.spec.goal_position,
            self.spec.goal_rotation,
            X(self.config.n_support),
            sigma_scale=1.0 / self._goal_weight,
        )

    def _fixed_prior(self):
        return linear.state_prior_factor(
            X(self._fixed_support), self._fixed_state, self.config.sigma_start / self._limit_weight
        )

    def _estimate_states(self) -> np.ndarray:
        return values_to_states(self._isam.calculateEstimate(), self.config.n_support)

    def _project_goal(self, states: np.ndarray) -> np.ndarray:
        k0 = getattr(self, "_fixed_support", 0)
        return project_goal(self.planner.robot, self._data, states, self.times, k0, self.spec.goal_position)

    def _problem_error(self, states: np.ndarray) -> float:
        return problem_error(self._problem(), states)

    def _error_of_states(self, problem) -> float:
        """The error of the current states under ``problem`` (known when it was evaluated for them)."""
        known = self._errors
        if known[0] is problem:
            return known[1]
        err = problem_error(problem, self._states)
        self._errors = (problem, err, None)
        return err

    def _queue_proximal(self, states: np.ndarray, sigma: float) -> None:
        self._remove(self._prox_indices)
        self._prox_indices = []
        for k in range(1, self.config.n_support + 1):
            self._queue(linear.state_prior_factor(X(k), states[k], sigma), "proximal")

    def _extrapolate_past(self, states: np.ndarray) -> np.ndarray:
        return extrapolate_past(states, self.times, getattr(self, "_fixed_support", 0), self.planner.robot.n_dof)

    def _result_spec(self) -> GraphSpec:
        """The spec a result is checked against (after a pin at k > 0, its start is the extrapolated x_0)."""
        if getattr(self, "_fixed_support", 0) > 0:
            return replace(self.spec, start_state=self._states[0].copy())
        return self.spec

    def _set_obstacles(self, obstacles) -> None:
        planner = self.planner
        self._obstacles = list(obstacles)
        self._obstacles_changed = True
        checker = ArmCollisionChecker(planner.robot, planner.capsules, self._obstacles) if self._obstacles else None
        self._builder = FactorBuilder(planner.robot, self.config, planner.manipulability, checker, planner.self_checker)
        self.planner = planner.with_obstacles(self._obstacles)
        self._remove(self._collision_indices)
        self._collision_indices = []
        self._drop_pending("collision")
        self._past = [entry for entry in self._past if entry[1] != "collision"]
        if checker is None or checker.n_pairs == 0:
            return
        collision_only = self._builder.build_collision(self.spec)
        self._templates.update({collision_only.types[b.indices[0]]: b for b in collision_only.batched if b.indices})
        for factor_index in range(collision_only.graph.size()):
            self._queue(collision_only.graph.at(factor_index), "collision")
