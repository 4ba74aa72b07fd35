"""Batch optimization of a trajectory graph: LM, Gauss-Newton or Dogleg on GTSAM.

The singularity factors are solved with a continuation on sigma_S (METHOD.md
section 8): each stage of ``PlannerConfig.singularity_stages()`` rebuilds the graph
with that sigma_S and is warm-started from the previous stage's solution.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Dict

import gtsam

from .config import PlannerConfig
from .graph import FactorBuilder, GraphSpec, TrajectoryGraph

__all__ = ["SolveOutcome", "optimize", "solve_batch", "ABSOLUTE_ERROR_TOL"]

#: A stage stops when an iteration lowers the graph error (a chi-square, in units of
#: the noise sigmas) by less than this.
ABSOLUTE_ERROR_TOL = 1e-3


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
        False when the solution contains NaN or inf (divergence).
    solve_time_s : float
        Wall time, s.
    """

    values: gtsam.Values
    graph: TrajectoryGraph
    iterations: int
    hit_iteration_limit: bool
    final_error: float
    error_by_factor: Dict[str, float]
    finite: bool
    solve_time_s: float


def _optimizer(graph: gtsam.NonlinearFactorGraph, initial: gtsam.Values, config: PlannerConfig):
    if config.solver == "lm":
        params = gtsam.LevenbergMarquardtParams()
        params.setlambdaInitial(1e-2)
        # The singularity costs make gradients of order 1e4 (sigma_S = 0.01): allow the
        # damping to grow well past gtsam's default bound of 1e5 before giving up.
        params.setlambdaUpperBound(1e12)
        params.setMaxIterations(config.max_iterations)
        params.setRelativeErrorTol(config.relative_error_tol)
        params.setAbsoluteErrorTol(ABSOLUTE_ERROR_TOL)
        return gtsam.LevenbergMarquardtOptimizer(graph, initial, params)
    if config.solver == "gn":
        params = gtsam.GaussNewtonParams()
        params.setMaxIterations(config.max_iterations)
        params.setRelativeErrorTol(config.relative_error_tol)
        params.setAbsoluteErrorTol(ABSOLUTE_ERROR_TOL)
        return gtsam.GaussNewtonOptimizer(graph, initial, params)
    params = gtsam.DoglegParams()
    params.setMaxIterations(config.max_iterations)
    params.setRelativeErrorTol(config.relative_error_tol)
    params.setAbsoluteErrorTol(ABSOLUTE_ERROR_TOL)
    return gtsam.DoglegOptimizer(graph, initial, params)


def optimize(graph: gtsam.NonlinearFactorGraph, initial: gtsam.Values, config: PlannerConfig):
    """Run the configured optimizer once.

    Returns
    -------
    values : gtsam.Values
    iterations : int
    hit_limit : bool
    """
    opt = _optimizer(graph, initial, config)
    values = opt.optimize()
    iterations = int(opt.iterations())
    return values, iterations, iterations >= config.max_iterations


def _values_finite(values: gtsam.Values) -> bool:
    for key in values.keys():
        v = values.atVector(key)
        if not all(math.isfinite(float(x)) for x in v):
            return False
    return True


def solve_batch(builder: FactorBuilder, spec: GraphSpec, initial: gtsam.Values) -> SolveOutcome:
    """Solve ``spec`` from ``initial``, with the sigma_S continuation when singularity factors are on.

    Parameters
    ----------
    builder : FactorBuilder
    spec : GraphSpec
        Its ``sigma_singularity`` is ignored: the stages come from the configuration.
    initial : gtsam.Values
        Initial support states.
    """
    config = builder.config
    stages = config.singularity_stages() if spec.use_singularity else (config.sigma_singularity,)
    t0 = time.perf_counter()
    values = initial
    total = 0
    hit = False
    tg = None
    for sigma in stages:
        tg = builder.build(replace(spec, sigma_singularity=sigma))
        values, iters, hit = optimize(tg.graph, values, config)
        total += iters
        if not _values_finite(values):
            break
    elapsed = time.perf_counter() - t0
    finite = _values_finite(values)
    if finite:
        final_error = float(tg.graph.error(values))
        by_type = tg.error_by_type(values)
    else:
        final_error, by_type = float("nan"), {}
    return SolveOutcome(values=values, graph=tg, iterations=total, hit_iteration_limit=hit,
                        final_error=final_error, error_by_factor=by_type, finite=finite,
                        solve_time_s=elapsed)
