"""Batch optimization of a trajectory graph: Levenberg-Marquardt, Gauss-Newton or Dogleg.

``solver="lm"`` (the default) is the Levenberg-Marquardt of :mod:`manip_planner.solvers.chain_lm`,
which evaluates the joint-limit hinges exactly inside each step and corrects the goal
to second order; it converges in about a third of the iterations gtsam's
``LevenbergMarquardtOptimizer`` needs on the singularity-aware problems.
``"gn"`` and ``"dogleg"`` are gtsam's optimizers.

The singularity factors can be solved with a continuation on sigma_S (METHOD.md
section 8): each stage of ``PlannerConfig.singularity_stages()`` solves the graph
with that sigma_S and is warm-started from the previous stage's solution (and, with
``"lm"``, its damping). ``"lm"`` solves the cached terms of the problem
(:meth:`FactorBuilder.chain_problem`, METHOD.md section 18): the stages and the feasibility
rounds re-weight them, no gtsam factor is built; gtsam's optimizers rebuild the
singularity factors per stage. The continuation was needed for gtsam's optimizer to converge
at all from the nearly singular start; the exact-hinge steps do without it, so the
stages before the last are only a warm-up: they stop after
``INTERMEDIATE_STAGE_ITERATIONS`` iterations or a step that lowers their error by less
than ``INTERMEDIATE_STAGE_TOL`` (relative). Solving them to convergence costs twice
the iterations and, with the table obstacle, sometimes ends in a nearly singular
local minimum.

Numerical failures never raise: gtsam's ``IndeterminantLinearSystemException``
(a ``RuntimeError`` in Python, e.g. Gauss-Newton on the weakly constrained GP prior)
or non-finite states end the solve with ``SolveOutcome.finite = False`` and the reason
in ``SolveOutcome.failure``; the planner reports that as ``PlanStatus.DIVERGED``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Dict, Optional, Sequence, Tuple

import gtsam
import numpy as np

from manip_planner.config import PlannerConfig
from manip_planner.solvers import progress
from manip_planner.solvers.chain_lm import LinearHinge, LMSettings, optimize_chain, optimize_problem
from manip_planner.solvers.graph import FactorBuilder, GraphSpec, TrajectoryGraph, X, states_to_values, values_to_states

__all__ = [
    "SolveOutcome",
    "StageResult",
    "optimize",
    "optimize_stage",
    "solve_batch",
    "ABSOLUTE_ERROR_TOL",
    "LAMBDA_INITIAL",
]

#: A stage stops when an iteration lowers the graph error (a chi-square, in units of
#: the noise sigmas) by less than this.
ABSOLUTE_ERROR_TOL = 1e-3
#: Initial Levenberg-Marquardt damping of a solve from scratch (whitened units). The
#: singularity factors' whitened gradients are of order 1e2-1e4 (sigma_S = 0.01), so
#: gtsam's default of 1e-5 only costs rejected trial steps.
LAMBDA_INITIAL = 1.0
#: Initial damping without singularity factors: plain GPMP2 steps are nearly Gauss-Newton.
LAMBDA_INITIAL_PLAIN = 1e-2
#: Iteration limit and relative tolerance of the continuation stages before the last.
INTERMEDIATE_STAGE_ITERATIONS = 2
INTERMEDIATE_STAGE_TOL = 0.3


@dataclass(frozen=True)
class SolveOutcome:
    """Result of a batch solve.

    Attributes
    ----------
    values : gtsam.Values
        The optimized support states.
    graph : TrajectoryGraph
        The graph of the last stage (the one the solution optimizes).
    iterations : int
        Optimizer iterations over all stages.
    hit_iteration_limit : bool
        True when the last stage stopped at its iteration limit.
    final_error : float
        Error of the last stage's graph at ``values``.
    error_by_factor : dict
        That error split per factor type.
    finite : bool
        False when the solve diverged: non-finite states or errors, or a linear system
        gtsam could not solve.
    solve_time_s : float
        Wall time, s.
    failure : str
        Why the solve diverged ("" when it did not).
    timed_out : bool
        The deadline stopped the solve; ``values`` are the best so far.
    lambda_final : float or None
        Final Levenberg-Marquardt damping (a warm start for a following solve).
    """

    values: gtsam.Values
    graph: TrajectoryGraph
    iterations: int
    hit_iteration_limit: bool
    final_error: float
    error_by_factor: Dict[str, float]
    finite: bool
    solve_time_s: float
    failure: str = ""
    timed_out: bool = False
    lambda_final: Optional[float] = None


@dataclass(frozen=True)
class StageResult:
    """One optimizer run (:func:`optimize_stage`).

    Attributes
    ----------
    values : gtsam.Values
        Final support states (the last finite ones when the run diverged).
    iterations : int
    hit_limit : bool
        The iteration limit stopped the run.
    lambda_final : float or None
        Final Levenberg-Marquardt damping (None for other solvers).
    finite : bool
        False when the run diverged.
    failure : str
        Why it diverged ("" otherwise).
    """

    values: gtsam.Values
    iterations: int
    hit_limit: bool
    lambda_final: Optional[float]
    finite: bool
    failure: str = ""
    timed_out: bool = False


def _gtsam_optimizer(graph: gtsam.NonlinearFactorGraph, initial: gtsam.Values, config: PlannerConfig):
    if config.solver == "gn":
        params = gtsam.GaussNewtonParams()
        make = gtsam.GaussNewtonOptimizer
    elif config.solver == "dogleg":
        params = gtsam.DoglegParams()
        make = gtsam.DoglegOptimizer
    else:
        params = gtsam.LevenbergMarquardtParams()
        params.setlambdaInitial(LAMBDA_INITIAL)
        params.setlambdaUpperBound(1e12)
        make = gtsam.LevenbergMarquardtOptimizer
    params.setMaxIterations(config.max_iterations)
    params.setRelativeErrorTol(config.relative_error_tol)
    params.setAbsoluteErrorTol(ABSOLUTE_ERROR_TOL)
    return make(graph, initial, params)


def _values_finite(values: gtsam.Values) -> bool:
    for key in values.keys():
        if not np.all(np.isfinite(values.atVector(key))):
            return False
    return True


def optimize_stage(
    graph: gtsam.NonlinearFactorGraph,
    initial: gtsam.Values,
    config: PlannerConfig,
    hinges: Sequence[LinearHinge] = (),
    goal_indices: Sequence[int] = (),
    lambda_initial: Optional[float] = None,
    deadline: Optional[float] = None,
    batched: Sequence = (),
) -> StageResult:
    """Run the configured optimizer once on ``graph`` from ``initial``.

    Parameters
    ----------
    graph : gtsam.NonlinearFactorGraph
        Factors on the support states ``X(0) .. X(N)``.
    initial : gtsam.Values
        Initial support states (vectors of equal dimension).
    config : PlannerConfig
        ``solver``, ``max_iterations`` and ``relative_error_tol`` are used.
    hinges : sequence of LinearHinge
        Factors of ``graph`` that ``"lm"`` evaluates as exact linear hinges.
    goal_indices : sequence of int
        Unary factors of ``graph`` that ``"lm"`` corrects to second order.
    lambda_initial : float, optional
        Initial damping of ``"lm"`` (default :data:`LAMBDA_INITIAL`).
    deadline : float, optional
        ``time.perf_counter()`` value past which ``"lm"`` starts no further iteration
        (gtsam's optimizers run to their own end and are only checked after).
    batched : sequence
        Batched evaluations of factors of ``graph`` that ``"lm"`` uses in their place
        (:attr:`TrajectoryGraph.batched`).

    Returns
    -------
    StageResult
        Never raises on numerical failure (see the module notes).
    """
    if config.solver != "lm":
        try:
            opt = _gtsam_optimizer(graph, initial, config)
            values = opt.optimize()
        except RuntimeError as exc:
            return StageResult(initial, 0, False, None, False, _first_line(exc))
        iterations = int(opt.iterations())
        finite = _values_finite(values) and math.isfinite(float(graph.error(values)))
        if finite and progress.current() is not None:  # gtsam's loop is native: one report per stage
            progress.iteration_done(float(graph.error(values)), values_to_states(values, values.size() - 1), iterations)
        return StageResult(
            values if finite else initial,
            iterations,
            iterations >= config.max_iterations,
            None,
            finite,
            "" if finite else "the optimizer produced non-finite states",
            timed_out=deadline is not None and time.perf_counter() >= deadline,
        )
    n_support = initial.size() - 1
    keys = [X(i) for i in range(n_support + 1)]
    states = values_to_states(initial, n_support)
    settings = LMSettings(
        max_iterations=config.max_iterations,
        relative_error_tol=config.relative_error_tol,
        absolute_error_tol=ABSOLUTE_ERROR_TOL,
        lambda_initial=LAMBDA_INITIAL if lambda_initial is None else float(lambda_initial),
        deadline=deadline,
    )
    res = optimize_chain(graph, hinges, states, settings, goal_indices=goal_indices, keys=keys, batched=batched)
    failure = "" if res.finite else "the linearization or the graph error became non-finite"
    return StageResult(
        states_to_values(res.states),
        res.iterations,
        res.hit_limit,
        res.lambda_final,
        res.finite,
        failure,
        timed_out=res.timed_out,
    )


def optimize(
    graph: gtsam.NonlinearFactorGraph,
    initial: gtsam.Values,
    config: PlannerConfig,
    hinges: Sequence[LinearHinge] = (),
    goal_indices: Sequence[int] = (),
) -> Tuple[gtsam.Values, int, bool]:
    """Run the configured optimizer once (see :func:`optimize_stage`).

    Returns
    -------
    values : gtsam.Values
    iterations : int
    hit_limit : bool
    """
    res = optimize_stage(graph, initial, config, hinges, goal_indices)
    return res.values, res.iterations, res.hit_limit


def optimize_graph(
    tg: TrajectoryGraph,
    initial: gtsam.Values,
    config: PlannerConfig,
    lambda_initial: Optional[float] = None,
    deadline: Optional[float] = None,
) -> StageResult:
    """:func:`optimize_stage` on a :class:`TrajectoryGraph` (its hinges and goal)."""
    return optimize_stage(
        tg.graph, initial, config, tg.hinges, tg.goal_indices, lambda_initial, deadline, batched=tg.batched
    )


def _first_line(exc: Exception) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text.splitlines()[0] if text else ''}"


def solve_batch(
    builder: FactorBuilder,
    spec: GraphSpec,
    initial: gtsam.Values,
    deadline: Optional[float] = None,
    continuation: bool = True,
    lambda_initial: Optional[float] = None,
) -> SolveOutcome:
    """Solve ``spec`` from ``initial``, with the sigma_S continuation when singularity factors are on.

    Parameters
    ----------
    builder : FactorBuilder
    spec : GraphSpec
        Its ``sigma_singularity`` is ignored: the stages come from the configuration.
    initial : gtsam.Values
        Initial support states.
    deadline : float, optional
        ``time.perf_counter()`` value past which no iteration or stage starts.
    continuation : bool
        False solves the final stage only (a warm start that needs no warm-up).
    lambda_initial : float, optional
        Initial damping (default: by problem kind, see :data:`LAMBDA_INITIAL`).
    """
    config = builder.config
    stages = config.singularity_stages() if spec.use_singularity else (config.sigma_singularity,)
    if not continuation:
        stages = stages[-1:]
    if config.solver == "lm":
        return _solve_batch_lm(builder, spec, initial, stages, deadline, lambda_initial)
    t0 = time.perf_counter()
    values = initial
    total = 0
    hit = False
    finite, failure = True, ""
    timed_out = False
    lam = lambda_initial if lambda_initial is not None else (None if spec.use_singularity else LAMBDA_INITIAL_PLAIN)
    tg = None
    for si, sigma in enumerate(stages):
        progress.begin_stage(f"sigma_S={sigma:g}")
        stage_spec = replace(spec, sigma_singularity=sigma)
        tg = builder.build(stage_spec) if tg is None else builder.with_sigma_singularity(tg, stage_spec)
        cfg = _stage_config(config, si == len(stages) - 1)
        stage = optimize_graph(tg, values, cfg, lambda_initial=lam, deadline=deadline)
        values, hit = stage.values, stage.hit_limit
        lam = None if stage.lambda_final is None else min(max(stage.lambda_final, 1e-3), 1e6)
        total += stage.iterations
        if not stage.finite:
            finite, failure = False, stage.failure
            break
        if stage.timed_out or (deadline is not None and time.perf_counter() >= deadline and si < len(stages) - 1):
            timed_out = True
            break
    elapsed = time.perf_counter() - t0
    if finite:
        final_error = float(tg.graph.error(values))
        by_type = tg.error_by_type(values)
    else:
        final_error, by_type = float("nan"), {}
    return SolveOutcome(
        values=values,
        graph=tg,
        iterations=total,
        hit_iteration_limit=hit,
        final_error=final_error,
        error_by_factor=by_type,
        finite=finite,
        solve_time_s=elapsed,
        failure=failure,
        timed_out=timed_out,
        lambda_final=lam,
    )


def _stage_config(config: PlannerConfig, last: bool) -> PlannerConfig:
    """The configuration of a continuation stage (the warm-up stages stop early)."""
    if last:
        return config
    return config.with_changes(
        relative_error_tol=max(config.relative_error_tol, INTERMEDIATE_STAGE_TOL),
        max_iterations=min(config.max_iterations, INTERMEDIATE_STAGE_ITERATIONS),
    )


def _solve_batch_lm(builder, spec, initial, stages, deadline, lambda_initial) -> SolveOutcome:
    """:func:`solve_batch` with ``solver="lm"``: every stage on the problem's cached terms
    (:meth:`FactorBuilder.chain_problem`, re-weighted per stage, no gtsam factor built);
    the outcome's graph is created only when used (:meth:`TrajectoryGraph.deferred`)."""
    config = builder.config
    t0 = time.perf_counter()
    states = values_to_states(initial, initial.size() - 1)
    total, hit, finite, failure, timed_out = 0, False, True, "", False
    lam = lambda_initial if lambda_initial is not None else (None if spec.use_singularity else LAMBDA_INITIAL_PLAIN)
    res = None
    stage_spec = spec
    for si, sigma in enumerate(stages):
        progress.begin_stage(f"sigma_S={sigma:g}")
        stage_spec = replace(spec, sigma_singularity=sigma)
        cfg = _stage_config(config, si == len(stages) - 1)
        settings = LMSettings(
            max_iterations=cfg.max_iterations,
            relative_error_tol=cfg.relative_error_tol,
            absolute_error_tol=ABSOLUTE_ERROR_TOL,
            lambda_initial=LAMBDA_INITIAL if lam is None else float(lam),
            deadline=deadline,
        )
        res = optimize_problem(builder.chain_problem(stage_spec), states, settings)
        states, hit = res.states, res.hit_limit
        lam = min(max(res.lambda_final, 1e-3), 1e6)
        total += res.iterations
        if not res.finite:
            finite, failure = False, "the linearization or the graph error became non-finite"
            break
        if res.timed_out or (deadline is not None and time.perf_counter() >= deadline and si < len(stages) - 1):
            timed_out = True
            break
    elapsed = time.perf_counter() - t0
    graph_spec = stage_spec
    return SolveOutcome(
        values=states_to_values(states),
        graph=TrajectoryGraph.deferred(lambda: builder.build(graph_spec)),
        iterations=total,
        hit_iteration_limit=hit,
        final_error=res.error if finite else float("nan"),
        error_by_factor=dict(res.error_by_type) if finite else {},
        finite=finite,
        solve_time_s=elapsed,
        failure=failure,
        timed_out=timed_out,
        lambda_final=lam,
    )
