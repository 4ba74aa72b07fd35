"""A problem's graph as batch-solver terms, built once per structure (METHOD.md section 18).

:meth:`manip_planner.solvers.graph.FactorBuilder.chain_problem` keeps one
:class:`ChainStructure` per duration, limits and factor set: the GP prior rows and their
constant normal blocks, the limit and acceleration hinge rows, the GP interpolator, the
singularity group and the collision and self-collision terms of the graph. A plan's
feasibility rounds and continuation stages, and later plans with the same structure,
only make new start/goal rows and new weights (:meth:`ChainStructure.problem`): no gtsam
factor is created or linearized for them. The rows and kernels are those of the gtsam
factors (:mod:`manip_planner.factors.linear`, :mod:`~manip_planner.factors.goal`,
:mod:`~manip_planner.factors.singularity`), so both solve the same problem.
"""

from __future__ import annotations

import numpy as np

from manip_planner.factors import linear
from manip_planner.factors import singularity as singularity_factors
from manip_planner.factors.goal import GoalTerm
from manip_planner.solvers.chain_lm import HingeRows
from manip_planner.solvers.chain_terms import ChainProblem, GtsamTerms, LinearRows, LinearSystem
from manip_planner.trajectory.gp import GPInterpolator

__all__ = ["ChainStructure", "structure_key"]


class _KindedTerm:
    """A batched term of the graph reported under the factor type of the factors it stands for."""

    def __init__(self, term, kind: str):
        self.term, self.kind, self.indices = term, kind, term.indices
        if hasattr(term, "correct"):
            self.correct = term.correct

    def error(self, X):
        return self.term.error(X)

    def add_normal(self, X, Dg, U, Atb):
        self.term.add_normal(X, Dg, U, Atb)


def _with_kind(term, kinds: set):
    """``term`` itself when it names its factor type (``kind`` or ``error_by_type``), else wrapped
    with the one type of its factors in the graph."""
    if getattr(term, "kind", None) is not None or hasattr(term, "error_by_type") or len(kinds) != 1:
        return term
    return _KindedTerm(term, next(iter(kinds)))


def structure_key(builder, spec) -> tuple:
    """What decides the structure of ``spec``'s graph (everything but start, goal, weights, sigma_S)."""
    bounds = builder.bounds(spec.limits)
    return (
        float(spec.duration),
        b"".join(np.asarray(b, dtype=float).tobytes() for b in bounds),
        bool(spec.use_singularity),
        bool(spec.acceleration_hinges),
    )


class ChainStructure:
    """The weight- and target-independent part of the batch-solver terms of one graph structure.

    Parameters
    ----------
    builder : FactorBuilder
    spec : GraphSpec
        Any spec of the structure (:func:`structure_key`).
    """

    def __init__(self, builder, spec):
        from manip_planner.solvers.graph import TrajectoryGraph, X

        cfg = builder.config
        self.builder = builder
        N, n = cfg.n_support, builder.n
        self.N, self.n = N, n
        dt = spec.duration / N
        interp = GPInterpolator(dt, cfg.qc, n, cfg.n_interp) if cfg.n_interp > 0 else None
        A_i, A_j, b = linear.gp_prior_rows(dt, cfg.qc, n)
        self.gp = LinearRows.pair("gp_prior", np.arange(N), A_i, A_j, b)
        bounds = builder.bounds(spec.limits)
        hinges = [builder.limit_hinge(i - 1, None, second=True, bounds=bounds) for i in range(1, N + 1)]
        if interp is not None:
            hinges += [builder.limit_hinge(i, interp, bounds=bounds) for i in range(N)]
        if spec.acceleration_hinges and np.any(np.isfinite(bounds[3])):
            hinges += [builder.acceleration_hinge(i, dt, bounds[3]) for i in range(N)]
        self.hinges = HingeRows(hinges, N + 1, 2 * n)
        self.singularity = None
        if spec.use_singularity:
            first = max(1, int(cfg.singularity_skip_intervals))
            supports = list(range(first, N + 1))
            intervals = list(range(first, N)) if interp is not None else []
            if supports or intervals:
                costs = builder.batch_singularity_costs()
                self.singularity = singularity_factors.SingularityBatch(
                    range(len(supports) + len(intervals)),
                    supports,
                    intervals,
                    interp,
                    costs["batch_cost_fn"],
                    costs["batch_cost_only_fn"],
                    cfg.sigma_singularity,
                    builder.singularity_huber_k(cfg.sigma_singularity),
                )
        # collision and self-collision: the graph's own factors (and batched groups), built once
        tg = TrajectoryGraph()
        builder._add_collision(tg, interp)
        builder._add_self_collision(tg, interp)
        grouped = set()
        batched = []
        for term in tg.batched:
            grouped.update(term.indices)
            batched.append(_with_kind(term, {tg.types[i] for i in term.indices}))
        leftover = [(tg.graph.at(i), kind) for i, kind in enumerate(tg.types) if i not in grouped]
        self.collision_terms = [*batched, GtsamTerms(leftover, [X(i) for i in range(N + 1)])]
        robot, buf = builder.robot, []

        def goal_data():
            if not buf:
                buf.append(robot.create_data())
            return buf[0]

        self._goal_data = goal_data

    def problem(self, spec) -> ChainProblem:
        """The terms of ``spec``: its start and goal, boundary, limit and goal weights, and sigma_S."""
        cfg = self.builder.config
        N, n = self.N, self.n
        bw = float(spec.boundary_weight)
        A, b = linear.state_prior_rows(spec.start_state, cfg.sigma_start / bw)
        start = LinearRows.unary("start", 0, N + 1, A, b)
        A, b = linear.end_velocity_rows(n, cfg.sigma_end_velocity / bw)
        end = LinearRows.unary("end_velocity", N, N + 1, A, b)
        scale = 1.0 / spec.goal_weight
        if spec.goal_rotation is None:
            sigmas = np.full(3, cfg.sigma_goal * scale)
        else:
            sigmas = np.array([cfg.sigma_goal * scale] * 3 + [cfg.sigma_goal_orientation * scale] * 3)
        goal = GoalTerm(self.builder.robot, self._goal_data, N, spec.goal_position, spec.goal_rotation, sigmas)
        terms = [LinearSystem([start, self.gp, end], N + 1), goal]
        if self.singularity is not None:
            sigma = spec.sigma_singularity
            terms.append(self.singularity.reweighted(sigma, self.builder.singularity_huber_k(sigma)))
        terms += self.collision_terms
        w = float(spec.limit_weight)
        hinges = self.hinges.reweighted({"limits": w, "acceleration_limits": w})
        return ChainProblem(terms, hinges, N + 1, 2 * n)
